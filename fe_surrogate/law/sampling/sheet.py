"""Which FE samples lie on the loading sheet, and whether the landscape's states lie on it.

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
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.sampling.lattice import Log, Sampler, grid_route, spine
from fe_surrogate.law.sampling.options import SamplingOptions, refine_column_row
from fe_surrogate.studies.active import n_negative, transfer
from fe_surrogate.studies.design import Design
from fe_surrogate.studies.landscape import LandscapeOptions, Tracer, find_symmetric_state, first_critical_point, \
    trace_fundamental, trace_sheared

# Same sheet: the state reached from the spine matches the branch state to this relative |du|.
_SAME_SHEET_RTOL = 1e-6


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
    segment was usable (no fold, stable end: `shear_segment`). With compression_continuity,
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
        _compression_continuity(refine_results, refine_masks, refine_column_row)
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


def branch_checks(spec: ModelSpec, design: Design, options: SamplingOptions, eps_values: Sequence[float], *,
                  log: Log = print) -> list[dict]:
    """Are the landscape's free-shear states on the sampled sheet? (module docstring)

    For each eps in eps_values (grid strains): the positive sheared state
    (bonded, free shear, free opening) and the isolated symmetric state (if
    the homotopy finds it) are moved to the all-controlled BC and reached
    from the spine by the grid's route. Returns one record per state.
    """
    sampler = Sampler(spec, design, options)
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
        u, reached = grid_route(sampler, *seeds[key], target)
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
