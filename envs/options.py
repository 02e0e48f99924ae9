"""Options of the crawler environment (frozen, checked), built from its keyword arguments, and
what the env derives from a fitted force law: its local switching cycle and mode thresholds.

Fitted laws (`is_fitted_law`: a shipped name, a force-law file or a `crawler.robot.law.LatticeLaw`)
set the local gait's defaults from the law itself (`law_switching`, computed once per law
and compression per process); the TEST fixtures of `crawler.robot.testing` (objects with
`lattice_law()`) keep the fixed defaults (`ModeThresholds()`, `LocalGait()`), which the
tests are written against.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from crawler.robot.law import LatticeLaw
from crawler.robot.states import LocalSwitching, local_switching
from crawler.robot.params import LatticeParams, RobotParams, SceneParams

from envs.modes import ModeThresholds, unbuckled_slope


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see CrawlerEnv, "Rewards").

    Attributes:
        forward: per m/s of forward speed of the fixtures' mean x (s/m). Default
            1e3: 1 per mm/s.
        drive_energy: per W of positive power of the switching drive (central
            bellow or compression servo) (1/W). Default 1e2: 0.1 per mW, so the
            shipped gaits earn more by crawling than they pay in energy (local
            0.81 mm/s at 1.9 mW, global 1.5 mm/s at 5.9 mW: docs/environment.md).
        pad_energy: per W of positive power of the two pad bellows (1/W), default 1e2.
    """

    forward: float = 1e3
    drive_energy: float = 1e2
    pad_energy: float = 1e2

    def __post_init__(self) -> None:
        for name in ("forward", "drive_energy", "pad_energy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"RewardWeights.{name} must be a finite number >= 0, got {value!r}")


ENV_STEP = 0.02  # default env step dt (s): frame_skip = round(ENV_STEP / timestep) unless given


def default_frame_skip(timestep: float) -> int:
    """Physics steps per env step that make dt closest to ENV_STEP (at least 1) at `timestep` (s)."""
    return max(1, round(ENV_STEP / timestep))


@dataclass(frozen=True)
class EnvOptions:
    """Everything a CrawlerEnv is, besides its force law and rendering.

    Attributes:
        scene: the MuJoCo scene (robot, gait, time step, integrator).
        frame_skip: physics steps per env step; dt = frame_skip * timestep (s); default
            `default_frame_skip` of the default time step (10: dt = 20 ms).
        forward_direction: +1 rewards motion towards +x, -1 towards -x.
        reward: reward weights.
        reset_noise_scale: half width (m) of the uniform noise added on reset to
            the two glide positions and delta (0: start exactly at home).
        max_speed: any joint speed above it (m/s) is an instability (terminates).
        modes: lattice mode classification thresholds (CrawlerEnv's default for a fitted law:
            `law_mode_thresholds`).
    """

    scene: SceneParams = field(default_factory=SceneParams)
    frame_skip: int = default_frame_skip(SceneParams.timestep)
    forward_direction: int = 1
    reward: RewardWeights = field(default_factory=RewardWeights)
    reset_noise_scale: float = 0.0
    max_speed: float = 10.0
    modes: ModeThresholds = field(default_factory=ModeThresholds)

    def __post_init__(self) -> None:
        if isinstance(self.frame_skip, bool) or not isinstance(self.frame_skip, int) or self.frame_skip < 1:
            raise ValueError(f"EnvOptions.frame_skip must be a positive integer, got {self.frame_skip!r}")
        if self.forward_direction not in (1, -1):
            raise ValueError(f"EnvOptions.forward_direction must be +1 or -1, got {self.forward_direction!r}")
        if not (math.isfinite(self.reset_noise_scale) and self.reset_noise_scale >= 0.0):
            raise ValueError(f"EnvOptions.reset_noise_scale must be a finite number >= 0, got {self.reset_noise_scale!r}")
        if not (math.isfinite(self.max_speed) and self.max_speed > 0.0):
            raise ValueError(f"EnvOptions.max_speed must be positive, got {self.max_speed!r}")

    @property
    def dt(self) -> float:
        """Duration of one env step (s)."""
        return self.frame_skip * self.scene.timestep


def is_fitted_law(law: Any) -> bool:
    """Whether `law`, as CrawlerEnv takes it (envs.laws), is a fitted force law: a shipped law's name,
    a force-law file or a LatticeLaw. False for the TEST fixtures (crawler.robot.testing objects with
    `lattice_law()`), whose gaits and mode thresholds keep their fixed defaults."""
    return isinstance(law, str | Path | LatticeLaw)


@lru_cache(maxsize=64)
def law_switching(law: LatticeLaw, compression: float) -> LocalSwitching:
    """`crawler.robot.states.local_switching(law, compression)`, computed once per (law, compression)
    per process (a LatticeLaw hashes by identity; envs.laws loads each law once).

    Raises:
        ValueError: the law has no local switching cycle at that compression (the message of
            `local_switching` says why; failures are not cached).
    """
    return local_switching(law, compression)


@lru_cache(maxsize=64)
def law_unbuckled_slope(law: LatticeLaw) -> float:
    """`envs.modes.unbuckled_slope(law)`, computed once per law per process."""
    return unbuckled_slope(law)


def global_mode_thresholds(law: LatticeLaw) -> ModeThresholds:
    """The global gait's default mode thresholds for a fitted law: the fixed ones, with the
    symmetric mode's closure counted from the law's unbuckled lattice (`law_unbuckled_slope`),
    which the global gait's compression closes beyond the fixed -0.03 (the baseline law's
    unbuckled hole at eps = 0.03: delta_bar = -0.044). The fixed `ModeThresholds()`, with a
    UserWarning, when the law has no natural rest state to measure the slope on."""
    try:
        return ModeThresholds(unbuckled_slope=law_unbuckled_slope(law))
    except ValueError as exc:
        warnings.warn(f"CrawlerEnv: no unbuckled hole closure of {law.name!r} ({exc}); falling back to the fixed "
                      f"{ModeThresholds()}; pass mode_thresholds= to set them", stacklevel=3)
        return ModeThresholds()


def law_mode_thresholds(law: LatticeLaw, robot: RobotParams) -> ModeThresholds:
    """The local gait's default mode thresholds for a fitted law at the robot's compression.

    `ModeThresholds.from_rest_states` of the law's symmetric and sheared rest states
    (`law_switching`, so the same as `ModeThresholds.for_law` but computed once): halfway between
    them. The fixed `ModeThresholds()`, with a UserWarning naming the reason, when the law has no
    switching cycle there or its rest states do not bound modes (a "symmetric" state sheared as
    much as the sheared one, or with an open hole: a poor fit). Also warns when the bellow's range
    [-close_force, open_force] (N) cannot reach the law's forward or return switching force
    (F = f `LatticeParams.hole_force_scale`): that env cannot switch.
    """
    compression, bellow = robot.lattice.compression, robot.bellow
    try:
        switching = law_switching(law, compression)
        thresholds = ModeThresholds.from_rest_states(switching.symmetric, switching.sheared)
    except ValueError as exc:
        warnings.warn(f"CrawlerEnv: no mode thresholds from the local switching cycle of {law.name!r} at compression "
                      f"{compression} ({exc}); falling back to the fixed {ModeThresholds()}; pass mode_thresholds= "
                      "to set them", stacklevel=3)
        return ModeThresholds()
    newtons = robot.lattice.hole_force_scale
    forward, back = switching.forward.force * newtons, switching.back.force * newtons
    if forward >= bellow.open_force or -back >= bellow.close_force:
        warnings.warn(f"CrawlerEnv: force law {law.name!r} switches at {forward:.4g} N forward and {back:.4g} N back "
                      f"(compression {compression}), beyond the bellow's range [-{bellow.close_force}, "
                      f"{bellow.open_force}] N (RobotParams.bellow): the lattice cannot switch", stacklevel=3)
    return thresholds
