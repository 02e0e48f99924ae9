"""`Crawler-v0`: the buckling-lattice crawler robot (docs/environment.md) as a gymnasium environment."""

from __future__ import annotations

import dataclasses
import math
import os
import weakref
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces, utils

from crawler.robot.callback import lattice_callback
from crawler.robot.ledger import USERDATA
from crawler.robot.params import RobotParams, SceneParams
from crawler.robot.scene import CrawlerScene

from envs import lease
from envs.laws import resolve_law
from envs.modes import ModeThresholds
from envs.observations import OBSERVATION_NAMES, POSITION_NAMES, observation_map, observation_names
from envs.options import (EnvOptions, RewardWeights, default_frame_skip, global_mode_thresholds, is_fitted_law,
                          law_mode_thresholds)
from envs.rendering import OffscreenRenderer, WindowRenderer, display_available, require_display
from envs.scenes import shared_scene
from envs.sketch import capsule_frames, lattice_segments
from envs.snapshot import LedgerSnapshot
from envs.stepping import NONFINITE_ACTION, apply_action, read_state

OFFSCREEN_MODES = ("rgb_array", "depth_array")
OFFSCREEN_GL = "egl"  # MUJOCO_GL default for offscreen rendering (EGL works headless here; OSMesa did not)
DEFAULT_SIZE = 480  # (pixels)
LATTICE_LINE_RADIUS = 1.0e-3  # radius of the capsules drawing the lattice outline (m)
LATTICE_RGBA = np.array([0.85, 0.35, 0.2, 1.0])


# SceneParams fields CrawlerEnv takes as keyword-only arguments besides timestep and integrator (None:
# SceneParams' default): the contact's and the constraint solver's constants
SOLVER_ARGUMENTS = ("contact_time_constant", "contact_damping_ratio", "contact_impedance", "friction_impedance_ratio",
                    "solver_iterations", "solver_tolerance", "noslip_iterations")


def _physics_options(model: mujoco.MjModel) -> dict:
    """The MjOption fields the scene, the energy ledger and the reward depend on."""
    opt = model.opt
    return {"timestep": float(opt.timestep), "integrator": int(opt.integrator), "gravity": tuple(opt.gravity.tolist()),
            "impratio": float(opt.impratio), "iterations": int(opt.iterations), "tolerance": float(opt.tolerance),
            "noslip_iterations": int(opt.noslip_iterations)}


