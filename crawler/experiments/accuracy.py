"""Run time against error of the physics time step and integrator on the shipped gaits (a benchmark).

A case is a gait on its force law: by default (`shipped_cases`) the robot law's local gait,
crawler.gaits.for_law.local_gait_for("robot"), and the baseline law's global gait,
global_gait_for("baseline"). For each case and each (time step h, integrator) one whole gait
cycle (after `warmup_cycles` more) runs through crawler.gaits.run.run_gait on a CrawlerEnv with
that timestep and integrator and frame_skip = env_step / h, so every run gets the same command
per env step, and is compared with a converged small-step reference:

* stride: GaitResult.stride of the cycle (m, along the gait's direction);
* energy: positive actuation work of the cycle, all actuators, from the in-step energy ledger
  (J), and its drive part (central bellow or compression servo). The ledger books Euler,
  implicitfast and RK4 steps (crawler.robot.ledger);
* speed: simulated seconds per wall second of the physics alone: the measured cycle's controls,
  recorded from the env as it ran, replayed by `mj_step` in chunks of frame_skip with the lattice callback installed
  (no env overhead), best of `repeats` rounds in which every run of the case is replayed in turn
  (so a change of the machine's load does not bias their ratios); and its ratio to the
  (speed_baseline) row of the same case.

Contact time constant. MuJoCo's soft contact needs a solref time constant c >= 2 h (it clamps it
otherwise), so a run at h uses c(h) = max(contact_time_constant, 2 h). A change of c changes the
physics (a softer pad contact), not only its discretization: every run is compared with the
reference of the SAME c(h) and every other constant (Euler at reference_timestep; converged is
checked by rerunning it at half that step and reporting the change), so its error is the time
step's alone, and the table reports apart how much each c(h) != contact_time_constant moves the
converged stride and energy ("contact model change"). Time steps the scene rejects (its stability
limits, crawler.robot.params.SceneParams) are rejected rows, as are runs that end unstable.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import mujoco

from crawler.gaits.definitions import Gait
from crawler.gaits.for_law import global_gait_for, local_gait_for
from crawler.gaits.run import gait_env, run_gait
from crawler.robot.params import INTEGRATORS, SceneParams
from envs.laws import resolve_law

TOLERANCE = 5e-3  # stride and energy error (relative) the default time step must meet on every case
STAGES = {"RK4": 4}  # force evaluations per step (others: 1)


def _positive(value) -> bool:
    """Whether `value` is a positive finite real number (not a bool)."""
    return not isinstance(value, bool) and isinstance(value, float | int) and math.isfinite(value) and value > 0.0


@dataclass(frozen=True)
class GaitCase:
    """A gait on its force law, as run_gait runs it.

    Attributes:
        name: the case's label ("local", "global").
        gait: the gait (crawler.gaits.definitions).
        env: CrawlerEnv keyword arguments besides timestep, integrator, frame_skip and the contact
            time constant, which the study sets (e.g. {"law": "robot"}).
    """

    name: str
    gait: Gait
    env: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        fixed = sorted({"timestep", "integrator", "frame_skip", "contact_time_constant"} & set(self.env))
        if fixed:
            raise ValueError(f"GaitCase.env must not set {fixed}: the accuracy study sets them per run")


def shipped_cases(local_law: Any = "robot", global_law: Any = "baseline") -> tuple[GaitCase, ...]:
    """The shipped gaits: local_gait_for(local_law) and global_gait_for(global_law), each on its law."""
    return (GaitCase("local", local_gait_for(local_law), {"law": local_law}),
            GaitCase("global", global_gait_for(global_law), {"law": global_law}))


@dataclass(frozen=True)
class AccuracyOptions:
    """What the table measures.

    Attributes:
        timesteps: physics time steps to compare (s); each must divide env_step.
        integrators: MuJoCo integrators to compare (crawler.robot.params.INTEGRATORS).
        reference_timestep: time step of the Euler reference runs (s); also run at half of it.
        env_step: the env step dt = frame_skip h of every run (s); the gait's commands change per env step.
        warmup_cycles: gait cycles run before the measured one (>= 0).
        contact_time_constant: the pad contact's time constant c (s) where 2 h allows it; runs at
            h > c/2 use 2 h (and a reference of that c).
        repeats: timed replays of each run's physics (best kept).
        speed_baseline: (time step, integrator) whose speed the others' are divided by, when compared.
    """

    timesteps: tuple[float, ...] = (5e-4, 1e-3, 1.25e-3, 2e-3, 2.5e-3)
    integrators: tuple[str, ...] = ("Euler", "implicitfast", "RK4")
    reference_timestep: float = 6.25e-5
    env_step: float = 0.02
    warmup_cycles: int = 0
    contact_time_constant: float = SceneParams().contact_time_constant
    repeats: int = 3
    speed_baseline: tuple[float, str] = (1e-3, "Euler")

    def __post_init__(self) -> None:
        for name in ("reference_timestep", "env_step", "contact_time_constant"):
            if not _positive(getattr(self, name)):
                raise ValueError(f"AccuracyOptions.{name} must be a positive finite number, got {getattr(self, name)!r}")
        for name, least in (("warmup_cycles", 0), ("repeats", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < least:
                raise ValueError(f"AccuracyOptions.{name} must be an integer >= {least}, got {value!r}")
        if not self.timesteps or not self.integrators:
            raise ValueError("AccuracyOptions needs at least one time step and one integrator")
        for name in self.integrators:
            if name not in INTEGRATORS:
                raise ValueError(f"AccuracyOptions.integrators: {name!r} is not one of {INTEGRATORS}")
        for h in (*self.timesteps, self.reference_timestep, 0.5 * self.reference_timestep):
            if not _positive(h):
                raise ValueError(f"AccuracyOptions: time steps must be positive finite numbers, got {h!r}")
            if abs(self.env_step / h - round(self.env_step / h)) > 1e-9 * self.env_step / h:
                raise ValueError(f"AccuracyOptions: time step {h} s does not divide env_step {self.env_step} s")
        if self.reference_timestep >= min(self.timesteps):
            raise ValueError(
                f"AccuracyOptions.reference_timestep ({self.reference_timestep} s) must be below every compared time step"
            )

    def contact_for(self, timestep: float) -> float:
        """The contact time constant c(h) = max(contact_time_constant, 2 h) of a run at `timestep` (s)."""
        return max(self.contact_time_constant, 2.0 * timestep)


@dataclass(frozen=True)
class CycleRun:
    """One gait cycle at one (time step, integrator, contact time constant).

    Attributes:
        timestep: h (s); integrator: MuJoCo integrator name; contact_time_constant: c (s).
        stride: the cycle's stride (m); NaN if rejected or unstable.
        energy: positive actuation work over the cycle (J); drive_energy: the drive's part (J).
        sim_per_wall: simulated seconds per wall second of the physics (NaN: not timed).
        note: why the run is rejected or unstable ("" otherwise).
    """

    timestep: float
    integrator: str
    contact_time_constant: float
    stride: float
    energy: float
    drive_energy: float
    sim_per_wall: float
    note: str = ""


@dataclass(frozen=True)
class AccuracyRow:
    """A run against the reference of its contact time constant: relative errors (signed) and speed ratio."""

    run: CycleRun
    stride_error: float
    energy_error: float
    drive_energy_error: float
    speed_ratio: float  # sim_per_wall / that of the speed_baseline row (NaN without one)

    def within(self, tolerance: float = TOLERANCE) -> bool:
        """Whether both the stride and the energy error are within `tolerance` (relative)."""
        return abs(self.stride_error) <= tolerance and abs(self.energy_error) <= tolerance


@dataclass(frozen=True)
class Reference:
    """The converged reference of one contact time constant and its half-step check."""

    run: CycleRun
    check: CycleRun

    @property
    def change(self) -> tuple[float, float, float]:
        """Relative change (stride, energy, drive energy) when the reference's step is halved."""
        return _errors(self.check, self.run)


