"""FE in the loop: the robot's push stroke with the lattice force from the FE model at every physics
step, against the same stroke with the reduced force law (what the law buys, and what it costs).

Both runs step the same scene (`CrawlerScene`, local gait, the shipped robot law's scene) on the
per-substep reference path (`CrawlerScene.step_reference`: lattice gradient -> qfrc_applied ->
mj_step), from the same state, under the same controls (the local gait's switch cycle: bottom pad
off, bellow ramped to its push force, held). Only the lattice gradient differs (the hysteretic
damping matrix takes the law's Hessian in both runs):

* law: `ForceLaw.evaluate` of the shipped law (numpy);
* FE: the `bonded` FE lattice of the law's design and mesh with eps, gamma and delta all
  controlled (the problem the law was sampled from), solved by Newton warm-started from the
  previous step's state, every other DOF relaxed; w and its gradient from the energy and the exact
  reactions (F_a, F_s, F_n), scaled as the law is (w = E / (mu L^2) per unit depth).

The FE state at the start is reached as the law's samples are (compression with the opening free
and the shear held, then the shear, then the opening), so it lies on the sheet the law was fitted
to. Reported: wall time per step of each run and of the compiled lattice callback on the same
commands (speed-ups in the same run), the law's gradient error along the FE trajectory (RMS and
max, relative to the largest FE gradient component), and the stroke's stride (bottom fixture
travel) and bellow work (positive and net) of both runs with their relative difference.

    python benchmarks/fe_in_the_loop.py [--steps N] [--json FILE]

It is slow by design: an FE solve per step (chord iterations on a tangent refactorized when they
stall; where Newton cannot take a step's control increment, the increment is halved), about 0.2-1.3
s per step on a 2-core machine. The default 750 steps of 2 ms (the shipped record,
assets/fe/in_the_loop/fe_in_the_loop.json, read by `crawler bench` and the report) are the 1 s bellow
ramp and 0.5 s of hold, which end while the snapped lattice still rings, so
the stroke's stride and work there measure how the snap's timing and ringing differ, not the
settled stroke. Measured with the shipped robot law (750 steps, 13,184 DOFs, 6.2 Newton iterations
per step on a loaded machine): FE 0.32 s per step, 7.8e4 times the compiled law step and 2.6e3 times
the law's reference path; the law's gradient along the FE trajectory within 0.03 % RMS, 0.08 % max
of the largest FE gradient; at the window's end stride -1.12 mm (law) against -1.47 mm (FE) and
positive bellow work 1.66 mJ against 1.68 mJ (the previous law, fitted without the rest curves:
0.07 % and 0.20 %, stride -0.69 against -1.54 mm, work 1.60 against 1.72 mJ). A longer window (1,500 steps) stops in the hold at
(eps, gamma, delta_bar) = (0.06, 0.073, -0.21): with all three reduced coordinates prescribed,
the FE lattice has no equilibrium on the sheet it follows there, even with the control increment
halved 8 times (a fold of the all-controlled lattice: its relaxed degrees of freedom snap), which a
potential of the three coordinates cannot represent.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.gaits.run import local_gait_for
from crawler.robot.law import LatticeLaw
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from fe_surrogate.continuation import ContinuationOptions, continuation
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw
from fe_surrogate.law.validation_spec import design_by_name, law_half_angle, law_model_spec
from fe_surrogate.numerics.newton import NewtonOptions, chord, newton
from fe_surrogate.studies.active import transfer

CONTROLS = ("u_a", "u_s", "delta")
MAX_HALVINGS = 8  # of a control increment Newton cannot take in one go (FELattice._solve)


class FELattice:
    """The law's FE lattice as a drop-in `evaluate(eps, gamma, delta_bar)` (module docstring)."""

    def __init__(self, law: ForceLaw, design: str = "robot"):
        spec = law_model_spec(law)
        self.model = design_by_name(design, spec).model(spec)
        half_angle = law_half_angle(law)
        self.bc = self.model.boundary(shear="controlled", opening="spread", opening_mode="control",
                                      half_angle_deg=half_angle)
        self._free_bc = self.model.boundary(shear="controlled", opening="spread", opening_mode="load",
                                            half_angle_deg=half_angle)
        g, mu = spec.geometry, spec.material.mu
        self.scale = np.array([g.height, g.height, 2.0 * g.r])  # mm per unit eps, gamma, delta_bar
        self.energy_scale = mu * g.width ** 2  # N per unit depth: w = E / (mu L^2)
        # the sampling's tolerance (law/sampling.py: newton_rtol x mu L): the law was fitted to such states
        self.newton = NewtonOptions(atol=1e-9 * mu * g.width, rtol=0.0, xtol=1e-9, max_iter=12, max_backtracks=4)
        self.q: np.ndarray | None = None
        self.controls: np.ndarray | None = None  # (u_a, u_s, delta) of self.q (mm)
        self._factorization = None  # of the tangent at a recent state, for chord iterations
        self.iterations = self.solves = self.factorizations = self.halvings = 0

    def _problem(self, controls: np.ndarray, parameter: str = "u_a"):
        state = LatticeState(dict(zip(CONTROLS, map(float, controls))))
        return self.model.problem(parameter, state, bc=self.bc), float(controls[CONTROLS.index(parameter)])

    def reach(self, eps: float, gamma: float, delta_bar: float) -> None:
        """The FE state at (eps, gamma, delta_bar) along the sampling route (module docstring)."""
        target = np.array([eps, gamma, delta_bar]) * self.scale
        free = self.model.problem("u_a", LatticeState({"u_a": 0.0, "u_s": 0.0}, {"F_n": 0.0}), bc=self._free_bc)
        branch = continuation(free, self.model.zero_state(self._free_bc), 0.0, self._line(0.0, target[0]))
        point = branch.points("target")[-1]
        problem, q, lam = transfer(free, point.x, point.lam, self.bc, "u_s")
        controls = np.array([problem.state.controls[c] for c in CONTROLS])
        for k, name in ((1, "u_s"), (2, "delta")):
            if abs(target[k] - controls[k]) > 1e-12:
                problem, lam = self._problem(controls, name)
                branch = continuation(problem, q, lam, self._line(lam, target[k]))
                q, controls[k] = branch.points("target")[-1].x, target[k]
        self.q = q
        self.evaluate(eps, gamma, delta_bar)

    def _line(self, lam0: float, lam1: float) -> ContinuationOptions:
        step = 0.02 if lam1 > lam0 else -0.02
        return ContinuationOptions(ds=step, ds_min=1e-7, ds_max=0.2, max_steps=400, lam_min=min(lam0, lam1),
                                   lam_max=max(lam0, lam1), targets=(float(lam1),), detect=False,
                                   stop_at_fold=True, newton=self.newton)

    def evaluate(self, eps, gamma, delta_bar):
        """(w, dw/deps, dw/dgamma, dw/ddelta_bar, outside=False) at one state, by an FE solve."""
        controls = np.array([eps, gamma, delta_bar], dtype=float) * self.scale
        problem, lam, x = self._solve(controls)
        u = problem.displacement(x, lam)
        asm, space = self.model.assembler, self.bc.space
        f = asm.internal_force(u)
        grad = np.array([space.reaction(c, f) for c in CONTROLS]) * self.scale / self.energy_scale
        return asm.energy(u) / self.energy_scale, grad[0], grad[1], grad[2], False

    def _solve(self, controls: np.ndarray, depth: int = 0):
        """(problem, lam, x) of the equilibrium at `controls` (mm), from the last one: chord iterations
        on the last tangent, else Newton; where Newton fails (a step across a snap moves the controls
        too far for it), the control increment is halved, up to MAX_HALVINGS times, and the halves
        solved in turn (a path in the controls from the last state)."""
        problem, lam = self._problem(controls)
        if self._factorization is not None:  # the controls moved little: the last tangent still serves
            result = chord(lambda x: problem.residual(x, lam), self.q, self._factorization.solve, self.newton,
                           max_iter=8)
            if result.converged:
                return self._accept(problem, lam, controls, result)

        def fun(x):
            r, jac, _ = problem.linearize(x, lam)
            return r, jac

        result = newton(fun, self.q, self.newton)
        if result.converged:
            self._factorization = result.step_factorization
            self.factorizations += 1
            return self._accept(problem, lam, controls, result)
        if self.controls is None or depth >= MAX_HALVINGS:
            eps, gamma, delta_bar = controls / self.scale
            raise RuntimeError(f"FE lattice: no equilibrium at (eps, gamma, delta_bar) = "
                               f"({eps:.6g}, {gamma:.6g}, {delta_bar:.6g}): {result.message}"
                               f"{f' (control increment halved {depth} times)' if depth else ''}")
        self.halvings += 1
        self._solve(0.5 * (self.controls + controls), depth + 1)
        return self._solve(controls, depth + 1)

    def _accept(self, problem, lam: float, controls: np.ndarray, result):
        self.q, self.controls = result.x, controls
        self.solves, self.iterations = self.solves + 1, self.iterations + result.iterations
        return problem, lam, result.x


