"""Speed of the lattice in the physics step (a benchmark, not a test).

Measured in one run on the same scene and the same deterministic controls
(the local gait's scripted switch cycle, commands held for `frame_skip`
substeps): bare `mj_step` without the lattice (central bellow off so nothing
runs away), with the compiled lattice callback, and with the per-substep
Python reference path. Times are the best of `repeats` runs, in microseconds
per physics step.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from crawler.scene import CrawlerScene
from crawler.testing import control_table, switch_cycle


@dataclass(frozen=True)
class BenchResult:
    """Benchmark numbers (us per physics step; ratios to the bare step)."""

    law: str
    timestep: float
    frame_skip: int
    nstep: int
    bare_step_us: float
    lattice_step_us: float
    reference_step_us: float
    lattice_ratio: float
    reference_ratio: float
    sim_seconds_per_wall_second: float

    def as_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        rows = [
            ("bare mj_step (no lattice)", self.bare_step_us, 1.0),
            ("compiled lattice callback", self.lattice_step_us, self.lattice_ratio),
            ("Python reference path", self.reference_step_us, self.reference_ratio),
        ]
        lines = [f"law: {self.law}; timestep {self.timestep} s; frame_skip {self.frame_skip}; {self.nstep} steps"]
        lines += [f"{name:28s} {us:9.2f} us/step  {ratio:6.3f}x" for name, us, ratio in rows]
        lines.append(f"simulated seconds per wall second (compiled lattice): {self.sim_seconds_per_wall_second:.0f}")
        return "\n".join(lines)


def _time_run(run, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - start)
    return best


def run_bench(scene: CrawlerScene, nstep: int = 20_000, frame_skip: int = 10, repeats: int = 3) -> BenchResult:
    """Time the three paths on `scene` (local gait) over `nstep` physics steps each."""
    if nstep % frame_skip:
        raise ValueError("nstep must be a multiple of frame_skip")
    model = scene.model
    data = scene.make_data()
    cycle = control_table(scene.actuator_names, data.ctrl.copy(), switch_cycle(6.0, 6.0), model.opt.timestep)
    commands = np.resize(cycle[::frame_skip], (nstep // frame_skip, model.nu))
    bare_commands = commands.copy()
    bare_commands[:, scene.actuators["bellow"]] = 0.0

    def loop(table, step):
        def run():
            scene.reset(data)
            for ctrl in table:
                data.ctrl[:] = ctrl
                step(data)

        return run

    bare = _time_run(loop(bare_commands, lambda d: mujoco.mj_step(model, d, frame_skip)), repeats)
    with scene.lattice():
        lattice = _time_run(loop(commands, lambda d: mujoco.mj_step(model, d, frame_skip)), repeats)
    if scene.warnings(data):
        raise RuntimeError(f"MuJoCo warnings during the benchmark: {scene.warnings(data)}")
    n_reference = max(frame_skip, nstep // 10 // frame_skip * frame_skip)
    reference = _time_run(loop(commands[: n_reference // frame_skip], lambda d: scene.step_reference(d, frame_skip)), repeats)
    bare_us, lattice_us = 1e6 * bare / nstep, 1e6 * lattice / nstep
    reference_us = 1e6 * reference / n_reference
    return BenchResult(
        law=scene.law.name,
        timestep=model.opt.timestep,
        frame_skip=frame_skip,
        nstep=nstep,
        bare_step_us=bare_us,
        lattice_step_us=lattice_us,
        reference_step_us=reference_us,
        lattice_ratio=lattice_us / bare_us,
        reference_ratio=reference_us / bare_us,
        sim_seconds_per_wall_second=model.opt.timestep / (1e-6 * lattice_us),
    )
