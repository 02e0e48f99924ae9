"""The lattice side of the FE sampling: one model under the all-controlled BC, the spine and the
line sweeps (`fe_surrogate.law.sampling`).

Every sample is a row of `COLUMNS`: the state (eps, gamma, delta_bar), w and its gradient
(the groups of the `fe_surrogate` package docstring), its stability and where it was reached.
"""
from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from fe_surrogate.continuation import Branch, ContinuationOptions, continuation
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.sampling.options import SamplingOptions
from fe_surrogate.numerics.newton import NewtonOptions
from fe_surrogate.studies.active import restrict, transfer
from fe_surrogate.studies.design import Design
from fe_surrogate.studies.landscape import work_energy_mismatch

Log = Callable[[str], None]
COLUMNS = ("eps", "gamma", "delta_bar", "w", "grad", "stable", "n_negative", "on_grid", "line")


class Sampler:
    """One model with the all-controlled BC and the line-sweep machinery."""

    def __init__(self, spec: ModelSpec, design: Design, options: SamplingOptions):
        if spec.bc != "bonded":
            raise ValueError(f"the force law is sampled under bonded BCs, got spec.bc = {spec.bc!r}")
        self.spec, self.design, self.options = spec, design, options
        self.model = design.model(spec)
        self.symmetric = design.is_mirror_symmetric()  # mirror-symmetric subspace for the spine
        self.bc = self.model.boundary(shear="controlled", opening="spread", opening_mode="control",
                                      half_angle_deg=options.half_angle_deg)
        g, mu = spec.geometry, spec.material.mu
        self.H, self.two_r = g.height, 2.0 * g.r
        self.energy_scale = mu * g.width ** 2  # N (per unit depth): w = E / (mu L^2)
        self.newton = NewtonOptions(atol=options.newton_rtol * mu * g.width, rtol=0.0, xtol=1e-9,
                                    max_iter=12, max_backtracks=4)
        self.control_scale = {"u_a": self.H, "u_s": self.H, "delta": self.two_r}  # mm per unit eps, gamma, dbar

    def problem(self, parameter: str, controls: dict) -> LatticeProblem:
        return self.model.problem(parameter, LatticeState(dict(controls)), bc=self.bc)

    def line_options(self, lam0: float, lam_end: float, targets) -> ContinuationOptions:
        o = self.options
        lo, hi = min(lam0, lam_end), max(lam0, lam_end)
        return ContinuationOptions(ds=o.ds if lam_end > lam0 else -o.ds, ds_min=1e-6, ds_max=o.ds_max,
                                   max_steps=o.max_steps, lam_min=lo, lam_max=hi,
                                   targets=tuple(float(t) for t in targets if lo <= t <= hi),
                                   detect=False, stop_at_fold=True, newton=self.newton)

    def sweep(self, parameter: str, controls: dict, q0: np.ndarray, lam_end: float, targets) -> tuple[Branch, LatticeProblem]:
        """Continuation in one control from (q0, controls[parameter]) towards lam_end."""
        problem = self.problem(parameter, controls)
        lam0 = float(controls[parameter])
        if lam_end == lam0:
            raise ValueError(f"empty sweep of {parameter} at {lam0}")
        return continuation(problem, q0, lam0, self.line_options(lam0, lam_end, targets)), problem

    def record(self, branch: Branch, problem: LatticeProblem, line: int, targets) -> dict[str, np.ndarray]:
        """Sample columns of every point of a branch before contact."""
        touching = np.flatnonzero(branch.monitor["contact_gap"] <= 0.0)
        keep = np.arange(touching[0] if touching.size else len(branch))
        state, w = np.empty((keep.size, 3)), np.empty(keep.size)
        grad = np.empty((keep.size, 3))
        for k in keep:
            controls = problem.state_at(branch.lam[k]).controls
            state[k], w[k], grad[k] = self.reduced(problem.displacement(branch.x[k], branch.lam[k]), controls)
        eps, gamma, dbar = state.T
        nneg = branch.n_negative[keep]
        return {"eps": eps, "gamma": gamma, "delta_bar": dbar, "w": w, "grad": grad,
                "stable": nneg == 0, "n_negative": nneg.astype(np.int64),
                "on_grid": np.isin(branch.lam[keep], np.asarray(list(targets), dtype=float)),
                "line": np.full(keep.size, line, dtype=np.int64)}

    def reduced(self, u: np.ndarray, controls: dict) -> tuple[np.ndarray, float, np.ndarray]:
        """The sample of a displacement u (mm) with the all-controlled BC's controls (mm): the
        state (eps, gamma, delta_bar), w = E/(mu L^2) and its gradient (dw/deps, dw/dgamma,
        dw/ddelta_bar) from the exact reactions of the three controls."""
        asm, space = self.model.assembler, self.bc.space
        f = asm.internal_force(u)
        state = np.array([controls["u_a"] / self.H, controls["u_s"] / self.H, controls["delta"] / self.two_r])
        grad = np.array([space.reaction(c, f) * self.control_scale[c] / self.energy_scale
                         for c in ("u_a", "u_s", "delta")])
        return state, float(asm.energy(u) / self.energy_scale), grad

    def line_summary(self, branch: Branch, problem: LatticeProblem) -> dict:
        """Folds, stability changes, stop reason and work-energy mismatch of a line."""
        dlam = np.diff(branch.lam)
        dlam = dlam[dlam != 0]
        folds = int(np.sum(np.sign(dlam[1:]) != np.sign(dlam[:-1]))) if dlam.size > 1 else 0
        changes = int(np.sum(np.diff(branch.n_negative) != 0))
        mismatch = None
        if folds == 0 and len(branch) >= 4:
            asm, space = self.model.assembler, self.bc.space
            force = np.array([space.reaction(problem.parameter, asm.internal_force(problem.displacement(x, lam)))
                              for x, lam in zip(branch.x, branch.lam)])
            mismatch = work_energy_mismatch(branch, force)
        return {"points": len(branch), "stop": branch.stop_reason, "folds": folds,
                "stability_changes": changes, "work_energy_rel_mismatch": mismatch}


