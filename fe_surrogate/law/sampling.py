"""FE sampling of the reduced potential w(eps, gamma, delta_bar) (docs/physics.md).

Boundary conditions: `bonded`, with u_a, u_s and the spread opening delta
(pair over +-half_angle_deg arcs, the robot's bellow) all controlled; every
other DOF relaxes. At each sample (all per unit depth; mm, N/mm, N = J/m):

    w = E / (mu L^2),  dw/deps = F_a H / (mu L^2),  dw/dgamma = F_s H / (mu L^2),
    dw/ddelta_bar = F_n 2r / (mu L^2),

with eps = u_a/H, gamma = u_s/H, delta_bar = delta/(2r) and F_a, F_s, F_n the
exact reactions dE/du_a, dE/du_s, dE/ddelta (`ReducedSpace.reaction`).
``stable``: the reduced tangent with the three controls fixed has no
negative eigenvalue (inertia of its factorization).

How samples are reached (continuation only, never cold starts):

1. spine: the fundamental path, compression u_a from 0 with u_s = 0 and the
   opening free (F_n = 0), in the mirror-symmetric subspace when the design
   is mirror-symmetric (`Design.is_mirror_symmetric`), landing on the
   grid values eps_i; each state is moved to the all-controlled BC (the full
   nodal u mapped into its reduced space; residual checked there);
2. gamma lines (one task per eps_i): gamma swept from 0 at the spine's own
   opening delta_f(eps_i) up to gamma_max (and down to -gamma_max unless the
   design is mirror-symmetric, whose law is even in gamma), landing on the
   grid values gamma_j; where a line folds and hits a grid value several
   times, the hit with the fewest negative eigenvalues seeds the next stage;
3. delta lines (one task per (eps_i, gamma_j)): delta swept from there up to
   delta_max and down to delta_min, landing on the grid values delta_k;
4. refinement lines (`SamplingOptions.refine_gamma`, `refine_eps`; one task
   per (eps_i, gamma)): from the gamma line's seed at the grid shear next to
   gamma towards 0, the shear swept on to gamma (the same gamma line, so the
   same sheet), then a delta line as in 3. Where the landscape folds between
   two grid shears (the robot's return switch lies between gamma = 0.10 and
   0.15 at eps = 0.06) the grid's opening lines do not pin the potential's
   curvature; refinement lines add opening lines there without touching the
   grid's chunks.

Shear first, then the opening: this is the route on which the sheared rest
states of the robot's design lie on the sampled sheet. Opening the hole at
gamma = 0 first passes internal snaps of the all-controlled lattice (folds of
the delta line), after which the shear lines start on sheets the free
lattice never visits: its sheared rest state was missed by 21 % in gamma.

Every accepted continuation point is a sample (grid points are flagged
``on_grid``); points past contact of hole walls are dropped and end the line.
Per line: folds (reversals of the swept control: the constrained problem has
several sheets there), stability changes and the work-energy mismatch
|int F dc - Delta E| / max|E| (docs/physics.md) are recorded.

The loading sheet (`loading_sheet`): where a line folds, it comes back over
controls it has swept on another sheet, and the samples of different sheets at
the same (eps, gamma, delta_bar) disagree (a smooth potential cannot fit both).
Lines therefore end at their first fold (`ContinuationOptions.stop_at_fold`),
only their stable samples before it are returned (`loading_path`), and delta
lines whose seed is not one of those are dropped. Across strains, the opening
lines of one shear keep only the opening range the line at the next lower
strain kept (`_compression_continuity`, when
`SamplingOptions.compression_continuity`): past a lower line's fold the states
are reached only around the fold's cusp, where the reduced stiffness diverges.
The number of stable samples dropped is in the diagnostics.

Sheet check (`branch_checks`): the free-shear equilibria of the landscape
(sheared branch, isolated symmetric branch) are moved to the all-controlled
BC and reached again from the spine along the grid's own route (gamma, then
delta); the relative displacement difference says whether they lie on the
sampled sheet.

Resumable and parallel: each line task writes one chunk (.npz with a JSON
header, no pickles) into the sample folder; a rerun loads finished chunks
and runs only the missing ones, on a process pool (`SamplingOptions.workers`).
"""
from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from fe_surrogate.studies.active import n_negative, restrict, transfer
from fe_surrogate.continuation import Branch, ContinuationOptions, continuation
from fe_surrogate.studies.design import Design
from fe_surrogate.law.fit import ForceSamples
from fe_surrogate.studies.landscape import check_path_resolution, LandscapeOptions, Tracer, find_symmetric_state, first_critical_point, trace_fundamental, \
    trace_sheared, work_energy_mismatch
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.numerics.newton import NewtonOptions

