"""States of a force law (`crawler.robot.law.LatticeLaw`) at a fixed compression eps,
computed from its `evaluate` alone (the (gamma, delta_bar) Hessian by central differences of its gradient):

* `rest_state`: the natural (symmetric) rest state, followed in eps from the
  undeformed lattice, or the rest state nearest a given guess;
* `local_switching`: the local gait's cycle under bellow force control with
  the shear free (F_s = dw/dgamma = 0): the forward switching point (the
  analog of the FE's NB1), the sheared rest state the forward snap lands in
  once the force is released (ES1) and the return switching point (NLP1);
* `force_controlled_cycle`: the local cycle under a quasi-static bellow force
  pushed to and pulled to given hole forces (shear free): per leg (push,
  release, pull, unpull) the bellow's positive and net work, exact, with the
  snaps paid at constant force;
* `global_switching`: the global gait's quasi-static switch by compression
  (shear and hole free): the natural rest state at the low compression, the
  sheared rest state at the high one, the stride and the work between them
  (the FE's `fe_surrogate.studies.global_switching`).

Hole force: f = dw/ddelta_bar (dimensionless; f > 0 pushes the hole open). At
robot scale the bellow force is F_n = f mu L^2 depth / (2 r) (N; = f
`LatticeParams.energy_scale / (2 hole_radius)`), and the FE reports' F_bar =
F_n / (mu L depth) = f L / (2 r).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from crawler.robot.law import LatticeLaw


# Newton steps shorter than this (in gamma, delta_bar) on a positive definite Hessian are taken
# without the energy line search of `_descend`.
_LOCAL_NEWTON_STEP = 1e-4


@dataclass(frozen=True)
class StateSearch:
    """Numerical settings of the law's state computations (all dimensionless).

    Attributes:
        tol: Newton converges when the norm of the force residual
            (dw/dgamma, dw/ddelta_bar - f) is below tol.
        max_iter: Newton (and descent) iterations per solve.
        fd_step: central-difference step of the Hessian, in gamma and delta_bar.
        eps_step: largest compression step of the natural rest path from eps = 0.
        path_step: arclength step, in the (gamma, delta_bar) plane, of the
            bellow-force paths.
        max_arclength: the longest bellow-force path searched for a switching point.
        max_jump: the farthest (in (gamma, delta_bar)) a continuation step may land
            from its prediction; farther, the step is halved (a jump to another
            branch is not the path).
        release_steps: force steps in which the landed sheared state is unloaded.
        overshoot: the landing force is (1 + overshoot) x the forward switching force.
    """

    tol: float = 1e-12
    max_iter: int = 60
    fd_step: float = 1e-6
    eps_step: float = 2e-3
    path_step: float = 2e-3
    max_arclength: float = 2.0
    max_jump: float = 0.05
    release_steps: int = 20
    overshoot: float = 0.2

    def __post_init__(self) -> None:
        for name in ("tol", "fd_step", "eps_step", "path_step", "max_arclength", "max_jump", "overshoot"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"StateSearch.{name} must be a positive finite number, got {value!r}")
        for name in ("max_iter", "release_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"StateSearch.{name} must be an int >= 1, got {value!r}")


@dataclass(frozen=True)
class SwitchingPoint:
    """Where an equilibrium under bellow force control (shear free) loses stability.

    Attributes:
        eps: compression (1).
        gamma, delta_bar: the state (1).
        force: the hole force f = dw/ddelta_bar there (dimensionless, > 0 opens the
            hole); the bellow force needed to switch, F_n = f mu L^2 depth / (2 r) (N).
    """

    eps: float
    gamma: float
    delta_bar: float
    force: float


@dataclass(frozen=True)
class LocalSwitching:
    """The local gait's cycle at one compression, from the law alone (`local_switching`).

    Attributes:
        eps: compression (1).
        symmetric: the symmetric rest state (gamma, delta_bar) the cycle starts from
            (`rest_state`: natural, or relaxed from a guess; FE's EP1).
        forward: where the symmetric state's bellow-force path loses stability; its
            force (> 0) is the forward switching force (FE's NB1).
        sheared: the rest state (gamma, delta_bar) the forward snap lands in once
            the bellow force is released (FE's ES1).
        back: where the sheared state's path, reducing the bellow force, loses
            stability; its force is the return switching force (FE's NLP1; < 0
            when the sheared state is stable unloaded).
    """

    eps: float
    symmetric: tuple[float, float]
    forward: SwitchingPoint
    sheared: tuple[float, float]
    back: SwitchingPoint

    @property
    def stride_gamma(self) -> float:
        """The quasi-static stride of one local cycle in units of H: |gamma_sheared - gamma_symmetric|
        (each stroke slides the free fixture by the change of u_s = gamma H)."""
        return abs(self.sheared[0] - self.symmetric[0])

    @property
    def shear_sign(self) -> int:
        """The sign of gamma in the sheared state (+1 or -1): `LocalGait.shear_sign`."""
        return 1 if self.sheared[0] >= 0.0 else -1


class _NoSolution(ValueError):
    """A Newton solve or continuation step that did not converge (the caller may retry smaller)."""


def _gradient(law: LatticeLaw, eps: float, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """(dw/dgamma, dw/ddelta_bar) at (eps, gamma, delta_bar) = (eps, *x), and the outside flag."""
    _, _, w_g, w_d, outside = law.evaluate(eps, x[0], x[1])
    g = np.array([float(w_g), float(w_d)])
    if not np.all(np.isfinite(g)):
        raise ValueError(f"force law {law.name!r} returned a non-finite gradient at eps={eps}, x={x}")
    return g, bool(outside)


def _hessian(law: LatticeLaw, eps: float, x: np.ndarray, fd_step: float) -> np.ndarray:
    """The symmetrized (gamma, delta_bar) Hessian of w by central differences of the gradient."""
    hessian = np.empty((2, 2))
    for k in range(2):
        dx = np.zeros(2)
        dx[k] = fd_step
        hessian[:, k] = (_gradient(law, eps, x + dx)[0] - _gradient(law, eps, x - dx)[0]) / (2.0 * fd_step)
    return 0.5 * (hessian + hessian.T)


def _stable(hessian: np.ndarray) -> bool:
    """Stable under bellow force control with the shear free: the Hessian is positive definite."""
    return bool(hessian[0, 0] > 0.0 and np.linalg.det(hessian) > 0.0)


def _equilibrium(
    law: LatticeLaw, eps: float, x0: np.ndarray, force: float, options: StateSearch, plane: np.ndarray | None = None
) -> np.ndarray:
    """Newton for dw/dgamma = 0 and dw/ddelta_bar = force from x0, each step at most
    options.max_jump long; with `plane` = t (a unit 2-vector), the second equation is replaced
    by t . (x - x0) = 0 (a pseudo-arclength corrector).

    Raises:
        _NoSolution: no convergence in options.max_iter steps, or a singular Jacobian.
    """
    x = np.array(x0, dtype=float)
    for _ in range(options.max_iter):
        g, _ = _gradient(law, eps, x)
        hessian = _hessian(law, eps, x, options.fd_step)
        if plane is None:
            residual, jacobian = g - np.array([0.0, force]), hessian
        else:
            residual, jacobian = np.array([g[0], plane @ (x - x0)]), np.array([hessian[0], plane])
        if np.linalg.norm(residual) < options.tol:
            return x
        try:
            dx = np.linalg.solve(jacobian, residual)
        except np.linalg.LinAlgError:
            raise _NoSolution(f"singular Jacobian at eps={eps}, x={x}") from None
        x = x - dx * min(1.0, options.max_jump / np.linalg.norm(dx))
    raise _NoSolution(f"no convergence in {options.max_iter} Newton steps from {x0} at eps={eps}")


def _follow(
    law: LatticeLaw, x: np.ndarray, begin: tuple[float, float], end: tuple[float, float], n_steps: int, options: StateSearch
) -> Iterator[tuple[float, float, np.ndarray, bool]]:
    """Follow the equilibrium branch through x at (eps, force) = begin towards end, in n_steps equal
    steps (halved where Newton fails or lands farther than max_jump from the secant prediction,
    i.e. at a fold), yielding (eps, force, x, stable) at every step taken (the last one at end).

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
            x_new = _equilibrium(law, eps, predicted, force, options)
            if np.linalg.norm(x_new - predicted) > options.max_jump:
                raise _NoSolution(f"jumped from {predicted} to {x_new}")
        except _NoSolution as exc:
            ds = 0.5 * h
            if ds < 1e-4 / n_steps:
                raise ValueError(f"the followed branch of {law.name!r} ends near eps={eps:.6g}, f={force:.6g} ({exc})") from None
            continue
        if _gradient(law, eps, x_new)[1]:
            raise ValueError(f"the followed branch of {law.name!r} leaves its validity domain at eps={eps:.6g}, x={x_new}")
        slope, x, s, ds = (x_new - x) / h, x_new, s + h, min(2.0 * h, 1.0 / n_steps)
        yield float(eps), float(force), x, _stable(_hessian(law, eps, x, options.fd_step))


def _continue(
    law: LatticeLaw, x: np.ndarray, begin: tuple[float, float], end: tuple[float, float], n_steps: int, options: StateSearch
) -> np.ndarray:
    """The state at end of the branch through x at (eps, force) = begin (`_follow`), which must be
    stable there. A stretch on the way where the branch is not stable and then regains stability
    is passed through (e.g. a fitted law's noise at a marginally stable reference state); it is
    named in the error if the end is unstable.

    Raises:
        ValueError: the branch ends (a fold), leaves the validity domain, or is unstable at end.
    """
    lost = None
    for eps, force, x, stable in _follow(law, x, begin, end, n_steps, options):
        lost = None if stable else lost or (eps, force)
    if lost is not None:
        raise ValueError(f"the followed branch of {law.name!r} is unstable at eps={eps:.6g}, f={force:.6g}, x={x} "
                         f"(unstable since eps={lost[0]:.6g}, f={lost[1]:.6g}: a bifurcation the lattice would leave)")
    return x


def _descend(law: LatticeLaw, eps: float, x: np.ndarray, force: float, options: StateSearch, what: str) -> np.ndarray:
    """The energy minimum of w - force delta_bar at eps reached from x: Newton steps on the
    Hessian shifted to be positive definite (Levenberg), at most max_jump long, with Armijo
    backtracking on the energy (approximately where the lattice relaxes to from x).

    Raises:
        ValueError: x is (to options.tol) an equilibrium that is not a minimum (a saddle or
            maximum: no direction to relax in), or no minimum within options.max_iter steps.
    """

    def energy(y: np.ndarray) -> float:
        return float(law.evaluate(eps, y[0], y[1])[0]) - force * y[1]

    for _ in range(options.max_iter):
        g = _gradient(law, eps, x)[0] - np.array([0.0, force])
        hessian = _hessian(law, eps, x, options.fd_step)
        low, high = np.linalg.eigvalsh(hessian)
        if np.linalg.norm(g) < options.tol:
            if low <= 0.0:
                raise ValueError(f"{what} search at eps={eps} ended on an unstable equilibrium {x} of {law.name!r}")
            return x
        shift = 0.0 if low > 0.0 else 1e-3 * abs(high) - low
        p = -np.linalg.solve(hessian + shift * np.eye(2), g)
        if low > 0.0 and np.linalg.norm(p) < _LOCAL_NEWTON_STEP:
            # near a minimum: plain Newton (the energy decrease of such a step is below the
            # round-off of w, so the line search below could only stall)
            x = x + p
            continue
        p *= min(1.0, options.max_jump / np.linalg.norm(p))
        a, e0 = 1.0, energy(x)
        while energy(x + a * p) > e0 + 1e-4 * a * (g @ p) and a > 1e-12:
            a *= 0.5
        x = x + a * p
    raise ValueError(f"{what} search at eps={eps} found no energy minimum of {law.name!r} in {options.max_iter} steps")


def rest_state(
    law: LatticeLaw, eps: float, start: tuple[float, float] | None = None, options: StateSearch = StateSearch()
) -> tuple[float, float]:
    """A stable equilibrium (gamma, delta_bar) of the unloaded lattice (F_s = F_n = 0) at compression eps.

    Without `start`, the natural rest state (the quasi-static loading the glides apply): the
    undeformed lattice (gamma = delta_bar = 0, polished by Newton into the law's equilibrium
    nearest it) at eps = 0, followed in compression steps of at most options.eps_step to eps
    with Newton at each step. The branch must stay inside the validity domain and be stable
    at eps; a stretch on the way where it is not stable and then regains stability is passed
    through (a fitted law's noise near a reference state of marginal shear stiffness, as the
    analytic TEST law's at eps = 0). With `start` (e.g. near the sheared state; see also
    `local_switching`), the energy minimum at eps reached by a descent from that guess.
    Stable: the (gamma, delta_bar) Hessian, from central differences of the law's gradient,
    is positive definite.

    Raises:
        ValueError: eps is not a finite number >= 0, no convergence (a fold on the way), a
            saddle or maximum instead of a minimum (at eps, or as the start), or a state
            outside the law's validity domain (on the way or at eps).
    """
    if isinstance(eps, bool) or not isinstance(eps, int | float) or not (math.isfinite(eps) and eps >= 0.0):
        raise ValueError(f"compression eps must be a finite number >= 0, got {eps!r}")
    eps = float(eps)
    if start is None:
        try:
            x = _equilibrium(law, 0.0, np.zeros(2), 0.0, options)
        except _NoSolution as exc:
            raise ValueError(f"no equilibrium of {law.name!r} near the undeformed state at eps = 0: {exc}") from None
        if eps > 0.0:
            x = _continue(law, x, (0.0, 0.0), (eps, 0.0), math.ceil(eps / options.eps_step), options)
    else:
        x = _descend(law, eps, np.array(start, dtype=float), 0.0, options, f"rest state from {start}")
    _check_stable_inside(law, eps, x, options, "rest state")
    return float(x[0]), float(x[1])


def _check_stable_inside(law: LatticeLaw, eps: float, x: np.ndarray, options: StateSearch, what: str) -> None:
    """ValueError naming `what` unless x is a stable state inside the law's validity domain."""
    if not _stable(_hessian(law, eps, x, options.fd_step)):
        raise ValueError(f"{what} search at eps={eps} ended on an unstable equilibrium {x} of {law.name!r}")
    if _gradient(law, eps, x)[1]:
        raise ValueError(f"{what} {x} at eps={eps} lies outside the validity domain of {law.name!r}")


def _tangent(hessian: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Unit tangent of the curve dw/dgamma = 0, oriented along `previous`."""
    t = np.array([-hessian[0, 1], hessian[0, 0]])
    t /= np.linalg.norm(t)
    return t if t @ previous >= 0.0 else -t


def _switching_point(
    law: LatticeLaw, eps: float, x: np.ndarray, sense: int, options: StateSearch, until: float | None = None
) -> tuple[SwitchingPoint | None, np.ndarray, np.ndarray, np.ndarray]:
    """Follow the equilibria of dw/dgamma = 0 (F_s = 0) at eps from the stable state x with the
    hole force f = dw/ddelta_bar rising (sense +1) or falling (-1), by pseudo-arclength steps of
    options.path_step in (gamma, delta_bar), to the first state that is not stable under force
    control (det of the Hessian through 0: a fold in f or a bifurcation), located by bisection
    of the last step. With `until`, the path stops where the force reaches `until` first.

    Returns (the switching point, or None when the force reached `until` first; the last stable
    state: the switching point's, or the state at f = until; the path tangent and the Hessian at
    the switching point, or at the last path point before `until`). Along the path (stable: f and
    delta_bar both move with `sense`) dw = f d delta_bar.

    Raises:
        ValueError: the path leaves the validity domain (or the switching point lies
            outside it), ends, or stays stable for options.max_arclength.
    """
    hessian = _hessian(law, eps, x, options.fd_step)
    # with t = (-w_gd, w_gg) / |.|, df/ds = det / |.| > 0 while stable: that t raises f
    t = _tangent(hessian, sense * np.array([-hessian[0, 1], hessian[0, 0]]))
    kind = "forward (rising force)" if sense > 0 else "return (falling force)"
    arclength, h = 0.0, options.path_step

    def step(length: float) -> tuple[np.ndarray, np.ndarray] | None:
        """The corrected point at arclength `length` along t from x and its Hessian (None if none)."""
        try:
            x_new = _equilibrium(law, eps, x + length * t, 0.0, options, plane=t)
        except _NoSolution:
            return None
        if np.linalg.norm(x_new - x) > 2.0 * length:
            return None
        return x_new, _hessian(law, eps, x_new, options.fd_step)

    if until is not None and (_gradient(law, eps, x)[0][1] - until) * sense >= 0.0:
        return None, x, t, hessian
    while arclength < options.max_arclength:
        found = step(h)
        if found is None:
            h *= 0.5
            if h < 1e-4 * options.path_step:
                raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} ends at {x}")
            continue
        x_new, hessian_new = found
        if not _stable(hessian_new):
            (x_crit, hessian_crit), lo, hi = (x, hessian), 0.0, h  # stable at lo, not at hi
            while hi - lo > 1e-10:
                mid = 0.5 * (lo + hi)
                found = step(mid)
                if found is None:
                    break
                if _stable(found[1]):
                    (x_crit, hessian_crit), lo = found, mid
                else:
                    hi = mid
            g_crit, outside = _gradient(law, eps, x_crit)
            if until is not None and (g_crit[1] - until) * sense >= 0.0:
                return None, _force_state(law, eps, x, x_crit, until, options), t, hessian
            if outside:
                raise ValueError(f"the {kind} switching point {x_crit} of {law.name!r} at eps={eps} lies outside "
                                 "its validity domain")
            point = SwitchingPoint(float(eps), float(x_crit[0]), float(x_crit[1]), float(g_crit[1]))
            return point, x_crit, t, hessian_crit
        g_new, outside = _gradient(law, eps, x_new)
        if until is not None and (g_new[1] - until) * sense >= 0.0:
            return None, _force_state(law, eps, x, x_new, until, options), t, hessian
        if outside:
            raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} leaves the validity "
                             f"domain at {x_new} while still stable")
        arclength += float(np.linalg.norm(x_new - x))
        x, hessian, h = x_new, hessian_new, options.path_step
        t = _tangent(hessian, t)
    raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} stays stable over arclength "
                     f"{options.max_arclength}: no switching point")


def _force_state(law: LatticeLaw, eps: float, x: np.ndarray, x_next: np.ndarray, force: float,
                 options: StateSearch) -> np.ndarray:
    """The equilibrium at hole force `force` on the stable path step from x to x_next, whose forces
    bracket it: Newton from the linear interpolation between them.

    Raises:
        ValueError: Newton does not converge there, or lands off the step (more than a step away).
    """
    f, f_next = _gradient(law, eps, x)[0][1], _gradient(law, eps, x_next)[0][1]
    guess = x + (force - f) / (f_next - f) * (x_next - x)
    try:
        y = _equilibrium(law, eps, guess, force, options)
    except _NoSolution as exc:
        raise ValueError(f"no equilibrium of {law.name!r} at eps={eps}, f={force:.6g} on the path near {guess}: "
                         f"{exc}") from None
    if np.linalg.norm(y - guess) > 2.0 * np.linalg.norm(x_next - x):
        raise ValueError(f"the equilibrium of {law.name!r} at eps={eps}, f={force:.6g} found from {guess} is {y}, "
                         "off the followed path")
    return y


def _snap(law: LatticeLaw, eps: float, point: SwitchingPoint, t: np.ndarray, hessian: np.ndarray, force: float,
          shear_sign: int, options: StateSearch, what: str) -> np.ndarray:
    """Where the lattice lands from the switching point at hole force `force`: nudged by options.path_step
    along the Hessian's soft direction (the way the path t runs on; when the soft direction is normal to
    t, as at the pitchfork of a law even in gamma, to the side where gamma has the sign shear_sign), it
    descends to an energy minimum of w - force delta_bar (`_descend`)."""
    soft = np.linalg.eigh(hessian)[1][:, 0]
    along = soft @ t
    soft *= math.copysign(1.0, along) if abs(along) > 1e-6 else math.copysign(1.0, shear_sign * soft[0])
    kicked = np.array([point.gamma, point.delta_bar]) + options.path_step * soft
    return _descend(law, eps, kicked, force, options, what)


def local_switching(
    law: LatticeLaw,
    eps: float,
    symmetric_start: tuple[float, float] | None = None,
    shear_sign: int = 1,
    options: StateSearch = StateSearch(),
) -> LocalSwitching:
    """The local gait's switching cycle of the law at compression eps, from the law alone.

    1. symmetric: `rest_state(law, eps, symmetric_start)`: the natural rest state, or (for
       a law whose natural path does not reach it) the rest state relaxed from a guess.
    2. forward: the bellow force f = dw/ddelta_bar raised from 0 with the shear free
       (F_s = 0); the path from the symmetric state is followed to its first loss of
       stability (a fold in f, i.e. the largest force of the path, for a biased design;
       the pitchfork for a design even in gamma).
    3. sheared: at f = (1 + options.overshoot) x the forward force, the lattice descends
       from the switching point (nudged by options.path_step along the Hessian's soft
       direction, the way the path runs on; for a law even in gamma the soft direction
       is pure shear and the side is `shear_sign`) to an energy minimum of
       w - f delta_bar, and the force is then released to 0 in options.release_steps
       steps, the state staying stable.
    4. back: from the sheared state, f lowered with the shear free to the first loss of
       stability (the return switching force, < 0 for a sheared state stable unloaded).

    Raises:
        ValueError: shear_sign is not +1 or -1, or a step fails (its message says which:
            no symmetric rest state, a path that never switches or leaves the validity
            domain, a landed state that does not survive unloading).
    """
    if isinstance(shear_sign, bool) or shear_sign not in (1, -1):
        raise ValueError(f"shear_sign must be +1 or -1, got {shear_sign!r}")
    eps = float(eps)
    symmetric = np.array(rest_state(law, eps, symmetric_start, options))
    forward, _, t, hessian = _switching_point(law, eps, symmetric, +1, options)
    push = (1.0 + options.overshoot) * forward.force
    landed = _snap(law, eps, forward, t, hessian, push, shear_sign, options, "landing of the forward switch")
    sheared = _continue(law, landed, (eps, push), (eps, 0.0), options.release_steps, options)
    _check_stable_inside(law, eps, sheared, options, "sheared rest state")
    back, _, _, _ = _switching_point(law, eps, sheared, -1, options)
    return LocalSwitching(eps, (float(symmetric[0]), float(symmetric[1])), forward,
                          (float(sheared[0]), float(sheared[1])), back)


LEG_NAMES = ("push", "release", "pull", "unpull")  # the legs of `force_controlled_cycle`, in order
_MAX_SNAPS = 8  # snaps one leg may pass before the cycle is refused (the lattice does not settle)
_SAME_STATE = 1e-6  # states (gamma, delta_bar) this close are the same rest state


@dataclass(frozen=True)
class Snap:
    """A snap under a quasi-static bellow force: where the force-controlled equilibrium loses stability the
    lattice jumps, at that constant force, to the energy minimum of w - f delta_bar it slides into.

    Attributes:
        force: the hole force f during the snap (dimensionless, > 0 opens the hole; bellow force
            F_n = f `LatticeParams.hole_force_scale`, N).
        before: the state (gamma, delta_bar) where stability is lost (a `SwitchingPoint`'s).
        after: the state it lands in.
    """

    force: float
    before: tuple[float, float]
    after: tuple[float, float]

    @property
    def work(self) -> float:
        """The bellow's work over the snap, f (delta_bar_after - delta_bar_before) (dimensionless, as w:
        J = work x `LatticeParams.energy_scale`); the lattice dissipates the drop of w - f delta_bar."""
        return self.force * (self.after[1] - self.before[1])


@dataclass(frozen=True)
class ForceLeg:
    """One leg of `force_controlled_cycle`: the hole force moved quasi-statically and monotonically from
    force_start to force_end (one of them 0, so f keeps one sign), the lattice on its stable equilibrium
    (shear free) and snapping where that is lost.

    Works are dimensionless, as w (J = work x `LatticeParams.energy_scale`), positive when the bellow
    does work on the lattice. On a stable stretch delta_bar moves with f (the Hessian is positive
    definite), so f d delta_bar has one sign there: > 0 while |f| grows (push, pull), < 0 while it
    falls (release, unpull).

    Attributes:
        name: one of `LEG_NAMES`.
        force_start, force_end: the hole forces f at the ends (dimensionless, > 0 opens the hole).
        start, end: the states (gamma, delta_bar) there.
        work_positive: the positive work of the bellow: the sum of the stretches' and snaps' works that are > 0.
        work_net: the net work int f d delta_bar of the bellow (< 0 where the lattice pushes it back).
        snaps: the snaps passed, in order.
    """

    name: str
    force_start: float
    force_end: float
    start: tuple[float, float]
    end: tuple[float, float]
    work_positive: float
    work_net: float
    snaps: tuple[Snap, ...]


@dataclass(frozen=True)
class ForceCycle:
    """The law's quasi-static local cycle under bellow force control (`force_controlled_cycle`).

    Attributes:
        eps: compression (1).
        push: the opening hole force of the push leg (dimensionless, > 0).
        pull: the closing hole force of the pull leg (dimensionless, < 0).
        legs: the `ForceLeg`s push (0 -> push), release (push -> 0), pull (0 -> pull), unpull (pull -> 0).
    """

    eps: float
    push: float
    pull: float
    legs: tuple[ForceLeg, ForceLeg, ForceLeg, ForceLeg]

    @property
    def work_positive(self) -> float:
        """Positive bellow work of the cycle (dimensionless, as w; J = x `LatticeParams.energy_scale`):
        what a pump that recovers nothing supplies."""
        return sum(leg.work_positive for leg in self.legs)

    @property
    def work_net(self) -> float:
        """Net bellow work of the cycle (dimensionless, as w): the cycle is closed, so it is the energy its
        snaps dissipate, sum over them of the drop of w - f delta_bar (> 0)."""
        return sum(leg.work_net for leg in self.legs)

    @property
    def symmetric(self) -> tuple[float, float]:
        """The symmetric rest state the cycle starts and ends in."""
        return self.legs[0].start

    @property
    def sheared(self) -> tuple[float, float]:
        """The sheared rest state between the release and the pull."""
        return self.legs[1].end

    def leg(self, name: str) -> ForceLeg:
        """The leg called `name` (one of `LEG_NAMES`)."""
        if name not in LEG_NAMES:
            raise ValueError(f"leg must be one of {LEG_NAMES}, got {name!r}")
        return self.legs[LEG_NAMES.index(name)]


def _force_leg(law: LatticeLaw, eps: float, x: np.ndarray, name: str, force_start: float, force_end: float,
               shear_sign: int, options: StateSearch) -> ForceLeg:
    """The leg `name` from the stable state x at hole force force_start (`ForceLeg`): the stable path
    (`_switching_point`, limited to force_end) and, at each loss of stability on the way, a snap at that
    force (`_snap`). A stable stretch's work is its change of w (exact: there dw/dgamma = 0, so
    dw = f d delta_bar); a snap's is f x its jump of delta_bar.

    Raises:
        ValueError: a loss of stability without a snap (the landing stays at the switching point),
            more than _MAX_SNAPS snaps, or a path that fails (`_switching_point`).
    """
    sense = 1 if force_end > force_start else -1
    start, positive, net, snaps = x, 0.0, 0.0, []
    while True:
        point, end, t, hessian = _switching_point(law, eps, x, sense, options, until=force_end)
        stretch = float(law.evaluate(eps, end[0], end[1])[0] - law.evaluate(eps, x[0], x[1])[0])
        positive, net = positive + max(stretch, 0.0), net + stretch
        if point is None:
            break
        if len(snaps) == _MAX_SNAPS:
            raise ValueError(f"the {name} leg of {law.name!r} at eps={eps} snaps more than {_MAX_SNAPS} times")
        landed = _snap(law, eps, point, t, hessian, point.force, shear_sign, options, f"snap on the {name} leg")
        if np.linalg.norm(landed - end) < 2.0 * options.path_step:
            raise ValueError(f"the {name} leg of {law.name!r} at eps={eps} loses stability at f={point.force:.6g} "
                             f"without a snap (the lattice stays near {end}): a continuous bifurcation")
        snap = Snap(point.force, (point.gamma, point.delta_bar), (float(landed[0]), float(landed[1])))
        positive, net = positive + max(snap.work, 0.0), net + snap.work
        snaps.append(snap)
        x = landed
    _check_stable_inside(law, eps, end, options, f"end of the {name} leg")
    return ForceLeg(name, float(force_start), float(force_end), (float(start[0]), float(start[1])),
                    (float(end[0]), float(end[1])), positive, net, tuple(snaps))


def _switching_force_note(law: LatticeLaw, eps: float, x: np.ndarray, sense: int, options: StateSearch) -> str:
    """What the path from x with the force rising (sense +1) or falling (-1) switches at, for an error message."""
    kind = "forward" if sense > 0 else "return"
    try:
        point = _switching_point(law, eps, x, sense, options)[0]
    except ValueError as exc:
        return f"no {kind} switching point found ({exc})"
    return f"the law's {kind} switching force there is f = {point.force:.6g}"


def force_controlled_cycle(
    law: LatticeLaw,
    eps: float,
    push: float,
    pull: float,
    symmetric_start: tuple[float, float] | None = None,
    shear_sign: int = 1,
    options: StateSearch = StateSearch(),
) -> ForceCycle:
    """The law's quasi-static local cycle at compression eps with the bellow force-controlled at the
    given hole forces, shear free (F_s = 0), from the law alone.

    From the symmetric rest state (`rest_state(law, eps, symmetric_start)`) the hole force
    f = dw/ddelta_bar (dimensionless, > 0 opens the hole; bellow force F_n = f
    `LatticeParams.hole_force_scale`, N) goes 0 -> push (push leg) -> 0 (release) -> pull (pull
    leg, pull < 0) -> 0 (unpull), infinitely slowly: on each leg the lattice follows its stable
    equilibrium and, where that loses stability (a fold in f; the pitchfork of a law even in gamma,
    to the side shear_sign), snaps at that constant force to the energy minimum of w - f delta_bar
    it slides into, then follows on (`ForceLeg`). The works are exact (no force steps): a stable
    stretch does dw = f d delta_bar, a snap f x (jump of delta_bar). The push must switch the
    lattice to a sheared state that survives the release, and the pull must switch it back, so
    that the cycle is closed: its net work is then the energy its snaps dissipate.

    Raises:
        ValueError: push is not a finite number > 0 or pull one < 0, shear_sign is not +1 or -1,
            the push or the pull does not switch (the message names the law's switching force),
            the released lattice is back in the symmetric state, the cycle ends elsewhere than it
            started, or a leg fails (no symmetric rest state, a path leaving the validity domain,
            a loss of stability without a snap).
    """
    if isinstance(shear_sign, bool) or shear_sign not in (1, -1):
        raise ValueError(f"shear_sign must be +1 or -1, got {shear_sign!r}")
    for name, value, sign in (("push", push, 1), ("pull", pull, -1)):
        number = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
        if not (number and value * sign > 0):
            raise ValueError(f"{name} must be a finite hole force {'> 0' if sign > 0 else '< 0'} (f = dw/ddelta_bar, "
                             f"> 0 opens the hole), got {value!r}")
    eps, push, pull = float(eps), float(push), float(pull)
    symmetric = np.array(rest_state(law, eps, symmetric_start, options))
    legs, x = [], symmetric
    for name, (f0, f1) in zip(LEG_NAMES, ((0.0, push), (push, 0.0), (0.0, pull), (pull, 0.0)), strict=True):
        leg = _force_leg(law, eps, x, name, f0, f1, shear_sign, options)
        if name in ("push", "pull") and not leg.snaps:
            raise ValueError(f"the {name} force f = {f1:.6g} does not switch {law.name!r} at eps={eps}: "
                             f"{_switching_force_note(law, eps, x, 1 if f1 > 0 else -1, options)}")
        legs.append(leg)
        x = np.array(leg.end)
        if name == "release" and np.linalg.norm(x - symmetric) < _SAME_STATE:
            raise ValueError(f"the push f = {push:.6g} switches {law.name!r} at eps={eps}, but released it falls "
                             f"back to the symmetric state {tuple(symmetric)}")
    if np.linalg.norm(x - symmetric) >= _SAME_STATE:
        raise ValueError(f"the cycle of {law.name!r} at eps={eps}, push {push:.6g}, pull {pull:.6g} ends in "
                         f"{tuple(x)}, not in the symmetric state {tuple(symmetric)} it started from")
    return ForceCycle(eps, push, pull, tuple(legs))


@dataclass(frozen=True)
class GlobalSwitching:
    """The global gait's quasi-static switch of a law between two compressions (`global_switching`).

    Attributes:
        eps_low, eps_high: the compressions (1).
        low: the natural rest state (gamma, delta_bar) at eps_low (unbuckled).
        high: the sheared rest state (gamma, delta_bar) at eps_high.
        w_low, w_high: the law's w = E/(mu L^2) there (dimensionless, per unit depth; at robot
            scale E = w `LatticeParams.energy_scale`, J).
        eps_critical: where the natural path loses stability between eps_low and eps_high (the
            law's B1, bisected to 1e-9 in eps); None when it stays stable and shears smoothly
            (a biased law).
    """

    eps_low: float
    eps_high: float
    low: tuple[float, float]
    high: tuple[float, float]
    w_low: float
    w_high: float
    eps_critical: float | None

    @property
    def stride_gamma(self) -> float:
        """The quasi-static stride of one global cycle in units of H: |gamma_high - gamma_low|."""
        return abs(self.high[0] - self.low[0])

    @property
    def work(self) -> float:
        """w_high - w_low: the quasi-static work of the compressive force from eps_low to eps_high
        (dimensionless, as w; > 0 when the servo does work on the lattice). It is the loading work only
        where the path is reversible (no snap on it, as at a supercritical pitchfork); at a snap the
        loading work exceeds it by the energy the snap dissipates."""
        return self.w_high - self.w_low


def _loss_of_stability(law: LatticeLaw, x: np.ndarray, eps_low: float, eps_high: float, options: StateSearch
                       ) -> tuple[float, np.ndarray, float] | None:
    """Follow the unloaded branch through the stable state x at eps_low towards eps_high (`_follow`) to its
    first unstable state: (eps there, the state, the bisected eps where stability is lost), or None
    when the branch stays stable up to eps_high."""
    previous, n_steps = (eps_low, x), math.ceil((eps_high - eps_low) / options.eps_step)
    for eps, _, x_new, stable in _follow(law, x, (eps_low, 0.0), (eps_high, 0.0), n_steps, options):
        if not stable:
            (lo, x_lo), hi = previous, eps
            while hi - lo > 1e-9:
                mid = 0.5 * (lo + hi)
                x_mid = _equilibrium(law, mid, x_lo + (mid - lo) / (eps - lo) * (x_new - x_lo), 0.0, options)
                if _stable(_hessian(law, mid, x_mid, options.fd_step)):
                    lo, x_lo = mid, x_mid
                else:
                    hi = mid
            return eps, x_new, 0.5 * (lo + hi)
        previous = (eps, x_new)
    return None


def _relax(law: LatticeLaw, x: np.ndarray, eps0: float, eps1: float, options: StateSearch, what: str) -> np.ndarray:
    """Quasi-static compression of the unloaded lattice from the stable state x at eps0 to eps1 in
    ceil(|eps1 - eps0| / options.eps_step) equal steps, each to the energy minimum that a descent from
    the previous state reaches (`_descend`). Unlike Newton (`_continue`), which from a state just past
    a pitchfork can land on the mirror-image branch, the descent stays in the well it starts in.

    Raises:
        ValueError: a step moves the state by more than options.max_jump (its well vanished: a
            snap), or a state is unstable or outside the validity domain.
    """
    for eps in np.linspace(eps0, eps1, max(1, math.ceil(abs(eps1 - eps0) / options.eps_step)) + 1)[1:]:
        x_new = _descend(law, float(eps), x, 0.0, options, what)
        if np.linalg.norm(x_new - x) > options.max_jump:
            raise ValueError(f"the {what} of {law.name!r} snaps from {x} to {x_new} at eps={eps:.6g} (its well vanishes)")
        _check_stable_inside(law, float(eps), x_new, options, what)
        x = x_new
    return x


def global_switching(
    law: LatticeLaw, eps_low: float, eps_high: float, shear_sign: int = 1, options: StateSearch = StateSearch()
) -> GlobalSwitching:
    """The global gait's quasi-static switch of the law, shear and hole free (F_s = F_n = 0), from the law alone.

    1. low: the natural rest state at eps_low (`rest_state`), stable.
    2. the natural path followed from there in compression steps of at most options.eps_step
       towards eps_high, to its first unstable state (the law's B1, a pitchfork for a law even in
       gamma); there the lattice is kicked by options.path_step along the Hessian's soft
       direction, to the side where gamma has the sign shear_sign, and descends to an energy
       minimum (`_descend`), which is then compressed quasi-statically to eps_high (`_relax`).
       When the natural path stays stable up to eps_high (a biased law shearing smoothly), its
       state at eps_high is the sheared state, and its shear must have the sign shear_sign.
    3. high: that state at eps_high, stable and inside the validity domain.

    The work w_high - w_low (`GlobalSwitching.work`) is the quasi-static work of the compressive force
    along this path; it equals the loading work only if the path is reversible.

    Raises:
        ValueError: shear_sign is not +1 or -1; eps_low, eps_high are not finite with
            0 <= eps_low < eps_high; the natural state at eps_low is unstable or outside the domain;
            the soft direction at the loss of stability does not shear; the sheared state lies on
            the other side or does not survive to eps_high (a fold, the domain's edge).
    """
    if isinstance(shear_sign, bool) or shear_sign not in (1, -1):
        raise ValueError(f"shear_sign must be +1 or -1, got {shear_sign!r}")
    for name, value in (("eps_low", eps_low), ("eps_high", eps_high)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if not 0.0 <= eps_low < eps_high:
        raise ValueError(f"global switching needs 0 <= eps_low < eps_high, got {eps_low!r}, {eps_high!r}")
    eps_low, eps_high = float(eps_low), float(eps_high)
    low = np.array(rest_state(law, eps_low, options=options))
    lost = _loss_of_stability(law, low, eps_low, eps_high, options)
    if lost is None:
        high = np.array(rest_state(law, eps_high, options=options))
        if high[0] * shear_sign <= 0.0:
            raise ValueError(f"the natural path of {law.name!r} stays stable up to eps={eps_high} and does not shear "
                             f"to the side {shear_sign:+d} (gamma = {high[0]:.6g} there): no global switching")
        eps_critical = None
    else:
        eps_kick, unstable, eps_critical = lost
        hessian = _hessian(law, eps_kick, unstable, options.fd_step)
        soft = np.linalg.eigh(hessian)[1][:, 0]
        if abs(soft[0]) < 1e-6:
            raise ValueError(f"the natural path of {law.name!r} loses stability at eps={eps_critical:.6g} in a mode "
                             f"without shear ({soft}): no sheared state to switch to")
        point = SwitchingPoint(eps_kick, float(unstable[0]), float(unstable[1]), 0.0)
        # no path direction to follow (t = 0): the kick goes to the shear_sign side
        landed = _snap(law, eps_kick, point, np.zeros(2), hessian, 0.0, shear_sign, options,
                       "sheared state past the loss of stability")
        if landed[0] * shear_sign <= 0.0:
            raise ValueError(f"the kick to the side {shear_sign:+d} at eps={eps_kick:.6g} landed in {landed} of "
                             f"{law.name!r}, not on that side")
        high = _relax(law, landed, eps_kick, eps_high, options, "sheared rest state")
    w_low, w_high = (float(law.evaluate(e, x[0], x[1])[0]) for e, x in ((eps_low, low), (eps_high, high)))
    return GlobalSwitching(eps_low, eps_high, (float(low[0]), float(low[1])), (float(high[0]), float(high[1])),
                           w_low, w_high, eps_critical)
