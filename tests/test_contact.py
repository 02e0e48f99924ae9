"""Hole-wall contact gap (self-contact is not modelled; paths stop at contact)."""
import numpy as np
import pytest

from fe_surrogate.fem.contact import MIN_SEPARATION_DEG, contact_gap, hole_gaps
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.mesh import MeshOptions, lattice_mesh, rectangle_mesh

GEO = LatticeGeometry()
MESH = lattice_mesh(GEO, MeshOptions.refinement(1, order=2))


def _central_wall_squash(factor: float) -> np.ndarray:
    """Displacement moving the central hole's wall nodes vertically towards its centre line."""
    u = np.zeros((MESH.n_nodes, 2))
    hole = MESH.holes[MESH.central_hole]
    y = MESH.nodes[hole.nodes, 1] - hole.centre[1]
    u[hole.nodes, 1] = -factor * y
    return u.ravel()


def test_undeformed_gap_is_the_chord_of_the_smallest_allowed_separation():
    spacing = 90.0 / (MESH.holes[0].nodes.size / 4)  # degrees between wall nodes
    theta = np.ceil(MIN_SEPARATION_DEG / spacing - 1e-9) * spacing
    expected = 2 * GEO.r * np.sin(np.deg2rad(theta) / 2)
    gaps = hole_gaps(MESH, np.zeros(MESH.n_dofs))
    assert gaps == pytest.approx(np.full(len(MESH.holes), expected), rel=1e-12)


@pytest.mark.parametrize("factor, sign", [(0.5, 1), (0.99, 1), (1.01, -1), (1.5, -1)])
def test_gap_changes_sign_when_the_walls_pass_through_each_other(factor, sign):
    gaps = hole_gaps(MESH, _central_wall_squash(factor))
    assert np.sign(gaps[MESH.central_hole]) == sign
    others = np.delete(gaps, MESH.central_hole)
    assert np.all(others > 0)
    assert contact_gap(MESH, _central_wall_squash(factor)) == pytest.approx(gaps.min())


def test_gap_shrinks_continuously_to_zero():
    g = [hole_gaps(MESH, _central_wall_squash(f))[MESH.central_hole] for f in (0.9, 0.95, 0.999)]
    assert g[0] > g[1] > g[2] > 0 and g[2] < 1e-2 * GEO.r


def test_block_without_holes_never_touches():
    block = rectangle_mesh(10.0, 5.0, 2, 2, order=2)
    assert contact_gap(block, np.zeros(block.n_dofs)) == np.inf
