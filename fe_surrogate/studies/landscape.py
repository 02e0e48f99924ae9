"""The bifurcation landscape of a lattice under compression (docs/physics.md).

Procedure (`run_landscape`):

1. fundamental path: compression u_a from 0 to eps_max H inside the
   mirror-symmetric subspace (so it cannot drift onto a sheared branch), with
   the stability (inertia) of the full tangent; its first critical point is
   B1, classified by the symmetry of its critical mode;
2. both half-branches born at B1 (branch switching), traced to eps_max or
   contact;
3. the isolated symmetric branch, by homotopy (docs/physics.md): a closing
   force pair on the central hole is applied, the lattice compressed to
   eps_h, the pair released; if that lands back on the fundamental path the
   pair is made stronger, and deflated Newton from the fundamental state is
   the last resort. The branch is traced from there both ways; its change of
   stability is B2.

Every point is an equilibrium of the full FE model; sample values at the
requested strains are landed on exactly by the continuation (targets).
Critical points are detected everywhere but pinpointed only where the
landscape reports them, where a branch gains or loses stability (B1, B2;
``ContinuationOptions.pinpoint = "stability"``).

Stages 1 + 2 and 3 are independent but for the check that the homotopy's
state is off the fundamental path: `run_landscape` runs them in two worker
processes (``workers``), each with a model of its own, and traces the
symmetric branch before that check (discarded if it fails); the results do
not depend on ``workers``.
"""
from __future__ import annotations

import multiprocessing
import queue
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.interpolate import CubicSpline

from fe_surrogate.continuation import Branch, ContinuationOptions, continuation, find_solutions, switch_branch
from fe_surrogate.studies.figures import bifurcation_diagram, deformed_shapes
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.numerics.linalg import factorize
from fe_surrogate.numerics.newton import NewtonOptions

Log = Callable[[str], None]

# The landscape reports critical points only where stability changes (B1, B2):
# only those are pinpointed; the others are detected and bracketed.
REPORTED = "stability"


def check_path_resolution(ds: float, ds_max: float, newton_rtol: float, max_steps: int,
                          min_steps: int = 10) -> None:
    """The checks every tracing procedure's options share (ValueError on bad input):
    0 < ds <= ds_max, newton_rtol > 0, max_steps an int >= min_steps."""
    if not 0 < ds <= ds_max:
        raise ValueError(f"need 0 < ds <= ds_max, got {ds}, {ds_max}")
    if not newton_rtol > 0:
        raise ValueError(f"newton_rtol must be > 0, got {newton_rtol}")
    if not (isinstance(max_steps, int) and max_steps >= min_steps):
        raise ValueError(f"max_steps must be an int >= {min_steps}, got {max_steps!r}")


