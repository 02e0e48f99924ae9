"""Stress tests of the FE lattice and its continuation (issue 7), on the coarse mesh
ModelSpec.default(order=2, level=1, arc_factor=2): degenerate geometry gives clear errors;
steps far too large, reversal, and starting at B1 stay on one continuous sheet (step angle,
energy and the work-energy identity int F_a du_a = Delta E checked)."""

import math
from dataclasses import replace

import numpy as np
import pytest

from fe_surrogate.continuation import ContinuationOptions, continuation, switch_branch
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.numerics.newton import NewtonOptions

COARSE = ModelSpec.default(order=2, level=1, arc_factor=2)


@pytest.mark.parametrize("kwargs, match", [
    (dict(r=0.0), "r = 0"), (dict(r=-1.0), "positive"), (dict(a=-12.55), "positive"), (dict(a=0.0), "positive"),
    (dict(r=6.275), "touch"), (dict(r=7.0), "touch"), (dict(r=math.nan), "finite"), (dict(a=math.inf), "finite"),
    (dict(n_cols=0), "n_cols"), (dict(n_rows=-3), "n_rows"), (dict(n_cols=2.0), "n_cols"), (dict(r="5"), "real"),
    (dict(half_holes="yes"), "half_holes"),
])  # fmt: skip
def test_degenerate_geometry_raises_clearly(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LatticeGeometry(**kwargs)


@pytest.mark.timeout(120)
def test_nearly_touching_holes_mesh_without_inverted_elements():
    """Ligament 1e-3 of the spacing: the mesh is valid (positive Jacobians) or refused clearly."""
    geometry = LatticeGeometry(r=0.4995 * 12.55)
    try:
        model = LatticeModel(replace(COARSE, geometry=geometry))
    except ValueError as exc:
        assert "ligament" in str(exc) or "invert" in str(exc) or "touch" in str(exc)
        return
    assert model.mesh.element_jacobian_min() > 0.0 and np.isfinite(model.mesh.nodes).all()


@pytest.fixture(scope="module")
def coarse():
    model = LatticeModel(COARSE)
    H, force_scale = model.height, model.spec.material.mu * model.width
    newton = NewtonOptions(atol=1e-9 * force_scale, rtol=0.0, xtol=1e-9, max_iter=12, max_backtracks=4)
    base = ContinuationOptions(ds=0.1, ds_min=1e-6, ds_max=0.4, max_steps=300, lam_min=0.0, lam_max=0.06 * H,
                               newton=newton, targets=(0.02 * H, 0.04 * H))
    problem = model.problem("u_a", LatticeState({"u_a": 0.0}), symmetric=True)
    fundamental = continuation(problem, model.zero_state(), 0.0, base)
    return model, base, problem, fundamental


def _energy_at(branch, lam):
    return float(branch.monitor["energy"][np.flatnonzero(branch.lam == lam)[0]])




@pytest.mark.timeout(120)
def test_huge_steps_on_the_fundamental_path_land_on_the_same_sheet(coarse):
    """ds up to 50 mm RMS (the whole path in a few steps): the targets carry the same energy as
    the fine trace, every step's secant angle is within the guard, B1 is still found."""
    model, base, problem, fine = coarse
    big = continuation(problem, model.zero_state(), 0.0, replace(base, ds=20.0, ds_max=50.0))
    assert big.stop_reason == "lam_max" and len(big) < len(fine)
    for target in base.targets:
        assert _energy_at(big, target) == pytest.approx(_energy_at(fine, target), rel=1e-8)
    z = np.column_stack([big.x * np.sqrt(problem.inner_weights), big.lam])
    d = np.diff(z, axis=0)
    cos = np.sum(d[1:] * d[:-1], axis=1) / np.linalg.norm(d[1:], axis=1) / np.linalg.norm(d[:-1], axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < base.max_step_angle_deg
    b1_fine, b1_big = fine.points("bp")[0], big.points("bp")[0]
    assert b1_big.lam == pytest.approx(b1_fine.lam, rel=1e-6)
    assert np.all(np.diff(big.lam) > 0) and np.all(np.diff(big.monitor["energy"]) > 0)


@pytest.mark.timeout(120)
def test_reversed_fundamental_path_retraces_energy_and_state(coarse):
    model, base, problem, fine = coarse
    top = fine.lam[-1]
    back = continuation(problem, fine.x[-1], top, replace(base, ds=-0.1))
    assert back.stop_reason == "lam_min" and back.lam[-1] == 0.0
    for target in base.targets:
        i, j = np.flatnonzero(fine.lam == target)[0], np.flatnonzero(back.lam == target)[0]
        assert back.monitor["energy"][j] == pytest.approx(fine.monitor["energy"][i], rel=1e-9)
        assert np.linalg.norm(back.x[j] - fine.x[i]) < 1e-6 * np.linalg.norm(fine.x[i])
    assert np.abs(back.x[-1]).max() < 1e-8  # back to the undeformed state
    assert back.monitor["energy"][-1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.timeout(120)
def test_switching_at_b1_gives_mirror_sheared_sheets_with_equal_energy(coarse):
    """B1 of the coarse mesh: both half-branches shear opposite ways with equal energies, each
    a continuous sheet (energy increasing with u_a, work of F_a = energy change)."""
    model, base, problem, fine = coarse
    b1 = fine.points("bp")[0]
    assert b1.n_negative_before == 0 and b1.n_negative_after == 1
    free = problem.with_parameter("u_a", problem.state, symmetric=False)
    a, b = switch_branch(free, b1, replace(base, targets=(0.058 * model.height,)))
    ga, gb = a.monitor["gamma"][-1], b.monitor["gamma"][-1]
    assert ga * gb < 0 and abs(ga + gb) < 1e-8 and abs(ga) > 1e-3
    assert a.monitor["energy"][-1] == pytest.approx(b.monitor["energy"][-1], rel=1e-10)
    for branch in (a, b):
        energy, lam = branch.monitor["energy"], branch.lam
        assert np.all(np.diff(lam) > 0) and np.all(np.diff(energy) > 0)
        force = branch.monitor["sigma"] * model.width * model.spec.material.mu  # F_a (N/mm)
        work = np.sum(0.5 * (force[1:] + force[:-1]) * np.diff(lam))
        assert work == pytest.approx(energy[-1] - energy[0], rel=2e-3)  # trapezoid on few points
