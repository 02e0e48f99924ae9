"""Structured isoparametric lattice meshes and rectangle meshes."""

import math
from collections import Counter

import numpy as np
import pytest
from scipy.spatial import cKDTree

from fe_surrogate.fem.element import LagrangeLine, LagrangeQuad, gauss_legendre_line
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.mesh import Mesh, MeshOptions, lattice_mesh, rectangle_mesh

GEOMETRY = LatticeGeometry()
# Isoparametric convergence rates of the boundary (area and perimeter): chords
# (order 1) give h^2; order 2 and 3 interpolation of the circle give h^4.
ISO_RATE = {1: 2.0, 2: 4.0, 3: 4.0}


@pytest.fixture(scope="module")
def meshes():
    """Baseline lattice meshes keyed by (level, order)."""
    return {(lvl, p): lattice_mesh(GEOMETRY, MeshOptions.refinement(lvl, order=p)) for lvl in (1, 2, 4) for p in (1, 2, 3)}


def _perimeter(mesh, hole):
    s, w = gauss_legendre_line(10)
    d_n = LagrangeLine(mesh.order).grad(s)
    tangents = np.einsum("qk,eka->eqa", d_n, mesh.nodes[hole.edges])
    return float(np.sum(np.linalg.norm(tangents, axis=-1) * w))


def _edge_counts(mesh):
    el = mesh.element
    return Counter(frozenset(e[edge]) for e in mesh.elements for edge in el.edges)


# ------------------------------------------------------------- convergence
@pytest.mark.parametrize("order", (1, 2, 3))
def test_area_converges_at_isoparametric_rate(meshes, order):
    errors = [abs(meshes[(lvl, order)].area() - GEOMETRY.area) / GEOMETRY.area for lvl in (1, 2, 4)]
    rates = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))  # h halves per step
    assert np.all(rates > ISO_RATE[order] - 0.15), rates
    assert errors[-1] < {1: 6e-3, 2: 3e-6, 3: 5e-7}[order]


@pytest.mark.parametrize("order", (1, 2, 3))
def test_hole_perimeters_converge_at_isoparametric_rate(meshes, order):
    errs = []
    for lvl in (1, 2, 4):
        m = meshes[(lvl, order)]
        full = m.holes[m.central_hole]
        half = m.holes[-1]
        assert full.full and not half.full
        e_full = abs(_perimeter(m, full) - 2 * math.pi * GEOMETRY.r) / (2 * math.pi * GEOMETRY.r)
        e_half = abs(_perimeter(m, half) - math.pi * GEOMETRY.r) / (math.pi * GEOMETRY.r)
        errs.append((e_full, e_half))
    errs = np.array(errs)
    rates = np.log2(errs[:-1] / errs[1:])
    assert np.all(rates > ISO_RATE[order] - 0.15), rates
    assert errs[-1].max() < {1: 2e-3, 2: 2e-6, 3: 3e-7}[order]


# ------------------------------------------------------------- validity
@pytest.mark.parametrize("grading", (1.0, 3.0))
@pytest.mark.parametrize("order", (2, 3))
def test_elements_have_positive_jacobian_everywhere(order, grading):
    m = lattice_mesh(GEOMETRY, MeshOptions.refinement(2, order=order, radial_grading=grading))
    assert m.element_jacobian_min() > 0.0
    # denser sampling than element_jacobian_min uses
    s = np.linspace(-1.0, 1.0, 9)
    pts = np.column_stack([g.ravel() for g in np.meshgrid(s, s)])
    assert np.linalg.det(m.jacobian(pts)).min() > 0.0


def test_radial_grading_refines_toward_the_wall():
    t = MeshOptions(n_radial=4, radial_grading=3.0).radial_fractions()
    layers = np.diff(t)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0, rel=1e-15)
    assert layers[-1] / layers[0] == pytest.approx(3.0, rel=1e-12)
    np.testing.assert_allclose(layers[1:] / layers[:-1], 3.0 ** (1 / 3), rtol=1e-12)
    np.testing.assert_allclose(MeshOptions(n_radial=4).radial_fractions(), [0, 0.25, 0.5, 0.75, 1.0])


@pytest.mark.parametrize("order", (1, 3))
def test_wall_nodes_lie_exactly_on_their_circles(meshes, order):
    m = meshes[(2, order)]
    n_arc = 4
    assert len(m.holes) == 9 + 6  # full holes, then 3 half holes on each vertical edge
    for hole in m.holes:
        x = m.nodes[hole.nodes] - hole.centre
        np.testing.assert_allclose(np.linalg.norm(x, axis=1), hole.radius, rtol=1e-13)
        assert hole.radius == GEOMETRY.r
        expected = 4 * n_arc * order if hole.full else 2 * n_arc * order + 1
        assert hole.nodes.size == np.unique(hole.nodes).size == expected
        np.testing.assert_array_equal(np.unique(hole.edges), np.unique(hole.nodes))
    # every node on a circle belongs to that hole's wall
    centres = np.vstack([GEOMETRY.hole_centres, GEOMETRY.half_hole_centres])
    for k, c in enumerate(centres):
        on_circle = np.flatnonzero(np.abs(np.linalg.norm(m.nodes - c, axis=1) - GEOMETRY.r) < 1e-9)
        np.testing.assert_array_equal(np.sort(on_circle), np.sort(m.holes[k].nodes))


