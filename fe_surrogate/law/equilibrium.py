"""Equilibria of a reduced force law at a fixed compression, with its exact gradient and Hessian.

One solver for every caller: the FE validation of a fitted law (`fe_surrogate.law.switching_law`,
`fe_surrogate.law.validation_global`) and the robot's gaits (`crawler.robot.states`). numpy only;
nothing of the FE stack is imported, so the robot layers may use it.

A law is any object with

* ``evaluate(eps, gamma, delta_bar)`` -> (w, dw/deps, dw/dgamma, dw/ddelta_bar, outside), the
  dimensionless potential w = W/(mu L^2 depth) and its gradient (`outside`: True outside the
  law's validity domain), and
* ``hessian(eps, gamma, delta_bar)`` -> (3, 3) second derivatives, axes (eps, gamma, delta_bar),

for instance `fe_surrogate.law.force_law.ForceLaw` or `crawler.robot.law.LatticeLaw`.
eps = u_a/H (compression), gamma = u_s/H (shear), delta_bar = delta/(2r) (hole opening).

At fixed eps the state is x = (gamma, delta_bar). The shear is always free (F_s = dw/dgamma = 0);
the hole carries the dimensionless force f = dw/ddelta_bar (f > 0 pushes the hole open; f = 0 at
a rest state). An equilibrium is stable under hole-force control (`is_stable`) when the
(gamma, delta_bar) block of the Hessian is positive definite; it loses that stability at a fold in
f or a bifurcation, where the path of F_s = 0 in the (gamma, delta_bar) plane is followed by
pseudo-arclength steps (`walk`).

* `gradient`, `hessian`, `is_stable`, `law_point`: the law at one state;
* `solve`: Newton for dw/dgamma = 0 and dw/ddelta_bar = f (or a pseudo-arclength corrector);
* `walk`: pseudo-arclength steps along F_s = 0 at fixed eps;
* `follow`: an equilibrium branch followed in (eps, f);
* `stability_boundary`: where a branch in eps loses stability, bisected;
* `descend`: the energy minimum of w - f delta_bar a relaxation from a guess reaches.
"""
from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

# Newton steps shorter than this (in gamma, delta_bar) on a positive definite Hessian are taken
# without the energy line search of `descend`.
_LOCAL_NEWTON_STEP = 1e-4
_DET_ROUND_OFF = 1e-12  # relative round-off of the 2 x 2 determinant below which it counts as zero
_SINGULAR_SHIFT = 1e-12  # shift of an exactly singular Newton Jacobian, relative to its largest entry


class Law(Protocol):
    """What the solver needs of a force law (module docstring)."""

    def evaluate(self, eps, gamma, delta_bar) -> tuple: ...

    def hessian(self, eps, gamma, delta_bar) -> Any: ...


class NoSolution(ValueError):
    """A Newton solve or continuation step that did not converge (the caller may retry smaller)."""


def gradient(law: Law, eps: float, x) -> tuple[np.ndarray, bool]:
    """(dw/dgamma, dw/ddelta_bar) at (eps, gamma, delta_bar) = (eps, *x), and the outside flag.

    Raises:
        ValueError: the law returns a non-finite gradient.
    """
    _, _, w_g, w_d, outside = law.evaluate(float(eps), float(x[0]), float(x[1]))
    g = np.array([float(w_g), float(w_d)])
    if not np.all(np.isfinite(g)):
        raise ValueError(f"force law returned a non-finite gradient at eps={eps}, x={tuple(x)}")
    return g, bool(outside)


def hessian(law: Law, eps: float, x) -> np.ndarray:
    """The exact (gamma, delta_bar) block of the law's Hessian at (eps, *x)."""
    return np.asarray(law.hessian(float(eps), float(x[0]), float(x[1])), dtype=float)[1:, 1:]