@dataclass(frozen=True)
class CaseResult:
    """One case's table: its references by contact time constant, and its rows."""

    name: str
    law: str
    period: float  # (s)
    references: tuple[Reference, ...]
    rows: tuple[AccuracyRow, ...]

    def reference(self, contact_time_constant: float) -> Reference:
        """The reference of contact time constant `contact_time_constant` (s)."""
        return next(r for r in self.references if r.run.contact_time_constant == contact_time_constant)

    @property
    def contact_change(self) -> tuple[tuple[float, float, float, float], ...]:
        """Per reference of a c other than the first reference's: (c, stride, energy, drive energy changes, relative
        to the first), the physics change of the softer contact."""
        base = self.references[0].run
        return tuple((r.run.contact_time_constant, *_errors(r.run, base)) for r in self.references[1:])


@dataclass(frozen=True)
class AccuracyResult:
    """Every case's table."""

    cases: tuple[CaseResult, ...]
    env_step: float  # (s)

    def as_dict(self) -> dict:
        """Plain data for JSON: NaN (rejected runs, missing speeds) becomes None."""

        def clean(value):
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            if isinstance(value, list | tuple):
                return [clean(v) for v in value]
            return None if isinstance(value, float) and math.isnan(value) else value

        return clean(asdict(self))

    def fastest_within(self, tolerance: float = TOLERANCE) -> tuple[float, str] | None:
        """The cheapest (time step, integrator) within `tolerance` on every case (None if none is).

        Cheapest: fewest force evaluations per simulated second, stages / h (RK4 evaluates four times per
        step, Euler and implicitfast once); of equal ones the smaller largest error wins. The measured
        speeds (sim_per_wall) follow this order up to their scatter, which on a shared machine exceeds
        the cost difference of Euler and implicitfast at one step.
        """
        errors: dict[tuple[float, str], list[float]] = {}
        for case in self.cases:
            for row in case.rows:
                if row.within(tolerance):
                    errors.setdefault((row.run.timestep, row.run.integrator), []).append(
                        max(abs(row.stride_error), abs(row.energy_error)))
        passing = {s: max(e) for s, e in errors.items() if len(e) == len(self.cases)}
        return min(passing, key=lambda s: (STAGES.get(s[1], 1) / s[0], passing[s])) if passing else None


