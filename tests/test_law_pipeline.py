"""Sample -> cross-validate -> fit -> save, on a coarse mesh and a small grid."""
from __future__ import annotations

import json
import math
import warnings

import pytest

from fe_surrogate.law.fit import CVRecord, FitOptions, parse_size, size_label
from fe_surrogate.law.force_law import FORMAT_VERSION, ForceLaw, OutOfDomainWarning
from fe_surrogate.law.pipeline import (PipelineOptions, choose, design_by_name, goal_ratio, rest_states, run_fit,
                                       within_samples)
from fe_surrogate.law.sampling import SamplingOptions
from fe_surrogate.fem.model import ModelSpec

SPEC = ModelSpec.default(bc="bonded", order=2, level=1, arc_factor=2)


def _record(family, size, rms, mx, us):
    return CVRecord(family, str(size), 1, 0.0, 0.0, (rms,) * 3, (mx,) * 3, 10, 0, us, 1.0)


def test_choose_takes_the_candidate_nearest_its_goals():
    """The smallest worst ratio of the errors to their goals wins, met or not; cost does not decide."""
    records = [_record("bspline3", 12, 0.002, 0.01, 20.0), _record("bspline3", 8, 0.005, 0.02, 10.0),
               _record("poly", 6, 0.02, 0.05, 5.0)]
    best, meets = choose(records, 0.01, 0.03)
    assert meets and best.size == "12"  # ratios 1/3 against 2/3: the cheaper 8 meets too but is further
    best, meets = choose(records, 0.001, 0.03)
    assert not meets and best.size == "12"  # none meets: the nearest to the goal (RMS ratio 2, max 1/3)
    # the robot design's case: a lower RMS does not win with a max further from its goal
    records = [_record("bspline3", 12, 0.0045, 0.045, 14.0), _record("bspline3", 14, 0.0035, 0.052, 14.0)]
    best, meets = choose(records, 0.01, 0.03)
    assert not meets and best.size == "12"


def test_choose_weighs_the_switching_errors_against_fe_where_compared():
    """Held-out errors alone pick 14; its switching force misses by 18 % (the robot's case): 12 wins. A law
    without a switching cycle (None) never does."""
    records = [_record("bspline3", 12, 0.004, 0.025, 14.0), _record("bspline3", 14, 0.003, 0.02, 14.0),
               _record("bspline3", 10, 0.002, 0.01, 14.0)]
    def errors(rest, component, force, work):
        return {"rest_state_rel_err": rest, "rest_state_component_rel_err": component, "switch_force_rel_err": force,
                "switch_work_rel_err": work}

    switching = {("bspline3", "12"): errors(0.002, 0.004, 0.012, 0.016),
                 ("bspline3", "14"): errors(0.006, 0.009, 0.18, 0.13),
                 ("bspline3", "10"): errors(None, None, 0.001, 0.001)}
    assert choose(records, 0.01, 0.03)[0].size == "10"
    best, meets = choose(records, 0.01, 0.03, switching)
    assert best.size == "12" and meets
    assert goal_ratio(records[2], 0.01, 0.03, switching[("bspline3", "10")]) == math.inf
    # when every candidate misses a state, the rest decide (and none meets)
    all_missing = {k: {**v, "rest_state_rel_err": None, "rest_state_component_rel_err": None} for k, v in switching.items()}
    best, meets = choose(records, 0.01, 0.03, all_missing)
    assert best.size == "10" and not meets
    # a rest-state component 2 % off fails a candidate that meets every other goal
    one_off = {**switching, ("bspline3", "12"): errors(0.002, 0.02, 0.012, 0.016)}
    assert goal_ratio(records[0], 0.01, 0.03, one_off[("bspline3", "12")]) == pytest.approx(2.0)
    assert not choose(records, 0.01, 0.03, one_off)[1]


def test_candidate_sizes_per_axis_parse_and_label():
    assert size_label(12) == "12" and size_label((10, 16, 14)) == "10x16x14"
    assert parse_size("10x16x14") == (10, 16, 14) and parse_size("12") == 12
    for bad in ("10x16", "0", "12a", "", "1x2x0"):
        with pytest.raises(ValueError, match="size"):
            parse_size(bad)
    PipelineOptions(spec=SPEC, candidates=(("bspline3", (4, 6, 4)),))
    with pytest.raises(ValueError, match="candidate"):
        PipelineOptions(spec=SPEC, candidates=(("poly", (4, 6, 4)),))


