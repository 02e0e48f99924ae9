"""The force-law report: law-side equilibria against an analytic potential, and the report
against direct FE on a coarse mesh with a small fitted law."""
from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from fe_surrogate.law.fit import FitOptions, ForceSamples, fit
from fe_surrogate.law.force_law import ForceLaw, OutOfDomainWarning
from fe_surrogate.law.pipeline import PipelineOptions, run_fit
from fe_surrogate.law.record import REPORT_KEYS
from fe_surrogate.law.report import run_report
from fe_surrogate.law.switching_law import law_eps_curve, law_state, law_switching, positive_work
from fe_surrogate.law.validation_local import compare
from fe_surrogate.law.validation_spec import GOALS, ReportOptions
from fe_surrogate.law.sampling import SamplingOptions
from fe_surrogate.fem.model import ModelSpec

# The analytic potential of crawler.robot.testing (written out here: the FE tests do not import the
# robot layer): w = k_a eps^2/2 + k_g gamma^2 (gamma - g1 eps)^2 + k_d (dbar + c_a eps - m gamma)^2/2.
# At fixed eps: rest states S = (0, -c_a eps) and E = (g1 eps, -c_a eps + m g1 eps); with gamma
# free a hole force f = dw/ddbar snaps S -> E at f = sqrt(3)/9 k_g (g1 eps)^3 / m and back at -f.
K_A, K_G, G1, K_D, M, C_A = 0.5, 3.0, 2.5, 0.1, 1.0, 1.0


def _analytic(eps, gamma, dbar):
    s, e = gamma - G1 * eps, dbar + C_A * eps - M * gamma
    w = 0.5 * K_A * eps**2 + K_G * gamma**2 * s**2 + 0.5 * K_D * e**2
    grad = np.stack([K_A * eps - 2 * G1 * K_G * gamma**2 * s + C_A * K_D * e,
                     2 * K_G * gamma * s * (2 * gamma - G1 * eps) - M * K_D * e, K_D * e], axis=-1)
    return w, grad


@pytest.fixture(scope="module")
def analytic_law() -> ForceLaw:
    E, G, D = np.meshgrid(np.linspace(0, 0.12, 13), np.linspace(-0.1, 0.3, 21), np.linspace(-0.4, 0.4, 21),
                          indexing="ij")
    e, g, d = E.ravel(), G.ravel(), D.ravel()
    w, grad = _analytic(e, g, d)
    samples = ForceSamples(e, g, d, w, grad, np.ones(e.size, bool), {"geometry": {}})
    return fit(samples, FitOptions(n_intervals=(6, 12, 12), symmetric_in_gamma=False, impose_origin=False,
                                   occupancy_cells=None))


def test_law_rest_states_and_switching_match_the_analytic_potential(analytic_law):
    eps = 0.06
    g_s = G1 * eps
    with warnings.catch_warnings():  # the paths run past the sampled box (flagged in "outside")
        warnings.simplefilter("ignore", OutOfDomainWarning)
        sw = law_switching(analytic_law, eps, (0.01, -0.05), (0.14, 0.1), ReportOptions())
    assert sw["outside_domain"]
    st = sw["states"]
    assert st["EP1"]["gamma"] == pytest.approx(0.0, abs=1e-5)
    assert st["EP1"]["delta_bar"] == pytest.approx(-C_A * eps, rel=1e-4)
    assert st["ES1"]["gamma"] == pytest.approx(g_s, rel=1e-4)
    assert st["ES1"]["delta_bar"] == pytest.approx(-C_A * eps + M * g_s, rel=1e-4)
    f_switch = math.sqrt(3) / 9 * K_G * g_s**3 / M
    assert st["NB1"]["f"] == pytest.approx(f_switch, rel=0.02)  # the fit's own error dominates
    assert st["NLP1"]["f"] == pytest.approx(-f_switch, rel=0.02)
    assert st["ES0"]["gamma"] > g_s and abs(st["EP0"]["gamma"]) < 0.5 * g_s  # the snaps land across
    # the positive works differ by the energy difference of the rest states (here zero: the wells are level)
    assert sw["work"]["forward"] - sw["work"]["return"] == pytest.approx(sw["work"]["energy_difference"], abs=2e-6)
    assert sw["work"]["forward"] == pytest.approx(K_G * g_s**4 / 16, rel=0.03)  # the barrier along the valley
    curve = law_eps_curve(analytic_law, law_state(analytic_law, eps, (0.14, 0.1)), 0.04, 0.08, 2e-3,
                          include=(0.045,))
    got = {round(p.eps, 9): p.gamma for p in curve}
    assert got[0.045] == pytest.approx(G1 * 0.045, rel=5e-3) and got[0.08] == pytest.approx(G1 * 0.08, rel=5e-3)