def _errors(run: CycleRun, reference: CycleRun) -> tuple[float, float, float]:
    """Signed relative errors (stride, energy, drive energy) of `run` against `reference`."""
    return tuple((getattr(run, k) - getattr(reference, k)) / abs(getattr(reference, k))
                 for k in ("stride", "energy", "drive_energy"))


def _failed(h: float, integrator: str, contact: float, note: str) -> CycleRun:
    return CycleRun(h, integrator, contact, math.nan, math.nan, math.nan, math.nan, note)


@dataclass
class _Replay:
    """A run's env (open) and the controls of its cycle, for timing its physics."""

    env: Any
    controls: list

    def time(self) -> float:
        """Wall time (s) of the cycle's physics from reset: mj_step, frame_skip steps per env step, lattice installed."""
        env = self.env
        model, data, scene = env.model, env.data, env.scene
        scene.reset(data)
        with scene.lattice():
            began = time.perf_counter()
            for ctrl in self.controls:
                data.ctrl[:] = ctrl
                mujoco.mj_step(model, data, env.frame_skip)
            return time.perf_counter() - began


def _measure(case: GaitCase, timestep: float, integrator: str, options: AccuracyOptions,
             timed: bool) -> tuple[CycleRun, _Replay | None]:
    """The measured cycle of `case` at (timestep, integrator) with contact time constant c(timestep), and (if
    `timed` and it ran) its replay, whose env the caller closes. sim_per_wall is NaN here."""
    contact = options.contact_for(timestep)
    kwargs = {**case.env, "timestep": timestep, "integrator": integrator, "contact_time_constant": contact,
              "frame_skip": round(options.env_step / timestep)}
    try:
        env, _ = gait_env(case.gait, kwargs)
    except ValueError as error:
        return _failed(timestep, integrator, contact, f"rejected: {error}"), None
    replay, controls = None, []
    record = (lambda stepped: controls.append(stepped.data.ctrl.copy())) if timed else None
    try:
        result = run_gait(case.gait, n_cycles=1, env=env, warmup_cycles=options.warmup_cycles,
                          keep_trajectory="none", on_step=record)  # only the per-cycle stride and energy are read
        if result.instability:
            return _failed(timestep, integrator, contact, f"unstable: {result.instability}"), None
        if timed:  # the controls the env applied over the measured (last) cycle
            replay = _Replay(env, controls[-result.steps_per_cycle:])
    finally:
        if replay is None:
            env.close()
    positive = result.energy_positive[-1]
    run = CycleRun(timestep, integrator, contact, float(result.stride[-1]), float(positive.sum()), float(positive[0]),
                   math.nan)
    return run, replay


def run_cycle(case: GaitCase, timestep: float, integrator: str, options: AccuracyOptions, timed: bool = True) -> CycleRun:
    """The measured cycle of `case` at (timestep, integrator) with contact time constant c(timestep), its physics
    timed (if `timed`) best of options.repeats."""
    run, replay = _measure(case, timestep, integrator, options, timed)
    return _timed([run], [replay], case.gait.period, options.repeats)[0]


def _timed(runs: list[CycleRun], replays: list[_Replay | None], period: float, repeats: int) -> list[CycleRun]:
    """`runs` with their speeds, the replays timed in turn, `repeats` rounds, best of each (so a change of the
    machine's load between runs does not bias their ratios); closes the replays' envs."""
    best = [math.inf] * len(runs)
    try:
        for _ in range(repeats):
            for k, replay in enumerate(replays):
                if replay is not None:
                    best[k] = min(best[k], replay.time())
    finally:
        for replay in replays:
            if replay is not None:
                replay.env.close()
    return [replace(run, sim_per_wall=period / t) if math.isfinite(t) else run for run, t in zip(runs, best, strict=True)]


