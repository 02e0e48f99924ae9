"""Lagrange line and quadrilateral bases, Gauss-Legendre rules."""

import itertools

import numpy as np
import pytest

from fe_surrogate.fem.element import LagrangeLine, LagrangeQuad, gauss_legendre_line, gauss_legendre_square

ORDERS = (1, 2, 3)
RNG_SEED = 1234


def _random_points(n, seed=RNG_SEED):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, size=(n, 2))


@pytest.mark.parametrize("order", ORDERS)
def test_local_nodes_are_lexicographic(order):
    el = LagrangeQuad(order)
    assert el.n_nodes == (order + 1) ** 2
    grid = np.linspace(-1.0, 1.0, order + 1)
    for j, i in itertools.product(range(order + 1), repeat=2):
        np.testing.assert_allclose(el.local_nodes[j * (order + 1) + i], [grid[i], grid[j]], atol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
def test_edges_run_counter_clockwise_between_corners(order):
    el = LagrangeQuad(order)
    corners = el.local_nodes[el.corners]
    np.testing.assert_allclose(corners, [[-1, -1], [1, -1], [1, 1], [-1, 1]], atol=1e-15)
    for k, edge in enumerate(el.edges):
        assert edge[0] == el.corners[k] and edge[-1] == el.corners[(k + 1) % 4]
        pts = el.local_nodes[edge]
        steps = np.diff(pts, axis=0)
        np.testing.assert_allclose(steps, np.broadcast_to(steps[0], steps.shape), atol=1e-15)  # straight, uniform


@pytest.mark.parametrize("order", ORDERS)
def test_partition_of_unity_and_kronecker(order):
    el = LagrangeQuad(order)
    pts = _random_points(50)
    np.testing.assert_allclose(el.shape(pts).sum(axis=1), 1.0, atol=1e-13)
    np.testing.assert_allclose(el.grad(pts).sum(axis=1), 0.0, atol=1e-12)
    np.testing.assert_allclose(el.shape(el.local_nodes), np.eye(el.n_nodes), atol=1e-13)
    line = LagrangeLine(order)
    np.testing.assert_allclose(line.shape(line.nodes), np.eye(order + 1), atol=1e-13)


@pytest.mark.parametrize("order", ORDERS)
def test_reproduces_tensor_polynomials_up_to_the_order(order):
    el = LagrangeQuad(order)
    pts = _random_points(40)
    xn, yn = el.local_nodes.T
    x, y = pts.T
    for p, q in itertools.product(range(order + 1), repeat=2):
        values = el.shape(pts) @ (xn**p * yn**q)
        np.testing.assert_allclose(values, x**p * y**q, atol=1e-12)
        grads = np.einsum("qkd,k->qd", el.grad(pts), xn**p * yn**q)
        dx = p * x ** max(p - 1, 0) * y**q
        dy = q * x**p * y ** max(q - 1, 0)
        np.testing.assert_allclose(grads, np.column_stack([dx, dy]), atol=1e-11)


@pytest.mark.parametrize("order", ORDERS)
def test_does_not_reproduce_the_next_degree(order):
    """The interpolant of xi^(order+1) differs from it: the tests above can fail."""
    el = LagrangeQuad(order)
    pts = _random_points(40)
    values = el.shape(pts) @ el.local_nodes[:, 0] ** (order + 1)
    assert np.max(np.abs(values - pts[:, 0] ** (order + 1))) > 1e-2


@pytest.mark.parametrize("order", ORDERS)
def test_gradient_matches_finite_differences(order):
    el, line = LagrangeQuad(order), LagrangeLine(order)
    pts = _random_points(20, seed=7) * 0.9
    h = 1e-6
    for d in range(2):
        step = np.zeros(2)
        step[d] = h
        fd = (el.shape(pts + step) - el.shape(pts - step)) / (2 * h)
        np.testing.assert_allclose(el.grad(pts)[:, :, d], fd, atol=1e-8)
    s = pts[:, 0]
    fd = (line.shape(s + h) - line.shape(s - h)) / (2 * h)
    np.testing.assert_allclose(line.grad(s), fd, atol=1e-8)


@pytest.mark.parametrize("n", range(1, 7))
def test_line_quadrature_exact_to_degree_2n_minus_1(n):
    x, w = gauss_legendre_line(n)
    assert x.shape == w.shape == (n,)
    for k in range(2 * n):
        exact = 2.0 / (k + 1) if k % 2 == 0 else 0.0
        assert np.sum(w * x**k) == pytest.approx(exact, abs=1e-13)
    exact_2n = 2.0 / (2 * n + 1)
    assert abs(np.sum(w * x ** (2 * n)) - exact_2n) > 1e-4


@pytest.mark.parametrize("n", range(1, 6))
def test_square_quadrature_exact_to_degree_2n_minus_1(n):
    pts, w = gauss_legendre_square(n)
    assert pts.shape == (n * n, 2) and w.shape == (n * n,)
    x1, _ = gauss_legendre_line(n)
    np.testing.assert_allclose(pts[:n, 0], x1)  # xi fastest
    assert w.sum() == pytest.approx(4.0, rel=1e-14)

    def moment(k):
        return 2.0 / (k + 1) if k % 2 == 0 else 0.0

    for p, q in itertools.product(range(2 * n), repeat=2):
        assert np.sum(w * pts[:, 0] ** p * pts[:, 1] ** q) == pytest.approx(moment(p) * moment(q), abs=1e-13)


def test_bicubic_mass_matrix_integrated_exactly():
    """sum_q N N^T w with 4x4 Gauss equals the exact (tensor of 1-D) mass matrix."""
    el, line = LagrangeQuad(3), LagrangeLine(3)
    pts, w = gauss_legendre_square(4)
    n_vals = el.shape(pts)
    mass = n_vals.T @ (w[:, None] * n_vals)
    s, ws = gauss_legendre_line(4)
    m1 = line.shape(s).T @ (ws[:, None] * line.shape(s))
    np.testing.assert_allclose(mass, np.kron(m1, m1), atol=1e-14)
    assert m1.sum() == pytest.approx(2.0, rel=1e-14)


@pytest.mark.parametrize("bad", [0, 4, -1, 2.0, True, "3"])
def test_rejects_unsupported_orders(bad):
    with pytest.raises(ValueError, match="order"):
        LagrangeQuad(bad)
    with pytest.raises(ValueError, match="order"):
        LagrangeLine(bad)


def test_rejects_bad_points_and_quadrature_sizes():
    el = LagrangeQuad(2)
    with pytest.raises(ValueError, match="shape"):
        el.shape(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="1-D"):
        el.line.shape(np.zeros((3, 2)))
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match="Gauss points"):
            gauss_legendre_line(bad)
