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

__all__ = ["continuation", "start_point", "trace"]


def continuation(problem, x0: np.ndarray, lam0: float, options: ContinuationOptions = ContinuationOptions(),
                 *, callback: Callable[[dict], None] | None = None) -> Branch:
    """Trace the branch through (x0, lam0); x0 is first corrected at fixed lam0.

    The initial direction has lam increasing if ``options.ds > 0``.
    ``callback(info)`` is called after every accepted step with a dict (step,
    lam, s, ds, n_negative, iterations (corrector iterations with a fresh
    factorization: Newton iterations and chord refactorizations),
    chord_iterations, n_special, monitor).
    """
    if not options.lam_min <= lam0 <= options.lam_max:
        raise ValueError(f"lam0 = {lam0} is outside [lam_min, lam_max] = [{options.lam_min}, {options.lam_max}]")
    ad = resolve(problem, options.theta)
    return trace(ad, [start_point(ad, x0, lam0, options)], options, callback=callback)


def start_point(problem: ResolvedProblem, x0, lam0: float, options: ContinuationOptions) -> Point:
    """Equilibrium at fixed lam0 near x0, with its tangent (lam increasing if ds > 0)."""
    x0 = np.asarray(x0, dtype=float)
    z0 = np.append(x0, float(lam0))
    e = np.zeros(z0.size)
    e[-1] = 1.0
    point, why = correct(problem, z0, e, float(lam0), options.newton, math.copysign(1.0, options.ds) * e)
    if point is None:
        raise RuntimeError(f"no equilibrium found at lam0 = {lam0}: {why}")
    return point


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
        new_points = _targets_between(problem, P, N, options) + [N]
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


def _targets_between(problem, P: Point, N: Point, options: ContinuationOptions) -> list[Point]:
    """Landed points for targets strictly between lam_P and lam_N (N itself may be one), by s."""
    landed = []
    for target in options.targets:
        if (P.lam - target) * (N.lam - target) < 0:
            point, why = _land(problem, P, N, target, options)
            if point is None:
                raise RuntimeError(f"could not land on target lam = {target:.10g}: {why}")
            landed.append(point)
    return sorted(landed, key=lambda p: p.s)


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
