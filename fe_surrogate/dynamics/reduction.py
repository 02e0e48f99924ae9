"""Guyan (static) reduction of the lattice on the force law's coordinates q = (u_a, u_s, delta).

The force law is sampled on the `bonded` problem with u_a, u_s and the spread opening delta
all controlled and every other DOF relaxed (fe_surrogate.law.sampling). Its state u =
T z + sum_c q_c G_c; at an equilibrium the relaxed DOFs follow a change of q as

    (T^T K_t T) z_c = -T^T K_t G_c,        Phi_c = du/dq_c = G_c + T z_c,

(static condensation). The reduced matrices are M_r = Phi^T M Phi, K_r = Phi^T K_t Phi
and C_r = Phi^T C Phi; K_r is the Schur complement of the relaxed DOFs, so it must equal
the law's Hessian in physical units (`law_stiffness`), a check of both. All matrices here
are at robot scale (`RobotScale`): q in m, K in N/m, M in kg.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from fe_surrogate.dynamics.mass import RobotScale
from fe_surrogate.fem.model import LatticeModel

__all__ = ["COORDINATES", "GuyanBasis", "guyan_basis", "law_stiffness"]

COORDINATES = ("u_a", "u_s", "delta")


@dataclass(frozen=True, eq=False)
class GuyanBasis:
    """Phi (n_dofs, 3): the displacement sensitivity to (u_a, u_s, delta), dimensionless."""

    phi: np.ndarray

    def project(self, A) -> np.ndarray:
        """Phi^T A Phi (3 x 3) of a full (n_dofs x n_dofs) matrix."""
        return self.phi.T @ (A @ self.phi)


def controlled_bc(model: LatticeModel, half_angle_deg: float):
    """The law's sampling BC: bonded, u_a, u_s and the spread opening delta controlled."""
    return model.boundary(shear="controlled", opening="spread", opening_mode="control",
                          half_angle_deg=half_angle_deg)


def guyan_basis(model: LatticeModel, K_full, half_angle_deg: float = 15.0) -> GuyanBasis:
    """Phi at the state whose full tangent is K_full (any units: Phi is dimensionless)."""
    space = controlled_bc(model, half_angle_deg).space
    if tuple(sorted(space.controls)) != tuple(sorted(COORDINATES)):
        raise ValueError(f"expected controls {COORDINATES}, got {space.controls}")
    K_ff = space.reduce_matrix(K_full).tocsc()
    lu = spla.splu(K_ff)
    columns = []
    for c in COORDINATES:
        g = space.G[c]
        z = lu.solve(-space.reduce(K_full @ g))
        columns.append(g + space.T @ z)
    return GuyanBasis(np.column_stack(columns))


def law_stiffness(law, eps: float, gamma: float, delta_bar: float, geometry, scale: RobotScale,
                  shear_modulus_pa: float) -> np.ndarray:
    """The law's Hessian at (eps, gamma, delta_bar) as a stiffness on (u_a, u_s, delta) (N/m) at
    robot scale: E = mu L^2 D w with L = s * width, and q = (eps H, gamma H, delta_bar 2r)."""
    L = scale.length(geometry.width)
    H = scale.length(geometry.height)
    two_r = scale.length(2.0 * geometry.r)
    h = np.asarray(law.hessian(eps, gamma, delta_bar), dtype=float).reshape(3, 3)
    s = np.array([1.0 / H, 1.0 / H, 1.0 / two_r])
    return shear_modulus_pa * L**2 * scale.depth * (s[:, None] * h * s[None, :])
