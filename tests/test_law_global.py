"""The baseline law's validation by global switching (`fe_surrogate.law.validation_global`): against an analytic
pitchfork potential whose B1, sheared branch and work are known in closed form, a wrong reference
that must fail, clear errors for foreign records, and the report's record and files."""
from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest

from fe_surrogate.law.fit import FitOptions, ForceSamples, fit
from fe_surrogate.law.force_law import ForceLaw
from fe_surrogate.studies.global_switching import FORMAT
from fe_surrogate.law.validation_global import compare_global, load_global_reference
from fe_surrogate.law.record import REPORT_KEYS
from fe_surrogate.law.report import run_report
from fe_surrogate.law.validation_spec import GOALS, ReportOptions

# w = K_A eps^2/2 + A (E_C - eps) gamma^2/2 + B gamma^4/4 + K_D (dbar + C_A eps)^2/2, even in gamma:
# rest states dbar = -C_A eps; gamma = 0 up to B1 at eps = E_C, then gamma^2 = A (eps - E_C)/B.
K_A, A, E_C, B, K_D, C_A = 0.5, 3.0, 0.04, 10.0, 0.1, 1.0
MODEL = {"bc": "bonded", "mesh": {"dofs": 1, "options": {"order": 3}}, "material": {"mu_MPa": 0.024, "nu": 0.48},
         "geometry": {}}
EPS_LOW, EPS_HIGH, REST_EPS = 0.02, 0.08, (0.05, 0.06)


def _analytic(eps, gamma, dbar):
    e = dbar + C_A * eps
    w = 0.5 * K_A * eps**2 + 0.5 * A * (E_C - eps) * gamma**2 + 0.25 * B * gamma**4 + 0.5 * K_D * e**2
    grad = np.stack([K_A * eps - 0.5 * A * gamma**2 + C_A * K_D * e, A * (E_C - eps) * gamma + B * gamma**3,
                     K_D * e], axis=-1)
    return w, grad


def _rest(eps):
    gamma = math.sqrt(max(A * (eps - E_C) / B, 0.0))
    return gamma, -C_A * eps, float(_analytic(eps, gamma, -C_A * eps)[0])


@functools.lru_cache(maxsize=None)
def _pitchfork_law(n_gamma: int):
    E, G, D = np.meshgrid(np.linspace(0, 0.12, 25), np.linspace(0, 0.3, 31), np.linspace(-0.3, 0.2, 11),
                          indexing="ij")
    e, g, d = E.ravel(), G.ravel(), D.ravel()
    w, grad = _analytic(e, g, d)
    samples = ForceSamples(e, g, d, w, grad, np.ones(e.size, bool),
                           {"geometry": {}, "model": MODEL, "design": "baseline"})
    return fit(samples, FitOptions(n_intervals=(8, n_gamma, 6), symmetric_in_gamma=True, occupancy_cells=None))


@pytest.fixture(scope="module")
def pitchfork_law():
    return _pitchfork_law(32)


def _reference(**change) -> dict:
    """The FE global-switching record the analytic potential would give (exact values)."""
    def state(eps):
        gamma, dbar, w = _rest(eps)
        return {"eps": eps, "gamma": gamma, "delta_bar": dbar, "w": w, "sigma": K_A * eps - 0.5 * A * gamma**2,
                "stable": True}

    low, high = state(EPS_LOW), state(EPS_HIGH)
    ref = {"format": FORMAT, "version": 1, "eps_low": EPS_LOW, "eps_high": EPS_HIGH, "eps_B1": E_C,
           "sigma_B1": K_A * E_C, "states": {"low": low, "high": high},
           "sheared_curve": [state(e) for e in REST_EPS], "work_bar": {"total": high["w"] - low["w"]},
           "reversible": True, "model": MODEL, "width_mm": 50.2, "height_mm": 50.2}
    ref.update(change)
    return ref


def test_the_law_reproduces_the_analytic_global_switch(pitchfork_law):
    cmp = compare_global(pitchfork_law, _reference())
    assert cmp["law_errors"] == [] and cmp["missing"] == []
    assert cmp["rest_state_rel_err"] < 2e-3 and cmp["switch_work_rel_err"] < 2e-3
    assert cmp["switch_force_rel_err"] < 0.02
    sheared = cmp["_law_curves"]["sheared"]
    assert min(sheared["eps"]) == pytest.approx(E_C, abs=3e-3)  # the sheared branch is followed down to B1
    states = {(r["state"], r["eps"], r["compared"]) for r in cmp["rest_states"]}
    assert ("sheared", 0.05, "gamma") in states and ("unbuckled", EPS_LOW, "delta_bar") in states


