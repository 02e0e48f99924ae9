"""Deflation (Farrell, Birkisson & Funke, SIAM J. Sci. Comput. 37, 2015).

To find solutions of R(x, lam) = 0 at fixed lam other than the known ones
x_1..x_K, apply Newton to the deflated residual G(x) = M(x) R(x) with

    M(x) = prod_k ( |x - x_k|^(-p) + shift ),

|.| the problem's weighted norm. By Sherman-Morrison the Newton step of G is
the Newton step d of R scaled, ``tau d`` with ``tau = 1 / (1 - grad(log M) . d)``,
so any linear solver for J works and sparsity is kept. Convergence is tested
on the undeflated residual R and on the applied step. The default corrector
is pure (deflated) Newton: |R| is not a merit function for G, so step
cut-back on residual growth would fight the deflation. The step is projected
(``problem.project``) before scaling, so symmetric subspaces are respected.
"""

from __future__ import annotations

import numpy as np

from fe_surrogate.continuation.problem import resolve
from fe_surrogate.numerics.newton import NewtonOptions, NewtonResult, newton

__all__ = ["deflated_newton", "deflation_factor", "find_solutions"]

_DEFLATION_NEWTON = NewtonOptions(atol=1e-10, rtol=0.0, xtol=1e-10, max_iter=60, max_backtracks=0,
                                  divergence_factor=1e12)


def deflation_factor(x, dx, known, power: float, shift: float, weights=None) -> float:
    """tau = 1 / (1 - grad(log M)(x) . dx) for the deflation operator M of ``known``."""
    grad_log = np.zeros_like(x)
    for xk in known:
        diff = x - xk
        wdiff = diff if weights is None else weights * diff
        r2 = float(diff @ wdiff)
        if r2 == 0.0:
            raise ValueError("the iterate coincides with a known solution (deflation is singular there)")
        r_p = r2 ** (-power / 2)
        grad_log += (-power * r_p / r2) / (r_p + shift) * wdiff
    return 1.0 / (1.0 - float(grad_log @ dx))


def deflated_newton(problem, x0, lam: float, known, power: float = 2.0, shift: float = 1.0,
                    options: NewtonOptions = _DEFLATION_NEWTON) -> NewtonResult:
    """Newton on R(., lam) deflated by the solutions ``known`` (a sequence of arrays)."""
    if power <= 0 or shift < 0:
        raise ValueError(f"need power > 0 and shift >= 0, got {power}, {shift}")
    ad = resolve(problem, theta=1.0)
    known = [np.asarray(k, dtype=float) for k in known]
    weights = getattr(problem, "inner_weights", None)

    def fun(x):
        R, J, _ = ad.linearize(x, lam)
        return R, J

    def scale(x, dx):
        return deflation_factor(x, dx, known, power, shift, weights)

    return newton(fun, np.asarray(x0, dtype=float), options, project=ad.project,
                  scale_step=scale if known else None)


def find_solutions(problem, x0, lam: float, max_solutions: int, power: float = 2.0, shift: float = 1.0,
                   options: NewtonOptions = _DEFLATION_NEWTON, known=(), distinct_rtol: float = 1e-6
                   ) -> list[np.ndarray]:
    """Up to ``max_solutions`` distinct solutions at lam, all started from x0.

    Solutions already in ``known`` are deflated and not returned. Stops at the
    first deflated solve that fails or returns a solution within
    ``distinct_rtol * (1 + |x|)`` of a known one.
    """
    if max_solutions < 1:
        raise ValueError(f"max_solutions must be >= 1, got {max_solutions}")
    deflated = [np.asarray(k, dtype=float) for k in known]
    found: list[np.ndarray] = []
    while len(found) < max_solutions:
        res = deflated_newton(problem, x0, lam, deflated, power, shift, options)
        if not res.converged:
            break
        if any(np.linalg.norm(res.x - k) <= distinct_rtol * (1 + np.linalg.norm(res.x)) for k in deflated):
            break
        deflated.append(res.x)
        found.append(res.x)
    return found
