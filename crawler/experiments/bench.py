"""Speed of the lattice in the physics step (a benchmark, not a test).

Measured in one run on the same scene and the same deterministic controls
(the local gait's scripted switch cycle, commands held for `frame_skip`
substeps): bare `mj_step` without the lattice (central bellow off so nothing
runs away), with the compiled lattice callback, and with the per-substep
Python reference path. Times are the best of `repeats` runs, in microseconds
per physics step.

The gymnasium env (envs.CrawlerEnv, same law, time step and frame_skip) is
timed on the same commands: `env_step_us` per `env.step` call of the
unwrapped env, `env_physics_us` for its `frame_skip` physics substeps alone
(`mj_step(m, d, frame_skip)` on the env's own model and data, replaying the
env's controls) and `env_overhead_us` their difference: what `env.step`
costs beyond its physics.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.scene import CrawlerScene
from envs.crawler_v0 import CrawlerEnv
from fe_surrogate.law.kernel import kernel_eval_us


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
    env_step_us: float
    env_physics_us: float
    env_overhead_us: float
    env_ratio: float
    law_eval_us: float
    law_eval_ratio: float

    def as_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        rows = [
            ("bare mj_step (no lattice)", self.bare_step_us, 1.0),
            ("compiled lattice callback", self.lattice_step_us, self.lattice_ratio),
            ("Python reference path", self.reference_step_us, self.reference_ratio),
            ("force law alone (kernel)", self.law_eval_us, self.law_eval_ratio),
        ]
        lines = [f"law: {self.law}; timestep {self.timestep} s; frame_skip {self.frame_skip}; {self.nstep} steps"]
        lines += [f"{name:28s} {us:9.2f} us/step  {ratio:6.3f}x" for name, us, ratio in rows]
        lines.append(f"simulated seconds per wall second (compiled lattice): {self.sim_seconds_per_wall_second:.0f}")
        lines.append(
            f"env.step ({self.frame_skip} substeps)    {self.env_step_us:9.2f} us/call  {self.env_ratio:6.3f}x its physics "
            f"({self.env_physics_us:.2f} us); overhead {self.env_overhead_us:.2f} us"
        )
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
    if scene.params.gait != "local":
        # Local only: the commands drive the central bellow, and _time_env hands scene.law to a new
        # env; a global scene's law already holds the shear bias, which the env's global scene
        # would tilt a second time (shear_biased tilts add).
        raise ValueError(f"run_bench needs a local-gait scene, got gait={scene.params.gait!r}")
    for name, value in (("nstep", nstep), ("frame_skip", frame_skip), ("repeats", repeats)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if nstep % frame_skip:
        raise ValueError(f"nstep ({nstep}) must be a multiple of frame_skip ({frame_skip})")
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
    law_us = kernel_eval_us(scene.law.kernel, _visited_states(scene, data, commands, frame_skip), repeats=repeats)
    reference_us = 1e6 * reference / n_reference
    env_us, env_physics_us = _time_env(scene, commands, frame_skip, repeats)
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
        env_step_us=env_us,
        env_physics_us=env_physics_us,
        env_overhead_us=env_us - env_physics_us,
        env_ratio=env_us / env_physics_us,
        law_eval_us=law_us,
        law_eval_ratio=law_us / bare_us,
    )


def _visited_states(scene: CrawlerScene, data, commands: np.ndarray, frame_skip: int) -> np.ndarray:
    """The lattice states (eps, gamma, delta_bar) after each command of one untimed run with the lattice on."""
    states = np.empty((len(commands), 3))
    with scene.lattice():
        scene.reset(data)
        for k, ctrl in enumerate(commands):
            data.ctrl[:] = ctrl
            mujoco.mj_step(scene.model, data, frame_skip)
            states[k] = scene.reduced(data)
    return states


def _time_env(scene: CrawlerScene, commands: np.ndarray, frame_skip: int, repeats: int, chunk: int = 50) -> tuple[float, float]:
    """(us per env.step, us per frame_skip physics substeps) of a CrawlerEnv of `scene`'s law and
    options on `commands` (rows of ctrl, one per env step).

    Robust to a loaded machine: the run is cut into chunks of `chunk` env
    steps; each chunk is timed through `env.step`, then its physics alone is
    replayed from the chunk's start state (mj_setState) on the same controls,
    back to back. Returned: the medians over all chunks and repeats.
    """
    params = scene.params
    # scene.law is the law itself for the local scene run_bench requires (no shear bias to add twice)
    env = CrawlerEnv(law=scene.law, gait=params.gait, robot=params.robot, compression=params.robot.lattice.compression,
                     timestep=params.timestep, integrator=params.integrator, frame_skip=frame_skip)  # fmt: skip
    try:
        order = [scene.actuators[name] for name in ("bellow", "pad_top", "pad_bottom")]
        actions = commands[:, order].astype(np.float32)
        if len(actions) == 0:
            raise ValueError("the env benchmark needs at least one env step: raise --steps above --frame-skip")
        chunk = min(chunk, len(actions))
        model, data = env.model, env.data
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        start = np.empty(mujoco.mj_stateSize(model, spec))
        env_times, physics_times = [], []
        for _ in range(repeats):
            env.reset(seed=0)
            for begin in range(0, len(actions) - chunk + 1, chunk):
                mujoco.mj_getState(model, data, start, spec)
                controls = np.empty((chunk, model.nu))
                tic = time.perf_counter()
                for k, action in enumerate(actions[begin : begin + chunk]):
                    env.step(action)
                    controls[k] = data.ctrl
                toc = time.perf_counter()
                mujoco.mj_setState(model, data, start, spec)
                for ctrl in controls:
                    data.ctrl[:] = ctrl
                    mujoco.mj_step(model, data, frame_skip)
                env_times.append(toc - tic)
                physics_times.append(time.perf_counter() - toc)
    finally:
        env.close()
    return 1e6 * float(np.median(env_times)) / chunk, 1e6 * float(np.median(physics_times)) / chunk
