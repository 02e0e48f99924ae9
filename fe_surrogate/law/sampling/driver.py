"""The FE sampling's driver: spine, gamma lines, delta lines and refinement lines, then the
loading sheet's samples (`fe_surrogate.law.sampling`)."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.fit import ForceSamples
from fe_surrogate.law.sampling.lattice import Log, Sampler, concat_columns, signed_gamma_grid, spine
from fe_surrogate.law.sampling.options import SamplingOptions
from fe_surrogate.law.sampling.sheet import loading_sheet
from fe_surrogate.law.sampling.tasks import check_plan, run_stage
from fe_surrogate.studies.design import Design


def sample(spec: ModelSpec, design: Design, options: SamplingOptions, folder: str | Path, *,
           log: Log = print) -> ForceSamples:
    """Sample the design's reduced potential into folder (resumable) and return all samples.

    Samples are dimensionless (`fe_surrogate.law.sampling`); metadata holds the
    model, design, grid, per-line diagnostics and the branch sheet checks.
    """
    folder = Path(folder)
    t_start = time.perf_counter()
    sampler = Sampler(spec, design, options)
    symmetric = sampler.symmetric
    plan = {"model": sampler.model.describe(), "design": design.describe(), "sampling": options.plan(),
            "mirror_symmetric": symmetric, "bc": "bonded; u_a, u_s, delta (spread opening) controlled",
            "route": "spine (free opening), then gamma lines, then delta lines; lines end at their first fold"}
    check_plan(folder, plan)
    log(f"sampling {design.name}: {sampler.model.mesh.n_dofs} DOFs, grid {options.n_eps} eps x "
        f"{options.n_delta} delta x {options.n_gamma} gamma ({'gamma >= 0, mirror-symmetric' if symmetric else 'both signs'}),"
        f" {options.workers} worker(s), folder {folder}")

    seeds = spine(sampler, log)
    both_ways = not symmetric
    gamma_tasks = [("gamma", i, c, u, both_ways) for i, (c, u) in enumerate(seeds)]
    gamma_results = run_stage("gamma lines", gamma_tasks, folder, spec, design, options, log)

    gammas = signed_gamma_grid(options, both_ways)
    delta_tasks = []
    for i, (controls, _) in enumerate(seeds):
        res = gamma_results[i]
        for j, u in zip(res["seed_index"], res["seed_u"]):
            c = {**controls, "u_s": float(gammas[j] * sampler.H)}
            delta_tasks.append(("delta", i * gammas.size + int(j), c, u, both_ways))
    delta_results = run_stage("delta lines", delta_tasks, folder, spec, design, options, log)
    refine_tasks = _refine_tasks(options, seeds, gamma_results, gammas, sampler.H, both_ways, log)
    refine_results = run_stage("refinement lines", refine_tasks, folder, spec, design, options, log)

    stages = (gamma_results, delta_results, refine_results)
    results = [r[i] for r in stages for i in sorted(r)]  # run-order independent
    cols = concat_columns([r["columns"] for r in results])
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
    return ForceSamples.from_columns(cols, metadata)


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
