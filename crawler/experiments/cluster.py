"""The Dask side of a sweep (crawler.experiments.sweep): warm workers, points in batches.

`run_dask` runs sweep points on an embedded `distributed.LocalCluster` (one worker process per
core, one thread each) or on an existing scheduler ("tcp://host:port"), several points per task:

* Batches. A task evaluates `batch` points in turn (`run_batch`) and returns their rows, so the
  per-task cost (scheduling, transfer, the first call's imports) is paid once per batch. The
  client keeps one batch in flight per worker thread and records each row as its batch returns.
  A batch whose worker died is resubmitted point by point, so only the point that kills its
  worker ends "failed" (KilledWorker) and its batch mates get their own rows.
* Warm start. Every worker (also one restarted after a crash) runs the evaluator module's
  `warm_start()` once when it starts, if the module has one (`WarmStart`): for the default
  evaluator it builds the shipped law's scene, loading the compiled lattice kernels from numba's
  on-disk cache (crawler.robot.callback), so no point pays for compiling them. Once per process:
  a second client of the same cluster (a sweep on an existing scheduler) registers the plugin
  again, and its workers, warm already, skip the hook.
* Processes, not threads. MuJoCo's `rollout` could step several models in threads (the lattice
  callback is a numba cfunc that runs without the GIL), but the evaluator is Python (gait
  scheduling, the env's reward and ledger), so one process per core with several points per task
  is what keeps both cores busy.
"""

from __future__ import annotations

import importlib
import logging
import math
import time
from contextlib import ExitStack
from typing import Any, Callable

Row = dict[str, Any]
_WATCH_PERIOD = 1.0  # s, how often the client checks that the cluster still has workers
MAX_AUTO_BATCH = 8  # points per task at most when the batch size is chosen automatically


class SweepError(RuntimeError):
    """The sweep cannot go on (another sweep holds the table, the cluster lost its workers, a point
    failed outside the evaluator); the finished rows are on disk and a rerun resumes."""


def auto_batch(points: int, threads: int) -> int:
    """Points per task: about four batches per worker thread (so the last ones balance the load),
    at most MAX_AUTO_BATCH, at least 1."""
    return max(1, min(MAX_AUTO_BATCH, math.ceil(points / (4 * max(1, threads)))))


def run_batch(task: Callable[[dict], Row], points: list[dict]) -> list[Row]:
    """The rows of `points`, evaluated in turn by `task` (a sweep's `evaluate_one` of its evaluator)."""
    return [task(point) for point in points]


_WARMED: set[str] = set()  # evaluator modules whose warm_start() this process has run


def warm_start(evaluate: Callable) -> None:
    """Call the `warm_start()` of the evaluator's module, if it has one and this process has not
    called it yet."""
    name = getattr(evaluate, "__module__", None) or "builtins"
    if name in _WARMED:
        return
    hook = getattr(importlib.import_module(name), "warm_start", None)
    if callable(hook):
        hook()
    _WARMED.add(name)


def _warm_plugin(evaluate: Callable):
    from distributed.diagnostics.plugin import WorkerPlugin  # dask is imported only when a sweep uses it

    class WarmStart(WorkerPlugin):
        """Runs `warm_start(evaluate)` on every worker when it starts."""

        name = "crawler-warm-start"

        def setup(self, worker) -> None:
            warm_start(evaluate)

    return WarmStart()


def start_cluster(stack: ExitStack, scheduler: str | None, workers: int, allowed_failures: int,
                  evaluate: Callable):
    """A Dask client (on `scheduler`, or on a new LocalCluster of `workers` processes) whose workers
    have run the evaluator's warm start; closed with `stack`."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        client = stack.enter_context(Client(scheduler))
    else:
        with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures}):
            cluster = stack.enter_context(LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                       dashboard_address=None, silence_logs=logging.ERROR))
        client = stack.enter_context(Client(cluster))
    client.register_plugin(_warm_plugin(evaluate))
    return client


def run_dask(todo: list[tuple[str, dict]], task: Callable[[dict], Row], evaluate: Callable,
             record: Callable[[str, dict, Row], None], describe: Callable[[BaseException], str],
             scheduler: str | None, workers: int, allowed_failures: int, no_worker_timeout: float,
             batch: int | None) -> None:
    """Evaluate `todo` ((id, point) pairs) with `task` on Dask, `batch` points per task (None:
    `auto_batch`), calling `record(id, point, row)` as rows arrive (see the module docstring)."""
    from distributed import wait
    from distributed.scheduler import KilledWorker

    with ExitStack() as stack:
        client = start_cluster(stack, scheduler, workers, allowed_failures, evaluate)
        size = batch or auto_batch(len(todo), sum(client.nthreads().values()))
        queue = [todo[k: k + size] for k in range(0, len(todo), size)]
        queue.reverse()  # popped from the end, in order
        running: dict[Any, list[tuple[str, dict]]] = {}
        seen_workers = time.monotonic()

        def fill(threads: int) -> None:
            """Keep one batch in flight per worker thread, so a dying worker takes only its own batch down."""
            while len(running) < max(1, threads) and queue:
                items = queue.pop()
                key = f"sweep-batch-{items[0][0]}-{len(items)}"
                running[client.submit(run_batch, task, [p for _, p in items], key=key, pure=False)] = items

        fill(sum(client.nthreads().values()))
        while running:
            try:
                done = wait(list(running), timeout=_WATCH_PERIOD, return_when="FIRST_COMPLETED").done
            except TimeoutError:
                done = set()
            for future in done:
                items = running.pop(future)
                try:
                    rows = future.result()
                except KilledWorker as exc:
                    if len(items) > 1:  # find the culprit: its batch mates run again, each alone
                        queue.extend([item] for item in reversed(items))
                        future.release()
                        continue
                    rows = [{"status": "failed", "error": describe(exc), "seconds": None}]
                except Exception as exc:
                    raise SweepError(f"points {[pid for pid, _ in items]} failed outside the evaluator "
                                     f"({describe(exc)}); the finished points are saved and a rerun resumes") from exc
                for (pid, point), row in zip(items, rows):
                    record(pid, point, row)
                future.release()
            threads = sum(client.nthreads().values())
            if threads:
                seen_workers = time.monotonic()
            elif time.monotonic() - seen_workers > no_worker_timeout:
                raise SweepError(f"the Dask cluster has had no worker for {no_worker_timeout:g} s; the finished "
                                 "points are saved and a rerun resumes")
            fill(threads)
