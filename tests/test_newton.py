"""Newton: quadratic convergence, projection, cut-back, failure reports; the chord iteration."""

import dataclasses

import numpy as np
import pytest

from fe_surrogate.numerics.linalg import factorize
from fe_surrogate.numerics.newton import EvaluationError, NewtonError, NewtonOptions, chord, newton, solve_or_raise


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


TIGHT = NewtonOptions(atol=1e-13, rtol=0.0, xtol=1e-12)


def test_chord_contracts_linearly_at_the_predicted_rate():
    # R = x - 2 with the fixed inverse slope 1/0.8: error e_{k+1} = (1 - 1/0.8) e_k = -0.25 e_k.
    res = chord(lambda x: x - 2.0, np.array([3.0]), lambda r: r / 0.8, TIGHT, max_iter=30, broyden=False)
    assert res.converged and abs(res.x[0] - 2.0) < 1e-12
    r = np.array([h[0] for h in res.history])
    np.testing.assert_allclose(r[1:6] / r[:5], 0.25, rtol=1e-9)
    assert res.initial_residual_norm == 1.0


def test_broyden_update_makes_the_secant_exact_on_a_linear_problem():
    # In 1-D, one secant update of the wrong slope gives the exact one: converged after the
    # corrected step plus one vanishing step, where the plain chord needs ~20.
    res = chord(lambda x: x - 2.0, np.array([3.0]), lambda r: r / 0.8, TIGHT, max_iter=30, broyden=True)
    assert res.converged and res.iterations <= 3 and abs(res.x[0] - 2.0) < 1e-13
    plain = chord(lambda x: x - 2.0, np.array([3.0]), lambda r: r / 0.8, TIGHT, max_iter=10, broyden=False)
    assert not plain.converged and "no convergence in 10" in plain.message


def test_chord_with_broyden_solves_a_nonlinear_system_with_a_stale_jacobian():
    # rosen_like root from x0 = (1.3, 0.8), with the factorized Jacobian at (1, 1).
    fact = factorize(rosen_like(np.array([1.0, 1.0]))[1])
    res = chord(lambda x: rosen_like(x)[0], np.array([1.3, 0.8]), fact.solve, TIGHT, max_iter=25,
                contraction=0.9)
    assert res.converged
    np.testing.assert_allclose(res.x, [np.sqrt(2), 1 / np.sqrt(2)], rtol=1e-12)
    assert np.linalg.norm(rosen_like(res.x)[0]) <= 1e-13


def test_chord_gives_up_on_slow_contraction_and_keeps_its_best_iterate():
    # slope 1/0.4: e_{k+1} = -1.5 e_k, the first step grows |R|
    res = chord(lambda x: x - 2.0, np.array([3.0]), lambda r: r / 0.4, TIGHT, broyden=False)
    assert not res.converged and res.iterations == 1 and "slow contraction" in res.message
    np.testing.assert_array_equal(res.best, [3.0])
    assert res.best_residual_norm == 1.0 and res.residual_norm == pytest.approx(1.5)


def test_chord_stops_on_evaluation_error_and_respects_projection():
    def residual(x):
        if x[0] <= 0:
            raise EvaluationError("x must be positive")
        return np.log(x) - np.log(2.0)

    res = chord(residual, np.array([8.0]), lambda r: 8.0 * r, TIGHT)  # slope at x0: jumps to x < 0
    assert not res.converged and "chord step failed" in res.message
    np.testing.assert_array_equal(res.best, [8.0])
    # a projected chord stays on x0 = x1 (the symmetric problem of the projection test)
    project = lambda dx: np.full(2, dx.mean())
    res = chord(lambda x: (x @ x) * x - 1.0, np.array([0.7, 0.7]), lambda r: r / 2.0, TIGHT, project=project,
                max_iter=40, contraction=0.9)
    assert res.converged and res.x[0] == res.x[1]
    np.testing.assert_allclose(res.x, 0.5 ** (1 / 3), rtol=1e-12)


def test_chord_arguments_checked():
    with pytest.raises(ValueError, match="max_iter"):
        chord(lambda x: x, np.zeros(1), lambda r: r, max_iter=0)
    with pytest.raises(ValueError, match="contraction"):
        chord(lambda x: x, np.zeros(1), lambda r: r, contraction=1.0)


def test_newton_reuses_a_given_first_factorization():
    calls = []

    def solver(J):
        calls.append(J.copy())
        return factorize(J)

    x0 = np.array([1.0, 1.0])
    given = factorize(rosen_like(x0)[1])
    res = newton(rosen_like, x0, NewtonOptions(atol=1e-14, rtol=0.0, xtol=1e-12), solver=solver,
                 factorization=given)
    plain = newton(rosen_like, x0, NewtonOptions(atol=1e-14, rtol=0.0, xtol=1e-12))
    assert res.converged and len(calls) == res.iterations - 1
    np.testing.assert_array_equal(res.x, plain.x)
