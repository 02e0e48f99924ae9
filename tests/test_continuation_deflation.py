"""Deflation finds all roots of polynomial systems from one initial guess."""

import itertools

import numpy as np
import pytest

from fe_surrogate.continuation import deflated_newton, find_solutions
from fe_surrogate.continuation.deflation import deflation_factor


class Cubic:
    """R = (x - 1)(x + 2)(x - 3) - lam: at lam = 0 roots 1, -2, 3."""

    def residual(self, x, lam):
        return (x - 1) * (x + 2) * (x - 3) - lam

    def linearize(self, x, lam):
        d = (x + 2) * (x - 3) + (x - 1) * (x - 3) + (x - 1) * (x + 2)
        return self.residual(x, lam), np.diag(d), -np.ones(1)


class Quartic2D:
    """x^2 - 1 = 0, y^2 - 4 = 0 (+ lam): four roots (+-1, +-2); project keeps x = y/2 (symmetric)."""

    def residual(self, z, lam):
        return np.array([z[0] ** 2 - 1.0, z[1] ** 2 - 4.0]) + lam

    def linearize(self, z, lam):
        return self.residual(z, lam), np.diag(2 * z), np.ones(2)


def as_set(solutions, decimals=8):
    return {tuple(np.round(s, decimals)) for s in solutions}


def test_cubic_all_roots_from_one_guess():
    found = find_solutions(Cubic(), np.array([0.5]), 0.0, max_solutions=5)
    assert len(found) == 3
    np.testing.assert_allclose(sorted(s[0] for s in found), [-2.0, 1.0, 3.0], atol=1e-10)


def test_2d_all_four_roots_distinct():
    found = find_solutions(Quartic2D(), np.array([0.3, 0.7]), 0.0, max_solutions=10)
    assert as_set(found) == set(itertools.product((-1.0, 1.0), (-2.0, 2.0)))
    assert len(found) == 4


def test_projection_restricts_to_subspace():
    problem = Quartic2D()
    # updates restricted to the line y = 2x: only (1, 2) and (-1, -2) are reachable
    direction = np.array([1.0, 2.0]) / np.sqrt(5.0)
    problem.project = lambda dz: (dz @ direction) * direction
    found = find_solutions(problem, np.array([0.2, 0.4]), 0.0, max_solutions=10)
    assert as_set(found) == {(1.0, 2.0), (-1.0, -2.0)}


def test_deflated_newton_avoids_known_root():
    res = deflated_newton(Cubic(), np.array([1.1]), 0.0, known=[np.array([1.0])])
    assert res.converged and abs(res.x[0] - 1.0) > 0.5
    assert abs(Cubic().residual(res.x, 0.0)[0]) < 1e-10


def test_deflation_factor_matches_sherman_morrison():
    # tau d must equal the Newton step of the deflated residual G = M R, computed densely
    rng = np.random.default_rng(1)
    x, d = rng.normal(size=3), rng.normal(size=3)
    known = [rng.normal(size=3), rng.normal(size=3)]
    M = lambda y: np.prod([np.linalg.norm(y - k) ** -2 + 1.0 for k in known])
    h = 1e-6
    grad_M = np.array([(M(x + h * e) - M(x - h * e)) / (2 * h) for e in np.eye(3)])
    J = rng.normal(size=(3, 3))
    R = -J @ d  # so that d is the undeflated Newton step
    JG = M(x) * J + np.outer(R, grad_M)
    deflated_step = np.linalg.solve(JG, -M(x) * R)
    tau = deflation_factor(x, d, known, power=2.0, shift=1.0)
    np.testing.assert_allclose(tau * d, deflated_step, rtol=1e-7)


def test_bad_arguments():
    with pytest.raises(ValueError, match="coincides"):
        deflated_newton(Cubic(), np.array([1.0]), 0.0, known=[np.array([1.0])])
    with pytest.raises(ValueError, match="max_solutions"):
        find_solutions(Cubic(), np.array([0.0]), 0.0, max_solutions=0)