def test_the_laws_b1_converges_with_the_shear_knots():
    """A cubic spline cannot hold the quartic term B gamma^4/4 of a pitchfork: its curvature at
    gamma = 0 is biased by about B h^2/2 for shear knot spacing h, and B1 comes early by that over
    A. Halving h must cut the B1 error about fourfold (second order)."""
    errors = []
    for n_gamma in (16, 32):
        forces = {r["quantity"]: r for r in compare_global(_pitchfork_law(n_gamma), _reference())["switch_forces"]}
        assert forces["eps_B1"]["law_F_bar"] < E_C  # early, as the bias says
        errors.append(forces["eps_B1"]["rel_err"])
    h = 0.6 / 16
    assert errors[0] == pytest.approx(0.5 * B * h**2 / A / E_C, rel=0.3)
    assert 3.0 < errors[0] / errors[1] < 5.0


def test_a_wrong_reference_fails_each_comparison(pitchfork_law):
    ref = _reference(eps_B1=1.1 * E_C, sigma_B1=1.1 * K_A * E_C)
    ref["work_bar"] = {"total": 1.2 * ref["work_bar"]["total"]}
    ref["sheared_curve"][0] = {**ref["sheared_curve"][0], "gamma": 1.1 * ref["sheared_curve"][0]["gamma"]}
    cmp = compare_global(pitchfork_law, ref)
    assert cmp["rest_state_rel_err"] > 0.08 and cmp["switch_force_rel_err"] > 0.08
    assert cmp["switch_work_rel_err"] > 0.15


def test_a_law_without_b1_is_named_not_hidden(pitchfork_law):
    cmp = compare_global(pitchfork_law, _reference(eps_high=0.035, states={
        "low": _reference()["states"]["low"], "high": {"gamma": 0.1, "delta_bar": -0.035}}, sheared_curve=[]))
    assert any("no B1" in e for e in cmp["law_errors"])
    assert {r["quantity"]: r["law_F_bar"] for r in cmp["switch_forces"]} == {"eps_B1": None,
                                                                            "sigma_B1 = F_a/(mu L)": None}
    assert cmp["switch_force_rel_err"] is None


@pytest.mark.parametrize("change, match", [
    (lambda r: r.update(format="fe-landscape"), "not an FE global-switching record"),
    (lambda r: r.pop("sheared_curve"), "lacks"),
    (lambda r: r.update(model={**MODEL, "material": {"mu_MPa": 0.03, "nu": 0.48}}), "material.mu_MPa"),
    (lambda r: r.update(model={**MODEL, "mesh": {"options": {"order": 2}}}), "mesh.options"),
    (lambda r: r.update(model={**MODEL, "bc": "sliding"}), "bonded"),
])
def test_foreign_records_are_clear_errors(pitchfork_law, tmp_path, change, match):
    ref = _reference()
    change(ref)
    path = tmp_path / "global_switching.json"
    path.write_text(json.dumps(ref))
    with pytest.raises(ValueError, match=match):
        load_global_reference(path, pitchfork_law.metadata["model"])
    path.write_text("{not json")
    with pytest.raises(ValueError, match="cannot read"):
        load_global_reference(path, pitchfork_law.metadata["model"])


def test_the_report_validates_the_baseline_by_global_switching(pitchfork_law, tmp_path):
    law_path, ref_path = tmp_path / "law.json", tmp_path / "global_switching.json"
    k_fold = {"k": 5, "n": 100, "force_rms": [0.001, 0.002, 0.001], "force_max": [0.01, 0.05, 0.02], "n_above": 1,
              "threshold": 0.03, "worst": []}
    law = pitchfork_law
    ForceLaw(law.basis, law.coefficients, law.domain, law.symmetric_in_gamma, law.outside_stiffness,
             {**law.metadata, "k_fold_errors": k_fold}).save(law_path)
    ref_path.write_text(json.dumps(_reference()))
    result = run_report(["baseline"], tmp_path / "report", ReportOptions(repeats=1),
                        laws={"baseline": law_path}, global_reference=ref_path, log=lambda s: None)
    rec = result["designs"]["baseline"]
    assert set(REPORT_KEYS) <= set(rec) and set(GOALS) <= set(rec["passed"])
    assert rec["fe"]["validation"] == "global switching" and rec["fe"]["file"] == str(ref_path)
    assert rec["passed"]["rest_state_rel_err"] and rec["passed"]["switch_force_rel_err"]
    md = (tmp_path / "report" / "fit_report.md").read_text()
    assert "baseline: global switching" in md and "| B1 eps_B1 |" in md
    assert rec["k_fold"]["force_max_rel"] == 0.05 and "0.2 % / 5 % (1 of 100, 5 folds)" in md
    assert (tmp_path / "report" / "baseline_paths.png").stat().st_size > 10_000


def test_a_missing_global_record_is_reported_not_raised(pitchfork_law, tmp_path):
    law_path = tmp_path / "law.json"
    pitchfork_law.save(law_path)
    result = run_report(["baseline"], tmp_path / "report", laws={"baseline": law_path},
                        global_reference=tmp_path / "nowhere.json", log=lambda s: None)
    assert "python -m fe_surrogate global" in result["failed"]["baseline"] and result["designs"] == {}


