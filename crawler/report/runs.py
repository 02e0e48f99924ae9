"""The report's simulated sections besides the gaits: the scene picture, the sweep maps, run time against error."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from crawler.experiments.accuracy import AccuracyOptions, GaitCase, case_table
from crawler.experiments.sweep import run_sweep
from crawler.experiments.sweep_spec import SweepSpec
from crawler.gaits.run import evaluate_point, local_gait_for
from crawler.report import figures as figs
from crawler.report.laws import law_cycle, local_gait_label
from crawler.report.options import ReportOptions
from crawler.report.section import Log, Section, plain, rel_err
from crawler.robot.params import LatticeParams
from envs.crawler_v0 import CrawlerEnv


def sweep_point(point: dict, law: Any, cycle: Mapping[str, float]) -> dict:
    """Sweep evaluator of the report: the local gait at one (compression, bellow force factor k).

    cycle: the law's `law_cycle` at the robot's compression; the gait pushes k forward_N and pulls
    k |return_N| (N) with its shear_sign. Module level so that sweep workers can unpickle it (with
    `functools.partial` binding the law and its cycle).
    """
    k = point["bellow_force_factor"]
    # "cycles", not evaluate_point's "n_cycles": its summary has an n_cycles metric, which the sweep
    # table refuses beside a parameter of the same name.
    return evaluate_point({"gait": "local", "compression": point["compression"], "bellow_push_N": k * cycle["forward_N"],
                           "bellow_pull_N": k * abs(cycle["return_N"]), "shear_sign": cycle["shear_sign"],
                           "n_cycles": point["cycles"], "law": law})




def scene_section(law: Any, out: Path) -> Section:
    """A picture of the scene (offscreen EGL render of Crawler-v0): home, and after the first stroke."""
    sec = Section("sim_scene", "The scene (MuJoCo offscreen render)")
    gait = local_gait_for(law)
    env = CrawlerEnv(law=law, gait="local", render_mode="rgb_array", width=480, height=360)
    try:
        env.reset(seed=0)
        frames = {"home: both pads on, lattice symmetric": env.render()}
        actions = gait.cycle_actions(env.dt)
        for action in actions[: len(actions) // 2]:
            env.step(action)
        frames["after stroke 1: lattice sheared"] = env.render()
        gamma = float(env.scene.reduced(env.data)[1])
    finally:
        env.close()
    sec.put("gamma_after_stroke_1", gamma)
    sec.sources.append(f"this run: Crawler-v0 render_mode='rgb_array' (envs.rendering, EGL), {local_gait_label(law, gait)}")
    sec.figures.append(figs.image_panels(out / "sim_scene.png", frames).name)
    return sec


def sweep_section(law: Any, out: Path, options: ReportOptions, log: Log) -> Section:
    """Speed and energy per cycle of the local gait on a small (compression, bellow force factor) grid.

    The factor k scales the law's own switching forces at the robot's compression (`law_cycle`):
    push k forward_N, pull k |return_N| (N).
    """
    sec = Section("sim_sweep", "Sweep maps: local gait over compression and bellow force factor")
    lattice = LatticeParams()
    cycle = law_cycle(law, lattice)
    table = out / "sweep.csv"
    table.unlink(missing_ok=True)  # every number is computed in this run: never resume an older table
    spec = SweepSpec(grid={"compression": list(options.sweep_compressions),
                           "bellow_force_factor": list(options.sweep_force_factors)},
                     fixed={"cycles": options.sweep_cycles})
    rows = run_sweep(spec, evaluate=partial(sweep_point, law=law, cycle=cycle), out=table, workers=options.workers,
                     progress=log)
    x, y = np.array(options.sweep_compressions), np.array(options.sweep_force_factors)
    speed, energy = np.full((len(y), len(x)), math.nan), np.full((len(y), len(x)), math.nan)
    best, best_cot, table_rows = None, math.inf, []
    for row in rows:
        k = row["bellow_force_factor"]
        i, j = list(y).index(k), list(x).index(row["compression"])
        ok = row["status"] == "ok" and row.get("switches_ok") is True and row.get("stride_m", 0) > 0
        if ok:
            speed[i, j], energy[i, j] = 1e3 * row["speed_m_s"], row["energy_positive_J"]
            if row["cost_of_transport"] < best_cot:
                best, best_cot = (float(x[j]), float(y[i])), row["cost_of_transport"]
        table_rows.append([row["compression"], k, k * cycle["forward_N"], k * abs(cycle["return_N"]), row["status"],
                           row.get("switches_ok"), _scaled(row.get("speed_m_s"), 1e3), row.get("energy_positive_J"),
                           row.get("cost_of_transport"), row["error"]])
    sec.sources.append(f"this run: crawler.experiments.sweep.run_sweep over crawler.gaits.run.evaluate_point, table {table.name}")
    sec.data["tables"] = [{"columns": ["compression", "force factor k", "push (N)", "pull (N)", "status", "switches ok",
                                       "speed (mm/s)", "energy per cycle (J)", "cost of transport", "error"],
                           "rows": table_rows}]
    sec.data["grid"] = {"compression": x.tolist(), "bellow_force_factor": y.tolist(),
                        "speed_mm_s": plain(speed.tolist()), "energy_per_cycle_J": plain(energy.tolist())}
    sec.put("points", len(rows))
    sec.put("points_switching", int(np.isfinite(speed).sum()))
    sec.put("law_forward_switching_force", cycle["forward_N"], "N")
    sec.put("law_return_switching_force", cycle["return_N"], "N")
    sec.put("best_compression", None if best is None else best[0])
    sec.put("best_bellow_force_factor", None if best is None else best[1])
    sec.put("best_cost_of_transport", None if best is None else best_cot)
    sec.notes.append("best = lowest cost of transport among points where every switch happened; crossed cells "
                     f"failed or did not switch; push = k x {cycle['forward_N']:.4g} N, pull = k x "
                     f"{abs(cycle['return_N']):.4g} N: the law's forward and return switching forces at eps = "
                     f"{lattice.compression}")
    sec.figures.append(figs.sweep_maps(out / "sim_sweep.png", x, y, [("speed (mm/s)", speed),
                                                                      ("energy per cycle (J)", energy)], best,
                                       r"compression $\varepsilon$", "bellow force factor k (x switching force)",
                                       "local gait sweep").name)
    return sec


def _scaled(value: Any, factor: float) -> Any:
    return value * factor if isinstance(value, int | float) and not isinstance(value, bool) else value


def accuracy_section(law: Any, out: Path, options: ReportOptions, fe: Mapping[str, Any],
                     fe_costs: Mapping[str, float], fe_loop: tuple[Mapping[str, Any], str] | None = None) -> Section:
    """Run time against error: FE reference cost (asset wall times) and the force law's local gait in MuJoCo per
    time step and integrator (crawler.experiments.accuracy; `crawler accuracy` also runs the global gait), and
    `fe_loop`, (a benchmarks/fe_in_the_loop.py record, its source line), as the FE-in-the-loop row."""
    sec = Section("sim_accuracy", "Run time against error")
    gait = local_gait_for(law)
    if options.accuracy_period is not None:
        gait = gait.with_period(options.accuracy_period)
    study = AccuracyOptions(timesteps=tuple(options.timesteps), reference_timestep=options.reference_timestep)
    case = case_table(GaitCase("local", gait, {"law": law}), study)
    ref = case.references[0]
    fe_stride = fe["stride_mm"].get("local")
    sec.sources.append("this run: crawler.experiments.accuracy.case_table (one whole cycle of the "
                       f"{local_gait_label(law, gait)} per time step and integrator, against a converged small-step "
                       "Euler reference of the same contact time constant)")
    sec.sources += [f"FE cost: {k} wall time {v:.0f} s" for k, v in fe_costs.items()]
    sec.put("cycle_duration", case.period, "s")
    sec.put("reference_timestep", ref.run.timestep, "s")
    sec.put("reference_stride", 1e3 * abs(ref.run.stride), "mm")
    sec.put("reference_half_step_stride_change", ref.change[0])
    sec.put("reference_half_step_energy_change", ref.change[1])
    sec.put("reference_stride_rel_err_vs_fe", rel_err(1e3 * abs(ref.run.stride), fe_stride))
    rows, points = [], []
    for row in case.rows:
        run = row.run
        wall = case.period / run.sim_per_wall  # wall time per cycle of the physics (s)
        vs_fe = rel_err(1e3 * abs(run.stride), fe_stride) if math.isfinite(run.stride) else None
        rows.append([1e3 * run.timestep, run.integrator, 1e3 * run.contact_time_constant, 1e3 * abs(run.stride),
                     row.stride_error, row.energy_error, vs_fe, run.sim_per_wall, wall, run.note])
        if math.isfinite(wall):
            points.append({"label": f"{run.integrator} {1e3 * run.timestep:g} ms", "cost_s": wall,
                           "error": max(abs(row.stride_error), abs(row.energy_error))})
    if fe_loop is not None:
        sec.sources.append(fe_loop[1])
        rows.append(_fe_loop_row(sec, fe_loop[0], case.period))
    sec.data["tables"] = [{"columns": ["h (ms)", "integrator", "contact (ms)", "stride (mm)", "stride err vs reference",
                                       "energy err vs reference", "stride err vs FE", "sim s per wall s",
                                       "wall per cycle (s)", "note"],
                           "rows": rows}]
    for k, v in fe_costs.items():
        sec.put(f"fe_wall_{k}", v, "s")
    sec.notes.append("FE reference: the quasi-static FE computation of the switching (wall times read from the "
                     "assets) costs the time shown per cycle; its stride is the FE stride")
    sec.notes.append("wall per cycle: the physics alone (mj_step with the lattice callback), best of 3 replays; "
                     "error: the larger of the stride and energy errors")
    sec.figures.append(figs.cost_error_figure(out / "sim_accuracy.png", points, fe_costs,
                                              "wall time per gait cycle against the time-step error").name)
    if options.bench is not None:
        _bench_rows(sec, options.bench)
    return sec


def _fe_loop_row(sec: Section, record: Mapping[str, Any], period: float) -> list:
    """The table row of an FE-in-the-loop record (an FE solve of the lattice at every physics step of
    the robot's push stroke, against the law on the same stroke), and its numbers: the run's cost per
    simulated second and per cycle of `period` s at that cost, the compiled law's speed-up measured in
    the same run, and the law's errors against it (forces along the FE trajectory relative to the
    largest FE gradient; the stroke's stride and positive bellow work)."""
    fe_step_s, timestep = 1e-6 * record["fe_step_us"], record["timestep_s"]
    for key in ("fe_in_the_loop_speedup", "force_rms_rel", "force_max_rel", "stride_rel_err", "energy_rel_err"):
        sec.put(key if key.startswith("fe_in") else f"fe_in_the_loop_{key}", record[key])
    sec.put("fe_in_the_loop_steps", record["steps"])
    note = (f"FE in the loop: an FE solve ({record['fe_dofs']} DOFs) at every step of {record['steps']} steps of the "
            f"push stroke (shipped record); the compiled law is {record['fe_in_the_loop_speedup']:.3g}x faster, its "
            f"forces within {record['force_rms_rel']:.2%} RMS ({record['force_max_rel']:.2%} max), stroke stride "
            f"{record['stride_rel_err']:+.2%} and bellow work {record['energy_rel_err']:+.2%} of FE's")
    return [1e3 * timestep, "Euler, FE in the loop", None, None, None, None, None, timestep / fe_step_s,
            period * fe_step_s / timestep, note]


#: what the section takes from a `crawler bench --json` record: (key, label, unit)
BENCH_ROWS = (("bare_step_us", "bare mj_step", "us"), ("lattice_step_us", "mj_step with the compiled lattice", "us"),
              ("lattice_ratio", "lattice / bare step", ""), ("env_overhead_us", "env.step beyond its physics", "us"),
              ("sim_seconds_per_wall_second", "simulated s per wall s", ""),
              ("default_timestep_s", "default time step", "s"), ("fe_in_the_loop_speedup", "FE in the loop / law", ""))
BENCH_SWEEP_ROWS = (("parallel_efficiency", "sweep parallel efficiency (batched)", ""),
                    ("worker_start_s", "sweep worker start", "s"))


def _bench_rows(sec: Section, path: str) -> None:
    """The step costs, sweep figures and FE-in-the-loop speed-up of a saved bench record, as numbers
    (`bench_<key>`) and a table."""
    record = json.loads(Path(path).read_text())
    sec.sources.append(f"step costs: crawler bench --json ({path}; medians of {record.get('repeats', '?')} runs)")
    rows = []
    for source, keys in ((record, BENCH_ROWS), (record.get("sweep") or {}, BENCH_SWEEP_ROWS)):
        for key, label, unit in keys:
            value = source.get(key)
            sec.put(f"bench_{key}", value, unit)
            rows.append([label, value, unit])
    sec.data.setdefault("tables", []).append({"columns": ["speed (crawler bench)", "value", "unit"], "rows": rows})


