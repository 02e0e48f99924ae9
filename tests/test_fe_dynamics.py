"""FE dynamics: consistent mass, eigen-solves against analytic and converged references, Guyan
reduction against the FE modes and the law, the Rayleigh fit (fe_surrogate.dynamics)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg as sla

from fe_surrogate.dynamics.elastomer import Elastomer, rayleigh_pair, rayleigh_ratio
from fe_surrogate.dynamics.mass import RobotScale, area_mass_matrix
from fe_surrogate.dynamics.modes import free_vibration, reduced_modes
from fe_surrogate.dynamics.reduction import guyan_basis
from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import rectangle_mesh
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.law.force_law import ASSETS_DIR

MODES = ASSETS_DIR / "fe" / "modes" / "modes.json"


@pytest.fixture(scope="module")
def model():
    return LatticeModel(ModelSpec.default(bc="bonded"))


def test_consistent_mass_integrates_to_the_lattice_mass(model):
    """Rigid-body patch test: e^T M e is rho depth times the area for a rigid translation e in x or y,
    with no x-y coupling; the area is the block minus 12 full-hole equivalents."""
    A = area_mass_matrix(model.assembler)
    g = LatticeGeometry()
    area = g.width * g.height - 12 * math.pi * g.r**2
    for component in (0, 1):
        e = np.zeros(A.shape[0])
        e[component::2] = 1.0
        assert e @ (A @ e) == pytest.approx(model.assembler.area, rel=1e-12)
        assert e @ (A @ e) == pytest.approx(area, rel=1e-5)  # the cubic walls interpolate the circles
    ex, ey = np.zeros(A.shape[0]), np.zeros(A.shape[0])
    ex[0::2], ey[1::2] = 1.0, 1.0
    assert abs(ex @ (A @ ey)) < 1e-12 * area
    scale = RobotScale(2.5, 0.1)
    assert scale.mass(ex @ (A @ ex), 1070.0) == pytest.approx(1070.0 * model.assembler.area * 1e-6 * 2.5**2 * 0.1, rel=1e-12)


def test_shear_layer_eigenfrequency_is_analytic():
    """A layer held at its base, every u_y held: u_x(y, t) obeys the 1-D shear wave equation, so the
    lowest mode is f = sqrt(mu / rho) / (4 H) exactly (quarter wave)."""
    H, W, rho = 10.0, 4.0, 1070.0
    mesh = rectangle_mesh(W, H, 1, 4, order=3)
    material = NeoHookean()
    asm = Assembler(mesh, material)
    scale = RobotScale(1.0, 1.0)
    K = scale.stiffness(asm.tangent(np.zeros(mesh.n_dofs))).toarray()
    M = scale.mass(area_mass_matrix(asm), rho).toarray()
    bottom = np.asarray(mesh.node_sets["bottom"])
    free = np.setdiff1d(np.arange(0, mesh.n_dofs, 2), 2 * bottom)
    w2 = sla.eigh(K[np.ix_(free, free)], M[np.ix_(free, free)], eigvals_only=True)
    f = np.sqrt(w2[:2]) / (2 * np.pi)
    c = math.sqrt(material.mu * 1e6 / rho)
    expected = np.array([1, 3]) * c / (4 * H * 1e-3)
    assert f == pytest.approx(expected, rel=1e-4)


def _unstrained_modes(level: int, top_mass: float = 0.32):
    model = LatticeModel(ModelSpec.default(bc="bonded", level=level))
    scale = RobotScale()
    u = np.zeros(model.mesh.n_dofs)
    K = scale.stiffness(model.assembler.tangent(u))
    M = scale.mass(area_mass_matrix(model.assembler), Elastomer().density)
    basis = guyan_basis(model, K)
    bc = model.boundary(shear="free")
    return model, K, M, basis, free_vibration(bc.space, bc.u_s_dof, K, M, top_mass, basis, 4)


@pytest.mark.slow  # about 3 minutes: the level-4 mesh has ~50k DOFs
def test_lowest_frequencies_converge_under_mesh_refinement():
    """The first two modes of the unstrained lattice (robot masses) move by < 2 % from the default
    mesh (level 2 of the arc_factor-3 family) to its next refinement (level 4: levels must keep
    arc_factor * level even)."""
    f2 = _unstrained_modes(2)[-1].hz[:2]
    f4 = _unstrained_modes(4)[-1].hz[:2]
    assert np.max(np.abs(f2 / f4 - 1)) < 0.02


def test_guyan_model_reproduces_the_shear_mode_it_was_built_from(model):
    """The reduced (u_s, delta) model (u_a held) from Phi reproduces the FE shear mode, and its
    stiffness is the Schur complement: Phi^T K Phi = the static condensation of K."""
    _, K, M, basis, res = _unstrained_modes(2)
    i = res.first("shear")
    assert i == 0
    M_r, K_r = basis.project(M), basis.project(K)
    M2 = M_r[1:, 1:].copy()
    M2[0, 0] += 0.32
    w, _ = reduced_modes(M2, K_r[1:, 1:])
    assert w[0] == pytest.approx(res.omega[i], rel=0.01)
    assert w[0] >= res.omega[i] * (1 - 1e-9)  # Rayleigh-Ritz: an upper bound
    # Phi^T K Phi has no relaxed-DOF residue: K Phi is zero on the relaxed DOFs.
    space = model.boundary(shear="controlled", opening="spread", opening_mode="control").space
    assert np.linalg.norm(space.reduce(K @ basis.phi)) < 1e-8 * np.linalg.norm(K @ basis.phi)


def test_rayleigh_pair_gives_the_loss_model_at_both_modes():
    el = Elastomer()
    w = np.array([2 * np.pi * 1.0, 2 * np.pi * 15.0])
    frac = np.array([0.55, 1.0])
    alpha, beta = rayleigh_pair(w, el.damping_ratio, frac)
    assert rayleigh_ratio(alpha, beta, w, frac) == pytest.approx([el.damping_ratio] * 2, rel=1e-12)
    with pytest.raises(ValueError, match="omegas"):
        rayleigh_pair([1.0, 1.0], 0.05)
    with pytest.raises(ValueError, match="loss_factor"):
        Elastomer(loss_factor=-0.1)
    with pytest.raises(ValueError, match="density"):
        Elastomer(density=0.0)


@pytest.fixture(scope="module")
def asset():
    return json.loads(MODES.read_text())


def test_shipped_modes_asset_checks(asset):
    """The shipped study: every stance stable, K_r = law Hessian within 5 % (Frobenius; at the robot's
    sheared stance the law's opening stiffness is 10 % off), each stance has a shear and a hole-opening mode, the Guyan (u_s, delta) model bounds the FE shear mode within 4 %
    and the Rayleigh pair gives the loss model's ratio at both fitted modes."""
    zeta = asset["elastomer"]["damping_ratio"]
    for design in ("robot", "baseline"):
        for s in asset["designs"][design]["states"]:
            assert s["state"]["n_negative"] == 0
            assert s["reduced"]["K_vs_law_rel_diff"] < 0.05, (design, s["state"]["name"])
            modes = s["modes"]
            i_s, i_h = s["lowest"]["shear"], s["lowest"]["hole_opening"]
            assert modes[i_s]["kind"] == "shear" and modes[i_h]["kind"] == "hole opening"
            # Rayleigh-Ritz on the static shapes: an upper bound, within 4 % for the shear mode (the
            # hole mode is not: its FE mode carries internal cell motion, see sim_parameters)
            assert modes[i_s]["hz"] <= s["guyan_us_delta_hz"][0] <= 1.04 * modes[i_s]["hz"]
            assert modes[i_s]["damping_ratio"] == pytest.approx(zeta, rel=1e-9)
            assert modes[i_h]["damping_ratio"] == pytest.approx(zeta, rel=1e-9)


@pytest.mark.slow
def test_guyan_stiffness_equals_the_law_hessian_at_the_robot_rest_state():
    """Live: the robot design's symmetric rest state EP1 at eps = 0.06, reached by FE continuation;
    Phi^T K_t Phi against the shipped law's Hessian, within 3 % (the law's fit error)."""
    from fe_surrogate.dynamics.reduction import law_stiffness
    from fe_surrogate.dynamics.stance import reach_stance
    from fe_surrogate.dynamics.study import stance_targets
    from fe_surrogate.law.force_law import ForceLaw
    from fe_surrogate.law.pipeline import design_by_name

    spec = ModelSpec.default(bc="bonded")
    design = design_by_name("robot", spec)
    m = design.model(spec)
    target = stance_targets("robot")[0]
    state = reach_stance(m, target, symmetric_spine=False)
    assert state.n_negative == 0
    scale = RobotScale()
    K = scale.stiffness(m.assembler.tangent(state.u))
    K_r = guyan_basis(m, K).project(K)
    law = ForceLaw.load(ASSETS_DIR / "force_law_robot.json")
    K_law = law_stiffness(law, target.eps, state.gamma, state.delta_bar, spec.geometry, scale, spec.material.mu * 1e6)
    assert np.linalg.norm(K_r - K_law) / np.linalg.norm(K_law) < 0.03
