"""Compressible Neo-Hookean material in plane strain.

Strain-energy density (per unit reference volume, MPa = N/mm^2 = mJ/mm^3):

    W(F) = mu/2 (I1 - 3) - mu ln J + lam/2 (ln J)^2,

with F the in-plane 2x2 deformation gradient, the out-of-plane stretch equal
to 1 (plane strain), I1 = tr(F^T F) + 1, J = det F and
lam = 2 mu nu / (1 - 2 nu) the first Lame constant. The stress-free state is
F = I; for small strains the law reduces to linear isotropic elasticity with
shear modulus mu and Poisson ratio nu.

All functions are pure and vectorised over leading axes: F has shape
(..., 2, 2) with F[..., i, J] = dx_i/dX_J.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fe_surrogate.numerics.newton import EvaluationError

__all__ = ["NeoHookean", "InvertedElementError"]


class InvertedElementError(EvaluationError):
    """A deformation gradient with det F <= 0 (or not finite) was evaluated.

    Raised instead of returning NaN; as an `EvaluationError` it makes
    `fe_surrogate.numerics.newton.newton` cut its step back.
    """


@dataclass(frozen=True)
class NeoHookean:
    """Plane-strain compressible Neo-Hookean law.

    mu: shear modulus in MPa (default 0.024 MPa = 24 kPa, the lattice elastomer).
    nu: small-strain Poisson ratio, -1 < nu < 0.5 (default 0.48).
    """

    mu: float = 0.024
    nu: float = 0.48

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mu) and self.mu > 0.0):
            raise ValueError(f"NeoHookean: shear modulus mu must be finite and > 0 (MPa), got {self.mu!r}")
        if not (math.isfinite(self.nu) and -1.0 < self.nu < 0.5):
            raise ValueError(f"NeoHookean: Poisson ratio nu must satisfy -1 < nu < 0.5, got {self.nu!r}")

    @property
    def lame_lambda(self) -> float:
        """First Lame constant lam = 2 mu nu / (1 - 2 nu), MPa."""
        return 2.0 * self.mu * self.nu / (1.0 - 2.0 * self.nu)

    @property
    def youngs_modulus_plane_strain(self) -> float:
        """Small-strain plane-strain modulus E' = E / (1 - nu^2) = 2 mu / (1 - nu), MPa.

        It is the slope of in-plane uniaxial stress against strain with the
        out-of-plane strain held at zero and the other in-plane direction free.
        """
        return 2.0 * self.mu / (1.0 - self.nu)

    def _invariants(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (F, J, H = F^{-T}); raise InvertedElementError if any J <= 0."""
        F = np.asarray(F, dtype=float)
        if F.shape[-2:] != (2, 2):
            raise ValueError(f"NeoHookean: F must have shape (..., 2, 2), got {F.shape}")
        J = F[..., 0, 0] * F[..., 1, 1] - F[..., 0, 1] * F[..., 1, 0]
        bad = ~(J > 0.0)
        if np.any(bad):
            finite = J[np.isfinite(J)]
            worst = float(finite.min()) if finite.size else float("nan")
            raise InvertedElementError(
                f"det F <= 0 (or not finite) at {int(bad.sum())} of {J.size} points (min det F = {worst:.3e})"
            )
        H = np.empty_like(F)
        H[..., 0, 0] = F[..., 1, 1]
        H[..., 0, 1] = -F[..., 1, 0]
        H[..., 1, 0] = -F[..., 0, 1]
        H[..., 1, 1] = F[..., 0, 0]
        H /= J[..., None, None]
        return F, J, H

    def energy_density(self, F: np.ndarray) -> np.ndarray:
        """W(F), MPa (energy per reference volume); shape F.shape[:-2]."""
        F, J, _ = self._invariants(F)
        lnJ = np.log(J)
        I1 = np.einsum("...iJ,...iJ->...", F, F) + 1.0
        return 0.5 * self.mu * (I1 - 3.0) - self.mu * lnJ + 0.5 * self.lame_lambda * lnJ**2

    def first_piola(self, F: np.ndarray) -> np.ndarray:
        """First Piola-Kirchhoff stress P = dW/dF = mu F + (lam ln J - mu) F^{-T}, MPa."""
        F, J, H = self._invariants(F)
        return self.mu * F + (self.lame_lambda * np.log(J) - self.mu)[..., None, None] * H

    def tangent(self, F: np.ndarray) -> np.ndarray:
        """Material tangent A[..., i, J, k, L] = dP_iJ / dF_kL, MPa.

        A = mu d_ik d_JL + lam H_iJ H_kL + (mu - lam ln J) H_iL H_kJ with
        H = F^{-T}; it has the major symmetry A_iJkL = A_kLiJ exactly.
        """
        return self.stress_and_tangent(F)[1]

    def stress_and_tangent(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, A) in one pass; see `first_piola` and `tangent`."""
        return self.energy_stress_tangent(F)[1:]

    def energy_stress_tangent(self, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(W, P, A) in one pass (used by the assembler's `linearize`)."""
        F, J, H = self._invariants(F)
        lam = self.lame_lambda
        lnJ = np.log(J)
        I1 = np.einsum("...iJ,...iJ->...", F, F) + 1.0
        W = 0.5 * self.mu * (I1 - 3.0) - self.mu * lnJ + 0.5 * lam * lnJ**2
        P = self.mu * F + (lam * lnJ - self.mu)[..., None, None] * H
        c = (self.mu - lam * lnJ)[..., None, None, None, None]
        A = lam * (H[..., :, :, None, None] * H[..., None, None, :, :])
        A += c * (H[..., :, None, None, :] * np.swapaxes(H, -1, -2)[..., None, :, :, None])
        for i in range(2):
            for j in range(2):
                A[..., i, j, i, j] += self.mu
        return W, P, A