def is_stable(hess: np.ndarray) -> bool:
    """Stable under hole-force control with the shear free: the (gamma, delta_bar) block is positive
    definite. A determinant zero to round-off (below _DET_ROUND_OFF |w_gg w_dd|) counts as stable:
    the Hessian cannot decide there, and such a state is a degenerate minimum where it occurs (the
    quartic shear well of the analytic TEST law at eps = 0)."""
    det = hess[0, 0] * hess[1, 1] - hess[0, 1] * hess[1, 0]
    return bool(hess[0, 0] > 0.0 and det > -_DET_ROUND_OFF * abs(hess[0, 0] * hess[1, 1]))


@dataclass(frozen=True)
class LawPoint:
    """The law at a state (eps, gamma, delta_bar): f = dw/ddelta_bar (dimensionless hole force), w,
    the (gamma, delta_bar) Hessian block and the outside flag."""

    eps: float
    gamma: float
    delta_bar: float
    f: float
    w: float
    hess: np.ndarray
    outside: bool

    @property
    def force_stable(self) -> bool:
        """Stable with F_n prescribed (gamma and delta_bar free): `is_stable` of the block."""
        return is_stable(self.hess)

    @property
    def det(self) -> float:
        return float(np.linalg.det(self.hess))


def law_point(law: Law, eps: float, x) -> LawPoint:
    """`LawPoint` of the law at (eps, *x)."""
    w, _, _, w_d, outside = law.evaluate(float(eps), float(x[0]), float(x[1]))
    return LawPoint(float(eps), float(x[0]), float(x[1]), float(w_d), float(w), hessian(law, eps, x), bool(outside))


def solve(law: Law, eps: float, x0, force: float = 0.0, *, tol: float, max_iter: int = 60,
          max_jump: float = math.inf, plane: np.ndarray | None = None) -> np.ndarray:
    """Newton with the exact Hessian for dw/dgamma = 0 and dw/ddelta_bar = force at eps from x0,
    each step at most max_jump long, until the residual's norm is below tol; with `plane` = t (a
    unit 2-vector) the second equation is t . (x - x0) = 0 instead (a pseudo-arclength corrector).

    Raises:
        NoSolution: no convergence in max_iter steps, or a singular Jacobian.
    """
    x0 = np.array(x0, dtype=float)
    x = x0.copy()
    for _ in range(max_iter):
        g, _ = gradient(law, eps, x)
        hess = hessian(law, eps, x)
        if plane is None:
            residual, jacobian = g - np.array([0.0, force]), hess
        else:
            residual, jacobian = np.array([g[0], plane @ (x - x0)]), np.array([hess[0], plane])
        if np.linalg.norm(residual) < tol:
            return x
        try:
            dx = np.linalg.solve(jacobian, residual)
        except np.linalg.LinAlgError:
            dx = _regularized_step(jacobian, residual, eps, x)
        x = x - dx * min(1.0, max_jump / np.linalg.norm(dx))
    raise NoSolution(f"no convergence in {max_iter} Newton steps from {tuple(x0)} at eps={eps}")


def _regularized_step(jacobian: np.ndarray, residual: np.ndarray, eps: float, x: np.ndarray) -> np.ndarray:
    """The Newton step where the Jacobian is exactly singular (a degenerate state, such as the
    quartic shear well of the analytic TEST law at eps = 0, whose valley has no curvature): the
    Jacobian shifted by _SINGULAR_SHIFT of its largest entry, a long step along the flat direction
    (the caller clips it to max_jump) from which Newton goes on.

    Raises:
        NoSolution: the Jacobian is zero.
    """
    shift = _SINGULAR_SHIFT * float(np.abs(jacobian).max())
    try:
        return np.linalg.solve(jacobian + shift * np.eye(2), residual)
    except np.linalg.LinAlgError:
        raise NoSolution(f"singular Jacobian at eps={eps}, x={x}") from None