def test_hole_nodes_ordered_counter_clockwise(meshes):
    m = meshes[(2, 3)]
    for hole in m.holes:
        x = m.nodes[hole.nodes] - hole.centre
        angle = np.arctan2(x[:, 1], x[:, 0])
        if hole.full:
            angle = np.mod(angle, 2 * math.pi)
            assert angle[0] == pytest.approx(0.0, abs=1e-12)
        elif hole.centre[0] > 0:  # right edge: the left half, 90..270 degrees
            angle = np.mod(angle, 2 * math.pi)
            assert angle[0] == pytest.approx(0.5 * math.pi) and angle[-1] == pytest.approx(1.5 * math.pi)
        else:
            assert angle[0] == pytest.approx(-0.5 * math.pi) and angle[-1] == pytest.approx(0.5 * math.pi)
        assert np.all(np.diff(angle) > 0)
        np.testing.assert_array_equal(hole.edges[1:, 0], hole.edges[:-1, -1])
        np.testing.assert_array_equal(hole.edges[:, 0], hole.nodes[:: m.order][: len(hole.edges)])


@pytest.mark.parametrize("order", (2, 3))
def test_no_duplicate_or_unused_nodes(meshes, order):
    m = meshes[(2, order)]
    dist, _ = cKDTree(m.nodes).query(m.nodes, k=2)
    assert dist[:, 1].min() > 1e-3  # mm; node spacing is ~0.1 mm and more
    np.testing.assert_array_equal(np.unique(m.elements), np.arange(m.n_nodes))
    assert m.n_dofs == 2 * m.n_nodes


def _on_outer_boundary_or_wall(mesh, idx):
    x, y = mesh.nodes[idx].T
    g = mesh.geometry
    outer = np.isclose(x, 0) | np.isclose(x, g.width) | np.isclose(y, 0) | np.isclose(y, g.height)
    centres = np.vstack([g.hole_centres, g.half_hole_centres])
    wall = np.min(np.abs(np.linalg.norm(mesh.nodes[idx][:, None] - centres[None], axis=2) - g.r), axis=1) < 1e-9
    return outer | wall


@pytest.mark.parametrize("order", (1, 3))
def test_conforming_no_hanging_nodes(meshes, order):
    m = meshes[(2, order)]
    counts = _edge_counts(m)
    assert set(counts.values()) <= {1, 2}
    boundary = [e for e, c in counts.items() if c == 1]
    for edge in boundary:
        assert np.all(_on_outer_boundary_or_wall(m, np.fromiter(edge, int)))
    wall_edges = {frozenset(e) for h in m.holes for e in h.edges}
    assert wall_edges <= set(boundary)
    # boundary edges: 2 straight edges of 4 n_arc, 2 vertical edges of 2 n_strip + 3 * 2 n_radial,
    # 9 full walls of 4 n_arc and 6 half walls of 2 n_arc (n_arc = 4, n_radial = n_strip = 2)
    assert len(boundary) == 2 * 16 + 2 * (4 + 12) + 9 * 16 + 6 * 8
    # Euler characteristic of the conforming mesh: V - E + F = 1 - (number of
    # interior boundary loops); the half holes belong to the outer loop.
    n_vertices = np.unique(m.elements[:, m.element.corners]).size
    n_edges, n_faces = len(counts), m.n_elements
    n_inner_loops = 9  # full holes; half holes are part of the outer loop
    assert n_vertices - n_edges + n_faces == 1 - n_inner_loops


def test_node_sets_on_their_edges_and_sorted(meshes):
    m = meshes[(2, 3)]
    g = GEOMETRY
    for name, axis, value in (("bottom", 1, 0.0), ("top", 1, g.height), ("left", 0, 0.0), ("right", 0, g.width)):
        idx = m.node_sets[name]
        np.testing.assert_allclose(m.nodes[idx, axis], value, atol=1e-12)
        assert np.all(np.diff(m.nodes[idx, 1 - axis]) > 0)
        expected = np.flatnonzero(np.abs(m.nodes[:, axis] - value) < 1e-9)
        np.testing.assert_array_equal(np.sort(idx), expected)
    assert m.node_sets["bottom"].size == 4 * 4 * 3 + 1
    np.testing.assert_allclose(m.nodes[m.node_sets["bottom"][[0, -1]]], [[0, 0], [g.width, 0]], atol=1e-12)
    # the left edge has solid parts only between the half holes and in the strips
    left_y = m.nodes[m.node_sets["left"], 1]
    for c in g.half_hole_centres[:3]:
        assert not np.any(np.abs(left_y - c[1]) < g.r - 1e-9)