def test_rest_states_are_compared_per_component():
    """Every component FE has (gamma, delta_bar, sigma) of every compared rest state, each against its own
    size, except a vanishing one (the shear of the unbuckled state), which is against its range."""
    from fe_surrogate.law.validation_spec import component_errors

    rows, worst, by_state = component_errors([
        {"state": "unbuckled", "eps": 0.03, "fe": {"gamma": 0.0, "delta_bar": -0.05, "sigma": 0.04},
         "law": {"gamma": 1e-4, "delta_bar": -0.051, "sigma": 0.04}},
        {"state": "sheared", "eps": 0.06, "fe": {"gamma": 0.2, "delta_bar": -0.1, "sigma": None},
         "law": {"gamma": 0.19, "delta_bar": -0.1, "sigma": 0.05}},
        {"state": "sheared", "eps": 0.08, "fe": {"gamma": 0.25, "delta_bar": -0.12}, "law": None}])
    assert [(r["state"], r["component"]) for r in rows] == [
        ("unbuckled", "gamma"), ("unbuckled", "delta_bar"), ("unbuckled", "sigma"), ("sheared", "gamma"),
        ("sheared", "delta_bar"), ("sheared", "gamma"), ("sheared", "delta_bar")]
    assert rows[0]["scale_kind"] == "range" and rows[0]["scale"] == pytest.approx(0.25)  # gamma: 0 .. 0.25
    assert rows[0]["rel_err"] == pytest.approx(1e-4 / 0.25) and rows[0]["abs_err"] == pytest.approx(1e-4)
    assert rows[1]["scale_kind"] == "|FE|" and rows[1]["rel_err"] == pytest.approx(0.02)
    assert rows[-1]["law"] is None and rows[-1]["rel_err"] is None
    assert worst == pytest.approx({"gamma": 0.05, "delta_bar": 0.02, "sigma": 0.0})
    assert [(s["state"], s["eps"], s["rel_err"]) for s in by_state] == [
        ("unbuckled", 0.03, pytest.approx(0.02)), ("sheared", 0.06, pytest.approx(0.05)), ("sheared", 0.08, None)]


def test_one_component_off_fails_its_goal_and_all_goals(pitchfork_law, tmp_path):
    """sigma of one sheared state 2 % off: the norm of the state's named coordinates does not see it,
    the per-component goal does, names the state, and all goals are not met."""
    from fe_surrogate.law.validation_global import global_record

    ref = _reference()
    ref["sheared_curve"][0] = {**ref["sheared_curve"][0], "sigma": 1.02 * ref["sheared_curve"][0]["sigma"]}
    rec = global_record(pitchfork_law, ref, tmp_path / "ref.json", ReportOptions(repeats=1, eval_calls=10))
    assert rec["rest_state_rel_err"] < 2e-3 and rec["passed"]["rest_state_rel_err"]
    assert rec["rest_state_component_rel_err"] == pytest.approx(0.02, abs=2e-3)
    assert not rec["passed"]["rest_state_component_rel_err"] and not rec["all_goals_met"]
    worst_state = max(rec["compared"]["rest_state_errors_by_state"], key=lambda s: s["rel_err"])
    assert (worst_state["state"], worst_state["eps"]) == ("sheared", REST_EPS[0])
    assert max(worst_state["components"], key=worst_state["components"].get) == "sigma"


def test_the_law_residual_at_an_fe_state_predicts_the_state_error(pitchfork_law):
    """At a state off the law's rest state by (dg, dd), the law's shear and hole forces there are its
    gradient in force units, and their Newton step on the law's Hessian is (-dg, -dd) to first order."""
    from fe_surrogate.fem.geometry import LatticeGeometry
    from fe_surrogate.law.validation_spec import law_residual

    eps, (dg, dd) = 0.06, (2e-3, -3e-3)
    gamma, dbar, _ = _rest(eps)
    r = law_residual(pitchfork_law, LatticeGeometry(**pitchfork_law.metadata["geometry"]), eps, gamma + dg, dbar + dd)
    assert r["shift_gamma"] == pytest.approx(-dg, rel=0.1) and r["shift_delta_bar"] == pytest.approx(-dd, rel=0.1)
    geo = LatticeGeometry()
    _, grad = _analytic(eps, gamma + dg, dbar + dd)
    assert r["F_n_bar"] == pytest.approx(grad[2] * geo.width / (2 * geo.r), rel=0.02) and r["F_n_bar"] < 0
    assert r["F_s_bar"] == pytest.approx(grad[1] * geo.width / geo.height, rel=0.05) and r["F_s_bar"] > 0
    assert r["k_delta_delta"] == pytest.approx(K_D, rel=0.02)
