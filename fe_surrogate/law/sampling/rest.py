"""FE samples on the rest curves: the states the gaits rest in, as training data of the law.

A rest state at compression eps has the shear and the opening free (F_s = F_n = 0): its
gradient is (dw/deps, 0, 0), with dw/deps = sigma H / L the compressive force. The gaits rest in
these states and their stride and energy ride on them, but the grid's opening lines cross a rest
curve only where it happens to meet one: a law fitted to the lines alone places the rest states
by interpolating small hole forces (the robot's sheared state moves by 1.2-1.8 % in delta_bar
for a hole-force error of about 2e-5 mu L). Here the rest curves themselves are sampled:

1. seed (`seed`): the all-controlled state at a named FE rest state's controls (eps0 a grid
   strain), reached from the spine along the grid's own route (`lattice.grid_route`: the same
   sheet as the samples), or, for the symmetric state of a mirror-symmetric design that route
   misses, the active study's homotopy to it; released to F_n = 0 with the shear free (Newton).
   A seed that is not found, or that lands elsewhere than the named state, gives no samples
   and is logged;
2. the rest curve: continuation in u_a from the seed both ways (stopping at its first fold,
   within the grid's strains), with samples at ``eps_values``;
3. for a design whose gait switches by the bellow (the robot), the opening-load paths with the shear
   free at the two sampled strains next to the named state's, each way from the rest state up to its
   first fold (`force_path`: the switching points NB1 and NLP1 are such folds; the gait's switches
   run along these paths, and a law that knows only the rest states misplaces the shallow fold of
   the return switch);
4. each state is moved to the all-controlled BC and recorded as the grid's samples are
   (`lattice.Sampler.reduced`); its shear and hole reactions are zero to the corrector's
   tolerance (checked).

The strains sampled are chosen apart from those the validations compare (`rest_strains`): a
law's rest states at the validation strains are then predicted, not fitted.
"""
from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from fe_surrogate.continuation import continuation
from fe_surrogate.continuation.arclength import start_point
from fe_surrogate.continuation.problem import resolve
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.law.fit import ForceSamples
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.sampling.lattice import Log, Sampler, concat_columns, grid_route, spine
from fe_surrogate.law.sampling.options import SamplingOptions
from fe_surrogate.studies.active import ActiveOptions, n_negative, restrict, symmetric_state, transfer
from fe_surrogate.studies.design import Design
from fe_surrogate.studies.landscape import Tracer

REST_FILE, SHEAR_FILE = "rest_curves.npz", "rest_shear_lines.npz"  # in the sample folder
# A released seed lands on the named state when its gamma and delta_bar agree to this.
LANDING_TOL = 1e-3


def rest_strains(eps_max: float, step: float) -> np.ndarray:
    """The strains (step/2, 3 step/2, ...) below eps_max at which the rest curves are sampled:
    half a step off every multiple of ``step`` (with step = 0.005 none of the validations'
    strains 0.03, 0.05, 0.06, 0.08, 0.0845, 0.1 is one of them)."""
    if not 0 < step < eps_max:
        raise ValueError(f"the rest-curve step must lie in (0, eps_max = {eps_max}), got {step}")
    return np.arange(0.5 * step, eps_max, step)


def seed(sampler: Sampler, seeds: dict, state: dict, log: Log) -> tuple[np.ndarray, bool] | None:
    """The displacement (mm) at which the rest curve through ``state`` ({"name", "eps", "gamma",
    "delta_bar"}, eps a grid strain) starts: the all-controlled state at its controls reached by the
    grid's route from the spine state ``seeds[eps]`` ((controls, u) by grid strain); where that
    route does not reach it, for a symmetric state (gamma = 0) of a mirror-symmetric design, the
    isolated symmetric state EP1 found by the active study's homotopy
    (`fe_surrogate.studies.active.symmetric_state`; a sheet the grid does not sample, which the
    free lattice visits); else None (logged). Returns (u, whether u is on the grid's sheet)."""
    H, two_r, eps0 = sampler.H, sampler.two_r, float(state["eps"])
    if round(eps0, 9) not in seeds:
        raise ValueError(f"rest state {state['name']}: eps = {eps0:g} is not a grid strain with a spine state")
    target = {"u_a": eps0 * H, "u_s": state["gamma"] * H, "delta": state["delta_bar"] * two_r}
    u, reached = grid_route(sampler, *seeds[round(eps0, 9)], target)
    if reached:
        return u, True
    if not (sampler.symmetric and abs(state["gamma"]) <= LANDING_TOL):
        log(f"[rest curves] {state['name']} at eps = {eps0:g}: the grid's route does not reach it; no rest samples")
        return None
    log(f"[rest curves] {state['name']} at eps = {eps0:g}: the grid's route does not reach it; homotopy to EP1")
    tracer = Tracer(sampler.model, ActiveOptions(eps=eps0, newton_rtol=sampler.options.newton_rtol,
                                                 max_steps=sampler.options.max_steps).landscape_options(), log)
    problem, q, lam = symmetric_state(tracer)
    return problem.displacement(q, lam), False


