"""Newton's method for F(x) = 0 with a direct linear solver and step cut-back.

One iteration at x: factorize J(x), solve ``J dx = -R``, project dx
(optional, e.g. onto a symmetry subspace), scale it (optional, e.g. the
deflation factor), then try ``x + t dx`` for t = 1, 1/2, 1/4, ...
(``max_backtracks`` halvings) until the residual norm does not grow and the
evaluation succeeds. If every trial grows the residual, the trial with the
smallest residual is taken (so a non-monotone Newton phase can still converge)
and the divergence guard decides. Once the residual has converged, full steps
are taken without cut-back (only the increment is still being polished).

Converged means BOTH ``|R| <= atol + rtol * residual_scale`` and
``|applied step| <= xtol * (|x| + x_scale)``, with the (projected) step
actually applied in the last iteration.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fe_surrogate.linalg import Factorization, SingularMatrixError, factorize

__all__ = ["EvaluationError", "NewtonError", "NewtonOptions", "NewtonResult", "newton", "solve_or_raise"]


class EvaluationError(RuntimeError):
    """The residual cannot be evaluated at this x (e.g. an inverted finite element).

    Raised by the user's ``fun``; Newton treats it as a failed trial and cuts the step back.
    """


@dataclass(frozen=True)
class NewtonOptions:
    """Tolerances and limits of `newton` (norms are those of the ``norm`` argument).

    atol: absolute residual tolerance (units of R).
    rtol: residual tolerance relative to ``residual_scale`` (default |R(x0)|).
    xtol: step tolerance relative to ``|x| + x_scale``.
    x_scale: absolute scale added to |x| in the step test (units of x).
    max_iter: maximum number of Newton iterations (>= 1).
    max_backtracks: maximum step halvings per iteration (0 = pure Newton).
    divergence_factor: stop when |R| exceeds this factor times max(|R(x0)|, atol).
    """

    atol: float = 1e-10
    rtol: float = 1e-10
    xtol: float = 1e-9
    x_scale: float = 1.0
    max_iter: int = 25
    max_backtracks: int = 8
    divergence_factor: float = 1e8

    def __post_init__(self):
        for name in ("atol", "rtol", "xtol", "x_scale"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"NewtonOptions.{name} must be finite and >= 0, got {value}")
        if self.atol == 0 and self.rtol == 0:
            raise ValueError("NewtonOptions: atol and rtol cannot both be 0")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 1):
            raise ValueError(f"NewtonOptions.max_iter must be an int >= 1, got {self.max_iter}")
        if not (isinstance(self.max_backtracks, int) and self.max_backtracks >= 0):
            raise ValueError(f"NewtonOptions.max_backtracks must be an int >= 0, got {self.max_backtracks}")
        if not self.divergence_factor > 1:
            raise ValueError(f"NewtonOptions.divergence_factor must be > 1, got {self.divergence_factor}")


@dataclass(frozen=True)
class NewtonResult:
    """Outcome of `newton`.

    history: (residual norm, applied step norm) after each iteration.
    jacobian: J at the final x (from the last evaluation of ``fun``).
    step_factorization: the factorization used for the last step (of J at the
        previous iterate; within one converged step of x).
    factorization: factorization of J at the final x, computed lazily on first
        access (its ``n_negative`` gives the inertia of a symmetric J).
    """

    x: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    increment_norm: float
    history: list[tuple[float, float]]
    message: str
    jacobian: object = field(repr=False, default=None)
    step_factorization: Factorization | None = field(repr=False, default=None)
    solver: Callable = field(repr=False, default=factorize)

    @functools.cached_property
    def factorization(self) -> Factorization:
        if self.jacobian is None:
            raise ValueError("no Jacobian available (evaluation failed at x0)")
        return self.solver(self.jacobian)

    def raise_if_failed(self) -> NewtonResult:
        """Return self if converged, else raise `NewtonError`."""
        if not self.converged:
            raise NewtonError(self)
        return self


class NewtonError(RuntimeError):
    """Newton did not converge; ``.result`` holds the `NewtonResult`."""

    def __init__(self, result: NewtonResult):
        self.result = result
        hist = ", ".join(f"({r:.3e}, {d:.3e})" for r, d in result.history[-8:])
        super().__init__(
            f"Newton failed after {result.iterations} iterations: {result.message}; "
            f"|R| = {result.residual_norm:.3e}; last (|R|, |dx|): [{hist}]")


def newton(fun: Callable[[np.ndarray], tuple[np.ndarray, object]], x0: np.ndarray,
           options: NewtonOptions = NewtonOptions(), *, project: Callable | None = None,
           norm: Callable = np.linalg.norm, solver: Callable = factorize,
           residual_scale: float | None = None,
           scale_step: Callable[[np.ndarray, np.ndarray], float] | None = None) -> NewtonResult:
    """Solve ``R(x) = 0`` where ``fun(x) -> (R, J)``, J = dR/dx (dense or sparse).

    project(dx): maps the update into a subspace; convergence is tested on the
        projected update. x0 should lie in the affine subspace.
    norm: norm of residuals and steps.
    solver(J) -> object with ``.solve(b)`` (default `factorize`).
    residual_scale: reference for ``rtol`` (default |R(x0)|).
    scale_step(x, dx) -> float: factor applied to the projected step (deflation).
    fun may raise `EvaluationError` at trial points (the step is cut back).
    Never raises for non-convergence: see ``converged``/``message``, or
    `NewtonResult.raise_if_failed`.
    """
    x = np.array(x0, dtype=float)
    history: list[tuple[float, float]] = []

    def result(converged, message, r_norm, dx_norm, jac, fact):
        return NewtonResult(x, converged, len(history), r_norm, dx_norm, history, message, jac, fact, solver)

    try:
        R, J = _evaluate(fun, x)
    except EvaluationError as exc:
        return result(False, f"evaluation failed at x0: {exc}", np.inf, np.inf, None, None)
    r_norm = norm(R)
    r_tol = options.atol + options.rtol * (r_norm if residual_scale is None else residual_scale)
    r_limit = options.divergence_factor * max(r_norm, options.atol)
    fact = None
    for _ in range(options.max_iter):
        try:
            fact = solver(J)
            dx = -fact.solve(R)
        except SingularMatrixError as exc:
            return result(False, f"singular Jacobian: {exc}", r_norm, np.inf, J, fact)
        if project is not None:
            dx = project(dx)
        if scale_step is not None:
            dx = scale_step(x, dx) * dx
        trial = _line_search(fun, x, dx, r_norm, r_tol, options.max_backtracks, norm)
        if trial is None:
            history.append((r_norm, np.inf))
            return result(False, f"evaluation failed at all {options.max_backtracks + 1} trial steps",
                          r_norm, np.inf, J, fact)
        x, R, J, step = trial
        r_norm, dx_norm = norm(R), norm(step)
        history.append((r_norm, dx_norm))
        if r_norm <= r_tol and dx_norm <= options.xtol * (norm(x) + options.x_scale):
            return result(True, "converged", r_norm, dx_norm, J, fact)
        if r_norm > r_limit:
            return result(False, f"diverged (|R| = {r_norm:.3e} > {r_limit:.3e})", r_norm, dx_norm, J, fact)
    return result(False, f"no convergence in {options.max_iter} iterations", r_norm, dx_norm, J, fact)


def _evaluate(fun, x):
    R, J = fun(x)
    R = np.asarray(R, dtype=float)
    if not np.all(np.isfinite(R)):
        raise EvaluationError("residual has non-finite entries")
    return R, J


def _line_search(fun, x, dx, r_norm, r_tol, max_backtracks, norm):
    """First halving of dx that does not grow |R| (any full step once |R| <= r_tol).

    Returns (x_new, R, J, applied step), or None if every evaluation failed;
    if all successful trials grow |R|, the one with the smallest |R|.
    """
    best = None
    t = 1.0
    for _ in range(max_backtracks + 1):
        step = t * dx
        try:
            R, J = _evaluate(fun, x + step)
        except EvaluationError:
            t *= 0.5
            continue
        trial = (x + step, R, J, step)
        trial_norm = norm(R)
        if trial_norm <= r_norm or r_norm <= r_tol:
            return trial
        if best is None or trial_norm < best[0]:
            best = (trial_norm, trial)
        t *= 0.5
    return None if best is None else best[1]


def solve_or_raise(fun, x0, options: NewtonOptions = NewtonOptions(), **kwargs) -> NewtonResult:
    """`newton`, raising `NewtonError` (with the residual history) if it fails."""
    return newton(fun, x0, options, **kwargs).raise_if_failed()