@dataclass(frozen=True)
class LandscapeOptions:
    """What to compute and how finely.

    eps_max: end of every path (compression u_a/H).
    sheared_samples, symmetric_samples: strains at which branch values are reported.
    homotopy_eps: compression at which the homotopy's closing pair is released.
    homotopy_pairs: closing-pair magnitudes tried in turn, as F_n/(mu L).
    ds, ds_max: arclength steps, as RMS nodal displacement (mm) per step.
    newton_rtol: corrector residual tolerance relative to the force scale mu L (N/mm).
    max_steps: per branch.
    """

    eps_max: float = 0.1
    sheared_samples: tuple[float, ...] = (0.06, 0.08, 0.0814, 0.1)
    symmetric_samples: tuple[float, ...] = (0.0502, 0.0814, 0.1)
    homotopy_eps: float = 0.08
    homotopy_pairs: tuple[float, ...] = (0.02, 0.05, 0.1, 0.2)
    ds: float = 0.1
    ds_max: float = 0.4
    newton_rtol: float = 1e-9
    max_steps: int = 300

    def __post_init__(self):
        if not 0 < self.eps_max < 0.5:
            raise ValueError(f"eps_max must be in (0, 0.5), got {self.eps_max}")
        for name in ("sheared_samples", "symmetric_samples"):
            vals = getattr(self, name)
            if any(not 0 < v <= self.eps_max for v in vals):
                raise ValueError(f"{name} must lie in (0, eps_max], got {vals}")
        if not 0 < self.homotopy_eps <= self.eps_max:
            raise ValueError(f"homotopy_eps must lie in (0, eps_max], got {self.homotopy_eps}")
        if not self.homotopy_pairs or any(p <= 0 for p in self.homotopy_pairs):
            raise ValueError(f"homotopy_pairs must be positive, got {self.homotopy_pairs}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)


class Tracer:
    """Continuation of one model with shared options, progress and bookkeeping.

    cpu: CPU time (s, this process) of every path traced, by name.
    """

    def __init__(self, model: LatticeModel, options: LandscapeOptions, log: Log):
        self.model = model
        self.options = options
        self.log = log
        self.cpu: dict[str, float] = {}
        H = model.height
        force_scale = model.spec.material.mu * model.width
        self.base = ContinuationOptions(
            ds=options.ds, ds_min=1e-6, ds_max=options.ds_max, max_steps=options.max_steps,
            lam_min=0.0, lam_max=options.eps_max * H,
            newton=NewtonOptions(atol=options.newton_rtol * force_scale, rtol=0.0, xtol=1e-9,
                                 max_iter=12, max_backtracks=4))

    def options_for(self, **kw) -> ContinuationOptions:
        return replace(self.base, **kw)

    def trace(self, name: str, problem: LatticeProblem, x0: np.ndarray, lam0: float,
              options: ContinuationOptions) -> Branch:
        t0 = time.perf_counter(), time.process_time()
        branch = continuation(problem, x0, lam0, options, callback=self._progress(name, problem))
        self._done(name, branch, t0)
        return branch

    def switch(self, name: str, problem: LatticeProblem, point, options) -> tuple[Branch, Branch]:
        t0 = time.perf_counter(), time.process_time()
        a, b = switch_branch(problem, point, options, callback=self._progress(name, problem))
        self._done(name, a, t0)
        return a, b

    def _progress(self, name: str, problem: LatticeProblem):
        def callback(info):
            m = info["monitor"]
            self.log(f"  [{name}] step {info['step']:3d}  eps={m.get('eps', np.nan):.5f}  "
                     f"{problem.parameter}={info['lam']:+.5g}  unstable modes={info['n_negative']}  "
                     f"newton={info['iterations']}")
        return callback

    def _done(self, name: str, branch: Branch, t0: tuple[float, float]) -> None:
        wall, cpu = time.perf_counter() - t0[0], time.process_time() - t0[1]
        self.cpu[name] = self.cpu.get(name, 0.0) + cpu
        self.log(f"[{name}] {len(branch)} points, stopped: {branch.stop_reason} "
                 f"({wall:.1f} s, CPU {cpu:.1f} s)")


# -- read-outs ---------------------------------------------------------------------------

COLUMNS = ("eps", "sigma", "gamma", "energy", "delta", "hole_closure_mm", "F_n", "contact_gap")


def branch_table(branch: Branch) -> dict[str, np.ndarray]:
    """Column arrays of a branch: monitor read-outs plus lam, n_negative, stable."""
    table = {k: np.asarray(branch.monitor[k]) for k in COLUMNS}
    table.update(lam=branch.lam, n_negative=branch.n_negative, stable=branch.stable)
    return table


def point_record(problem: LatticeProblem, x: np.ndarray, lam: float, n_negative: int) -> dict:
    r = problem.readouts(x, lam)
    return {**{k: float(r[k]) for k in ("eps", "sigma", "gamma", "hole_closure_mm", "energy")},
            "n_negative": int(n_negative), "stable": bool(n_negative == 0)}


def samples_at(branch: Branch, problem: LatticeProblem, eps_values, height: float,
               rows: slice | None = None) -> dict[str, dict]:
    """Target points of the branch at the requested strains (first hit within rows)."""
    out = {}
    lo, hi = (0, len(branch)) if rows is None else (rows.start or 0, rows.stop or len(branch))
    for eps in eps_values:
        hits = [p for p in branch.points("target")
                if lo <= p.index < hi and abs(p.lam - eps * height) <= 1e-9 * height]
        if hits:
            p = hits[0]
            out[f"{eps:g}"] = point_record(problem, p.x, p.lam, branch.n_negative[p.index])
    return out


def contact_eps(branch: Branch) -> float | None:
    """Strain at which hole walls would touch (linear in the gap), None if they do not."""
    if branch.stop_reason != "contact":
        return None
    g, e = branch.monitor["contact_gap"], branch.monitor["eps"]
    k = int(np.argmax(g <= 0.0)) if np.any(g <= 0.0) else len(g) - 1
    if k == 0:
        return float(e[0])
    return float(e[k - 1] + (e[k] - e[k - 1]) * g[k - 1] / (g[k - 1] - g[k]))


def work_energy_mismatch(branch: Branch, force_column: np.ndarray) -> float | None:
    """|int F du - Delta E| / max|E| along a branch monotonic in its parameter (docs/physics.md)."""
    lam, energy = branch.lam, branch.monitor["energy"]
    order = np.argsort(lam)
    lam, f, energy = lam[order], force_column[order], energy[order]
    if len(lam) < 4 or np.any(np.diff(lam) <= 0):
        return None
    work = CubicSpline(lam, f).integrate(lam[0], lam[-1])
    return float(abs(work - (energy[-1] - energy[0])) / max(np.abs(energy).max(), 1e-300))


# -- the three stages ----------------------------------------------------------------------

def fundamental_problem(model: LatticeModel) -> LatticeProblem:
    """Compression u_a inside the mirror-symmetric subspace."""
    return model.problem("u_a", LatticeState({"u_a": 0.0}), symmetric=True)


def sheared_problem(model: LatticeModel) -> LatticeProblem:
    """Compression u_a, unrestricted (the sheared branches)."""
    return fundamental_problem(model).with_parameter("u_a", LatticeState({"u_a": 0.0}), symmetric=False)


def symmetric_problems(model: LatticeModel, u_h: float) -> tuple[LatticeProblem, LatticeProblem]:
    """(load problem of the homotopy's closing pair, compression at F_n = 0 from u_a = u_h),
    both inside the mirror-symmetric subspace."""
    load_bc = model.boundary(opening="point", opening_mode="load")
    load_problem = model.problem("u_a", LatticeState({"u_a": 0.0}, {"F_n": 0.0}), bc=load_bc,
                                 symmetric=True)
    return load_problem, load_problem.with_parameter("u_a", LatticeState({"u_a": u_h}, {"F_n": 0.0}))


def trace_fundamental(tracer: Tracer, pinpoint: str = "all") -> tuple[Branch, LatticeProblem]:
    """The fundamental path with targets at every sample strain; pinpoint: see `ContinuationOptions`."""
    model, opts = tracer.model, tracer.options
    H = model.height
    targets = sorted(set(opts.sheared_samples) | set(opts.symmetric_samples) | {opts.homotopy_eps})
    problem = fundamental_problem(model)
    branch = tracer.trace("fundamental", problem, model.zero_state(), 0.0,
                          tracer.options_for(targets=tuple(e * H for e in targets), pinpoint=pinpoint))
    return branch, problem


def first_critical_point(branch: Branch):
    crit = [p for p in branch.special_points if p.kind in ("bp", "fold")]
    if not crit:
        raise RuntimeError(
            f"no critical point on the fundamental path up to eps = {branch.monitor['eps'][-1]:.4f} "
            f"(stopped: {branch.stop_reason})")
    if not crit[0].pinpointed:
        raise RuntimeError(f"the first critical point (near lam = {crit[0].lam:.6g}) was not pinpointed: "
                           "trace with pinpoint 'all' or 'stability'")
    return crit[0]


def trace_sheared(tracer: Tracer, problem: LatticeProblem, b1, pinpoint: str = "all") -> dict[str, Branch]:
    H = tracer.model.height
    free = problem.with_parameter("u_a", problem.state, symmetric=False)
    opts = tracer.options_for(targets=tuple(e * H for e in tracer.options.sheared_samples), pinpoint=pinpoint)
    a, b = tracer.switch("sheared", free, b1, opts)
    # name the halves by the sign of their shear
    if np.nanmean(a.monitor["gamma"][1:]) < 0:
        a, b = b, a
    return {"sheared_pos": a, "sheared_neg": b}


def _released_state(tracer: Tracer, load_problem: LatticeProblem, pair: float) -> np.ndarray | None:
    """Homotopy: closing pair at eps = 0, compress to homotopy_eps, release. None on failure."""
    model, opts = tracer.model, tracer.options
    H, u_h = model.height, opts.homotopy_eps * model.height
    F = pair * model.spec.material.mu * model.width  # N/mm
    wide = dict(lam_min=-np.inf, lam_max=np.inf, targets=())
    try:
        close = tracer.trace(f"homotopy {pair:g}: close", load_problem.with_parameter(
            "F_n", LatticeState({"u_a": 0.0}, {"F_n": 0.0})), model.zero_state(), 0.0,
            tracer.options_for(**{**wide, "lam_min": -F}, ds=-tracer.options.ds))
        if close.lam[-1] != -F:
            return None
        comp = tracer.trace(f"homotopy {pair:g}: compress", load_problem.with_parameter(
            "u_a", LatticeState({"u_a": 0.0}, {"F_n": -F})), close.x[-1], 0.0,
            tracer.options_for(lam_min=-np.inf, lam_max=u_h))
        if comp.lam[-1] != u_h:
            return None
        release = tracer.trace(f"homotopy {pair:g}: release", load_problem.with_parameter(
            "F_n", LatticeState({"u_a": u_h}, {"F_n": 0.0})), comp.x[-1], -F,
            tracer.options_for(**{**wide, "lam_max": 0.0}))
        if release.lam[-1] != 0.0:
            return None
    except RuntimeError as exc:
        tracer.log(f"homotopy with pair {pair:g} failed: {exc}")
        return None
    return release.x[-1]


def find_symmetric_state(tracer: Tracer, fundamental: Branch, load_problem: LatticeProblem,
                         released: Callable[[float], np.ndarray | None] | None = None
                         ) -> tuple[np.ndarray, str]:
    """A symmetric-mode equilibrium at homotopy_eps, off the fundamental path.

    released(pair): the homotopy's released state for a closing pair, or None
    (default: `_released_state` with this tracer; a caller may have computed
    it elsewhere, e.g. in another process).
    """
    if released is None:
        released = lambda pair: _released_state(tracer, load_problem, pair)  # noqa: E731
    u_h = tracer.options.homotopy_eps * tracer.model.height
    base = [p for p in fundamental.points("target") if abs(p.lam - u_h) <= 1e-9 * u_h]
    if not base:
        raise RuntimeError("the fundamental path did not reach the homotopy strain")
    q_fund = base[0].x
    scale = np.linalg.norm(q_fund)
    for pair in tracer.options.homotopy_pairs:
        q = released(pair)
        if q is not None and np.linalg.norm(q - q_fund) > 1e-3 * scale:
            return q, f"homotopy (closing pair F_n/(mu L) = {pair:g}, released at eps = {tracer.options.homotopy_eps:g})"
        tracer.log(f"homotopy with pair {pair:g} returned to the fundamental path")
    problem = load_problem.with_parameter("u_a", LatticeState({"u_a": u_h}, {"F_n": 0.0}))
    others = deflated_symmetric_states(problem, q_fund, u_h, tracer.base.newton)
    if not others:
        raise RuntimeError("neither homotopy nor deflation found a symmetric state off the fundamental path")
    closure = [problem.readouts(q, u_h)["hole_closure_mm"] for q in others]
    return others[int(np.argmin(closure))], "deflated Newton from the fundamental state"


def deflated_symmetric_states(problem: LatticeProblem, q_fund: np.ndarray, u_a: float,
                              newton: NewtonOptions, closings_mm=(0.25, 0.5, 1.0, 2.0),
                              max_solutions: int = 4) -> list[np.ndarray]:
    """Symmetric equilibria other than q_fund at compression u_a, by deflation.

    Deflated Newton solves start from q_fund moved along the linear response
    to a closing force pair, scaled to close the central hole by each of
    `closings_mm` in turn; q_fund and every solution found so far are
    deflated. `newton` gives the tolerances (pure Newton is used:
    residual-based cut-back would fight the deflation).
    """
    _, J, _ = problem.linearize(q_fund, u_a)
    dq = problem.project(factorize(J).solve(-problem.space.reduce(problem.bc.loads["F_n"])))
    dq /= abs(problem.bc.central_hole_distance_change(problem.space.T @ dq))
    pure = replace(newton, max_iter=80, max_backtracks=0, divergence_factor=1e12)
    found: list[np.ndarray] = []
    for closing in closings_mm:
        found += find_solutions(problem, q_fund + closing * dq, u_a, max_solutions=max_solutions - len(found),
                                known=[q_fund, *found], options=pure)
        if len(found) >= max_solutions:
            break
    return found


def trace_symmetric(tracer: Tracer, fundamental: Branch, pinpoint: str = "all"
                    ) -> tuple[Branch, int, str, LatticeProblem]:
    """The isolated symmetric branch through the homotopy state, both ways.

    Returns the branch (ordered by traversal from its lower end), the number
    of leading rows that belong to the part below the homotopy point up to
    its first fold (with the rest, the principal half), how it was found, and
    its problem.
    """
    load_problem, problem = symmetric_problems(tracer.model, tracer.options.homotopy_eps * tracer.model.height)
    q0, how = find_symmetric_state(tracer, fundamental, load_problem)
    tracer.log(f"symmetric state found by {how}")
    return (*trace_symmetric_from(tracer, q0, pinpoint), how, problem)


def trace_symmetric_from(tracer: Tracer, q0: np.ndarray, pinpoint: str = "all") -> tuple[Branch, int]:
    """The symmetric branch through the state q0 at homotopy_eps, both ways: (branch, rows below
    the principal half), as in `trace_symmetric`."""
    model, opts = tracer.model, tracer.options
    H, u_h = model.height, opts.homotopy_eps * model.height
    problem = symmetric_problems(model, u_h)[1]
    targets = tuple(e * H for e in opts.symmetric_samples)
    up = tracer.trace("symmetric up", problem, q0, u_h, tracer.options_for(targets=targets, pinpoint=pinpoint))
    down = tracer.trace("symmetric down", problem, q0, u_h,
                        tracer.options_for(targets=targets, ds=-opts.ds, pinpoint=pinpoint))
    folds = [p.index for p in down.points("fold")]
    principal_down = folds[0] if folds else len(down)
    merged = _join(down.reversed(), up)
    return merged, len(down) - principal_down


def _join(first: Branch, second: Branch) -> Branch:
    """Concatenate two branches that share their junction point (first[-1] == second[0])."""
    m = len(first) - 1
    sps = list(first.special_points) + [replace(p, index=p.index + m, s=p.s + first.s[-1])
                                        for p in second.special_points]
    cat = lambda a, b: np.concatenate([a, b[1:]])  # noqa: E731
    return Branch(cat(first.lam, second.lam), np.concatenate([first.x, second.x[1:]]),
                  cat(first.s, second.s + first.s[-1]), cat(first.n_negative, second.n_negative),
                  cat(first.step_size, second.step_size),
                  cat(first.newton_iterations, second.newton_iterations),
                  {k: cat(first.monitor[k], second.monitor[k]) for k in first.monitor},
                  sps, f"{first.stop_reason} / {second.stop_reason}")


def stability_change(branch: Branch, rows: slice) -> dict | None:
    """The critical point where the branch (within rows) becomes stable: B2."""
    lo, hi = rows.start or 0, rows.stop or len(branch)
    for p in branch.special_points:
        if p.kind == "bp" and lo < p.index < hi and 0 in (p.n_negative_before, p.n_negative_after):
            return p
    return None


# -- stages in worker processes ---------------------------------------------------------

_WORKER: dict = {}  # in a worker process: "log" (its queue's put) and "model" ((spec, model))


def _init_worker(messages) -> None:
    _WORKER["log"] = messages.put


def _worker_model(spec: ModelSpec) -> LatticeModel:
    """The worker's model of spec (built once per worker and spec)."""
    cached = _WORKER.get("model")
    if cached is None or cached[0] != spec:
        _WORKER["model"] = cached = (spec, LatticeModel(spec))
    return cached[1]


def _run_stage(spec: ModelSpec, options: LandscapeOptions, stage: Callable, args: tuple,
               model: LatticeModel | None = None, log: Log | None = None):
    """stage(tracer, *args) -> (its value, {path name: CPU s}, CPU s of the whole stage)."""
    t0 = time.process_time()
    tracer = Tracer(model or _worker_model(spec), options, log or _WORKER["log"])
    value = stage(tracer, *args)
    return value, tracer.cpu, time.process_time() - t0


class _Stages:
    """Runs stages of the landscape in `workers` processes, or in this one (workers = 1).

    Worker processes build their own model; their progress messages come back
    through a queue and are passed to `log` while the caller waits on a result.
    """

    def __init__(self, model: LatticeModel, options: LandscapeOptions, log: Log, workers: int):
        if not (isinstance(workers, int) and workers >= 1):
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.model, self.options, self.log = model, options, log
        self.cpu: dict[str, float] = {}        # path name -> CPU s
        self.stage_cpu: dict[str, float] = {}  # stage label -> CPU s
        self._pool = self._messages = None
        if workers > 1:
            ctx = multiprocessing.get_context()
            self._messages = ctx.Queue()
            self._pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                             initargs=(self._messages,))

    def submit(self, label: str, stage: Callable, *args) -> tuple[str, Future]:
        if self._pool is not None:
            return label, self._pool.submit(_run_stage, self.model.spec, self.options, stage, args)
        future = Future()
        try:
            future.set_result(_run_stage(self.model.spec, self.options, stage, args, self.model, self.log))
        except Exception as exc:  # re-raised by result(), as from a worker
            future.set_exception(exc)
        return label, future

    def result(self, submitted: tuple[str, Future]):
        label, future = submitted
        while True:
            try:
                value, cpu, stage_cpu = future.result(timeout=0.2)
                break
            except TimeoutError:
                self._drain()
        self._drain()
        self.cpu.update(cpu)
        self.stage_cpu[label] = self.stage_cpu.get(label, 0.0) + stage_cpu
        return value

    def _drain(self) -> None:
        while self._messages is not None:
            try:
                self.log(self._messages.get_nowait())
            except queue.Empty:
                return

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *_):
        if self._pool is not None:  # on an error, do not wait for the other stage to finish
            self._pool.shutdown(wait=exc_type is None, cancel_futures=True)
            self._drain()