def _recorded(sampler: Sampler, problem, x: np.ndarray, lam: float) -> tuple[tuple, np.ndarray, dict]:
    """The equilibrium (x, lam) of a free ``problem`` moved to the all-controlled BC and recorded as the
    grid's samples are: ((state, w, gradient, n_negative), its displacement, its controls)."""
    dst, q, lam = transfer(problem, x, lam, sampler.bc, "delta")
    u = dst.displacement(q, lam)
    return (*sampler.reduced(u, dst.state.controls), n_negative(dst, q, lam)), u, dict(dst.state.controls)


def force_path(sampler: Sampler, problem, x: np.ndarray, u_a: float, f_max: float) -> list[tuple]:
    """The samples (state, w, gradient, n_negative) of the free-shear paths of the opening load from the rest
    state x of the free ``problem`` at compression u_a (mm): F_n swept from 0 to +-f_max (N/mm) by
    continuation, each way up to its first fold (the switching points: NB1 opening a symmetric state,
    NLP1 closing a sheared one), stable states before any contact only."""
    path = sampler.model.problem("F_n", LatticeState({"u_a": u_a}, {"F_n": 0.0}), bc=problem.bc)
    rows = []
    for end in (f_max, -f_max):
        branch = continuation(path, x, 0.0, sampler.line_options(0.0, end, ()))
        for k in range(1, len(branch)):
            if branch.n_negative[k] != 0 or branch.monitor["contact_gap"][k] <= 0.0:
                continue
            rows.append(_recorded(sampler, path, branch.x[k], branch.lam[k])[0])
    return rows


def rest_curve(sampler: Sampler, u: np.ndarray, state: dict, eps_values: Sequence[float], shear_span: float,
               log: Log, path_load: float = 0.0) -> tuple[dict, dict | None] | None:
    """Samples (the columns of `lattice.COLUMNS`) of the rest curve through the named FE rest state
    ``state`` (as `seed`'s) from the displacement u at its strain (module docstring), and with
    ``shear_span`` > 0 the samples of a shear line from each of its states over that span (all
    controlled, eps and delta_bar held, up to its first fold: the shear stiffness about the rest
    states, for a curve on a sheet the grid does not sample; None for 0). With ``path_load`` > 0 (F_n/(mu L)),
    the curve's samples also hold those of its opening-load paths (`force_path`, up to that load) at the
    two strains of ``eps_values`` next to the state's, one each side. None (logged) when u, released,
    lands elsewhere than the state or the curve has no stable state at ``eps_values``."""
    H, two_r, model = sampler.H, sampler.two_r, sampler.model
    name, eps0 = state["name"], float(state["eps"])
    t0 = time.perf_counter()
    free_bc = model.boundary(opening="spread", opening_mode="load", half_angle_deg=sampler.options.half_angle_deg)
    problem = model.problem("u_a", LatticeState({"u_a": eps0 * H}, {"F_n": 0.0}), bc=free_bc)
    lo, hi = 0.0, sampler.options.eps_max * H
    targets = tuple(float(e) * H for e in eps_values)
    ends = [end for end in (hi, lo) if end != eps0 * H]
    opts = sampler.line_options(eps0 * H, ends[0], targets)
    x0 = start_point(resolve(problem, opts.theta), restrict(free_bc, u, {"u_a": eps0 * H}), eps0 * H, opts).x
    landed = problem.readouts(x0, eps0 * H)
    miss = max(abs(landed["gamma"] - state["gamma"]), abs(landed["delta"] / two_r - state["delta_bar"]))
    if miss > LANDING_TOL:
        log(f"[rest curves] {name} at eps = {eps0:g}: released, the seed lands {miss:.3g} away (another "
            "state); no rest samples")
        return None
    eps_sorted = np.sort(np.asarray(eps_values, dtype=float))
    side = np.searchsorted(eps_sorted, eps0)
    path_strains = {round(float(e), 9) for e in eps_sorted[max(side - 1, 0):side + 1]} if path_load > 0 else set()
    f_max = path_load * sampler.spec.material.mu * model.width
    rows, paths, shear = [], [], []
    for end in ends:
        branch = continuation(problem, x0, eps0 * H, sampler.line_options(eps0 * H, end, targets))
        for p in branch.points("target"):
            if branch.n_negative[p.index] != 0 or branch.monitor["contact_gap"][p.index] <= 0.0:
                continue
            row, u_rest, controls = _recorded(sampler, problem, p.x, p.lam)
            rows.append(row)
            if round(p.lam / H, 9) in path_strains:
                paths += force_path(sampler, problem, p.x, p.lam, f_max)
            if shear_span > 0:
                branch_s, problem_s = sampler.sweep("u_s", controls, restrict(sampler.bc, u_rest, controls),
                                                    controls["u_s"] + shear_span * H, ())
                shear.append({k: v[1:] for k, v in sampler.record(branch_s, problem_s, -2, ()).items()})
    if not rows:
        log(f"[rest curves] {name}: no stable state at the rest strains")
        return None
    rows.sort(key=lambda r: r[0][0])
    rest_grad = np.array([r[2] for r in rows])
    free = max(np.abs(rest_grad[:, 1]).max() / H, np.abs(rest_grad[:, 2]).max() / two_r) * sampler.energy_scale
    if free > 10 * sampler.newton.atol:
        raise RuntimeError(f"rest curve of {name}: shear or hole reaction {free:.3g} N/mm at a rest state "
                           f"(corrector tolerance {sampler.newton.atol:.3g})")
    neighbourhood = concat_columns(shear) if shear else None
    log(f"[rest curves] {name}: {len(rows)} states at eps {rows[0][0][0]:.4g} to {rows[-1][0][0]:.4g}"
        + (f", {len(paths)} of its opening-load paths" if paths else "")
        + ("" if neighbourhood is None else f", {int(neighbourhood['stable'].sum())} stable samples of shear lines")
        + f" ({time.perf_counter() - t0:.1f} s)")
    rows += paths
    state_cols, w, grad, nneg = (np.array(c) for c in zip(*rows))
    columns = {"eps": state_cols[:, 0], "gamma": state_cols[:, 1], "delta_bar": state_cols[:, 2], "w": w,
               "grad": grad, "stable": nneg == 0, "n_negative": nneg.astype(np.int64),
               "on_grid": np.zeros(len(rows), bool), "line": np.full(len(rows), -1, dtype=np.int64)}
    return columns, neighbourhood


