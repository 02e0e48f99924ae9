"""States of a force law (`crawler.robot.law.LatticeLaw`) at a fixed compression eps,
solved by the one equilibrium solver of the reduced law (`fe_surrogate.law.equilibrium`, with the
law's exact gradient and Hessian):

* `rest_state`: the natural (symmetric) rest state, followed in eps from the
  undeformed lattice, or the rest state nearest a given guess;
* `local_switching`: the local gait's cycle under bellow force control with
  the shear free (F_s = dw/dgamma = 0): the forward switching point (the
  analog of the FE's NB1), the sheared rest state the forward snap lands in
  once the force is released (ES1) and the return switching point (NLP1).

The local cycle under a quasi-static bellow force is in `crawler.robot.force_cycle`, the global
gait's switch by compression in `crawler.robot.global_switching`; both build on this module.

Hole force: f = dw/ddelta_bar (dimensionless; f > 0 pushes the hole open). At
robot scale the bellow force is F_n = f mu L^2 depth / (2 r) (N; = f
`LatticeParams.energy_scale / (2 hole_radius)`), and the FE reports' F_bar =
F_n / (mu L depth) = f L / (2 r).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crawler.robot.law import LatticeLaw
from fe_surrogate.law import equilibrium as eq


@dataclass(frozen=True)
class StateSearch:
    """Numerical settings of the law's state computations (all dimensionless).

    Attributes:
        tol: Newton converges when the norm of the force residual
            (dw/dgamma, dw/ddelta_bar - f) is below tol.
        max_iter: Newton (and descent) iterations per solve.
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
    eps_step: float = 2e-3
    path_step: float = 2e-3
    max_arclength: float = 2.0
    max_jump: float = 0.05
    release_steps: int = 20
    overshoot: float = 0.2

    def __post_init__(self) -> None:
        for name in ("tol", "eps_step", "path_step", "max_arclength", "max_jump", "overshoot"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"StateSearch.{name} must be a positive finite number, got {value!r}")
        for name in ("max_iter", "release_steps"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"StateSearch.{name} must be an int >= 1, got {value!r}")

    @property
    def newton(self) -> dict:
        """The Newton settings of the solver (`fe_surrogate.law.equilibrium.solve`)."""
        return {"tol": self.tol, "max_iter": self.max_iter, "max_jump": self.max_jump}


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




def _continue(
    law: LatticeLaw, x: np.ndarray, begin: tuple[float, float], end: tuple[float, float], n_steps: int, options: StateSearch
) -> np.ndarray:
    """The state at end of the branch through x at (eps, force) = begin (`equilibrium.follow`), which
    must be stable there. A stretch on the way where the branch is not stable and then regains
    stability is passed through (e.g. a fitted law's noise at a marginally stable reference state);
    it is named in the error if the end is unstable.

    Raises:
        ValueError: the branch ends (a fold), leaves the validity domain, or is unstable at end.
    """
    lost = None
    for eps, force, x, stable in eq.follow(law, x, begin, end, n_steps, name=law.name, **options.newton):
        lost = None if stable else lost or (eps, force)
    if lost is not None:
        raise ValueError(f"the followed branch of {law.name!r} is unstable at eps={eps:.6g}, f={force:.6g}, x={x} "
                         f"(unstable since eps={lost[0]:.6g}, f={lost[1]:.6g}: a bifurcation the lattice would leave)")
    return x


def _descend(law: LatticeLaw, eps: float, x: np.ndarray, force: float, options: StateSearch, what: str) -> np.ndarray:
    """The energy minimum of w - force delta_bar at eps reached from x (`equilibrium.descend`).

    Raises:
        ValueError: x is an equilibrium that is not a minimum, or no minimum within options.max_iter steps.
    """
    return eq.descend(law, eps, x, force, what=what, name=law.name, **options.newton)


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
    Stable: the law's exact (gamma, delta_bar) Hessian is positive definite.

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
            x = eq.solve(law, 0.0, np.zeros(2), **options.newton)
        except eq.NoSolution as exc:
            raise ValueError(f"no equilibrium of {law.name!r} near the undeformed state at eps = 0: {exc}") from None
        if eps > 0.0:
            x = _continue(law, x, (0.0, 0.0), (eps, 0.0), math.ceil(eps / options.eps_step), options)
    else:
        x = _descend(law, eps, np.array(start, dtype=float), 0.0, options, f"rest state from {start}")
    _check_stable_inside(law, eps, x, options, "rest state")
    return float(x[0]), float(x[1])



