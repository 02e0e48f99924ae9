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

Standard library only (no numpy): the FE command line checks its paths before it loads numpy.
Layer-neutral: the robot layers' command line and sweeps use it too.
"""
from __future__ import annotations

import errno
import os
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