def test_design_names_resolve():
    assert design_by_name("baseline", SPEC).nudges == ()
    with pytest.raises(ValueError, match="unknown design"):
        design_by_name("banana", SPEC)
    with pytest.raises(ValueError, match="bonded"):
        PipelineOptions(spec=ModelSpec.default(bc="sliding", order=2, level=1, arc_factor=2))
    with pytest.raises(ValueError, match="candidate"):
        PipelineOptions(spec=SPEC, candidates=(("spline", 4),))
    with pytest.raises(ValueError, match="not one of the candidates"):
        PipelineOptions(spec=SPEC, candidate=("bspline3", 99))
    with pytest.raises(ValueError, match="k_folds"):
        PipelineOptions(spec=SPEC, k_folds=1)


def test_run_fit_writes_a_loadable_law_that_reproduces_the_samples(tmp_path):
    sampling = SamplingOptions(eps_max=0.08, n_eps=3, delta_bar_range=(-0.3, 0.1), n_delta=3, gamma_max=0.2,
                               n_gamma=3, ds_max=0.6, workers=2)
    options = PipelineOptions(spec=SPEC, sampling=sampling, candidates=(("bspline3", 4), ("poly", 4)),
                              check_eps=())
    asset = tmp_path / "law.json"
    summary = run_fit("baseline", out_dir=tmp_path / "work", asset_path=asset, options=options,
                      log=lambda s: None)
    law = ForceLaw.load(asset)
    meta = law.metadata
    assert meta["nudge"] == "none" and meta["design"] == "baseline"
    assert meta["material"]["mu_MPa"] == SPEC.material.mu and meta["fe_mesh"]["dofs"] == 1136
    assert meta["format_version"] == FORMAT_VERSION and "fit --design baseline" in meta["build_command"]
    assert {r["family"] for r in summary["cv"]} == {"bspline3", "poly"}
    assert (tmp_path / "work" / "cv_table.txt").read_text().count("\n") == 4
    assert json.loads((tmp_path / "work" / "fit_summary.json").read_text())["design"] == "baseline"
    k_fold = meta["k_fold_errors"]  # every stable sample held out once, the chosen candidate's errors
    assert k_fold["k"] == 5 and k_fold["n"] == summary["n_stable"] and len(k_fold["worst"]) == 5
    worst = [max(w["force_error"]) for w in k_fold["worst"]]
    assert worst == sorted(worst, reverse=True) and worst[0] == pytest.approx(max(k_fold["force_max"]), rel=1e-12)
    # the law reproduces the stable samples it was fitted to (small grid: a few % of the force scale)
    assert max(summary["training_errors"]["force_rms"]) < 0.05
    with warnings.catch_warnings():  # corner cells of the coarse occupancy grid may be empty
        warnings.simplefilter("ignore", OutOfDomainWarning)
        v = law.evaluate(0.0, 0.0, 0.0)
        mirrored = law.evaluate(0.04, 0.1, -0.1).w, law.evaluate(0.04, -0.1, -0.1).w
    assert abs(v.w) < 1e-12 and max(abs(v.dw_deps), abs(v.dw_dgamma), abs(v.dw_ddelta_bar)) < 1e-10
    assert mirrored[0] == pytest.approx(mirrored[1], rel=1e-12)


def test_a_given_candidate_is_fitted_and_named_in_the_build_command(tmp_path):
    sampling = SamplingOptions(eps_max=0.08, n_eps=3, delta_bar_range=(-0.3, 0.1), n_delta=3, gamma_max=0.2,
                               n_gamma=3, ds_max=0.6, workers=1)
    options = PipelineOptions(spec=SPEC, sampling=sampling, candidates=(("bspline3", 4), ("poly", 4)),
                              check_eps=(), candidate=("poly", 4))
    summary = run_fit("baseline", out_dir=tmp_path / "work", asset_path=tmp_path / "law.json", options=options,
                      log=lambda s: None)
    law = ForceLaw.load(tmp_path / "law.json")
    assert summary["chosen"]["family"] == "poly" and law.metadata["held_out_errors"]["family"] == "poly"
    assert law.metadata["build_command"].endswith("fit --design baseline --candidate poly:4")


