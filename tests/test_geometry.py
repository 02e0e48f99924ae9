"""LatticeGeometry: dimensions, hole layout and input validation."""

import math

import numpy as np
import pytest

from fe_surrogate.fem.geometry import LatticeGeometry


def test_baseline_dimensions_match_the_reference_lattice():
    g = LatticeGeometry()
    assert g.width == pytest.approx(50.2, abs=1e-12)
    assert g.height == pytest.approx(50.2, abs=1e-12)
    assert g.strip_thickness == pytest.approx(12.55 - 5.46, abs=1e-12)
    assert g.porosity == pytest.approx(math.pi * 5.46**2 / 12.55**2, rel=1e-14)
    assert 0.59 < g.porosity < 0.60


def test_hole_centres_and_central_hole():
    g = LatticeGeometry()
    a = g.a
    expected = np.array([[i * a, j * a] for j in (1, 2, 3) for i in (1, 2, 3)])
    np.testing.assert_allclose(g.hole_centres, expected, atol=1e-12)
    half = g.half_hole_centres
    np.testing.assert_allclose(half[:3], [[0, a], [0, 2 * a], [0, 3 * a]], atol=1e-12)
    np.testing.assert_allclose(half[3:], [[4 * a, a], [4 * a, 2 * a], [4 * a, 3 * a]], atol=1e-12)
    index, centre = g.central_hole
    assert index == 4
    np.testing.assert_allclose(centre, [2 * a, 2 * a], atol=1e-12)
    np.testing.assert_allclose(g.hole_centres[g.central_hole.index], g.central_hole.centre)


def test_area_counts_full_and_half_holes():
    g = LatticeGeometry()
    assert g.area == pytest.approx(g.width * g.height - 12 * math.pi * g.r**2, rel=1e-14)
    g_no_half = LatticeGeometry(half_holes=False)
    assert g_no_half.half_hole_centres.shape == (0, 2)
    assert g_no_half.area == pytest.approx(g.width * g.height - 9 * math.pi * g.r**2, rel=1e-14)
    assert g.void_fraction == pytest.approx(12 * math.pi * g.r**2 / g.width**2, rel=1e-14)


def test_general_lattice_and_missing_central_hole():
    g = LatticeGeometry(n_cols=5, n_rows=1)
    assert g.width == pytest.approx(6 * g.a)
    assert g.height == pytest.approx(2 * g.a)
    np.testing.assert_allclose(g.central_hole.centre, [3 * g.a, g.a])
    assert not LatticeGeometry(n_cols=2, n_rows=3).has_central_hole
    with pytest.raises(ValueError, match="no unique central hole"):
        LatticeGeometry(n_cols=2, n_rows=3).central_hole


def test_scaled_multiplies_all_lengths():
    g = LatticeGeometry().scaled(2.5)
    assert g.a == pytest.approx(2.5 * 12.55) and g.r == pytest.approx(2.5 * 5.46)
    assert g.width == pytest.approx(125.5)
    assert g.porosity == pytest.approx(LatticeGeometry().porosity, rel=1e-14)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="scale factor"):
            LatticeGeometry().scaled(bad)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(a=float("nan")), "finite"),
        (dict(a=float("inf")), "finite"),
        (dict(r=float("nan")), "finite"),
        (dict(a=-1.0), "positive"),
        (dict(a=0.0), "positive"),
        (dict(r=-1.0), "positive"),
        (dict(r=0.0), "not a lattice"),
        (dict(r=6.275), "neighbouring holes touch"),
        (dict(r=7.0), "neighbouring holes touch"),
        (dict(n_cols=0), "positive integer"),
        (dict(n_rows=-2), "positive integer"),
        (dict(n_cols=2.0), "positive integer"),
        (dict(n_rows=True), "positive integer"),
        (dict(a="12"), "real number"),
        (dict(half_holes=1), "bool"),
    ],
)
def test_rejects_bad_input(kwargs, message):
    with pytest.raises(ValueError, match=message):
        LatticeGeometry(**kwargs)


def test_is_frozen():
    with pytest.raises(AttributeError):
        LatticeGeometry().a = 1.0
