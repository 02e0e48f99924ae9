"""Running an open-loop gait (crawler.gaits.definitions) on `Crawler-v0`, and its per-cycle metrics.

    result = run_gait(LocalGait(), n_cycles=5, env={"law": AnalyticTestLaw()})
    result.summary()["stride_m"]            # mean over the cycles after the warm-up

`run_gait` resets a CrawlerEnv (envs.crawler_v0), steps it through
`warmup_cycles + n_cycles` gait cycles and records, per env step, the time
series of `SERIES` (crawler.gaits.cycles) and the lattice mode (by default kept
for the first and the last cycle only, `keep_trajectory`: a long run holds
constant memory), and per cycle (boundaries every `steps_per_cycle` env steps,
where the commands are the gait's rest action), computed as each cycle ends:

* stride (m): displacement of the fixtures' midpoint x_c = (x_top + x_bottom)/2
  over the cycle, signed along the gait's direction of travel (> 0: it advanced);
* speed = stride / period (m/s);
* actuation energy by actuator (`ACTION_NAMES`: drive = central bellow or
  compression servo, pad_top, pad_bottom), positive work (what a pump supplies)
  and net work (J), as differences of the env's energy ledger (info["ledger"]) at
  the cycle boundaries;
* cost of transport = positive actuation work of all actuators /
  (m_total g stride) with m_total = `robot_mass` (dimensionless);
* whether every intended mode switch happened: the lattice mode
  (info["lattice_mode"]) at the end of each stroke's drive phases is the
  stroke's `mode_after` (local: sheared then symmetric; global: sheared then unbuckled);
* slip of the held fixture (m) per stroke: the largest |x - x(stroke start)| of
  the fixture whose pad holds it, from the release of the other pad to its press;
* whether the force law was evaluated outside its validity domain.

An instability (info["instability"]) ends the run: the result keeps the cycles
completed before it and names the reason.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from crawler.gaits.accounting import RULES
from crawler.gaits.cycles import TRAJECTORIES, CycleMetrics, CycleRows, KeptRows
from crawler.gaits.definitions import ACTION_NAMES, DEFAULTS_MADE_FOR, Gait, GlobalGait, LocalGait, gait_from_dict
from crawler.gaits.for_law import global_gait_for, local_gait_for
from crawler.robot.params import GAITS, STANDARD_GRAVITY, RobotParams
from crawler.robot.scene import base_law
from envs.crawler_v0 import CrawlerEnv
from envs.laws import resolve_law
from envs.options import is_fitted_law


def robot_mass(robot: RobotParams, gait: str) -> float:
    """m_total of the cost of transport (kg) of the `gait` ("local" or "global") robot: everything that crawls.

    Counted: the two fixtures, their carriages and pads, and the lattice,
    2 (fixture_mass + carriage_mass + pad.mass) + lattice.mass; for the global
    gait also the compression servo's slide (compression_drive.rail_mass), which
    rides the top carriage with the top fixture. Not counted: the delta
    coordinate's modal mass (a share of the lattice mass, already counted).
    """
    if gait not in GAITS:
        raise ValueError(f"gait must be one of {GAITS}, got {gait!r}")
    servo = robot.compression_drive.rail_mass if gait == "global" else 0.0
    return 2.0 * (robot.fixture_mass + robot.carriage_mass + robot.pad.mass) + robot.lattice.mass + servo


def _mean_std(values: np.ndarray) -> tuple[float, float]:
    """(mean, population std) of a 1-d array; (nan, nan) when it is empty (no measured cycle)."""
    if values.size == 0:
        return math.nan, math.nan
    return float(np.mean(values)), float(np.std(values))


@dataclass(frozen=True, eq=False)
class GaitResult:
    """A gait run: time series and per-cycle metrics (SI units; see the module docstring).

    Per-cycle arrays have one entry per completed cycle, warm-up cycles first.

    Attributes:
        gait: the gait that ran.
        dt: env step (s).
        steps_per_cycle: env steps per cycle.
        warmup_cycles: leading cycles left out of `summary`.
        robot_mass: m_total of the cost of transport (kg), `robot_mass`.
        series: crawler.gaits.cycles.SERIES and DRIVE_SERIES name -> array of the kept rows, "mode": the lattice mode
            (str) at each; row k of the run is the state after k env steps (row 0: at reset), and
            `t` (= dt k) says which rows were kept: with run_gait's keep_trajectory="all" every
            row, with "ends" (default) those of the first and the last cycle (rows 0..N and
            (n - 1) N..n N of n cycles of N steps), "none": empty.
        stride: (n,) m, along the direction of travel.
        energy_positive, energy_net: (n, 3) J, columns `ACTION_NAMES`.
        switched: (n,) whether both intended mode switches happened.
        slip: (n, 2) m, slip of the held fixture in stroke 1 and stroke 2.
        law_outside_domain: (n,) the law was evaluated outside its domain in the cycle.
        steps_outside_domain: (n,) env steps of the cycle in which it was.
        drive_energy: (n, 3) J, the drive's work per cycle by the accounting `RULES`.
        failures: per failed switch after the warm-up, why (the first one is summary()["failure_reason"]);
            at most crawler.gaits.cycles.MAX_FAILURES (20), then one line counting the rest.
        instability: "" or why the run stopped early.
        wall_time: wall-clock time of the stepping (s).
    """

    gait: Gait
    dt: float
    steps_per_cycle: int
    warmup_cycles: int
    robot_mass: float
    series: dict[str, np.ndarray]
    stride: np.ndarray
    energy_positive: np.ndarray
    energy_net: np.ndarray
    switched: np.ndarray
    slip: np.ndarray
    law_outside_domain: np.ndarray
    steps_outside_domain: np.ndarray
    drive_energy: np.ndarray
    failures: tuple[str, ...]
    instability: str
    wall_time: float

    @property
    def period(self) -> float:
        """Simulated duration of one cycle (s)."""
        return self.steps_per_cycle * self.dt

    @property
    def n_cycles(self) -> int:
        """Completed cycles, warm-up included."""
        return len(self.stride)

    @property
    def speed(self) -> np.ndarray:
        """(n,) mean speed of each cycle along the direction of travel (m/s)."""
        return self.stride / self.period

    @property
    def cost_of_transport(self) -> np.ndarray:
        """(n,) positive actuation work / (m_total g stride) per cycle; inf where stride <= 0."""
        work = self.energy_positive.sum(axis=1)
        advanced = self.stride > 0.0
        return np.where(advanced, work / (self.robot_mass * STANDARD_GRAVITY * np.where(advanced, self.stride, 1.0)), math.inf)

    @property
    def failure_reason(self) -> str:
        """"" when the run crawled (every measured cycle switched and advanced), else the first reason."""
        k = self.warmup_cycles
        if self.instability:
            return f"the run stopped: {self.instability}"
        if self.failures:
            return self.failures[0]
        if len(self.stride) <= k:
            return "no measured cycle completed"
        mean = float(np.mean(self.stride[k:]))
        return "" if mean > 0.0 else f"the robot did not advance: mean stride {1e3 * mean:.4g} mm along direction {self.gait.direction}"

    @property
    def wall_ms_per_cycle(self) -> float:
        """Wall-clock time per simulated cycle (ms); nan if no cycle completed."""
        return 1e3 * self.wall_time / self.n_cycles if self.n_cycles else math.nan

    def summary(self) -> dict[str, float | int | bool]:
        """Flat dict over the cycles after the warm-up: means and population spreads (`_std`).

        Keys: cycles_measured (completed cycles after the warm-up; not "n_cycles", the sweep
        point key), period_s, stride_m(_std), speed_m_s(_std),
        energy_positive_J(_std) and energy_net_J (all actuators), energy_positive_J_<a>
        and energy_net_J_<a> for a in ACTION_NAMES, cost_of_transport (mean positive
        work / (m_total g mean stride); inf if the mean stride <= 0), switches_ok (every
        measured cycle switched), switch_fraction, slip_max_m, slip_mean_m,
        law_outside_domain (in any cycle, warm-up included), steps_outside_domain (env steps,
        warm-up included), drive_energy_<rule>_J for rule in RULES (the drive's work per
        cycle, crawler.gaits.accounting), unstable, failure_reason ("" or why the gait did
        not crawl: the instability, the first failed switch or a stride <= 0), robot_mass_kg,
        wall_ms_per_cycle. Means are nan when no measured cycle completed
        (cycles_measured == 0, which `unstable` explains).
        """
        k = self.warmup_cycles
        stride, speed = self.stride[k:], self.speed[k:]
        positive, net = self.energy_positive[k:], self.energy_net[k:]
        out: dict[str, float | int | bool] = {"cycles_measured": len(stride), "period_s": self.period}
        out["stride_m"], out["stride_m_std"] = _mean_std(stride)
        out["speed_m_s"], out["speed_m_s_std"] = _mean_std(speed)
        out["energy_positive_J"], out["energy_positive_J_std"] = _mean_std(positive.sum(axis=1))
        out["energy_net_J"] = _mean_std(net.sum(axis=1))[0]
        for j, name in enumerate(ACTION_NAMES):
            out[f"energy_positive_J_{name}"] = _mean_std(positive[:, j])[0]
            out[f"energy_net_J_{name}"] = _mean_std(net[:, j])[0]
        mean_stride = out["stride_m"]
        weight = self.robot_mass * STANDARD_GRAVITY
        out["cost_of_transport"] = out["energy_positive_J"] / (weight * mean_stride) if mean_stride > 0.0 else (
            math.inf if len(stride) else math.nan
        )
        out["switches_ok"] = bool(len(stride)) and bool(np.all(self.switched[k:]))
        out["switch_fraction"] = _mean_std(self.switched[k:].astype(float))[0]
        slip = self.slip[k:]
        out["slip_max_m"] = float(slip.max()) if slip.size else math.nan
        out["slip_mean_m"] = _mean_std(slip.ravel())[0]
        out["law_outside_domain"] = bool(np.any(self.law_outside_domain))
        out["steps_outside_domain"] = int(np.sum(self.steps_outside_domain))
        for j, rule in enumerate(RULES):
            out[f"drive_energy_{rule}_J"] = _mean_std(self.drive_energy[k:, j])[0]
        out["unstable"] = bool(self.instability)
        out["failure_reason"] = self.failure_reason
        out["robot_mass_kg"] = self.robot_mass
        out["wall_ms_per_cycle"] = self.wall_ms_per_cycle
        return out

    def to_dict(self, series: bool = False) -> dict[str, Any]:
        """JSON-ready record: gait, summary, per-cycle arrays, and the time series if `series`."""
        record: dict[str, Any] = {
            "gait": self.gait.to_dict(),
            "dt": self.dt,
            "steps_per_cycle": self.steps_per_cycle,
            "warmup_cycles": self.warmup_cycles,
            "robot_mass": self.robot_mass,
            "instability": self.instability,
            "wall_time": self.wall_time,
            "summary": self.summary(),
            "actuators": list(ACTION_NAMES),
            "cycles": {
                name: getattr(self, name).tolist()
                for name in ("stride", "energy_positive", "energy_net", "switched", "slip", "law_outside_domain",
                             "steps_outside_domain", "drive_energy")
            },
            "failures": list(self.failures),
        }
        if series:
            record["series"] = {name: values.tolist() for name, values in self.series.items()}
        return record

    def to_json(self, series: bool = False) -> str:
        """`to_dict` as JSON (inf and nan written as Infinity and NaN)."""
        return json.dumps(self.to_dict(series), indent=1)

    @classmethod
    def from_dict(cls, record: dict[str, Any]) -> GaitResult:
        """The result of a `to_dict` record (an empty series when it was written without one)."""
        cycles = record["cycles"]
        series = {name: np.asarray(v) for name, v in record.get("series", {}).items()}
        return cls(
            gait=gait_from_dict(record["gait"]),
            dt=record["dt"],
            steps_per_cycle=record["steps_per_cycle"],
            warmup_cycles=record["warmup_cycles"],
            robot_mass=record["robot_mass"],
            series=series,
            stride=np.asarray(cycles["stride"], dtype=float),
            energy_positive=np.asarray(cycles["energy_positive"], dtype=float).reshape(-1, len(ACTION_NAMES)),
            energy_net=np.asarray(cycles["energy_net"], dtype=float).reshape(-1, len(ACTION_NAMES)),
            switched=np.asarray(cycles["switched"], dtype=bool),
            slip=np.asarray(cycles["slip"], dtype=float).reshape(-1, 2),
            law_outside_domain=np.asarray(cycles["law_outside_domain"], dtype=bool),
            steps_outside_domain=np.asarray(cycles["steps_outside_domain"], dtype=int),
            drive_energy=np.asarray(cycles["drive_energy"], dtype=float).reshape(-1, len(RULES)),
            failures=tuple(record["failures"]),
            instability=record["instability"],
            wall_time=record["wall_time"],
        )


def gait_env(gait: Gait, env: CrawlerEnv | dict | None) -> tuple[CrawlerEnv, bool]:
    """(the env `run_gait(gait, env=env)` runs on, whether it was made here and must be closed).

    A CrawlerEnv is used as it is; keyword arguments (None: {}) make one with the gait's `gait`,
    `forward_direction`, bellow control (local) and `compression=compression_low` (global) unless given.
    """
    if isinstance(env, CrawlerEnv):
        return env, False
    kwargs = dict(env or {})
    if kwargs.setdefault("gait", gait.env_gait) != gait.env_gait:
        raise ValueError(f"a {gait.kind} gait runs on gait={gait.env_gait!r} envs, env kwargs say gait={kwargs['gait']!r}")
    robot = kwargs.get("robot", RobotParams())
    if isinstance(gait, GlobalGait):  # the compression servo in the gait's control mode
        kwargs.setdefault("compression", gait.compression_low)
        kwargs["robot"] = dataclasses.replace(robot, compression_drive=dataclasses.replace(
            robot.compression_drive, control=gait.servo_control))
    else:  # the bellow in the gait's control mode
        kwargs["robot"] = dataclasses.replace(robot, bellow=dataclasses.replace(robot.bellow, control=gait.bellow_control))
    kwargs.setdefault("forward_direction", gait.direction)
    _check_law(gait, kwargs.get("law", "robot"))
    return CrawlerEnv(**kwargs), True


def _check_law(gait: Gait, law: Any) -> None:
    """ValueError for the class-default law-derived fields of a gait not made for a law on a fitted law."""
    made_for, fields = DEFAULTS_MADE_FOR[gait.kind]
    default = type(gait)()
    if not gait.made_for and is_fitted_law(law) and all(getattr(gait, f) == getattr(default, f) for f in fields):
        raise ValueError(f"{type(gait).__name__}'s default {', '.join(fields)} were made for {made_for}, not for the "
                         f"fitted force law {resolve_law(law).name!r}: use crawler.gaits.run.{gait.kind}_gait_for(law) (or set them)")


def _check_env(gait: Gait, env: CrawlerEnv, table: np.ndarray) -> None:
    """ValueError unless `env` runs `gait` as scheduled: its gait kind, its law, the bellow's control mode,
    the start compression, action bounds."""
    if env.options.scene.gait != gait.env_gait:
        raise ValueError(f"a {gait.kind} gait needs an env with gait={gait.env_gait!r}, got {env.options.scene.gait!r}")
    name = base_law(env.scene.law).name
    if gait.made_for and gait.made_for != name:
        raise ValueError(f"this {type(gait).__name__} was made for force law {gait.made_for!r}, the env runs {name!r}: "
                         f"derive one for it with crawler.gaits.run.{gait.kind}_gait_for(law)")
    control = env.options.scene.robot.bellow.control
    if isinstance(gait, LocalGait) and control != gait.bellow_control:
        raise ValueError(f"the gait's bellow_control is {gait.bellow_control!r}, the env's bellow is {control!r} "
                         "(RobotParams.bellow.control)")
    servo = env.options.scene.robot.compression_drive.control
    if isinstance(gait, GlobalGait) and servo != gait.servo_control:
        raise ValueError(f"the gait's servo_control is {gait.servo_control!r}, the env's compression servo is {servo!r} "
                         "(RobotParams.compression_drive.control)")
    if isinstance(gait, GlobalGait):
        eps = env.options.scene.robot.lattice.compression
        if not math.isclose(eps, gait.compression_low, rel_tol=1e-9):
            raise ValueError(f"the global gait starts at compression_low={gait.compression_low}; the env starts at compression={eps}")
    commands = table.astype(np.float32)
    low, high = env.action_space.low, env.action_space.high
    for j, name in enumerate(ACTION_NAMES):
        lo, hi = float(commands[:, j].min()), float(commands[:, j].max())
        if lo < low[j] or hi > high[j]:
            raise ValueError(
                f"the gait commands {name} in [{lo:.6g}, {hi:.6g}], outside the env's action range [{low[j]:.6g}, {high[j]:.6g}]"
            )


def run_gait(
    gait: Gait,
    *,
    n_cycles: int,
    env: CrawlerEnv | dict | None = None,
    warmup_cycles: int = 1,
    seed: int | None = 0,
    keep_trajectory: str = "ends",
    on_step: Callable[[CrawlerEnv], None] | None = None,
) -> GaitResult:
    """Run `warmup_cycles + n_cycles` cycles of `gait` on a CrawlerEnv from reset.

    Args:
        gait: a LocalGait or GlobalGait.
        n_cycles: measured cycles (>= 1).
        env: a CrawlerEnv of the gait's kind (reset and stepped, not closed), or
            CrawlerEnv keyword arguments (None: {}); the force law goes in as
            `law` (default "robot", the shipped law). Made envs get the gait's
            `gait`, `forward_direction` and, for a global gait, `compression=compression_low`
            unless given, and are closed afterwards.
        warmup_cycles: leading cycles (>= 0) recorded but left out of `summary`.
        seed: passed to `env.reset`.
        keep_trajectory: which env steps `GaitResult.series` keeps (the per-cycle metrics always
            cover every cycle: they are computed as each cycle ends, from that cycle's rows):
            "ends" (default): the first and the last completed cycle (and the steps of a cycle an
            instability cut short), so the memory a run holds does not grow with `n_cycles`
            (a cycle of the default local gait is ~ 1100 rows, ~ 80 kB; per cycle only the
            fixed-size metrics stay, ~ 130 bytes); all rows when the run has at most two cycles;
            "all": every step (memory grows with the cycles: for plots of a whole short run);
            "none": no series (an empty dict).
        on_step: called with the env after every env step (e.g. to record its mjData); it must not change the
            env's state.

    Raises:
        ValueError: bad cycle counts, an unknown keep_trajectory, an env of the other gait kind, a global gait whose
            compression_low is not the env's compression, commands outside the env's
            action space (the env would clip them), or a phase shorter than the env step.
    """
    for name, value, least in (("n_cycles", n_cycles, 1), ("warmup_cycles", warmup_cycles, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}")
    if keep_trajectory not in TRAJECTORIES:
        raise ValueError(f"keep_trajectory must be one of {TRAJECTORIES}, got {keep_trajectory!r}")
    env, owned = gait_env(gait, env)
    try:
        table = gait.cycle_actions(env.dt)
        _check_env(gait, env, table)
        return _run(gait, env, table, n_cycles + warmup_cycles, warmup_cycles, seed, keep_trajectory, on_step)
    finally:
        if owned:
            env.close()


def _run(gait: Gait, env: CrawlerEnv, table: np.ndarray, total: int, warmup: int, seed: int | None,
         keep: str, on_step: Callable[[CrawlerEnv], None] | None) -> GaitResult:
    obs, info = env.reset(seed=seed)
    ledger = info["ledger"]
    names = ledger.actuator_names
    drive = [n for n in names if not n.startswith("pad_")]
    columns = [names.index(n) for n in (*drive, "pad_top", "pad_bottom")]
    if len(columns) != len(ACTION_NAMES):
        raise RuntimeError(f"expected one drive actuator and two pads, the scene has {names}")
    d, n, dt = columns[0], len(table), env.dt
    rows, kept = CycleRows(n), KeptRows(keep)
    rows.add(obs, str(info["lattice_mode"]), (ledger.actuator_work_positive[d], ledger.actuator_work_net[d]))
    metrics = CycleMetrics(gait, dt, warmup, ledger.actuator_work_positive[columns], ledger.actuator_work_net[columns])
    done, instability = 0, ""
    start = time.perf_counter()
    for c in range(total):
        outside = 0
        for action in table:
            obs, _, terminated, _, info = env.step(action)
            if on_step is not None:
                on_step(env)
            ledger = info["ledger"]
            rows.add(obs, str(info["lattice_mode"]), (ledger.actuator_work_positive[d], ledger.actuator_work_net[d]))
            outside += bool(info["law_outside_domain"])
            if terminated:
                instability = info["instability"]
                break
        if instability:
            break
        cycle = rows.series(c * n, dt, copy=keep != "none")  # copies only for `kept` to keep
        metrics.add(c, cycle, ledger.actuator_work_positive[columns], ledger.actuator_work_net[columns], outside)
        kept.offer(c, c * n, cycle)
        rows.restart()
        done = c + 1
    wall_time = time.perf_counter() - start
    tail = (done * n, rows.series(done * n, dt, copy=False)) if instability and keep != "none" else None
    records = metrics.arrays()
    return GaitResult(
        gait=gait,
        dt=dt,
        steps_per_cycle=n,
        warmup_cycles=warmup,
        robot_mass=robot_mass(env.options.scene.robot, env.options.scene.gait),
        series=kept.series(tail),
        **records,
        law_outside_domain=records["steps_outside_domain"] > 0,
        failures=metrics.failure_list(),
        instability=instability,
        wall_time=wall_time,
    )


# -- sweeps ------------------------------------------------------------------------------
POINT_KEYS = {
    "gait": '"local" (default) or "global"',
    "compression": "local: the env's compression eps (default LatticeParams'); global: compression_high (default global_gait_for's)",
    "compression_low": "global only: compression_low, where the env starts (default global_gait_for's)",
    "bellow_push_N": "local only: push_force (N, default local_gait_for's)",
    "bellow_pull_N": "local only: pull_force (N, default local_gait_for's)",
    "shear_sign": "local only: sign of gamma in the law's sheared state, +1 or -1 (default local_gait_for's)",
    "period_s": "cycle period (s); all phase durations scaled (default: local_gait_for's or global_gait_for's)",
    "pad_friction": "pad-worktop friction coefficient, PadParams.friction (default PadParams')",
    "direction": "+1 or -1 (default +1)",
    "law": 'force law: shipped name or path, or an object CrawlerEnv takes (default "robot")',
    "n_cycles": "measured cycles (default 3)",
    "warmup_cycles": "warm-up cycles (default 1)",
    "timestep": "physics time step (s, default CrawlerEnv's)",
}
_LOCAL_ONLY, _GLOBAL_ONLY = ("bellow_push_N", "bellow_pull_N", "shear_sign"), ("compression_low",)
_LOCAL_GIVEN = {"bellow_push_N": "push_force", "bellow_pull_N": "pull_force", "shear_sign": "shear_sign"}


def evaluate_point(point: dict[str, Any]) -> dict[str, float | int | bool]:
    """`run_gait(...).summary()` of one sweep point (module level, picklable for worker pools).

    `point` keys, all optional (POINT_KEYS): gait, compression, compression_low,
    bellow_push_N, bellow_pull_N, shear_sign, period_s, pad_friction, direction, law,
    n_cycles, warmup_cycles, timestep.

    Local gait: `local_gait_for(law, lattice at the point's compression)` with the given bellow
    forces and shear sign (a fitted law's switching cycle there is computed only for the ones
    not given). Global gait: `global_gait_for(law)` with the given compressions.

    Raises:
        ValueError: unknown keys (the message lists the allowed ones), keys of the
            other gait, invalid values (from the gait and parameter classes), or a fitted
            law with no switching cycle at the compression when a local gait field is not given, or
            (global) a fitted law that does not switch between the compressions.
    """
    unknown = sorted(set(point) - set(POINT_KEYS))
    if unknown:
        raise ValueError(f"unknown sweep point keys {unknown}; allowed: {sorted(POINT_KEYS)}")
    kind = point.get("gait", "local")
    if kind not in ("local", "global"):
        raise ValueError(f'sweep point gait must be "local" or "global", got {kind!r}')
    wrong = sorted(set(point) & set(_GLOBAL_ONLY if kind == "local" else _LOCAL_ONLY))
    if wrong:
        raise ValueError(f"sweep point keys {wrong} do not apply to the {kind} gait")
    robot = RobotParams()
    if "pad_friction" in point:
        robot = dataclasses.replace(robot, pad=dataclasses.replace(robot.pad, friction=point["pad_friction"]))
    env: dict[str, Any] = {"law": point.get("law", "robot"), "robot": robot}
    if "timestep" in point:
        env["timestep"] = point["timestep"]
    direction = point.get("direction", 1)
    if kind == "local":
        env["compression"] = point.get("compression", robot.lattice.compression)
        lattice = dataclasses.replace(robot.lattice, compression=env["compression"])
        given = {field: point[key] for key, field in _LOCAL_GIVEN.items() if key in point}
        gait: Gait = local_gait_for(env["law"], lattice, direction=direction, **given)
    else:
        given = {field: point[key] for key, field in (("compression_low", "compression_low"),
                                                      ("compression", "compression_high")) if key in point}
        gait = global_gait_for(env["law"], direction=direction, **given)
    if "period_s" in point:
        gait = gait.with_period(point["period_s"])
    return run_gait(gait, n_cycles=point.get("n_cycles", 3), env=env, warmup_cycles=point.get("warmup_cycles", 1),
                    keep_trajectory="none").summary()


def warm_start() -> None:
    """Build and step once the env a sweep point of the shipped law runs on, so its lattice kernels,
    callback and step are compiled (or loaded from numba's on-disk cache) before the first point: a
    sweep worker's warm start (crawler.experiments.cluster)."""
    env = CrawlerEnv(law="robot")
    try:
        env.reset(seed=0)
        env.step(env.action_space.low)
    finally:
        env.close()
