"""Lattice boundary conditions, opening functionals and their reactions."""

import numpy as np
import pytest
from scipy.sparse.linalg import spsolve

from fe_surrogate.fem import bcs
from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import MeshOptions, lattice_mesh
from fe_surrogate.numerics.newton import NewtonOptions, solve_or_raise

GEO = LatticeGeometry()
MESH = lattice_mesh(GEO, MeshOptions.refinement(1, order=3))
ASM = Assembler(MESH, NeoHookean())
CENTRE = np.array([2 * GEO.a, 2 * GEO.a])


def relaxed(bc, controls, loads=None, q0=None):
    """Equilibrium q at fixed controls and external loads {name: amplitude} (Newton)."""
    space = bc.space
    f_ext = sum((amp * bc.loads[name] for name, amp in (loads or {}).items()), np.zeros(MESH.n_dofs))

    def fun(q):
        _, f, K = ASM.linearize(space.expand(q, controls))
        return space.reduce(f - f_ext), space.reduce_matrix(K)

    if q0 is None:  # linear-elastic predictor from the reference state
        K0 = ASM.tangent(np.zeros(MESH.n_dofs))
        g = space.expand(np.zeros(space.n_red), controls)
        q0 = spsolve(space.reduce_matrix(K0).tocsc(), space.reduce(f_ext - K0 @ g))
    return solve_or_raise(fun, q0, NewtonOptions(atol=1e-12, rtol=1e-12)).x


def fd_reactions(bc, base, h=1e-3):
    """(reactions, central-difference derivatives of the relaxed energy) for every control."""
    space = bc.space
    q = relaxed(bc, base)
    f = ASM.internal_force(space.expand(q, base))
    out = {}
    for name in base:
        e = []
        for sign in (1, -1):
            c = dict(base, **{name: base[name] + sign * h})
            e.append(ASM.energy(space.expand(relaxed(bc, c, q0=q), c)))
        out[name] = (space.reaction(name, f), (e[0] - e[1]) / (2 * h))
    return out