def test_rest_curve_crosses_unsampled_cells_flagged_and_stops_at_the_box():
    """A cell without samples on the rest path (the robot's sheared path at eps 0.09-0.1) is crossed,
    its states flagged outside; the box's edge ends the curve."""
    E, G, D = np.meshgrid(np.linspace(0, 0.12, 13), np.linspace(-0.1, 0.3, 21), np.linspace(-0.4, 0.4, 21),
                          indexing="ij")
    e, g, d = E.ravel(), G.ravel(), D.ravel()
    hole = (e > 0.065) & (e < 0.085)  # no samples in one slab of eps cells
    w, grad = _analytic(e[~hole], g[~hole], d[~hole])
    samples = ForceSamples(e[~hole], g[~hole], d[~hole], w, grad, np.ones(w.size, bool), {"geometry": {}})
    law = fit(samples, FitOptions(n_intervals=(6, 12, 12), symmetric_in_gamma=False, impose_origin=False,
                                  occupancy_cells=(12, 4, 4)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        curve = law_eps_curve(law, law_state(law, 0.06, (0.14, 0.1)), 0.04, 0.2, 2e-3, include=(0.09,))
    flagged = {round(p.eps, 9) for p in curve if p.outside}
    assert flagged and all(0.07 <= x < 0.09 for x in flagged)  # the two empty cells, eps 0.07 to 0.09
    got = {round(p.eps, 9): p for p in curve}
    assert got[0.09].gamma == pytest.approx(G1 * 0.09, rel=5e-3) and not got[0.09].outside
    assert max(got) <= 0.12  # the box ends it (eps_hi 0.2 lies beyond)


def test_positive_work_splits_at_sign_changes():
    d = np.array([0.0, 1.0, 2.0])
    f = np.array([1.0, -1.0, -1.0])
    fwd, ret = positive_work(d, f)
    assert fwd == pytest.approx(0.25) and ret == pytest.approx(1.25)
    assert positive_work(d[::-1], f[::-1]) == pytest.approx((ret, fwd))


def test_bad_options_and_designs_raise(tmp_path):
    with pytest.raises(ValueError, match="eps_samples"):
        ReportOptions(eps_samples=())
    with pytest.raises(ValueError, match="law_span"):
        ReportOptions(law_step=0.1, law_span=0.5)
    with pytest.raises(ValueError, match="unknown design"):
        run_report(["banana"], tmp_path)


# --------------------------------------------------------------------------- against FE (coarse)

SPEC = ModelSpec.default(bc="bonded", order=3, level=1, arc_factor=2)  # 2384 DOFs


@pytest.fixture(scope="module")
def coarse_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("law_report")
    sampling = SamplingOptions(eps_max=0.08, n_eps=5, delta_bar_range=(-0.5, 0.1), n_delta=7, gamma_max=0.2,
                               n_gamma=5, ds_max=0.6, workers=2)
    options = PipelineOptions(spec=SPEC, sampling=sampling, candidates=(("bspline3", 6),), check_eps=())
    asset = folder / "force_law_baseline.json"
    run_fit("baseline", out_dir=folder / "work", asset_path=asset, options=options, log=lambda s: None)
    out = folder / "report"
    opts = ReportOptions(eps_samples=(0.05, 0.06, 0.07), eps_active=0.06)
    result = run_report(["baseline"], out, opts, laws={"baseline": asset}, validation={"baseline": "local"},
                        log=lambda s: None)
    return ForceLaw.load(asset), out, result, opts


@pytest.mark.slow
def test_report_files_keys_and_loose_agreement(coarse_report):
    law, out, result, _ = coarse_report
    on_disk = json.loads((out / "fit_report.json").read_text())
    rec = on_disk["designs"]["baseline"]
    assert set(REPORT_KEYS) <= set(rec) and set(GOALS) <= set(rec["passed"])
    assert rec["fe"]["dofs"] == law.metadata["fe_mesh"]["dofs"] == 2384
    assert (out / "baseline_paths.png").stat().st_size > 10_000
    assert "| rest_state_rel_err |" in (out / "fit_report.md").read_text()
    # the comparison with a bare mj_step moved to `python -m crawler bench` (the FE layer imports no robot)
    assert rec["eval_us"] > 0 and "mj_step_us" not in rec and "crawler bench" in rec["step_comparison"]
    states = {r["state"] for r in rec["compared"]["rest_states"]}
    assert {"sheared", "symmetric", "EP1", "ES1"} <= states
    by_component = rec["rest_state_rel_err_by_component"]  # the norm's compared components among them
    assert by_component["sigma"] is not None  # the FE rest samples carry the compressive force
    assert max(by_component["gamma"], by_component["delta_bar"]) >= rec["rest_state_rel_err"]
    assert rec["rest_state_component_rel_err"] == max(by_component.values())
    assert {r["state"] for r in rec["compared"]["rest_state_components"]} == states
    assert {r["state"] for r in rec["compared"]["rest_state_errors_by_state"]} == states
    # a tiny grid: loose, but a sign or scale error of the law or the comparison would fail these.
    # NB1 (where d2w/dgamma2 = 0 at gamma = 0) is not resolved by a 0.05-spaced gamma grid (measured:
    # ~70 % off, as is the small forward work), so only the return (NLP1, its work) is asserted here.
    assert rec["rest_state_rel_err"] < 0.05
    by = {r["state"]: r for r in rec["compared"]["switch_forces"]}
    assert by["NLP1"]["rel_err"] < 0.2 and by["NB1"]["law_F_bar"] > 0 and by["NLP1"]["law_F_bar"] < 0
    work = {r["way"]: r for r in rec["compared"]["switch_work"]}
    assert work["return"]["rel_err"] < 0.3


@pytest.mark.slow
def test_a_scaled_law_fails_the_force_and_work_comparison(coarse_report):
    law, _, result, opts = coarse_report
    fe = result["designs"]["baseline"]["fe"]
    scaled = ForceLaw(law.basis, 2.0 * law.coefficients, law.domain, law.symmetric_in_gamma, law.outside_stiffness,
                      law.metadata)
    cmp = compare(scaled, fe, opts)
    assert cmp["rest_state_rel_err"] < 0.05  # uniform scaling keeps the equilibria...
    by = {r["state"]: r["rel_err"] for r in cmp["switch_forces"]}
    work = {r["way"]: r["rel_err"] for r in cmp["switch_work"]}
    assert by["NLP1"] > 0.6 and work["return"] > 0.6  # ...but doubles forces and work


@pytest.mark.slow
def test_the_symmetric_rest_record_is_the_local_records_symmetric_state(coarse_report):
    """`fe_symmetric_rest` (the baseline's EP1 without the switching study) lands on the state of the
    full local record and continues it to the same rest states; the baseline law's comparison with it
    gives per-component rows of the symmetric states."""
    from fe_surrogate.law.validation_local import compare_rest_curve, fe_symmetric_rest
    from fe_surrogate.studies.design import baseline_design

    law, _, result, opts = coarse_report
    full = result["designs"]["baseline"]["fe"]
    rest = fe_symmetric_rest(baseline_design(SPEC), SPEC, opts.eps_active, opts.eps_samples, full["half_angle_deg"], opts)
    for key in ("gamma", "delta_bar"):
        assert rest["states"]["EP1"][key] == pytest.approx(full["states"]["EP1"][key], abs=1e-7)
    assert rest["states"]["EP1"]["sigma"] > 0 and abs(rest["states"]["EP1"]["gamma"]) < 1e-8
    assert set(rest["symmetric_samples"]) == set(full["symmetric_samples"])
    for e, s in full["symmetric_samples"].items():
        assert rest["symmetric_samples"][e]["delta_bar"] == pytest.approx(s["delta_bar"], abs=1e-7)
    out, entries = {"rest_states": [], "law_errors": []}, []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        compare_rest_curve(law, rest, "symmetric", opts, out, entries)
    stable = [s for s in rest["symmetric_samples"].values() if s["stable"]]
    outside = out.get("fe_states_outside_domain", [])  # named, not compared: the small law has no samples there
    assert len(entries) + len(outside) == len(stable) and entries
    assert all(e["fe"]["sigma"] is not None and e["law"] is not None for e in entries)


def test_a_report_of_one_design_keeps_the_earlier_records_of_the_others(tmp_path):
    from fe_surrogate.law.report import _other_designs

    path = tmp_path / "fit_report.json"
    assert _other_designs(path, ["robot"], log=lambda s: None) == {}
    path.write_text('{"designs": {"baseline": {"all_goals_met": true}, "robot": {"all_goals_met": false}}}')
    assert _other_designs(path, ["robot"], log=lambda s: None) == {"baseline": {"all_goals_met": True}}
    path.write_text("{not json")
    notes = []
    assert _other_designs(path, ["robot"], log=notes.append) == {}
    assert "unreadable" in notes[0]


def test_the_fe_reference_is_reused_only_for_the_same_comparison(tmp_path, monkeypatch):
    import fe_surrogate.law.validation_local as lr
    from fe_surrogate.studies.design import baseline_design
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc="bonded", order=2, level=1, arc_factor=2)
    design, calls = baseline_design(spec), []

    def fake(design, spec, eps0, eps_values, half_angle, options, log):
        calls.append(eps0)
        return {"eps_active": eps0, "_curves": {"path": {"delta_bar": np.array([0.0, 0.1]), "F_bar": np.array([1.0, 2.0])}},
                "states": {"EP1": {"gamma": 0.0}}}

    monkeypatch.setattr(lr, "fe_reference", fake)
    path, opts = tmp_path / "baseline_fe_reference.json", lr.ReportOptions()
    first = lr._cached_fe_reference(path, design, spec, 0.06, (0.05, 0.08), 15.0, opts, lambda s: None)
    again = lr._cached_fe_reference(path, design, spec, 0.06, (0.05, 0.08), 15.0, opts, lambda s: None)
    assert calls == [0.06]
    np.testing.assert_array_equal(again["_curves"]["path"]["F_bar"], first["_curves"]["path"]["F_bar"])
    lr._cached_fe_reference(path, design, spec, 0.07, (0.05, 0.08), 15.0, opts, lambda s: None)
    assert calls == [0.06, 0.07]
    # a shipped record of the same comparison seeds an empty report folder (copied there, no FE) ...
    fresh = tmp_path / "fresh" / "baseline_fe_reference.json"
    seeded = lr._cached_fe_reference(fresh, design, spec, 0.07, (0.05, 0.08), 15.0, opts, lambda s: None, shipped=path)
    assert calls == [0.06, 0.07] and fresh.read_text() == path.read_text() and seeded["eps_active"] == 0.07
    # ... one of another comparison does not
    other = tmp_path / "other" / "baseline_fe_reference.json"
    lr._cached_fe_reference(other, design, spec, 0.06, (0.05, 0.08), 15.0, opts, lambda s: None, shipped=path)
    assert calls == [0.06, 0.07, 0.06]


def test_a_failing_fe_reference_is_reported_and_loses_no_other_design(tmp_path, monkeypatch):
    import fe_surrogate.law.report as report_module
    import fe_surrogate.law.validation_local as lr

    def failing(*args, **kwargs):
        raise RuntimeError("no limit point in delta on the return from ES1 (NDLP2)")

    monkeypatch.setattr(lr, "fe_reference", failing)
    monkeypatch.setattr(report_module, "shipped_local_reference", lambda *args, **kwargs: None)  # FE must run
    result = run_report(["robot"], tmp_path, log=lambda s: None)
    assert "NDLP2" in result["failed"]["robot"] and result["designs"] == {}
    assert "robot: not compared" in (tmp_path / "fit_report.md").read_text()
    assert json.loads((tmp_path / "fit_report.json").read_text())["failed"] == result["failed"]
