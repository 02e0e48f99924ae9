"""FE verification against exact and classical answers.

* patch tests on curved meshes (nonlinear and linearised);
* homogeneous plane-strain compression of a block against the analytic
  Neo-Hookean solution;
* Euler buckling of a clamped-clamped plane-strain strip against
  eps_cr = pi^2 h^2 / (3 L^2).
"""

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.sparse.linalg import spsolve

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.constraints import ConstraintBuilder
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.numerics.linalg import factorize
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import MeshOptions, lattice_mesh, rectangle_mesh
from fe_surrogate.numerics.newton import NewtonOptions, solve_or_raise

MAT = NeoHookean()
F0 = np.array([[1.08, 0.21], [-0.13, 0.87]])  # an arbitrary affine deformation, det > 0


def curved_block(order):
    mesh = rectangle_mesh(3.0, 2.0, 3, 3, order)
    x, y = mesh.nodes.T
    d = 0.15 * np.column_stack([np.sin(np.pi * x / 3) * np.sin(np.pi * y / 2), np.sin(2 * x) * y * (2 - y)])
    return mesh.perturbed(d)


def affine(mesh, F):
    return (mesh.nodes @ (F - np.eye(2)).T).ravel()


def boundary_nodes(mesh):
    sets = [mesh.node_sets[k] for k in ("bottom", "top", "left", "right")] + [h.nodes for h in mesh.holes]
    return np.unique(np.concatenate(sets))


@pytest.mark.parametrize("mesh", [curved_block(2), curved_block(3),
                                  lattice_mesh(LatticeGeometry(), MeshOptions.refinement(1, order=3))],
                         ids=["block-Q2", "block-Q3", "lattice-Q3"])
def test_nonlinear_patch_test(mesh):
    """An affine field is an exact equilibrium: zero force at interior nodes, energy W(F0) x area."""
    asm = Assembler(mesh, MAT)
    u = affine(mesh, F0)
    f = asm.internal_force(u).reshape(-1, 2)
    interior = np.setdiff1d(np.arange(mesh.n_nodes), boundary_nodes(mesh))
    assert interior.size > 0
    scale = np.abs(f).max()
    assert np.abs(f[interior]).max() <= 1e-12 * scale
    assert asm.energy(u) == pytest.approx(float(MAT.energy_density(F0)) * mesh.area(), rel=1e-12)
    np.testing.assert_allclose(asm.deformation_gradient(u), np.broadcast_to(F0, (mesh.n_elements, asm.n_gauss, 2, 2)),
                               atol=1e-13)


@pytest.mark.parametrize("order", [2, 3])
def test_linear_patch_test(order):
    """Linearised problem with affine boundary values reproduces the affine field exactly."""
    mesh = curved_block(order)
    asm = Assembler(mesh, MAT)
    K = asm.tangent(np.zeros(mesh.n_dofs))
    exact = affine(mesh, np.eye(2) + 1e-3 * (F0 - np.eye(2)))
    nodes = boundary_nodes(mesh)
    fixed = np.concatenate([2 * nodes, 2 * nodes + 1])
    space = ConstraintBuilder(mesh.n_dofs).fix(fixed).build()
    g = np.zeros(mesh.n_dofs)
    g[fixed] = exact[fixed]
    q = spsolve(space.reduce_matrix(K).tocsc(), -space.reduce(K @ g))
    np.testing.assert_allclose(space.expand(q, {}) + g, exact, rtol=0, atol=1e-12 * np.abs(exact).max())


