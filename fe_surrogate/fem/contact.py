"""Where hole walls would touch.

Self-contact is not modelled (docs/physics.md): FE paths stop where the walls
of a hole would meet.  The *contact gap* of a deformed lattice is the smallest
distance (mm) between two points of one hole's wall that are not neighbours
along the wall (their angular separation on the undeformed circle is at least
`MIN_SEPARATION_DEG`), taken negative once the walls have passed through each
other: the wall polygon (closed by the straight edge for half holes)
intersects itself or has turned inside out (its signed area changed sign).
A gap <= 0 means contact.
"""
from __future__ import annotations

import numpy as np

MIN_SEPARATION_DEG = 60.0


def _segments_intersect(p: np.ndarray, closed: bool) -> bool:
    """True when the polyline p (n, 2) (closed or open) crosses itself."""
    a = p if closed else p[:-1]
    b = np.roll(p, -1, axis=0) if closed else p[1:]
    n = len(a)
    if n < 4:
        return False
    d = b - a
    # pairwise orientation tests, non-adjacent segments only
    i, j = np.triu_indices(n, k=2)
    if closed:
        keep = ~((i == 0) & (j == n - 1))
        i, j = i[keep], j[keep]

    def cross(u, v):
        return u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]

    o1 = cross(d[i], a[j] - a[i])
    o2 = cross(d[i], b[j] - a[i])
    o3 = cross(d[j], a[i] - a[j])
    o4 = cross(d[j], b[i] - a[j])
    return bool(np.any((o1 * o2 < 0) & (o3 * o4 < 0)))


def _signed_area(p: np.ndarray) -> float:
    """Shoelace area of the closed polygon through p (n, 2)."""
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def hole_gaps(mesh, u: np.ndarray) -> np.ndarray:
    """Contact gap (mm, signed as in the module docstring) of every hole."""
    x = mesh.nodes + np.asarray(u).reshape(-1, 2)
    gaps = np.empty(len(mesh.holes))
    for k, hole in enumerate(mesh.holes):
        idx = np.asarray(hole.nodes)
        ref = mesh.nodes[idx] - np.asarray(hole.centre)
        theta = np.unwrap(np.arctan2(ref[:, 1], ref[:, 0]))
        p = x[idx]
        sep = np.abs(theta[:, None] - theta[None, :])
        if hole.full:
            sep = np.minimum(sep, 2 * np.pi - sep)
        far = sep >= np.deg2rad(MIN_SEPARATION_DEG)
        dist = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
        g = float(dist[far].min()) if far.any() else np.inf
        inverted = _signed_area(p) * _signed_area(mesh.nodes[idx]) <= 0.0
        gaps[k] = -g if inverted or _segments_intersect(p, hole.full) else g
    return gaps


def contact_gap(mesh, u: np.ndarray) -> float:
    """Smallest hole-wall gap of the lattice (mm); inf for a mesh without holes."""
    if not mesh.holes:
        return float("inf")
    return float(hole_gaps(mesh, u).min())
