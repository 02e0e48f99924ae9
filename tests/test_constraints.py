"""Linear constraints by elimination: maps, reduced matrices, reactions, mirror, errors."""

import numpy as np
import pytest
import scipy.sparse as sp

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.constraints import ConstraintBuilder, ConstraintError
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import rectangle_mesh
from fe_surrogate.numerics.newton import NewtonOptions, solve_or_raise

MESH = rectangle_mesh(4.0, 3.0, 4, 3, 2)  # symmetric about x = 2
BOTTOM, TOP = MESH.node_sets["bottom"], MESH.node_sets["top"]
A_NODE, B_NODE = MESH.node_at((1.0, 1.5)), MESH.node_at((3.0, 1.5))
C_NODE, D_NODE = MESH.node_at((2.0, 2.0)), MESH.node_at((2.0, 1.0))


def rig_space(shear_controlled=True, with_combination=True):
    """Bottom fixed, top u_y = -u_a, top u_x = u_s, optional vertical opening of two centre-line nodes."""
    b = ConstraintBuilder(MESH.n_dofs)
    b.fix(np.concatenate([2 * BOTTOM, 2 * BOTTOM + 1]))
    b.tie(2 * TOP + 1, "u_a", controlled=True, scale=-1.0)
    b.tie(2 * TOP, "u_s", controlled=shear_controlled)
    if with_combination:
        b.combination([2 * C_NODE + 1, 2 * D_NODE + 1], [1.0, -1.0], "delta")
    return b.build()


def relaxed(asm, space, controls, q0=None):
    """Equilibrium q of the reduced problem at fixed controls (Newton)."""
    def fun(q):
        _, f, K = asm.linearize(space.expand(q, controls))
        return space.reduce(f), space.reduce_matrix(K)

    q0 = np.zeros(space.n_red) if q0 is None else q0
    return solve_or_raise(fun, q0, NewtonOptions(atol=1e-13, rtol=1e-12)).x


def test_expand_satisfies_every_constraint_and_reduce_is_its_transpose():
    space = rig_space()
    rng = np.random.default_rng(0)
    q = rng.standard_normal(space.n_red)
    controls = {"u_a": 0.3, "u_s": -0.2, "delta": 0.05}
    u = space.expand(q, controls)
    np.testing.assert_array_equal(u[2 * BOTTOM], 0.0)
    np.testing.assert_array_equal(u[2 * BOTTOM + 1], 0.0)
    np.testing.assert_allclose(u[2 * TOP + 1], -0.3, rtol=1e-15)
    np.testing.assert_allclose(u[2 * TOP], -0.2, rtol=1e-15)
    assert u[2 * C_NODE + 1] - u[2 * D_NODE + 1] == pytest.approx(0.05, rel=1e-14)
    f = rng.standard_normal(MESH.n_dofs)
    lin = space.expand(q, dict.fromkeys(controls, 0.0))
    assert space.reduce(f) @ q == pytest.approx(f @ lin, rel=1e-13)
    assert space.n_red == MESH.n_dofs - 2 * BOTTOM.size - 2 * TOP.size - 1


def test_free_tie_is_one_unknown():
    space = rig_space(shear_controlled=False, with_combination=False)
    m = space.master_index("u_s")
    q = np.zeros(space.n_red)
    q[m] = 0.4
    u = space.expand(q, {"u_a": 0.0})
    np.testing.assert_allclose(u[2 * TOP], 0.4)
    assert np.count_nonzero(u) == TOP.size
    f = np.random.default_rng(1).standard_normal(MESH.n_dofs)
    assert space.reaction("u_s", f) == pytest.approx(f[2 * TOP].sum(), rel=1e-13)
    assert space.reaction("u_s", f) == pytest.approx(space.reduce(f)[m], rel=1e-13)
    with pytest.raises(KeyError):
        space.master_index("u_a")


def test_reduce_matrix_matches_direct_product_and_caches_the_pattern():
    space = rig_space()
    asm = Assembler(MESH, NeoHookean())
    rng = np.random.default_rng(2)
    for seed in range(2):
        K = asm.tangent(0.02 * rng.standard_normal(MESH.n_dofs))
        Kr = space.reduce_matrix(K)
        direct = (space.T.T @ K @ space.T).toarray()
        np.testing.assert_allclose(Kr.toarray(), direct, rtol=0, atol=1e-13 * np.abs(direct).max())
        assert abs(Kr - Kr.T).max() == 0.0
    cached = space._product_cache
    space.reduce_matrix(K)
    assert space._product_cache is cached
    other = sp.random(MESH.n_dofs, MESH.n_dofs, density=0.05, random_state=3, format="csr")
    other = other + other.T
    np.testing.assert_allclose(space.reduce_matrix(other).toarray(), (space.T.T @ other @ space.T).toarray(),
                               atol=1e-13)


