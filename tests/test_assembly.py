"""Assembler: energy, internal force and tangent are consistent derivatives."""

import numpy as np
import pytest

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.material import InvertedElementError, NeoHookean
from fe_surrogate.fem.mesh import rectangle_mesh

MAT = NeoHookean()


def curved_mesh(order, nx=3, ny=2):
    """A 3 x 2 mm block whose nodes (edge midside nodes included) follow a smooth non-affine map."""
    mesh = rectangle_mesh(3.0, 2.0, nx, ny, order)
    x, y = mesh.nodes.T
    d = 0.12 * np.column_stack([np.sin(np.pi * x / 3.0) * np.sin(np.pi * y / 2.0), np.sin(2.0 * x) * y * (2.0 - y)])
    return mesh.perturbed(d)


def random_state(mesh, seed, amplitude=0.03):
    return amplitude * np.random.default_rng(seed).standard_normal(mesh.n_dofs)


@pytest.mark.parametrize("order", [2, 3])
def test_force_and_tangent_match_finite_differences(order):
    mesh = curved_mesh(order)
    asm = Assembler(mesh, MAT)
    u = random_state(mesh, order)
    d = np.random.default_rng(10 + order).standard_normal(mesh.n_dofs)
    h = 1e-6
    energy, f, K = asm.linearize(u)
    dE = (asm.energy(u + h * d) - asm.energy(u - h * d)) / (2 * h)
    assert f @ d == pytest.approx(dE, rel=1e-7)
    df = (asm.internal_force(u + h * d) - asm.internal_force(u - h * d)) / (2 * h)
    assert np.abs(K @ d - df).max() <= 1e-7 * np.abs(df).max()
    assert energy == pytest.approx(asm.energy(u), rel=1e-14)
    np.testing.assert_allclose(f, asm.internal_force(u), rtol=0, atol=1e-14 * np.abs(f).max())


def test_tangent_symmetric_with_fixed_pattern():
    mesh = curved_mesh(3)
    asm = Assembler(mesh, MAT)
    K1 = asm.tangent(random_state(mesh, 1))
    K2 = asm.tangent(random_state(mesh, 2))
    assert abs(K1 - K1.T).max() == 0.0
    assert np.shares_memory(K1.indices, K2.indices) and np.shares_memory(K1.indptr, K2.indptr)
    assert K1.has_canonical_format and K1.nnz == asm.nnz


def test_rigid_motions_are_stress_free():
    mesh = curved_mesh(3)
    asm = Assembler(mesh, MAT)
    X = mesh.nodes
    translation = np.tile([0.7, -1.3], mesh.n_nodes)
    c, s = np.cos(0.9), np.sin(0.9)
    rotation = ((X @ np.array([[c, -s], [s, c]]).T) - X + np.array([0.2, 0.5])).ravel()
    scale = MAT.mu * asm.area  # N: energy of a unit strain
    for u in (translation, rotation):
        assert abs(asm.energy(u)) <= 1e-13 * scale
        assert np.abs(asm.internal_force(u)).max() <= 1e-13 * scale
        assert asm.min_jacobian(u) == pytest.approx(1.0, abs=1e-13)


def test_area_and_quadrature_points():
    mesh = curved_mesh(2)
    asm = Assembler(mesh, MAT)
    assert asm.area == pytest.approx(6.0, rel=1e-12)  # the perturbation keeps the outline straight
    assert asm.quadrature_points.shape == (mesh.n_elements, 9, 2)
    assert asm.deformation_gradient(np.zeros(mesh.n_dofs)).shape == (mesh.n_elements, 9, 2, 2)


def test_inverted_state_and_bad_input_raise():
    mesh = rectangle_mesh(1.0, 1.0, 2, 2, 2)
    asm = Assembler(mesh, MAT)
    flip = np.zeros(mesh.n_dofs)
    flip[0::2] = -2.0 * mesh.nodes[:, 0]  # x -> -x: det F = -1
    assert asm.min_jacobian(flip) == pytest.approx(-1.0)
    with pytest.raises(InvertedElementError):
        asm.linearize(flip)
    with pytest.raises(ValueError, match="shape"):
        asm.energy(np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        asm.energy(np.full(mesh.n_dofs, np.nan))
    with pytest.raises(ValueError, match="quadrature"):
        Assembler(mesh, MAT, quadrature=0)
