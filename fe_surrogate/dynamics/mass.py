"""Consistent mass matrix of the lattice and the robot-scale units of the FE matrices.

M_ab = depth * int rho N_a N_b dA for each displacement component (interleaved DOFs,
u[2 i] = u_x, u[2 i + 1] = u_y), integrated with the assembler's Gauss rule on the
reference mesh (mm). `RobotScale` converts the FE matrices (scale 1, mm, per unit
depth) to the robot's lattice (in-plane scale s, depth D): hyperelastic stiffness per
depth is scale-free, so K [N/m] = K_fe [N/mm^2] * 1e6 * D [m], and mass scales with
s^2 D: M [kg] = rho [kg/m^3] * 1e-6 * s^2 * D * int N N dA [mm^2]. Reduced
coordinates keep their FE meaning (displacements) at robot scale, in metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fe_surrogate.fem.element import LagrangeQuad, gauss_legendre_square

__all__ = ["RobotScale", "area_mass_matrix"]


@dataclass(frozen=True)
class RobotScale:
    """The robot's lattice relative to the FE model: in-plane scale (1) and depth (m)."""

    scale: float = 2.5
    depth: float = 0.1

    def __post_init__(self) -> None:
        for name in ("scale", "depth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"RobotScale.{name} must be a positive number, got {v!r}")

    def stiffness(self, K_fe):
        """FE tangent (N/mm^2, per unit depth, scale 1) -> robot stiffness (N/m)."""
        return K_fe * (1e6 * self.depth)

    def mass(self, area_mass, density: float):
        """int N N dA (mm^2, scale 1) and density (kg/m^3) -> robot mass matrix (kg)."""
        return area_mass * (density * 1e-6 * self.scale**2 * self.depth)

    def length(self, mm: float) -> float:
        """An FE length (mm, scale 1) at robot scale (m)."""
        return mm * 1e-3 * self.scale


def area_mass_matrix(assembler) -> sp.csr_matrix:
    """int N_a N_b dA (mm^2) on the assembler's reference mesh, expanded to both displacement
    components (block-diagonal per node pair): multiply by density and depth for the mass."""
    mesh = assembler.mesh
    points, _ = gauss_legendre_square(math.isqrt(assembler.n_gauss))  # the assembler's own rule
    N = np.asarray(LagrangeQuad(mesh.order).shape(points))  # (g, a)
    Me = np.einsum("eg,ga,gb->eab", assembler.weights, N, N)  # (E, a, b)
    conn = np.asarray(mesh.elements, dtype=np.int64)
    rows = np.broadcast_to(conn[:, :, None], Me.shape).ravel()
    cols = np.broadcast_to(conn[:, None, :], Me.shape).ravel()
    n = mesh.n_nodes
    scalar = sp.coo_matrix((Me.ravel(), (rows, cols)), shape=(n, n)).tocsr()
    return sp.kron(scalar, sp.identity(2, format="csr"), format="csr")