def test_homogeneous_plane_strain_compression():
    """Block 10 x 8 mm, sliding top and bottom, sides free: compare with the 1-D analytic solution."""
    W, H, u_a = 10.0, 8.0, 1.6  # 20 % compression
    mesh = rectangle_mesh(W, H, 3, 2, 2)
    asm = Assembler(mesh, MAT)
    bottom, top = mesh.node_sets["bottom"], mesh.node_sets["top"]
    corner = mesh.node_at((0.0, 0.0))
    space = (ConstraintBuilder(mesh.n_dofs).fix(2 * bottom + 1).fix([2 * corner])
             .tie(2 * top + 1, "u_a", controlled=True, scale=-1.0).build())
    q = np.zeros(space.n_red)
    for value in np.linspace(0.0, u_a, 5)[1:]:
        controls = {"u_a": value}

        def fun(q):
            _, f, K = asm.linearize(space.expand(q, controls))
            return space.reduce(f), space.reduce_matrix(K)

        q = solve_or_raise(fun, q, NewtonOptions(atol=1e-14, rtol=1e-13)).x
    u = space.expand(q, controls)
    lam, mu = MAT.lame_lambda, MAT.mu
    l2 = 1.0 - u_a / H

    def p11(l1):
        return mu * l1 + (lam * np.log(l1 * l2) - mu) / l1

    l1 = brentq(p11, 1.0, 2.0, xtol=1e-15)
    p22 = mu * l2 + (lam * np.log(l1 * l2) - mu) / l2
    right = mesh.node_at((W, 0.0))
    assert 1.0 + u[2 * right] / W == pytest.approx(l1, rel=1e-8)
    F = asm.deformation_gradient(u)
    np.testing.assert_allclose(F, np.broadcast_to(np.diag([l1, l2]), F.shape), atol=1e-8)
    force = space.reaction("u_a", asm.internal_force(u))
    assert force == pytest.approx(-p22 * W, rel=1e-8)
    assert force > 0.0


def euler_critical_strain(slenderness, h=1.0, elements_across=2):
    """Compression u_a/L at which the clamped-clamped strip's tangent first turns indefinite."""
    L = slenderness * h
    mesh = rectangle_mesh(h, L, elements_across, int(round(slenderness * elements_across / 2)), 3)
    asm = Assembler(mesh, MAT)
    bottom, top = mesh.node_sets["bottom"], mesh.node_sets["top"]
    space = (ConstraintBuilder(mesh.n_dofs).fix(np.concatenate([2 * bottom, 2 * bottom + 1, 2 * top]))
             .tie(2 * top + 1, "u_a", controlled=True, scale=-1.0).build())
    K0 = asm.tangent(np.zeros(mesh.n_dofs))
    unit = spsolve(space.reduce_matrix(K0).tocsc(), -space.reduce(K0 @ space.G["u_a"]))  # linear, per mm
    guess = {}

    def negative_eigenvalues(eps):
        controls = {"u_a": eps * L}

        def fun(q):
            _, f, K = asm.linearize(space.expand(q, controls))
            return space.reduce(f), space.reduce_matrix(K)

        nearest = min(guess, key=lambda e: abs(e - eps)) if guess else None
        q0 = unit * eps * L if nearest is None else guess[nearest] * (eps / nearest)
        result = solve_or_raise(fun, q0, NewtonOptions(atol=1e-13, rtol=1e-11))
        guess[eps] = result.x
        n_neg = result.factorization.n_negative
        assert n_neg is not None
        return n_neg

    classical = np.pi**2 * h**2 / (3 * L**2)
    lo, hi = 0.5 * classical, None
    assert negative_eigenvalues(lo) == 0
    eps = lo
    while hi is None:
        eps += 0.1 * classical
        if negative_eigenvalues(eps) > 0:
            hi = eps
        else:
            lo = eps
    while hi - lo > 1e-4 * classical:
        mid = 0.5 * (lo + hi)
        if negative_eigenvalues(mid) > 0:
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi), classical


def test_euler_buckling_of_a_clamped_strip():
    """L/h = 20, 4 x 40 Q3 elements: within 0.5 % of pi^2 h^2/(3 L^2).

    Measured: +0.05 % on this mesh; about -0.15 % mesh-converged (8-10
    elements across), the finite-strain/shear correction of order (h/L)^2.
    """
    eps_cr, classical = euler_critical_strain(20, elements_across=4)
    assert eps_cr == pytest.approx(classical, rel=5e-3)


@pytest.mark.slow
def test_euler_buckling_approaches_the_classical_value():
    """The deviation from the classical value shrinks with slenderness, roughly as (h/L)^2.

    Measured with 8 elements across: -0.75 % (L/h = 10), -0.12 % (20), -0.034 % (40).
    """
    deviation = [abs(e / c - 1.0) for e, c in (euler_critical_strain(s, elements_across=8) for s in (10, 20, 40))]
    assert deviation[0] > 3 * deviation[1] > 9 * deviation[2]
    assert deviation[0] < 0.015 and deviation[-1] < 1e-3
