"""Inertia and material damping of the lattice elastomer, with their sources.

Density: Smooth-On Ecoflex 00-30, a platinum-cure silicone whose small-strain
shear modulus (about 23 kPa: 100 % modulus 10 psi = 69 kPa, E ~ 3 mu) matches the
lattice's mu = 24 kPa; its technical bulletin gives the specific gravity 1.07 g/cm^3.

Damping: a hysteretic (structural) loss model, a frequency-independent loss factor
eta = tan delta_m = E''/E' of the elastomer, valid in the band `band_hz`. Soft
platinum-cure silicones measure tan delta of 0.05-0.3 at 1-100 Hz by dynamic
mechanical analysis; `loss_factor` = 0.1 is the value assumed here (replace it by the
grade's own DMA value; the report states the energy results' sensitivity to it).
A hysteretic material gives every mode the damping ratio zeta = eta / 2. It is
realised in the time domain as Rayleigh damping of the elastomer,
C = alpha M_lattice + beta K_t, fitted so that two chosen modes get exactly
zeta = eta/2 (`rayleigh_pair`); rigid fixture masses carry no material damping.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Elastomer", "rayleigh_pair", "rayleigh_ratio"]

_ROUNDING = 1e-9  # a mode without rigid mass has lattice fraction 1 up to rounding


@dataclass(frozen=True)
class Elastomer:
    """Density and loss model of the lattice elastomer (see the module docstring).

    density: kg/m^3; loss_factor: eta = tan delta_m (dimensionless, hysteretic);
    band_hz: (f_lo, f_hi), the frequency range where the loss factor holds (Hz).
    """

    density: float = 1070.0
    density_source: str = "Smooth-On Ecoflex 00-30 technical bulletin: specific gravity 1.07 g/cm^3"
    loss_factor: float = 0.1
    loss_source: str = ("hysteretic loss factor tan delta_m = 0.1, assumed within the 0.05-0.3 that DMA "
                        "gives for soft platinum-cure silicones at 1-100 Hz; zeta = tan delta_m / 2")
    band_hz: tuple[float, float] = (1.0, 100.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.density) and self.density > 0.0):
            raise ValueError(f"Elastomer.density must be a positive number (kg/m^3), got {self.density!r}")
        if not (math.isfinite(self.loss_factor) and 0.0 <= self.loss_factor < 2.0):
            raise ValueError(f"Elastomer.loss_factor must be in [0, 2), got {self.loss_factor!r}")
        lo, hi = self.band_hz
        if not (0.0 < lo < hi and math.isfinite(hi)):
            raise ValueError(f"Elastomer.band_hz must be (lo, hi) with 0 < lo < hi, got {self.band_hz!r}")

    @property
    def damping_ratio(self) -> float:
        """Modal damping ratio of the hysteretic model, eta / 2."""
        return 0.5 * self.loss_factor

    def describe(self) -> dict:
        return {"density_kg_m3": self.density, "density_source": self.density_source,
                "loss_factor": self.loss_factor, "loss_source": self.loss_source,
                "band_hz": list(self.band_hz), "damping_ratio": self.damping_ratio}


def rayleigh_ratio(alpha: float, beta: float, omega, lattice_fraction=1.0) -> np.ndarray:
    """Damping ratio of a mode of circular frequency omega (rad/s) under C = alpha M_lattice + beta K:
    zeta = (alpha f + beta omega^2) / (2 omega), f = phi^T M_lattice phi / phi^T M phi the share of
    the mode's kinetic energy carried by the elastomer (1 without rigid masses)."""
    omega = np.asarray(omega, dtype=float)
    return (alpha * np.asarray(lattice_fraction, dtype=float) + beta * omega**2) / (2.0 * omega)


def rayleigh_pair(omegas, zeta: float, lattice_fractions=(1.0, 1.0)) -> tuple[float, float]:
    """(alpha 1/s, beta s) giving damping ratio zeta to the two modes of circular frequencies
    `omegas` (rad/s, distinct) whose elastomer kinetic-energy shares are `lattice_fractions`."""
    w = np.asarray(omegas, dtype=float)
    f = np.asarray(lattice_fractions, dtype=float)
    if w.shape != (2,) or not np.all(w > 0) or w[0] == w[1]:
        raise ValueError(f"omegas must be two distinct positive frequencies (rad/s), got {omegas!r}")
    if f.shape != (2,) or not np.all((f > 0) & (f <= 1 + _ROUNDING)):
        raise ValueError(f"lattice_fractions must be two numbers in (0, 1], got {lattice_fractions!r}")
    f = np.minimum(f, 1.0)
    A = np.column_stack([f / (2 * w), w / 2])
    alpha, beta = np.linalg.solve(A, [zeta, zeta])
    return float(alpha), float(beta)
