"""Line tasks on worker processes, their chunk files and the resumable stages of the FE sampling.

Resumable and parallel: each line task writes one chunk (.npz with a JSON
header, no pickles) into the sample folder; a rerun loads finished chunks
and runs only the missing ones, on a process pool (`SamplingOptions.workers`).
"""
from __future__ import annotations

import json
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.sampling.lattice import COLUMNS, Log, Sampler, concat_columns, line_task, shear_segment, \
    signed_gamma_grid
from fe_surrogate.law.sampling.options import SamplingOptions
from fe_surrogate.studies.design import Design
from fe_surrogate.numerics.workers import worker_pool

CHUNK_TAG = "crawler-law-sample-chunk"
CHUNK_VERSION = 2  # 2: gamma lines from the spine, then delta lines; per-line sample counts
PLAN_FILE = "plan.json"
_TASKS_PER_WORKER = 8


_WORKER: dict = {}  # this worker process's Sampler, built once by _init_worker


def _init_worker(spec: ModelSpec, design: Design, options: SamplingOptions) -> None:
    _WORKER["sampler"] = Sampler(spec, design, options)


def _run_task(kind: str, index: int, controls: dict, u: np.ndarray, both_ways: bool,
              gamma: float | None = None) -> tuple[str, int, dict, float]:
    """kind "gamma": gamma lines from a spine state (seeds kept); "delta": delta lines from a gamma
    seed; "refine": from a gamma seed, shear on to `gamma` (`shear_segment`), then delta lines."""
    t0 = time.perf_counter()
    sampler = _WORKER["sampler"]
    o = sampler.options
    if kind == "gamma":
        targets = signed_gamma_grid(o, both_ways) * sampler.H
        ends = (targets[-1], targets[0]) if both_ways else (targets[-1],)
        result = line_task(sampler, index, "u_s", controls, u, ends, targets, keep_seeds=True)
    else:
        segment = None
        if kind == "refine":
            segment, controls, u = shear_segment(sampler, controls, u, gamma)
            segment["parent"] = o.refine_lines()[index][0]
        targets = o.delta_bar_grid * sampler.two_r
        result = (line_task(sampler, index, "delta", controls, u, (targets[-1], targets[0]), targets,
                             keep_seeds=False) if segment is None or segment["usable"]
                  else {"columns": concat_columns([]), "lines": []})
        if segment is not None:
            result["segment"] = segment
    return kind, index, result, time.perf_counter() - t0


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
            result = {"columns": {k: data[f"col_{k}"] for k in COLUMNS}, "lines": header["lines"],
                      "seconds": float(header["seconds"])}
            if "segment" in header:
                result["segment"] = header["segment"]
            for k in ("seed_index", "seed_n_negative", "seed_u"):
                if k in data.files:
                    result[k] = data[k]
    except Exception as exc:
        raise ValueError(f"{path}: invalid sample chunk ({exc}); delete it to recompute") from exc
    return header, result


def check_plan(folder: Path, plan: dict) -> None:
    """Record the plan in a new sample folder, or check that an existing folder holds this plan's samples."""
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


def _chunk_matches(task: tuple, result: dict) -> bool:
    """Whether a finished chunk is this task's: always for grid lines (their plan is checked);
    a refinement chunk records the shear it swept from and to (the refinement may change). The seed's
    controls (mm) are compared to 1e-9 relative, not bit for bit: the spine that gives them is traced
    again in every run and may differ in its last bits (12 of the robot's 30 refinement lines were
    recomputed on a rerun with an exact comparison)."""
    if task[0] != "refine":
        return True
    seg = result.get("segment", {})
    seed = seg.get("seed_controls", {})
    return seg.get("gamma") == task[5] and all(
        k in seed and abs(seed[k] - task[2][k]) <= 1e-9 * max(1.0, abs(task[2][k])) for k in ("u_a", "u_s", "delta"))


def run_stage(name: str, tasks: list, folder: Path, spec, design, options, log: Log) -> dict[int, dict]:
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
            with worker_pool(options.workers, _init_worker, (spec, design, options)) as pool:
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
