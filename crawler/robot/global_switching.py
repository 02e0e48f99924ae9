"""The global gait's quasi-static switch of a force law by compression (`global_switching`).

Shear and hole free (F_s = F_n = 0): the natural rest state at the low compression, the sheared
rest state at the high one, the stride and the work between them (the FE's
`fe_surrogate.studies.global_switching`). Built on `crawler.robot.states` and the one equilibrium
solver of the reduced law (`fe_surrogate.law.equilibrium`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crawler.robot.law import LatticeLaw
from crawler.robot.states import StateSearch, SwitchingPoint, _check_stable_inside, _descend, _snap, rest_state
from fe_surrogate.law import equilibrium as eq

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
    """Follow the unloaded branch through the stable state x at eps_low towards eps_high
    (`equilibrium.follow`) to its first unstable state: (eps there, the state, the eps where
    stability is lost, bisected to 1e-9), or None when the branch stays stable up to eps_high."""
    previous, n_steps = (eps_low, x), math.ceil((eps_high - eps_low) / options.eps_step)
    for eps, _, x_new, stable in eq.follow(law, x, (eps_low, 0.0), (eps_high, 0.0), n_steps, name=law.name,
                                           **options.newton):
        if not stable:
            lo, _, hi = eq.stability_boundary(law, *previous, eps, x_new, eps_tol=1e-9, **options.newton)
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
        hessian = eq.hessian(law, eps_kick, unstable)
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