def test_an_fe_reference_of_another_design_or_mesh_is_not_used(tmp_path):
    """The choice compares candidates with a shipped FE switching reference only if it is of this design on this mesh."""
    from dataclasses import asdict

    from fe_surrogate.studies.design import baseline_design
    from fe_surrogate.numerics.jsonio import json_default
    from fe_surrogate.law.validation_local import load_fe_reference

    design, logs = baseline_design(SPEC), []
    key = json.loads(json.dumps({"design": design.describe(), "spec": asdict(SPEC)}, default=json_default))
    path = tmp_path / "ref.json"
    path.write_text(json.dumps({"key": {**key, "eps_active": 0.06}, "fe": {"work_bar": {"forward": [1.0, 2.0]}}}))
    assert load_fe_reference(path, design, SPEC, logs.append)["work_bar"]["forward"].tolist() == [1.0, 2.0]
    finer = ModelSpec.default(bc="bonded", order=2, level=2, arc_factor=2)
    assert load_fe_reference(path, design, finer, logs.append) is None and "another design or mesh" in logs[-1]
    path.write_text("{")
    assert load_fe_reference(path, design, SPEC, logs.append) is None and "unreadable" in logs[-1]


def test_rest_options_and_the_designs_fit_settings():
    with pytest.raises(ValueError, match="rest_weight"):
        PipelineOptions(spec=SPEC, rest_weight=0.0)
    with pytest.raises(ValueError, match="rest-curve step"):
        PipelineOptions(spec=SPEC, rest_eps_step=0.5)
    assert PipelineOptions(spec=SPEC, rest_eps_step=0).rest_eps_step == 0  # no rest samples
    assert PipelineOptions.for_design("baseline", spec=SPEC).fit.smoothing == 2e-12
    robot = PipelineOptions.for_design("robot", spec=SPEC)
    assert robot.fit.smoothing == FitOptions().smoothing and (robot.rest_weight, robot.rest_path_load) == (1e3, 0.02)
    assert PipelineOptions.for_design("robot", spec=SPEC, rest_weight=5.0).rest_weight == 5.0  # kw win
    with pytest.raises(ValueError, match="rest_path_load"):
        PipelineOptions(spec=SPEC, rest_path_load=-1.0)


def test_rest_states_are_read_from_either_kind_of_reference():
    local = {"eps_active": 0.06, "states": {"EP1": {"gamma": 0.001, "delta_bar": -0.37, "F_bar": 0.0},
                                            "ES1": {"gamma": 0.14, "delta_bar": -0.15, "F_bar": 0.0}}}
    named = [(s["name"], s["eps"], s["gamma"]) for s in rest_states(local)]
    assert named == [("ES1", 0.06, 0.14), ("EP1", 0.06, 0.001)]
    curve = [{"eps": e, "gamma": g, "delta_bar": -g} for e, g in ((0.05, 0.1), (0.06, 0.14), (0.08, 0.2))]
    glob = {"states": {"low": {"eps": 0.03, "gamma": 0.0, "delta_bar": -0.04}}, "sheared_curve": curve,
            "rest_reference": {"eps_active": 0.06, "states": {"EP1": {"gamma": 0.0, "delta_bar": -0.376}}}}
    assert [(s["name"], s["eps"]) for s in rest_states(glob)] == [("unbuckled", 0.03), ("sheared", 0.06), ("EP1", 0.06)]
    alone = rest_states({**glob, "rest_reference": None})  # no record of EP1: the sheared curve's first state
    assert [(s["name"], s["eps"]) for s in alone] == [("unbuckled", 0.03), ("sheared", 0.05)]


def test_extra_samples_outside_the_grid_samples_box_are_not_used():
    import numpy as np

    from fe_surrogate.law.fit import ForceSamples

    def samples(points):
        points = np.asarray(points, dtype=float)
        return ForceSamples(*points.T, np.zeros(len(points)), np.zeros((len(points), 3)), np.ones(len(points), bool))

    grid = samples([[0.0, 0.0, -0.5], [0.11, 0.3, 0.2], [0.05, 0.1, 0.0]])  # gamma >= 0: a mirror-symmetric design
    extra = samples([[0.05, -1e-16, -0.3], [0.1175, 0.2, -0.1], [0.05, 0.31, 0.0]])
    logs = []
    kept = within_samples(extra, grid, FitOptions(symmetric_in_gamma=True), logs.append)
    assert kept.eps.tolist() == [0.05]  # the symmetric box takes -1e-16; eps 0.1175 and gamma 0.31 lie outside
    assert "2 of 3 samples outside" in logs[0]
    assert within_samples(extra.subset([1]), grid, FitOptions(symmetric_in_gamma=True), logs.append) is None
    assert within_samples(None, grid, FitOptions(), logs.append) is None
