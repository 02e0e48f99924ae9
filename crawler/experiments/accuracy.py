"""Run time against error of the physics time step and integrator (a benchmark, issue 5).

One scripted local gait cycle (crawler.gaits.definitions.switch_cycle from home, with the bellow
forces of the measured law's own gait unless given (crawler.gaits.run.local_gait_for), commands
from `control_table` updated every `control_period` s) is run at each time step
h and integrator, and compared with a converged small-step reference run
(Euler at `reference_timestep`; converged is checked by rerunning it at half
that step and reporting the change). Per run:

* stride: displacement of the fixtures' mean x over the cycle (m), the robot's
  progress as CrawlerEnv's `x_position` measures it;
* energy: positive actuation work over the cycle, pads and central bellow,
  from the in-step energy ledger (J), and its drive part (the central
  bellow alone: the pads' part, ~1% of it, comes from the landing transients
  and converges more slowly, roughly like h^(1/2)). The ledger books Euler
  and implicit steps and, with the RK4 stage weights, RK4 steps
  (crawler.robot.ledger); a run whose ledger did not book every step has no energy
  (NaN, noted);
* wall time of the cycle (s, `mj_step` in chunks of one control period, no
  Python per substep) and its ratio to the reference run's.

Each time step gets its own scene (`SceneParams(timestep=h)`, so the ledger
knows h); the contact time constant is max(default, 2 h), which MuJoCo would
clamp it to anyway. Time steps that SceneParams rejects (e.g. above the pad
bellows' explicit limit) are reported as rejected rows, as are runs that end
with MuJoCo warnings or non-finite state. The integrator is switched on the
compiled model, as crawler.experiments.stability does.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace

import mujoco
import numpy as np

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.gaits.run import local_gait_for
from crawler.robot.law import LatticeLaw
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.experiments.stability import INTEGRATORS


def _positive(value) -> bool:
    """Whether `value` is a positive finite real number (not a bool)."""
    return not isinstance(value, bool) and isinstance(value, float | int) and math.isfinite(value) and value > 0.0


@dataclass(frozen=True)
class AccuracyOptions:
    """What the table measures.

    Attributes:
        timesteps: physics time steps to compare (s); each must divide control_period.
        integrators: MuJoCo integrators to compare (crawler.experiments.stability.INTEGRATORS).
        reference_timestep: time step of the Euler reference run (s); also run at half of it.
        control_period: how often the scripted commands change (s).
        push_force, pull_force: central bellow force opening and closing the hole (N); None (default):
            those of the gait of the law being measured (crawler.gaits.run.local_gait_for(law)).
        hold, ramp, pads: switch_cycle phase lengths (s): settling after each bellow ramp,
            the ramp itself, and each pad change.
        scene: the scene all runs share besides time step, integrator and contact time constant.
    """

    timesteps: tuple[float, ...] = (2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3)
    integrators: tuple[str, ...] = ("Euler", "implicitfast", "RK4")
    reference_timestep: float = 6.25e-5
    control_period: float = 4e-3
    push_force: float | None = None
    pull_force: float | None = None
    hold: float = 4.0
    ramp: float = 1.0
    pads: float = 0.5
    scene: SceneParams = field(default_factory=SceneParams)

    def __post_init__(self) -> None:
        for name in ("reference_timestep", "control_period", "push_force", "pull_force", "hold", "ramp", "pads"):
            value = getattr(self, name)
            if not (_positive(value) or (value is None and name in ("push_force", "pull_force"))):
                raise ValueError(f"AccuracyOptions.{name} must be a positive finite number, got {value!r}")
        if not self.timesteps or not self.integrators:
            raise ValueError("AccuracyOptions needs at least one time step and one integrator")
        for name in self.integrators:
            if name not in INTEGRATORS:
                raise ValueError(f"AccuracyOptions.integrators: {name!r} is not one of {INTEGRATORS}")
        for h in (*self.timesteps, self.reference_timestep, 0.5 * self.reference_timestep):
            if not _positive(h):
                raise ValueError(f"AccuracyOptions: time steps must be positive finite numbers, got {h!r}")
            if abs(self.control_period / h - round(self.control_period / h)) > 1e-9 * self.control_period / h:
                raise ValueError(f"AccuracyOptions: time step {h} s does not divide control_period {self.control_period} s")
        if self.reference_timestep >= min(self.timesteps):
            raise ValueError(
                f"AccuracyOptions.reference_timestep ({self.reference_timestep} s) must be below every compared time step"
            )
        if self.scene.gait != "local":
            raise ValueError("AccuracyOptions.scene must be a local-gait scene (the switch cycle drives the central bellow)")


@dataclass(frozen=True)
class CycleRun:
    """One gait cycle at one (time step, integrator).

    Attributes:
        timestep: h (s); integrator: MuJoCo integrator name.
        stride: fixtures' mean x displacement over the cycle (m); NaN if rejected.
        energy: positive actuation work over the cycle (J); NaN if the ledger missed steps or if rejected.
        drive_energy: the central bellow's part of it (J).
        wall: wall-clock time of the cycle (s); NaN if rejected.
        note: why the run is rejected or has no energy ("" otherwise).
    """

    timestep: float
    integrator: str
    stride: float
    energy: float
    drive_energy: float
    wall: float
    note: str = ""


@dataclass(frozen=True)
class AccuracyRow:
    """A run compared with the reference: relative errors (signed, dimensionless) and cost ratio."""

    run: CycleRun
    stride_error: float
    energy_error: float
    drive_energy_error: float
    cost_ratio: float


@dataclass(frozen=True)
class AccuracyResult:
    """The reference run, its half-step check and the compared rows."""

    law: str
    cycle_duration: float  # (s)
    reference: CycleRun
    check: CycleRun
    rows: tuple[AccuracyRow, ...]

    def as_dict(self) -> dict:
        """Plain data for JSON: NaN (rejected runs, missing energies) becomes None."""

        def clean(value):
            if isinstance(value, dict):
                return {k: clean(v) for k, v in value.items()}
            if isinstance(value, list | tuple):
                return [clean(v) for v in value]
            return None if isinstance(value, float) and math.isnan(value) else value

        return clean(asdict(self))

    @property
    def reference_change(self) -> tuple[float, float, float]:
        """Relative change (stride, energy, drive energy) of the reference when its step is halved."""
        return _errors(self.check, self.reference)


def _errors(run: CycleRun, reference: CycleRun) -> tuple[float, float, float]:
    """Signed relative errors (stride, energy, drive energy) of `run` against `reference`."""
    return tuple((getattr(run, k) - getattr(reference, k)) / abs(getattr(reference, k))
                 for k in ("stride", "energy", "drive_energy"))


def _scene(options: AccuracyOptions, law: LatticeLaw, timestep: float) -> CrawlerScene:
    params = options.scene
    contact = max(params.contact_time_constant, 2.0 * timestep)
    return CrawlerScene(replace(params, timestep=timestep, contact_time_constant=contact), law)


def run_cycle(scene: CrawlerScene, integrator: str, options: AccuracyOptions) -> CycleRun:
    """One switch cycle from home on `scene` with `integrator` (its model's own time step)."""
    options = with_law_forces(options, scene.law)
    if integrator not in INTEGRATORS:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
    model = scene.model
    h = model.opt.timestep
    saved = model.opt.integrator
    model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    try:
        data = scene.make_data()
        phases = switch_cycle(options.push_force, options.pull_force, options.hold, options.ramp, options.pads)
        commands = control_table(scene.actuator_names, data.ctrl.copy(), phases, options.control_period)
        per_update = round(options.control_period / h)
        glides = [scene.joints[name].qpos for name in ("glide_top", "glide_bottom")]
        start = float(np.mean(data.qpos[glides]))
        with scene.lattice():
            began = time.perf_counter()
            for row in commands:
                data.ctrl[:] = row
                mujoco.mj_step(model, data, per_update)
            wall = time.perf_counter() - began
    finally:
        model.opt.integrator = saved
    warnings = scene.warnings(data)
    if warnings or not np.isfinite(np.concatenate((data.qpos, data.qvel, data.act))).all():
        return CycleRun(h, integrator, math.nan, math.nan, math.nan, math.nan, f"unstable: warnings {warnings}, finite state "
                        f"{bool(np.isfinite(data.qpos).all())}")
    stride = float(np.mean(data.qpos[glides])) - start
    ledger = scene.ledger(data)
    if ledger.steps != len(commands) * per_update:
        return CycleRun(h, integrator, stride, math.nan, math.nan, wall, f"no energy: ledger booked {ledger.steps:.0f} of "
                        f"{len(commands) * per_update} steps")
    return CycleRun(h, integrator, stride, ledger.actuation_work_positive, ledger.drive_work_positive, wall)


def with_law_forces(options: AccuracyOptions, law: LatticeLaw) -> AccuracyOptions:
    """`options` with the bellow forces it leaves None set to those of the law's own gait,
    crawler.gaits.run.local_gait_for(law, options.scene.robot.lattice) (N).

    Raises:
        ValueError: a force is needed and the law has no local switching cycle at the scene's compression.
    """
    if options.push_force is not None and options.pull_force is not None:
        return options
    gait = local_gait_for(law, options.scene.robot.lattice)
    return replace(options, push_force=gait.push_force if options.push_force is None else options.push_force,
                   pull_force=gait.pull_force if options.pull_force is None else options.pull_force)


def _rejected(timestep: float, integrator: str, why: str) -> CycleRun:
    return CycleRun(timestep, integrator, math.nan, math.nan, math.nan, math.nan, f"rejected: {why}")


def accuracy_table(law: LatticeLaw, options: AccuracyOptions = AccuracyOptions()) -> AccuracyResult:
    """Run the reference, its half-step check and every (time step, integrator) of `options`.

    Bellow forces not given in `options` are those of the law's own gait (`local_gait_for(law)`).

    Raises:
        RuntimeError: the reference run itself is unstable or has no energy.
        ValueError: the forces are not given and the law has no local switching cycle at the
            scene's compression.
    """
    options = with_law_forces(options, law)
    reference, check = (run_cycle(_scene(options, law, h), "Euler", options)
                        for h in (options.reference_timestep, 0.5 * options.reference_timestep))
    for run in (reference, check):
        if run.note:
            raise RuntimeError(f"reference run at {run.timestep} s failed: {run.note}")
    rows = []
    for h in options.timesteps:
        try:
            scene = _scene(options, law, h)
        except ValueError as error:
            rows += [AccuracyRow(_rejected(h, name, str(error)), *(math.nan,) * 4) for name in options.integrators]
            continue
        for name in options.integrators:
            run = run_cycle(scene, name, options)
            rows.append(AccuracyRow(run, *_errors(run, reference), run.wall / reference.wall))
    duration = sum(p.duration for p in switch_cycle(options.push_force, options.pull_force, options.hold, options.ramp,
                                                    options.pads))
    return AccuracyResult(law.name, duration, reference, check, tuple(rows))


def table(result: AccuracyResult) -> str:
    """The result as text: one line per run, errors relative to the reference."""
    ref, check = result.reference, result.check
    d_stride, d_energy, d_drive = result.reference_change
    lines = [
        f"law: {result.law}; one local switch cycle ({result.cycle_duration:g} s simulated)",
        f"reference: Euler h = {ref.timestep:.4g} s: stride {ref.stride * 1e3:.5f} mm, positive actuation work "
        f"{ref.energy * 1e3:.5f} mJ (drive {ref.drive_energy * 1e3:.5f} mJ), {ref.wall * 1e3:.0f} ms wall",
        f"reference check at h = {check.timestep:.4g} s: stride changes {d_stride:+.2e}, energy {d_energy:+.2e}, "
        f"drive energy {d_drive:+.2e} (relative)",
        f"{'h (ms)':>7s} {'integrator':13s} {'stride (mm)':>12s} {'stride err':>11s} {'energy (mJ)':>12s} "
        f"{'energy err':>11s} {'drive err':>10s} {'wall ms/cycle':>14s} {'x ref cost':>10s}  note",
    ]
    for row in result.rows:
        run = row.run
        lines.append(
            f"{run.timestep * 1e3:7.4g} {run.integrator:13s} {run.stride * 1e3:12.5f} {row.stride_error:+11.2e} "
            f"{run.energy * 1e3:12.5f} {row.energy_error:+11.2e} {row.drive_energy_error:+10.2e} {run.wall * 1e3:14.1f} "
            f"{row.cost_ratio:10.4f}  {run.note}"
        )
    return "\n".join(lines)


__all__ = ["AccuracyOptions", "AccuracyResult", "AccuracyRow", "CycleRun", "accuracy_table", "run_cycle", "table"]
