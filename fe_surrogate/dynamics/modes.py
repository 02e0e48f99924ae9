"""Vibration modes of the lattice at a rest state, with the robot's rigid masses attached.

Free-vibration problem of the stance (robot scale, SI): the bottom edge held (its pad
pressed), u_a held (the glide spacing), the top edge one rigid fixture free along x (the
tied shear DOF u_s) carrying the rigid mass `top_mass` (fixture + carriage + pad), the
central hole free (slack bellow). With T the reduced space of that BC,

    (T^T K_t T) phi = omega^2 (T^T M T + top_mass e_s e_s^T) phi,

solved by shift-invert Lanczos (scipy.sparse.linalg.eigsh, sigma = 0) for the lowest
modes. Each mode is classified by its mass-weighted overlap with the Guyan shapes of the
shear and of the hole opening at the same state (u_a held): cos^2 of the mass angle
between the mode and each shape; "shear" or "hole opening" when that overlap is the larger
and above 1/2, else "compression" when over half its kinetic energy is vertical motion, else
"other". Modal damping ratios from Rayleigh damping C = alpha M_lattice + beta K_t.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fe_surrogate.dynamics.elastomer import rayleigh_ratio
from fe_surrogate.dynamics.reduction import GuyanBasis

__all__ = ["MODE_KINDS", "ModalResult", "free_vibration", "classify", "reduced_modes"]

MODE_KINDS = ("shear", "hole opening", "compression", "other")
_DOMINANT = 0.5


@dataclass(frozen=True, eq=False)
class ModalResult:
    """Lowest modes: omega (rad/s), shapes (n_dofs, k) full nodal displacement fields (mass-normalised
    with the attached mass), lattice_fraction (k,) share of each mode's kinetic energy in the
    elastomer, overlaps (k, 2) with the Guyan (shear, hole) shapes, vertical (k,) vertical share."""

    omega: np.ndarray
    shapes: np.ndarray
    lattice_fraction: np.ndarray
    overlaps: np.ndarray
    vertical: np.ndarray

    @property
    def hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)

    @property
    def kinds(self) -> list[str]:
        return [classify(o, v) for o, v in zip(self.overlaps, self.vertical)]

    def damping_ratios(self, alpha: float, beta: float) -> np.ndarray:
        return rayleigh_ratio(alpha, beta, self.omega, self.lattice_fraction)

    def first(self, kind: str) -> int | None:
        """Index of the lowest mode of `kind` (None if none among the computed ones)."""
        return next((i for i, k in enumerate(self.kinds) if k == kind), None)


def classify(overlaps: np.ndarray, vertical: float) -> str:
    """Kind of a mode from its overlaps (shear, hole) and vertical kinetic-energy share."""
    k = int(np.argmax(overlaps))
    if overlaps[k] > _DOMINANT:
        return MODE_KINDS[k]
    return "compression" if vertical > _DOMINANT else "other"


def free_vibration(space, u_s_dof: int, K, M, top_mass: float, basis: GuyanBasis, n_modes: int = 8
                   ) -> ModalResult:
    """Lowest n_modes of the stance (module docstring). space: the free-shear reduced space (u = T q);
    u_s_dof: the full DOF whose value is u_s; K, M: full tangent (N/m) and lattice mass (kg) at robot
    scale; top_mass: rigid mass on u_s (kg); basis: Guyan Phi at the state."""
    T = space.T
    s = space.master_index("u_s")
    K_r = space.reduce_matrix(K).tocsc()
    M_lat = (T.T @ M @ T).tocsc()
    M_r = (M_lat + sp.csc_matrix(([top_mass], ([s], [s])), shape=M_lat.shape)).tocsc()
    vals, vecs = spla.eigsh(K_r, k=n_modes, M=M_r, sigma=0.0, which="LM")
    order = np.argsort(vals)
    vals, vecs = vals[order], vecs[:, order]
    if np.any(vals <= 0):
        raise ValueError(f"the state is not stable: eigenvalues {vals[vals <= 0]}")
    shapes = T @ vecs  # full fields, unit in the total mass (vecs^T M_r vecs = I)

    def inner(a, b):  # total mass inner product: elastomer plus the rigid mass on u_s
        return a.T @ (M @ b) + top_mass * np.outer(a[u_s_dof], b[u_s_dof]).squeeze()

    psi = basis.phi[:, 1:]  # Guyan shapes of u_s and delta (u_a held)
    overlaps = np.column_stack([inner(shapes, psi[:, j]) ** 2 / inner(psi[:, j], psi[:, j]) for j in range(2)])
    vertical = np.zeros_like(shapes)
    vertical[1::2] = shapes[1::2]
    return ModalResult(np.sqrt(vals), shapes, np.einsum("ik,ik->k", vecs, M_lat @ vecs), overlaps,
                       np.einsum("ik,ik->k", vertical, M @ vertical))


def reduced_modes(M_r: np.ndarray, K_r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(omega rad/s, shapes) of the reduced model K_r x = omega^2 M_r x, lowest first."""
    vals, vecs = sla.eigh(K_r, M_r)
    if np.any(vals <= 0):
        raise ValueError(f"reduced stiffness not positive definite: {vals}")
    return np.sqrt(vals), vecs
