"""The cusp of passive nudging: B1 locus against the symmetric-mode nudge amplitude.

Default test: the Werner-Spence Jacobian on the order-2, level-1 mesh. Slow
tests (CI runs them): the cusp on the order-3, level-1 mesh (2.4k DOFs; its
symmetric branch folds just above eps = 0.0502, so the nudge mode is taken at
eps = 0.06), mesh independence of the cusp as hole closure (order 3, levels 2 and 3) and the
landscapes of nudged lattices just below and above the cusp.
"""

import json

import numpy as np
import pytest

from fe_surrogate.continuation.critical import CriticalOptions, pitchfork_system
from fe_surrogate.studies.cusp import CuspOptions, run_cusp
from fe_surrogate.studies.landscape import LandscapeOptions, Tracer, first_critical_point, trace_fundamental
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.studies.nudge import Nudge, NudgeFamily

HOLE_DIAMETER = 2 * 5.46  # mm

# Golden values of the small case (order 3, level 1, mode at eps = 0.06), from run_cusp.
GOLDEN_SMALL = {"eta_cusp": 2.76535, "hole_closure_mm": -0.136727, "eps_cusp": 0.0466286}


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("cusp")
    spec = ModelSpec.default(order=3, level=1, arc_factor=2)
    result = run_cusp(spec, CuspOptions(mode_eps=0.06, past_cusp=False), out)
    return result, out


@pytest.mark.slow  # the small-mesh cusp locus is continued (about 50 s on 2 cores)
def test_outputs(small):
    result, out = small
    for name in ("cusp.json", "cusp.png", "locus.npz", "locus.json", "nudge.npz", "nudge.json"):
        assert (out / name).is_file(), name
    saved = json.loads((out / "cusp.json").read_text())
    for key in ("eta_cusp", "hole_closure_mm", "hole_closure_pct", "eps_cusp", "sigma_cusp", "mesh", "locus"):
        assert key in saved
    assert saved["mesh"]["dofs"] == 2384 and saved["mesh"]["order"] == 3
    nudge = Nudge.load(out / "nudge")
    assert nudge.eta == pytest.approx(result["eta_cusp"], rel=1e-15)
    assert nudge.closure_mm == pytest.approx(result["hole_closure_mm"], rel=1e-12)


@pytest.mark.slow  # the small-mesh cusp locus is continued (about 50 s on 2 cores)
def test_locus_starts_at_the_baseline_b1_and_stays_symmetric(small):
    result, _ = small
    locus = result["locus"]
    assert locus["eta"][0] == 0.0
    assert locus["eps"][0] == pytest.approx(result["baseline_B1"]["eps"], abs=1e-9)
    assert locus["sigma"][0] == pytest.approx(result["baseline_B1"]["sigma"], abs=1e-9)
    assert np.abs(locus["gamma"]).max() < 1e-9  # critical states in the mirror-symmetric subspace
    pct = 100 * np.array(locus["nudge_closure_mm"]) / HOLE_DIAMETER
    np.testing.assert_allclose(locus["nudge_closure_pct"], pct, rtol=1e-12)


@pytest.mark.slow  # the small-mesh cusp locus is continued (about 50 s on 2 cores)
def test_cusp_is_a_bracketed_turn_of_the_locus(small):
    result, _ = small
    eta, eps = np.array(result["locus"]["eta"]), np.array(result["locus"]["eps"])
    cusp = result["cusp"]
    assert cusp["converged"]
    assert eta.max() <= result["eta_cusp"] * (1 + 1e-9)
    lo, hi = cusp["bracket_eta"]
    assert max(lo, hi) < result["eta_cusp"]  # eta rises then falls across the bracket
    k = int(np.argmax(eta))
    assert np.all(np.diff(eta[:k + 1]) > 0) and np.all(np.diff(eta[k:]) < 0)
    assert eps[0] < result["eps_cusp"] < eps[-1]  # B1 moves up to meet B2
    assert result["locus_stop_reason"] == "past the cusp"
    assert result["hole_closure_mm"] < 0  # the nudge squashes the central hole
    assert result["hole_closure_pct"] == pytest.approx(100 * result["hole_closure_mm"] / HOLE_DIAMETER, rel=1e-12)


@pytest.mark.slow  # the small-mesh cusp locus is continued (about 50 s on 2 cores)
def test_golden_small_case(small):
    result, _ = small
    assert result["eta_cusp"] == pytest.approx(GOLDEN_SMALL["eta_cusp"], rel=2e-5)
    assert result["hole_closure_mm"] == pytest.approx(GOLDEN_SMALL["hole_closure_mm"], rel=2e-5)
    assert result["eps_cusp"] == pytest.approx(GOLDEN_SMALL["eps_cusp"], abs=2e-6)


