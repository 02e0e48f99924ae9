"""Pseudo-arclength (Keller/Riks) continuation of R(x, lam) = 0.

Step from the converged point P with unit tangent t_P (weighted norm, see
`ContinuationOptions`): predictor ``z_P + ds t_P``, corrector on the hyperplane
``<z - z_P, t_P> = ds`` (one bordered matrix per Newton iteration, robust at
folds). A step is rejected, and ds multiplied by ``shrink``, when the corrector
fails or when the new tangent or the secant turns by more than
``max_step_angle_deg`` from t_P (the usual sign of branch jumping); below
``ds_min`` the branch ends. A corrector needing at most ``fast_iterations``
iterations (with the chord corrector: refactorizations) grows ds by
``grow`` up to ``ds_max``.

Each accepted point gets the inertia of dR/dx (stability) and, with
``detect``, the step is searched for folds and bifurcation points
(`detection.locate`). Target values of lam crossed by a step are landed on
exactly (corrector with the constraint lam = target) and inserted as points;
lam_min / lam_max are landed on the same way and end the branch.

Cost per accepted step: with the chord corrector (default), residual
evaluations and solves with the previous point's factorization, then one
linearization and one factorization at the new point (tangent, inertia and
the next step's chord matrix), plus a refactorization wherever the chord
iteration contracts too slowly. Without it, one factorization per Newton
iteration; tangent and inertia reuse the last one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from fe_surrogate.continuation.corrector import Chord, Point, correct
from fe_surrogate.continuation.detection import locate
from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.problem import ResolvedProblem, resolve
from fe_surrogate.continuation.results import Branch, SpecialPoint
from fe_surrogate.numerics.linalg import SingularMatrixError, factorize
from fe_surrogate.numerics.newton import EvaluationError

__all__ = ["SingularStartError", "continuation", "leave_along", "start_point", "trace"]


class SingularStartError(RuntimeError):
    """The start of a continuation is an equilibrium where dR/dx is singular (a bifurcation
    point, or a fold in lam): the corrector at fixed lam cannot start there and the branch
    through it is not unique. ``lam``: where."""

    def __init__(self, lam: float):
        self.lam = lam
        super().__init__(
            f"the start is a bifurcation point (or fold) at lam = {lam:.10g}: dR/dx is singular there and "
            "the branch through it is not unique; give continuation(..., direction=...) the tangent (x, lam) "
            "of the branch to follow, use switch_branch(...) on the bp found by tracing through it, or "
            "perturb x0 / lam0")


def continuation(problem, x0: np.ndarray, lam0: float, options: ContinuationOptions = ContinuationOptions(),
                 *, callback: Callable[[dict], None] | None = None, direction: np.ndarray | None = None) -> Branch:
    """Trace the branch through (x0, lam0); x0 is first corrected at fixed lam0.

    The initial direction has lam increasing if ``options.ds > 0``.
    direction: optional initial direction (shape (n + 1,), z = (x, lam)):
    at a regular start it orients the tangent instead of the sign of ds; at
    a singular start (an equilibrium where dR/dx is singular, e.g. a
    bifurcation point) it chooses the branch: the first step is taken on
    the hyperplane orthogonal to it (as `switch_branch` does) and the start
    is the branch's first point, with unknown inertia (-1). Without it a
    singular start raises `SingularStartError`.
    ``callback(info)`` is called after every accepted step with a dict (step,
    lam, s, ds, n_negative, iterations (corrector iterations with a fresh
    factorization: Newton iterations and chord refactorizations),
    chord_iterations, n_special, monitor).
    """
    if not options.lam_min <= lam0 <= options.lam_max:
        raise ValueError(f"lam0 = {lam0} is outside [lam_min, lam_max] = [{options.lam_min}, {options.lam_max}]")
    ad = resolve(problem, options.theta)
    if direction is None:
        return trace(ad, [start_point(ad, x0, lam0, options)], options, callback=callback)
    direction = np.asarray(direction, dtype=float)
    if direction.shape != (np.size(x0) + 1,) or not np.all(np.isfinite(direction)) or not np.any(direction):
        raise ValueError(f"direction must be a finite nonzero vector of shape ({np.size(x0) + 1},)")
    try:
        points = [start_point(ad, x0, lam0, options, t_ref=direction)]
    except SingularStartError:
        z0 = np.append(np.asarray(x0, dtype=float), float(lam0))
        points = leave_along(ad, z0, ad.normalize(ad.project_z(direction)), abs(options.ds), options,
                             "singular start")
    return trace(ad, points, options, callback=callback)


def start_point(problem: ResolvedProblem, x0, lam0: float, options: ContinuationOptions,
                t_ref: np.ndarray | None = None) -> Point:
    """Equilibrium at fixed lam0 near x0, with its tangent (lam increasing if ds > 0, or
    oriented along t_ref if given). `SingularStartError` if x0 is already an equilibrium
    at which dR/dx is exactly singular."""
    x0 = np.asarray(x0, dtype=float)
    z0 = np.append(x0, float(lam0))
    e = np.zeros(z0.size)
    e[-1] = 1.0
    t_ref = math.copysign(1.0, options.ds) * e if t_ref is None else t_ref
    point, why = correct(problem, z0, e, float(lam0), options.newton, t_ref)
    if point is None:
        if _singular_equilibrium(problem, x0, float(lam0), options):
            raise SingularStartError(float(lam0))
        raise RuntimeError(f"no equilibrium found at lam0 = {lam0}: {why}")
    return point


def _singular_equilibrium(problem: ResolvedProblem, x: np.ndarray, lam: float, options: ContinuationOptions) -> bool:
    """|R(x, lam)| within the corrector's tolerance and dR/dx exactly singular there."""
    try:
        R, J, _ = problem.linearize(x, lam)
    except EvaluationError:
        return False
    if not np.linalg.norm(R) <= options.newton.atol:
        return False
    try:
        factorize(J, symmetric=problem.symmetric)
    except SingularMatrixError:
        return True
    return False


