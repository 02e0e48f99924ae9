"""Plane-strain Neo-Hookean law: derivatives, limits and error handling."""

import numpy as np
import pytest

from fe_surrogate.fem.material import InvertedElementError, NeoHookean
from fe_surrogate.numerics.newton import EvaluationError

MAT = NeoHookean()


def random_F(n, seed=0, amplitude=0.3):
    F = np.eye(2) + amplitude * np.random.default_rng(seed).standard_normal((n, 2, 2))
    return F[np.linalg.det(F) > 0.2]


def finite_difference(fun, F, h=1e-6):
    """d fun / dF by central differences, appended as two trailing axes."""
    out = np.zeros(np.shape(fun(F)) + (2, 2))
    for k in range(2):
        for l in range(2):
            dF = np.zeros((2, 2))
            dF[k, l] = h
            out[..., k, l] = (fun(F + dF) - fun(F - dF)) / (2 * h)
    return out


def test_stress_is_gradient_of_energy():
    F = random_F(20)
    P = MAT.first_piola(F)
    assert np.abs(P - finite_difference(MAT.energy_density, F)).max() <= 1e-8 * np.abs(P).max()


def test_tangent_is_gradient_of_stress_and_symmetric():
    F = random_F(20, seed=1)
    A = MAT.tangent(F)
    assert A.shape == F.shape[:1] + (2, 2, 2, 2)
    assert np.abs(A - finite_difference(MAT.first_piola, F)).max() <= 1e-8 * np.abs(A).max()
    np.testing.assert_array_equal(A, A.transpose(0, 3, 4, 1, 2))


def test_combined_evaluation_matches_separate_calls():
    F = random_F(10, seed=2)
    W, P, A = MAT.energy_stress_tangent(F)
    np.testing.assert_allclose(W, MAT.energy_density(F), rtol=1e-14)
    np.testing.assert_allclose(P, MAT.stress_and_tangent(F)[0], rtol=1e-14)
    np.testing.assert_allclose(A, MAT.tangent(F), rtol=1e-14)


def test_stress_free_reference_and_frame_indifference():
    I = np.eye(2)
    assert MAT.energy_density(I) == pytest.approx(0.0, abs=1e-16)
    np.testing.assert_allclose(MAT.first_piola(I), 0.0, atol=1e-16)
    F = random_F(10, seed=3)
    c, s = np.cos(0.7), np.sin(0.7)
    Q = np.array([[c, -s], [s, c]])
    np.testing.assert_allclose(MAT.energy_density(Q @ F), MAT.energy_density(F), rtol=1e-12, atol=1e-16)


def test_small_strain_limit_is_linear_plane_strain_elasticity():
    mat = NeoHookean(mu=0.5, nu=0.3)
    lam, mu = mat.lame_lambda, mat.mu
    assert lam == pytest.approx(2 * 0.5 * 0.3 / (1 - 0.6), rel=1e-15)
    d = np.eye(2)
    C = lam * np.einsum("ij,kl->ijkl", d, d) + mu * (np.einsum("ik,jl->ijkl", d, d) + np.einsum("il,jk->ijkl", d, d))
    np.testing.assert_allclose(mat.tangent(np.eye(2)), C, rtol=1e-14, atol=1e-15)
    # uniaxial in-plane stress (sigma_yy = 0) with plane strain: slope E' = E/(1 - nu^2)
    E = 2 * mu * (1 + 0.3)
    assert mat.youngs_modulus_plane_strain == pytest.approx(E / (1 - 0.3**2), rel=1e-14)
    e = 1e-7
    lateral = -lam / (lam + 2 * mu) * e  # sigma_yy = 0 in linear plane strain
    P = mat.first_piola(np.diag([1 + e, 1 + lateral]))
    assert P[0, 0] / e == pytest.approx(mat.youngs_modulus_plane_strain, rel=1e-6)
    assert abs(P[1, 1]) <= 1e-6 * abs(P[0, 0])


@pytest.mark.parametrize("F", [np.diag([1.0, -0.5]), np.zeros((2, 2)), np.array([[1.0, np.nan], [0.0, 1.0]])])
def test_non_positive_jacobian_raises(F):
    batch = np.stack([np.eye(2), F])
    for fun in (MAT.energy_density, MAT.first_piola, MAT.tangent):
        with pytest.raises(InvertedElementError, match="det F"):
            fun(batch)
    assert issubclass(InvertedElementError, EvaluationError)


@pytest.mark.parametrize("kwargs", [dict(mu=0.0), dict(mu=-1.0), dict(mu=np.inf), dict(nu=0.5), dict(nu=-1.0),
                                    dict(nu=np.nan)])
def test_invalid_parameters(kwargs):
    with pytest.raises(ValueError):
        NeoHookean(**kwargs)


def test_wrong_shape_raises():
    with pytest.raises(ValueError, match="shape"):
        MAT.energy_density(np.eye(3))
