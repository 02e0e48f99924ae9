"""Rendering of a crawler env: offscreen images (rgb_array, depth_array) and a window (human).

Offscreen: an OpenGL context of the backend MUJOCO_GL names (default egl,
set by the env when unset; egl works headless on these machines, osmesa did
not load here), chosen when the first renderer is made, so it works even
though `mujoco` is already imported. (gymnasium's MujocoRenderer would need
imageio and glfw, which the robot layers do not depend on.) Human: MuJoCo's
passive viewer (`mujoco.viewer.launch_passive`, needs a display).

Extra geoms (the lattice sketch) are appended to the scene after
`mjv_updateScene` for every frame.
"""

from __future__ import annotations

import importlib
import os

import mujoco
import numpy as np

OFFSCREEN_BACKENDS = ("egl", "osmesa")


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
        import mujoco.viewer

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
