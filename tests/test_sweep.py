"""Sweeps: spec expansion and ids, the resumable CSV table (truncated lines, failures, a killed
sweep), the CLI, and the Dask path on a real LocalCluster (a raising point, a worker-killing
point, an external scheduler). The evaluators are module-level so Dask workers can import them."""

import fcntl
import logging
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from crawler.cli import main
from crawler.experiments.sweep import ResultsTable, best_rows, evaluate_one, run_sweep, summary
from crawler.experiments.sweep_spec import RandomDesign, SweepSpec, parse_assignment, point_id, spec_from_args

KILL_X = 0.5  # a point with this x kills its worker process
RAISE_X = 0.75  # a point with this x raises


def quadratic(point):
    """Cheap deterministic evaluator; appends x to the file `point["log"]` (if given) to count calls."""
    if "log" in point:
        with open(point["log"], "a") as handle:
            handle.write(f"{point['x']!r}\n")
    x = point["x"]
    return {"speed": -(x - 0.3) ** 2 + point.get("y", 0), "energy": 2.0 * x, "label": f"x{x:g}"}


def flaky(point):
    """quadratic, except that it kills its process at x == KILL_X and raises at x == RAISE_X."""
    metrics = quadratic(point)
    if point["x"] == KILL_X:
        os._exit(3)
    if point["x"] == RAISE_X:
        raise ValueError(f"no gait at x={point['x']}")
    return metrics


def slow(point):
    time.sleep(0.15)
    return quadratic(point)


def _calls(log: Path) -> list[float]:
    return [float(line) for line in log.read_text().split()] if log.exists() else []


def _spec(log: Path, xs=(0.0, 0.25, 0.5, 0.75, 1.0)) -> SweepSpec:
    return SweepSpec(grid={"x": list(xs)}, fixed={"log": str(log)})


# --------------------------------------------------------------------------- spec


def test_grid_is_the_cartesian_product_with_fixed_values():
    spec = SweepSpec(grid={"gait": ["local", "global"], "compression": [0.05, 0.06, 0.07]}, fixed={"n_cycles": 3})
    points = spec.points()
    assert len(points) == 6 and spec.names == ("gait", "compression", "n_cycles")
    assert points[0] == {"gait": "local", "compression": 0.05, "n_cycles": 3}
    assert [p["compression"] for p in points[:3]] == [0.05, 0.06, 0.07]  # last name fastest
    assert len({point_id(p) for p in points}) == 6


def test_latin_hypercube_is_seeded_in_range_and_stratified():
    design = RandomDesign({"a": (1.0, 3.0), "b": (-1.0, 0.0)}, n=8, seed=4)
    samples = design.samples()
    assert samples == RandomDesign({"a": (1.0, 3.0), "b": (-1.0, 0.0)}, n=8, seed=4).samples()
    assert samples != RandomDesign({"a": (1.0, 3.0), "b": (-1.0, 0.0)}, n=8, seed=5).samples()
    a = np.array([s["a"] for s in samples])
    b = np.array([s["b"] for s in samples])
    assert sorted(np.floor((a - 1.0) / 2.0 * 8).astype(int)) == list(range(8))  # one sample per stratum
    assert sorted(np.floor((b + 1.0) * 8).astype(int)) == list(range(8))
    uniform = RandomDesign({"a": (1.0, 3.0)}, n=50, seed=0, method="uniform").samples()
    assert all(1.0 <= s["a"] < 3.0 for s in uniform)


def test_grid_crossed_with_random_design():
    spec = SweepSpec(grid={"gait": ["local", "global"]}, random=RandomDesign({"period_s": (1.0, 4.0)}, n=3))
    points = spec.points()
    assert len(points) == 6 and [p["gait"] for p in points] == ["local"] * 3 + ["global"] * 3
    assert [p["period_s"] for p in points[:3]] == [p["period_s"] for p in points[3:]]
    assert SweepSpec.from_dict(spec.to_dict()).points() == points


def test_point_id_is_order_free_and_equates_int_and_float():
    a = {"gait": "local", "period_s": 1, "compression": 0.05}
    assert point_id(a) == point_id(dict(reversed(list(a.items()))))
    assert point_id(a) == point_id({**a, "period_s": 1.0})
    assert point_id(a) != point_id({**a, "compression": 0.0500001})
    assert point_id({"flag": True}) != point_id({"flag": 1})
    assert len(point_id(a)) == 16 and int(point_id(a), 16) >= 0


