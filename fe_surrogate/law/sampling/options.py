"""The sample grid and the continuation settings of the FE sampling, and the task index of a
refinement line."""
from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass, field

import numpy as np

from fe_surrogate.studies.landscape import check_path_resolution


@dataclass(frozen=True)
class SamplingOptions:
    """The sample grid and the continuation settings.

    eps_max, n_eps: compression grid eps_i = linspace(0, eps_max, n_eps).
    delta_bar_range, n_delta: opening grid delta_bar_k = linspace(lo, hi, n_delta)
        (delta/(2r); negative closes the central hole).
    gamma_max, n_gamma: shear grid gamma_j = linspace(0, gamma_max, n_gamma)
        (mirrored to negative gamma unless the design is mirror-symmetric).
    refine_gamma, refine_eps: extra opening lines (refinement): at every grid
        strain eps_i in the closed range refine_eps = (lo, hi), one more
        opening line at each signed shear in refine_gamma (values off the
        grid, |gamma| < gamma_max); empty: none. For a region the grid leaves
        coarse, e.g. the robot's switching cycle (`fe_surrogate.law.sampling`).
    compression_continuity: keep, across strains, only the opening range the
        line of the same shear at the next lower strain kept
        (`fe_surrogate.law.sampling.sheet`; a selection of the samples, not of the lines run).
    half_angle_deg: half angle of the spread opening (deg).
    ds, ds_max: arclength steps (RMS nodal displacement change, mm).
    newton_rtol: corrector residual tolerance relative to mu L (N/mm).
    max_steps: per line.
    workers: processes of the pool (1: run in this process).
    """

    eps_max: float = 0.12
    n_eps: int = 13
    delta_bar_range: tuple[float, float] = (-0.7, 0.3)
    n_delta: int = 11
    gamma_max: float = 0.35
    n_gamma: int = 8
    half_angle_deg: float = 15.0
    ds: float = 0.05
    ds_max: float = 0.6
    newton_rtol: float = 1e-9
    max_steps: int = 400
    refine_gamma: tuple[float, ...] = ()
    refine_eps: tuple[float, float] = (0.0, 0.0)
    compression_continuity: bool = False
    workers: int = field(default_factory=lambda: max(1, min(2, os.cpu_count() or 1)))

    def __post_init__(self):
        if not 0 < self.eps_max < 0.3:
            raise ValueError(f"eps_max must lie in (0, 0.3), got {self.eps_max}")
        for name in ("n_eps", "n_delta", "n_gamma"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 2):
                raise ValueError(f"{name} must be an int >= 2, got {v!r}")
        lo, hi = (float(v) for v in self.delta_bar_range)
        if not (-1.0 < lo < hi < 1.0):
            raise ValueError(f"delta_bar_range must satisfy -1 < lo < hi < 1, got {self.delta_bar_range}")
        object.__setattr__(self, "delta_bar_range", (lo, hi))
        if not 0 < self.gamma_max < 1:
            raise ValueError(f"gamma_max must lie in (0, 1), got {self.gamma_max}")
        if not 0 < self.half_angle_deg < 90:
            raise ValueError(f"half_angle_deg must lie in (0, 90), got {self.half_angle_deg}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)
        refine = tuple(float(g) for g in self.refine_gamma)
        grid = np.concatenate([-self.gamma_grid, self.gamma_grid])
        for g in refine:
            if not (math.isfinite(g) and abs(g) < self.gamma_max) or np.any(np.isclose(grid, g, rtol=0, atol=1e-9)):
                raise ValueError(f"refine_gamma values must be off the gamma grid inside (-gamma_max, gamma_max) "
                                 f"= (-{self.gamma_max}, {self.gamma_max}), got {g}")
        if len({round(g, 5) for g in refine}) != len(refine):
            raise ValueError(f"refine_gamma values must be distinct to 1e-5, got {self.refine_gamma}")
        lo, hi = (float(v) for v in self.refine_eps)
        if not 0.0 <= lo <= hi <= self.eps_max:
            raise ValueError(f"refine_eps must satisfy 0 <= lo <= hi <= eps_max = {self.eps_max}, got {self.refine_eps}")
        object.__setattr__(self, "refine_gamma", refine)
        object.__setattr__(self, "refine_eps", (lo, hi))
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers must be an int >= 1, got {self.workers!r}")

    @property
    def eps_grid(self) -> np.ndarray:
        return np.linspace(0.0, self.eps_max, self.n_eps)

    @property
    def delta_bar_grid(self) -> np.ndarray:
        return np.linspace(*self.delta_bar_range, self.n_delta)

    @property
    def gamma_grid(self) -> np.ndarray:
        return np.linspace(0.0, self.gamma_max, self.n_gamma)

    def plan(self) -> dict:
        """What the grid's samples depend on (workers and the refinement excluded: refinement
        lines can be added to a sample folder later; each records its own controls; nor the
        compression continuity, a selection of the samples run)."""
        d = asdict(self)
        for key in ("workers", "refine_gamma", "refine_eps", "compression_continuity"):
            d.pop(key)
        return d

    def refine_lines(self) -> dict[int, tuple[int, float]]:
        """Every refinement line, task index -> (grid strain index i, gamma). The index is
        `refine_index(i, gamma)`, so a line keeps its chunk when the refinement grows."""
        lo, hi = self.refine_eps
        rows = [i for i, e in enumerate(self.eps_grid) if lo - 1e-12 <= e <= hi + 1e-12]
        return {refine_index(i, g): (i, g) for i in rows for g in self.refine_gamma}


_REFINE_ROW = 1_000_000  # refine_index = grid strain index * _REFINE_ROW + the shear's code


def refine_index(i: int, gamma: float) -> int:
    """The task index of the refinement line at grid strain i and shear gamma (|gamma| < 1, to 1e-5)."""
    return i * _REFINE_ROW + int(round((gamma + 1.0) * 1e5))


def refine_column_row(index: int) -> tuple[int, int]:
    """(shear code, grid strain index) of a refinement task index (`refine_index`)."""
    return index % _REFINE_ROW, index // _REFINE_ROW