def leave_along(problem: ResolvedProblem, z_s: np.ndarray, direction: np.ndarray, ds: float,
                options: ContinuationOptions, what: str) -> list[Point]:
    """The first two points of a branch leaving the singular point z_s along the unit direction.

    The first step solves R = 0 on the hyperplane ``<z - z_s, direction> = ds``
    (orthogonal to the new branch, so it cannot fall back onto another branch
    through z_s); z_s is the first point (inertia unknown, -1). RuntimeError
    naming ``what`` if that step fails.
    """
    g = problem.riesz(direction)
    first, why = correct(problem, z_s + ds * direction, g, float(g @ z_s) + ds, options.newton, direction)
    if first is None:
        raise RuntimeError(f"first step off the {what} at lam = {z_s[-1]:.10g} failed: {why}")
    first.s = first.ds = ds
    return [Point(z_s.copy(), direction, iterations=0), first]


def trace(problem: ResolvedProblem, points: list[Point], options: ContinuationOptions, *,
          callback: Callable[[dict], None] | None = None) -> Branch:
    """Continue from ``points[-1]`` (its tangent gives the direction) and return the branch.

    ``points`` are the first branch points (already converged; s, ds set).
    Detection starts with the first step taken here.
    """
    points = list(points)
    for p in points:
        p.monitor = problem.monitor(p.x, p.lam)
    special: list[SpecialPoint] = [_target_point(p, i) for i, p in enumerate(points)
                                   if p.lam in options.targets]
    for p in points[:-1]:
        p.release()
    ds = min(abs(options.ds), options.ds_max)
    steps, stop_reason = 0, None
    heading = 0.0  # sign of the first nonzero change of lam (for stop_at_fold)
    while stop_reason is None:
        if steps >= options.max_steps:
            stop_reason = "max_steps"
            break
        P = points[-1]
        N, why = _step(problem, P, ds, options)
        if N is None:
            ds *= options.shrink
            if ds < options.ds_min:
                stop_reason = f"step size below ds_min = {options.ds_min:g} at lam = {P.lam:.10g}: {why}"
            continue
        steps += 1
        bound = options.lam_max if N.lam > options.lam_max else options.lam_min if N.lam < options.lam_min else None
        if bound is not None:
            N, why = _land(problem, P, N, bound, options)
            if N is None:
                stop_reason = f"could not land on lam = {bound:.10g}: {why}"
                break
            stop_reason = "lam_max" if bound == options.lam_max else "lam_min"
        landed, why = _targets_between(problem, P, N, options)
        if landed is None:  # a target inside the step could not be landed on: retry a shorter step
            steps -= 1
            stop_reason = None
            ds *= options.shrink
            if ds < options.ds_min:
                stop_reason = f"step size below ds_min = {options.ds_min:g} at lam = {P.lam:.10g}: {why}"
            continue
        new_points = landed + [N]
        found = locate(problem, P, N, options) if options.detect else []
        for sp in found:
            index = len(points) + next(i for i, q in enumerate(new_points) if q.s > sp.s or q is N)
            special.append(replace(sp, index=index))
        for q in new_points:
            q.monitor = problem.monitor(q.x, q.lam)
            if q.lam in options.targets:
                special.append(_target_point(q, len(points)))
            points.append(q)
            if q is not N:
                q.release()
        special.sort(key=lambda p: p.s)
        P.release()
        reason = problem.stop(N.x, N.lam)
        if reason is not None and stop_reason is None:
            stop_reason = str(reason)
        if options.stop_at_fold and stop_reason is None:
            turn = math.copysign(1.0, N.lam - P.lam) if N.lam != P.lam else 0.0
            if heading == 0.0:
                heading = turn
            elif turn == -heading:
                stop_reason = "fold"
        if callback is not None:
            callback(dict(step=steps, lam=N.lam, s=N.s, ds=N.ds, n_negative=N.n_negative,
                          iterations=N.iterations, chord_iterations=N.chord_iterations,
                          n_special=len(special), monitor=N.monitor))
        if N.iterations <= options.fast_iterations:
            ds = min(ds * options.grow, options.ds_max)
    return _branch(points, special, stop_reason)


