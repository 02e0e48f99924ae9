"""Sharing MuJoCo's process-global passive callback between environments.

`mujoco.set_mjcb_passive` holds one callback for the whole process, while a
compiled `crawler.robot.callback.LatticeCallback` serves every registered model of
one force-law kernel (its registry). Environments therefore *lease* their
law's callback:

* `acquire` (env construction) counts the env and installs the callback when
  no passive callback is installed; `release` (env close, idempotent per
  lease) uncounts it and uninstalls the callback when its last env closed.
* `claim` precedes each physics call (and `restore` follows it when needed). Fast path: the env's callback is the
  installed one. If nothing is installed (e.g. a `with scene.lattice():` block
  of the same law ended and took it down) it is reinstalled. If the callback
  of another *leased* law is installed (envs of two laws in one process, e.g.
  a SyncVectorEnv mixing designs), it is swapped in for the call and the other
  one restored after it. A foreign callback (not a lattice callback leased
  here) raises RuntimeError rather than being replaced.

Threads: swapping between two laws is not thread-safe (the callback is
global); envs of one law may step in several threads. Separate processes
(`gymnasium.vector.AsyncVectorEnv`) each have their own callback.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

import mujoco

from crawler.robot.callback import LatticeCallback

_LOCK = threading.Lock()
_COUNTS: dict[int, int] = {}  # id(LatticeCallback.pointer) -> open leases
_POINTERS: dict[int, object] = {}  # id -> the pointer object, kept alive while leased


def _install_if_free(callback: LatticeCallback) -> None:
    current = mujoco.get_mjcb_passive()
    if current is None:
        mujoco.set_mjcb_passive(callback.pointer)
    elif current is not callback.pointer and id(current) not in _COUNTS:
        raise RuntimeError(
            "a foreign mjcb_passive callback is installed; the crawler environments need MuJoCo's passive "
            "callback for the lattice force (remove it with mujoco.set_mjcb_passive(None))"
        )


def acquire(callback: LatticeCallback) -> None:
    """Count one more env using `callback`; install it if no callback is installed."""
    with _LOCK:
        _install_if_free(callback)
        key = id(callback.pointer)
        _COUNTS[key] = _COUNTS.get(key, 0) + 1
        _POINTERS[key] = callback.pointer


def release(callback: LatticeCallback) -> None:
    """Count one env less; uninstall `callback` if it was the last and is installed."""
    with _LOCK:
        key = id(callback.pointer)
        if _COUNTS.get(key, 0) == 0:
            raise RuntimeError("release without a matching acquire")
        _COUNTS[key] -= 1
        if _COUNTS[key] == 0:
            del _COUNTS[key], _POINTERS[key]
            if mujoco.get_mjcb_passive() is callback.pointer:
                mujoco.set_mjcb_passive(None)


def leases(callback: LatticeCallback) -> int:
    """Open leases of `callback` (for tests and diagnostics)."""
    return _COUNTS.get(id(callback.pointer), 0)


def claim(callback: LatticeCallback) -> object | None:
    """Make `callback` the installed passive callback for one physics call.

    Returns the pointer of another leased lattice callback it displaced (give it
    to `restore` after the call), or None when nothing needs restoring.

    Raises:
        RuntimeError: a foreign (not leased lattice) callback is installed.
    """
    current = mujoco.get_mjcb_passive()
    if current is callback.pointer:
        return None
    if current is None:
        with _LOCK:
            _install_if_free(callback)
        return None
    if id(current) not in _COUNTS:
        raise RuntimeError("a foreign mjcb_passive callback is installed; cannot apply the lattice force")
    mujoco.set_mjcb_passive(callback.pointer)
    return current


def restore(displaced: object) -> None:
    """Reinstall the callback `claim` displaced."""
    mujoco.set_mjcb_passive(displaced)


@contextmanager
def suspended() -> Iterator[None]:
    """No passive callback installed inside the block (e.g. while building a scene); a leased
    lattice callback installed before is reinstalled after it. A foreign one is left alone."""
    current = mujoco.get_mjcb_passive()
    if current is None or id(current) not in _COUNTS:
        yield
        return
    mujoco.set_mjcb_passive(None)
    try:
        yield
    finally:
        mujoco.set_mjcb_passive(current)