def _fundamental_stage(tracer: Tracer) -> Branch:
    return trace_fundamental(tracer, REPORTED)[0]


def _sheared_stage(tracer: Tracer, b1) -> dict[str, Branch]:
    return trace_sheared(tracer, fundamental_problem(tracer.model), b1, REPORTED)


def _homotopy_stage(tracer: Tracer, pair: float) -> tuple[np.ndarray, tuple[Branch, int]] | None:
    """The homotopy's released state and, traced at once (before the caller has checked that the
    state is off the fundamental path), the symmetric branch through it; None on failure."""
    load_problem, _ = symmetric_problems(tracer.model, tracer.options.homotopy_eps * tracer.model.height)
    q = _released_state(tracer, load_problem, pair)
    return None if q is None else (q, _symmetric_stage(tracer, q))


def _symmetric_stage(tracer: Tracer, q0: np.ndarray) -> tuple[Branch, int]:
    return trace_symmetric_from(tracer, q0, REPORTED)


# -- the whole procedure ----------------------------------------------------------------

def run_landscape(spec: ModelSpec, options: LandscapeOptions = LandscapeOptions(), *,
                  out: Path | None = None, log: Log = lambda s: None, workers: int = 2) -> dict:
    """Compute the landscape; write landscape.json, branches.npz, states.npz and figures to out.

    workers: processes for the independent stages (fundamental path, then
    sheared branches | homotopy and symmetric branch); 1 runs everything in this
    process. The result's "cpu_time_s" gives the CPU time of each stage and
    "critical_path_cpu_s" the CPU time of the longest chain of dependent
    stages (the wall time on idle cores with 2 workers).
    """
    t_start, cpu_start = time.perf_counter(), time.process_time()
    model = LatticeModel(spec)
    H = model.height
    log(f"lattice {spec.bc}: {model.mesh.n_elements} elements of order {model.mesh.order}, "
        f"{model.mesh.n_dofs} DOFs")
    tracer = Tracer(model, options, log)
    u_h = options.homotopy_eps * H
    load_problem, sproblem = symmetric_problems(model, u_h)

    with _Stages(model, options, log, workers) as stages:
        fundamental_run = stages.submit("fundamental", _fundamental_stage)
        homotopy_runs = {options.homotopy_pairs[0]: stages.submit("homotopy", _homotopy_stage,
                                                                  options.homotopy_pairs[0])}
        fundamental = stages.result(fundamental_run)
        fproblem = fundamental_problem(model)
        b1 = first_critical_point(fundamental)
        b1_rec = point_record(fproblem, b1.x, b1.lam, b1.n_negative_after)
        b1_rec.update(kind=b1.kind, mode=("sheared" if fproblem.symmetry_of(b1.null_vector) == "antisymmetric"
                                           else "symmetric"), bracket_eps=[v / H for v in b1.bracket_lam],
                      pinpoint_precision=b1.precision)
        log(f"B1 ({b1_rec['kind']}, {b1_rec['mode']} mode) at eps = {b1_rec['eps']:.6f}, "
            f"sigma = {b1_rec['sigma']:.6f}")
        sheared_run = stages.submit("sheared", _sheared_stage, b1) if b1.kind == "bp" else None

        traced = {}  # id of a released state -> the symmetric branch through it

        def released(pair):
            run = homotopy_runs.pop(pair, None) or stages.submit("homotopy", _homotopy_stage, pair)
            value = stages.result(run)
            if value is None:
                return None
            traced[id(value[0])] = value[1]
            return value[0]

        q0, how = find_symmetric_state(tracer, fundamental, load_problem, released)
        log(f"symmetric state found by {how}")
        symmetric, n_lower = traced.get(id(q0)) or stages.result(stages.submit("symmetric", _symmetric_stage, q0))
        sheared = {} if sheared_run is None else stages.result(sheared_run)

    branches: dict[str, Branch] = {"fundamental": fundamental, **sheared, "symmetric": symmetric}
    problems: dict[str, LatticeProblem] = {"fundamental": fproblem, "symmetric": sproblem}
    free = sheared_problem(model)
    problems.update({k: free for k in sheared})
    principal = slice(n_lower, len(symmetric))
    b2 = stability_change(symmetric, principal)

    result = {
        **model.describe(),
        "B1": b1_rec,
        "sheared": {
            "samples": _samples_or_empty(branches, problems, "sheared_pos", options.sheared_samples, H),
            "mirror_branch_samples": _samples_or_empty(branches, problems, "sheared_neg",
                                                       options.sheared_samples, H),
        },
        "symmetric": {
            "found_by": how,
            "stable_from_eps": None if b2 is None else b2.lam / H,
            "B2": None if b2 is None else point_record(sproblem, b2.x, b2.lam, 0) | {"kind": b2.kind},
            "samples": samples_at(symmetric, sproblem, options.symmetric_samples, H, principal),
            "lowest_eps": float(symmetric.monitor["eps"].min()),
        },
        "contact_eps": {k: contact_eps(b) for k, b in branches.items()},
        "checks": {
            "work_energy_rel_mismatch": {
                k: work_energy_mismatch(b, b.monitor["sigma"] * model.width * spec.material.mu)
                for k, b in branches.items() if k != "symmetric"},
            "sheared_mirror_gamma_sum": _mirror_check(branches, options, H, problems),
        },
        "options": asdict(options),
        "workers": workers,
    }
    result["wall_time_s"] = time.perf_counter() - t_start
    result["cpu_time_s"] = _cpu_summary(stages, time.process_time() - cpu_start, workers)
    result["critical_path_cpu_s"] = _critical_path(result["cpu_time_s"])
    if out is not None:
        write_outputs(Path(out), model, result, branches, problems, b1)
    log(f"landscape done in {result['wall_time_s']:.1f} s (CPU of the critical path "
        f"{result['critical_path_cpu_s']:.1f} s)")
    return result