def spine(sampler: Sampler, log: Log) -> list[tuple[dict, np.ndarray]]:
    """Fundamental states at the grid strains, moved to the all-controlled BC: (controls, u) each."""
    model, H = sampler.model, sampler.H
    free_bc = model.boundary(shear="controlled", opening="spread", opening_mode="load",
                             half_angle_deg=sampler.options.half_angle_deg)
    eps = sampler.options.eps_grid
    problem = model.problem("u_a", LatticeState({"u_a": 0.0, "u_s": 0.0}, {"F_n": 0.0}), bc=free_bc,
                            symmetric=sampler.symmetric)
    opts = ContinuationOptions(ds=sampler.options.ds, ds_min=1e-6, ds_max=sampler.options.ds_max,
                               max_steps=sampler.options.max_steps, lam_min=0.0, lam_max=eps[-1] * H,
                               targets=tuple(eps[1:] * H), detect=False, newton=sampler.newton)
    t0 = time.perf_counter()
    branch = continuation(problem, model.zero_state(free_bc), 0.0, opts)
    log(f"[spine] fundamental path: {len(branch)} points, stopped: {branch.stop_reason} "
        f"({time.perf_counter() - t0:.1f} s)")
    seeds = [({"u_a": 0.0, "u_s": 0.0, "delta": 0.0}, np.zeros(model.mesh.n_dofs))]
    hits = {round(p.lam / H, 9): p for p in branch.points("target")}
    for e in eps[1:]:
        p = hits.get(round(float(e), 9))
        if p is None:
            log(f"[spine] eps = {e:.4g} not reached (stopped: {branch.stop_reason}); no lines there")
            break
        dst, q, lam = transfer(problem, p.x, p.lam, sampler.bc, "delta")
        residual = np.linalg.norm(dst.residual(q, lam))
        if residual > sampler.newton.atol:
            raise RuntimeError(f"spine state at eps = {e:g} is not an equilibrium of the all-controlled BC "
                               f"(residual {residual:.3g} N/mm)")
        seeds.append((dict(dst.state.controls), dst.displacement(q, lam)))
    return seeds


