"""Step cost of the lattice as a MuJoCo engine plugin against the compiled mjcb_passive callback.

Usage: ``PYTHONPATH=. python benchmarks/plugin_vs_callback.py [--nstep N] [--repeats R] [--rollouts K] [--json FILE]``

On the shipped robot (local gait, `assets/force_law_robot.json`, default SceneParams), in one
run and interleaved so that the machine's load hits every variant alike:

* per physics step (µs), the bellow/pad switching cycle of `crawler experiments bench` fed in
  chunks of 20 steps (``mj_step(m, d, 20)``, as an env step does): bare MuJoCo (no lattice,
  bellow off), the compiled callback (`CrawlerScene.lattice()`), the plugin (its own model, no
  callback installed); the ratios callback/bare, plugin/bare and plugin/callback;
* `mujoco.rollout` throughput (physics steps per second) of K rollouts of N steps with the
  plugin and with the callback, in 1 and in 2 threads, and the parallel efficiency
  t(1 thread) / (2 t(2 threads)).

Each time is the median of R repeats (wall clock: the rollouts run in threads).
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import rollout

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.law import LatticeLaw
from crawler.robot.params import SceneParams
from crawler.robot.plugin.model import plugin_model
from crawler.robot.scene import CrawlerScene
from fe_surrogate.law.force_law import ASSETS_DIR

CHUNK = 20  # physics steps per mj_step call (the env's frame_skip)
FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS


def median_times(variants: dict, repeats: int) -> dict:
    """Median wall time (s) of each zero-argument callable, run interleaved `repeats` times."""
    times = {name: [] for name in variants}
    for _ in range(repeats):
        for name, run in variants.items():
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    return {name: statistics.median(t) for name, t in times.items()}


def stepping(model, reset, commands):
    """A run of `commands` (one row per CHUNK steps) on a fresh data of `model`."""
    data = mujoco.MjData(model)

    def run():
        reset(model, data)
        for ctrl in commands:
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, CHUNK)

    return run


def rollouts(model, threads: int, state0, controls, installed=None):
    """`mujoco.rollout` of every row of `controls` from `state0` in `threads` threads (optionally in a context)."""
    datas = [mujoco.MjData(model) for _ in range(threads)]
    states = np.stack([state0] * len(controls))

    def run():
        if installed is None:
            rollout.rollout(model, datas, states, controls)
        else:
            with installed():
                rollout.rollout(model, datas, states, controls)

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nstep", type=int, default=20_000, help="physics steps per timed run (multiple of 20)")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--rollouts", type=int, default=8, help="rollouts per threaded run")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures to this file")
    args = parser.parse_args()
    if args.nstep < CHUNK or args.nstep % CHUNK or args.repeats < 1 or args.rollouts < 2:
        parser.error("--nstep must be a positive multiple of 20, --repeats >= 1, --rollouts >= 2")

    scene = CrawlerScene(SceneParams(), LatticeLaw.load(ASSETS_DIR / "force_law_robot.json"))
    plugin = plugin_model(scene)
    home = scene.model.key("home").id
    h = scene.model.opt.timestep
    start = scene.make_data()
    cycle = control_table(scene.actuator_names, start.ctrl.copy(), switch_cycle(6.0, 6.0), h)
    per_step = np.resize(cycle, (args.nstep, scene.model.nu))
    commands = per_step[::CHUNK]
    bare_commands = commands.copy()
    bare_commands[:, scene.actuators["bellow"]] = 0.0  # without the lattice the bellow would blow the hole open

    def reset(model, data):
        mujoco.mj_resetDataKeyframe(model, data, home)

    def with_callback(run):
        def wrapped():
            with scene.lattice():
                run()

        return wrapped

    steps = median_times({
        "bare": stepping(scene.model, reset, bare_commands),
        "callback": with_callback(stepping(scene.model, reset, commands)),
        "plugin": stepping(plugin, reset, commands),
    }, args.repeats)
    us = {name: 1e6 * t / args.nstep for name, t in steps.items()}

    state0 = np.zeros(mujoco.mj_stateSize(scene.model, FULL))
    mujoco.mj_getState(scene.model, start, state0, FULL)
    controls = np.stack([per_step] * args.rollouts)
    threaded = median_times({
        ("plugin", 1): rollouts(plugin, 1, state0, controls),
        ("plugin", 2): rollouts(plugin, 2, state0, controls),
        ("callback", 1): rollouts(scene.model, 1, state0, controls, scene.lattice),
        ("callback", 2): rollouts(scene.model, 2, state0, controls, scene.lattice),
    }, args.repeats)
    total = args.rollouts * args.nstep
    throughput = {f"{name}_{n}_thread_steps_per_s": total / t for (name, n), t in threaded.items()}
    efficiency = {f"{name}_parallel_efficiency": threaded[(name, 1)] / (2.0 * threaded[(name, 2)])
                  for name in ("plugin", "callback")}

    figures = {
        "law": scene.law.name, "timestep_s": h, "nstep": args.nstep, "repeats": args.repeats, "rollouts": args.rollouts,
        "bare_step_us": us["bare"], "callback_step_us": us["callback"], "plugin_step_us": us["plugin"],
        "callback_over_bare": us["callback"] / us["bare"], "plugin_over_bare": us["plugin"] / us["bare"],
        "plugin_over_callback": us["plugin"] / us["callback"],
        **throughput, **efficiency,
    }
    width = max(len(k) for k in figures)
    for key, value in figures.items():
        print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float) else f"{key:<{width}}  {value}")
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")


if __name__ == "__main__":
    main()