def test_fe_werner_spence_jacobian_matches_finite_differences():
    model = LatticeModel(ModelSpec.default(order=2, level=1, arc_factor=2))
    opts = LandscapeOptions(eps_max=0.06, homotopy_eps=0.06, sheared_samples=(0.06,), symmetric_samples=(0.06,))
    fundamental, problem = trace_fundamental(Tracer(model, opts, lambda s: None))
    b1 = first_critical_point(fundamental)
    mode = Nudge.from_displacement("fundamental", problem.displacement(fundamental.x[-1], fundamental.lam[-1]),
                                   model.mesh)
    family = NudgeFamily(model, mode.field)
    system, y0 = pitchfork_system(family, b1, 0.0, CriticalOptions(eta_scale=1 / np.abs(mode.field).max()))
    eta = 1.0
    G, jac, G_eta = system.linearize(y0, eta)
    rng = np.random.default_rng(3)
    d = rng.standard_normal(y0.size) * np.concatenate([np.full(y0.size - 1, 1e-2), [1.0]])
    d[system.n_x:-1] *= 1e-2 / np.abs(y0[system.n_x:-1]).max()
    h = 1e-5
    fd = (system.residual(y0 + h * d, eta) - system.residual(y0 - h * d, eta)) / (2 * h)
    assert np.abs(jac @ d - fd).max() <= 1e-8 * np.abs(fd).max()
    k = 1e-2  # eta differences of the residual: two geometries, a larger step is more accurate
    fd_eta = (system.residual(y0, eta + k) - system.residual(y0, eta - k)) / (2 * k)
    assert np.abs(G_eta - fd_eta).max() <= 1e-7 * np.abs(fd_eta).max()


# ------------------------------------------------------------------------------------- slow


@pytest.fixture(scope="module")
def default_mesh_cusp(tmp_path_factory):
    out = tmp_path_factory.mktemp("cusp_l2")
    return run_cusp(ModelSpec.default(order=3, level=2, arc_factor=2), CuspOptions(past_cusp=False), out), out


@pytest.mark.slow
def test_cusp_hole_closure_is_mesh_independent(default_mesh_cusp, tmp_path):
    fine = run_cusp(ModelSpec.default(order=3, level=3, arc_factor=2), CuspOptions(past_cusp=False), tmp_path)
    coarse, _ = default_mesh_cusp
    assert fine["hole_closure_mm"] == pytest.approx(coarse["hole_closure_mm"], rel=0.02)
    # eta itself is not mesh independent: the unit-norm field's amplitude grows ~ sqrt(#nodes)
    assert fine["eta_cusp"] / coarse["eta_cusp"] > 1.2


@pytest.mark.slow
@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_landscape_just_below_and_above_the_cusp(default_mesh_cusp, factor):
    """Below the cusp the natural path still meets B1 and B2 (sheared modes); above it the
    natural path is the symmetric mode: no critical point up to eps = 0.08, stable, hole
    squashed (the sheared branches are then isolated from it)."""
    spec = ModelSpec.default(order=3, level=2, arc_factor=2)
    base = LatticeModel(spec)
    nudge = Nudge.load(default_mesh_cusp[1] / "nudge")
    model = LatticeModel(spec, mesh=nudge.with_eta(factor * nudge.eta).apply(base.mesh))
    opts = LandscapeOptions(eps_max=0.08, homotopy_eps=0.08, sheared_samples=(0.0502,),
                            symmetric_samples=(0.0502,))
    fundamental, problem = trace_fundamental(Tracer(model, opts, lambda s: None))
    critical = [p for p in fundamental.special_points if p.kind in ("bp", "fold")]
    (at_mode_eps,) = [p for p in fundamental.points("target") if abs(p.lam - 0.0502 * model.height) < 1e-9]
    closure = problem.readouts(at_mode_eps.x, at_mode_eps.lam)["hole_closure_mm"]
    if factor < 1:  # B1 and B2, both sheared-mode pitchforks, the path unstable between them
        assert [p.kind for p in critical] == ["bp", "bp"]
        assert all(problem.symmetry_of(p.null_vector) == "antisymmetric" for p in critical)
        assert fundamental.n_negative.max() == 1
    else:
        assert not critical and fundamental.stop_reason in ("lam_max", "contact")
        assert np.all(fundamental.n_negative == 0)
        assert closure < -1.5  # the symmetric mode (-2.53 mm on the baseline's isolated branch)

