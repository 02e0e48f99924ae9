"""Gait sweeps at scale: run an evaluator over the points of a `SweepSpec`, resumably, in parallel.

`run_sweep(spec, evaluate, out)` evaluates every point of the spec (see
crawler.experiments.sweep_spec) with `evaluate(point: dict) -> dict of scalar metrics`
(default "crawler.gaits.run:evaluate_point", imported only when the sweep
runs) and writes one row per point to the results table `out`, a CSV file.

Results table
    Columns: id, status ("ok" or "failed"), error (one line, None when ok),
    seconds (wall time of the evaluation on its worker, s; None for a point
    whose worker died), the parameters,
    then the metrics (in the order they first appeared). Parameters and
    metrics are separate namespaces: a metric named like a parameter of the
    point (an evaluator echoing its input, e.g. `period_s`) is recorded as
    `result.<name>` (METRIC_PREFIX), so `--grid period_s=6,8` works. A row is appended,
    flushed and fsync'ed as soon as its point finishes, as one whole line
    written by one O_APPEND write (no value holds a newline: strings are
    flattened to one line), so a killed sweep loses only the points that were
    running. Creating the file and widening its header (a metric seen for the
    first time) rewrite it to a temporary file that atomically replaces it.
    On open, a truncated last line (a write cut by a crash) is cut off the
    file; any other malformed line is an error, never silently dropped.
    A rerun resumes: points whose id (a hash of all their parameters) has an
    "ok" row are not recomputed, nor are "failed" ones unless retry_failed;
    the last row of an id wins. One results file belongs to one evaluator.
    An advisory lock (`out` + ".lock") keeps two sweeps off one file; it is
    removed when the sweep ends, also by Ctrl-C (KeyboardInterrupt: the rows
    finished so far stay in the table).

    Why CSV, not Parquet: a Parquet file is written whole (row groups and a
    footer), so it cannot take one row per finished point, and a crash while
    writing it loses the file; it would also add pyarrow (~100 MB). A CSV
    takes appends of whole lines, survives a kill with at most one cut line,
    and is read by every tool (numpy, pandas, a spreadsheet). Values are read
    back as int, float, true/false, else string ("" is None).

Execution
    workers=1 (CLI --serial or --workers 1): in this process, no Dask; for
    debugging (breakpoints, tracebacks, profilers); an evaluator that kills
    the process (segfault, os._exit) ends the sweep there, the finished rows
    kept. workers=None or N > 1: an
    embedded `distributed.LocalCluster`, one worker process per core (or N),
    one thread each. scheduler="tcp://host:port": an existing Dask cluster
    (`dask scheduler` + `dask worker` on other machines, dask-jobqueue on a
    SLURM/PBS cluster, ...); its workers must be able to import the evaluator.
    Points run in batches, several per task (`batch`), and every worker first
    runs the evaluator module's `warm_start()` (crawler.experiments.cluster).
    The client keeps exactly as many batches in flight as the cluster has
    worker threads (re-read at every completion, so a growing or shrinking
    cluster is followed) and writes each row as its batch returns
    (`distributed.wait`, first completed). The evaluator's exceptions are caught on the
    worker and recorded as "failed" rows with the exception and where it was
    raised.

    A worker process that dies (segfault, os._exit, out of memory, a machine
    that disappears) is restarted by its nanny, and Dask reruns the point on
    another worker; a point that has been on `allowed_failures` + 1 dying
    workers is recorded as failed ("KilledWorker: ..."); a batch of several
    points whose worker died is rerun point by point, so its innocent points
    get their rows (each rerun once more). Because the client
    keeps only one batch per worker thread in flight, a death normally blames
    only the batch that was running; while a dead worker restarts, though,
    the scheduler may queue another point behind the crashing one on a
    surviving worker, and that point is then rerun too (its own count goes
    up by one). Hence the default allowed_failures = 2: a crashing point costs
    three worker restarts (about 2 s each), and an innocent point is recorded
    failed only after sharing a worker with crashing points three times.
    A result lives on its worker until the client fetches it (milliseconds):
    a point that finished on a worker which dies before that fetch is
    recomputed by Dask (seen in tests), never lost and never counted.
    (On an existing cluster the scheduler's own setting
    `distributed.scheduler.allowed-failures` applies, Dask's default 3.) If
    the cluster has had no worker for `no_worker_timeout` s (all died and
    did not come back: seen on an overloaded machine), the scheduler is lost,
    or a point fails outside the evaluator (the
    evaluator cannot be imported on a worker, ...), the sweep stops with a
    SweepError (a RuntimeError); the finished rows are on disk and a rerun resumes.

    Why Dask distributed, not Ray: it is pure Python from PyPI (Ray is a
    large binary wheel, not built for every Python/platform); a LocalCluster
    starts inside the process in about two seconds with no daemon, and runs
    as well on 2 cores as on many; the same client code talks to a remote
    scheduler, and dask-jobqueue/dask-kubernetes start one on HPC or cloud
    machines; worker death is detected and reported (KilledWorker) instead of
    hanging the sweep.

Progress
    One line per finished point on stderr (or to the `progress` callable):
    count, status, id, points per second and the estimated time left.
"""

