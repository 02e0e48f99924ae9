"""Structured isoparametric quadrilateral meshes of the lattice and of solid blocks.

Lengths in mm, origin at the bottom-left corner. Elements use the lexicographic
local numbering of ``element.LagrangeQuad`` and are oriented counter-clockwise
(positive Jacobian). DOF ordering is interleaved: u[2 i] = u_x of node i,
u[2 i + 1] = u_y of node i.

Lattice construction (``lattice_mesh``): the block is tiled by unit cells of
side a centred on the full holes, half cells of width a/2 on the vertical
edges (centred on the half holes) and two solid strips (thickness a/2) at the
top and bottom. The ring of each cell between the hole and the cell square is
split into four patches, one per cell side; each patch is the transfinite
(linear-blending) map between the hole arc, uniform in angle, and the straight
cell side, uniform in length. Every element's (order + 1)^2 nodes are the exact
patch map evaluated at the local Lagrange points, so wall nodes lie exactly on
the circles. Coincident nodes of neighbouring pieces are merged with a KD-tree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fe_surrogate.fem.element import LagrangeQuad, gauss_legendre_square
from fe_surrogate.fem.geometry import LatticeGeometry

# Coincidence tolerance for merging nodes and finding node sets, relative to
# the size of the domain (node spacings are >= 1e-4 of it for any sensible mesh).
_RELATIVE_TOL = 1e-9

# Exact rotations by k * 90 degrees (integer matrices, no rounding).
_ROTATIONS = (
    np.array([[1, 0], [0, 1]]),
    np.array([[0, -1], [1, 0]]),
    np.array([[-1, 0], [0, -1]]),
    np.array([[0, 1], [-1, 0]]),
)


def _is_count(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


@dataclass(frozen=True)
class MeshOptions:
    """Resolution of a lattice mesh.

    order: Lagrange order of the quadrilaterals (3: 16-node bicubic, as in the
        reference study; 2: 9-node; 1 only for tests).
    n_arc: elements along each quarter of a hole's circumference, i.e. along
        each side of a unit cell. Even, so that the hole's top, bottom, left
        and right points and the cell-side midpoints are element vertices.
    n_radial: element layers from the hole wall to the cell boundary.
    n_strip: element rows across each solid strip (thickness a/2) at the top
        and bottom.
    radial_grading: ratio of the radial thickness of the outermost to the
        innermost element layer of a cell ring (geometric progression);
        1 is uniform, > 1 refines toward the hole wall.
    Defaults: ``refinement(4)``, 33.8k DOFs at order 3 for the baseline lattice.
    """

    order: int = 3
    n_arc: int = 8
    n_radial: int = 4
    n_strip: int = 4
    radial_grading: float = 1.0

    def __post_init__(self):
        if not _is_count(self.order) or self.order not in (1, 2, 3):
            raise ValueError(f"MeshOptions.order must be 1, 2 or 3, got {self.order!r}")
        if not _is_count(self.n_arc) or self.n_arc < 2 or self.n_arc % 2:
            raise ValueError(
                f"MeshOptions.n_arc must be an even integer >= 2 (hole extreme points and "
                f"cell-side midpoints must be element vertices), got {self.n_arc!r}"
            )
        for name in ("n_radial", "n_strip"):
            value = getattr(self, name)
            if not _is_count(value) or value < 1:
                raise ValueError(f"MeshOptions.{name} must be a positive integer, got {value!r}")
        g = self.radial_grading
        if isinstance(g, bool) or not isinstance(g, (int, float, np.integer, np.floating)) or not (
            math.isfinite(g) and g > 0.0
        ):
            raise ValueError(f"MeshOptions.radial_grading must be a finite positive number, got {g!r}")

    @classmethod
    def refinement(cls, level: int, order: int = 3, radial_grading: float = 1.0,
                   arc_factor: int = 2) -> "MeshOptions":
        """Uniformly refined family for convergence studies: element size ~ 1/level.

        n_arc = arc_factor level, n_radial = level, n_strip = level. With
        arc_factor 2 (ring elements about 2:1 along the wall at the
        ligaments) the baseline lattice has 2.4k, 8.8k, 19.3k, 33.8k, 52.3k
        DOFs at order 3 for levels 1..5 (order 2: 1.1k to 23.7k); arc_factor
        3 resolves the ligaments' bending along the wall better at the same
        number of radial layers (13.2k DOFs at order 3, level 2).
        """
        if not _is_count(level) or level < 1:
            raise ValueError(f"refinement level must be a positive integer, got {level!r}")
        if not _is_count(arc_factor) or arc_factor < 1 or (arc_factor * level) % 2:
            raise ValueError(f"arc_factor must be a positive integer with arc_factor * level even, "
                             f"got arc_factor={arc_factor!r}, level={level!r}")
        return cls(order=order, n_arc=arc_factor * level, n_radial=level, n_strip=level,
                   radial_grading=radial_grading)

    def radial_fractions(self) -> np.ndarray:
        """Element-layer boundaries 0 = t_0 < ... < t_n = 1 from wall to cell side."""
        n, g = self.n_radial, float(self.radial_grading)
        if n == 1 or g == 1.0:
            return np.linspace(0.0, 1.0, n + 1)
        q = g ** (1.0 / (n - 1))  # ratio of consecutive layer thicknesses
        return (q ** np.arange(n + 1) - 1.0) / (q**n - 1.0)


def _readonly(array, dtype) -> np.ndarray:
    out = np.array(array, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class HoleBoundary:
    """The wall of one (full or half) hole in a mesh.

    centre (2,), radius: the nominal circle (mm); a ``Mesh.perturbed`` mesh
        keeps them, while its wall nodes have moved.
    full: True for a full hole, False for a semicircular edge cut-out.
    nodes: wall node indices ordered counter-clockwise about the centre; for a
        full hole starting at angle 0 (the rightmost point), for a half hole
        from one end of the arc to the other.
    edges (n_edges, order + 1): node indices of the element edges on the wall,
        in the same order, each edge listed in the same direction
        (``edges[k, -1] == edges[k + 1, 0]``), so ``LagrangeLine`` integrates
        along them. Walking this way the solid is on the right; the solid's
        outward normal on the wall points into the hole.
    """

    centre: np.ndarray
    radius: float
    full: bool
    nodes: np.ndarray
    edges: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "centre", _readonly(self.centre, float))
        object.__setattr__(self, "nodes", _readonly(self.nodes, np.int64))
        object.__setattr__(self, "edges", _readonly(self.edges, np.int64))
        if self.centre.shape != (2,):
            raise ValueError(f"hole centre must have shape (2,), got {self.centre.shape}")
        if self.edges.ndim != 2 or self.edges.shape[0] == 0:
            raise ValueError(f"hole edges must be a non-empty 2-D array, got shape {self.edges.shape}")
        if np.any(self.edges[1:, 0] != self.edges[:-1, -1]):
            raise ValueError("hole edges must be ordered along the wall (each edge starts where the last ended)")


@dataclass(frozen=True, eq=False)
class Mesh:
    """Quadrilateral Lagrange mesh (arrays are read-only).

    nodes (N, 2): coordinates (mm).
    elements (E, (order + 1)^2): node indices in ``LagrangeQuad`` local order,
        counter-clockwise (positive Jacobian).
    node_sets: at least "bottom", "top", "left", "right": nodes on the
        straight outer edges y = y_min, y = y_max, x = x_min, x = x_max,
        sorted by the coordinate along the edge.
    holes: wall of every hole (full holes first, in ``geometry.hole_centres``
        order, then half holes in ``geometry.half_hole_centres`` order).
    central_hole: index into ``holes`` of the central hole, or None.
    geometry: the lattice the mesh was built from, or None.
    """

    nodes: np.ndarray
    elements: np.ndarray
    order: int
    node_sets: dict = field(default_factory=dict)
    holes: tuple = ()
    central_hole: int | None = None
    geometry: LatticeGeometry | None = None

    def __post_init__(self):
        object.__setattr__(self, "nodes", _readonly(self.nodes, float))
        object.__setattr__(self, "elements", _readonly(self.elements, np.int64))
        object.__setattr__(self, "node_sets", {k: _readonly(v, np.int64) for k, v in self.node_sets.items()})
        object.__setattr__(self, "holes", tuple(self.holes))
        nen = LagrangeQuad(self.order).n_nodes
        if self.nodes.ndim != 2 or self.nodes.shape[1] != 2:
            raise ValueError(f"mesh nodes must have shape (N, 2), got {self.nodes.shape}")
        if not np.all(np.isfinite(self.nodes)):
            raise ValueError("mesh nodes must be finite")
        if self.elements.ndim != 2 or self.elements.shape[1] != nen:
            raise ValueError(f"order-{self.order} elements must have shape (E, {nen}), got {self.elements.shape}")
        if self.elements.size and (self.elements.min() < 0 or self.elements.max() >= self.n_nodes):
            raise ValueError("element node indices out of range")
        if self.central_hole is not None and not 0 <= self.central_hole < len(self.holes):
            raise ValueError(f"central_hole {self.central_hole!r} is not an index into the {len(self.holes)} holes")

    # ----------------------------------------------------------------- sizes
    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_dofs(self) -> int:
        """2 N; interleaved ordering u[2 i] = u_x, u[2 i + 1] = u_y of node i."""
        return 2 * self.n_nodes

    @property
    def n_elements(self) -> int:
        return self.elements.shape[0]

    @property
    def element(self) -> LagrangeQuad:
        return LagrangeQuad(self.order)

    @property
    def tolerance(self) -> float:
        """Coincidence tolerance (mm) used for node merging and node sets."""
        return _RELATIVE_TOL * float(np.ptp(self.nodes, axis=0).max())

    # ------------------------------------------------------------ geometry
    def element_coordinates(self) -> np.ndarray:
        """Node coordinates per element, (E, nen, 2) mm."""
        return self.nodes[self.elements]

    def jacobian(self, points) -> np.ndarray:
        """J[e, q, a, b] = d x_a / d xi_b at reference points (nq, 2): (E, nq, 2, 2)."""
        d_n = self.element.grad(points)
        return np.einsum("eka,qkb->eqab", self.element_coordinates(), d_n)

    def element_jacobian_min(self) -> float:
        """Smallest det J over all elements, sampled at the (order+1)^2 Gauss
        points and the element nodes (mm^2 per reference area)."""
        gauss, _ = gauss_legendre_square(self.order + 1)
        points = np.vstack([gauss, self.element.local_nodes])
        return float(np.linalg.det(self.jacobian(points)).min())

    def area(self) -> float:
        """Area of the meshed domain by Gauss quadrature (exact for the
        isoparametric geometry), mm^2."""
        points, weights = gauss_legendre_square(self.order + 1)
        return float(np.sum(np.linalg.det(self.jacobian(points)) * weights))

    # ------------------------------------------------------------- queries
    def node_at(self, point, tol: float | None = None) -> int:
        """Index of the node within ``tol`` (mm, default ``self.tolerance``) of point."""
        point = np.asarray(point, dtype=float)
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            raise ValueError(f"point must be a finite (x, y) pair, got {point!r}")
        tol = self.tolerance if tol is None else tol
        dist = np.linalg.norm(self.nodes - point, axis=1)
        i = int(np.argmin(dist))
        if dist[i] > tol:
            raise ValueError(f"no node within {tol:g} mm of {point.tolist()} (nearest is {dist[i]:.3g} mm away)")
        return i

    def mirror_nodes(self, x_mirror: float | None = None, tol: float | None = None) -> np.ndarray:
        """Permutation m with node m[i] the mirror image of node i about x = x_mirror.

        Default x_mirror: the mesh's centre line (x_min + x_max)/2. Raises
        ValueError if the node cloud is not mirror symmetric within ``tol`` mm.
        """
        if x_mirror is None:
            x_mirror = 0.5 * (self.nodes[:, 0].min() + self.nodes[:, 0].max())
        tol = self.tolerance if tol is None else tol
        image = np.column_stack([2.0 * x_mirror - self.nodes[:, 0], self.nodes[:, 1]])
        dist, m = cKDTree(self.nodes).query(image)
        if dist.max() > tol or np.unique(m).size != m.size:
            raise ValueError(
                f"mesh is not mirror symmetric about x = {x_mirror:g} "
                f"(largest mismatch {dist.max():.3g} mm, tolerance {tol:g} mm)"
            )
        return m

    def perturbed(self, displacement) -> "Mesh":
        """Same topology, node sets and holes (nominal centres and radii), with
        nodes moved by ``displacement`` (N, 2) mm, e.g. an imperfection.

        Raises ValueError for a wrong shape, non-finite values, or a
        displacement that inverts an element (det J <= 0).
        """
        d = np.asarray(displacement, dtype=float)
        if d.shape != self.nodes.shape:
            raise ValueError(f"displacement must have shape {self.nodes.shape}, got {d.shape}")
        if not np.all(np.isfinite(d)):
            raise ValueError("displacement contains non-finite values")
        moved = dataclasses.replace(self, nodes=self.nodes + d)
        jmin = moved.element_jacobian_min()
        if jmin <= 0.0:
            raise ValueError(f"displacement inverts elements (min det J = {jmin:.3g})")
        return moved


# ------------------------------------------------------------------ building
def _lerp(a, b, f):
    """(1 - f) a + f b, exact at f = 0 and f = 1."""
    return (1.0 - f) * a + f * b


def _block_coordinates(x0, x1, y0, y1, nx, ny, order) -> np.ndarray:
    """Element node coordinates (nx ny, nen, 2) of a uniform structured grid on
    [x0, x1] x [y0, y1], elements row by row from the bottom-left."""
    u = 0.5 * (LagrangeQuad(order).line.nodes + 1.0)
    fx = (np.arange(nx)[:, None] + u[None, :]) / nx  # (nx, p+1)
    fy = (np.arange(ny)[:, None] + u[None, :]) / ny
    x = _lerp(x0, x1, fx)
    y = _lerp(y0, y1, fy)
    p1 = order + 1
    xx = np.broadcast_to(x[None, :, None, :], (ny, nx, p1, p1))  # [iy, ix, j, i]
    yy = np.broadcast_to(y[:, None, :, None], (ny, nx, p1, p1))
    return np.stack([xx, yy], axis=-1).reshape(ny * nx, p1 * p1, 2)


def _ring_patch_coordinates(centre, radius, half_side, k, arc_elements, options) -> np.ndarray:
    """Element node coordinates of patch k (0 right, 1 top, 2 left, 3 bottom
    cell side) of a cell ring, for the angular element indices ``arc_elements``.

    Local xi runs outward (wall to cell side), eta counter-clockwise, so the
    map is orientation preserving. Shape (n_radial, len(arc_elements), nen, 2),
    radial layer 0 on the wall.
    """
    u = 0.5 * (LagrangeQuad(options.order).line.nodes + 1.0)
    t_bounds = options.radial_fractions()
    t = _lerp(t_bounds[:-1, None], t_bounds[1:, None], u[None, :])  # (nr, p+1), along xi
    s = (np.asarray(arc_elements)[:, None] + u[None, :]) / options.n_arc  # (na, p+1), along eta
    theta = -0.25 * math.pi + 0.5 * math.pi * s
    arc = radius * np.stack([np.cos(theta), np.sin(theta)], axis=-1)  # (na, p+1, 2)
    side = np.stack([np.full_like(s, half_side), _lerp(-half_side, half_side, s)], axis=-1)
    tt = t[:, None, None, :, None]  # [ir, ia, j, i]
    local = _lerp(arc[None, :, :, None, :], side[None, :, :, None, :], tt)
    nr, na = t.shape[0], s.shape[0]
    local = local.reshape(nr, na, -1, 2)
    return local @ _ROTATIONS[k].T + np.asarray(centre, dtype=float)


class _Pieces:
    """Accumulates element coordinate blocks and hands out global element ids."""

    def __init__(self):
        self.blocks: list[np.ndarray] = []
        self.count = 0

    def add(self, coords: np.ndarray) -> np.ndarray:
        coords = coords.reshape(-1, coords.shape[-2], 2)
        ids = np.arange(self.count, self.count + coords.shape[0])
        self.blocks.append(coords)
        self.count += coords.shape[0]
        return ids

    def coordinates(self) -> np.ndarray:
        return np.concatenate(self.blocks, axis=0)


def _merge(coords: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge coincident element nodes: (nodes (N, 2), elements (E, nen)).
    Nodes are numbered in order of first appearance."""
    points = coords.reshape(-1, 2)
    n = points.shape[0]
    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return points[first[order]], rank[inverse].reshape(coords.shape[:2])


