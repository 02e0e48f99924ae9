"""Build and load the lattice engine plugin (`lattice_plugin.c`, MuJoCo plugin "crawler.lattice").

The plugin is compiled at first use with the system C compiler (``$CC``, else ``cc``)
against the headers and the shared library that the installed `mujoco` wheel ships
(``mujoco/include``, ``mujoco/libmujoco.so.*``), into a cache directory
(``$CRAWLER_PLUGIN_CACHE``, else ``$XDG_CACHE_HOME/crawler-sim/plugin``, else
``~/.cache/crawler-sim/plugin``), keyed by a hash of the source, the MuJoCo library and
the compiler command. Loading it with `ctypes.CDLL` runs its constructor, which calls
`mjp_registerPlugin` in the same libmujoco the Python bindings use (the dynamic loader
shares one copy per soname), so every MjModel compiled afterwards in the process can use
the plugin, in any host: `mujoco.rollout` threads, `mujoco.viewer`, batch stepping.

This module imports only the standard library (not even `mujoco`): `register` is the
`mujoco.plugins` entry point, which MuJoCo calls while `import mujoco` is still running.
Linux only (ELF shared objects).
"""

from __future__ import annotations

import ctypes
import hashlib
import importlib.util
import os
import shlex
import shutil
import subprocess
import tempfile
from pathlib import Path

SOURCE = Path(__file__).with_name("lattice_plugin.c")
PLUGIN_NAME = "crawler.lattice"
_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off", "-Wall", "-Werror")
_LOADED: dict[Path, ctypes.CDLL] = {}


class PluginBuildError(RuntimeError):
    """The plugin could not be compiled (no C compiler, or the compiler failed)."""


def mujoco_dir() -> Path:
    """The installed mujoco package's directory (without importing it)."""
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise PluginBuildError("the mujoco package is not installed")
    return Path(list(spec.submodule_search_locations)[0])


def mujoco_library(directory: Path | None = None) -> Path:
    """The libmujoco shared library the mujoco wheel ships (the one its bindings load)."""
    directory = mujoco_dir() if directory is None else directory
    found = sorted(directory.glob("libmujoco.so.*"))
    if len(found) != 1:
        raise PluginBuildError(f"expected one libmujoco.so.* in {directory}, found {[p.name for p in found]}")
    return found[0]


def compiler() -> list[str] | None:
    """The C compiler command ($CC, else cc/gcc/clang on PATH), or None if there is none."""
    if os.environ.get("CC"):
        command = shlex.split(os.environ["CC"])
        return command if shutil.which(command[0]) else None
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return [name]
    return None


def cache_dir() -> Path:
    """Where built plugins are kept (see the module docstring)."""
    if os.environ.get("CRAWLER_PLUGIN_CACHE"):
        return Path(os.environ["CRAWLER_PLUGIN_CACHE"])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "crawler-sim" / "plugin"


def build(force: bool = False, compile_missing: bool = True) -> Path:
    """The compiled plugin's path, compiling it first if the cache has no current build.

    With compile_missing False, a missing build raises PluginBuildError instead of compiling.

    Raises:
        PluginBuildError: no C compiler is available, or compiling failed (the message
            carries the compiler's output).
    """
    cc = compiler()
    if cc is None:
        raise PluginBuildError(
            "the crawler.lattice MuJoCo plugin needs a C compiler (set $CC or install gcc/clang); "
            "the compiled mjcb_passive callback (crawler.robot.callback) needs none"
        )
    directory = mujoco_dir()
    library = mujoco_library(directory)
    command = [*cc, *_FLAGS, f"-I{directory / 'include'}", str(SOURCE), str(library), f"-Wl,-rpath,{directory}", "-lm"]
    key = hashlib.sha256()
    for part in (SOURCE.read_bytes(), str(library), str(library.stat().st_mtime_ns), " ".join(command)):
        key.update(part if isinstance(part, bytes) else part.encode())
    target = cache_dir() / f"lattice_plugin-{key.hexdigest()[:16]}.so"
    if target.exists() and not force:
        return target
    if not compile_missing:
        raise PluginBuildError(f"no current build of the {PLUGIN_NAME} plugin in {target.parent} "
                               "(python -m crawler.robot.plugin builds it)")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        done = subprocess.run([*command, "-o", partial], capture_output=True, text=True)
        if done.returncode != 0:
            raise PluginBuildError(f"compiling {SOURCE.name} failed ({' '.join(command)}):\n{done.stderr}")
        os.replace(partial, target)  # atomic: concurrent builders each install a complete file
    finally:
        if os.path.exists(partial):
            os.unlink(partial)
    return target


def load(compile_missing: bool = True) -> ctypes.CDLL:
    """Build (if needed and compile_missing) and load the plugin once per process; returns its handle.

    Raises:
        PluginBuildError: as `build`.
    """
    path = build(compile_missing=compile_missing)
    if path not in _LOADED:
        if _LOADED:  # MuJoCo aborts the process on a second, different plugin of one name
            raise PluginBuildError(f"another build of the {PLUGIN_NAME} plugin is already loaded: {list(_LOADED)}")
        # RTLD_LOCAL (the default): its only exported job is the constructor's registration
        _LOADED[path] = ctypes.CDLL(str(path))
    return _LOADED[path]


def register() -> None:
    """The `mujoco.plugins` entry point: load the plugin if it is already built, else do nothing.

    MuJoCo calls it during `import mujoco`, in every process, so it never compiles (no compiler
    runs inside an import, nor in every freshly started sweep worker): ``python -m
    crawler.robot.plugin`` or `load()` builds it once. Without a build, a model naming the
    plugin fails to compile with MuJoCo's "unknown plugin" error, and `load()` says why.
    """
    try:
        load(compile_missing=False)
    except (PluginBuildError, OSError):
        pass
