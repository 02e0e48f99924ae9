"""Vectorised total-Lagrangian assembly of the hyperelastic energy, its
gradient and its Hessian on a Lagrange-quadrilateral mesh.

Everything that depends only on the reference configuration is computed once
in `Assembler.__init__`: reference shape-function gradients at the Gauss
points, det(dX/dxi) x Gauss weights, and the CSR sparsity pattern of the
tangent with a scatter map, so that each tangent assembly only fills the CSR
data array (same pattern, same index arrays, every call).

Units: the `fe_surrogate` package docstring (u in mm, energy in N, internal
forces in N/mm, all per unit depth); the tangent in N/mm^2 (force per depth per mm).
DOF numbering is interleaved: u[2 i] = u_x, u[2 i + 1] = u_y of node i.
"""

from __future__ import annotations

import copy

import numpy as np
import scipy.sparse as sp

from fe_surrogate.fem.element import LagrangeQuad, gauss_legendre_square
from fe_surrogate.fem.material import NeoHookean

__all__ = ["Assembler"]


class Assembler:
    """Energy, internal force and tangent of `material` on `mesh`.

    mesh: a `fe_surrogate.fem.mesh.Mesh` (uses `nodes`, `elements`, `order`).
    material: a hyperelastic law with `energy_density`, `first_piola`,
        `stress_and_tangent` and `energy_stress_tangent` of F (..., 2, 2).
    quadrature: Gauss-Legendre points per direction (default order + 1: full
        integration, exact for the small-strain stiffness of undistorted
        elements; the patch tests in tests/test_fe_verification.py pass with it
        on curved elements).
    """

    def __init__(self, mesh, material: NeoHookean, quadrature: int | None = None) -> None:
        order = int(mesh.order)
        n_gauss = order + 1 if quadrature is None else int(quadrature)
        if n_gauss < 1:
            raise ValueError(f"Assembler: quadrature must be >= 1 point per direction, got {quadrature!r}")
        nodes = np.asarray(mesh.nodes, dtype=float)
        conn = np.asarray(mesh.elements, dtype=np.int64)
        n_en = (order + 1) ** 2
        if conn.ndim != 2 or conn.shape[1] != n_en:
            raise ValueError(f"Assembler: elements must have shape (E, {n_en}) for order {order}, got {conn.shape}")
        self.mesh = mesh
        self.material = material
        self.n_dofs = 2 * nodes.shape[0]
        self.n_elements, self.n_element_nodes = conn.shape
        self.n_gauss = n_gauss**2
        self._n_gauss_1d = n_gauss

        self._set_reference(nodes, conn)

        edofs = np.empty((self.n_elements, n_en, 2), dtype=np.int64)
        edofs[..., 0] = 2 * conn
        edofs[..., 1] = 2 * conn + 1
        self._edofs = edofs.reshape(self.n_elements, 2 * n_en)  # local index 2 a + i
        self._build_pattern(edofs)

    def with_mesh(self, mesh) -> "Assembler":
        """The same assembler on a mesh of the same topology with moved nodes.

        Reuses the sparsity pattern and scatter maps (the costly part of
        ``__init__``) and recomputes only the reference geometry: for
        imperfect geometries x0 + eta u_bar at many amplitudes eta.
        Raises ValueError if the mesh's elements or order differ.
        """
        if int(mesh.order) != int(self.mesh.order) or not np.array_equal(mesh.elements, self.mesh.elements):
            raise ValueError("Assembler.with_mesh: the mesh must have the same elements and order")
        other = copy.copy(self)
        other.mesh = mesh
        other._set_reference(np.asarray(mesh.nodes, dtype=float), np.asarray(mesh.elements, dtype=np.int64))
        return other

    def _set_reference(self, nodes: np.ndarray, conn: np.ndarray) -> None:
        """Reference-geometry quantities at the Gauss points (everything that depends on the nodes)."""
        n_en = self.n_element_nodes
        points, weights = gauss_legendre_square(self._n_gauss_1d)
        dN_ref = np.asarray(LagrangeQuad(self.mesh.order).grad(points))  # (g, a, K): dN_a/dxi_K
        X = nodes[conn]  # (E, a, I)
        jac = np.einsum("eaI,gaK->egIK", X, dN_ref)  # dX_I/dxi_K
        det = jac[..., 0, 0] * jac[..., 1, 1] - jac[..., 0, 1] * jac[..., 1, 0]
        if np.any(det <= 0.0):
            bad = np.unique(np.nonzero(det <= 0.0)[0])
            raise ValueError(
                f"Assembler: {bad.size} element(s) have a non-positive reference Jacobian "
                f"(first: {bad[:5].tolist()}); check node ordering (counter-clockwise) and mesh distortion"
            )
        inv = np.empty_like(jac)
        inv[..., 0, 0] = jac[..., 1, 1]
        inv[..., 0, 1] = -jac[..., 0, 1]
        inv[..., 1, 0] = -jac[..., 1, 0]
        inv[..., 1, 1] = jac[..., 0, 0]
        inv /= det[..., None, None]
        dNdX = np.einsum("gaK,egKJ->egJa", dN_ref, inv)  # (E, g, J, a): dN_a/dX_J
        self.weights = det * weights[None, :]  # (E, g): det(dX/dxi) w_g, mm^2
        # Two layouts of the same gradients for batched matmuls.
        self._B_gJa = np.ascontiguousarray(dNdX.reshape(self.n_elements, 2 * self.n_gauss, n_en))
        self._B_agJ = np.ascontiguousarray(self._B_gJa.transpose(0, 2, 1))
        self._Bw_g_La = np.ascontiguousarray(dNdX * self.weights[:, :, None, None])  # (E, g, L, b)
        shape = np.asarray(LagrangeQuad(self.mesh.order).shape(points))
        self.quadrature_points = np.einsum("eaI,ga->egI", X, shape)

    # ------------------------------------------------------------------ setup
    def _build_pattern(self, edofs: np.ndarray) -> None:
        """CSR pattern of the tangent and the element-entry -> data scatter map.

        Element matrices are produced in the layout (e, a, i, k, b) (row DOF
        (a, i), column DOF (b, k)); `_scatter` maps each of those entries to
        its position in the CSR data array.
        """
        n = self.n_dofs
        rows = np.broadcast_to(edofs[:, :, :, None, None], edofs.shape[:2] + (2, 2, edofs.shape[1]))
        cols = np.broadcast_to(edofs.transpose(0, 2, 1)[:, None, None, :, :], rows.shape)
        keys = (rows * n + cols).ravel()
        unique, scatter = np.unique(keys, return_inverse=True)
        pr, pc = np.divmod(unique, n)
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(pr, minlength=n), out=indptr[1:])
        self._indptr = indptr.astype(np.int32) if unique.size < 2**31 else indptr
        self._indices = pc.astype(self._indptr.dtype)
        self._transpose = np.searchsorted(unique, pc * n + pr)  # data index of (c, r) for (r, c)
        self.nnz = unique.size
        self._gather = np.argsort(scatter, kind="stable")
        self._segments = np.searchsorted(scatter[self._gather], np.arange(self.nnz))

    # ------------------------------------------------------------- kinematics
    def _check(self, u: np.ndarray) -> np.ndarray:
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_dofs,):
            raise ValueError(f"Assembler: u must have shape ({self.n_dofs},), got {u.shape}")
        if not np.all(np.isfinite(u)):
            raise ValueError("Assembler: u contains non-finite values")
        return u

    def deformation_gradient(self, u: np.ndarray) -> np.ndarray:
        """F = I + Grad u at every Gauss point, shape (E, g, 2, 2)."""
        ue = self._check(u)[self._edofs].reshape(self.n_elements, self.n_element_nodes, 2)
        grad = np.matmul(ue.transpose(0, 2, 1), self._B_agJ)  # (E, i, (g, J))
        F = grad.reshape(self.n_elements, 2, self.n_gauss, 2).transpose(0, 2, 1, 3).copy()
        F[..., 0, 0] += 1.0
        F[..., 1, 1] += 1.0
        return F

    def min_jacobian(self, u: np.ndarray) -> float:
        """Smallest det F over all Gauss points (no error is raised here)."""
        F = self.deformation_gradient(u)
        return float(np.min(F[..., 0, 0] * F[..., 1, 1] - F[..., 0, 1] * F[..., 1, 0]))

    @property
    def area(self) -> float:
        """Reference area of the mesh, mm^2 (= volume per unit depth)."""
        return float(self.weights.sum())

    # ------------------------------------------------------------ assembly
    def _force(self, P: np.ndarray) -> np.ndarray:
        """Global f_a,i = sum_g w_g P_iJ dN_a/dX_J from P (E, g, i, J)."""
        Pw = (P * self.weights[:, :, None, None]).transpose(0, 1, 3, 2)  # (E, g, J, i)
        fe = np.matmul(self._B_agJ, Pw.reshape(self.n_elements, 2 * self.n_gauss, 2))
        return np.bincount(self._edofs.ravel(), weights=fe.ravel(), minlength=self.n_dofs)

    def _stiffness(self, A: np.ndarray) -> sp.csr_matrix:
        """Global CSR tangent from the material tangent A (E, g, i, J, k, L)."""
        E, g, n = self.n_elements, self.n_gauss, self.n_element_nodes
        AJ = A.transpose(0, 1, 3, 2, 4, 5).reshape(E, g, 8, 2)  # (J, i, k) x L
        Y = np.matmul(AJ, self._Bw_g_La)  # (E, g, (J, i, k), b)
        Y = Y.reshape(E, 2 * g, 4 * n)  # ((g, J), (i, k, b))
        Ke = np.matmul(self._B_agJ, Y)  # (E, a, (i, k, b))
        data = np.add.reduceat(Ke.ravel()[self._gather], self._segments)
        data = 0.5 * (data + data[self._transpose])
        return sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n_dofs, self.n_dofs))

    def energy(self, u: np.ndarray) -> float:
        """Strain energy per unit depth, N (= J/m)."""
        W = self.material.energy_density(self.deformation_gradient(u))
        return float(np.sum(W * self.weights))

    def internal_force(self, u: np.ndarray) -> np.ndarray:
        """f_int = dE/du, N/mm, shape (n_dofs,)."""
        return self._force(self.material.first_piola(self.deformation_gradient(u)))

    def energy_and_force(self, u: np.ndarray) -> tuple[float, np.ndarray]:
        """(energy N, f_int N/mm) from one evaluation of the deformation gradients."""
        F = self.deformation_gradient(u)
        W = self.material.energy_density(F)
        return float(np.sum(W * self.weights)), self._force(self.material.first_piola(F))

    def tangent(self, u: np.ndarray) -> sp.csr_matrix:
        """K = d^2E/du^2 (N/mm^2) as symmetric CSR with the same pattern every call."""
        _, A = self.material.stress_and_tangent(self.deformation_gradient(u))
        return self._stiffness(A)

    def linearize(self, u: np.ndarray) -> tuple[float, np.ndarray, sp.csr_matrix]:
        """(energy, f_int, K) in one pass over the Gauss points."""
        W, P, A = self.material.energy_stress_tangent(self.deformation_gradient(u))
        return float(np.sum(W * self.weights)), self._force(P), self._stiffness(A)