def grid_route(sampler: Sampler, controls: dict, u: np.ndarray, target: dict) -> tuple[np.ndarray, bool]:
    """The all-controlled state at the controls ``target`` (mm) reached from a spine state
    (controls, u) along the grid's own route: the shear swept first, then the opening, each
    line stopping at its first fold. Returns the displacement where the route ends and whether
    it reached ``target``."""
    x = restrict(sampler.bc, u, controls)
    reached, problem, lam = True, None, 0.0
    for parameter in ("u_s", "delta"):
        if not reached or target[parameter] == controls[parameter]:
            continue
        branch, problem = sampler.sweep(parameter, controls, x, target[parameter], ())
        x, lam, reached = branch.x[-1], branch.lam[-1], branch.lam[-1] == target[parameter]
        controls = {**controls, parameter: target[parameter]}
    if problem is None:
        problem, lam = sampler.problem("delta", controls), controls["delta"]
    return problem.displacement(x, lam), bool(reached)


def signed_gamma_grid(options: SamplingOptions, both_ways: bool) -> np.ndarray:
    """The gamma values of the grid (ascending), mirrored to negative gamma if both_ways."""
    grid = options.gamma_grid
    return np.concatenate([-grid[:0:-1], grid]) if both_ways else grid


def line_task(sampler: Sampler, index: int, parameter: str, controls: dict, u: np.ndarray,
               ends: Sequence[float], targets: np.ndarray, keep_seeds: bool) -> dict:
    """Task: sweep one control from one state to each of `ends` (first line up, then down).

    Returns the samples of every line (the start state once), the line
    summaries and, if keep_seeds, the states at the grid targets: per target
    index the hit with the fewest negative eigenvalues (the first among equals).
    """
    q0 = restrict(sampler.bc, u, controls)
    start = float(controls[parameter])
    columns, lines, seeds = [], [], {}
    for end in ends:
        if end == start:
            continue
        branch, problem = sampler.sweep(parameter, controls, q0, end, targets)
        rec = sampler.record(branch, problem, index, targets)
        if columns and len(columns[0]["w"]):  # the start state is already the first sample
            rec = {k: v[1:] for k, v in rec.items()}
        columns.append(rec)
        lines.append({"direction": "up" if end > start else "down", "samples": int(len(rec["w"])),
                      **sampler.line_summary(branch, problem)})
        for p in branch.points("target") if keep_seeds else ():
            k = int(np.argmin(np.abs(targets - p.lam)))
            n = int(branch.n_negative[p.index])
            rank = n if n >= 0 else 10**6
            if k not in seeds or rank < seeds[k][0]:
                seeds[k] = (rank, n, problem.displacement(p.x, p.lam))
    result = {"columns": concat_columns(columns), "lines": lines}
    if keep_seeds:
        keys = sorted(seeds)
        result.update(seed_index=np.array(keys, dtype=np.int64),
                      seed_n_negative=np.array([seeds[k][1] for k in keys], dtype=np.int64),
                      seed_u=np.array([seeds[k][2] for k in keys]).reshape(len(keys), -1))
    return result


def concat_columns(columns: list[dict]) -> dict[str, np.ndarray]:
    """The sample columns of several lines, one after the other (empty columns for none)."""
    if not columns:
        return {k: np.empty((0, 3) if k == "grad" else 0) for k in COLUMNS}
    return {k: np.concatenate([c[k] for c in columns]) for k in COLUMNS}


def shear_segment(sampler: Sampler, controls: dict, u: np.ndarray, gamma: float) -> tuple[dict, dict, np.ndarray]:
    """A refinement line's start: the shear swept from a gamma line's seed (controls, u) on to
    `gamma` at fixed eps and delta. Returns (summary, controls, u) at the end; the summary holds
    the seed's controls and w (for the loading-sheet check), the line summary, and ``usable``: the
    segment reached `gamma` without a fold and ends stable (else no opening line is run); the
    caller adds ``parent``, the grid strain index."""
    q0 = restrict(sampler.bc, u, controls)
    end = gamma * sampler.H
    branch, problem = sampler.sweep("u_s", controls, q0, end, (end,))
    summary = sampler.line_summary(branch, problem)
    reached = bool(np.isclose(branch.lam[-1], end, rtol=0.0, atol=1e-12 * sampler.H))
    summary.update(seed_controls={k: float(v) for k, v in controls.items()}, seed_gamma=controls["u_s"] / sampler.H,
                   gamma=float(gamma),
                   seed_w=float(sampler.model.assembler.energy(u) / sampler.energy_scale), reached=reached,
                   usable=reached and summary["folds"] == 0 and int(branch.n_negative[-1]) == 0)
    return summary, {**controls, "u_s": end}, problem.displacement(branch.x[-1], branch.lam[-1])
