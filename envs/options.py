"""Options of the crawler environment (frozen, checked), built from its keyword arguments."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from crawler.params import SceneParams

from envs.modes import ModeThresholds


@dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms (see CrawlerEnv, "Rewards").

    Attributes:
        forward: per m/s of forward speed of the fixtures' mean x (s/m). Default
            1e3: 1 per mm/s.
        drive_energy: per W of positive power of the switching drive (central
            bellow or compression servo) (1/W). Default 1e3: 1 per mW.
        pad_energy: per W of positive power of the two pad bellows (1/W).
    """

    forward: float = 1e3
    drive_energy: float = 1e3
    pad_energy: float = 1e3

    def __post_init__(self) -> None:
        for name in ("forward", "drive_energy", "pad_energy"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"RewardWeights.{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True)
class EnvOptions:
    """Everything a CrawlerEnv is, besides its force law and rendering.

    Attributes:
        scene: the MuJoCo scene (robot, gait, time step, integrator).
        frame_skip: physics steps per env step; dt = frame_skip * timestep (s).
        forward_direction: +1 rewards motion towards +x, -1 towards -x.
        reward: reward weights.
        reset_noise_scale: half width (m) of the uniform noise added on reset to
            the two glide positions and delta (0: start exactly at home).
        max_speed: any joint speed above it (m/s) is an instability (terminates).
        modes: lattice mode classification thresholds.
    """

    scene: SceneParams = field(default_factory=SceneParams)
    frame_skip: int = 20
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

