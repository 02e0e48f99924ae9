"""Global switching of the baseline lattice (bonded) at the global gait's compressions, on a coarse mesh:
work = strain-energy change, the sheared state is the landscape's own sheared branch, clear errors."""
import json

import numpy as np
import pytest

from fe_surrogate.studies.global_switching import FILENAME, GlobalSwitchingOptions, global_switching
from fe_surrogate.studies.landscape import (LandscapeOptions, Tracer, first_critical_point, samples_at, trace_fundamental,
                                    trace_sheared)
from fe_surrogate.fem.model import LatticeModel, ModelSpec

SMALL = dict(order=3, level=1, arc_factor=2)
EPS_LOW, EPS_HIGH = 0.03, 0.0845


@pytest.mark.parametrize("kw", [dict(eps_low=0.05, eps_high=0.04), dict(eps_low=0.0), dict(eps_high=0.3),
                                dict(half_angle_deg=90.0), dict(ds=1.0, ds_max=0.5), dict(convergence_rtol=1.0),
                                dict(rest_eps=(0.09,)), dict(rest_eps=(0.02,)), dict(rest_eps=(float("nan"),))])
def test_options_rejected(kw):
    with pytest.raises(ValueError):
        GlobalSwitchingOptions(**kw)


def test_needs_bonded_bcs():
    with pytest.raises(ValueError, match="bonded"):
        global_switching(LatticeModel(ModelSpec.default(bc="sliding", **SMALL)), GlobalSwitchingOptions(),
                         lambda s: None)


def test_eps_low_past_b1_is_a_clear_error():
    model = LatticeModel(ModelSpec.default(bc="bonded", **SMALL))
    with pytest.raises(ValueError, match="eps_low = 0.045 must lie below B1"):
        global_switching(model, GlobalSwitchingOptions(eps_low=0.045, eps_high=0.05, rest_eps=()), lambda s: None)


def test_rest_strains_before_b1_are_a_clear_error():
    model = LatticeModel(ModelSpec.default(bc="bonded", **SMALL))
    with pytest.raises(ValueError, match=r"rest_eps \(0.035, 0.06\) must lie past B1"):
        global_switching(model, GlobalSwitchingOptions(rest_eps=(0.06, 0.035)), lambda s: None)


def test_work_equals_the_strain_energy_change():
    model = LatticeModel(ModelSpec.default(bc="bonded", **SMALL))
    run = global_switching(model, GlobalSwitchingOptions(eps_low=EPS_LOW, eps_high=EPS_HIGH), lambda s: None)
    assert run["mismatch"] < 1e-5  # docs/physics.md, energy checks
    fundamental, sheared = run["pieces"]["fundamental"], run["pieces"]["sheared"]
    assert fundamental.u[-1] == sheared.u[0] == pytest.approx(run["eps_B1"] * model.height, rel=1e-12)
    assert fundamental.u[0] == pytest.approx(EPS_LOW * model.height, rel=1e-12)
    assert sheared.u[-1] == pytest.approx(EPS_HIGH * model.height, rel=1e-12)
    states = run["states"]
    assert run["work"]["total"] == pytest.approx(states["high"]["energy_J_per_m"] - states["low"]["energy_J_per_m"],
                                                 rel=1e-5)
    assert run["work"]["fundamental"] > 0 and run["work"]["sheared"] > 0
    assert states["high"]["gamma"] > 0.1 and run["reversible"]


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """The CLI's record on the coarse mesh (both resolutions: the halved-step check)."""
    from fe_surrogate.cli import main

    out = tmp_path_factory.mktemp("global")
    assert main(["global", "--eps-low", str(EPS_LOW), "--eps-high", str(EPS_HIGH), "--out", str(out),
                 "--order", "3", "--level", "1", "--arc-factor", "2"]) == 0
    return json.loads((out / FILENAME).read_text())


@pytest.mark.slow
def test_record_converges_with_halved_steps(record):
    checks = record["checks"]
    assert checks["work_vs_energy_rel_mismatch"] < 1e-5  # docs/physics.md, energy checks
    assert record["work_bar"]["total"] == pytest.approx(record["energy_change_bar"], rel=1e-5)
    assert checks["converged"] and max(checks["halved_step_rel_change"].values()) < 1e-3
    assert record["reversible"] and checks["monotonic_in_eps"]
    assert record["model"]["bc"] == "bonded" and record["model"]["mesh"]["dofs"] < 3000
    scale = record["energy_scale_N"]
    assert scale == pytest.approx(0.024 * 50.2**2, rel=1e-12)
    assert record["work_J_per_m"]["total"] == pytest.approx(record["work_bar"]["total"] * scale, rel=1e-12)


@pytest.mark.slow
def test_end_states_are_the_landscapes_own_branches(record):
    """An independent landscape trace (other steps and end strain) sampled at both compressions."""
    model = LatticeModel(ModelSpec.default(bc="bonded", **SMALL))
    rest_eps = GlobalSwitchingOptions().rest_eps
    tracer = Tracer(model, LandscapeOptions(eps_max=0.1, sheared_samples=(*rest_eps, EPS_HIGH),
                                            symmetric_samples=(EPS_LOW,), homotopy_eps=0.1), lambda s: None)
    fundamental, problem = trace_fundamental(tracer)
    b1 = first_critical_point(fundamental)
    sheared = trace_sheared(tracer, problem, b1)["sheared_pos"]
    low = samples_at(fundamental, problem, (EPS_LOW,), model.height)[f"{EPS_LOW:g}"]
    on_sheared = samples_at(sheared, problem.with_parameter("u_a", problem.state, symmetric=False),
                            (*rest_eps, EPS_HIGH), model.height)
    high = on_sheared[f"{EPS_HIGH:g}"]
    assert record["eps_B1"] == pytest.approx(b1.lam / model.height, rel=1e-6)
    got_low, got_high = record["states"]["low"], record["states"]["high"]
    assert got_low["gamma"] == pytest.approx(0.0, abs=1e-12) and got_low["stable"]
    assert got_high["gamma"] > 0.1 and got_high["stable"]
    assert record["stride_gamma"] == pytest.approx(got_high["gamma"] - got_low["gamma"], rel=1e-12)
    for got, want in ((got_low, low), (got_high, high)):
        assert got["gamma"] == pytest.approx(want["gamma"], abs=1e-8)
        assert got["sigma"] == pytest.approx(want["sigma"], rel=1e-7)
        assert got["energy_J_per_m"] == pytest.approx(want["energy"], rel=1e-7)
        assert got["hole_closure_mm"] == pytest.approx(want["hole_closure_mm"], abs=1e-7)
    curve = record["sheared_curve"]
    assert [c["eps"] for c in curve] == pytest.approx(rest_eps, abs=1e-12)
    for got in curve:
        want = on_sheared[f"{got['eps']:g}"]
        assert got["stable"] and got["gamma"] == pytest.approx(want["gamma"], abs=1e-8)
        assert got["energy_J_per_m"] == pytest.approx(want["energy"], rel=1e-7)
    gammas = [c["gamma"] for c in curve] + [got_high["gamma"]]
    assert np.all(np.diff(gammas) > 0) and gammas[0] > 0  # the sheared branch opens with compression
    assert got_high["delta_bar"] < got_low["delta_bar"] < 0  # compression squashes the hole
    assert np.isfinite(got_high["w"]) and got_high["w"] > got_low["w"] > 0
