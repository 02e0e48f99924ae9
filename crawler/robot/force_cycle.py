"""The local cycle of a force law under a quasi-static bellow force (`force_controlled_cycle`).

The bellow force is pushed to and pulled to given hole forces f = dw/ddelta_bar (dimensionless,
> 0 opens the hole), the shear free (F_s = 0): per leg (push, release, pull, unpull) the bellow's
positive and net work, exact, with the snaps paid at constant force. The paths and snaps are
those of `crawler.robot.states` (one equilibrium solver, `fe_surrogate.law.equilibrium`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crawler.robot.law import LatticeLaw
from crawler.robot.states import StateSearch, _check_stable_inside, _snap, _switching_point, rest_state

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
