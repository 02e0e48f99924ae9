"""Newton: quadratic convergence, projection, cut-back, failure reports."""

import dataclasses

import numpy as np
import pytest

from fe_surrogate.newton import EvaluationError, NewtonError, NewtonOptions, newton, solve_or_raise


def rosen_like(x):
    """R = (x0^2 - 2, x0 x1 - 1): root (sqrt 2, 1/sqrt 2) from x0 > 0."""
    R = np.array([x[0] ** 2 - 2.0, x[0] * x[1] - 1.0])
    J = np.array([[2 * x[0], 0.0], [x[1], x[0]]])
    return R, J


def test_quadratic_convergence():
    res = newton(rosen_like, np.array([1.0, 1.0]), NewtonOptions(atol=1e-14, rtol=0.0, xtol=1e-12))
    assert res.converged
    np.testing.assert_allclose(res.x, [np.sqrt(2), 1 / np.sqrt(2)], rtol=1e-14)
    r = np.array([h[0] for h in res.history])
    r = r[r > 1e-13]  # above roundoff
    # quadratic: r_{k+1} <= C r_k^2 once in the asymptotic regime
    ratios = r[2:] / r[1:-1] ** 2
    assert np.all(ratios < 2.0), ratios
    assert res.iterations <= 7
    # inertia-bearing factorization at the solution (J is not symmetric here -> None)
    assert res.factorization.n == 2


def test_both_criteria_required():
    # R tiny already at x0 but the step is not: a flat residual R = 1e-12 (x - 3).
    fun = lambda x: (1e-12 * (x - 3.0), np.array([[1e-12]]))
    res = newton(fun, np.array([0.0]), NewtonOptions(atol=1e-10, rtol=0.0, xtol=1e-10))
    assert res.converged and abs(res.x[0] - 3.0) < 1e-12
    assert res.iterations == 2  # first step moves by 3 (not converged), second is tiny


def test_projection_keeps_subspace_and_tests_projected_step():
    # R = grad of V = (x0^2 + x1^2)^2/4 - (x0 + x1) ... symmetric solutions on x0 = x1
    def fun(x):
        r2 = x @ x
        R = r2 * x - 1.0 + 0.5 * np.array([x[1] - x[0], x[0] - x[1]])
        J = r2 * np.eye(2) + 2 * np.outer(x, x) + 0.5 * np.array([[-1, 1], [1, -1]])
        return R, J

    project = lambda dx: np.full(2, dx.mean())
    res = newton(fun, np.array([0.3, 0.3]), project=project)
    assert res.converged
    assert res.x[0] == res.x[1]
    np.testing.assert_allclose(res.x, 0.5 ** (1 / 3), rtol=1e-12)  # 2 a^3 = 1


def test_cut_back_on_evaluation_error():
    # log barrier: R = log(x) - log(2), undefined for x <= 0; full Newton from x=8 jumps to x<0.
    calls = {"failed": 0}

    def fun(x):
        if x[0] <= 0:
            calls["failed"] += 1
            raise EvaluationError("x must be positive")
        return np.array([np.log(x[0]) - np.log(2.0)]), np.array([[1.0 / x[0]]])

    res = newton(fun, np.array([8.0]))
    assert res.converged and calls["failed"] >= 1
    np.testing.assert_allclose(res.x, [2.0], rtol=1e-12)


def test_cut_back_on_overshoot():
    # arctan: pure Newton diverges from |x0| > 1.39; halving keeps it monotone.
    fun = lambda x: (np.arctan(x), np.array([[1.0 / (1.0 + x[0] ** 2)]]))
    pure = newton(fun, np.array([3.0]), NewtonOptions(max_backtracks=0, max_iter=4))
    assert not pure.converged
    damped = newton(fun, np.array([3.0]))
    assert damped.converged and abs(damped.x[0]) < 1e-12
    r = [h[0] for h in damped.history]
    assert all(b <= a for a, b in zip(r, r[1:]))


def test_failure_is_reported_clearly():
    fun = lambda x: (np.array([x[0] ** 2 + 1.0]), np.array([[2 * x[0]]]))  # no real root
    res = newton(fun, np.array([0.5]), NewtonOptions(max_iter=5))
    assert not res.converged and res.iterations == 5
    with pytest.raises(NewtonError, match="Newton failed after 5 iterations") as info:
        res.raise_if_failed()
    assert info.value.result is res
    with pytest.raises(NewtonError, match="singular Jacobian"):
        solve_or_raise(fun, np.array([0.0]))


def test_options_checked():
    with pytest.raises(ValueError, match="max_iter"):
        NewtonOptions(max_iter=0)
    with pytest.raises(ValueError, match="atol"):
        dataclasses.replace(NewtonOptions(), atol=-1.0)