@pytest.mark.parametrize("kwargs, message", [
    ({"grid": {"x": [1, 2]}, "fixed": {"x": 3}}, "both grid and fixed"),
    ({"grid": {"x": []}}, "has no values"),
    ({"grid": {"x": [1, 1.0]}}, "repeats a value"),
    ({"grid": {"x": "abc"}}, "must be a list"),
    ({"fixed": {"x": math.nan}}, "finite"),
    ({"fixed": {"x": [1]}}, "str, bool, int or float"),
    ({"fixed": {"status": 1}}, "reserved"),
    ({"fixed": {"a=b": 1}}, "parameter name"),
    ({}, "no parameters"),
])
def test_bad_specs_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SweepSpec(**kwargs)


@pytest.mark.parametrize("kwargs, message", [
    ({"ranges": {"x": (1.0, 1.0)}, "n": 3}, "lo < hi"),
    ({"ranges": {"x": (0.0, 1.0)}, "n": 0}, "n must be an integer >= 1"),
    ({"ranges": {"x": (0.0, 1.0)}, "n": 2, "method": "sobol"}, "method must be one of"),
    ({"ranges": {"x": ("a", 1.0)}, "n": 2}, "must be a number"),
    ({"ranges": {}, "n": 2}, "non-empty mapping"),
])
def test_bad_random_designs_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RandomDesign(**kwargs)


def test_command_line_assignments():
    assert parse_assignment("gait=local,global", "grid") == ("gait", ["local", "global"])
    assert parse_assignment("c=0.05:0.07:3", "grid") == ("c", [0.05, pytest.approx(0.06), 0.07])
    assert parse_assignment("n=1,2", "grid") == ("n", [1, 2])
    assert parse_assignment("p=-1:2.5", "random") == ("p", (-1.0, 2.5))
    assert parse_assignment("on=true", "fixed") == ("on", True)
    for text, kind in (("x", "grid"), ("x=1:2", "grid"), ("x=0:1:0", "grid"), ("x=1", "random"),
                       ("=1", "fixed"), ("x=a:b", "random")):
        with pytest.raises(ValueError, match="--"):
            parse_assignment(text, kind)


def test_spec_from_file_form_and_flags():
    base = {"grid": {"gait": ["local"]}, "random": {"ranges": {"a": [0, 1]}, "n": 2}}
    spec = spec_from_args(base, grid=["c=1,2"], random=["b=0:2"], fixed=["n_cycles=3"], seed=7)
    assert spec.names == ("gait", "c", "a", "b", "n_cycles") and spec.random.seed == 7 and len(spec.points()) == 4
    assert base == {"grid": {"gait": ["local"]}, "random": {"ranges": {"a": [0, 1]}, "n": 2}}  # not modified
    with pytest.raises(ValueError, match="already given"):
        spec_from_args(base, grid=["gait=global"])
    with pytest.raises(ValueError, match="--samples N"):
        spec_from_args(None, random=["b=0:2"])
    with pytest.raises(ValueError, match="need random ranges"):
        spec_from_args(None, grid=["c=1"], samples=3)
    with pytest.raises(ValueError, match="unknown sweep spec keys"):
        spec_from_args({"grids": {}}, grid=["c=1"])


# --------------------------------------------------------------------------- serial sweeps and the table


def test_serial_sweep_writes_rows_and_a_rerun_recomputes_nothing(tmp_path):
    log, out = tmp_path / "calls", tmp_path / "r.csv"
    lines = []
    rows = run_sweep(_spec(log, (0.0, 0.25)), quadratic, out, workers=1, progress=lines.append)
    assert [r["x"] for r in rows] == [0.0, 0.25] and all(r["status"] == "ok" for r in rows)
    assert rows[1]["speed"] == quadratic({"x": 0.25})["speed"] and rows[1]["label"] == "x0.25"
    assert rows[0]["id"] == point_id({"x": 0.0, "log": str(log)}) and rows[0]["seconds"] >= 0
    assert "[1/2] ok" in lines[1] and "points/s" in lines[1] and "ETA" in lines[2]
    assert ResultsTable.open(out).rows == {r["id"]: r for r in rows}  # the file holds what was returned
    assert run_sweep(_spec(log, (0.0, 0.25)), quadratic, out, workers=1, progress=None) == rows
    more = run_sweep(_spec(log, (0.0, 0.25, 1.0)), f"{__name__}:quadratic", out, workers=1, progress=None)
    assert _calls(log) == [0.0, 0.25, 1.0] and more[:2] == rows and len(more) == 3


