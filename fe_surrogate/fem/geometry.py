"""Geometry of the perforated lattice block (docs/physics.md).

Lengths in mm. Origin at the bottom-left corner of the block, x to the right,
y up. Full circular holes sit at (i a, j a), i = 1..n_cols, j = 1..n_rows;
with ``half_holes`` semicircular cut-outs sit on the vertical edges x = 0 and
x = width at each hole row. The strips above the top row and below the bottom
row of holes are solid (thickness a - r), so the top and bottom edges are
straight.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


class CentralHole(NamedTuple):
    """The middle full hole: ``index`` into ``LatticeGeometry.hole_centres``
    and its ``centre`` (mm)."""

    index: int
    centre: np.ndarray


def _is_count(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass(frozen=True)
class LatticeGeometry:
    """Square lattice of circular holes in an elastomer block.

    a: hole spacing (mm); the block is (n_cols + 1) a wide and (n_rows + 1) a high.
    r: hole radius (mm), 0 < r < a/2 so that neighbouring holes leave a ligament.
    n_cols, n_rows: number of full holes per row and per column.
    half_holes: semicircular cut-outs of radius r on both vertical edges at
        each hole row (centres (0, j a) and (width, j a)).
    Defaults: the baseline lattice of Shen et al. (2023), a = 12.55, r = 5.46.
    """

    a: float = 12.55
    r: float = 5.46
    n_cols: int = 3
    n_rows: int = 3
    half_holes: bool = True

    def __post_init__(self):
        for name in ("a", "r"):
            value = getattr(self, name)
            if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
                raise ValueError(f"LatticeGeometry.{name} must be a real number (mm), got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"LatticeGeometry.{name} must be finite, got {value!r}")
        if self.a <= 0.0:
            raise ValueError(f"hole spacing a must be positive (mm), got {self.a!r}")
        if self.r == 0.0:
            raise ValueError("hole radius r = 0 is a solid block, not a lattice: use rectangle_mesh for a block")
        if self.r < 0.0:
            raise ValueError(f"hole radius r must be positive (mm), got {self.r!r}")
        if self.r >= 0.5 * self.a:
            raise ValueError(
                f"hole radius r = {self.r!r} must be smaller than a/2 = {0.5 * self.a!r}: "
                "otherwise neighbouring holes touch (zero ligament)"
            )
        for name in ("n_cols", "n_rows"):
            value = getattr(self, name)
            if not _is_count(value) or value <= 0:
                raise ValueError(f"LatticeGeometry.{name} must be a positive integer, got {value!r}")
        if not isinstance(self.half_holes, (bool, np.bool_)):
            raise ValueError(f"LatticeGeometry.half_holes must be a bool, got {self.half_holes!r}")

    @property
    def width(self) -> float:
        """Block width L = (n_cols + 1) a (mm)."""
        return (self.n_cols + 1) * self.a

    @property
    def height(self) -> float:
        """Block height H = (n_rows + 1) a (mm)."""
        return (self.n_rows + 1) * self.a

    @property
    def strip_thickness(self) -> float:
        """Thickness a - r of the solid material between the outer hole rows
        and the top/bottom edges (mm)."""
        return self.a - self.r

    @property
    def hole_centres(self) -> np.ndarray:
        """Centres of the full holes, (n_cols n_rows, 2) mm, row by row from
        the bottom, left to right in each row: index (j-1) n_cols + (i-1)."""
        i, j = np.meshgrid(np.arange(1, self.n_cols + 1), np.arange(1, self.n_rows + 1))
        return self.a * np.column_stack([i.ravel(), j.ravel()]).astype(float)

    @property
    def half_hole_centres(self) -> np.ndarray:
        """Centres of the half holes, (2 n_rows, 2) mm (empty (0, 2) without
        half holes): the left edge bottom to top, then the right edge bottom
        to top."""
        if not self.half_holes:
            return np.zeros((0, 2))
        y = self.a * np.arange(1, self.n_rows + 1, dtype=float)
        left = np.column_stack([np.zeros_like(y), y])
        right = np.column_stack([np.full_like(y, self.width), y])
        return np.vstack([left, right])

    @property
    def has_central_hole(self) -> bool:
        """True when there is a unique middle full hole (n_cols and n_rows odd)."""
        return self.n_cols % 2 == 1 and self.n_rows % 2 == 1

    @property
    def central_hole(self) -> CentralHole:
        """The middle full hole (at (2a, 2a) for the 3x3 lattice).

        Raises ValueError when n_cols or n_rows is even (no unique middle hole).
        """
        if not self.has_central_hole:
            raise ValueError(
                f"a {self.n_cols} x {self.n_rows} lattice has no unique central hole: "
                "n_cols and n_rows must both be odd"
            )
        i, j = (self.n_cols - 1) // 2, (self.n_rows - 1) // 2
        index = j * self.n_cols + i
        return CentralHole(index, self.hole_centres[index])

    @property
    def hole_area(self) -> float:
        """Total area of the full and half holes (mm^2)."""
        n_full = self.n_cols * self.n_rows + (self.n_rows if self.half_holes else 0)
        return n_full * math.pi * self.r**2

    @property
    def area(self) -> float:
        """Exact area of the solid, width * height - holes - half holes (mm^2)."""
        return self.width * self.height - self.hole_area

    @property
    def porosity(self) -> float:
        """Unit-cell porosity pi r^2 / a^2 (about 0.59 for the baseline)."""
        return math.pi * self.r**2 / self.a**2

    @property
    def void_fraction(self) -> float:
        """Area of all holes divided by the block area width * height."""
        return self.hole_area / (self.width * self.height)

    def scaled(self, s: float) -> "LatticeGeometry":
        """The same lattice with all lengths multiplied by s > 0."""
        if not math.isfinite(s) or s <= 0.0:
            raise ValueError(f"scale factor must be finite and positive, got {s!r}")
        return dataclasses.replace(self, a=self.a * s, r=self.r * s)