class CrawlerEnv(gym.Env, utils.EzPickle):
    r"""
    ## Description
    A soft crawling robot whose muscle is a multistable buckling lattice
    (Shen et al., Phys. Rev. B 107, 214103 (2023); docs/physics.md). The
    lattice lies flat on a worktop between two rigid fixtures (`top`,
    `bottom`), each on a glide along x (the lattice's shear direction). A
    pneumatic bellow under each fixture presses a friction pad on the worktop
    (holding that fixture); a bellow in the lattice's central hole pushes it
    open or pulls it shut. Switching the lattice between its symmetric and
    sheared states while swapping the pads makes the robot crawl along x. The
    lattice acts through its reduced force law w(eps, gamma, delta_bar),
    evaluated inside every physics step (crawler.robot.callback).

    Two gait families: `gait="local"` (active nudging: central bellow and pads;
    registered as `Crawler-v0`) and `gait="global"` (the central bellow is
    absent; a servo changes the compression eps between the unbuckled and the
    sheared state; registered as `CrawlerGlobal-v0` with law="baseline" and
    compression=0.03, envs.GLOBAL_ENV_KWARGS). Full reference:
    docs/environment.md.

    Units: SI (m, s, N, J, W). Reduced coordinates: eps = u_a/H (compression),
    gamma = u_s/H = (x_top - x_bottom)/H (shear), delta_bar = delta/(2r)
    (opening of the central hole), H = L = 125.5 mm and r = 13.65 mm at the
    default scale 2.5.

    ## Action Space
    `Box(low, high, (3,), float32)`, in physical units (as the MuJoCo v5 envs;
    wrap with `gymnasium.wrappers.RescaleAction` for [-1, 1]):

    | Num | Action | Min | Max | Actuator | Unit |
    |-----|--------|-----|-----|----------|------|
    | 0 | local: central bellow force demand; + opens the hole, - closes it (vacuum). The applied force follows it with the pneumatic time constant (default 0.05 s). The range (RobotParams.bellow) must hold the law's switching forces (with a fitted law the env warns when it does not) | -close_force (-10) | open_force (10) | `bellow` | N |
    | 0 | global: target compression eps of the compression servo; the servo (stiffness 1e6 N/m) tracks the target through a first-order command filter, time constant `command_time_constant` (default 0.1 s), so a step in eps settles in ~0.5 s | min_compression (0.001) | max_compression (0.12) | `compress` | 1 |
    | 0 | global, force-controlled servo (RobotParams.compression_drive.control = "force"): compressive load on the top fixture, through the same command filter | 0 | max_force (30) | `compress` | N |
    | 1 | top pad bellow inflation command: 0 deflated (pad lifted `stroke` = 3 mm, fixture free), 1 inflated (pad pressed with `press_force` = 10 N, fixture held by friction); in between, the bellow's free extension stroke (1 - 2c) moves linearly, so the pad touches down at c = 0.5 and the pressing force rises from 0 at c = 0.5 to press_force at c = 1 | 0 | 1 | `pad_top` | 1 |
    | 2 | bottom pad bellow inflation command, as action 1 | 0 | 1 | `pad_bottom` | 1 |

    Invalid actions (wrong shape, NaN or inf, not numeric) raise ValueError.
    Finite actions outside the bounds are clipped to them (what MuJoCo's
    `ctrllimited` does for the MuJoCo v5 envs; here explicitly, so that
    `data.ctrl` holds what acts) and `info["action_clipped"]` is True.

    ## Observation Space
    `Box(-inf, inf, (15,), float64)`, affine in the MuJoCo state (envs.observations);
    `env.obs_names` names the entries (`OBSERVATION_UNITS` their units). With
    `exclude_current_positions_from_observation=True` entries 0 and 1 (the
    absolute positions) are left out: `(13,)`, the rest in the same order.

    | Num | Observation | Unit |
    |-----|-------------|------|
    | 0 | x position of the top fixture (glide_top) | m |
    | 1 | x position of the bottom fixture (glide_bottom) | m |
    | 2 | x velocity of the top fixture | m/s |
    | 3 | x velocity of the bottom fixture | m/s |
    | 4 | shear gamma = (x_top - x_bottom)/H | 1 |
    | 5 | d gamma/dt | 1/s |
    | 6 | hole opening delta_bar = delta/(2r) | 1 |
    | 7 | d delta_bar/dt | 1/s |
    | 8 | compression eps (constant in the local gait) | 1 |
    | 9 | d eps/dt (0 in the local gait) | 1/s |
    | 10 | top pad bellow inflation state p in [0, 1] (filtered command) | 1 |
    | 11 | bottom pad bellow inflation state p | 1 |
    | 12 | top pad height above its pressed rest (slide position; about -penetration when pressed, ~stroke when lifted) | m |
    | 13 | bottom pad height | m |
    | 14 | central bellow force on the hole, + opening (0 in the global gait) | N |

    Observations are always finite: if the simulation produced non-finite
    numbers, the last finite observation is returned and the episode terminates.

    ## Rewards
    reward = reward_forward + reward_drive_energy + reward_pad_energy, per step of dt = frame_skip * timestep:

    - reward_forward = w_forward * direction * (x_c(t + dt) - x_c(t)) / dt, x_c = (x_top + x_bottom)/2 (m), direction = forward_direction (+1: towards +x);
    - reward_drive_energy = -w_drive * E_drive / dt, E_drive the positive work (J) of the switching drive (central bellow or compression servo) over the step;
    - reward_pad_energy = -w_pad * E_pads / dt, E_pads the positive work of the two pad bellows.

    Default weights w_forward = 1e3 s/m (1 per mm/s), w_drive = w_pad = 1e2 1/W
    (0.1 per mW): O(1) per step; standing still (pads held, drive at rest) earns
    0 (below 1e-6 per step: the pressed pads' contact rings at ~1e-12 J; the
    global servo first takes up the lattice's load, ~-1 in the first step and
    below 1e-6 after 0.4 s); the shipped gaits earn on average +0.6 per step
    (local, robot law: 0.81 mm/s for 1.9 mW) and +0.9 (the report's global
    gait on CrawlerGlobal-v0, baseline law: 1.5 mm/s for 5.9 mW).

    Positive work is what a pump must supply: the ledger sums, per physics
    substep, only the substeps in which the actuator did positive work
    (crawler.robot.ledger; exact per substep for the Euler integrator). Each term is
    in `info` and they sum exactly (in that order) to the reward.

    ## Info
    `x_position` (x_c, m), `x_velocity` (m/s), the three reward terms,
    `drive_energy` and `pad_energy` (J, this step), `distance_travelled` (m,
    x_c - x_c at reset, along forward_direction: the stride so far),
    `energy_used` (J, positive work of all actuators since reset), `ledger` (a
    `LedgerSnapshot`: the full energy ledger since reset, crawler.robot.ledger.EnergyLedger
    attributes, exact at the current state), `lattice_mode` (`LatticeMode`:
    unbuckled, symmetric, sheared_left, sheared_right; envs.modes),
    `law_outside_domain` (the force law was evaluated outside its validity
    domain during the step; at reset: at the reset state), `action_clipped`,
    `instability` ("" when stable, else the reason). Reset info has the same
    keys without the reward and per-step energy terms (distance_travelled and
    energy_used are 0).

    ## Starting State
    The scene's `home` keyframe: both pads pressed, central bellow off, the
    lattice at rest in its unloaded equilibrium at the compression eps (the
    symmetric state for the nudged robot design), fixtures centred at x = 0.
    `reset_noise_scale` > 0 adds U(-s, s) (m) to the two glide positions and
    delta, drawn from the env's `np_random` (seeded by `reset(seed=...)`).

    ## Episode End
    Termination: an instability, i.e. a MuJoCo warning (e.g. bad qacc), a joint
    speed above `max_speed`, non-finite numbers or a non-finite force-law
    value; `info["instability"]` says which. Truncation: by the TimeLimit
    wrapper of `gymnasium.make` (default 3000 steps, 60 s at the default dt).

    ## Arguments
    | Parameter | Type | Default | Description |
    |-----------|------|---------|-------------|
    | `law` | str, Path, LatticeLaw or object with `lattice_law()` | `"robot"` | the lattice design's force law (envs.laws); `"robot"` needs `assets/force_law_robot.json` |
    | `gait` | str | `"local"` | `"local"` (central bellow) or `"global"` (compression servo) |
    | `compression` | float | `0.06` | eps set by the glide spacing (the global gait's servo starts there) |
    | `robot` | RobotParams or None | None | robot design (masses, pads, bellows, lattice damping); None: defaults; `compression` overrides its lattice compression |
    | `timestep` | float | `2e-3` | physics time step (s); SceneParams' default, the fastest within 0.5 % of a converged run on the shipped gaits (docs/physics.md) |
    | `integrator` | str | `"Euler"` | `"Euler"`, `"implicitfast"` or `"RK4"` (the ledger books each) |
    | `contact_time_constant` | float or None | None | pad-worktop contact solref time constant (s), >= 2 `timestep`; None: SceneParams' (4e-3) |
    | `contact_damping_ratio` | float or None | None | its solref damping ratio; None: SceneParams' (1) |
    | `contact_impedance` | float or None | None | its solimp impedance, in (0, 1); None: SceneParams' (0.99) |
    | `friction_impedance_ratio` | float or None | None | MuJoCo impratio of the pad friction (>= 1); None: SceneParams' (1000) |
    | `solver_iterations`, `solver_tolerance`, `noslip_iterations` | int, float, int or None | None | MuJoCo's constraint solver settings; None: SceneParams' (100, 1e-8, 0) |
    | `frame_skip` | int or None | None | physics steps per env step; None: round(20 ms / `timestep`), so dt = 20 ms at the default step |
    | `forward_direction` | int | `1` | +1 rewards motion towards +x, -1 towards -x |
    | `forward_reward_weight` | float | `1e3` | w_forward (s/m) |
    | `drive_energy_cost_weight` | float | `1e2` | w_drive (1/W) |
    | `pad_energy_cost_weight` | float | `1e2` | w_pad (1/W) |
    | `reset_noise_scale` | float | `0.0` | reset noise half width (m) |
    | `max_speed` | float | `10.0` | joint speed treated as an instability (m/s) |
    | `mode_thresholds` | ModeThresholds or None | None | lattice mode classification; None: for a fitted law (name, file or LatticeLaw) in the local gait halfway between the law's rest states at `compression` (`ModeThresholds.for_law`, computed once per law and compression: envs.options.law_mode_thresholds; the fixed `ModeThresholds()` with a warning if the law has no switching cycle there); for a fitted law in the global gait the fixed thresholds with the law's unbuckled hole closure (envs.options.global_mode_thresholds); TEST fixtures: `ModeThresholds()` |
    | `exclude_current_positions_from_observation` | bool | `False` | leave x_top, x_bottom out of the observation (`False` keeps the v0 layout) |
    | `xml_file` | str, Path or None | None | MJCF file compiled instead of the generated scene, e.g. an edited copy of `env.unwrapped.scene.xml` (worktop, colours, friction, obstacles); it must keep the generated joints, actuators, `home` keyframe and userdata size (its `<include>` of the robot resolves to the generated robot) |
    | `render_mode` | str or None | None | `"rgb_array"`, `"depth_array"` (offscreen; MUJOCO_GL defaults to egl) or `"human"` (window; without a display, i.e. neither DISPLAY nor WAYLAND_DISPLAY set on Linux, it raises `envs.rendering.NoDisplayError` and the instance's `metadata["render_modes"]` leaves it out, so `check_env` passes headless). None never opens a window or a GL context |
    | `width`, `height` | int | `480` | image size (pixels) |
    | `default_camera_config` | dict or None | top view | mjvCamera attributes (lookat, distance, elevation, azimuth) |

    The picture shows the lattice in its current state as a kinematic sketch
    from (eps, gamma, delta_bar) (envs.sketch: exact mean deformation and
    central-hole opening, checkerboard hole pattern), drawn on the fixtures.

    ## Multiple environments
    MuJoCo's passive callback is global to the process; envs lease it
    (envs.lease): any number of envs of one law share one compiled callback,
    envs of different laws in one process (e.g. a SyncVectorEnv) work
    sequentially, and `close()` releases it. Envs of equal options and law
    share one compiled MjModel (envs.scenes), each with its own MjData. Its
    physics options belong to the env: a direct change of `model.opt`
    (timestep, integrator, gravity) makes the next `step`/`reset` of every env
    on that model raise; make the env with `timestep=`/`integrator=` instead.

    ## Version History
    * v0: initial version: local and global gaits, energy-ledger rewards,
      lattice modes, instability termination, lattice sketch rendering.
    * v0, issue 17 (same id, API compatible): default energy weights 1e3 -> 1e2
      1/W, so the default reward is positive for the shipped gaits (it was
      negative: they pay more in energy than they earn in speed at 1e3);
      `obs_names`, `exclude_current_positions_from_observation`, the info keys
      `distance_travelled` and `energy_used`, `CrawlerGlobal-v0`, `xml_file`; "human"
      rendering without a display raises NoDisplayError.
    * v0, issues 18 and 19 (same id): default `timestep` 2 ms (was 1 ms) with `frame_skip=None`,
      round(20 ms / timestep), so dt stays 20 ms; the contact and solver constants
      (`contact_time_constant`, ...) are arguments; `integrator="RK4"`.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}

    def __init__(
        self,
        law: Any = "robot",
        gait: str = "local",
        compression: float = 0.06,
        robot: RobotParams | None = None,
        timestep: float = SceneParams.timestep,
        integrator: str = "Euler",
        frame_skip: int | None = None,
        forward_direction: int = 1,
        forward_reward_weight: float = 1e3,
        drive_energy_cost_weight: float = 1e2,
        pad_energy_cost_weight: float = 1e2,
        reset_noise_scale: float = 0.0,
        max_speed: float = 10.0,
        mode_thresholds: ModeThresholds | None = None,
        exclude_current_positions_from_observation: bool = False,
        xml_file: str | os.PathLike | None = None,
        render_mode: str | None = None,
        width: int = DEFAULT_SIZE,
        height: int = DEFAULT_SIZE,
        default_camera_config: dict[str, Any] | None = None,
        *,
        contact_time_constant: float | None = None,
        contact_damping_ratio: float | None = None,
        contact_impedance: float | None = None,
        friction_impedance_ratio: float | None = None,
        solver_iterations: int | None = None,
        solver_tolerance: float | None = None,
        noslip_iterations: int | None = None,
    ) -> None:
        given = locals()
        solver = {name: given[name] for name in SOLVER_ARGUMENTS if given[name] is not None}
        utils.EzPickle.__init__(
            self, law, gait, compression, robot, timestep, integrator, frame_skip, forward_direction,
            forward_reward_weight, drive_energy_cost_weight, pad_energy_cost_weight, reset_noise_scale,
            max_speed, mode_thresholds, exclude_current_positions_from_observation, xml_file, render_mode, width,
            height, default_camera_config, **solver,
        )  # fmt: skip
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        if render_mode == "human":
            require_display()  # a clear error before any window system is touched
        if not isinstance(exclude_current_positions_from_observation, bool):
            raise ValueError("exclude_current_positions_from_observation must be a bool, got "
                             f"{exclude_current_positions_from_observation!r}")
        self.obs_names = observation_names(exclude_current_positions_from_observation)
        self._obs_keep = (None if not exclude_current_positions_from_observation else
                          np.array([k for k, n in enumerate(OBSERVATION_NAMES) if n not in POSITION_NAMES]))
        robot = robot if robot is not None else RobotParams()
        robot = dataclasses.replace(robot, lattice=dataclasses.replace(robot.lattice, compression=compression))
        self.options = EnvOptions(
            scene=SceneParams(robot=robot, gait=gait, timestep=timestep, integrator=integrator, **solver),
            frame_skip=frame_skip if frame_skip is not None else default_frame_skip(timestep),  # timestep checked above
            forward_direction=forward_direction,
            reward=RewardWeights(forward_reward_weight, drive_energy_cost_weight, pad_energy_cost_weight),
            reset_noise_scale=reset_noise_scale,
            max_speed=max_speed,
            modes=mode_thresholds if mode_thresholds is not None else ModeThresholds(),
        )
        resolved = resolve_law(law)
        if mode_thresholds is None and is_fitted_law(law):
            modes = law_mode_thresholds(resolved, robot) if gait == "local" else global_mode_thresholds(resolved)
            self.options = dataclasses.replace(self.options, modes=modes)
        self.scene: CrawlerScene = shared_scene(self.options.scene, resolved, _read_xml(xml_file))
        self.model = self.scene.model
        self.data = self.scene.make_data()
        self.frame_skip = self.options.frame_skip
        modes = [m for m in self.metadata["render_modes"] if m != "human" or display_available()]
        self.metadata = {**self.metadata, "render_modes": modes, "render_fps": int(round(1.0 / self.dt))}
        self._callback = lattice_callback(self.scene.law.kernel, self.model)
        self._pointer = self._callback.pointer
        lease.acquire(self._callback)
        self._release = weakref.finalize(self, lease.release, self._callback)
        self._closed = False
        self._setup_indices()
        self._setup_spaces()
        self.render_mode = render_mode
        self._setup_renderer(width, height, default_camera_config)

    # -- construction ------------------------------------------------------------------
    def _setup_indices(self) -> None:
        """Resolve every name the step loop needs to indices, and cache the MjData views, once.

        The step loop works on Python floats (`tolist()` of a few arrays): on
        vectors this small one numpy call costs as much as dozens of float operations.
        """
        scene, model, data = self.scene, self.model, self.data
        gait = self.options.scene.gait
        lattice = self.options.scene.robot.lattice
        self._drive = "bellow" if gait == "local" else "compress"
        actuators = (self._drive, "pad_top", "pad_bottom")
        self._ctrl_index = np.array([scene.actuators[name] for name in actuators])
        by_compression = gait == "global" and self.options.scene.robot.compression_drive.control == "displacement"
        self._ctrl_scale = np.array([lattice.length if by_compression else 1.0, 1.0, 1.0])  # target eps -> servo ctrl (m)
        self._ctrl_offset = np.array([-lattice.compression * lattice.length if by_compression else 0.0, 0.0, 0.0])
        # views into mjData, valid for the life of self.data
        self._qpos, self._ctrl = data.qpos, data.ctrl
        self._userdata = data.userdata
        self._opt = model.opt  # a view of the model's options, valid for the model's life
        self._warnings = data.warning.number
        matrix, offset = observation_map(scene)
        self._obs_matrix = np.concatenate((matrix, offset[:, None]), axis=1)  # acts on [state, 1]
        self._state_parts = (data.qpos, data.qvel, data.act, data.actuator_force)
        self._sizes = (len(matrix), data.userdata.size)  # of the observation and ledger vectors _read makes
        self._i_top, self._i_bottom = scene.joints["glide_top"].qpos, scene.joints["glide_bottom"].qpos
        self._noise_qpos = np.array([scene.joints[j].qpos for j in ("glide_top", "glide_bottom", "delta")])
        positive = USERDATA["actuator_work_positive"]
        self._u_drive = positive + scene.actuators[self._drive]
        self._u_pad_top = positive + scene.actuators["pad_top"]
        self._u_pad_bottom = positive + scene.actuators["pad_bottom"]
        self._u_outside = USERDATA["outside_evaluations"]
        self._u_outside_now = USERDATA["outside_now"]
        self._u_nonfinite = USERDATA["nonfinite_evaluations"]
        self._u_book_only = USERDATA["book_only"]
        self._model_address, self._data_address = model._address, data._address
        self._dt = self.dt
        self._physics = _physics_options(self.model)  # what the scene, ledger and reward were built for
        weights, direction = self.options.reward, self.options.forward_direction
        self._w_forward = weights.forward * direction / self._dt
        self._w_drive, self._w_pads = weights.drive_energy / self._dt, weights.pad_energy / self._dt

    def _setup_spaces(self) -> None:
        scene, robot = self.options.scene, self.options.scene.robot
        if scene.gait == "local":
            drive = (-robot.bellow.close_force, robot.bellow.open_force)
        elif robot.compression_drive.control == "force":
            drive = (0.0, robot.compression_drive.max_force)
        else:
            drive = (robot.compression_drive.min_compression, robot.compression_drive.max_compression)
        self.action_space = spaces.Box(
            low=np.array([drive[0], 0.0, 0.0], dtype=np.float32),
            high=np.array([drive[1], 1.0, 1.0], dtype=np.float32),
            dtype=np.float32,
        )
        # clip to the float32 bounds the space samples in
        self._action_low = self.action_space.low.astype(np.float64)
        self._action_high = self.action_space.high.astype(np.float64)
        self.observation_space = spaces.Box(-np.inf, np.inf, (len(self.obs_names),), dtype=np.float64)

    def _setup_renderer(self, width: int, height: int, camera: dict[str, Any] | None) -> None:
        self._renderer = None
        self._render_size = (width, height)
        lattice = self.options.scene.robot.lattice
        z = self.model.body("bottom").pos[2]
        self._camera = camera if camera is not None else {
            "lookat": np.array([0.0, 0.5 * lattice.compressed_height, z]), "distance": 2.5 * lattice.length,
            "elevation": -90.0, "azimuth": 90.0,
        }  # fmt: skip
        if self.render_mode in OFFSCREEN_MODES:
            os.environ.setdefault("MUJOCO_GL", OFFSCREEN_GL)  # read when the first offscreen renderer is made

    # -- gymnasium API -----------------------------------------------------------------
    @property
    def dt(self) -> float:
        """Duration of one env step (s)."""
        return self.model.opt.timestep * self.frame_skip

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._check_usable(full=True)
        if options:  # no reset option is defined: a misspelt or foreign one must not pass silently
            raise ValueError(f"Crawler-v0 takes no reset options, got {sorted(options)}; pass settings to "
                             "gymnasium.make (docs/environment.md)")
        super().reset(seed=seed)
        self.scene.reset(self.data)
        scale = self.options.reset_noise_scale
        if scale > 0.0:
            self._qpos[self._noise_qpos] += self.np_random.uniform(-scale, scale, len(self._noise_qpos))
        mujoco.mj_forward(self.model, self.data)
        self._book()
        observation, obs, ud, finite, speed = self._read()
        self._last_observation, self._last_ledger = observation, ud
        self._drive_work, self._pad_work, self._outside = self._works(ud)
        self._x_start = 0.5 * (obs[0] + obs[1])
        self._work_start = self._drive_work + self._pad_work
        info = {
            "x_position": self._x_start,
            "distance_travelled": 0.0,
            "energy_used": 0.0,
            "ledger": LedgerSnapshot(ud, self.scene.actuator_names),
            "lattice_mode": self.options.modes.classify(obs[4], obs[6], obs[8]),
            "law_outside_domain": bool(ud[self._u_outside_now]),
            "instability": self._instability(finite, ud, speed),
        }
        if self.render_mode == "human":
            self.render()
        return self._public(observation), info

    def step(self, action):
        self._check_usable()
        clipped = self._apply(action)
        x_before = 0.5 * (self._qpos.item(self._i_top) + self._qpos.item(self._i_bottom))
        displaced = lease.claim(self._callback)
        try:
            mujoco.mj_step(self.model, self.data, self.frame_skip)
        finally:
            if displaced is not None:
                lease.restore(displaced)
        self._book()
        observation, obs, ud, finite, speed = self._read()
        instability = self._instability(finite, ud, speed)
        drive_work, pad_work, outside = self._works(ud)
        x_after = 0.5 * (obs[0] + obs[1])
        drive_energy, pad_energy = drive_work - self._drive_work, pad_work - self._pad_work
        law_outside = outside > self._outside
        self._drive_work, self._pad_work, self._outside = drive_work, pad_work, outside
        reward_forward = self._w_forward * (x_after - x_before)
        reward_drive = -self._w_drive * drive_energy
        reward_pads = -self._w_pads * pad_energy
        reward = reward_forward + reward_drive + reward_pads
        if not (finite and math.isfinite(reward)):  # never hand out non-finite numbers
            observation, ud = self._last_observation, self._last_ledger
            obs, x_after = observation.tolist(), x_before
            reward_forward = reward_drive = reward_pads = drive_energy = pad_energy = 0.0
            reward = reward_forward + reward_drive + reward_pads
        self._last_observation, self._last_ledger = observation, ud
        info = {
            "x_position": x_after,
            "x_velocity": (x_after - x_before) / self._dt,
            "reward_forward": reward_forward,
            "reward_drive_energy": reward_drive,
            "reward_pad_energy": reward_pads,
            "drive_energy": drive_energy,
            "pad_energy": pad_energy,
            "distance_travelled": self.options.forward_direction * (x_after - self._x_start),
            "energy_used": self._drive_work + self._pad_work - self._work_start,
            "ledger": LedgerSnapshot(ud, self.scene.actuator_names),
            "lattice_mode": self.options.modes.classify(obs[4], obs[6], obs[8]),
            "law_outside_domain": law_outside,
            "action_clipped": clipped,
            "instability": instability,
        }
        if self.render_mode == "human":
            self.render()
        # truncation is left to the TimeLimit wrapper of gymnasium.make
        return self._public(observation), reward, bool(instability), False, info

    def render(self):
        """The current frame: an image for "rgb_array"/"depth_array", a window update for "human"."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to the constructor")
            return None
        if self._renderer is None:
            if self.render_mode == "human":
                self._renderer = WindowRenderer(self.model, self.data, self._camera)
            else:
                self._renderer = OffscreenRenderer(self.model, self.data, *self._render_size, self._camera)
        return self._renderer.render(self.render_mode, self._lattice_capsules(), LATTICE_LINE_RADIUS, LATTICE_RGBA)

    def close(self) -> None:
        """Release the passive callback lease and the rendering contexts (idempotent); `step` and
        `reset` raise afterwards."""
        self._closed = True
        self._release()
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # -- helpers -----------------------------------------------------------------------
    def _check_usable(self, full: bool = False) -> None:
        """RuntimeError after `close()`, or when the model's physics options were changed behind the env
        (`step` checks the time step and integrator, `reset` (full) every option the env depends on)."""
        if self._closed:
            raise RuntimeError("this Crawler env is closed (its passive-callback lease is released); make a new one")
        opt = self._opt  # timestep and integrator on every step (two reads); the whole set when they differ
        if opt.timestep == self._physics["timestep"] and opt.integrator == self._physics["integrator"] and not full:
            return
        now = _physics_options(self.model)
        if now != self._physics:
            changed = ", ".join(f"{k} {self._physics[k]!r} -> {now[k]!r}" for k in now if now[k] != self._physics[k])
            raise RuntimeError(f"model.opt was changed outside the env ({changed}): the scene's contact settings, "
                               "the energy ledger and the reward were built for the old values (and every env "
                               "sharing this model sees the change); make the env with gymnasium.make(..., "
                               "timestep=..., integrator=...) instead")

    def _public(self, observation: np.ndarray) -> np.ndarray:
        """The observation as returned: the full vector, or without the absolute positions."""
        return observation if self._obs_keep is None else observation[self._obs_keep]

    def _apply(self, action) -> bool:
        """Validate `action`, clip it to the action space, write the actuator controls
        (see "Action Space"); True if it was clipped."""
        array = action if isinstance(action, np.ndarray) and action.shape == (3,) and action.dtype.kind == "f" else None
        if array is None:
            try:
                raw = np.asarray(action)
                if np.iscomplexobj(raw):  # casting would silently drop the imaginary part
                    raise TypeError("complex action")
                array = raw.astype(np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"action must be numeric, got {action!r}") from exc
            if array.shape != (3,):
                raise ValueError(f"action must have shape (3,), got {array.shape}")
        clipped = apply_action(array, self._ctrl, self._ctrl_index, self._action_low, self._action_high,
                               self._ctrl_scale, self._ctrl_offset)
        if clipped == NONFINITE_ACTION:
            raise ValueError(f"action must be finite, got {action!r}")
        return bool(clipped)

    def _book(self) -> None:
        """Run the compiled lattice callback's ledger update once at the current state (flagged
        book-only in the ledger: qfrc_passive untouched).

        It books the last physics substep into the energy ledger (which the
        next step's first callback, at the same time, then leaves alone), so
        the ledger in `data.userdata` is exact at the current state.
        """
        self._userdata[self._u_book_only] = 1.0
        self._pointer(self._model_address, self._data_address)

    def _read(self) -> tuple[np.ndarray, list[float], np.ndarray, bool, float]:
        """(observation, observation as floats, a copy of the ledger vector, all finite, largest joint
        speed in m/s): one compiled pass (`envs.stepping.read_state`) writing into new arrays, so what
        a step returned (the snapshot in `info["ledger"]` too) stays as it was when the env steps on.

        Finite means the observation and the ledger are finite (observation entries whose sum
        overflows to inf count as not finite: such values have exploded anyway); the joint speeds
        are checked against max_speed (`_instability`).
        """
        observation, ledger = np.empty(self._sizes[0]), np.empty(self._sizes[1])
        finite, speed = read_state(self._obs_matrix, *self._state_parts, self._userdata, observation, ledger)
        return observation, observation.tolist(), ledger, finite, speed

    def _works(self, ud: np.ndarray) -> tuple[float, float, float]:
        """(drive positive work, pad positive work, outside evaluations) of a ledger vector."""
        return ud.item(self._u_drive), ud.item(self._u_pad_top) + ud.item(self._u_pad_bottom), ud.item(self._u_outside)

    def _instability(self, finite: bool, ud: np.ndarray, speed: float) -> str:
        """Why the current state is unstable, or "" when it is not (speed: the largest joint speed, m/s)."""
        if any(self._warnings.tolist()):
            return f"MuJoCo warnings {self.scene.warnings(self.data)}"
        if not speed <= self.options.max_speed:
            return f"joint speed {speed:.3g} m/s above max_speed {self.options.max_speed} m/s"
        if ud.item(self._u_nonfinite) > 0.0:
            return f"force law {self.scene.law.name!r} returned non-finite values"
        if not finite:
            return "non-finite observation or energy ledger"
        return ""

    def _lattice_capsules(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsules (centre, mat, half length) drawing the lattice sketch on top of the fixtures."""
        lattice = self.options.scene.robot.lattice
        eps, gamma, delta_bar = self.scene.reduced(self.data)
        segments = lattice_segments(lattice, eps, gamma, delta_bar)
        bottom = self.data.body("bottom").xpos
        origin = np.array([bottom[0] - 0.5 * lattice.length, bottom[1] + 0.5 * self.options.scene.robot.fixture_width])
        top_face = bottom[2] + 0.5 * lattice.depth + LATTICE_LINE_RADIUS
        return capsule_frames(segments + origin, top_face)


def _read_xml(xml_file: str | os.PathLike | None) -> str | None:
    """The MJCF text of `xml_file` (None: None); ValueError naming the file if it cannot be read."""
    if xml_file is None:
        return None
    try:
        return open(xml_file, encoding="utf-8").read()
    except (OSError, UnicodeDecodeError, TypeError) as exc:
        raise ValueError(f"xml_file {xml_file!r}: cannot read it ({exc})") from exc
