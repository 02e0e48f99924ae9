"""Converged branch points: corrector on a linear constraint, tangent and inertia.

Every point of a branch is obtained the same way: solve ``R(x, lam) = 0``
plus one linear equation ``g . z = c`` for the augmented variable
z = (x, lam) (the pseudo-arclength hyperplane ``<z - z_P, t_P> = ds``, or
``lam = value`` to land on a target), with the bordered matrix
``[[J, R_lam], [g]]``.

Two correctors share one convergence test (`fe_surrogate.numerics.newton`):

* chord (given a `Chord`): modified Newton with the factorization of J and
  R_lam at a nearby converged point, bordered with the new row g by block
  elimination; one residual evaluation and one solve per iteration, no
  assembly of J, no factorization. It hands over to full Newton (from its
  best iterate) when it contracts too slowly. A point it converges to is
  then linearized and its bordered matrix factorized once: that exact
  factorization gives the tangent, the inertia and the chord matrix of the
  next step.
* full Newton (one linearization and one factorization per iteration); the
  tangent and inertia reuse the factorization of the last Newton step (of
  the bordered matrix one converged increment away).

The tangent solves ``[[J, R_lam], [g]] tau = e_{n+1}``, so ``g . tau = 1``
orients it along the constraint normal; it is then normalised in the
weighted norm and oriented along a reference tangent. The inertia (number of
negative eigenvalues of dR/dx, symmetric problems only) comes from the
symmetric-mode factorization of J inside the bordered factorization, or from
a factorization of its own where that is unavailable.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.problem import (BorderedFactorization, ResolvedProblem, bordered_matrix,
                                               bordered_solver)
from fe_surrogate.numerics.linalg import Factorization, SingularMatrixError, factorize
from fe_surrogate.numerics.newton import EvaluationError, NewtonOptions, chord, newton

__all__ = ["Chord", "Point", "correct"]


@dataclass
class Point:
    """A converged point during tracing (internal record; see `Branch` for results).

    z = (x, lam); t unit tangent (weighted norm); iterations: iterations
    with a fresh factorization (full Newton iterations and chord
    refactorizations), chord_iterations: chord iterations, of the corrector
    that produced it; n_negative -1 if unknown;
    jac/fact: dR/dx and its factorization; bordered: the bordered
    factorization that can serve as a chord matrix (J, R_lam at the point or
    one converged increment from it). jac/fact/bordered are released once no
    longer needed.
    """

    z: np.ndarray
    t: np.ndarray
    iterations: int
    n_negative: int = -1
    jac: object = field(default=None, repr=False)
    fact: Factorization | None = field(default=None, repr=False)
    s: float = 0.0
    ds: float = 0.0
    monitor: dict = field(default_factory=dict)
    chord_iterations: int = 0
    bordered: BorderedFactorization | None = field(default=None, repr=False)

    @property
    def x(self) -> np.ndarray:
        return self.z[:-1]

    @property
    def lam(self) -> float:
        return float(self.z[-1])

    def release(self) -> None:
        self.jac = self.fact = self.bordered = None


@dataclass(frozen=True)
class Chord:
    """A chord matrix (bordered factorization at a nearby point) and the chord limits.

    max_iter: chord iterations before handing over to full Newton;
    contraction: hand over when an iteration reduces |R| by less than this factor;
    broyden: secant updates of the chord matrix (`fe_surrogate.numerics.newton.chord`);
    refactorizations: times the matrix may be refactorized at the best iterate.
    """

    matrix: BorderedFactorization
    max_iter: int
    contraction: float
    broyden: bool
    refactorizations: int

    @classmethod
    def at(cls, point: Point, options: ContinuationOptions) -> Chord | None:
        """The chord of a point; None if ``options.chord`` is off or the point keeps no bordered factorization."""
        if not options.chord or point.bordered is None:
            return None
        return cls(point.bordered, options.chord_max_iter, options.chord_contraction, options.chord_broyden,
                   options.chord_refactorizations)


def correct(problem: ResolvedProblem, z_guess: np.ndarray, g: np.ndarray, c: float,
            options: NewtonOptions, t_ref: np.ndarray, *, chord_with: Chord | None = None
            ) -> tuple[Point | None, str]:
    """Solve ``R(z) = 0, g . z = c`` from z_guess; returns (point, "") or (None, why).

    chord_with: run the chord corrector with this matrix first; where it
    contracts too slowly, the bordered matrix is refactorized at its best
    iterate and the chord iteration restarted from there (at most
    ``chord_with.refactorizations`` times); full Newton (with cut-back) from
    the best iterate is the last resort. Without it: full Newton.
    """
    residual_scale, chord_iterations, refactorizations = None, 0, 0
    matrix = None if chord_with is None else chord_with.matrix
    fresh = None  # the bordered factorization at z_guess itself, once refactorized there
    fun = problem.bordered_residual(g, c)
    while matrix is not None and (solve := matrix.with_row(g)) is not None:
        ch = chord(fun, z_guess, solve, options, max_iter=chord_with.max_iter, contraction=chord_with.contraction,
                   broyden=chord_with.broyden, project=problem.project_z, residual_scale=residual_scale)
        chord_iterations += ch.iterations
        if ch.converged:
            point, _ = _exact_point(problem, ch.x, g, c, t_ref, options)
            if point is not None:
                point.iterations, point.chord_iterations = refactorizations, chord_iterations
                return point, ""
            break
        residual_scale = ch.initial_residual_norm if residual_scale is None else residual_scale
        if not ch.best_residual_norm < ch.initial_residual_norm:
            break  # no progress: from a fresh matrix, the first step needs Newton's cut-back
        z_guess, fresh = ch.best, None
        if refactorizations >= chord_with.refactorizations:
            break
        try:
            _, J, R_lam = problem.linearize(z_guess[:-1], z_guess[-1])
            fresh = bordered_solver(bordered_matrix(J, R_lam, g, problem.symmetric))
        except (EvaluationError, SingularMatrixError):
            break
        refactorizations += 1
        matrix = fresh if isinstance(fresh, BorderedFactorization) else None
    res = newton(problem.bordered_fun(g, c), z_guess, options, project=problem.project_z,
                 solver=bordered_solver, residual_scale=residual_scale, factorization=fresh)
    refactorizations -= fresh is not None  # Newton's first iteration reused it
    if not res.converged:
        return None, res.message
    point = _point(problem, res.x, res.step_factorization, res.jacobian.J, t_ref,
                   refactorizations + res.iterations)
    point.chord_iterations = chord_iterations
    return point, ""


def _exact_point(problem: ResolvedProblem, z: np.ndarray, g: np.ndarray, c: float, t_ref: np.ndarray,
                 options: NewtonOptions):
    """The point at a chord solution z, with the factorization of its own bordered matrix.

    That factorization also gives one Newton step from z, applied if it is
    within the step tolerance (a polish: it restores the accuracy of a
    quadratically converged Newton solution, which the linearly converged
    chord iterate lacks; J then stays one converged increment away, as in
    full Newton).
    """
    try:
        R, J, R_lam = problem.linearize(z[:-1], z[-1])
        fact = bordered_solver(bordered_matrix(J, R_lam, g, problem.symmetric))
        dz = problem.project_z(-fact.solve(np.append(R, g @ z - c)))
    except (EvaluationError, SingularMatrixError) as exc:
        return None, f"linearization at the chord solution failed: {exc}"
    z_norm = np.linalg.norm(z)
    if np.linalg.norm(dz) <= options.xtol * (z_norm + options.x_scale):
        z = z + dz
    return _point(problem, z, fact, J, t_ref, 0), ""


def _point(problem: ResolvedProblem, z: np.ndarray, fact: Factorization, J, t_ref: np.ndarray,
           iterations: int) -> Point:
    """Point at z from a factorization of its bordered matrix (tangent, inertia, chord matrix)."""
    e = np.zeros(z.size)
    e[-1] = 1.0
    t = problem.normalize(problem.project_z(fact.solve(e)))
    if problem.inner(t, t_ref) < 0:
        t = -t
    point = Point(z, t, iterations, jac=J)
    point.bordered = fact if isinstance(fact, BorderedFactorization) else None
    if problem.symmetric:
        point.fact = getattr(fact, "of_J", None)
        if point.fact is None or point.fact.n_negative is None:
            try:
                point.fact = factorize(J, symmetric=True)
            except SingularMatrixError:
                point.fact = None
        if point.fact is not None and point.fact.n_negative is not None:
            point.n_negative = point.fact.n_negative
    return point