def test_key_points_are_nodes(meshes):
    g = GEOMETRY
    a, r = g.a, g.r
    for p in (1, 2, 3):
        m = meshes[(1, p)]
        for point in [(2 * a, 2 * a + r), (2 * a, 2 * a - r), (2 * a - r, 2 * a), (2 * a + r, 2 * a),
                      (g.width / 2, 0.0), (g.width / 2, g.height), (0, 0), (g.width, g.height)]:
            i = m.node_at(point)
            np.testing.assert_allclose(m.nodes[i], point, atol=1e-12)
        c = m.holes[m.central_hole]
        np.testing.assert_allclose(c.centre, [2 * a, 2 * a])
        assert m.node_at((2 * a, 2 * a + r)) in c.nodes
    with pytest.raises(ValueError, match="no node within"):
        meshes[(1, 3)].node_at((2 * a, 2 * a))  # hole centre


def test_mirror_map_is_a_correct_involution(meshes):
    for key in ((1, 2), (2, 3)):
        m = meshes[key]
        mirror = m.mirror_nodes()
        np.testing.assert_array_equal(mirror[mirror], np.arange(m.n_nodes))
        np.testing.assert_allclose(m.nodes[mirror, 0], GEOMETRY.width - m.nodes[:, 0], atol=1e-12)
        np.testing.assert_allclose(m.nodes[mirror, 1], m.nodes[:, 1], atol=0)
        mid = m.node_at((GEOMETRY.width / 2, 0.0))
        assert mirror[mid] == mid
        np.testing.assert_array_equal(np.sort(mirror[m.node_sets["left"]]), np.sort(m.node_sets["right"]))
    with pytest.raises(ValueError, match="not mirror symmetric"):
        meshes[(1, 3)].mirror_nodes(x_mirror=GEOMETRY.width / 3)


def test_perturbed_keeps_topology_and_validates(meshes):
    m = meshes[(1, 3)]
    eps = 0.01
    moved = m.perturbed(eps * m.nodes)  # uniform dilation by (1 + eps)
    assert moved.area() == pytest.approx((1 + eps) ** 2 * m.area(), rel=1e-12)
    assert moved.elements is m.elements or np.array_equal(moved.elements, m.elements)
    assert moved.node_sets.keys() == m.node_sets.keys()
    assert moved.holes == m.holes and moved.central_hole == m.central_hole
    assert m.area() == pytest.approx(GEOMETRY.area, rel=1e-4)  # original untouched
    d = np.zeros_like(m.nodes)
    d[5, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        m.perturbed(d)
    with pytest.raises(ValueError, match="shape"):
        m.perturbed(np.zeros((3, 2)))
    d = np.zeros_like(m.nodes)
    d[m.node_at((2 * GEOMETRY.a, 2 * GEOMETRY.a + GEOMETRY.r))] = (0.0, -2 * GEOMETRY.r)  # through the hole
    with pytest.raises(ValueError, match="inverts"):
        m.perturbed(d)
    asymmetric = m.perturbed(np.column_stack([1e-3 * m.nodes[:, 1], np.zeros(m.n_nodes)]))
    with pytest.raises(ValueError, match="not mirror symmetric"):
        asymmetric.mirror_nodes()


def test_arrays_are_read_only(meshes):
    m = meshes[(1, 2)]
    with pytest.raises(ValueError):
        m.nodes[0, 0] = 1.0
    with pytest.raises(ValueError):
        m.holes[0].nodes[0] = 1


def test_elements_are_counter_clockwise_lexicographic(meshes):
    m = meshes[(1, 3)]
    el = LagrangeQuad(3)
    x = m.element_coordinates()
    corners = x[:, el.corners]
    signed_area = 0.5 * np.sum(corners[..., 0] * np.roll(corners[..., 1], -1, 1)
                               - np.roll(corners[..., 0], -1, 1) * corners[..., 1], axis=1)
    assert signed_area.min() > 0.0
    # lexicographic: node (1, 0) is nearer corner 0 than corner 1, and node
    # (0, 1) (index 4) nearer corner 0 than corner 3
    for node, corner in ((1, el.corners[1]), (4, el.corners[3])):
        near = np.linalg.norm(x[:, node] - x[:, 0], axis=1)
        far = np.linalg.norm(x[:, node] - x[:, corner], axis=1)
        assert np.all(near < far)


def test_lattice_without_half_holes_and_general_counts():
    g = LatticeGeometry(half_holes=False)
    m = lattice_mesh(g, MeshOptions.refinement(2, order=2))
    assert len(m.holes) == 9 and all(h.full for h in m.holes)
    assert m.area() == pytest.approx(g.area, rel=5e-5)
    np.testing.assert_allclose(m.nodes[m.node_sets["left"], 1], np.linspace(0, g.height, 4 * 4 * 2 + 1), atol=1e-12)
    m.mirror_nodes()
    g2 = LatticeGeometry(n_cols=2, n_rows=1)
    m2 = lattice_mesh(g2, MeshOptions.refinement(2, order=3))
    assert m2.central_hole is None and len(m2.holes) == 4
    assert m2.area() == pytest.approx(g2.area, rel=1e-5)
    assert m2.element_jacobian_min() > 0
    m2.node_at((g2.width / 2, 0.0))
    assert set(_edge_counts(m2).values()) == {1, 2}


def test_scaled_geometry_scales_the_mesh(meshes):
    s = 2.5
    m = meshes[(2, 3)]
    big = lattice_mesh(GEOMETRY.scaled(s), MeshOptions.refinement(2, order=3))
    np.testing.assert_array_equal(big.elements, m.elements)
    np.testing.assert_allclose(big.nodes, s * m.nodes, rtol=1e-13, atol=1e-12)
    assert big.area() == pytest.approx(s**2 * m.area(), rel=1e-13)


def test_refinement_family_spans_the_dof_range():
    dofs = [lattice_mesh(GEOMETRY, MeshOptions.refinement(lvl, order=3)).n_dofs for lvl in (1, 3, 5)]
    assert dofs[0] < 3000 and 15000 < dofs[1] < 25000 and dofs[2] > 45000
    assert MeshOptions() == MeshOptions.refinement(4)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(order=4), "order"),
        (dict(order=2.0), "order"),
        (dict(n_arc=3), "even"),
        (dict(n_arc=0), "even"),
        (dict(n_radial=0), "n_radial"),
        (dict(n_strip=-1), "n_strip"),
        (dict(radial_grading=0.0), "radial_grading"),
        (dict(radial_grading=float("nan")), "radial_grading"),
    ],
)
def test_mesh_options_reject_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        MeshOptions(**kwargs)
    with pytest.raises(ValueError, match="level"):
        MeshOptions.refinement(0)


