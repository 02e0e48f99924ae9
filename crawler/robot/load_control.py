"""The global gait's quasi-static cycle with its compression servo in force control (a prescribed load).

A compression path (`CompressionPath`) is the lattice's quasi-static equilibrium path under prescribed
compression, shear and hole free (F_s = F_n = 0), sampled in eps with its compressive stress
sigma = dw/deps (the load over the force scale E/H, E = LatticeParams.energy_scale), its energy w and
its shear gamma: the natural path up to B1, then the sheared branch (a force law's: `compression_path`;
the FE's, read from its record by crawler.report.fe_modes).

Under a prescribed load P ramped slowly from sigma(eps_low) up, the lattice stays at the first state
of the path where sigma reaches P: it follows the path while sigma rises and, where sigma falls (a
limit load, e.g. the post-buckling load dropping at a subcritical B1, or a ripple on a flat
post-buckling plateau), it snaps at constant load to the next state of the path with the same
sigma. Unloading runs the mirror image: it follows the path down while sigma falls and snaps down
where sigma rises. A snap at load P from eps_a to eps_b dissipates P (eps_b - eps_a) - (w_b - w_a) >= 0.
`load_cycle` gives the states reached and the works (dimensionless, as w): loading work
w_high - w_low + the loading snaps' dissipation, unloading work -(w_high - w_low) + the unloading
snaps' dissipation; quasi-statically the load does positive work only while loading (the lattice
compresses), so positive_per_step = per_phase = the loading work and net = the dissipation.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from crawler.robot.global_switching import global_switching
from crawler.robot.law import LatticeLaw
from crawler.robot.scene import shear_biased
from crawler.robot.states import StateSearch, _check_stable_inside, _descend

PATH_STEP = 2.5e-4  # eps step of a law's compression path (the baseline law's plateau ripple has a ~0.01 period)


@dataclass(frozen=True)
class CompressionPath:
    """A quasi-static compression path, eps increasing (dimensionless arrays of one length >= 2).

    Attributes:
        eps: compression. sigma: dw/deps (the compressive load over E/H, > 0 resists compression).
        w: energy. gamma: shear.
    """

    eps: np.ndarray
    sigma: np.ndarray
    w: np.ndarray
    gamma: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.asarray(getattr(self, k), dtype=float) for k in ("eps", "sigma", "w", "gamma")]
        if arrays[0].ndim != 1 or arrays[0].size < 2 or any(a.shape != arrays[0].shape for a in arrays):
            raise ValueError("a compression path needs 1-d arrays eps, sigma, w, gamma of one length >= 2")
        if not all(np.all(np.isfinite(a)) for a in arrays) or np.any(np.diff(arrays[0]) <= 0):
            raise ValueError("a compression path needs finite values and strictly increasing eps")
        for name, a in zip(("eps", "sigma", "w", "gamma"), arrays):
            object.__setattr__(self, name, a)

    def at(self, eps: float) -> tuple[float, float, float]:
        """(sigma, w, gamma) at compression eps, linear between samples (w by the trapezoid of sigma)."""
        if not self.eps[0] <= eps <= self.eps[-1]:
            raise ValueError(f"eps {eps} outside the path [{self.eps[0]:.6g}, {self.eps[-1]:.6g}]")
        k = min(int(np.searchsorted(self.eps, eps, side="right")) - 1, self.eps.size - 2)
        t = (eps - self.eps[k]) / (self.eps[k + 1] - self.eps[k])
        sigma = (1 - t) * self.sigma[k] + t * self.sigma[k + 1]
        w = self.w[k] + 0.5 * (self.sigma[k] + sigma) * (eps - self.eps[k])
        return float(sigma), float(w), float((1 - t) * self.gamma[k] + t * self.gamma[k + 1])


@dataclass(frozen=True)
class LoadSnap:
    """A snap at constant load sigma from eps_from to eps_to (dissipation: dimensionless, as w)."""

    sigma: float
    eps_from: float
    eps_to: float
    dissipation: float


@dataclass(frozen=True)
class LoadCycle:
    """The quasi-static load-controlled cycle between the path's ends (`load_cycle`; dimensionless, as w).

    Attributes:
        sigma_low, sigma_high: the loads at the path's ends.
        eps_reached: where the loading stops at sigma_high (the path's end when `reaches_end`).
        reaches_end: the loading reaches the path's end (sigma_high exceeds every load before it).
        gamma_reached: the shear there.
        loading_snaps, unloading_snaps: the snaps on the way up and down.
        work_loading, work_unloading: the load's net work on each leg.
        below: the loading work up to eps_operating (0 without one).
    """

    sigma_low: float
    sigma_high: float
    eps_reached: float
    reaches_end: bool
    gamma_reached: float
    loading_snaps: tuple[LoadSnap, ...]
    unloading_snaps: tuple[LoadSnap, ...]
    work_loading: float
    work_unloading: float
    below: float

    @property
    def rules(self) -> dict[str, float]:
        """The accounting rules (crawler.gaits.accounting) of the quasi-static cycle (dimensionless)."""
        positive = max(self.work_loading, 0.0) + max(self.work_unloading, 0.0)
        return {"positive_per_step": positive, "per_phase": positive, "net": self.work_loading + self.work_unloading}


def _crossing(eps: np.ndarray, sigma: np.ndarray, k: int, level: float) -> float:
    """eps where sigma crosses `level` between samples k and k + 1 (linear)."""
    a, b = sigma[k], sigma[k + 1]
    return float(eps[k] + (level - a) / (b - a) * (eps[k + 1] - eps[k])) if b != a else float(eps[k])


def _snaps(path: CompressionPath, sense: int) -> list[LoadSnap]:
    """The snaps of the loading (sense +1, eps increasing) or unloading (-1) leg over the whole path."""
    order = np.arange(path.eps.size) if sense > 0 else np.arange(path.eps.size)[::-1]
    eps, sigma = path.eps[order], path.sigma[order]
    snaps, k = [], 0
    while k < eps.size - 1:
        if sense * (sigma[k + 1] - sigma[k]) >= 0.0:
            k += 1
            continue
        level = sigma[k]  # a limit load: the next sample with sigma back at it (sense-wise)
        later = np.nonzero(sense * (sigma[k + 1:] - level) >= 0.0)[0]
        if not later.size:
            break  # the leg ends inside the snap: handled by the caller (the end is not reached)
        j = k + 1 + int(later[0])
        eps_to = _crossing(eps, sigma, j - 1, level)
        lo, hi = sorted((float(eps[k]), eps_to))
        dw = path.at(hi)[1] - path.at(lo)[1]
        snaps.append(LoadSnap(float(level), float(eps[k]), eps_to, float(level * (hi - lo) - dw) if sense > 0
                              else float(dw - level * (hi - lo))))
        k = j
    return snaps


def load_cycle(path: CompressionPath, eps_operating: float | None = None) -> LoadCycle:
    """The quasi-static cycle under a load ramped from sigma(eps[0]) to sigma(eps[-1]) and back (module docstring).

    eps_operating: the compression (B1) below which the loading work is the one-off loading (`below`).
    """
    eps, sigma = path.eps, path.sigma
    running = np.maximum.accumulate(sigma)
    reaches = bool(sigma[-1] >= running[-2])
    if reaches:
        eps_reached = float(eps[-1])
    else:  # the first state where the load reaches sigma_high
        k = int(np.nonzero(sigma >= sigma[-1])[0][0])
        eps_reached = float(eps[0]) if k == 0 else _crossing(eps, sigma, k - 1, float(sigma[-1]))
    up = [s for s in _snaps(path, +1) if s.eps_from < eps_reached]
    down = _snaps(CompressionPath(*(a[eps <= eps_reached] for a in (eps, sigma, path.w, path.gamma))), -1) \
        if reaches else []
    w_low, w_high = float(path.w[0]), path.at(eps_reached)[1]
    loading = w_high - w_low + sum(s.dissipation for s in up)
    unloading = -(w_high - w_low) + sum(s.dissipation for s in down)
    below = 0.0
    if eps_operating is not None and eps[0] < eps_operating < eps_reached:
        below = path.at(eps_operating)[1] - w_low + sum(s.dissipation for s in up if s.eps_to <= eps_operating)
    return LoadCycle(float(sigma[0]), float(sigma[-1]), eps_reached, reaches, path.at(eps_reached)[2], tuple(up),
                     tuple(down), float(loading), float(unloading), float(below))


def reachable_windows(path: CompressionPath) -> list[tuple[float, float]]:
    """The eps intervals of the path a load ramped up from its start can hold the lattice in (records of sigma)."""
    running = np.maximum.accumulate(path.sigma)
    record = path.sigma >= running
    windows, start = [], None
    for k, ok in enumerate(record):
        if ok and start is None:
            start = k
        if start is not None and (not ok or k == record.size - 1):
            end = k if ok else k - 1
            windows.append((float(path.eps[start]), float(path.eps[end])))
            start = None
    return windows


def _walk(law: LatticeLaw, x: np.ndarray, grid: np.ndarray, options: StateSearch, what: str) -> list[np.ndarray]:
    """Energy minima of the unloaded lattice (F_s = F_n = 0) along the compressions `grid`, each descended
    from the previous one; ValueError where a step jumps farther than options.max_jump (its well vanished)."""
    states = []
    for e in grid:
        x_new = _descend(law, float(e), x, 0.0, options, what)
        if states and np.linalg.norm(x_new - x) > options.max_jump:
            raise ValueError(f"the {what} of {law.name!r} snaps from {x} to {x_new} at eps={e:.6g}")
        _check_stable_inside(law, float(e), x_new, options, what)
        states.append(x_new)
        x = x_new
    return states


def compression_path(law: LatticeLaw, eps_low: float, eps_high: float, shear_sign: int = 1, step: float = PATH_STEP,
                     options: StateSearch = StateSearch(), tilt: float = 0.0) -> tuple[CompressionPath, float | None]:
    """The law's quasi-static compression path from eps_low to eps_high (crawler.robot.global_switching's switch),
    sampled every `step` or finer, and its B1 (None when the natural path stays stable).

    The natural path is walked up from the low state to B1 and the sheared branch down from the high state to B1
    (each state descended from its neighbour, so each stays in its own well). tilt: the robot's shear bias
    (dimensionless, crawler.robot.scene.shear_biased): the states are those of w - tilt gamma (the switch's
    structure, B1 and its side, is the bare law's), and w is the tilted energy.

    Raises:
        ValueError: no global switching between the compressions (global_switching's message), a bad step, or a
            well vanishing on the way.
    """
    if not (isinstance(step, int | float) and math.isfinite(step) and step > 0.0):
        raise ValueError(f"step must be a positive number (eps), got {step!r}")
    switch = global_switching(law, eps_low, eps_high, shear_sign, options)
    b1 = switch.eps_critical
    law = shear_biased(law, tilt)
    if b1 is None:
        grid = np.linspace(eps_low, eps_high, math.ceil((eps_high - eps_low) / step) + 1)
        states = _walk(law, np.array(switch.low), grid, options, "natural rest state")
    else:
        lower = np.linspace(eps_low, b1, max(1, math.ceil((b1 - eps_low) / step)) + 1)[:-1]
        upper = np.linspace(eps_high, b1, max(1, math.ceil((eps_high - b1) / step)) + 1)[:-1]
        states = (_walk(law, np.array(switch.low), lower, options, "natural rest state")
                  + _walk(law, np.array(switch.high), upper, options, "sheared rest state")[::-1])
        grid = np.concatenate([lower, upper[::-1]])
    x = np.array(states)
    w, w_eps = (np.asarray(v, dtype=float) for v in law.evaluate(grid, x[:, 0], x[:, 1])[:2])
    return CompressionPath(grid, w_eps, w, x[:, 0]), b1


@functools.lru_cache(maxsize=32)
def cached_compression_path(law: LatticeLaw, eps_low: float, eps_high: float, shear_sign: int = 1, tilt: float = 0.0
                            ) -> tuple[CompressionPath, float | None]:
    """`compression_path` with the default step and search, cached per (law, eps_low, eps_high, shear_sign, tilt)
    (a path takes seconds: gaits, the report and its law records ask for the same ones)."""
    return compression_path(law, eps_low, eps_high, shear_sign, tilt=tilt)