def _cpu_summary(stages: _Stages, main_cpu: float, workers: int) -> dict:
    """CPU s of each stage and path, and of the main process outside the stages."""
    in_main = sum(stages.stage_cpu.values()) if workers == 1 else 0.0
    return {"stages": dict(stages.stage_cpu), "paths": dict(stages.cpu), "main": main_cpu - in_main}


def _critical_path(cpu: dict) -> float:
    """CPU s of the longest chain: main + max(fundamental + sheared, homotopy (with the
    symmetric branch) + symmetric (after a deflation only))."""
    st = cpu["stages"]
    return cpu["main"] + max(st.get("fundamental", 0.0) + st.get("sheared", 0.0),
                             st.get("homotopy", 0.0) + st.get("symmetric", 0.0))


def _samples_or_empty(branches, problems, name, eps_values, H) -> dict:
    return samples_at(branches[name], problems[name], eps_values, H) if name in branches else {}


def _mirror_check(branches, options, H, problems) -> float | None:
    """max |gamma_+ + gamma_-| over the sheared samples (0 for exact mirror images)."""
    if "sheared_pos" not in branches:
        return None
    pos, neg = (_samples_or_empty(branches, problems, k, options.sheared_samples, H)
                for k in ("sheared_pos", "sheared_neg"))
    common = set(pos) & set(neg)
    return max((abs(pos[k]["gamma"] + neg[k]["gamma"]) for k in common), default=None)


