"""Worker processes die with their parent (fe_surrogate.numerics.workers): a killed FE job leaves
no orphan holding gigabytes. Marked `faults` (the fault suite; CI runs it)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fe_surrogate.numerics.workers import worker_pool

ROOT = Path(__file__).resolve().parents[1]


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.add(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state not in ("Z", "X")  # a zombie has exited: it holds no memory


def _wait_for(condition, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if condition():
            return True
        time.sleep(0.1)
    return condition()


def _kill_and_check_workers(proc: subprocess.Popen, workers: set[int], sig: signal.Signals, what: str,
                            timeout: float = 10.0) -> None:
    """Send `sig` to `proc`; every one of `workers` must be gone within `timeout` s after it exits."""
    proc.send_signal(sig)
    proc.wait(timeout=3 * timeout)
    assert _wait_for(lambda: not any(_alive(w) for w in workers), timeout=timeout), \
        f"{what} {sorted(w for w in workers if _alive(w))} outlived their parent ({sig.name})"


def test_worker_pool_rejects_bad_worker_counts():
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="workers"):
            worker_pool(bad)


def _square(x):
    return x * x


def test_worker_pool_runs_and_initializes():
    with worker_pool(2) as pool:
        assert list(pool.map(_square, range(5))) == [0, 1, 4, 9, 16]


_SCRIPT = """
import sys, time
from fe_surrogate.numerics.workers import worker_pool
pool = worker_pool(2)
list(pool.map(abs, range(4)))  # workers started
print("ready", flush=True)
time.sleep(600)
"""


@pytest.mark.faults
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_die_with_a_killed_parent(sig, tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT], cwd=ROOT, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert proc.stdout.readline().strip() == "ready"
        workers = _children(proc.pid)
        assert len(workers) >= 2
        _kill_and_check_workers(proc, workers, sig, "workers")
    finally:
        proc.kill()


@pytest.mark.faults
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_landscape_leaves_no_worker(sig, tmp_path):
    """The real job: `python -m fe_surrogate landscape` (two worker processes) killed mid-run."""
    proc = subprocess.Popen([sys.executable, "-m", "fe_surrogate", "landscape", "--out", str(tmp_path / "l"),
                             "--order", "2", "--level", "1", "--arc-factor", "2"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert _wait_for(lambda: len(_children(proc.pid)) >= 2 or proc.poll() is not None, timeout=120)
        assert proc.poll() is None, "the landscape finished before its workers could be killed"
        time.sleep(1.0)
        _kill_and_check_workers(proc, _children(proc.pid), sig, "landscape workers")
    finally:
        proc.kill()


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        children = _children(todo.pop())
        found |= children
        todo.extend(children)
    return found


@pytest.mark.faults
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_killed_cluster_sweep_leaves_no_worker(sig, tmp_path):
    """`crawler sweep` on its embedded Dask LocalCluster (a nanny and a worker process per worker)
    killed mid-run leaves none of them behind."""
    log = tmp_path / "calls"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "tests")])}
    proc = subprocess.Popen([sys.executable, "-m", "crawler", "sweep", "--grid", "x=" + ",".join(str(i / 10) for i in range(200)),
                             "--fixed", f"log={log}", "--workers", "2", "--quiet", "--out", str(tmp_path / "r.csv"),
                             "--evaluator", "test_sweep:slow"], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=env)
    workers: set[int] = set()
    try:
        assert _wait_for(lambda: (log.exists() and len(log.read_text().split()) >= 2) or proc.poll() is not None,
                         timeout=180)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        workers = _descendants(proc.pid)
        assert len(workers) >= 2, workers  # the cluster's processes are running points
        _kill_and_check_workers(proc, workers, sig, "sweep workers", timeout=20.0)
    finally:
        proc.kill()
        for pid in workers:  # clean up after a failed check, so no orphan outlives the test
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
