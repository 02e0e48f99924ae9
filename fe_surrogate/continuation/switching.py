"""Branch switching at a simple bifurcation point (symmetric dR/dx).

At a simple bp z_b the null space of [J, R_lam] is two-dimensional, spanned
(weighted-orthonormally) by q1 = (phi, 0) (phi: the null vector of J) and q2,
the known branch's tangent made orthogonal to q1. Branch tangents
a q1 + b q2 solve the algebraic bifurcation equation (ABE)

    a11 a^2 + 2 a12 a b + a22 b^2 = 0,   a_ij = psi . D^2F(z_b)[q_i, q_j],

with F = R as a function of z, psi = phi the left null vector (J symmetric).
Since q2 is a root (the known branch), a22 = 0 and the new branch's direction
is ``2 a12 q1 - a11 q2``: (phi, 0) for a pitchfork (a11 = 0), tilted for a
transcritical point. The second derivatives come from a central difference of
the Jacobian, ``D^2F[q1, q] ~ ([J, R_lam](z_b + h q1) - [J, R_lam](z_b - h q1)) q / 2h``
(two linearizations).

Each of the two new half-branches (directions +d and -d) starts with a
corrector on the hyperplane ``<z - z_b, d> = ds``, orthogonal to the new
direction, so it cannot fall back onto the old branch; the bp itself is the
first point of each returned branch (n_negative -1 there: J is singular).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fe_surrogate.continuation.arclength import leave_along, trace
from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.problem import ResolvedProblem, resolve
from fe_surrogate.continuation.results import Branch, SpecialPoint

__all__ = ["bifurcation_direction", "switch_branch"]


def bifurcation_direction(problem: ResolvedProblem, point: SpecialPoint) -> np.ndarray:
    """Unit (weighted) tangent (n + 1,) of the new branch at a simple bp, from the ABE."""
    if point.kind != "bp" or point.null_vector is None:
        raise ValueError(f"need a bifurcation point with a null vector, got kind {point.kind!r}")
    if point.multiplicity != 1:
        raise ValueError(f"branch switching needs a simple bp, this one has multiplicity {point.multiplicity}")
    z_b = np.append(point.x, point.lam)
    phi = point.null_vector
    problem.linearize(point.x, point.lam)  # resolves symmetry
    if not problem.symmetric:
        raise ValueError("branch switching needs a symmetric dR/dx (left null vector = phi)")
    q1 = problem.normalize(np.append(phi, 0.0))
    q2 = point.tangent - problem.inner(point.tangent, q1) * q1
    q2 = problem.normalize(q2)
    h = 1e-5 * max(1.0, problem.norm(z_b))

    def jac_times(z, vectors):
        _, J, R_lam = problem.linearize(z[:-1], z[-1])
        return [J @ v[:-1] + R_lam * v[-1] for v in vectors]

    plus, minus = jac_times(z_b + h * q1, (q1, q2)), jac_times(z_b - h * q1, (q1, q2))
    d11, d12 = ((p - m) / (2 * h) for p, m in zip(plus, minus))
    a11, a12 = float(phi @ d11), float(phi @ d12)
    scale = np.linalg.norm(d11) + np.linalg.norm(d12)
    if abs(a11) + abs(a12) <= 1e-10 * scale or scale == 0:
        raise ValueError("degenerate bifurcation: a11 = a12 = 0 in the algebraic bifurcation equation")
    return problem.normalize(2 * a12 * q1 - a11 * q2)


def switch_branch(problem, point: SpecialPoint, options: ContinuationOptions = ContinuationOptions(),
                  ds: float | None = None, *, callback: Callable[[dict], None] | None = None
                  ) -> tuple[Branch, Branch]:
    """Trace both new half-branches from the bp ``point`` (directions +d and -d).

    ds: length of the first step off the bp (default ``|options.ds|``); the
    continuation then follows ``options``.
    """
    ad = resolve(problem, options.theta)
    d = bifurcation_direction(ad, point)
    ds = abs(options.ds) if ds is None else abs(float(ds))
    z_b = np.append(point.x, point.lam)
    branches = []
    for sign in (1.0, -1.0):
        branches.append(trace(ad, leave_along(ad, z_b, sign * d, ds, options, "bp"), options, callback=callback))
    return branches[0], branches[1]

