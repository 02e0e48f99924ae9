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

`chord` is the modified Newton (chord) iteration with one fixed approximate
inverse and residual-only evaluations, under the same convergence test; it
gives up (``converged`` False, with its best iterate for a restart) as soon
as it contracts too slowly, so a caller can switch to `newton`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from fe_surrogate.numerics.linalg import Factorization, SingularMatrixError, factorize

__all__ = ["ChordResult", "EvaluationError", "NewtonError", "NewtonOptions", "NewtonResult", "chord", "dot", "newton",
           "solve_or_raise"]


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """Dot product of two 1-D vectors without BLAS.

    OpenBLAS threads ``a @ b`` above ~10^4 entries: ~0.1 ms instead of ~5 us
    at FE sizes, milliseconds on a loaded machine; the continuation's
    per-iteration vector algebra uses this instead.
    """
    return float(np.einsum("i,i->", a, b))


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
           scale_step: Callable[[np.ndarray, np.ndarray], float] | None = None,
           factorization: Factorization | None = None) -> NewtonResult:
    """Solve ``R(x) = 0`` where ``fun(x) -> (R, J)``, J = dR/dx (dense or sparse).

    project(dx): maps the update into a subspace; convergence is tested on the
        projected update. x0 should lie in the affine subspace.
    norm: norm of residuals and steps.
    solver(J) -> object with ``.solve(b)`` (default `factorize`).
    residual_scale: reference for ``rtol`` (default |R(x0)|).
    scale_step(x, dx) -> float: factor applied to the projected step (deflation).
    factorization: a factorization of J(x0) the caller already has, used for
        the first step instead of ``solver(J(x0))``.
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
            fact = solver(J) if factorization is None or history else factorization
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


@dataclass(frozen=True)
class ChordResult:
    """Outcome of `chord`.

    x: last iterate (the solution if converged); best: the iterate with the
    smallest residual norm seen (x0 included), the place to restart a full
    Newton from; initial_residual_norm: |R(x0)|; history: (residual norm, applied step norm) per iteration.
    """

    x: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    best: np.ndarray
    best_residual_norm: float
    initial_residual_norm: float
    history: list[tuple[float, float]]
    message: str


def chord(residual: Callable[[np.ndarray], np.ndarray], x0: np.ndarray, solve: Callable[[np.ndarray], np.ndarray],
          options: NewtonOptions = NewtonOptions(), *, max_iter: int = 10, contraction: float = 0.5,
          broyden: bool = True, project: Callable | None = None, norm: Callable = np.linalg.norm,
          residual_scale: float | None = None) -> ChordResult:
    """Chord (modified Newton) iteration for ``R(x) = 0`` with a fixed approximate inverse.

    solve(b): a fixed approximate ``J^-1 b`` (e.g. a factorization of J at a
    nearby point); residual(x): R only (no Jacobian). The step is
    ``-project(solve(R(x)))``, with ``broyden`` corrected by Broyden's
    ("good", inverse) rank-one secant updates of that inverse in the
    limited-memory form of Kelley (1995, brsol: the stored steps only, one
    solve per iteration), which removes the slow contraction along the few
    directions in which the fixed matrix is worst (soft modes near critical
    points). Same convergence test as `newton` (residual AND projected
    applied step, ``options`` tolerances; ``residual_scale`` default
    |R(x0)|). Gives up, without raising, when an iteration contracts |R| by
    less than ``contraction`` (0 < contraction < 1; once |R| has converged,
    the step norm is tested instead), after ``max_iter`` iterations, when the
    secant update degenerates, or when R cannot be evaluated
    (`EvaluationError`, non-finite values) or the solve fails.
    """
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise ValueError(f"chord: max_iter must be an int >= 1, got {max_iter}")
    if not 0 < contraction < 1:
        raise ValueError(f"chord: contraction must be in (0, 1), got {contraction}")
    x = np.array(x0, dtype=float)
    history: list[tuple[float, float]] = []
    try:
        R = _evaluate_residual(residual, x)
    except EvaluationError as exc:
        return ChordResult(x, False, 0, np.inf, x, np.inf, np.inf, history, f"evaluation failed at x0: {exc}")
    r_norm = r0 = norm(R)
    best, best_norm = x, r_norm
    r_tol = options.atol + options.rtol * (r_norm if residual_scale is None else residual_scale)
    steps: list[np.ndarray] = []

    def result(converged, message):
        return ChordResult(x, converged, len(history), r_norm, best, best_norm, r0, history, message)

    def base_step(F):
        dx = -np.asarray(solve(F), dtype=float)
        return dx if project is None else project(dx)

    try:
        dx = base_step(R)
    except SingularMatrixError as exc:
        return result(False, f"chord step failed: {exc}")
    for _ in range(max_iter):
        try:
            R_new = _evaluate_residual(residual, x + dx)
        except EvaluationError as exc:
            return result(False, f"chord step failed: {exc}")
        r_new, dx_norm = norm(R_new), norm(dx)
        x, R = x + dx, R_new
        history.append((r_new, dx_norm))
        if r_new < best_norm:
            best, best_norm = x, r_new
        if r_new <= r_tol and dx_norm <= options.xtol * (norm(x) + options.x_scale):
            r_norm = r_new
            return result(True, "converged")
        slow = r_new > contraction * r_norm if r_norm > r_tol else bool(steps) and dx_norm > contraction * norm(steps[-1])
        r_norm = r_new
        if slow:
            return result(False, f"slow contraction (|R| {r_new:.3e}, |dx| {dx_norm:.3e})")
        steps.append(dx)
        try:
            dx = base_step(R)
        except SingularMatrixError as exc:
            return result(False, f"chord step failed: {exc}")
        if broyden:
            for s_j, s_next in zip(steps[:-1], steps[1:]):
                dx = dx + s_next * (dot(s_j, dx) / dot(s_j, s_j))
            last = steps[-1]
            denominator = 1.0 - dot(last, dx) / dot(last, last)
            if not abs(denominator) > 1e-3:
                return result(False, f"degenerate secant update (denominator {denominator:.2e})")
            dx = dx / denominator
    return result(False, f"no convergence in {max_iter} chord iterations")


def _evaluate(fun, x):
    R, J = fun(x)
    return _finite(R), J


def _evaluate_residual(residual, x):
    return _finite(residual(x))


def _finite(R):
    R = np.asarray(R, dtype=float)
    if not np.all(np.isfinite(R)):
        raise EvaluationError("residual has non-finite entries")
    return R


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