from __future__ import annotations

import csv
import difflib
import importlib
import io
import math
import os
import sys
import time
import traceback
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from crawler.experiments.cluster import SweepError, run_dask
from crawler.experiments.sweep_spec import METRIC_PREFIX, RESERVED, SweepSpec, point_id
from fe_surrogate.numerics.paths import exclusive_lock, output_file

DEFAULT_EVALUATOR = "crawler.gaits.run:evaluate_point"
Evaluator = Callable[[dict], Mapping[str, Any]]
Row = dict[str, Any]


# --------------------------------------------------------------------------- evaluator


def resolve_evaluator(evaluate: str | Evaluator) -> Evaluator:
    """The evaluator callable from a callable or a "package.module:function" path."""
    if callable(evaluate):
        return evaluate
    if not isinstance(evaluate, str) or evaluate.count(":") != 1:
        raise ValueError(f"evaluator must be a callable or a 'package.module:function' path, got {evaluate!r}")
    module_name, func_name = evaluate.split(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"evaluator {evaluate!r}: cannot import module {module_name!r} ({exc})") from exc
    func = getattr(module, func_name, None)
    if not callable(func):
        raise ValueError(f"evaluator {evaluate!r}: module {module_name!r} has no function {func_name!r}")
    return func


def _one_line(text: str) -> str:
    return " | ".join(part for part in str(text).splitlines() if part.strip()) or ""


def _describe(exc: BaseException) -> str:
    """One line: "Type: message (at file.py:line in function)", innermost frame."""
    where = traceback.extract_tb(exc.__traceback__)
    at = f" (at {Path(where[-1].filename).name}:{where[-1].lineno} in {where[-1].name})" if where else ""
    return _one_line(f"{type(exc).__name__}: {exc}") + at


def accepted_parameters(evaluate: Evaluator) -> tuple[str, ...] | None:
    """The parameter names an evaluator takes: its `parameters` attribute, else its module's
    `POINT_KEYS` (crawler.gaits.run.POINT_KEYS for the default evaluator), else None (not known)."""
    names = getattr(evaluate, "parameters", None)
    if names is None:
        names = getattr(sys.modules.get(getattr(evaluate, "__module__", "") or ""), "POINT_KEYS", None)
    return None if names is None else tuple(names)