def case_table(case: GaitCase, options: AccuracyOptions = AccuracyOptions()) -> CaseResult:
    """Every (time step, integrator) of a case and the references they need: one per contact time constant of a
    run that was not rejected, and one of `options.contact_time_constant` (the first), which the others' physics
    change is measured against.

    Raises:
        RuntimeError: a reference run is rejected or unstable.
    """
    measured = [_measure(case, h, name, options, True) for h in options.timesteps for name in options.integrators]
    runs = _timed([run for run, _ in measured], [replay for _, replay in measured], case.gait.period, options.repeats)
    references: dict[float, Reference] = {}
    for contact in sorted({options.contact_time_constant} | {r.contact_time_constant for r in runs if not r.note}):
        h = options.reference_timestep
        with_contact = replace(options, contact_time_constant=contact)
        ref, check = (run_cycle(case, step, "Euler", with_contact, timed=False) for step in (h, 0.5 * h))
        for run in (ref, check):
            if run.note:
                raise RuntimeError(f"{case.name}: reference run at {run.timestep} s failed: {run.note}")
        references[contact] = Reference(ref, check)
    base = next((r.sim_per_wall for r in runs if (r.timestep, r.integrator) == tuple(options.speed_baseline)), math.nan)
    rows = tuple(AccuracyRow(run, *_errors(run, references[run.contact_time_constant].run), run.sim_per_wall / base)
                 if not run.note else AccuracyRow(run, *(math.nan,) * 4) for run in runs)
    law = resolve_law(case.env.get("law", "robot")).name
    return CaseResult(case.name, law, case.gait.period, tuple(references.values()), rows)


def accuracy_table(cases: tuple[GaitCase, ...] | None = None, options: AccuracyOptions = AccuracyOptions()) -> AccuracyResult:
    """`case_table` of every case (None: `shipped_cases()`)."""
    cases = shipped_cases() if cases is None else cases
    return AccuracyResult(tuple(case_table(case, options) for case in cases), options.env_step)


def table(result: AccuracyResult, tolerance: float = TOLERANCE) -> str:
    """The result as text: per case its references and one line per run; then the fastest setting within `tolerance`."""
    lines = []
    for case in result.cases:
        lines.append(f"{case.name} gait on {case.law}: one gait cycle ({case.period:g} s simulated), env step "
                     f"{result.env_step * 1e3:g} ms")
        for ref in case.references:
            run, (d_stride, d_energy, d_drive) = ref.run, ref.change
            lines.append(f"  reference (contact {run.contact_time_constant * 1e3:g} ms): Euler h = {run.timestep * 1e3:g} ms: "
                         f"stride {run.stride * 1e3:.5f} mm, positive actuation work {run.energy * 1e3:.5f} mJ (drive "
                         f"{run.drive_energy * 1e3:.5f} mJ); at h/2 they change {d_stride:+.1e}, {d_energy:+.1e}, {d_drive:+.1e}")
        for c, d_stride, d_energy, d_drive in case.contact_change:
            lines.append(f"  contact model change {case.references[0].run.contact_time_constant * 1e3:g} -> "
                         f"{c * 1e3:g} ms (converged): stride {d_stride:+.2e}, energy {d_energy:+.2e}, drive {d_drive:+.2e}")
        lines.append(f"  {'h (ms)':>6s} {'integrator':12s} {'c (ms)':>6s} {'stride (mm)':>12s} {'stride err':>10s} "
                     f"{'energy (mJ)':>12s} {'energy err':>10s} {'drive err':>10s} {'sim s/wall s':>12s} {'speed':>6s}  note")
        for row in case.rows:
            run = row.run
            mark = " <= tol" if row.within(tolerance) else ""
            lines.append(
                f"  {run.timestep * 1e3:6.4g} {run.integrator:12s} {run.contact_time_constant * 1e3:6.3g} "
                f"{run.stride * 1e3:12.5f} {row.stride_error:+10.2e} {run.energy * 1e3:12.5f} {row.energy_error:+10.2e} "
                f"{row.drive_energy_error:+10.2e} {run.sim_per_wall:12.1f} {row.speed_ratio:6.2f}  {run.note[:100]}{mark}"
            )
    best = result.fastest_within(tolerance)
    lines.append(f"fastest setting with stride and energy within {tolerance:.1%} on every case (fewest force "
                 "evaluations per simulated second, then the smaller error): "
                 + ("none" if best is None else f"h = {best[0] * 1e3:g} ms, {best[1]}"))
    return "\n".join(lines)


__all__ = ["AccuracyOptions", "AccuracyResult", "AccuracyRow", "CaseResult", "CycleRun", "GaitCase", "Reference",
           "TOLERANCE", "accuracy_table", "case_table", "run_cycle", "shipped_cases", "table"]