def tangent(hess: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Unit tangent of the curve dw/dgamma = 0 (normal to (w_gg, w_gd)), oriented along `previous`
    (`previous` itself where that normal vanishes)."""
    t = np.array([-hess[0, 1], hess[0, 0]])
    n = np.linalg.norm(t)
    if n < 1e-14:
        return previous
    t /= n
    return t if previous is None or t @ previous >= 0.0 else -t


def rising_tangent(hess: np.ndarray, sense: int) -> np.ndarray:
    """The tangent along which f = dw/ddelta_bar rises (sense +1) or falls (-1) at a stable state:
    with t = (-w_gd, w_gg) / |.|, df/ds = det / |.| > 0 there."""
    return tangent(hess, sense * np.array([-hess[0, 1], hess[0, 0]]))


def corrector(law: Law, eps: float, x: np.ndarray, t: np.ndarray, length: float, *, tol: float,
              max_iter: int = 60, max_jump: float = math.inf) -> tuple[np.ndarray, np.ndarray] | None:
    """The point of F_s = 0 at eps on the plane normal to t through x + length t, and its Hessian
    block; None when the corrector fails or lands more than 2 length from x (another branch)."""
    try:
        x_new = solve(law, eps, x + length * t, tol=tol, max_iter=max_iter, max_jump=max_jump, plane=t)
    except NoSolution:
        return None
    if np.linalg.norm(x_new - x) > 2.0 * length:
        return None
    return x_new, hessian(law, eps, x_new)


@dataclass(frozen=True)
class PathStep:
    """One accepted step of `walk`: from x_prev along the unit tangent t_prev to x (Hessian block
    hess), of chord `length`; `h` the arclength step that was taken."""

    x_prev: np.ndarray
    t_prev: np.ndarray
    x: np.ndarray
    hess: np.ndarray
    h: float
    length: float


def walk(law: Law, eps: float, x: np.ndarray, t: np.ndarray, *, step: float, tol: float,
         max_iter: int = 60, max_jump: float = math.inf) -> Iterator[PathStep]:
    """Pseudo-arclength continuation of F_s = dw/dgamma = 0 at eps from x along the unit tangent t,
    in steps of `step` (halved where the corrector fails), the tangent re-oriented along the last
    one after each step. The caller stops it.

    Raises:
        NoSolution: the step fell below 1e-4 step (the path ends).
    """
    x, t = np.array(x, dtype=float), np.array(t, dtype=float)
    while True:
        h = step
        while (found := corrector(law, eps, x, t, h, tol=tol, max_iter=max_iter, max_jump=max_jump)) is None:
            h *= 0.5
            if h < 1e-4 * step:
                raise NoSolution(f"the path of F_s = 0 at eps={eps} ends at {tuple(x)}")
        x_new, hess = found
        yield PathStep(x, t, x_new, hess, h, float(np.linalg.norm(x_new - x)))
        x, t = x_new, tangent(hess, t)


def follow(law: Law, x: np.ndarray, begin: tuple[float, float], end: tuple[float, float], n_steps: int, *,
           tol: float, max_iter: int = 60, max_jump: float = math.inf, name: str = "force law"
           ) -> Iterator[tuple[float, float, np.ndarray, bool]]:
    """Follow the equilibrium branch through x at (eps, f) = begin towards end, in n_steps equal
    steps (halved where Newton fails or lands farther than max_jump from the secant prediction,
    i.e. at a fold), yielding (eps, f, x, stable) at every step taken (the last one at end).

    Raises:
        ValueError: the branch ends (no step converges: a fold) or leaves the validity domain.
    """
    begin_, end_ = np.asarray(begin, dtype=float), np.asarray(end, dtype=float)
    s, ds, slope = 0.0, 1.0 / n_steps, np.zeros(2)
    while s < 1.0:
        h = min(ds, 1.0 - s)
        eps, force = begin_ + (s + h) * (end_ - begin_)
        predicted = x + h * slope
        try:
            x_new = solve(law, eps, predicted, force, tol=tol, max_iter=max_iter, max_jump=max_jump)
            if np.linalg.norm(x_new - predicted) > max_jump:
                raise NoSolution(f"jumped from {predicted} to {x_new}")
        except NoSolution as exc:
            ds = 0.5 * h
            if ds < 1e-4 / n_steps:
                raise ValueError(f"the followed branch of {name!r} ends near eps={eps:.6g}, f={force:.6g} ({exc})") from None
            continue
        if gradient(law, eps, x_new)[1]:
            raise ValueError(f"the followed branch of {name!r} leaves its validity domain at eps={eps:.6g}, x={x_new}")
        slope, x, s, ds = (x_new - x) / h, x_new, s + h, min(2.0 * h, 1.0 / n_steps)
        yield float(eps), float(force), x, is_stable(hessian(law, eps, x))


def stability_boundary(law: Law, eps_stable: float, x_stable: np.ndarray, eps_unstable: float,
                       x_unstable: np.ndarray, *, eps_tol: float, tol: float, max_iter: int = 60,
                       max_jump: float = math.inf, same_branch: float = math.inf) -> tuple[float, np.ndarray, float]:
    """Bisect in eps, to eps_tol, where the unloaded branch through the stable state x_stable at
    eps_stable and the unstable one x_unstable at eps_unstable loses stability; Newton at each
    midpoint from the linear interpolation of the bracketing states. A midpoint counts as stable
    when Newton converges there, the state is stable and lies within `same_branch` (in
    (gamma, delta_bar)) of the last stable state. Returns (last stable eps, its state, the
    unstable end of the bracket)."""
    (lo, x_lo), (hi, x_hi) = (eps_stable, np.asarray(x_stable, dtype=float)), (eps_unstable, x_unstable)
    while hi - lo > eps_tol:
        mid = 0.5 * (lo + hi)
        guess = x_lo + (mid - lo) / (eps_unstable - lo) * (np.asarray(x_hi) - x_lo)
        try:
            x_mid = solve(law, mid, guess, tol=tol, max_iter=max_iter, max_jump=max_jump)
        except NoSolution:
            x_mid = None
        if (x_mid is not None and is_stable(hessian(law, mid, x_mid))
                and np.abs(x_mid - x_lo).sum() < same_branch):
            lo, x_lo = mid, x_mid
        else:
            hi = mid
    return lo, x_lo, hi


def descend(law: Law, eps: float, x: np.ndarray, force: float, *, tol: float, max_iter: int = 60,
            max_jump: float = math.inf, what: str = "energy minimum", name: str = "force law") -> np.ndarray:
    """The energy minimum of w - force delta_bar at eps reached from x: Newton steps on the
    Hessian shifted to be positive definite (Levenberg), at most max_jump long, with Armijo
    backtracking on the energy (approximately where the lattice relaxes to from x).

    Raises:
        ValueError: x is (to tol) an equilibrium that is not a minimum (a saddle or maximum: no
            direction to relax in), or no minimum within max_iter steps.
    """

    def energy(y: np.ndarray) -> float:
        return float(law.evaluate(float(eps), float(y[0]), float(y[1]))[0]) - force * y[1]

    x = np.array(x, dtype=float)
    for _ in range(max_iter):
        g = gradient(law, eps, x)[0] - np.array([0.0, force])
        hess = hessian(law, eps, x)
        low, high = np.linalg.eigvalsh(hess)
        if np.linalg.norm(g) < tol:
            if low <= 0.0:
                raise ValueError(f"{what} search at eps={eps} ended on an unstable equilibrium {x} of {name!r}")
            return x
        shift = 0.0 if low > 0.0 else 1e-3 * abs(high) - low
        p = -np.linalg.solve(hess + shift * np.eye(2), g)
        if low > 0.0 and np.linalg.norm(p) < _LOCAL_NEWTON_STEP:
            # near a minimum: plain Newton (the energy decrease of such a step is below the
            # round-off of w, so the line search below could only stall)
            x = x + p
            continue
        p *= min(1.0, max_jump / np.linalg.norm(p))
        a, e0 = 1.0, energy(x)
        while energy(x + a * p) > e0 + 1e-4 * a * (g @ p) and a > 1e-12:
            a *= 0.5
        x = x + a * p
    raise ValueError(f"{what} search at eps={eps} found no energy minimum of {name!r} in {max_iter} steps")
