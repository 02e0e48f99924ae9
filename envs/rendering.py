"""Rendering of a crawler env: offscreen images (rgb_array, depth_array) and a window (human).

Offscreen: an OpenGL context of the backend MUJOCO_GL names (default egl,
set by the env when unset; egl works headless on these machines, osmesa did
not load here), chosen when the first renderer is made, so it works even
though `mujoco` is already imported. (gymnasium's MujocoRenderer would need
imageio and glfw, which the robot layers do not depend on.) Human: MuJoCo's
passive viewer (`mujoco.viewer.launch_passive`, needs a display). Without one,
GLFW would end the whole process, so `display_available` is asked first and
`WindowRenderer` raises `NoDisplayError` instead.

Extra geoms (the lattice sketch) are appended to the scene after
`mjv_updateScene` for every frame.
"""

from __future__ import annotations

import importlib
import os
import sys

import mujoco
import numpy as np

OFFSCREEN_BACKENDS = ("egl", "osmesa")
DESKTOP_PLATFORMS = ("darwin", "win32")  # a window needs no DISPLAY variable there


class NoDisplayError(RuntimeError):
    """A window was asked for on a machine without a display."""


def display_available() -> bool:
    """Whether a window can be opened: always on macOS and Windows; elsewhere (X11, Wayland)
    only when DISPLAY or WAYLAND_DISPLAY is set."""
    if sys.platform in DESKTOP_PLATFORMS:
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display() -> None:
    """Raise NoDisplayError (one clear sentence) unless `display_available()`."""
    if not display_available():
        raise NoDisplayError(
            'render_mode="human" needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set; use '
            'render_mode="rgb_array" (offscreen, works headless) or None'
        )


class OffscreenRenderer:
    """Images of (model, data) from a free camera, with extra capsules per frame.

    Args:
        model, data: what to draw.
        width, height: image size (pixels).
        camera: mjvCamera attributes (lookat, distance, elevation, azimuth).
        max_geom: scene geom capacity.
    """

    def __init__(self, model, data, width: int, height: int, camera: dict, max_geom: int = 2000) -> None:
        backend = os.environ.get("MUJOCO_GL", "egl").lower()
        if backend not in OFFSCREEN_BACKENDS:
            raise RuntimeError(f"offscreen rendering needs MUJOCO_GL in {OFFSCREEN_BACKENDS}, got {backend!r}")
        self.model, self.data = model, data
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        self._gl = importlib.import_module(f"mujoco.{backend}").GLContext(width, height)
        self._gl.make_current()
        self.scene = mujoco.MjvScene(model, maxgeom=max_geom)
        self.context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self.context)
        self.viewport = mujoco.MjrRect(0, 0, width, height)
        self.option, self.camera = mujoco.MjvOption(), mujoco.MjvCamera()
        for key, value in camera.items():
            setattr(self.camera, key, value) if np.ndim(value) == 0 else getattr(self.camera, key).__setitem__(slice(None), value)

    def render(self, mode: str, capsules: tuple[np.ndarray, np.ndarray, np.ndarray], radius: float, rgba: np.ndarray):
        """An rgb (h, w, 3) uint8 or depth (h, w) float32 image, top row first."""
        self._gl.make_current()
        mujoco.mjv_updateScene(self.model, self.data, self.option, None, self.camera, mujoco.mjtCatBit.mjCAT_ALL, self.scene)
        add_capsules(self.scene, capsules, radius, rgba)
        mujoco.mjr_render(self.viewport, self.scene, self.context)
        h, w = self.viewport.height, self.viewport.width
        rgb, depth = np.empty((h, w, 3), np.uint8), np.empty((h, w), np.float32)
        mujoco.mjr_readPixels(rgb, depth, self.viewport, self.context)
        return rgb[::-1].copy() if mode == "rgb_array" else depth[::-1].copy()

    def close(self) -> None:
        self._gl.free()


class WindowRenderer:
    """MuJoCo's passive viewer window, synced with the extra capsules."""

    def __init__(self, model, data, camera: dict) -> None:
        require_display()  # before GLFW, which would end the process
        import mujoco.viewer  # loads GLFW: only when a window is wanted

        self.viewer = mujoco.viewer.launch_passive(model, data)
        for key, value in camera.items():
            setattr(self.viewer.cam, key, value) if np.ndim(value) == 0 else getattr(self.viewer.cam, key).__setitem__(slice(None), value)

    def render(self, mode: str, capsules, radius: float, rgba: np.ndarray) -> None:
        with self.viewer.lock():
            self.viewer.user_scn.ngeom = 0
            add_capsules(self.viewer.user_scn, capsules, radius, rgba)
        self.viewer.sync()

    def close(self) -> None:
        self.viewer.close()


def add_capsules(scene, capsules: tuple[np.ndarray, np.ndarray, np.ndarray], radius: float, rgba: np.ndarray) -> None:
    """Append capsules (centres (n, 3), rotation matrices (n, 9), half lengths (n,)) to an MjvScene."""
    centres, mats, half_lengths = capsules
    if scene.ngeom + len(centres) > scene.maxgeom:
        raise RuntimeError(f"scene holds {scene.maxgeom} geoms; {scene.ngeom + len(centres)} needed")
    for centre, mat, half in zip(centres, mats, half_lengths, strict=True):
        mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_CAPSULE, np.array([radius, radius, half]), centre, mat, rgba)
        scene.ngeom += 1
