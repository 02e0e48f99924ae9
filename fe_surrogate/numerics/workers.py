"""Process pools whose workers die with the process that started them.

A `ProcessPoolExecutor` worker outlives its parent when the parent is killed
(SIGKILL, or SIGTERM as `timeout` and CI send it): the worker keeps waiting on
its call queue, holding its model's memory (1.5-1.9 GB on the default mesh),
parented to init. `worker_pool` starts each worker with two guards:

* on Linux, ``prctl(PR_SET_PDEATHSIG, SIGKILL)``: the kernel kills the worker
  the moment its parent exits, however it exits;
* everywhere, a daemon thread that polls the parent's pid every
  `WATCH_INTERVAL_S` seconds and ends the worker when the parent is gone (the
  fallback where prctl is missing, and for a parent that dies between fork and
  prctl).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

WATCH_INTERVAL_S = 0.5  # how often a worker checks that its parent is alive (s)
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _set_parent_death_signal() -> bool:
    """Ask the kernel to SIGKILL this process when its parent exits (Linux); True if it took."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int) -> None:
    while True:
        if os.getppid() != parent_pid:
            os._exit(1)  # the parent is gone: nothing will read our results
        time.sleep(WATCH_INTERVAL_S)


def die_with_parent(parent_pid: int) -> None:
    """Tie this (worker) process's life to the process `parent_pid` that started it."""
    _set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the guard was set
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True, name="parent-watch").start()


def _init_guarded(parent_pid: int, initializer: Callable | None, initargs: tuple) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def worker_pool(workers: int, initializer: Callable | None = None, initargs: tuple = (),
                mp_context=None) -> ProcessPoolExecutor:
    """A `ProcessPoolExecutor` of `workers` processes that die with this process (module docstring);
    `initializer(*initargs)` runs in each worker after the guard is set."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    return ProcessPoolExecutor(workers, mp_context=mp_context or multiprocessing.get_context(),
                               initializer=_init_guarded, initargs=(os.getpid(), initializer, initargs))