def test_failed_points_are_recorded_and_rerun_only_when_asked(tmp_path):
    log, out = tmp_path / "calls", tmp_path / "r.csv"
    spec = _spec(log, (RAISE_X, 0.0))  # the first row has no metrics: the header widens at the second
    rows = run_sweep(spec, flaky, out, workers=1, progress=None)
    assert [r["status"] for r in rows] == ["failed", "ok"]
    assert rows[0]["error"].startswith("ValueError: no gait at x=0.75 (at test_sweep.py:")
    assert "in flaky" in rows[0]["error"] and rows[0]["speed"] is None
    assert ResultsTable.open(out).columns[:4] == ["id", "status", "error", "seconds"]
    run_sweep(spec, quadratic, out, workers=1, progress=None)
    assert _calls(log) == [RAISE_X, 0.0]  # not retried
    rows = run_sweep(spec, quadratic, out, workers=1, retry_failed=True, progress=None)
    assert _calls(log) == [RAISE_X, 0.0, RAISE_X] and [r["status"] for r in rows] == ["ok", "ok"]
    assert len(out.read_text().splitlines()) == 4  # header, failed, ok, retried ok: the last row wins
    assert ResultsTable.open(out).rows[rows[0]["id"]]["status"] == "ok"


@pytest.mark.parametrize("result, message", [
    ([1, 2], "must return a dict"),
    ({"speed": [1.0]}, "must be a scalar"),
    ({"status": "ok"}, "not one of"),
])
def test_bad_evaluator_results_are_failures(result, message):
    row = evaluate_one(lambda point: result, {"x": 1.0})
    assert row["status"] == "failed" and message in row["error"]


def echo(point):
    """Returns its parameter x as a metric x, as crawler.gaits.run.evaluate_point returns period_s."""
    return {"x": float(point["x"]), "twice": 2.0 * point["x"]}


def test_a_metric_named_like_a_parameter_gets_its_own_column(tmp_path):
    out = tmp_path / "r.csv"
    rows = run_sweep(SweepSpec(grid={"x": [6, 8]}), echo, out, workers=1, progress=None)
    assert [(r["x"], r["result.x"], r["twice"], r["status"]) for r in rows] == [(6, 6.0, 12, "ok"), (8, 8.0, 16, "ok")]
    assert ResultsTable.open(out).columns == ["id", "status", "error", "seconds", "x", "result.x", "twice"]
    with pytest.raises(ValueError, match="may not start with 'result.'"):
        SweepSpec(grid={"result.x": [1]})


def test_unknown_parameters_are_refused_before_any_point_runs(tmp_path):
    def evaluate(point):
        raise AssertionError("not run")

    evaluate.parameters = ("period_s", "compression")
    with pytest.raises(ValueError, match="unknown parameter 'periods_s'; did you mean 'period_s'\\? valid parameters: "
                                         "compression, period_s"):
        run_sweep(SweepSpec(grid={"periods_s": [6, 8]}), evaluate, tmp_path / "r.csv", workers=1, progress=None)


def test_the_lock_file_is_removed_when_the_sweep_ends(tmp_path):
    out = tmp_path / "r.csv"
    run_sweep(SweepSpec(grid={"x": [1]}), echo, out, workers=1, progress=None)
    assert out.exists() and not (tmp_path / "r.csv.lock").exists()

    def interrupt(point):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(SweepSpec(grid={"x": [2]}), interrupt, out, workers=1, progress=None)
    assert not (tmp_path / "r.csv.lock").exists() and len(ResultsTable.open(out).rows) == 1


