"""Output paths checked before any work: one rule for every command line and writer of the project.

    folder = output_folder("out/landscape", "--out")   # created if missing
    table = output_file("sweep.csv", "--out")           # a regular file or a new name

Both resolve symlinks (the returned path is the real one, so locks and atomic rewrites go to the
target, not the link), refuse an empty name, anything that exists but is the wrong kind (a
folder where a file is wanted, a file where a folder is wanted, a character device such as
/dev/full or /dev/null, a pipe or a socket: reading an endless device would never end), and a
place this process cannot write. A missing folder (and a file's missing parent folders) is
created. Errors are `OutputPathError` (a ValueError) with a one-line message that starts with
the option's name, e.g. ``--out /dev/full: exists and is not a regular file (a device, pipe or
socket)``.

`exclusive_lock(lock, busy)` keeps two writers off one output: an advisory lock (flock) on the file
`lock` holding the writer's pid, removed on the way out; the kernel drops it when its process dies,
so a lock file left by a killed writer (a stale pid) is simply taken over.

Standard library only (no numpy): the FE command line checks its paths before it loads numpy.
Layer-neutral: the robot layers' command line and sweeps use it too.
"""
from __future__ import annotations

import errno
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


class OutputPathError(ValueError):
    """An output path that cannot be used; the message is one line naming the option."""


def output_folder(text: str | os.PathLike | None, option: str = "--out") -> Path | None:
    """The real path of an output folder, created if missing; None stays None (the caller's default applies).

    Raises:
        OutputPathError: an empty name, an existing non-folder, a folder that cannot be created
            or written.
    """
    if text is None:
        return None
    if not str(text).strip():
        raise OutputPathError(f"{option} must name a folder, got an empty string")
    path = Path(os.path.realpath(text))
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{option} {text}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{option} {text}: cannot write there (cannot create the folder: "
                              f"{exc.strerror or exc})") from exc
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputPathError(f"{option} {text}: cannot write there (the folder is not writable)")
    return path


def output_file(text: str | os.PathLike | None, option: str = "--out") -> Path | None:
    """The real path of an output file: an existing writable regular file, or a new name in a writable
    folder (created if missing); the file itself is not created. None stays None.

    Raises:
        OutputPathError: an empty name, a folder, a device, pipe or socket, an unwritable file, or a
            parent folder that cannot be created or written.
    """
    if text is None:
        return None
    if not str(text).strip():
        raise OutputPathError(f"{option} must name a file, got an empty string")
    path = Path(os.path.realpath(text))
    if path.is_dir():
        raise OutputPathError(f"{option} {text}: cannot write there: it is a folder, not a regular file; give a "
                              f"file name in it")
    if path.exists() and not path.is_file():
        raise OutputPathError(f"{option} {text}: exists and is not a regular file (a device, pipe or socket)")
    if path.parent.exists() and not path.parent.is_dir():  # what the OS says when a file is used as a folder
        raise OutputPathError(f"{option} {text}: cannot write there ({path.parent}: {os.strerror(errno.ENOTDIR)})")
    try:
        output_folder(path.parent, option="its folder")
    except OutputPathError as exc:
        raise OutputPathError(f"{option} {text}: {exc}") from exc
    if path.exists() and not os.access(path, os.W_OK):
        raise OutputPathError(f"{option} {text}: cannot write there (the file is not writable)")
    return path


class OutputLockedError(OutputPathError):
    """Another running process writes this output (it holds the output's lock)."""


def lock_holder(lock: Path) -> int | None:
    """The pid written in the lock file `lock`, or None (no file, empty, or not a pid)."""
    try:
        text = lock.read_text().strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None


@contextmanager
def exclusive_lock(lock: Path, busy: Callable[[int | None], Exception]) -> Iterator[None]:
    """Hold an exclusive advisory lock on the file `lock` (created, this pid written in it) for the block.

    busy(pid) makes the exception raised at once when another process holds the lock (pid: the
    holder's, `lock_holder`). The lock file is removed on the way out (normal end, error or Ctrl-C).
    It is unlinked while still locked; a process that opened it just before takes the lock only on
    the unlinked file, sees that the path no longer names it, and opens the path anew. POSIX only
    (elsewhere the block runs unlocked).
    """
    try:
        import fcntl  # POSIX only: imported here so that the module loads everywhere
    except ImportError:
        yield
        return
    while True:
        handle = open(lock, "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise busy(lock_holder(lock)) from None
        try:
            current = os.stat(lock).st_ino
        except FileNotFoundError:
            current = None
        if current == os.fstat(handle.fileno()).st_ino:
            break
        handle.close()  # closing releases the lock on the removed file
    try:
        handle.truncate(0)  # a stale pid of a killed holder is replaced
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        yield
    finally:
        lock.unlink(missing_ok=True)
        handle.close()
