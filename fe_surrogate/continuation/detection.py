"""Detection, pinpointing and classification of critical points within one step.

Given consecutive converged points P and N (N reached from P by the
hyperplane ``<z - z_P, t_P> = sigma_N``), trial points at any sigma in
(0, sigma_N) come from the corrector on ``<z - z_P, t_P> = sigma``, started
from the secant interpolation between P and N (with ``options.chord``, the
chord corrector with the factorization at the nearer end of the current
bracket: about one factorization per trial).

* fold (limit point in lam): the lam-component of the tangent changes sign.
  Test function: that component. Null vector: the x-part of the tangent.
* bp (bifurcation point, symmetric dR/dx): the inertia n_negative changes by
  |dn| without a fold (or by more than the fold accounts for). With m the
  smaller of the two counts, the ordered eigenvalue lambda_{m+j} of dR/dx
  (j = 1..|dn|) is continuous along the path and changes sign across the step
  for each j; each is pinpointed on its own. Crossings that coincide (within
  4 pinpoint tolerances) are merged into one point with their multiplicity;
  one coinciding with a fold is the fold's own eigenvalue and dropped.

With ``options.pinpoint`` "stability" only the points of a step whose
inertia changes to or from 0 are pinpointed ("none": no point); the others
are recorded where detected, at the step's end (`SpecialPoint.pinpointed`).

Pinpointing is the Illinois variant of regula falsi on sigma, stopped when
the bracket is narrower than ``pinpoint_tol * sigma_N`` (each trial is kept
at least a quarter tolerance inside the bracket, so the bracket does shrink).
Two crossings of opposite direction inside one step cancel in the inertia and
are not seen; the step-size control must keep steps small enough.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fe_surrogate.continuation.corrector import Chord, Point, correct
from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.problem import ResolvedProblem
from fe_surrogate.continuation.results import SpecialPoint
from fe_surrogate.numerics.linalg import lowest_eigenpairs

__all__ = ["locate"]


class _TrialFailed(RuntimeError):
    pass


def locate(problem: ResolvedProblem, P: Point, N: Point, options: ContinuationOptions) -> list[SpecialPoint]:
    """Special points (index -1, set by the caller) between P and N, ordered by s."""
    sigma_n = problem.inner(N.z - P.z, P.t)
    tol = options.pinpoint_tol * sigma_n
    g = problem.riesz(P.t)
    c0 = float(g @ P.z)

    def trial(sigma: float, near: Point) -> Point:
        # A secant root of a test function that is linear along the chord (exactly straight
        # branches) makes J exactly singular at the guess: retry an eighth tolerance further.
        # The chord matrix is that of the nearest point of the bracket.
        for shifted in (sigma, sigma + 0.125 * tol):
            guess = P.z + (shifted / sigma_n) * (N.z - P.z)
            point, why = correct(problem, guess, g, c0 + shifted, options.newton, P.t,
                                 chord_with=Chord.at(near, options))
            if point is not None:
                point.s = P.s + shifted
                return point
        raise _TrialFailed(why)

    def pinpoint(kind, test):
        return _illinois(trial, test, P, N, sigma_n, tol, options.pinpoint_max_iter, kind)

    known = P.n_negative >= 0 and N.n_negative >= 0
    wanted = options.pinpoint == "all" or (options.pinpoint == "stability"
                                           and (not known or 0 in (P.n_negative, N.n_negative)))
    found: list[SpecialPoint] = []
    fold = P.t[-1] * N.t[-1] < 0
    if fold:
        found.append(pinpoint("fold", _fold_test) if wanted else _bracketed("fold", P, N, sigma_n))
    dn = N.n_negative - P.n_negative if known else 0
    if dn == 0 or (fold and abs(dn) == 1):
        return found
    if not wanted:
        return found + [_bracketed("bp", P, N, sigma_n, multiplicity=abs(dn) - fold)]
    m = min(P.n_negative, N.n_negative)
    merge = 4 * tol
    bps: list[SpecialPoint] = []
    for j in range(1, abs(dn) + 1):
        bp = pinpoint("bp", _eigen_test(m + j))
        if fold and abs(bp.s - found[0].s) <= merge:
            continue
        if bps and abs(bp.s - bps[-1].s) <= merge:
            bps[-1] = replace(bps[-1], multiplicity=bps[-1].multiplicity + 1)
        else:
            bps.append(bp)
    return sorted(found + bps, key=lambda p: p.s)


def _bracketed(kind: str, P: Point, N: Point, sigma_n: float, multiplicity: int = 1) -> SpecialPoint:
    """A detected point that is not pinpointed, recorded at the end N of its bracket."""
    test_value = N.t[-1] if kind == "fold" else np.nan
    null_vector = _fold_test(N)[1] if kind == "fold" else None
    return SpecialPoint(kind=kind, index=-1, lam=N.lam, x=N.x.copy(), s=float(N.s), tangent=N.t.copy(),
                        null_vector=null_vector, n_negative_before=P.n_negative, n_negative_after=N.n_negative,
                        bracket_lam=(P.lam, N.lam), bracket_s=(float(P.s), float(N.s)), precision=float(sigma_n),
                        multiplicity=multiplicity, converged=False, test_value=float(test_value), pinpointed=False)


def _fold_test(point: Point):
    x_part = point.t[:-1]
    return point.t[-1], x_part / np.linalg.norm(x_part)


def _eigen_test(index: int):
    """Test function: the index-th lowest eigenvalue of dR/dx (1-based) and its eigenvector."""

    def test(point: Point):
        vals, vecs = lowest_eigenpairs(point.jac, index, factorization=point.fact)  # fact None: singular J
        return vals[-1], vecs[:, -1]

    return test


def _illinois(trial, test, P: Point, N: Point, sigma_n, tol, max_iter, kind) -> SpecialPoint:
    a, b = 0.0, sigma_n
    pa, pb = P, N
    (fa, va), (fb, vb) = test(P), test(N)
    ta, tb = fa, fb  # true values (fa, fb may be halved by Illinois)
    side = 0
    converged = True
    try:
        for _ in range(max_iter):
            if b - a <= tol or fa == 0 or fb == 0:
                break
            c = (a * fb - b * fa) / (fb - fa)
            c = min(max(c, a + 0.25 * tol), b - 0.25 * tol)
            pc = trial(c, pa if c - a <= b - c else pb)
            c = pc.s - P.s
            fc, vc = test(pc)
            if fc * fb > 0:
                b, fb, tb, pb, vb = c, fc, fc, pc, vc
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa, ta, pa, va = c, fc, fc, pc, vc
                if side == 1:
                    fb *= 0.5
                side = 1
        else:
            converged = False
    except _TrialFailed:
        converged = False
    converged = converged and (b - a <= tol or ta == 0 or tb == 0)
    best, value, vec = (pa, ta, va) if abs(ta) <= abs(tb) else (pb, tb, vb)
    return SpecialPoint(kind=kind, index=-1, lam=best.lam, x=best.x.copy(), s=float(best.s),
                        tangent=best.t.copy(), null_vector=vec, n_negative_before=P.n_negative,
                        n_negative_after=N.n_negative, bracket_lam=(P.lam, N.lam),
                        bracket_s=(float(P.s), float(N.s)), precision=float(b - a),
                        converged=bool(converged), test_value=float(value))
