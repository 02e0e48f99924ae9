"""Lagrange elements on equally spaced nodes and Gauss-Legendre quadrature.

Reference line [-1, 1]; reference square [-1, 1]^2 with coordinates (xi, eta).
Quadrilateral local node (i, j), i along xi and j along eta (each 0..order),
has index j (order + 1) + i (lexicographic, xi fastest).
"""

from __future__ import annotations

import numpy as np

SUPPORTED_ORDERS = (1, 2, 3)


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order not in SUPPORTED_ORDERS:
        raise ValueError(f"element order must be one of {SUPPORTED_ORDERS}, got {order!r}")
    return int(order)


def gauss_legendre_line(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss-Legendre rule on [-1, 1]: (points (n,), weights (n,)).

    Exact for polynomials of degree <= 2n - 1.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"number of Gauss points must be a positive integer, got {n!r}")
    return np.polynomial.legendre.leggauss(int(n))


def gauss_legendre_square(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n x n tensor Gauss-Legendre rule on [-1, 1]^2.

    Returns points (n^2, 2) as (xi, eta), point (i, j) at index j n + i, and
    weights (n^2,) summing to 4. Exact for xi^p eta^q with p, q <= 2n - 1.
    """
    x, w = gauss_legendre_line(n)
    xi, eta = np.meshgrid(x, x)
    return np.column_stack([xi.ravel(), eta.ravel()]), np.outer(w, w).ravel()


class LagrangeLine:
    """1-D Lagrange basis of the given order on equally spaced nodes of [-1, 1].

    Used for line integrals along element edges (e.g. consistent nodal loads
    on a curved hole wall): node k of an edge sits at ``nodes[k]``.
    """

    def __init__(self, order: int):
        self.order = _check_order(order)
        self.nodes = np.linspace(-1.0, 1.0, self.order + 1)
        # Monomial coefficients: column k holds the coefficients of N_k.
        self._coeffs = np.linalg.inv(np.vander(self.nodes, increasing=True))

    @property
    def n_nodes(self) -> int:
        return self.order + 1

    @staticmethod
    def _as_points(s) -> np.ndarray:
        s = np.asarray(s, dtype=float)
        if s.ndim != 1:
            raise ValueError(f"expected a 1-D array of reference coordinates, got shape {s.shape}")
        return s

    def shape(self, s) -> np.ndarray:
        """Shape functions N_k(s), shape (nq, order + 1)."""
        s = self._as_points(s)
        return np.vander(s, self.order + 1, increasing=True) @ self._coeffs

    def grad(self, s) -> np.ndarray:
        """Derivatives dN_k/ds, shape (nq, order + 1)."""
        s = self._as_points(s)
        powers = np.arange(self.order + 1)
        monomial_derivs = np.zeros((s.size, self.order + 1))
        monomial_derivs[:, 1:] = powers[1:] * np.vander(s, self.order, increasing=True)
        return monomial_derivs @ self._coeffs


class LagrangeQuad:
    """Tensor-product Lagrange quadrilateral of order 1, 2 or 3 (4, 9, 16 nodes).

    ``local_nodes`` (nen, 2): reference coordinates of the nodes, lexicographic
    numbering (index j (order + 1) + i). ``edges`` (4, order + 1): local node
    indices of the bottom, right, top and left edges, each listed
    counter-clockwise around the element, so edge k runs from corner k to
    corner k + 1.
    """

    def __init__(self, order: int):
        self.order = _check_order(order)
        self.line = LagrangeLine(self.order)
        p = self.order
        xi, eta = np.meshgrid(self.line.nodes, self.line.nodes)
        self.local_nodes = np.column_stack([xi.ravel(), eta.ravel()])
        ij = np.arange((p + 1) ** 2).reshape(p + 1, p + 1)  # ij[j, i]
        self.edges = np.array([ij[0, :], ij[:, p], ij[p, ::-1], ij[::-1, 0]])
        self.corners = self.edges[:, 0]

    @property
    def n_nodes(self) -> int:
        return (self.order + 1) ** 2

    @staticmethod
    def _as_points(points) -> np.ndarray:
        points = np.asarray(points, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2:
            raise ValueError(f"expected reference points of shape (nq, 2), got {points.shape}")
        return points

    def shape(self, points) -> np.ndarray:
        """Shape functions N(points), shape (nq, nen)."""
        points = self._as_points(points)
        nx = self.line.shape(points[:, 0])
        ny = self.line.shape(points[:, 1])
        return np.einsum("qj,qi->qji", ny, nx).reshape(points.shape[0], -1)

    def grad(self, points) -> np.ndarray:
        """Reference gradients dN/d(xi, eta), shape (nq, nen, 2)."""
        points = self._as_points(points)
        nq = points.shape[0]
        nx, dnx = self.line.shape(points[:, 0]), self.line.grad(points[:, 0])
        ny, dny = self.line.shape(points[:, 1]), self.line.grad(points[:, 1])
        d_xi = np.einsum("qj,qi->qji", ny, dnx).reshape(nq, -1)
        d_eta = np.einsum("qj,qi->qji", dny, nx).reshape(nq, -1)
        return np.stack([d_xi, d_eta], axis=-1)
