"""A kinematic picture of the deformed lattice from its reduced coordinates.

No FE shapes are shipped with the robot layers, so the picture is a sketch
built from (eps, gamma, delta_bar) alone; it is exact in the three
quantities the force law knows and schematic elsewhere:

* every point of the reference lattice (X, Y) (m, origin at the bottom-left
  corner, 0 <= X, Y <= L = H) moves with the mean deformation
  F = [[1, gamma], [0, 1 - eps]], so the bottom edge stays on the bottom
  fixture, the top edge sits H (1 - eps) above it, displaced by u_s = gamma H;
* each hole's outline about its (affinely moved) centre is further scaled by
  the checkerboard pattern of this lattice's buckling modes: the offsets of
  hole (i, j) (centre (i a, j a)) are scaled by diag(1 - s alpha, 1 + s alpha)
  with s = (-1)^(i + j) (+1 for the central hole) before F acts, alpha chosen
  so that the distance between the central hole's top and bottom points is
  exactly 2r + delta. Squashing the central hole (delta < 0) widens it and
  stretches its four neighbours vertically, as in the symmetric mode.

`lattice_segments` returns the outline (outer edges, half holes on the
vertical edges, the 3x3 holes) as straight segments.
"""

from __future__ import annotations

import math

import numpy as np

from crawler.robot.params import LatticeParams

ARC_SEGMENTS = 24  # straight segments per full hole outline


def _hole_offsets(r: float, s: float, alpha: float, theta: np.ndarray) -> np.ndarray:
    """Pattern-scaled offsets (n, 2) of hole boundary points at angles theta, before F."""
    return np.stack(((1.0 - s * alpha) * r * np.cos(theta), (1.0 + s * alpha) * r * np.sin(theta)), axis=1)


def pattern_amplitude(eps: float, gamma: float, delta_bar: float) -> float:
    """alpha: the central hole's top-bottom distance is 2r (1 + alpha) |F e_y| = 2r (1 + delta_bar)."""
    return (1.0 + delta_bar) / math.hypot(gamma, 1.0 - eps) - 1.0


def lattice_segments(lattice: LatticeParams, eps: float, gamma: float, delta_bar: float) -> np.ndarray:
    """Outline of the sketched lattice as segments, shape (n, 2, 2): [segment, end, (x, y)] in m.

    Coordinates are relative to the bottom-left corner of the deformed lattice
    (the bottom fixture's lattice edge runs from (0, 0) to (L, 0)).
    """
    L, a, r = lattice.length, lattice.hole_spacing, lattice.hole_radius
    alpha = pattern_amplitude(eps, gamma, delta_bar)
    F = np.array([[1.0, gamma], [0.0, 1.0 - eps]])
    polylines = []
    full = np.linspace(0.0, 2.0 * math.pi, ARC_SEGMENTS + 1)
    for i in (1, 2, 3):
        for j in (1, 2, 3):
            polylines.append(np.array([i * a, j * a]) + _hole_offsets(r, (-1.0) ** (i + j), alpha, full))
    half = np.linspace(-0.5 * math.pi, 0.5 * math.pi, ARC_SEGMENTS // 2 + 1)
    for i, theta in ((0, half), (4, half + math.pi)):
        edge = [np.array([[i * a, 0.0]])]
        for j in (1, 2, 3):
            arc = np.array([i * a, j * a]) + _hole_offsets(r, (-1.0) ** (i + j), alpha, theta)
            edge.append(arc if i == 0 else arc[::-1])
        edge.append(np.array([[i * a, L]]))
        polylines.append(np.concatenate(edge))  # straight edge pieces join the half holes
    polylines.append(np.array([[0.0, 0.0], [L, 0.0]]))
    polylines.append(np.array([[0.0, L], [L, L]]))
    segments = np.concatenate([np.stack((p[:-1], p[1:]), axis=1) for p in polylines])
    return segments @ F.T


def capsule_frames(segments: np.ndarray, z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre (n, 3), rotation matrix (n, 9, row-major) and half length (n,) of capsules along
    segments (n, 2, 2) lying in the plane at height z (m); a capsule's axis is its local z."""
    start, end = segments[:, 0], segments[:, 1]
    d = end - start
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-12)[:, None]
    n = len(segments)
    axis_z = np.stack((u[:, 0], u[:, 1], np.zeros(n)), axis=1)
    axis_x = np.tile([0.0, 0.0, 1.0], (n, 1))
    axis_y = np.cross(axis_z, axis_x)
    mat = np.stack((axis_x, axis_y, axis_z), axis=2).reshape(n, 9)  # columns are the local axes
    centre = np.concatenate((0.5 * (start + end), np.full((n, 1), z)), axis=1)
    return centre, mat, 0.5 * length