@dataclass(frozen=True)
class LoopResult:
    """One stroke on the reference path (SI: m, J; times in wall seconds)."""

    steps: int
    wall_s: float
    stride_m: float
    bellow_work_positive_J: float
    bellow_work_net_J: float
    gradients: np.ndarray  # (steps, 3) lattice gradient used at each step (dimensionless)
    states: np.ndarray  # (steps, 3) reduced state at each step


def run_stroke(scene: CrawlerScene, table: np.ndarray, start: int, steps: int, evaluate) -> LoopResult:
    """`steps` reference-path steps of `table` from row `start` (the rows before it run on the law),
    with the lattice gradient from `evaluate`."""
    data = scene.make_data()
    model, bellow = scene.model, scene.actuators["bellow"]
    for ctrl in table[:start]:
        data.ctrl[:] = ctrl
        scene.step_reference(data)
    x0 = scene.qpos(data, "glide_bottom")
    law, seen = scene.law, []

    class Recording:  # the scene's law with the gradient taken from `evaluate` (and recorded)
        name = "FE in the loop"
        hessian = staticmethod(law.hessian)  # the hysteretic damping's, the law's in both runs

        @staticmethod
        def evaluate(eps, gamma, delta_bar):
            value = evaluate(float(eps), float(gamma), float(delta_bar))
            seen.append(((float(eps), float(gamma), float(delta_bar)), value[1:4]))
            return value

    positive = net = 0.0
    scene.law = Recording
    t0 = time.perf_counter()
    try:
        for ctrl in table[start:start + steps]:
            data.ctrl[:] = ctrl
            scene.step_reference(data)
            power = float(data.actuator_force[bellow] * data.actuator_velocity[bellow]) * model.opt.timestep
            positive, net = positive + max(power, 0.0), net + power
    finally:
        scene.law = law
    wall = time.perf_counter() - t0
    return LoopResult(steps, wall, scene.qpos(data, "glide_bottom") - x0, positive, net,
                      np.array([g for _, g in seen]), np.array([s for s, _ in seen]))