def _step(problem: ResolvedProblem, P: Point, ds: float, options: ContinuationOptions):
    g = problem.riesz(P.t)
    N, why = correct(problem, P.z + ds * P.t, g, float(g @ P.z) + ds, options.newton, P.t,
                     chord_with=Chord.at(P, options))
    if N is None:
        return None, why
    secant = N.z - P.z
    cos_t = problem.inner(N.t, P.t)
    cos_s = problem.inner(secant, P.t) / problem.norm(secant)
    angle = math.degrees(math.acos(min(1.0, min(cos_t, cos_s))))
    if angle > options.max_step_angle_deg:
        return None, f"step angle {angle:.1f} deg > {options.max_step_angle_deg:g} deg"
    N.s, N.ds = P.s + ds, ds
    return N, ""


def _land(problem: ResolvedProblem, P: Point, N: Point, lam_value: float, options: ContinuationOptions):
    """The point with lam = lam_value between P and N (corrector from the secant interpolation)."""
    w = (lam_value - P.lam) / (N.lam - P.lam)
    guess = P.z + w * (N.z - P.z)
    e = np.zeros(P.z.size)
    e[-1] = 1.0
    near, far = (P, N) if w < 0.5 else (N, P)
    point, why = correct(problem, guess, e, lam_value, options.newton, P.t,
                         chord_with=Chord.at(near, options) or Chord.at(far, options))
    if point is None:
        return None, why
    point.z[-1] = lam_value  # exactly (Newton solved it to roundoff)
    point.ds = problem.inner(point.z - P.z, P.t)
    point.s = P.s + point.ds
    return point, ""


def _targets_between(problem, P: Point, N: Point, options: ContinuationOptions) -> tuple[list[Point] | None, str]:
    """Landed points for targets strictly between lam_P and lam_N (N itself may be one), by s;
    (None, why) when one cannot be landed on (the caller retries a shorter step)."""
    landed = []
    for target in options.targets:
        if (P.lam - target) * (N.lam - target) < 0:
            point, why = _land(problem, P, N, target, options)
            if point is None:
                return None, f"could not land on target lam = {target:.10g}: {why}"
            landed.append(point)
    return sorted(landed, key=lambda p: p.s), ""


def _target_point(p: Point, index: int) -> SpecialPoint:
    return SpecialPoint(kind="target", index=index, lam=p.lam, x=p.x.copy(), s=p.s, tangent=p.t.copy(),
                        n_negative_before=p.n_negative, n_negative_after=p.n_negative,
                        bracket_lam=(p.lam, p.lam), bracket_s=(p.s, p.s))


def _branch(points: list[Point], special: list[SpecialPoint], stop_reason: str) -> Branch:
    keys = list(points[0].monitor)
    for p in points:
        if list(p.monitor) != keys:
            raise ValueError(f"problem.monitor returned keys {list(p.monitor)} at lam = {p.lam}, expected {keys}")
    return Branch(lam=np.array([p.lam for p in points]), x=np.array([p.x for p in points]),
                  s=np.array([p.s for p in points]), n_negative=np.array([p.n_negative for p in points]),
                  step_size=np.array([p.ds for p in points]),
                  newton_iterations=np.array([p.iterations for p in points]),
                  monitor={k: np.array([p.monitor[k] for p in points]) for k in keys},
                  special_points=special, stop_reason=stop_reason)
