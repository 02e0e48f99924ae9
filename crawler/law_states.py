"""States of a force law (`crawler.law.LatticeLaw`) at a fixed compression eps,
computed from its `evaluate` alone (the (gamma, delta_bar) Hessian by central differences of its gradient):

* `rest_state`: the natural (symmetric) rest state, followed in eps from the
  undeformed lattice, or the rest state nearest a given guess;
* `local_switching`: the local gait's cycle under bellow force control with
  the shear free (F_s = dw/dgamma = 0): the forward switching point (the
  analog of the FE's NB1), the sheared rest state the forward snap lands in
  once the force is released (ES1) and the return switching point (NLP1).

Hole force: f = dw/ddelta_bar (dimensionless; f > 0 pushes the hole open). At
robot scale the bellow force is F_n = f mu L^2 depth / (2 r) (N; = f
`LatticeParams.energy_scale / (2 hole_radius)`), and the FE reports' F_bar =
F_n / (mu L depth) = f L / (2 r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crawler.law import LatticeLaw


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


def _continue(
    law: LatticeLaw, x: np.ndarray, begin: tuple[float, float], end: tuple[float, float], n_steps: int, options: StateSearch
) -> np.ndarray:
    """Follow the equilibrium branch through x at (eps, force) = begin to end, in n_steps equal
    steps (halved where Newton fails or lands farther than max_jump from the secant prediction,
    i.e. at a fold), and return its state at end, which must be stable. A stretch on the way
    where the branch is not stable and then regains stability is passed through (e.g. a fitted
    law's noise at a marginally stable reference state); it is named in the error if the end
    is unstable.

    Raises:
        ValueError: the branch ends (no step converges: a fold), leaves the validity
            domain, or is unstable at end.
    """
    begin_, end_ = np.asarray(begin, dtype=float), np.asarray(end, dtype=float)
    s, ds, slope, lost = 0.0, 1.0 / n_steps, np.zeros(2), None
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
        stable = _stable(_hessian(law, eps, x_new, options.fd_step))
        lost = None if stable else lost or (eps, force)
        slope, x, s, ds = (x_new - x) / h, x_new, s + h, min(2.0 * h, 1.0 / n_steps)
    if not stable:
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
    law: LatticeLaw, eps: float, x: np.ndarray, sense: int, options: StateSearch
) -> tuple[SwitchingPoint, np.ndarray, np.ndarray]:
    """Follow the equilibria of dw/dgamma = 0 (F_s = 0) at eps from the stable state x with the
    hole force f = dw/ddelta_bar rising (sense +1) or falling (-1), by pseudo-arclength steps of
    options.path_step in (gamma, delta_bar), to the first state that is not stable under force
    control (det of the Hessian through 0: a fold in f or a bifurcation), located by bisection
    of the last step. Returns that point, the path tangent there and the Hessian there.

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
            if outside:
                raise ValueError(f"the {kind} switching point {x_crit} of {law.name!r} at eps={eps} lies outside "
                                 "its validity domain")
            return SwitchingPoint(float(eps), float(x_crit[0]), float(x_crit[1]), float(g_crit[1])), t, hessian_crit
        if _gradient(law, eps, x_new)[1]:
            raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} leaves the validity "
                             f"domain at {x_new} while still stable")
        arclength += float(np.linalg.norm(x_new - x))
        x, hessian, h = x_new, hessian_new, options.path_step
        t = _tangent(hessian, t)
    raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} stays stable over arclength "
                     f"{options.max_arclength}: no switching point")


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
    forward, t, hessian = _switching_point(law, eps, symmetric, +1, options)
    soft = np.linalg.eigh(hessian)[1][:, 0]
    along = soft @ t
    soft *= math.copysign(1.0, along) if abs(along) > 1e-6 else math.copysign(1.0, shear_sign * soft[0])
    push = (1.0 + options.overshoot) * forward.force
    kicked = np.array([forward.gamma, forward.delta_bar]) + options.path_step * soft
    landed = _descend(law, eps, kicked, push, options, "landing of the forward switch")
    sheared = _continue(law, landed, (eps, push), (eps, 0.0), options.release_steps, options)
    _check_stable_inside(law, eps, sheared, options, "sheared rest state")
    back, _, _ = _switching_point(law, eps, sheared, -1, options)
    return LocalSwitching(eps, (float(symmetric[0]), float(symmetric[1])), forward,
                          (float(sheared[0]), float(sheared[1])), back)