@pytest.mark.slow  # the shipped robot law's kernel compiles (20-80 s) and two gait cycles run
def test_cli_period_sweep_with_the_default_evaluator(tmp_path, capsys):
    out = tmp_path / "r.csv"
    argv = ["sweep", "--grid", "period_s=16,22", "--fixed", "n_cycles=1", "warmup_cycles=0", "--serial", "--quiet",
            "--out", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    rows = list(ResultsTable.open(out).rows.values())
    assert [(r["period_s"], r["result.period_s"], r["status"]) for r in rows] == [(16, 16.0, "ok"), (22, 22.0, "ok")]
    assert all(r["stride_m"] > 0 for r in rows)


def test_truncated_last_line_is_repaired_and_its_point_recomputed(tmp_path):
    log, out = tmp_path / "calls", tmp_path / "r.csv"
    spec = _spec(log, (0.0, 0.25, 1.0))
    run_sweep(spec, quadratic, out, workers=1, progress=None)
    data = out.read_bytes()
    out.write_bytes(data[:-7])  # a crash in the middle of writing the last row
    lines = []
    rows = run_sweep(spec, quadratic, out, workers=1, progress=lines.append)
    assert "truncated last line" in lines[0]
    assert _calls(log) == [0.0, 0.25, 1.0, 1.0] and [r["status"] for r in rows] == ["ok"] * 3
    last = data.rstrip(b"\n").rfind(b"\n") + 1
    assert out.read_bytes()[:last] == data[:last] and out.read_bytes().count(b"\n") == data.count(b"\n")


def test_corrupt_tables_are_errors_not_silently_dropped(tmp_path):
    out = tmp_path / "r.csv"
    run_sweep(_spec(tmp_path / "calls", (0.0, 1.0)), quadratic, out, workers=1, progress=None)
    header, first, second = out.read_text().splitlines()
    out.write_text(f"{header}\n{first[:10]}\n{second}\n")
    with pytest.raises(ValueError, match="line 2 has .* fields"):
        ResultsTable.open(out)
    out.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not a sweep results table"):
        ResultsTable.open(out)


def test_a_second_sweep_on_a_locked_table_is_refused(tmp_path):
    out = tmp_path / "r.csv"
    with open(tmp_path / "r.csv.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        with pytest.raises(RuntimeError, match="another sweep is writing"):
            run_sweep(_spec(tmp_path / "calls"), quadratic, out, workers=1, progress=None)
    assert not out.exists()


@pytest.mark.parametrize("kwargs, message", [
    ({"workers": 0}, "workers must be"),
    ({"scheduler": "tcp://x:1", "workers": 2}, "excludes workers"),
    ({"allowed_failures": -1}, "allowed_failures"),
    ({"no_worker_timeout": 0}, "no_worker_timeout"),
    ({"evaluate": "tests.nowhere:f"}, "cannot import module"),
    ({"evaluate": "crawler.experiments.sweep:nothing"}, "has no function"),
    ({"evaluate": "crawler.experiments.sweep.evaluate_one"}, "module:function"),
])
def test_bad_run_arguments_are_rejected(tmp_path, kwargs, message):
    with pytest.raises(ValueError, match=message):
        run_sweep(_spec(tmp_path / "calls"), **{"evaluate": quadratic, "out": tmp_path / "r.csv", **kwargs})


def test_best_rows_and_summary():
    rows = [{"id": str(i), "status": "ok", "error": "", "speed": s} for i, s in enumerate([1.0, 3.0, math.nan, 2.0])]
    rows.append({"id": "9", "status": "failed", "error": "ValueError: boom", "speed": None})
    assert [r["speed"] for r in best_rows(rows, "speed", k=2)] == [3.0, 2.0]
    assert [r["speed"] for r in best_rows(rows, "speed", k=5, maximize=False)] == [1.0, 2.0, 3.0]
    text = summary(rows, "speed", k=1)
    assert text.startswith("4 ok, 1 failed") and "ValueError: boom" in text
    assert text.splitlines()[-1].split() == ["1", "3"]  # id, speed of the best row
    with pytest.raises(ValueError, match="no row has the metric 'pace'"):
        best_rows(rows, "pace")
    assert best_rows(rows[-1:], "pace") == [] and summary(rows[-1:], "pace").startswith("0 ok, 1 failed")


def test_cli_sweep_prints_the_summary_and_best_rows(tmp_path, capsys):
    out = tmp_path / "r.csv"
    spec = tmp_path / "spec.json"
    spec.write_text('{"grid": {"y": [0, 1]}}')
    argv = ["sweep", str(spec), "--grid", "x=0:0.6:3", "--serial", "--out", str(out), "--best", "speed",
            "--top", "2", "--evaluator", f"{__name__}:quadratic"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "[6/6] ok" in captured.err
    assert captured.out.startswith("6 ok, 0 failed") and "best 2 by speed (largest)" in captured.out
    best = captured.out.splitlines()[-2].split()  # the best row: y = 1, x = 0.3
    assert best[1:3] == ["1", "0.3"]
    assert main(argv + ["--quiet"]) == 0 and capsys.readouterr().err == ""
    failing = ["sweep", "--grid", f"x={RAISE_X},0", "--serial", "--out", str(tmp_path / "f.csv"),
               "--evaluator", f"{__name__}:flaky"]
    assert main(failing) == 1  # a failed point: exit status 1
    assert capsys.readouterr().out.startswith("1 ok, 1 failed")
    assert main(argv[:-2] + ["--best", "speed:low"]) == 2
    assert "METRIC:min" in capsys.readouterr().err


@pytest.mark.faults
def test_killed_sweep_process_loses_nothing_and_a_rerun_completes(tmp_path):
    log, out = tmp_path / "calls", tmp_path / "r.csv"
    xs = [i / 10 for i in range(12)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent.parent), str(Path(__file__).parent)])}
    process = subprocess.Popen(
        [sys.executable, "-m", "crawler", "sweep", "--grid", "x=" + ",".join(map(str, xs)), "--fixed", f"log={log}",
         "--serial", "--quiet", "--out", str(out), "--evaluator", "test_sweep:slow"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while len(_calls(log)) < 4 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    stderr = process.communicate()[1].decode()
    assert process.returncode == -signal.SIGKILL, stderr
    kept = ResultsTable.open(out).rows
    assert 3 <= len(kept) < len(xs)
    before = len(_calls(log))
    rows = run_sweep(_spec(log, xs), quadratic, out, workers=1, progress=None)
    assert [r["x"] for r in rows] == xs and all(r["status"] == "ok" for r in rows)
    assert _calls(log)[before:] == [r["x"] for r in rows if r["id"] not in kept]  # only the unfinished ones
    assert all(ResultsTable.open(out).rows[pid] == row for pid, row in kept.items())


# --------------------------------------------------------------------------- Dask


def test_a_warm_start_runs_once_per_process(monkeypatch):
    """A second client of a cluster registers the warm-start plugin again; warm workers skip the hook."""
    import types

    from crawler.experiments import cluster

    calls = []
    module = types.ModuleType("warm_start_probe")
    module.warm_start = lambda: calls.append(1)
    module.evaluate = lambda point: {}
    module.evaluate.__module__ = module.__name__
    monkeypatch.setitem(sys.modules, module.__name__, module)
    monkeypatch.setattr(cluster, "_WARMED", set())
    cluster.warm_start(module.evaluate)
    cluster.warm_start(module.evaluate)
    assert calls == [1]
    cluster.warm_start(quadratic)  # a module without a hook is fine, and remembered too
    assert calls == [1] and quadratic.__module__ in cluster._WARMED


@pytest.mark.slow  # cluster start-up and a worker restart: 3 s on an idle machine, 20-30 s on a loaded one
def test_local_cluster_keeps_results_through_a_raising_and_a_worker_killing_point(tmp_path):
    log, out = tmp_path / "calls", tmp_path / "r.csv"
    xs = (0.0, 0.125, 0.25, 0.375, KILL_X, 0.625, RAISE_X, 1.0)
    rows = run_sweep(_spec(log, xs), flaky, out, workers=2, allowed_failures=0, progress=None)
    status = {r["x"]: r["status"] for r in rows}
    assert [x for x in xs if status[x] == "failed"] == [KILL_X, RAISE_X] and len(rows) == len(xs)
    errors = {r["x"]: r["error"] for r in rows}
    assert errors[KILL_X].startswith("KilledWorker") and errors[RAISE_X].startswith("ValueError")
    calls = _calls(log)
    assert calls.count(KILL_X) == 1 and sorted(set(calls)) == sorted(xs)  # run allowed_failures + 1 times
    # a result still on the dying worker (finished, not yet fetched by the client) is recomputed by Dask
    assert all(calls.count(x) <= 2 for x in xs)
    for row in rows:
        if row["status"] == "ok":
            assert row["speed"] == quadratic({"x": row["x"]})["speed"]
    rows = run_sweep(_spec(log, xs), quadratic, out, workers=1, retry_failed=True, progress=None)
    assert _calls(log)[len(calls):] == [KILL_X, RAISE_X] and all(r["status"] == "ok" for r in rows)


def test_a_cluster_without_workers_stops_the_sweep_instead_of_hanging(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=True, dashboard_address=None, silence_logs=logging.ERROR) as cluster:
        with pytest.raises(RuntimeError, match="no worker for 0.5 s"):
            run_sweep(_spec(tmp_path / "calls"), quadratic, tmp_path / "r.csv", scheduler=cluster.scheduler_address,
                      no_worker_timeout=0.5, progress=None)
    assert ResultsTable.open(tmp_path / "r.csv").rows == {}


@pytest.mark.slow  # cluster start-up: 2 s on an idle machine, 5-25 s on a loaded one
def test_existing_scheduler_gives_the_serial_results_and_overhead_is_printed(tmp_path):
    from distributed import LocalCluster

    spec = SweepSpec(grid={"x": list(np.linspace(0.0, 1.0, 40))})
    start = time.perf_counter()
    serial = run_sweep(spec, quadratic, tmp_path / "serial.csv", workers=1, progress=None)
    rate_serial = len(serial) / (time.perf_counter() - start)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.ERROR) as cluster:
        start = time.perf_counter()
        remote = run_sweep(spec, quadratic, tmp_path / "dask.csv", scheduler=cluster.scheduler_address, progress=None)
        rate_dask = len(remote) / (time.perf_counter() - start)
    assert [{k: v for k, v in r.items() if k != "seconds"} for r in remote] == \
        [{k: v for k, v in r.items() if k != "seconds"} for r in serial]
    print(f"\ntrivial evaluator, {len(serial)} points: serial {rate_serial:.0f} points/s, "
          f"LocalCluster (2 workers, existing scheduler) {rate_dask:.0f} points/s")


def test_batches_cover_the_points_and_a_batch_evaluates_in_order():
    from crawler.experiments.cluster import MAX_AUTO_BATCH, auto_batch, run_batch

    assert auto_batch(8, 2) == 1 and auto_batch(40, 2) == 5 and auto_batch(10_000, 2) == MAX_AUTO_BATCH
    assert auto_batch(0, 0) == 1
    points = [{"x": x} for x in (0.0, 0.5, 1.0)]
    rows = run_batch(lambda p: evaluate_one(quadratic, p), points)
    assert [r["speed"] for r in rows] == [quadratic(p)["speed"] for p in points]
    with pytest.raises(ValueError, match="batch"):
        run_sweep(SweepSpec(grid={"x": [1]}), quadratic, "r.csv", batch=0)


@pytest.mark.slow  # cluster start-up and a worker restart: 3 s on an idle machine, 20-30 s on a loaded one
def test_batched_sweep_gives_the_serial_rows_and_a_killed_batch_blames_only_its_culprit(tmp_path):
    log = tmp_path / "calls"
    xs = tuple(np.linspace(0.0, 1.0, 9))
    serial = run_sweep(_spec(log, xs), quadratic, tmp_path / "serial.csv", workers=1, progress=None)
    batched = run_sweep(_spec(log, xs), quadratic, tmp_path / "batched.csv", workers=2, batch=3, progress=None)

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(batched) == strip(serial)
    # KILL_X shares its batch of 3: it dies there and alone (allowed_failures 0), its mates get their rows
    xs = (0.0, 0.125, KILL_X, 0.625, 1.0, 0.875)
    rows = run_sweep(_spec(log, xs), flaky, tmp_path / "killed.csv", workers=2, batch=3, allowed_failures=0,
                     progress=None)
    status = {r["x"]: r["status"] for r in rows}
    assert [x for x in xs if status[x] == "failed"] == [KILL_X] and len(rows) == len(xs)
    assert next(r for r in rows if r["x"] == KILL_X)["error"].startswith("KilledWorker")