def _edge_node_sets(nodes: np.ndarray, tol: float) -> dict[str, np.ndarray]:
    lo, hi = nodes.min(axis=0), nodes.max(axis=0)
    sets = {}
    for name, axis, value in (("bottom", 1, lo[1]), ("top", 1, hi[1]), ("left", 0, lo[0]), ("right", 0, hi[0])):
        idx = np.flatnonzero(np.abs(nodes[:, axis] - value) <= tol)
        sets[name] = idx[np.argsort(nodes[idx, 1 - axis], kind="stable")]
    return sets


def _hole_boundary(elements, wall_elements, centre, radius, full, order) -> HoleBoundary:
    wall_local = np.arange(order + 1) * (order + 1)  # xi = -1 edge, eta increasing
    edges = elements[wall_elements][:, wall_local]
    nodes = edges[:, :-1].ravel() if full else np.append(edges[:, :-1].ravel(), edges[-1, -1])
    return HoleBoundary(centre=centre, radius=radius, full=full, nodes=nodes, edges=edges)


def lattice_mesh(geometry: LatticeGeometry, options: MeshOptions = MeshOptions()) -> Mesh:
    """Structured isoparametric mesh of the lattice (see the module docstring)."""
    if not isinstance(geometry, LatticeGeometry):
        raise TypeError(f"geometry must be a LatticeGeometry, got {type(geometry).__name__}")
    if not isinstance(options, MeshOptions):
        raise TypeError(f"options must be MeshOptions, got {type(options).__name__}")
    a, r, n = geometry.a, geometry.r, options.n_arc
    h = 0.5 * a
    all_arc, lower, upper = np.arange(n), np.arange(n // 2), np.arange(n // 2, n)
    pieces = _Pieces()
    walls = []  # (wall element ids in counter-clockwise order, centre, full)

    def add_cell(centre, patches, full):
        wall = []
        for k, arc_elements in patches:
            ids = pieces.add(_ring_patch_coordinates(centre, r, h, k, arc_elements, options))
            wall.append(ids[: len(arc_elements)])  # radial layer 0 is on the wall
        wall = np.concatenate(wall)
        if full:  # start at angle 0, the middle of the right-hand patch
            wall = np.roll(wall, -(n // 2))
        walls.append((wall, centre, full))

    full_patches = [(k, all_arc) for k in range(4)]
    for centre in geometry.hole_centres:
        add_cell(centre, full_patches, True)
    width, height = geometry.width, geometry.height
    if geometry.half_holes:
        for centre in geometry.half_hole_centres:
            if centre[0] == 0.0:  # right half: angles -90..90
                add_cell(centre, [(3, upper), (0, all_arc), (1, lower)], False)
            else:  # left half: angles 90..270
                add_cell(centre, [(1, upper), (2, all_arc), (3, lower)], False)
    else:
        ny = n * geometry.n_rows
        pieces.add(_block_coordinates(0.0, h, h, height - h, n // 2, ny, options.order))
        pieces.add(_block_coordinates(width - h, width, h, height - h, n // 2, ny, options.order))
    nx = n * (geometry.n_cols + 1)
    pieces.add(_block_coordinates(0.0, width, 0.0, h, nx, options.n_strip, options.order))
    pieces.add(_block_coordinates(0.0, width, height - h, height, nx, options.n_strip, options.order))

    tol = _RELATIVE_TOL * max(width, height)
    nodes, elements = _merge(pieces.coordinates(), tol)
    holes = tuple(_hole_boundary(elements, wall, c, r, full, options.order) for wall, c, full in walls)
    mesh = Mesh(
        nodes=nodes,
        elements=elements,
        order=options.order,
        node_sets=_edge_node_sets(nodes, tol),
        holes=holes,
        central_hole=geometry.central_hole.index if geometry.has_central_hole else None,
        geometry=geometry,
    )
    if mesh.element_jacobian_min() <= 0.0:
        raise RuntimeError("lattice mesh has inverted elements; check the options")
    return mesh


def rectangle_mesh(width: float, height: float, nx: int, ny: int, order: int = 3) -> Mesh:
    """Uniform nx x ny mesh of the solid block [0, width] x [0, height] (mm)."""
    for name, value in (("width", width), ("height", height)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"rectangle {name} must be finite and positive (mm), got {value!r}")
    for name, value in (("nx", nx), ("ny", ny)):
        if not _is_count(value) or value < 1:
            raise ValueError(f"rectangle {name} must be a positive integer, got {value!r}")
    LagrangeQuad(order)  # validates the order
    tol = _RELATIVE_TOL * max(width, height)
    nodes, elements = _merge(_block_coordinates(0.0, width, 0.0, height, nx, ny, order), tol)
    return Mesh(nodes=nodes, elements=elements, order=order, node_sets=_edge_node_sets(nodes, tol))
