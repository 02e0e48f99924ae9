"""Quasi-static convergence of a gait's drive energy: the gait rerun with ever slower drive ramps.

    study = convergence_study(local_gait_for("robot", bellow_control="displacement"), "robot",
                              ramps=(1.0, 4.0, 16.0, 32.0, 64.0, 128.0))
    study.limit("per_phase"), study.slowest.stride_m

Each point reruns the gait (crawler.gaits.run.run_gait, one cycle from the env's home state, no
warm-up: the home state is the cycle's rest state) with its drive ramps (`RAMP_FIELDS`: the bellow's
force or stroke ramps, or the compression ramps) set to the point's ramp time, holds and pad times
unchanged, and records the drive's energy by the three accounting rules (crawler.gaits.accounting),
the stride, and the drive work done below the gait's operating point (`operating_eps`: the global
gait's loading from compression_low up to the law's B1, reported apart).

The quasi-static limit of a rule (`Convergence.limit`) is Aitken's extrapolation of its values at the
three slowest ramps when those ramps are geometric (T, qT, q^2 T) and the values converge
geometrically (differences of one sign, shrinking by at most `MAX_AITKEN_RATIO`, and an extrapolation
of non-negative values that stays non-negative), which holds for an excess decaying as a power of
the ramp time (viscous losses ~ 1/T; the late snap at a fold under force control ~ T^(-2/3)); else
the slowest ramp's value. The dynamic excess at a ramp is its value minus the limit.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from crawler.gaits.accounting import RULES
from crawler.gaits.definitions import Gait, GlobalGait
from crawler.gaits.run import run_gait

RAMP_FIELDS = {"local": ("bellow_ramp",), "global": ("ramp_up", "ramp_down")}
#: The largest ratio of successive differences Aitken's extrapolation is trusted with: an excess ~ T^-p over
#: ramps doubling in length has ratio 2^-p (viscous losses p = 1: 0.5; the late snap at a fold p = 2/3: 0.63);
#: nearer 1 the step q/(1 - q) amplifies the values' noise more than 4 times (a TEST law's short study
#: extrapolated below zero).
MAX_AITKEN_RATIO = 0.8
COARSE_FROM = 16.0  # (s) ramps this long or longer run at the coarser control rate
COARSE_FRAME_SKIP = 100  # physics steps per env step for them (CrawlerEnv's default: 20)


@dataclass(frozen=True)
class RampPoint:
    """One ramp time of a convergence study (SI units).

    Attributes:
        ramp: drive ramp time (s).
        period: cycle period (s).
        rules: drive energy per cycle by rule (J).
        below_operating_point: drive net work of stroke 1 below the operating compression (J; 0
            without one).
        stride_m: stride of the cycle (m).
        switches_ok: both switches of the cycle happened.
        steps_outside_domain: env steps with the law evaluated outside its box.
        failure_reason: "" or why the cycle failed.
        wall_s: wall time of the run (s).
    """

    ramp: float
    period: float
    rules: dict[str, float]
    below_operating_point: float
    stride_m: float
    switches_ok: bool
    steps_outside_domain: int
    failure_reason: str
    wall_s: float


@dataclass(frozen=True)
class Convergence:
    """A convergence study: the points, slowest last."""

    gait: Gait
    points: tuple[RampPoint, ...]

    @property
    def slowest(self) -> RampPoint:
        return self.points[-1]

    def values(self, rule: str) -> np.ndarray:
        """(n,) the drive energy by `rule` at each ramp (J)."""
        if rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {rule!r}")
        return np.array([p.rules[rule] for p in self.points])

    def extrapolated(self, rule: str) -> bool:
        """Whether `limit(rule)` is Aitken's extrapolation (else it is the slowest ramp's value)."""
        return _aitken(np.array([p.ramp for p in self.points]), self.values(rule)) is not None

    def limit(self, rule: str) -> float:
        """The quasi-static limit of `rule` (J): Aitken's extrapolation or the slowest ramp's value."""
        values = self.values(rule)
        found = _aitken(np.array([p.ramp for p in self.points]), values)
        return float(values[-1]) if found is None else found

    def at(self, ramp: float) -> RampPoint:
        """The point at ramp time `ramp` (s)."""
        for point in self.points:
            if math.isclose(point.ramp, ramp, rel_tol=1e-12):
                return point
        raise ValueError(f"the study has no ramp {ramp} s; it has {[p.ramp for p in self.points]}")

    @property
    def wall_s(self) -> float:
        return float(sum(p.wall_s for p in self.points))


def _aitken(ramps: np.ndarray, values: np.ndarray) -> float | None:
    """Aitken's limit of the three slowest values, or None (see the module docstring)."""
    if len(values) < 3:
        return None
    t, e = ramps[-3:], values[-3:]
    if not math.isclose(t[1] / t[0], t[2] / t[1], rel_tol=1e-9):
        return None
    d1, d2 = e[1] - e[0], e[2] - e[1]
    if d1 == 0.0 or not 0.0 < d2 / d1 <= MAX_AITKEN_RATIO:
        return None
    q = d2 / d1
    limit = float(e[2] + d2 * q / (1.0 - q))
    if limit < 0.0 <= e.min():  # past zero: the values' decay is not the assumed geometric one
        return None
    return limit