def _check_stable_inside(law: LatticeLaw, eps: float, x: np.ndarray, options: StateSearch, what: str) -> None:
    """ValueError naming `what` unless x is a stable state inside the law's validity domain."""
    if not eq.is_stable(eq.hessian(law, eps, x)):
        raise ValueError(f"{what} search at eps={eps} ended on an unstable equilibrium {x} of {law.name!r}")
    if eq.gradient(law, eps, x)[1]:
        raise ValueError(f"{what} {x} at eps={eps} lies outside the validity domain of {law.name!r}")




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
    hessian = eq.hessian(law, eps, x)
    t = eq.rising_tangent(hessian, sense)
    kind = "forward (rising force)" if sense > 0 else "return (falling force)"
    if until is not None and (eq.gradient(law, eps, x)[0][1] - until) * sense >= 0.0:
        return None, x, t, hessian
    arclength = 0.0
    try:
        for s in eq.walk(law, eps, x, t, step=options.path_step, **options.newton):
            x, t = s.x_prev, s.t_prev
            if not eq.is_stable(s.hess):
                (x_crit, hessian_crit), lo, hi = (x, hessian), 0.0, s.h  # stable at lo, not at hi
                while hi - lo > 1e-10:
                    mid = 0.5 * (lo + hi)
                    found = eq.corrector(law, eps, x, t, mid, **options.newton)
                    if found is None:
                        break
                    if eq.is_stable(found[1]):
                        (x_crit, hessian_crit), lo = found, mid
                    else:
                        hi = mid
                g_crit, outside = eq.gradient(law, eps, x_crit)
                if until is not None and (g_crit[1] - until) * sense >= 0.0:
                    return None, _force_state(law, eps, x, x_crit, until, options), t, hessian
                if outside:
                    raise ValueError(f"the {kind} switching point {x_crit} of {law.name!r} at eps={eps} lies outside "
                                     "its validity domain")
                point = SwitchingPoint(float(eps), float(x_crit[0]), float(x_crit[1]), float(g_crit[1]))
                return point, x_crit, t, hessian_crit
            g_new, outside = eq.gradient(law, eps, s.x)
            if until is not None and (g_new[1] - until) * sense >= 0.0:
                return None, _force_state(law, eps, x, s.x, until, options), t, hessian
            if outside:
                raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} leaves the validity "
                                 f"domain at {s.x} while still stable")
            arclength += s.length
            hessian = s.hess
            if arclength >= options.max_arclength:
                break
    except eq.NoSolution:
        raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} ends at {x}") from None
    raise ValueError(f"the {kind} bellow-force path of {law.name!r} at eps={eps} stays stable over arclength "
                     f"{options.max_arclength}: no switching point")


def _force_state(law: LatticeLaw, eps: float, x: np.ndarray, x_next: np.ndarray, force: float,
                 options: StateSearch) -> np.ndarray:
    """The equilibrium at hole force `force` on the stable path step from x to x_next, whose forces
    bracket it: Newton from the linear interpolation between them.

    Raises:
        ValueError: Newton does not converge there, or lands off the step (more than a step away).
    """
    f, f_next = eq.gradient(law, eps, x)[0][1], eq.gradient(law, eps, x_next)[0][1]
    guess = x + (force - f) / (f_next - f) * (x_next - x)
    try:
        y = eq.solve(law, eps, guess, force, **options.newton)
    except eq.NoSolution as exc:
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
