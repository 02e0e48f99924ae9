"""Stability map of a crawler scene: the largest stable time step per MuJoCo integrator (a benchmark).

For each integrator MuJoCo offers (Euler, RK4, implicit, implicitfast) the
scene's model is run, from its home keyframe, through the first half of the
local gait's scripted switch cycle (bottom pad off, bellow pushed to its open
limit and held: the snap into the sheared state, the fastest event of the
gait) at a trial time step h, commands updated every `control_period` s. A run
is stable when it ends with no MuJoCo warning, finite state and every joint
speed below `max_speed`. The largest stable h is found by bisection in log h
between a stable and an unstable bracket, to a relative width `rtol`.

The time step and integrator are changed on the compiled model directly
(SceneParams rejects time steps above its contact and pad-bellow limits, which
is what is measured here); MuJoCo clamps the contact time constant to at least
2 h by itself. The lattice forces are unaffected; the energy ledger is not
used here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from crawler.robot.scene import CrawlerScene

INTEGRATORS = ("Euler", "RK4", "implicit", "implicitfast")


@dataclass(frozen=True)
class StabilityOptions:
    """Settings of the stability bisection.

    duration: simulated time of each trial run (s).
    control_period: how often the scripted commands are updated (s).
    h_min, h_max: initial bracket of the time step (s); h_min must be stable.
    rtol: bisection stops when h_hi / h_lo - 1 < rtol.
    max_speed: a joint speed above it (m/s) is an instability (as CrawlerEnv's default).
    """

    duration: float = 2.0
    control_period: float = 0.02
    h_min: float = 1e-5
    h_max: float = 0.2
    rtol: float = 0.02
    max_speed: float = 10.0

    def __post_init__(self) -> None:
        for name in ("duration", "control_period", "h_min", "h_max", "rtol", "max_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"StabilityOptions.{name} must be a positive finite number, got {value!r}")
        if not self.h_min < self.h_max <= self.control_period * 10:
            raise ValueError(f"StabilityOptions needs h_min < h_max <= 10 control periods, got {self.h_min}, {self.h_max}")


@dataclass(frozen=True)
class StabilityRow:
    """Result for one integrator: the largest stable time step in [stable, unstable) (s)."""

    integrator: str
    stable: float
    unstable: float
    reason: str  # why the run at `unstable` failed ("" if h_max was stable)


def _commands(scene: CrawlerScene, t: float) -> np.ndarray:
    """Scripted commands at time t: bottom pad off at once, bellow ramped to its open limit over 0.5 s."""
    robot = scene.params.robot
    ctrl = np.zeros(scene.model.nu)
    ctrl[scene.actuators["pad_top"]] = 1.0
    ctrl[scene.actuators["pad_bottom"]] = 0.0
    if "bellow" in scene.actuators:
        ctrl[scene.actuators["bellow"]] = robot.bellow.open_force * min(t / 0.5, 1.0)
    return ctrl


def trial(scene: CrawlerScene, integrator: str, timestep: float, options: StabilityOptions) -> str:
    """Run the scripted snap at (integrator, timestep); "" if stable, else the reason."""
    model = scene.model
    saved = (model.opt.timestep, model.opt.integrator)
    model.opt.timestep = timestep
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    try:
        data = mujoco.MjData(model)
        scene.reset(data)
        per_update = max(1, round(options.control_period / timestep))
        updates = max(1, math.ceil(options.duration / (per_update * timestep)))
        with scene.lattice():
            for k in range(updates):
                data.ctrl[:] = _commands(scene, k * per_update * timestep)
                mujoco.mj_step(model, data, per_update)
                if any(data.warning[i].number for i in range(len(data.warning))):
                    return f"MuJoCo warnings {scene.warnings(data)} at t = {data.time:.3g} s"
                state = np.concatenate((data.qpos, data.qvel, data.act))
                if not np.isfinite(state).all():
                    return f"non-finite state at t = {data.time:.3g} s"
                speed = float(np.abs(data.qvel).max())
                if speed > options.max_speed:
                    return f"joint speed {speed:.3g} m/s at t = {data.time:.3g} s"
        return ""
    finally:
        model.opt.timestep, model.opt.integrator = saved


def largest_stable_timestep(scene: CrawlerScene, integrator: str, options: StabilityOptions = StabilityOptions()) -> StabilityRow:
    """Bisection in log h for the largest stable time step of one integrator.

    Raises:
        ValueError: unknown integrator, or h_min itself is unstable.
    """
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    why = trial(scene, integrator, options.h_min, options)
    if why:
        raise ValueError(f"{integrator}: h_min = {options.h_min} s is already unstable ({why})")
    lo, hi = options.h_min, options.h_max
    reason = trial(scene, integrator, hi, options)
    if not reason:
        return StabilityRow(integrator, hi, math.inf, "")
    while hi / lo - 1.0 > options.rtol:
        mid = math.sqrt(lo * hi)
        why = trial(scene, integrator, mid, options)
        if why:
            hi, reason = mid, why
        else:
            lo = mid
    return StabilityRow(integrator, lo, hi, reason)


def stability_map(scene: CrawlerScene, options: StabilityOptions = StabilityOptions(),
                  integrators: tuple[str, ...] = INTEGRATORS) -> list[StabilityRow]:
    """`largest_stable_timestep` for each integrator."""
    return [largest_stable_timestep(scene, name, options) for name in integrators]


def table(rows: list[StabilityRow], scene: CrawlerScene) -> str:
    """The map as text, with the scene's own time step and its margin (largest stable / default)."""
    default, own = scene.params.timestep, scene.params.integrator
    lines = [f"law: {scene.law.name}; scene time step {default:g} s ({own}); stable = no warning, finite, speeds < max",
             f"{'integrator':14s} {'largest stable h (s)':>21s} {'first unstable h (s)':>21s} {'margin':>8s}  reason"]
    for row in rows:
        margin = row.stable / default
        lines.append(f"{row.integrator:14s} {row.stable:21.4g} {row.unstable:21.4g} {margin:7.1f}x  {row.reason}")
    return "\n".join(lines)


__all__ = ["INTEGRATORS", "StabilityOptions", "StabilityRow", "largest_stable_timestep", "stability_map",
           "table", "trial"]
