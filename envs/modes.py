"""The lattice's current mode, read from its reduced coordinates.

Modes (docs/physics.md): `unbuckled` (fundamental path: no shear, the central
hole closes only as much as uniform compression makes it), `symmetric` (the
polarized mode of the isolated branch: no shear, the central hole squashed
vertically) and the two mirror-image sheared modes, `sheared_right` (the top
edge displaced towards +x relative to the bottom one, gamma > 0) and
`sheared_left` (gamma < 0).

Classification (thresholds in `ModeThresholds`), at compression eps:

    |gamma| >= sheared_gamma                                      -> sheared_right / sheared_left
    otherwise delta_bar - unbuckled_slope eps <= symmetric_delta_bar -> symmetric
    otherwise                                                     -> unbuckled

Uniform compression alone closes the central hole (the unbuckled lattice's
delta_bar is about unbuckled_slope x eps, unbuckled_slope < 0), so the
symmetric mode is told by the closure beyond that. A state between two wells
(mid-snap) is classified by the same rule. The default thresholds are fixed
numbers (slope 0); `ModeThresholds.from_rest_states` and
`ModeThresholds.for_law` place them between a law's rest states instead, and
`unbuckled_slope` measures a law's slope.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from crawler.robot.law import LatticeLaw
from crawler.robot.states import StateSearch, local_switching, rest_state


class LatticeMode(StrEnum):
    UNBUCKLED = "unbuckled"
    SYMMETRIC = "symmetric"
    SHEARED_LEFT = "sheared_left"
    SHEARED_RIGHT = "sheared_right"


@dataclass(frozen=True)
class ModeThresholds:
    """Thresholds of the mode classification (dimensionless).

    Attributes:
        sheared_gamma: |gamma| = |u_s|/H at and above which the lattice is sheared.
            Default 0.03: a fifth of the sheared rest states the robot uses
            (gamma ~ 0.15-0.2), far above the symmetric states' |gamma| (0 by symmetry).
        symmetric_delta_bar: closure delta_bar - unbuckled_slope eps (delta_bar =
            delta/(2r)) at and below which an unsheared lattice is in the symmetric
            (hole-squashed) mode. Default -0.03.
        unbuckled_slope: d delta_bar / d eps of the unbuckled lattice (<= 0: compression
            closes the hole). Default 0 (closure counted from the open hole).
    """

    sheared_gamma: float = 0.03
    symmetric_delta_bar: float = -0.03
    unbuckled_slope: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sheared_gamma) and self.sheared_gamma > 0.0):
            raise ValueError(f"ModeThresholds.sheared_gamma must be positive, got {self.sheared_gamma}")
        if not (math.isfinite(self.symmetric_delta_bar) and self.symmetric_delta_bar < 0.0):
            raise ValueError(f"ModeThresholds.symmetric_delta_bar must be negative, got {self.symmetric_delta_bar}")
        if not (math.isfinite(self.unbuckled_slope) and self.unbuckled_slope <= 0.0):
            raise ValueError(f"ModeThresholds.unbuckled_slope must be a finite number <= 0, got {self.unbuckled_slope}")

    @classmethod
    def from_rest_states(
        cls, symmetric: tuple[float, float], sheared: tuple[float, float], eps: float = 0.0, unbuckled_slope: float = 0.0
    ) -> ModeThresholds:
        """Thresholds halfway between rest states (gamma, delta_bar) of one compression eps.

        sheared_gamma = (|gamma_symmetric| + |gamma_sheared|) / 2, halfway between the
        symmetric and the sheared state's shear; symmetric_delta_bar = (delta_bar_symmetric -
        unbuckled_slope eps) / 2, halfway between the unbuckled lattice's hole at eps and the
        symmetric state's squashed one. For the analytic TEST law at eps = 0.06 (symmetric
        (0, -0.06), sheared (0.15, 0.09)) with slope 0: 0.075 and -0.03.

        Raises:
            ValueError: the sheared state is not sheared more than the symmetric one, or
                the symmetric state's hole is not squashed beyond the unbuckled one's.
        """
        (gamma_0, delta_0), (gamma_1, _) = symmetric, sheared
        closure = delta_0 - unbuckled_slope * eps
        if not abs(gamma_1) > abs(gamma_0):
            raise ValueError(f"the sheared rest state {sheared} must have a larger |gamma| than the symmetric one {symmetric}")
        if not closure < 0.0:
            raise ValueError(f"the symmetric rest state {symmetric} must have a hole squashed beyond the unbuckled "
                             f"lattice's (delta_bar < {unbuckled_slope * eps:.4g} at eps = {eps})")
        return cls(sheared_gamma=0.5 * (abs(gamma_0) + abs(gamma_1)), symmetric_delta_bar=0.5 * closure,
                   unbuckled_slope=unbuckled_slope)

    @classmethod
    def for_law(
        cls,
        law: LatticeLaw,
        eps: float,
        symmetric_start: tuple[float, float] | None = None,
        search: StateSearch = StateSearch(),
    ) -> ModeThresholds:
        """`from_rest_states` of the law's symmetric and sheared rest states at compression eps
        (`crawler.robot.states.local_switching`; symmetric_start as there), the closure counted
        from the open hole (slope 0: the local gait's lattice is symmetric from the start, as
        the robot's design nudged past the cusp, and has no unbuckled state to count from).
        ValueError as there."""
        switching = local_switching(law, eps, symmetric_start, options=search)
        return cls.from_rest_states(switching.symmetric, switching.sheared)

    def classify(self, gamma: float, delta_bar: float, eps: float = 0.0) -> LatticeMode:
        """The mode of a lattice state (gamma, delta_bar) at compression eps."""
        if gamma >= self.sheared_gamma:
            return LatticeMode.SHEARED_RIGHT
        if gamma <= -self.sheared_gamma:
            return LatticeMode.SHEARED_LEFT
        if delta_bar - self.unbuckled_slope * eps <= self.symmetric_delta_bar:
            return LatticeMode.SYMMETRIC
        return LatticeMode.UNBUCKLED


# Compression at which `unbuckled_slope` reads the law's natural rest state: small enough to lie
# below the first buckling of the lattices (B1 at eps ~ 0.04), large enough to read above noise.
SLOPE_EPS = 0.01


def unbuckled_slope(law: LatticeLaw, search: StateSearch = StateSearch()) -> float:
    """d delta_bar / d eps of the law's unbuckled lattice: delta_bar / eps of its natural rest state
    (`crawler.robot.states.rest_state`) at eps = SLOPE_EPS, clipped to <= 0. For a law whose natural
    state is unbuckled below B1 (the baseline lattice; the global gait); a design nudged past the
    cusp is symmetric from the start and its slope holds that mode's closure too. ValueError as
    there."""
    return min(0.0, rest_state(law, SLOPE_EPS, options=search)[1] / SLOPE_EPS)