Log = Callable[[str], None]
CHUNK_TAG = "crawler-law-sample-chunk"
CHUNK_VERSION = 2  # 2: gamma lines from the spine, then delta lines; per-line sample counts
PLAN_FILE = "plan.json"
_COLUMNS = ("eps", "gamma", "delta_bar", "w", "grad", "stable", "n_negative", "on_grid", "line")
# Same sheet: the state reached from the spine matches the branch state to this relative |du|.
_SAME_SHEET_RTOL = 1e-6
_TASKS_PER_WORKER = 8




# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class SamplingOptions:
    """The sample grid and the continuation settings.

    eps_max, n_eps: compression grid eps_i = linspace(0, eps_max, n_eps).
    delta_bar_range, n_delta: opening grid delta_bar_k = linspace(lo, hi, n_delta)
        (delta/(2r); negative closes the central hole).
    gamma_max, n_gamma: shear grid gamma_j = linspace(0, gamma_max, n_gamma)
        (mirrored to negative gamma unless the design is mirror-symmetric).
    refine_gamma, refine_eps: extra opening lines (refinement): at every grid
        strain eps_i in the closed range refine_eps = (lo, hi), one more
        opening line at each signed shear in refine_gamma (values off the
        grid, |gamma| < gamma_max); empty: none. For a region the grid leaves
        coarse, e.g. the robot's switching cycle (`module docstring`).
    compression_continuity: keep, across strains, only the opening range the
        line of the same shear at the next lower strain kept
        (`_compression_continuity`; a selection of the samples, not of the lines run).
    half_angle_deg: half angle of the spread opening (deg).
    ds, ds_max: arclength steps (RMS nodal displacement change, mm).
    newton_rtol: corrector residual tolerance relative to mu L (N/mm).
    max_steps: per line.
    workers: processes of the pool (1: run in this process).
    """

    eps_max: float = 0.12
    n_eps: int = 13
    delta_bar_range: tuple[float, float] = (-0.7, 0.3)
    n_delta: int = 11
    gamma_max: float = 0.35
    n_gamma: int = 8
    half_angle_deg: float = 15.0
    ds: float = 0.05
    ds_max: float = 0.6
    newton_rtol: float = 1e-9
    max_steps: int = 400
    refine_gamma: tuple[float, ...] = ()
    refine_eps: tuple[float, float] = (0.0, 0.0)
    compression_continuity: bool = False
    workers: int = field(default_factory=lambda: max(1, min(2, os.cpu_count() or 1)))

    def __post_init__(self):
        if not 0 < self.eps_max < 0.3:
            raise ValueError(f"eps_max must lie in (0, 0.3), got {self.eps_max}")
        for name in ("n_eps", "n_delta", "n_gamma"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 2):
                raise ValueError(f"{name} must be an int >= 2, got {v!r}")
        lo, hi = (float(v) for v in self.delta_bar_range)
        if not (-1.0 < lo < hi < 1.0):
            raise ValueError(f"delta_bar_range must satisfy -1 < lo < hi < 1, got {self.delta_bar_range}")
        object.__setattr__(self, "delta_bar_range", (lo, hi))
        if not 0 < self.gamma_max < 1:
            raise ValueError(f"gamma_max must lie in (0, 1), got {self.gamma_max}")
        if not 0 < self.half_angle_deg < 90:
            raise ValueError(f"half_angle_deg must lie in (0, 90), got {self.half_angle_deg}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)
        refine = tuple(float(g) for g in self.refine_gamma)
        grid = np.concatenate([-self.gamma_grid, self.gamma_grid])
        for g in refine:
            if not (math.isfinite(g) and abs(g) < self.gamma_max) or np.any(np.isclose(grid, g, rtol=0, atol=1e-9)):
                raise ValueError(f"refine_gamma values must be off the gamma grid inside (-gamma_max, gamma_max) "
                                 f"= (-{self.gamma_max}, {self.gamma_max}), got {g}")
        if len({round(g, 5) for g in refine}) != len(refine):
            raise ValueError(f"refine_gamma values must be distinct to 1e-5, got {self.refine_gamma}")
        lo, hi = (float(v) for v in self.refine_eps)
        if not 0.0 <= lo <= hi <= self.eps_max:
            raise ValueError(f"refine_eps must satisfy 0 <= lo <= hi <= eps_max = {self.eps_max}, got {self.refine_eps}")
        object.__setattr__(self, "refine_gamma", refine)
        object.__setattr__(self, "refine_eps", (lo, hi))
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ValueError(f"workers must be an int >= 1, got {self.workers!r}")

    @property
    def eps_grid(self) -> np.ndarray:
        return np.linspace(0.0, self.eps_max, self.n_eps)

    @property
    def delta_bar_grid(self) -> np.ndarray:
        return np.linspace(*self.delta_bar_range, self.n_delta)

    @property
    def gamma_grid(self) -> np.ndarray:
        return np.linspace(0.0, self.gamma_max, self.n_gamma)

    def plan(self) -> dict:
        """What the grid's samples depend on (workers and the refinement excluded: refinement
        lines can be added to a sample folder later; each records its own controls; nor the
        compression continuity, a selection of the samples run)."""
        d = asdict(self)
        for key in ("workers", "refine_gamma", "refine_eps", "compression_continuity"):
            d.pop(key)
        return d

    def refine_lines(self) -> dict[int, tuple[int, float]]:
        """Every refinement line, task index -> (grid strain index i, gamma). The index is
        `refine_index(i, gamma)`, so a line keeps its chunk when the refinement grows."""
        lo, hi = self.refine_eps
        rows = [i for i, e in enumerate(self.eps_grid) if lo - 1e-12 <= e <= hi + 1e-12]
        return {refine_index(i, g): (i, g) for i in rows for g in self.refine_gamma}


_REFINE_ROW = 1_000_000  # refine_index = grid strain index * _REFINE_ROW + the shear's code


def refine_index(i: int, gamma: float) -> int:
    """The task index of the refinement line at grid strain i and shear gamma (|gamma| < 1, to 1e-5)."""
    return i * _REFINE_ROW + int(round((gamma + 1.0) * 1e5))


def _refine_column_row(index: int) -> tuple[int, int]:
    """(shear code, grid strain index) of a refinement task index (`refine_index`)."""
    return index % _REFINE_ROW, index // _REFINE_ROW


# --------------------------------------------------------------------------- the lattice side


class _Sampler:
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
        asm, space = self.model.assembler, self.bc.space
        touching = np.flatnonzero(branch.monitor["contact_gap"] <= 0.0)
        keep = np.arange(touching[0] if touching.size else len(branch))
        eps, gamma, dbar, w = (np.empty(keep.size) for _ in range(4))
        grad = np.empty((keep.size, 3))
        for k in keep:
            controls = problem.state_at(branch.lam[k]).controls
            u = problem.displacement(branch.x[k], branch.lam[k])
            f = asm.internal_force(u)
            eps[k], gamma[k] = controls["u_a"] / self.H, controls["u_s"] / self.H
            dbar[k] = controls["delta"] / self.two_r
            w[k] = asm.energy(u) / self.energy_scale
            grad[k] = [space.reaction(c, f) * self.control_scale[c] / self.energy_scale
                       for c in ("u_a", "u_s", "delta")]
        nneg = branch.n_negative[keep]
        return {"eps": eps, "gamma": gamma, "delta_bar": dbar, "w": w, "grad": grad,
                "stable": nneg == 0, "n_negative": nneg.astype(np.int64),
                "on_grid": np.isin(branch.lam[keep], np.asarray(list(targets), dtype=float)),
                "line": np.full(keep.size, line, dtype=np.int64)}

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


# --------------------------------------------------------------------------- stages


def spine(sampler: _Sampler, log: Log) -> list[tuple[dict, np.ndarray]]:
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


def _signed_gamma_grid(options: SamplingOptions, both_ways: bool) -> np.ndarray:
    """The gamma values of the grid (ascending), mirrored to negative gamma if both_ways."""
    grid = options.gamma_grid
    return np.concatenate([-grid[:0:-1], grid]) if both_ways else grid


def _line_task(sampler: _Sampler, index: int, parameter: str, controls: dict, u: np.ndarray,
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
    result = {"columns": _concat(columns), "lines": lines}
    if keep_seeds:
        keys = sorted(seeds)
        result.update(seed_index=np.array(keys, dtype=np.int64),
                      seed_n_negative=np.array([seeds[k][1] for k in keys], dtype=np.int64),
                      seed_u=np.array([seeds[k][2] for k in keys]).reshape(len(keys), -1))
    return result


def _concat(columns: list[dict]) -> dict[str, np.ndarray]:
    if not columns:
        return {k: np.empty((0, 3) if k == "grad" else 0) for k in _COLUMNS}
    return {k: np.concatenate([c[k] for c in columns]) for k in _COLUMNS}


# --------------------------------------------------------------------------- worker processes

_WORKER: dict = {}


def _init_worker(spec: ModelSpec, design: Design, options: SamplingOptions) -> None:
    _WORKER["sampler"] = _Sampler(spec, design, options)


def _run_task(kind: str, index: int, controls: dict, u: np.ndarray, both_ways: bool,
              gamma: float | None = None) -> tuple[str, int, dict, float]:
    """kind "gamma": gamma lines from a spine state (seeds kept); "delta": delta lines from a gamma
    seed; "refine": from a gamma seed, shear on to `gamma` (`_shear_segment`), then delta lines."""
    t0 = time.perf_counter()
    sampler = _WORKER["sampler"]
    o = sampler.options
    if kind == "gamma":
        targets = _signed_gamma_grid(o, both_ways) * sampler.H
        ends = (targets[-1], targets[0]) if both_ways else (targets[-1],)
        result = _line_task(sampler, index, "u_s", controls, u, ends, targets, keep_seeds=True)
    else:
        segment = None
        if kind == "refine":
            segment, controls, u = _shear_segment(sampler, controls, u, gamma)
            segment["parent"] = o.refine_lines()[index][0]
        targets = o.delta_bar_grid * sampler.two_r
        result = (_line_task(sampler, index, "delta", controls, u, (targets[-1], targets[0]), targets,
                             keep_seeds=False) if segment is None or segment["usable"]
                  else {"columns": _concat([]), "lines": []})
        if segment is not None:
            result["segment"] = segment
    return kind, index, result, time.perf_counter() - t0


def _shear_segment(sampler: _Sampler, controls: dict, u: np.ndarray, gamma: float) -> tuple[dict, dict, np.ndarray]:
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


# --------------------------------------------------------------------------- chunks


def _chunk_path(folder: Path, kind: str, index: int) -> Path:
    return folder / f"{kind}_{index:05d}.npz"


def _write_chunk(path: Path, kind: str, index: int, result: dict, seconds: float) -> None:
    header = {"format": CHUNK_TAG, "version": CHUNK_VERSION, "kind": kind, "index": index,
              "lines": result["lines"], "seconds": seconds}
    if "segment" in result:
        header["segment"] = result["segment"]
    arrays = {f"col_{k}": v for k, v in result["columns"].items()}
    arrays.update({k: result[k] for k in ("seed_index", "seed_n_negative", "seed_u") if k in result})
    tmp = path.with_suffix(".tmp.npz")
    with tmp.open("wb") as handle:
        np.savez(handle, header=np.array(json.dumps(header, allow_nan=False)), **arrays)
    tmp.replace(path)  # atomic: a killed run leaves no half-written chunk


def _read_chunk(path: Path) -> tuple[dict, dict]:
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            if header.get("format") != CHUNK_TAG or header.get("version") != CHUNK_VERSION:
                raise ValueError(f"format {header.get('format')!r} version {header.get('version')!r}")
            result = {"columns": {k: data[f"col_{k}"] for k in _COLUMNS}, "lines": header["lines"],
                      "seconds": float(header["seconds"])}
            if "segment" in header:
                result["segment"] = header["segment"]
            for k in ("seed_index", "seed_n_negative", "seed_u"):
                if k in data.files:
                    result[k] = data[k]
    except Exception as exc:
        raise ValueError(f"{path}: invalid sample chunk ({exc}); delete it to recompute") from exc
    return header, result


def _check_plan(folder: Path, plan: dict) -> None:
    path = folder / PLAN_FILE
    plan = json.loads(json.dumps(plan, allow_nan=False))  # as it reads back (tuples become lists)
    if path.exists():
        old = json.loads(path.read_text())
        if old != plan:
            raise ValueError(f"{folder} holds samples of another plan (model, design or grid differ); "
                             f"use another folder or delete it")
    else:
        folder.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(plan, indent=1, allow_nan=False))


# --------------------------------------------------------------------------- driver


def sample(spec: ModelSpec, design: Design, options: SamplingOptions, folder: str | Path, *,
           log: Log = print) -> ForceSamples:
    """Sample the design's reduced potential into folder (resumable) and return all samples.

    Samples are dimensionless (see the module docstring); metadata holds the
    model, design, grid, per-line diagnostics and the branch sheet checks.
    """
    folder = Path(folder)
    t_start = time.perf_counter()
    sampler = _Sampler(spec, design, options)
    symmetric = sampler.symmetric
    plan = {"model": sampler.model.describe(), "design": design.describe(), "sampling": options.plan(),
            "mirror_symmetric": symmetric, "bc": "bonded; u_a, u_s, delta (spread opening) controlled",
            "route": "spine (free opening), then gamma lines, then delta lines; lines end at their first fold"}
    _check_plan(folder, plan)
    log(f"sampling {design.name}: {sampler.model.mesh.n_dofs} DOFs, grid {options.n_eps} eps x "
        f"{options.n_delta} delta x {options.n_gamma} gamma ({'gamma >= 0, mirror-symmetric' if symmetric else 'both signs'}),"
        f" {options.workers} worker(s), folder {folder}")

    seeds = spine(sampler, log)
    both_ways = not symmetric
    gamma_tasks = [("gamma", i, c, u, both_ways) for i, (c, u) in enumerate(seeds)]
    gamma_results = _run_stage("gamma lines", gamma_tasks, folder, spec, design, options, log)

    gammas = _signed_gamma_grid(options, both_ways)
    delta_tasks = []
    for i, (controls, _) in enumerate(seeds):
        res = gamma_results[i]
        for j, u in zip(res["seed_index"], res["seed_u"]):
            c = {**controls, "u_s": float(gammas[j] * sampler.H)}
            delta_tasks.append(("delta", i * gammas.size + int(j), c, u, both_ways))
    delta_results = _run_stage("delta lines", delta_tasks, folder, spec, design, options, log)
    refine_tasks = _refine_tasks(options, seeds, gamma_results, gammas, sampler.H, both_ways, log)
    refine_results = _run_stage("refinement lines", refine_tasks, folder, spec, design, options, log)

    stages = (gamma_results, delta_results, refine_results)
    results = [r[i] for r in stages for i in sorted(r)]  # run-order independent
    cols = _concat([r["columns"] for r in results])
    sheet = loading_sheet(gamma_results, delta_results, gammas.size, refine_results,
                          compression_continuity=options.compression_continuity)
    on_path = np.concatenate([mask for masks in sheet for _, mask in sorted(masks.items())])
    diagnostics = _diagnostics(gamma_results, [*delta_results.values(), *refine_results.values()], cols)
    diagnostics["refinement_lines"] = {"tasks": len(refine_results),
                                       "usable": sum(bool(r["segment"]["usable"]) for r in refine_results.values())}
    off_sheet = cols["stable"] & ~on_path
    diagnostics["stable_samples_off_the_loading_sheet"] = int(off_sheet.sum())
    cols = {k: v[~off_sheet] for k, v in cols.items()}
    log(f"sampling done: {len(cols['w'])} samples ({int(cols['stable'].sum())} stable on the loading sheet, "
        f"{diagnostics['stable_samples_off_the_loading_sheet']} stable ones of other sheets dropped, "
        f"{int(cols['on_grid'].sum())} on the grid) in {time.perf_counter() - t_start:.1f} s this run")
    metadata = {**plan, "diagnostics": diagnostics}
    return ForceSamples(cols["eps"], cols["gamma"], cols["delta_bar"], cols["w"], cols["grad"],
                        cols["stable"].astype(bool), metadata)


def _refine_tasks(options: SamplingOptions, seeds: list, gamma_results: dict, gammas: np.ndarray, H: float,
                  both_ways: bool, log: Log) -> list[tuple]:
    """Refinement tasks ("refine", index, controls, u, both_ways, gamma): each starts from its gamma
    line's seed at the grid shear nearest `gamma` on its side of 0 (|grid| <= |gamma|)."""
    tasks = []
    for index, (i, g) in options.refine_lines().items():
        side = np.flatnonzero((np.abs(gammas) <= abs(g)) & (gammas * g >= 0.0))
        res = gamma_results.get(i)
        j = int(side[np.argmax(np.abs(gammas[side]))]) if side.size else -1
        hit = np.flatnonzero(res["seed_index"] == j) if res is not None and j >= 0 else np.empty(0, dtype=int)
        if not hit.size:
            log(f"[refinement lines] no seed for gamma = {g:g} at eps = {options.eps_grid[i]:g}: line skipped")
            continue
        controls = {**seeds[i][0], "u_s": float(gammas[j] * H)}
        tasks.append(("refine", index, controls, res["seed_u"][hit[0]], both_ways, g))
    return tasks


def _chunk_matches(task: tuple, result: dict) -> bool:
    """Whether a finished chunk is this task's: always for grid lines (their plan is checked);
    a refinement chunk records the shear it swept from and to (the refinement may change)."""
    if task[0] != "refine":
        return True
    seg = result.get("segment", {})
    seed = seg.get("seed_controls", {})
    return seg.get("gamma") == task[5] and all(seed.get(k) == task[2][k] for k in ("u_a", "u_s", "delta"))


def _run_stage(name: str, tasks: list, folder: Path, spec, design, options, log: Log) -> dict[int, dict]:
    """Run line tasks (kind, index, controls, u, both_ways[, gamma]), reusing finished chunks."""
    results: dict[int, dict] = {}
    todo = []
    for task in tasks:
        path = _chunk_path(folder, task[0], task[1])
        found = _read_chunk(path)[1] if path.exists() else None
        if found is not None and _chunk_matches(task, found):
            results[task[1]] = found
        else:
            todo.append(task)
    log(f"[{name}] {len(tasks)} tasks, {len(tasks) - len(todo)} already done")
    if not todo:
        return results
    t0 = time.perf_counter()
    done, n_samples = 0, 0

    def finished(kind, index, result, seconds):
        nonlocal done, n_samples
        _write_chunk(_chunk_path(folder, kind, index), kind, index, result, seconds)
        results[index] = {**result, "seconds": seconds}
        done += 1
        n_samples += len(result["columns"]["w"])
        elapsed = time.perf_counter() - t0
        eta = elapsed / done * (len(todo) - done)
        log(f"[{name}] {done}/{len(todo)} (task {index}: {len(result['columns']['w'])} samples, {seconds:.1f} s)"
            f"  {n_samples} samples, {elapsed:.0f} s elapsed, ~{eta:.0f} s left")

    failed: list[str] = []

    def failure(task, exc):
        failed.append(f"{task[0]} task {task[1]}: {type(exc).__name__}: {exc}")
        log(f"[{name}] FAILED {failed[-1]}")

    if options.workers == 1:
        _init_worker(spec, design, options)
        for task in todo:
            try:
                result = _run_task(*task)
            except (RuntimeError, ValueError, np.linalg.LinAlgError) as exc:
                failure(task, exc)
                continue
            finished(*result)
    else:
        # A fresh pool for every batch of lines: a worker's memory grows with the lines it has run
        # (to ~7 GB after ~40 lines). (`max_tasks_per_child` deadlocks in Python 3.11 when workers retire.)
        batch = options.workers * _TASKS_PER_WORKER
        for start in range(0, len(todo), batch):
            with ProcessPoolExecutor(max_workers=options.workers, initializer=_init_worker,
                                     initargs=(spec, design, options)) as pool:
                futures = {pool.submit(_run_task, *task): task for task in todo[start:start + batch]}
                for fut in as_completed(futures):
                    try:
                        result = fut.result()
                    except Exception as exc:  # a worker's failure must not lose the other lines
                        failure(futures[fut], exc)
                        continue
                    finished(*result)
    if failed:
        raise RuntimeError(f"[{name}] {len(failed)} of {len(todo)} line tasks failed (finished ones are saved in "
                           f"{folder}; a rerun retries only the failed ones):\n  " + "\n  ".join(failed))
    return results


def _diagnostics(seed_results: dict, line_results: list[dict], cols: dict) -> dict:
    everything = (*seed_results.values(), *line_results)
    lines = [ln for r in everything for ln in r["lines"]]
    seconds = float(sum(r["seconds"] for r in everything))
    mism = [ln["work_energy_rel_mismatch"] for ln in lines if ln["work_energy_rel_mismatch"] is not None]
    folded = [ln for ln in lines if ln["folds"] > 0]
    unstable_seeds = sum(int(np.sum(r["seed_n_negative"] != 0)) for r in seed_results.values())
    stops = {}
    for ln in lines:
        stops[ln["stop"]] = stops.get(ln["stop"], 0) + 1
    return {"n_lines": len(lines), "n_samples": int(len(cols["w"])), "n_stable": int(cols["stable"].sum()),
            "n_on_grid": int(cols["on_grid"].sum()), "lines_with_folds": len(folded),
            "lines_with_stability_changes": sum(1 for ln in lines if ln["stability_changes"] > 0),
            "unstable_delta_line_seeds": unstable_seeds,
            "work_energy_rel_mismatch_max": max(mism) if mism else None, "stop_reasons": stops,
            "task_seconds": seconds,
            "task_seconds_per_sample": seconds / max(len(cols["w"]), 1)}


# --------------------------------------------------------------------------- the loading sheet


def loading_path(values: np.ndarray, stable: np.ndarray, increasing: bool) -> np.ndarray:
    """Which points of one swept line lie on the sheet connected to its start.

    values: the swept control along the line, in continuation order; stable:
    the stability flags. A point is kept if it is stable and comes before the
    line's first fold (the first step against the sweep direction,
    `increasing`). Past a fold the line is on another sheet of the
    all-controlled lattice: a slowly loaded lattice snaps there, and its
    states overlap controls already swept with other energies and reactions,
    which no single smooth potential can fit.
    """
    v = np.asarray(values, dtype=float) * (1.0 if increasing else -1.0)
    back = np.flatnonzero(np.diff(v) < 0)
    keep = np.array(stable, dtype=bool)
    keep[back[0] + 1 if back.size else v.size:] = False
    return keep


def _task_loading_path(kind: str, result: dict) -> np.ndarray:
    """`loading_path` of each line of one task (lines stored in order, first up, then down)."""
    cols = result["columns"]
    axis = "gamma" if kind == "gamma" else "delta_bar"
    keep = np.zeros(len(cols["w"]), dtype=bool)
    start = 0
    for line in result["lines"]:
        part = slice(start, start + line["samples"])
        keep[part] = loading_path(cols[axis][part], cols["stable"][part], line["direction"] == "up")
        start = part.stop
    return keep


def loading_sheet(gamma_results: dict, delta_results: dict, n_gamma_signed: int,
                  refine_results: dict | None = None, compression_continuity: bool = False) -> tuple[dict, ...]:
    """Masks (per task index) of the samples on the loading sheet of the spine:
    (gamma lines, delta lines[, refinement lines]).

    Gamma lines keep their loading paths (`loading_path`); a delta line keeps
    its loading paths only if its seed, its first sample, is a sample on the
    loading path of its gamma line (a seed of another sheet, or an unstable
    one, starts the whole line off the sheet). A refinement line likewise,
    with its gamma line's seed it sheared on from, and only if that shear
    segment was usable (no fold, stable end: `_shear_segment`). With compression_continuity,
    the opening lines then keep only what `_compression_continuity` allows.
    """
    gamma_masks = {i: _task_loading_path("gamma", r) for i, r in gamma_results.items()}

    def seeded(parent: int, gamma: float, w: float) -> bool:
        if parent not in gamma_results:
            return False
        g = gamma_results[parent]["columns"]
        return bool(np.any(gamma_masks[parent] & np.isclose(g["gamma"], gamma, rtol=0.0, atol=1e-12)
                           & np.isclose(g["w"], w, rtol=1e-9, atol=1e-15)))

    delta_masks = {}
    for index, r in delta_results.items():
        cols, keep = r["columns"], _task_loading_path("delta", r)
        ok = len(cols["w"]) and seeded(index // n_gamma_signed, cols["gamma"][0], cols["w"][0])
        delta_masks[index] = keep if ok else np.zeros_like(keep)
    if compression_continuity:
        _compression_continuity(delta_results, delta_masks, lambda index: (index % n_gamma_signed, index // n_gamma_signed))
    if refine_results is None:
        return gamma_masks, delta_masks
    refine_masks = {}
    for index, r in refine_results.items():
        seg, keep = r["segment"], _task_loading_path("delta", r)
        ok = seg["usable"] and seeded(seg["parent"], seg["seed_gamma"], seg["seed_w"])
        refine_masks[index] = keep if ok else np.zeros_like(keep)
    if compression_continuity:
        _compression_continuity(refine_results, refine_masks, _refine_column_row)
    return gamma_masks, delta_masks, refine_masks


def _compression_continuity(results: dict, masks: dict, column_row: Callable[[int], tuple[int, int]]) -> None:
    """Restrict, in place, the kept samples of the opening lines of one shear (a column) to the opening range
    that the column's line at the next lower strain kept (rows in increasing strain; a row without kept
    samples does not restrict). ``column_row(task index) -> (column, row)``.

    Where the line at a lower strain folds before an opening value (an internal snap of the
    all-controlled lattice), the states at that opening on the lines of higher strains are reached only
    around the fold's cusp, and across the fold line the reduced stiffness diverges: a smooth
    potential fitted over both sides bends wrongly far from it (measured on the baseline: the
    held-out dw/deps error up to 5 % of the force scale at strains 0.05 to 0.07 below the folds
    of the lines at 0.08 and 0.09). Those states leave the law's data and so its validity domain.
    """
    columns: dict[int, list[tuple[int, int]]] = {}
    for index in results:
        column, row = column_row(index)
        columns.setdefault(column, []).append((row, index))
    for rows in columns.values():
        lo, hi = -math.inf, math.inf
        for _, index in sorted(rows):
            opening, keep = results[index]["columns"]["delta_bar"], masks[index]
            keep &= (opening >= lo - 1e-12) & (opening <= hi + 1e-12)
            if keep.any():
                lo, hi = max(lo, float(opening[keep].min())), min(hi, float(opening[keep].max()))


# --------------------------------------------------------------------------- sheet checks


def branch_checks(spec: ModelSpec, design: Design, options: SamplingOptions, eps_values: Sequence[float], *,
                  log: Log = print) -> list[dict]:
    """Are the landscape's free-shear states on the sampled sheet? (module docstring)

    For each eps in eps_values (grid strains): the positive sheared state
    (bonded, free shear, free opening) and the isolated symmetric state (if
    the homotopy finds it) are moved to the all-controlled BC and reached
    from the spine by the grid's route. Returns one record per state.
    """
    sampler = _Sampler(spec, design, options)
    model, H, two_r = sampler.model, sampler.H, sampler.two_r
    eps_values = sorted(float(e) for e in eps_values)
    lopts = LandscapeOptions(eps_max=options.eps_max, sheared_samples=tuple(eps_values),
                             symmetric_samples=tuple(eps_values), homotopy_eps=eps_values[-1],
                             ds=2 * options.ds, ds_max=options.ds_max, newton_rtol=options.newton_rtol)
    tracer = Tracer(model, lopts, lambda s: None)
    fundamental, fproblem = trace_fundamental(tracer)
    states = []  # (name, problem, q, lam)
    crit = [p for p in fundamental.special_points if p.kind == "bp"]
    if crit:
        sheared = trace_sheared(tracer, fproblem, first_critical_point(fundamental))["sheared_pos"]
        sproblem = fproblem.with_parameter("u_a", fproblem.state, symmetric=False)
        states += [("sheared", sproblem, p.x, p.lam) for p in sheared.points("target")]
    load_bc = model.boundary(opening="point", opening_mode="load")
    load_problem = model.problem("u_a", LatticeState({"u_a": 0.0}, {"F_n": 0.0}), bc=load_bc, symmetric=True)
    try:
        q, _ = find_symmetric_state(tracer, fundamental, load_problem)
        sym = load_problem.with_parameter("u_a", LatticeState({"u_a": eps_values[-1] * H}, {"F_n": 0.0}))
        states.append(("symmetric", sym, q, eps_values[-1] * H))
    except RuntimeError as exc:
        log(f"[sheet check] no isolated symmetric state: {exc}")
    seeds = {round(c["u_a"] / H, 9): (c, u) for c, u in spine(sampler, lambda s: None)}
    records = []
    for name, problem, q, lam in states:
        dst, q_t, lam_t = transfer(problem, q, lam, sampler.bc, "delta")
        target = dict(dst.state.controls)
        u_t = dst.displacement(q_t, lam_t)
        key = round(target["u_a"] / H, 9)
        if key not in seeds:
            continue
        controls, u0 = seeds[key]
        x = restrict(sampler.bc, u0, controls)
        reached, p, lam = True, None, 0.0
        for parameter in ("u_s", "delta"):  # the grid's route
            if not reached or target[parameter] == controls[parameter]:
                continue
            b, p = sampler.sweep(parameter, controls, x, target[parameter], ())
            x, lam, reached = b.x[-1], b.lam[-1], b.lam[-1] == target[parameter]
            controls = {**controls, parameter: target[parameter]}
        if p is None:
            p, lam = sampler.problem("delta", controls), controls["delta"]
        u = p.displacement(x, lam)
        rel = float(np.linalg.norm(u - u_t) / np.linalg.norm(u_t))
        rec = {"state": name, "eps": target["u_a"] / H, "gamma": target["u_s"] / H,
               "delta_bar": target["delta"] / two_r, "n_negative_all_controlled": n_negative(dst, q_t, lam_t),
               "reached": bool(reached), "rel_displacement_difference": rel,
               "same_sheet": bool(reached and rel < _SAME_SHEET_RTOL)}
        log(f"[sheet check] {name} at eps = {rec['eps']:.4g} (gamma = {rec['gamma']:.4f}, "
            f"delta_bar = {rec['delta_bar']:.4f}, n_negative = {rec['n_negative_all_controlled']}): "
            f"{'same sheet' if rec['same_sheet'] else 'OTHER SHEET'} (|du|/|u| = {rel:.2g})")
        records.append(rec)
    return records