def test_reactions_are_derivatives_of_the_relaxed_energy():
    asm = Assembler(MESH, NeoHookean())
    space = rig_space()
    base = {"u_a": 0.25, "u_s": 0.15, "delta": -0.04}
    q = relaxed(asm, space, base)
    f = asm.internal_force(space.expand(q, base))
    h = 1e-4
    for name in base:
        energies = []
        for sign in (1, -1):
            c = dict(base, **{name: base[name] + sign * h})
            energies.append(asm.energy(space.expand(relaxed(asm, space, c, q), c)))
        dE = (energies[0] - energies[1]) / (2 * h)
        assert space.reaction(name, f) == pytest.approx(dE, rel=1e-6), name
    assert space.reaction("u_a", f) > 0.0  # compression needs a positive force


def test_reduced_mirror_commutes_with_the_full_mirror():
    node_perm = MESH.mirror_nodes()
    for space in (rig_space(True), rig_space(False)):
        perm, sign = space.reduced_mirror(node_perm)
        q = np.random.default_rng(4).standard_normal(space.n_red)
        zero = dict.fromkeys(space.controls, 0.0)
        u = space.expand(q, zero)
        Su = np.empty_like(u)
        Su[0::2], Su[1::2] = -u[2 * node_perm], u[2 * node_perm + 1]
        np.testing.assert_allclose(space.expand(sign * q[perm], zero), Su, atol=1e-14)
    assert rig_space(False).control_parities(node_perm) == {"u_a": 1, "delta": 1}
    assert rig_space(True).control_parities(node_perm)["u_s"] == -1
    free = rig_space(False)
    perm, sign = free.reduced_mirror(node_perm)
    assert sign[free.master_index("u_s")] == -1.0


def test_non_invariant_constraints_are_rejected():
    node_perm = MESH.mirror_nodes()
    b = ConstraintBuilder(MESH.n_dofs).fix([2 * A_NODE])
    with pytest.raises(ValueError, match="mirror"):
        b.build().reduced_mirror(node_perm)
    b = ConstraintBuilder(MESH.n_dofs).combination([2 * A_NODE + 1, 2 * C_NODE + 1], [1.0, 1.0], "c")
    with pytest.raises(ValueError, match="mirror"):
        b.build().reduced_mirror(node_perm)


def test_conflicts_give_clear_errors():
    n = MESH.n_dofs
    with pytest.raises(ConstraintError, match="already fixed or tied"):
        ConstraintBuilder(n).fix([0, 1]).tie([1, 2], "t", controlled=True).build()
    with pytest.raises(ConstraintError, match="already fixed or tied"):
        ConstraintBuilder(n).tie([1, 2], "s", True).tie([2, 3], "t", False).build()
    with pytest.raises(ConstraintError, match="no DOF can be eliminated"):
        ConstraintBuilder(n).fix([0]).tie([1, 2], "t", True).combination([0, 1], [1.0, 1.0], "c").build()
    with pytest.raises(ConstraintError, match="already used"):
        ConstraintBuilder(n).tie([1], "t", True).combination([3, 4], [1.0, 1.0], "t")
    with pytest.raises(ConstraintError, match="slave"):
        ConstraintBuilder(n).fix([5]).combination([5, 6], [1.0, 1.0], "c", slave=5).build()
    with pytest.raises(ConstraintError, match="not one of its DOFs"):
        ConstraintBuilder(n).combination([5, 6], [1.0, 1.0], "c", slave=7)
    with pytest.raises(ConstraintError, match="lie in"):
        ConstraintBuilder(n).fix([n])
    with pytest.raises(ConstraintError, match="repeated"):
        ConstraintBuilder(n).fix([3, 3])
    with pytest.raises(ConstraintError, match="coefficients"):
        ConstraintBuilder(n).combination([3, 4], [1.0], "c")
    with pytest.raises(ConstraintError, match="scale"):
        ConstraintBuilder(n).tie([3], "t", True, scale=0.0)
    space = rig_space()
    with pytest.raises(KeyError, match="missing"):
        space.expand(np.zeros(space.n_red), {"u_a": 0.0})


def test_combination_through_tied_dofs():
    """sum c_i u_i = mu with one term on a tie: the slave absorbs the tie's value."""
    b = ConstraintBuilder(MESH.n_dofs).tie([10, 12], "t", controlled=True, scale=2.0)
    b.combination([10, 20, 21], [1.0, 3.0, -1.0], "c")
    space = b.build()
    q = np.random.default_rng(5).standard_normal(space.n_red)
    u = space.expand(q, {"t": 0.5, "c": 0.7})
    assert u[10] == u[12] == pytest.approx(1.0)
    assert u[10] + 3.0 * u[20] - u[21] == pytest.approx(0.7, rel=1e-14)
