"""Converged branch points: corrector on a linear constraint, tangent and inertia.

Every point of a branch is obtained the same way: Newton on the augmented
variable z = (x, lam) for ``R(x, lam) = 0`` plus one linear equation
``g . z = c`` (the pseudo-arclength hyperplane ``<z - z_P, t_P> = ds``, or
``lam = value`` to land on a target), solved as one bordered matrix
``[[J, R_lam], [g]]``.

The tangent at the new point reuses the factorization of the last Newton step
(of the bordered matrix one converged increment away): ``[[J, R_lam], [g]] tau
= e_{n+1}``, so ``g . tau = 1`` orients it along the constraint normal; it is
then normalised in the weighted norm and oriented along a reference tangent.
Stability needs one more factorization, of dR/dx, whose inertia is the number
of negative eigenvalues (symmetric problems only).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fe_surrogate.continuation.problem import ResolvedProblem, bordered_solver
from fe_surrogate.linalg import Factorization, SingularMatrixError, factorize
from fe_surrogate.newton import NewtonOptions, newton

__all__ = ["Point", "correct"]


@dataclass
class Point:
    """A converged point during tracing (internal record; see `Branch` for results).

    z = (x, lam); t unit tangent (weighted norm); n_negative -1 if unknown;
    jac/fact: dR/dx and its factorization (released once no longer needed).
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

    @property
    def x(self) -> np.ndarray:
        return self.z[:-1]

    @property
    def lam(self) -> float:
        return float(self.z[-1])

    def release(self) -> None:
        self.jac = self.fact = None


def correct(problem: ResolvedProblem, z_guess: np.ndarray, g: np.ndarray, c: float,
            options: NewtonOptions, t_ref: np.ndarray) -> tuple[Point | None, str]:
    """Solve ``R(z) = 0, g . z = c`` from z_guess; returns (point, "") or (None, why)."""
    res = newton(problem.bordered_fun(g, c), z_guess, options, project=problem.project_z,
                 solver=bordered_solver)
    if not res.converged:
        return None, res.message
    e = np.zeros(res.x.size)
    e[-1] = 1.0
    t = problem.project_z(res.step_factorization.solve(e))
    t = problem.normalize(t)
    if problem.inner(t, t_ref) < 0:
        t = -t
    point = Point(res.x, t, res.iterations)
    n = res.x.size - 1
    point.jac = res.jacobian.J
    if problem.symmetric:
        # The last Newton step's factorization of J (one converged increment
        # away) gives the inertia; factorize afresh only if it is unavailable.
        point.fact = getattr(res.step_factorization, "of_J", None)
        if point.fact is None or point.fact.n_negative is None:
            try:
                point.fact = factorize(point.jac, symmetric=True)
            except SingularMatrixError:
                point.fact = None
        if point.fact is not None and point.fact.n_negative is not None:
            point.n_negative = point.fact.n_negative
    return point, ""