def check_parameters(spec: SweepSpec, accepted: tuple[str, ...] | None) -> None:
    """ValueError naming the first parameter of `spec` not in `accepted` (None: no check), with
    the closest accepted name and the list of all of them."""
    if accepted is None:
        return
    for name in spec.names:
        if name not in accepted:
            close = difflib.get_close_matches(name, accepted, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ValueError(f"unknown parameter {name!r}; {hint}valid parameters: {', '.join(sorted(accepted))}")


def metric_column(name: str, point: Mapping[str, Any]) -> str:
    """The table column of metric `name` of a point: the name, or `result.<name>` when the point
    has a parameter of that name."""
    return METRIC_PREFIX + name if name in point else name


def _check_metrics(metrics: object) -> dict[str, Any]:
    if not isinstance(metrics, Mapping):
        raise ValueError(f"the evaluator must return a dict of metrics, got {type(metrics).__name__}")
    checked = {}
    for name, value in metrics.items():
        if not isinstance(name, str) or not name or name in RESERVED:
            raise ValueError(f"metric name {name!r} is not allowed: it must be a non-empty string, "
                             f"not one of {RESERVED}")
        if isinstance(value, np.generic):
            value = value.item()
        if value is not None and not isinstance(value, (str, bool, int, float)):
            raise ValueError(f"metric {name!r} must be a scalar (str, bool, int, float or None), "
                             f"got {type(value).__name__}")
        checked[name] = value
    return checked


def evaluate_one(evaluate: Evaluator, point: Mapping[str, Any]) -> Row:
    """Run the evaluator on one point: {"status", "error", "seconds", **metrics}; never raises an Exception."""
    start = time.perf_counter()
    try:
        metrics = _check_metrics(evaluate(dict(point)))
        status, error = "ok", ""
    except Exception as exc:  # noqa: BLE001 - every evaluator failure becomes a "failed" row
        metrics, status, error = {}, "failed", _describe(exc)
    return {"status": status, "error": error, "seconds": time.perf_counter() - start, **metrics}


# --------------------------------------------------------------------------- results table


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return _one_line(value) if isinstance(value, str) else str(value)


def _parse(cell: str) -> Any:
    if cell == "":
        return None
    for kind in (int, float):
        try:
            return kind(cell)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(cell, cell)


def _csv_lines(rows: list[list[str]]) -> bytes:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue().encode()


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # directories cannot be opened on some platforms
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class ResultsTable:
    """The sweep's CSV results table: rows by point id (the last row of an id wins).

    Open with `ResultsTable.open(path)`; `append(row)` writes one row durably.
    """

    def __init__(self, path: Path, columns: list[str], rows: dict[str, Row], repaired_bytes: int = 0):
        self.path = path
        self.columns = columns
        self.rows = rows
        self.repaired_bytes = repaired_bytes  # bytes of a truncated last line cut off on open

    @classmethod
    def open(cls, path: str | Path) -> ResultsTable:
        """Load the table (an absent or empty file is an empty table), repairing a truncated last line."""
        path = Path(path)
        if not path.exists():
            return cls(path, list(RESERVED), {})
        data = path.read_bytes()
        cut = data.rfind(b"\n") + 1
        repaired = len(data) - cut
        if repaired:
            os.truncate(path, cut)
            data = data[:cut]
        if not data:
            return cls(path, list(RESERVED), {}, repaired)
        lines = csv.reader(io.StringIO(data.decode()))
        header = next(lines)
        if tuple(header[: len(RESERVED)]) != RESERVED or len(set(header)) != len(header):
            raise ValueError(f"{path} is not a sweep results table: its header must start with "
                             f"{', '.join(RESERVED)} and name each column once, got {header}")
        rows = {}
        for number, cells in enumerate(lines, start=2):
            if len(cells) != len(header):
                raise ValueError(f"{path} line {number} has {len(cells)} fields, the header {len(header)}: the table "
                                 "is corrupt (only a truncated last line is repaired automatically)")
            row = {name: _parse(cell) for name, cell in zip(header, cells)}
            row["id"] = cells[0]  # ids stay strings even when all digits
            rows[row["id"]] = row
        return cls(path, header, rows, repaired)

    def row(self, pid: str) -> Row:
        """The row of point id `pid` with every column of the table (None where it has no value)."""
        row = self.rows[pid]
        return {name: row.get(name) for name in self.columns}

    def append(self, row: Row) -> None:
        """Write one row (keys: id, status, error, seconds, parameters, metrics) to disk, durably.

        The row is kept as it will read back from the file, so a resumed table equals a fresh one.
        """
        self.rows[row["id"]] = {name: value if name == "id" else _parse(_format(value)) for name, value in row.items()}
        new = [name for name in row if name not in self.columns]
        if new or not self.path.exists() or self.path.stat().st_size == 0:
            self.columns += new
            self._rewrite()
            return
        data = _csv_lines([[_format(row.get(name)) for name in self.columns]])
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)

    def _rewrite(self) -> None:
        """Replace the file atomically by the header and all rows (temporary file, fsync, os.replace)."""
        lines = [self.columns] + [[_format(r.get(name)) for name in self.columns] for r in self.rows.values()]
        tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.tmp")
        with open(tmp, "wb") as handle:
            handle.write(_csv_lines(lines))
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, self.path)
        _fsync_dir(self.path.parent)