# ------------------------------------------------------------- rectangles
@pytest.mark.parametrize("order", (1, 2, 3))
def test_rectangle_mesh_basics(order):
    w, h, nx, ny = 30.0, 2.0, 6, 2
    m = rectangle_mesh(w, h, nx, ny, order)
    assert m.holes == () and m.central_hole is None and m.geometry is None
    assert m.n_elements == nx * ny
    assert m.n_nodes == (nx * order + 1) * (ny * order + 1)
    assert m.area() == pytest.approx(w * h, rel=1e-14)
    assert m.element_jacobian_min() == pytest.approx(w * h / (4 * nx * ny), rel=1e-12)
    np.testing.assert_allclose(m.nodes[m.node_sets["bottom"], 0], np.linspace(0, w, nx * order + 1), atol=1e-13)
    np.testing.assert_allclose(m.nodes[m.node_sets["right"], 1], np.linspace(0, h, ny * order + 1), atol=1e-13)
    np.testing.assert_allclose(m.nodes[m.node_sets["top"], 1], h)
    np.testing.assert_allclose(m.nodes[m.node_sets["left"], 0], 0.0)
    mirror = m.mirror_nodes()
    np.testing.assert_array_equal(mirror[mirror], np.arange(m.n_nodes))
    assert set(_edge_counts(m).values()) == {1, 2}


@pytest.mark.parametrize(
    "args, message",
    [((0.0, 1.0, 2, 2, 2), "width"), ((1.0, float("nan"), 2, 2, 2), "height"),
     ((1.0, 1.0, 0, 2, 2), "nx"), ((1.0, 1.0, 2, 1.5, 2), "ny"), ((1.0, 1.0, 2, 2, 5), "order")],
)
def test_rectangle_mesh_rejects_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        rectangle_mesh(*args)


def test_mesh_constructor_validates():
    m = rectangle_mesh(1.0, 1.0, 1, 1, 1)
    with pytest.raises(ValueError, match="shape"):
        Mesh(nodes=m.nodes, elements=m.elements, order=2)
    with pytest.raises(ValueError, match="out of range"):
        Mesh(nodes=m.nodes[:3], elements=m.elements, order=1)
    bad = m.nodes.copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="finite"):
        Mesh(nodes=bad, elements=m.elements, order=1)
