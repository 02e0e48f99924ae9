"""The lattice's current mode, read from its reduced coordinates.

Modes (SPEC section 1): `unbuckled` (fundamental path: no shear, the central
hole closes only as much as uniform compression makes it), `symmetric` (the
polarized mode of the isolated branch: no shear, the central hole squashed
vertically) and the two mirror-image sheared modes, `sheared_right` (the top
edge displaced towards +x relative to the bottom one, gamma > 0) and
`sheared_left` (gamma < 0).

Classification (thresholds in `ModeThresholds`):

    |gamma| >= sheared_gamma                  -> sheared_right / sheared_left
    otherwise delta_bar <= symmetric_delta_bar -> symmetric
    otherwise                                  -> unbuckled

A state between two wells (mid-snap) is classified by the same rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum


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
        symmetric_delta_bar: delta_bar = delta/(2r) at and below which an unsheared
            lattice is in the symmetric (hole-squashed) mode. Default -0.03.
    """

    sheared_gamma: float = 0.03
    symmetric_delta_bar: float = -0.03

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sheared_gamma) and self.sheared_gamma > 0.0):
            raise ValueError(f"ModeThresholds.sheared_gamma must be positive, got {self.sheared_gamma}")
        if not (math.isfinite(self.symmetric_delta_bar) and self.symmetric_delta_bar < 0.0):
            raise ValueError(f"ModeThresholds.symmetric_delta_bar must be negative, got {self.symmetric_delta_bar}")

    def classify(self, gamma: float, delta_bar: float) -> LatticeMode:
        """The mode of a lattice state (gamma, delta_bar)."""
        if gamma >= self.sheared_gamma:
            return LatticeMode.SHEARED_RIGHT
        if gamma <= -self.sheared_gamma:
            return LatticeMode.SHEARED_LEFT
        if delta_bar <= self.symmetric_delta_bar:
            return LatticeMode.SYMMETRIC
        return LatticeMode.UNBUCKLED