def convergence_study(gait: Gait, law: Any, ramps: tuple[float, ...], env: dict | None = None,
                      operating_eps: float | None = None, coarse_from: float = COARSE_FROM) -> Convergence:
    """Rerun `gait` on `law` at each drive ramp time of `ramps` (s, increasing; see the module docstring).

    env: further CrawlerEnv keyword arguments (the law goes in as `law`). operating_eps: the compression
    below which stroke 1's drive work is the one-off loading (the global gait's B1), or None. Ramps of
    coarse_from s or more run at the coarser control rate COARSE_FRAME_SKIP (env steps of 0.1 s at the
    default 1 ms physics step; the commands are ramps of >= 160 such steps, the physics step unchanged).

    Raises:
        ValueError: ramps not positive and increasing, or the gait rejects a ramp (a phase shorter than
            the env step).
    """
    if not ramps or any(r <= 0 or not math.isfinite(r) for r in ramps) or any(b <= a for a, b in zip(ramps, ramps[1:])):
        raise ValueError(f"ramps must be positive, finite and increasing (s), got {ramps!r}")
    points = []
    for ramp in ramps:
        slowed = dataclasses.replace(gait, **dict.fromkeys(RAMP_FIELDS[gait.kind], float(ramp)))
        start = time.perf_counter()
        coarse = {"frame_skip": COARSE_FRAME_SKIP} if ramp >= coarse_from else {}
        result = run_gait(slowed, n_cycles=1, warmup_cycles=0, env={**coarse, **(env or {}), "law": law})
        wall = time.perf_counter() - start
        summary = result.summary()
        rules = {rule: summary[f"drive_energy_{rule}_J"] for rule in RULES}
        below = _below(result, operating_eps) if isinstance(gait, GlobalGait) and operating_eps is not None else 0.0
        points.append(RampPoint(ramp=float(ramp), period=result.period, rules=rules, below_operating_point=below,
                                stride_m=summary["stride_m"], switches_ok=summary["switches_ok"],
                                steps_outside_domain=summary["steps_outside_domain"],
                                failure_reason=summary["failure_reason"], wall_s=wall))
    return Convergence(gait=gait, points=tuple(points))


def _below(result, operating_eps: float) -> float:
    """Drive net work of the first cycle's stroke 1 over the env steps that start below operating_eps (J)."""
    steps = result.gait.phase_steps(result.dt)
    stroke_1 = int(np.sum(steps[: len(result.gait.strokes()[0].drive) + 2]))
    eps = result.series["eps"][:stroke_1]
    work = np.diff(result.series["drive_work_net"][: stroke_1 + 1])
    return float(np.sum(work[eps < operating_eps]))