def _locked(path: Path):
    """Context manager: an exclusive lock on `path`.lock while the sweep writes `path`
    (fe_surrogate.numerics.paths.exclusive_lock: removed on the way out, a killed sweep's lock taken over)."""
    lock = path.with_name(path.name + ".lock")

    def busy(pid: int | None) -> SweepError:
        holder = f"pid {pid} holds" if pid else "it holds"
        return SweepError(f"another sweep is writing {path} ({holder} {lock}); wait for it or choose another --out")

    return exclusive_lock(lock, busy)


# --------------------------------------------------------------------------- progress


@dataclass
class Progress:
    """Count, rate and estimated time left of the points run in this call."""

    total: int
    done: int = 0
    failed: int = 0
    start: float = field(default_factory=time.perf_counter)  # s, time.perf_counter
    first: float | None = None  # s, when the first point finished (the rate is timed from it: no start-up cost)

    def update(self, row: Row) -> str:
        """Count one finished row; the progress line for it."""
        self.done += 1
        self.failed += row["status"] != "ok"
        now = time.perf_counter()
        elapsed = now - self.start
        if self.first is None:
            self.first = now
            rate = 1 / elapsed if elapsed > 0 else math.inf
        else:
            rate = (self.done - 1) / (now - self.first) if now > self.first else math.inf
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = len(str(self.total))
        seconds = "?" if row["seconds"] is None else f"{row['seconds']:.3g}"
        return (f"[{self.done:{width}d}/{self.total}] {row['status']:6s} {row['id']}  {seconds} s  "
                f"{self.failed} failed  {rate:.3g} points/s  elapsed {_duration(elapsed)}  ETA {_duration(eta)}")


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    minutes, secs = divmod(round(seconds), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def to_stderr(line: str) -> None:
    """The default progress sink: the line on stderr, flushed."""
    print(line, file=sys.stderr, flush=True)


# --------------------------------------------------------------------------- execution


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _run_serial(todo: list[tuple[str, dict]], evaluate: Evaluator, record: Callable[[str, dict, Row], None]) -> None:
    for pid, point in todo:
        record(pid, point, evaluate_one(evaluate, point))


def results_path(out: str | Path) -> Path:
    """The results table's real path: symlinks resolved (so the lock and the rewrites go to the file
    itself, and two sweeps through different links to one table exclude each other), and a regular
    file or a new name (a folder, device or pipe is refused: a sweep reads its table whole on resume);
    fe_surrogate.numerics.paths.output_file.

    Raises:
        ValueError: an empty name, an existing path that is not a regular file, or a place this
            process cannot write.
    """
    return output_file(out, "out")


def run_sweep(spec: SweepSpec, evaluate: str | Evaluator = DEFAULT_EVALUATOR, out: str | Path = "sweep.csv",
              scheduler: str | None = None, workers: int | None = None, retry_failed: bool = False,
              allowed_failures: int = 2, no_worker_timeout: float = 120.0,
              progress: Callable[[str], None] | None = to_stderr, batch: int | None = None) -> list[Row]:
    """Evaluate the spec's points not yet in the results table `out`; the table rows of all its points.

    spec: the points (crawler.experiments.sweep_spec.SweepSpec).
    evaluate: callable point -> dict of scalar metrics, or its "module:function" path.
    out: the CSV results table, created or resumed.
    scheduler: address of an existing Dask scheduler ("tcp://host:port"); None: embedded or serial.
    workers: None: a LocalCluster with one worker per core; 1: serial in this process; N > 1: LocalCluster of N.
    retry_failed: also rerun points whose last row is "failed".
    allowed_failures: embedded cluster only: a point whose workers die is run at most allowed_failures + 1
        times, then recorded failed.
    no_worker_timeout: Dask only: stop (SweepError) when the cluster has had no worker for this long (s).
    progress: called with one line per finished point (and a start line); None: silent.
    batch: Dask only: points per task (crawler.experiments.cluster); None: about four batches per
        worker thread, at most 8 points each.
    Returns one row per point that has one, in the spec's order (see the module docstring for the columns).

    Raises:
        ValueError: bad arguments, or a parameter the evaluator does not take (`accepted_parameters`).
        SweepError: another sweep holds `out`, or the Dask cluster cannot go on.
    """
    if not isinstance(spec, SweepSpec):
        raise ValueError(f"spec must be a SweepSpec, got {type(spec).__name__}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be None (all cores) or an integer >= 1, got {workers!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or workers is not None):
        raise ValueError(f"scheduler must be an address string and excludes workers, got {scheduler!r}, {workers!r}")
    if isinstance(allowed_failures, bool) or not isinstance(allowed_failures, int) or allowed_failures < 0:
        raise ValueError(f"allowed_failures must be an integer >= 0, got {allowed_failures!r}")
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise ValueError(f"batch must be None (automatic) or an integer >= 1, got {batch!r}")
    if not (isinstance(no_worker_timeout, (int, float)) and no_worker_timeout > 0):
        raise ValueError(f"no_worker_timeout must be a positive number of seconds, got {no_worker_timeout!r}")
    evaluator = resolve_evaluator(evaluate)
    check_parameters(spec, accepted_parameters(evaluator))
    path = results_path(out)
    points = {point_id(p): p for p in spec.points()}
    report = progress or (lambda line: None)
    with _locked(path):
        table = ResultsTable.open(path)
        if table.repaired_bytes:
            report(f"sweep: cut a truncated last line ({table.repaired_bytes} bytes) off {path}")

        def wanted(pid: str) -> bool:
            row = table.rows.get(pid)
            return row is None or (retry_failed and row["status"] != "ok")

        todo = [(pid, p) for pid, p in points.items() if wanted(pid)]
        serial = scheduler is None and (workers == 1 or len(todo) <= 1)
        engine = "serial" if serial else scheduler or f"LocalCluster({workers or _cores()} workers)"
        report(f"sweep: {len(points)} points, {len(points) - len(todo)} already in {path}, "
               f"{len(todo)} to run ({engine})")
        counter = Progress(len(todo))

        def record(pid: str, point: dict, result: Row) -> None:
            row = {"id": pid, "status": result["status"], "error": result["error"], "seconds": result["seconds"],
                   **point, **{metric_column(k, point): v for k, v in result.items() if k not in RESERVED}}
            table.append(row)
            report(counter.update(row))

        if serial:
            _run_serial(todo, evaluator, record)
        elif todo:
            run_dask(todo, partial(evaluate_one, evaluator), evaluator, record, _describe, scheduler, workers or _cores(),
                     allowed_failures, no_worker_timeout, batch)
    return [table.row(pid) for pid in points if pid in table.rows]


# --------------------------------------------------------------------------- summary


def best_rows(rows: list[Row], metric: str, k: int = 5, maximize: bool = True) -> list[Row]:
    """The k "ok" rows with the largest (or smallest) finite numeric `metric`."""
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    scored = [r for r in rows if r["status"] == "ok" and isinstance(r.get(metric), (int, float))
              and not isinstance(r.get(metric), bool) and math.isfinite(r[metric])]
    if not scored and any(r["status"] == "ok" for r in rows) and not any(metric in r for r in rows):
        names = sorted({name for r in rows for name in r} - set(RESERVED))
        raise ValueError(f"no row has the metric {metric!r}; columns: {', '.join(names)}")
    return sorted(scored, key=lambda r: r[metric], reverse=maximize)[:k]


def _short(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else _format(value)


def summary(rows: list[Row], metric: str | None = None, k: int = 5, maximize: bool = True) -> str:
    """A short text summary: counts, the first errors, and the best rows by `metric`."""
    failed = [r for r in rows if r["status"] != "ok"]
    lines = [f"{len(rows) - len(failed)} ok, {len(failed)} failed"]
    lines += [f"  failed {r['id']}: {r['error']}" for r in failed[:5]]
    if len(failed) > 5:
        lines.append(f"  ... and {len(failed) - 5} more failed")
    if metric is not None:
        best = best_rows(rows, metric, k, maximize)
        columns = [c for c in (best[0] if best else {}) if c not in ("status", "error", "seconds")]
        lines.append(f"best {len(best)} by {metric} ({'largest' if maximize else 'smallest'}):")
        cells = [columns] + [[_short(r.get(c)) for c in columns] for r in best]
        widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
        lines += ["  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)) for row in cells]
    return "\n".join(lines)