def write_outputs(out: Path, model: LatticeModel, result: dict, branches: dict[str, Branch],
                  problems: dict[str, LatticeProblem], b1) -> None:
    """landscape.json, branches.npz (columns per branch), states.npz (nodal u), figures."""
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "landscape.json", result)
    tables = {k: branch_table(b) for k, b in branches.items()}
    np.savez_compressed(out / "branches.npz", **{f"{k}/{c}": v for k, t in tables.items()
                                                 for c, v in t.items()})
    H = model.height
    states = {"B1": problems["fundamental"].displacement(b1.x, b1.lam),
              "B1_mode": _mode_displacement(problems["fundamental"], b1.null_vector),
              "nodes": model.mesh.nodes, "elements": model.mesh.elements}
    shapes = {}
    for name, branch in branches.items():
        for p in branch.points("target"):
            key = f"{name}@eps={p.lam / H:.4g}"
            states[key] = problems[name].displacement(p.x, p.lam)
            if abs(p.lam - model.spec.geometry.height * result["options"]["eps_max"]) < 1e-9 * H \
                    and branch.n_negative[p.index] == 0:
                shapes[f"{name} (stable), eps = {p.lam / H:.3g}"] = states[key]
    np.savez_compressed(out / "states.npz", **states)
    points = {"B1": {k: result["B1"][k] for k in ("eps", "sigma", "gamma")}}
    if result["symmetric"]["B2"] is not None:
        points["B2"] = {k: result["symmetric"]["B2"][k] for k in ("eps", "sigma", "gamma")}
    bifurcation_diagram(out / "bifurcation.png", tables, points,
                        f"{model.spec.bc} BCs, order {model.mesh.order}, {model.mesh.n_dofs} DOFs")
    if shapes:
        deformed_shapes(out / "shapes_stable.png", model.mesh, shapes, "stable modes")


def _mode_displacement(problem: LatticeProblem, null_vector: np.ndarray) -> np.ndarray:
    """Nodal field of a critical mode (reduced null vector mapped by T, controls fixed)."""
    return problem.space.T @ null_vector