def test_node_sets_and_sliding_constraints():
    bc = bcs.sliding(MESH)
    T, G = bc.space.T, bc.space.G
    bottom, top = MESH.node_sets["bottom"], MESH.node_sets["top"]
    np.testing.assert_allclose(MESH.nodes[bottom, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(MESH.nodes[top, 1], GEO.height, atol=1e-12)
    rows = np.diff(T.indptr)
    assert np.all(rows[2 * bottom + 1] == 0) and np.all(rows[2 * top + 1] == 0)
    mid_bottom = MESH.node_at((GEO.width / 2, 0.0))
    assert rows[2 * mid_bottom] == 0 and np.count_nonzero(rows[2 * bottom] == 0) == 1
    np.testing.assert_array_equal(G["u_a"][2 * top + 1], -1.0)
    assert np.count_nonzero(G["u_a"]) == top.size
    assert bc.u_s_dof == 2 * MESH.node_at((GEO.width / 2, GEO.height))
    assert bc.space.controls == ("u_a",)


def test_bonded_constraints():
    top, bottom = MESH.node_sets["top"], MESH.node_sets["bottom"]
    free = bcs.bonded(MESH)
    rows = np.diff(free.space.T.indptr)
    assert np.all(rows[2 * bottom] == 0) and np.all(rows[2 * bottom + 1] == 0)
    m = free.space.master_index("u_s")
    np.testing.assert_array_equal(free.space.T[2 * top].toarray()[:, m], 1.0)
    ctrl = bcs.bonded(MESH, "controlled")
    assert ctrl.space.controls == ("u_a", "u_s") and ctrl.space.n_red == free.space.n_red - 1
    np.testing.assert_array_equal(ctrl.space.G["u_s"][2 * top], 1.0)
    with pytest.raises(ValueError, match="shear"):
        bcs.bonded(MESH, "sideways")


def test_point_opening_uses_the_central_hole_poles():
    op = bcs.point_opening(MESH)
    np.testing.assert_allclose(MESH.nodes[op.top_node], CENTRE + [0.0, GEO.r], atol=1e-9)
    np.testing.assert_allclose(MESH.nodes[op.bottom_node], CENTRE - [0.0, GEO.r], atol=1e-9)
    u = np.zeros(MESH.n_dofs)
    u[2 * op.top_node + 1], u[2 * op.bottom_node + 1] = 0.3, -0.1
    assert op.value(u) == pytest.approx(0.4)
    assert op.load_vector(MESH.n_dofs) @ u == pytest.approx(0.4)


@pytest.mark.parametrize("half_angle", [40.0, 20.0, 7.0])
def test_spread_opening_weights(half_angle):
    op = bcs.spread_opening(MESH, half_angle)
    nodes = (op.dofs - 1) // 2
    xy = MESH.nodes[nodes] - CENTRE
    upper = xy[:, 1] > 0
    assert op.coeffs[upper].sum() == pytest.approx(1.0, rel=1e-13)
    assert op.coeffs[~upper].sum() == pytest.approx(-1.0, rel=1e-13)
    # a uniform load on a symmetric arc has its resultant on the centre line
    assert op.coeffs[upper] @ xy[upper, 0] == pytest.approx(0.0, abs=1e-12)
    # the nodes lie on the arcs (up to one element edge beyond their ends)
    angle = np.degrees(np.abs(np.arctan2(np.abs(xy[:, 1]), xy[:, 0]) - np.pi / 2))
    assert angle.max() < half_angle + 90.0 / MeshOptions.refinement(1).n_arc + 1e-9


def test_spread_opening_tends_to_the_point_opening():
    """As the arcs shrink the weights concentrate on the poles, linearly in the half-angle."""
    point = bcs.point_opening(MESH)
    x, y = (MESH.nodes - CENTRE).T
    u = np.zeros(MESH.n_dofs)
    u[1::2] = 0.05 * y + 0.02 * np.cos(0.3 * x) * y**2 + 0.01 * x
    deviation, errors = [], []
    for half_angle in (2.0, 1.0, 0.5):
        spread = bcs.spread_opening(MESH, half_angle)
        assert spread.top_node == point.top_node and spread.bottom_node == point.bottom_node
        pole = spread.coeffs[spread.dofs == point.dofs[0]][0]
        deviation.append(1.0 - pole)
        errors.append(abs(spread.value(u) - point.value(u)))
    ratios = np.array(deviation[:-1]) / np.array(deviation[1:])
    np.testing.assert_allclose(ratios, 2.0, rtol=0.05)
    assert errors[0] > errors[1] > errors[2] and errors[2] < 0.3 * errors[0]
    with pytest.raises(ValueError, match="half_angle"):
        bcs.spread_opening(MESH, 95.0)


def test_sliding_reactions_are_energy_derivatives():
    bc = bcs.sliding(MESH, opening=bcs.point_opening(MESH))
    checks = fd_reactions(bc, {"u_a": 1.0, "delta": 0.3})
    for name, (reaction, derivative) in checks.items():
        assert reaction == pytest.approx(derivative, rel=1e-5), name
    assert checks["u_a"][0] > 0.0 and checks["delta"][0] > 0.0


def test_bonded_reactions_are_energy_derivatives():
    bc = bcs.bonded(MESH, "controlled", opening=bcs.spread_opening(MESH, 20.0))
    checks = fd_reactions(bc, {"u_a": 1.0, "u_s": 0.5, "delta": -0.2})
    for name, (reaction, derivative) in checks.items():
        assert reaction == pytest.approx(derivative, rel=1e-5), name
    assert checks["u_a"][0] > 0.0


def test_force_control_reproduces_displacement_control():
    opening = bcs.spread_opening(MESH, 20.0)
    ctrl = bcs.sliding(MESH, opening=opening)
    q = relaxed(ctrl, {"u_a": 1.0, "delta": 0.3})
    u_ctrl = ctrl.space.expand(q, {"u_a": 1.0, "delta": 0.3})
    F_n = ctrl.space.reaction("delta", ASM.internal_force(u_ctrl))
    load = bcs.sliding(MESH, opening=opening, opening_mode="load")
    assert load.opening_loads == ("F_n",) and load.space.controls == ("u_a",)
    u_load = load.space.expand(relaxed(load, {"u_a": 1.0}, {"F_n": F_n}), {"u_a": 1.0})
    assert load.opening_value(u_load) == pytest.approx(0.3, rel=1e-8)
    np.testing.assert_allclose(u_load, u_ctrl, atol=1e-8)
    assert load.central_hole_distance_change(u_load) == pytest.approx(bcs.point_opening(MESH).value(u_load))


def test_lattice_bcs_are_mirror_invariant():
    node_perm = MESH.mirror_nodes()
    for bc in (bcs.sliding(MESH, opening=bcs.spread_opening(MESH, 20.0)), bcs.bonded(MESH),
               bcs.bonded(MESH, "controlled", opening=bcs.point_opening(MESH))):
        perm, sign = bc.space.reduced_mirror(node_perm)
        assert np.array_equal(np.sort(perm), np.arange(bc.space.n_red))
        assert bc.space.control_parities(node_perm).get("delta", 1) == 1
