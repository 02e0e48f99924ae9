"""Speed of the simulator (a benchmark, not a test): the physics step, the env step, sweeps.

Measured in one run on the same scene and the same deterministic controls (the law's local gait,
`local_gait_for`, commands held for `frame_skip` substeps), the timed runs interleaved
(A B C A B C ...) `repeats` times; every speed is the median over the repeats and every ratio the
median of the repeats' own ratios, so a ratio holds when the machine's speed drifts between runs.
Step costs are CPU time of the stepping thread (`step_clock`), sweeps wall time:

* bare `mj_step` without the lattice (central bellow off so nothing runs away), with the compiled
  lattice callback, and the per-substep Python reference path (us per physics step);
* what the scene's content costs (crawler.robot.mjcf.SceneContent): the bare step of the same
  scene built without visual geoms, without the top pad's contact pair, and without any contact
  pair (the pads then fall through the worktop: a cost, not a physics, comparison);
* the gymnasium env (envs.CrawlerEnv, same law, time step and frame_skip): `env_step_us` per
  `env.step`, `env_physics_us` its `frame_skip` physics substeps alone (replayed on the env's own
  model and data) and `env_overhead_us` their difference;
* sweeps (`sweep_points` > 0): points of the default evaluator (local gait, one cycle each) run
  serially in this process, on a new LocalCluster one point per task including its start
  (`cluster_points_per_s`), and in batches on a warm LocalCluster (`batched_points_per_s`, the
  workers started and warmed beforehand in `worker_start_s`), serial and batched runs interleaved
  `repeats` times; parallel efficiency = batched rate / (workers x serial rate), the median of the
  repeats' own ratios.

FE in the loop (`benchmarks/fe_in_the_loop.py`, an FE solve per physics step: minutes to hours) is
not rerun here: its record (`--json` of that script) is read when given (`fe_record`).
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from contextlib import ExitStack
from dataclasses import asdict, dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from crawler.experiments.cluster import start_cluster, warm_start
from crawler.experiments.sweep import DEFAULT_EVALUATOR, resolve_evaluator, run_sweep
from crawler.experiments.sweep_spec import SweepSpec
from crawler.gaits.definitions import control_table
from crawler.gaits.for_law import local_gait_for
from crawler.robot.mjcf import SceneContent
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from envs.crawler_v0 import CrawlerEnv
from fe_surrogate.law.force_law import ASSETS_DIR
from fe_surrogate.law.kernel import kernel_eval_us

#: scene contents compared, by label: the bare step of each against the full scene's
CONTENTS = {
    "no_visuals": SceneContent(visuals=False),
    "no_top_pad_contact": SceneContent(pad_contacts=("pad_bottom",)),
    "no_contacts": SceneContent(visuals=False, pad_contacts=()),
}
SWEEP_WORKERS = 2  # the parallel efficiency is measured on two cores
#: the step costs' clock: CPU time of the stepping thread (equal to wall time on an idle core; on a
#: shared machine it leaves out the time other processes hold the core). Sweeps are timed on the wall.
step_clock = time.thread_time
#: the shipped FE-in-the-loop record (benchmarks/fe_in_the_loop.py --json), relative to assets/
FE_IN_THE_LOOP = "fe/in_the_loop/fe_in_the_loop.json"
FE_RECORD_KEYS = ("fe_in_the_loop_speedup", "fe_in_the_loop_speedup_vs_reference", "fe_step_us", "compiled_step_us",
                  "force_rms_rel", "force_max_rel", "stride_rel_err", "energy_rel_err", "steps")


@dataclass(frozen=True)
class SweepBench:
    """Sweep throughput (points per s) on `points` points, and the warm workers' start (s); medians
    of `repeats` runs but for the one-point-per-task cluster run (once)."""

    points: int
    serial_points_per_s: float
    cluster_points_per_s: float
    batched_points_per_s: float
    parallel_efficiency: float
    worker_start_s: float
    workers: int = SWEEP_WORKERS
    repeats: int = 1


@dataclass(frozen=True)
class BenchResult:
    """Benchmark numbers (us per physics step or per env step; ratios in the same run)."""

    law: str
    timestep: float
    default_timestep_s: float
    frame_skip: int
    nstep: int
    repeats: int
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
    content_step_us: dict[str, float]
    content_saving: dict[str, float]
    sweep: SweepBench | None = None
    fe_in_the_loop_speedup: float | None = None
    fe_in_the_loop: dict | None = None
    notes: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)

    def table(self) -> str:
        rows = [
            ("bare mj_step (no lattice)", self.bare_step_us, 1.0),
            ("compiled lattice callback", self.lattice_step_us, self.lattice_ratio),
            ("Python reference path", self.reference_step_us, self.reference_ratio),
            ("force law alone (kernel)", self.law_eval_us, self.law_eval_ratio),
        ]
        lines = [f"law: {self.law}; timestep {self.timestep} s (default {self.default_timestep_s} s); frame_skip "
                 f"{self.frame_skip}; {self.nstep} steps; medians of {self.repeats} interleaved runs"]
        lines += [f"{name:28s} {us:9.2f} us/step  {ratio:6.3f}x" for name, us, ratio in rows]
        lines.append(f"simulated seconds per wall second (compiled lattice): {self.sim_seconds_per_wall_second:.0f}")
        lines.append(
            f"env.step ({self.frame_skip} substeps)    {self.env_step_us:9.2f} us/call  {self.env_ratio:6.3f}x its physics "
            f"({self.env_physics_us:.2f} us); overhead {self.env_overhead_us:.2f} us"
        )
        for label, us in self.content_step_us.items():
            lines.append(f"bare step, {label:19s}{us:9.2f} us/step  saves {self.content_saving[label]:+.1%}")
        if self.sweep is not None:
            sw = self.sweep
            lines.append(f"sweep, {sw.points} points: serial {sw.serial_points_per_s:.3g}/s, LocalCluster one point per task "
                         f"{sw.cluster_points_per_s:.3g}/s, batched on {sw.workers} warm workers "
                         f"{sw.batched_points_per_s:.3g}/s (parallel efficiency {sw.parallel_efficiency:.2f}); "
                         f"worker start {sw.worker_start_s:.2f} s; medians of {sw.repeats} runs")
        if self.fe_in_the_loop_speedup is not None:
            fe = self.fe_in_the_loop or {}
            errors = ", ".join(f"{label} {fe[key]:+.2%}" for key, label in (
                ("force_rms_rel", "forces RMS"), ("stride_rel_err", "stroke stride"), ("energy_rel_err", "bellow work"))
                if isinstance(fe.get(key), (int, float)))
            lines.append(f"FE in the loop: the compiled law is {self.fe_in_the_loop_speedup:.3g}x faster (saved record, "
                         f"{fe.get('steps', '?')} steps){'; the law against FE: ' + errors if errors else ''}")
        lines += self.notes
        return "\n".join(lines)


def _median_ratio(numerators: list[float], denominators: list[float]) -> float:
    return statistics.median(n / d for n, d in zip(numerators, denominators))


def run_bench(scene: CrawlerScene, nstep: int = 20_000, frame_skip: int = 10, repeats: int = 3,
              sweep_points: int = 0, fe_record: str | Path | None = None) -> BenchResult:
    """Time the paths on `scene` (local gait) over `nstep` physics steps each, `repeats` times
    interleaved; `sweep_points` > 0 adds the sweep benchmark; `fe_record`: a saved
    benchmarks/fe_in_the_loop.py record to report."""
    if scene.params.gait != "local":
        # Local only: the commands drive the central bellow, and _time_env hands scene.law to a new
        # env; a global scene's law already holds the shear bias, which the env's global scene
        # would tilt a second time (shear_biased tilts add).
        raise ValueError(f"run_bench needs a local-gait scene, got gait={scene.params.gait!r}")
    for name, value in (("nstep", nstep), ("frame_skip", frame_skip), ("repeats", repeats)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if isinstance(sweep_points, bool) or not isinstance(sweep_points, int) or sweep_points < 0:
        raise ValueError(f"sweep_points must be an integer >= 0, got {sweep_points!r}")
    if nstep % frame_skip:
        raise ValueError(f"nstep ({nstep}) must be a multiple of frame_skip ({frame_skip})")
    fe = _fe_record(fe_record)
    model = scene.model
    data = scene.make_data()
    gait = local_gait_for(scene.law, scene.params.robot.lattice)  # the law's own cycle, inside its domain
    cycle = control_table(scene.actuator_names, data.ctrl.copy(), gait.phases(drive="bellow"), model.opt.timestep)
    commands = np.resize(cycle[::frame_skip], (nstep // frame_skip, model.nu))
    bare_commands = commands.copy()
    bare_commands[:, scene.actuators["bellow"]] = 0.0
    variants = {label: CrawlerScene(scene.params, scene.law, content=content) for label, content in CONTENTS.items()}

    def timed(target: CrawlerScene, table, step) -> float:
        target_data = data if target is scene else target.make_data()
        target.reset(target_data)
        start = step_clock()
        for ctrl in table:
            target_data.ctrl[:] = ctrl
            step(target, target_data)
        return step_clock() - start

    def physics(target, d):
        mujoco.mj_step(target.model, d, frame_skip)

    n_reference = max(frame_skip, nstep // 10 // frame_skip * frame_skip)
    times: dict[str, list[float]] = {k: [] for k in ("bare", "lattice", "reference", *variants)}
    for _ in range(repeats):
        times["bare"].append(timed(scene, bare_commands, physics) / nstep)
        with scene.lattice():
            times["lattice"].append(timed(scene, commands, physics) / nstep)
        times["reference"].append(timed(scene, commands[: n_reference // frame_skip],
                                        lambda target, d: target.step_reference(d, frame_skip)) / n_reference)
        for label, variant in variants.items():
            times[label].append(timed(variant, bare_commands, physics) / nstep)
    if scene.warnings(data):
        raise RuntimeError(f"MuJoCo warnings during the benchmark: {scene.warnings(data)}")
    us = {k: 1e6 * statistics.median(v) for k, v in times.items()}
    law_us = kernel_eval_us(scene.law.kernel, _visited_states(scene, data, commands, frame_skip), repeats=repeats,
                            hessian=True)
    env_us, env_physics_us = _time_env(scene, commands, frame_skip, repeats)
    notes = [] if fe else ["FE in the loop: not measured in this run (python benchmarks/fe_in_the_loop.py --json FILE, "
                           "then crawler bench --fe-record FILE)"]
    return BenchResult(
        law=scene.law.name,
        timestep=model.opt.timestep,
        default_timestep_s=SceneParams().timestep,
        frame_skip=frame_skip,
        nstep=nstep,
        repeats=repeats,
        bare_step_us=us["bare"],
        lattice_step_us=us["lattice"],
        reference_step_us=us["reference"],
        lattice_ratio=_median_ratio(times["lattice"], times["bare"]),
        reference_ratio=_median_ratio(times["reference"], times["bare"]),
        sim_seconds_per_wall_second=model.opt.timestep / (1e-6 * us["lattice"]),
        env_step_us=env_us,
        env_physics_us=env_physics_us,
        env_overhead_us=env_us - env_physics_us,
        env_ratio=env_us / env_physics_us,
        law_eval_us=law_us,
        law_eval_ratio=law_us / us["bare"],
        content_step_us={label: us[label] for label in variants},
        content_saving={label: 1.0 - _median_ratio(times[label], times["bare"]) for label in variants},
        sweep=_sweep_bench(sweep_points, repeats) if sweep_points else None,
        fe_in_the_loop_speedup=fe.get("fe_in_the_loop_speedup") if fe else None,
        fe_in_the_loop=fe,
        notes=notes,
    )


def shipped_fe_record() -> Path | None:
    """The shipped FE-in-the-loop record (`FE_IN_THE_LOOP`), None when it is not shipped."""
    path = ASSETS_DIR / FE_IN_THE_LOOP
    return path if path.is_file() else None


def _fe_record(path: str | Path | None) -> dict | None:
    """The FE-in-the-loop numbers of a saved benchmarks/fe_in_the_loop.py record (None: none given)."""
    if path is None:
        return None
    record = json.loads(Path(path).read_text())
    if not isinstance(record, dict) or "fe_in_the_loop_speedup" not in record:
        raise ValueError(f"fe record {path}: not a benchmarks/fe_in_the_loop.py record (no fe_in_the_loop_speedup)")
    return {key: record[key] for key in FE_RECORD_KEYS if key in record}


def _sweep_bench(points: int, repeats: int) -> SweepBench:
    """Points of the default evaluator (local gait, shipped law, one cycle at the gait's own period, no
    warm-up; the pad friction varies): once on a new LocalCluster one point per task, its start included; then
    `repeats` times, interleaved: serially in this process, a new warm cluster started (timed:
    `worker_start_s`) and the points batched on it. Medians; the efficiency is the median of the
    repeats' own batched / (workers x serial) ratios."""
    spec = SweepSpec(grid={"pad_friction": [round(v, 4) for v in np.linspace(0.7, 0.9, points)]},
                     fixed={"n_cycles": 1, "warmup_cycles": 0})
    evaluate = resolve_evaluator(DEFAULT_EVALUATOR)
    warm_start(evaluate)  # this process warm too, as the batched workers will be

    def rate(name: str, **where) -> float:
        start = time.perf_counter()
        run_sweep(spec, evaluate, out / f"{name}.csv", progress=None, **where)
        return points / (time.perf_counter() - start)

    serial, batched, starts = [], [], []
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        cluster = rate("cluster", workers=SWEEP_WORKERS, batch=1)
        for k in range(repeats):
            serial.append(rate(f"serial{k}", workers=1))
            with ExitStack() as stack:
                start = time.perf_counter()
                client = start_cluster(stack, None, SWEEP_WORKERS, 2, evaluate)
                starts.append(time.perf_counter() - start)
                batched.append(rate(f"batched{k}", scheduler=client.scheduler.address))
    return SweepBench(points=points, serial_points_per_s=statistics.median(serial), cluster_points_per_s=cluster,
                      batched_points_per_s=statistics.median(batched),
                      parallel_efficiency=_median_ratio(batched, [SWEEP_WORKERS * v for v in serial]),
                      worker_start_s=statistics.median(starts), repeats=repeats)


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
                tic = step_clock()
                for k, action in enumerate(actions[begin : begin + chunk]):
                    env.step(action)
                    controls[k] = data.ctrl
                toc = step_clock()
                mujoco.mj_setState(model, data, start, spec)
                for ctrl in controls:
                    data.ctrl[:] = ctrl
                    mujoco.mj_step(model, data, frame_skip)
                env_times.append(toc - tic)
                physics_times.append(step_clock() - toc)
    finally:
        env.close()
    return 1e6 * float(np.median(env_times)) / chunk, 1e6 * float(np.median(physics_times)) / chunk