def rest_samples(spec: ModelSpec, design: Design, options: SamplingOptions, states: Sequence[dict], step: float,
                 folder: Path, plan: dict, log: Log,
                 path_load: float = 0.0) -> tuple[ForceSamples, ForceSamples | None] | None:
    """The samples of the rest curves through ``states`` (`seed`, `rest_curve`) at `rest_strains`
    (eps_max, step), and those of the shear lines about the curves that do not lie on the grid's
    sheet (span: one grid step in gamma; None if every curve does), weight 1. Cached in ``folder``
    (REST_FILE, SHEAR_FILE) while the states, the step, ``path_load`` (`rest_curve`: the rest samples
    then hold the opening-load paths too) and the grid samples' ``plan`` (their metadata's model,
    design and sampling) are the same. None when no curve gives samples."""
    key = json.loads(json.dumps({"states": [{k: s[k] for k in ("name", "eps", "gamma", "delta_bar")} for s in states],
                                 "step": step, "path_load": path_load,
                                 **{k: plan[k] for k in ("model", "design", "sampling")}},
                                allow_nan=False))
    paths = folder / REST_FILE, folder / SHEAR_FILE
    if paths[0].is_file():
        cached = ForceSamples.load(paths[0])
        if cached.metadata.get("rest_curves") == key:
            shear = ForceSamples.load(paths[1]) if paths[1].is_file() else None
            log(f"[rest curves] {len(cached)} samples from {paths[0]}")
            return cached, shear
    sampler = Sampler(spec, design, options)
    seeds = {round(c["u_a"] / sampler.H, 9): (c, u) for c, u in spine(sampler, log)}
    eps_values = rest_strains(options.eps_max, step)
    span = options.gamma_max / (options.n_gamma - 1)
    curves, lines = [], []
    for state in states:
        start = seed(sampler, seeds, state, log)
        got = None if start is None else rest_curve(sampler, start[0], state, eps_values, 0.0 if start[1] else span,
                                                    log, path_load)
        if got is not None:
            curves.append(got[0])
            lines += [] if got[1] is None else [got[1]]
    if not curves:
        return None
    rest = ForceSamples.from_columns(concat_columns(curves), {"rest_curves": key})
    shear = ForceSamples.from_columns(concat_columns(lines), {"rest_curves": key}) if lines else None
    folder.mkdir(parents=True, exist_ok=True)
    paths[1].unlink(missing_ok=True)
    for samples, path in ((shear, paths[1]), (rest, paths[0])):  # the rest file last: it marks the pair complete
        if samples is not None:
            samples.save(path)
    return rest, shear