def compiled_step_us(scene: CrawlerScene, table: np.ndarray, steps: int) -> float:
    """Wall time per step of the same commands with the compiled lattice callback (us)."""
    data = scene.make_data()
    with scene.lattice():
        t0 = time.perf_counter()
        for ctrl in table[:steps]:
            data.ctrl[:] = ctrl
            mujoco.mj_step(scene.model, data)
    return 1e6 * (time.perf_counter() - t0) / steps


def _rel(a: float, b: float) -> float:
    return (a - b) / abs(b) if b else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=750, help="physics steps of the stroke run with FE (>= 1)")
    parser.add_argument("--json", default=None, help="write the record here")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be >= 1")
    law_file = ASSETS_DIR / "force_law_robot.json"
    force_law = ForceLaw.load(law_file)
    law = LatticeLaw.from_force_law(force_law, name="force_law_robot")
    params = SceneParams(gait="local")
    scene = CrawlerScene(params, law)
    gait = local_gait_for(law, params.robot.lattice)
    data = scene.make_data()
    phases = switch_cycle(gait.push_force, gait.pull_force, gait.bellow_hold, gait.bellow_ramp, gait.pad_time)
    table = control_table(scene.actuator_names, data.ctrl.copy(), phases, scene.model.opt.timestep)
    start = int(round(gait.pad_time / scene.model.opt.timestep))  # the bellow starts after the pad swap
    steps = min(args.steps, len(table) - start)

    fe = FELattice(force_law)
    t0 = time.perf_counter()
    fe.reach(*scene.reduced(scene.make_data()))
    reach_s = time.perf_counter() - t0
    fe_run = run_stroke(scene, table, start, steps, fe.evaluate)
    law_run = run_stroke(scene, table, start, steps, lambda *x: force_law.evaluate(*x))
    compiled_us = compiled_step_us(scene, table, len(table))

    law_at_fe = np.array([force_law.evaluate(*s)[1:4] for s in fe_run.states])
    scale = float(np.abs(fe_run.gradients).max())
    err = np.abs(law_at_fe - fe_run.gradients) / scale
    fe_us, law_us = 1e6 * fe_run.wall_s / steps, 1e6 * law_run.wall_s / steps
    record = {
        "law": str(law_file.relative_to(ASSETS_DIR.parent)), "steps": steps,
        "timestep_s": scene.model.opt.timestep, "stroke_s": steps * scene.model.opt.timestep,
        "fe_dofs": int(fe.model.mesh.n_dofs), "fe_newton_iterations_per_step": fe.iterations / steps,
        "fe_factorizations": fe.factorizations, "fe_increment_halvings": fe.halvings,
        "fe_reach_s": reach_s, "fe_step_us": fe_us, "law_reference_step_us": law_us,
        "compiled_step_us": compiled_us,
        "fe_in_the_loop_speedup": fe_us / compiled_us, "fe_in_the_loop_speedup_vs_reference": fe_us / law_us,
        "force_rms_rel": float(np.sqrt(np.mean(err ** 2))), "force_max_rel": float(err.max()),
        "stride_fe_mm": 1e3 * fe_run.stride_m, "stride_law_mm": 1e3 * law_run.stride_m,
        "stride_rel_err": _rel(law_run.stride_m, fe_run.stride_m),
        "energy_fe_J": fe_run.bellow_work_positive_J, "energy_law_J": law_run.bellow_work_positive_J,
        "energy_rel_err": _rel(law_run.bellow_work_positive_J, fe_run.bellow_work_positive_J),
        "energy_net_fe_J": fe_run.bellow_work_net_J, "energy_net_law_J": law_run.bellow_work_net_J,
    }
    rows = [("FE in the loop", fe_us, fe_us / compiled_us), ("law, reference path", law_us, law_us / compiled_us),
            ("law, compiled callback", compiled_us, 1.0)]
    print(f"push stroke: {steps} steps of {scene.model.opt.timestep * 1e3:g} ms; FE {record['fe_dofs']} DOFs, "
          f"{record['fe_newton_iterations_per_step']:.2f} iterations and "
          f"{fe.factorizations / steps:.2f} factorizations per step, {fe.halvings} control increments halved")
    for name, us, ratio in rows:
        print(f"  {name:24s} {us:12.1f} us/step  {ratio:10.1f}x compiled")
    print(f"  law vs FE along the FE trajectory: gradient RMS {record['force_rms_rel']:.2%}, "
          f"max {record['force_max_rel']:.2%} of the largest FE gradient")
    print(f"  stride  FE {record['stride_fe_mm']:.4f} mm, law {record['stride_law_mm']:.4f} mm "
          f"({record['stride_rel_err']:+.2%})")
    print(f"  bellow work (positive) FE {record['energy_fe_J'] * 1e3:.4f} mJ, law {record['energy_law_J'] * 1e3:.4f} mJ "
          f"({record['energy_rel_err']:+.2%})")
    if args.json:
        Path(args.json).write_text(json.dumps(record, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
