"""The options of the report's simulated sections (`crawler.report.build.build_report`)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class ReportOptions:
    """What the simulated sections run (defaults keep the whole report to a few minutes on 2 cores).

    Attributes:
        n_cycles: gait cycles per simulated run (the first is reported apart from the steady ones).
        sweep_compressions: compressions eps of the sweep grid.
        sweep_force_factors: bellow force factors k of the sweep grid (1): push k F_fwd and pull
            k |F_ret|, F_fwd > 0 and F_ret < 0 the law's forward and return switching forces (N) at
            the robot's compression (LatticeParams().compression), so k < 1 does not switch there.
        sweep_cycles: measured cycles per sweep point (after 1 warm-up).
        timesteps: physics time steps (s) of the run-time-against-error study; each divides the 20 ms env step.
        reference_timestep: its small-step Euler reference (s).
        accuracy_period: the period of its local gait (s, every phase scaled); None: the law's own gait's.
        convergence_ramps: drive ramp times (s) of the quasi-static convergence study
            (crawler.gaits.quasi_static): each gait rerun, one cycle, with its bellow force or stroke
            ramps (local) or compression ramps (global) this long, holds unchanged; the gait's own
            ramp is added when absent. Geometric at the slow end (the limit is Aitken's
            extrapolation of the three slowest).
        convergence_extra_ramps: (gait key, ramps) pairs: slower ramps (s) added to convergence_ramps for the
            gaits that need them to come within 3 % of FE at the slowest: the force-controlled local gait, whose
            late snap at the fold decays only like T^(-2/3) (+3.3 % at 128 s, +2.1 % at 256 s).
        render: draw the scene (EGL offscreen); False skips the picture.
        workers: sweep worker processes (None: the sweep engine's default).
        bench: a `crawler bench --json FILE` record; the run-time-against-error section then also
            reports its step costs, sweep throughput and FE-in-the-loop speed-up (None: not shown).
    """

    n_cycles: int = 3
    sweep_compressions: tuple[float, ...] = (0.05, 0.06, 0.07)
    sweep_force_factors: tuple[float, ...] = (0.75, 1.25, 1.75)
    sweep_cycles: int = 2
    timesteps: tuple[float, ...] = (5e-4, 1e-3, 2e-3)
    reference_timestep: float = 6.25e-5
    accuracy_period: float | None = None
    convergence_ramps: tuple[float, ...] = (1.0, 4.0, 16.0, 32.0, 64.0, 128.0)
    convergence_extra_ramps: tuple[tuple[str, tuple[float, ...]], ...] = (("local_force_control", (256.0,)),)
    render: bool = True
    workers: int | None = None
    bench: str | None = None

    def __post_init__(self) -> None:
        for name in ("n_cycles", "sweep_cycles"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ReportOptions.{name} must be an integer >= 1, got {value!r}")
        for name in ("sweep_compressions", "sweep_force_factors", "timesteps", "convergence_ramps"):
            values = getattr(self, name)
            if not values or not all(isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"ReportOptions.{name} must be a non-empty tuple of positive numbers, got {values!r}")
        for pair in self.convergence_extra_ramps:
            ok = isinstance(pair, tuple) and len(pair) == 2 and isinstance(pair[0], str) and isinstance(pair[1], tuple)
            if not ok or not all(isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in pair[1]):
                raise ValueError(f"ReportOptions.convergence_extra_ramps must hold (gait key, (ramp s, ...)) pairs, got {pair!r}")
        if len(self.timesteps) < 2:
            raise ValueError("ReportOptions.timesteps needs at least two time steps")
        period = self.accuracy_period
        if period is not None and (isinstance(period, bool) or not isinstance(period, int | float)
                                   or not (math.isfinite(period) and period > 0)):
            raise ValueError(f"ReportOptions.accuracy_period must be a positive number of seconds or None, got {period!r}")

