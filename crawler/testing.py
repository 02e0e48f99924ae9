"""Analytic TEST force law: a fixture for testing scenes, envs and gaits.

This is NOT the lattice's force law and is never shipped as one: it is a
smooth polynomial potential with the same structure and exactly known
equilibria, so that robot-layer tests can assert against analytic answers
before (and independently of) the fitted FE law.

    w(eps, gamma, dbar) = 1/2 k_a eps^2
                        + k_g gamma^2 (gamma - g(eps))^2
                        + 1/2 k_d (dbar - d(eps, gamma))^2
    g(eps) = g_1 eps                (the sheared well opens with compression)
    d(eps, gamma) = -c_a eps + m gamma   (compression squashes the hole;
                                          shearing opens it)

At fixed eps the unloaded lattice has two stable rest states, symmetric
S = (gamma, dbar) = (0, -c_a eps) and sheared E = (g, -c_a eps + m g),
separated by a barrier k_g g^4/16 (at gamma = g/2). A dimensionless hole
force f = dw/ddbar (pushing the hole open when positive) tilts the double well
by -f m gamma, so with gamma free the lattice snaps S -> E when
f > f_switch = (sqrt(3)/9) k_g g^3 / m and back E -> S when f < -f_switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from crawler.law import LatticeLaw


def _energy(eps, gamma, dbar, k_a, k_g, g_1, k_d, m, c_a):
    """w and its gradient; plain arithmetic, valid for scalars, numpy arrays and numba."""
    g = g_1 * eps
    s = gamma - g
    e = dbar + c_a * eps - m * gamma
    w = 0.5 * k_a * eps * eps + k_g * gamma * gamma * s * s + 0.5 * k_d * e * e
    w_eps = k_a * eps - 2.0 * g_1 * k_g * gamma * gamma * s + c_a * k_d * e
    w_gamma = 2.0 * k_g * gamma * s * (2.0 * gamma - g) - m * k_d * e
    w_dbar = k_d * e
    return w, w_eps, w_gamma, w_dbar


_energy_jit = numba.njit(cache=True)(_energy)


@dataclass(frozen=True)
class AnalyticTestLaw:
    """Coefficients of the analytic test law (all dimensionless) and its validity box.

    Defaults: sheared well at gamma_s = 0.15 for eps = 0.06, barrier
    k_g gamma_s^4/16 = 9.5e-5 (3.6 mJ on the default 2.5x robot, 100 mm deep).
    """

    k_a: float = 0.5
    k_g: float = 3.0
    g_1: float = 2.5
    k_d: float = 0.1
    m: float = 1.0
    c_a: float = 1.0
    eps_range: tuple[float, float] = (0.0, 0.15)
    gamma_range: tuple[float, float] = (-0.1, 0.4)
    dbar_range: tuple[float, float] = (-0.5, 0.6)

    def __post_init__(self) -> None:
        for name in ("k_a", "k_g", "g_1", "k_d", "m", "c_a"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"AnalyticTestLaw.{name} must be positive, got {value}")
        for name in ("eps_range", "gamma_range", "dbar_range"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"AnalyticTestLaw.{name} must be an increasing pair, got {(lo, hi)}")

    @property
    def _coefficients(self) -> tuple[float, ...]:
        return (self.k_a, self.k_g, self.g_1, self.k_d, self.m, self.c_a)

    def evaluate(self, eps, gamma, dbar):
        """(w, dw/deps, dw/dgamma, dw/ddbar, outside) as numpy arrays, broadcasting."""
        eps, gamma, dbar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, dbar)))
        w, w_eps, w_gamma, w_dbar = _energy(eps, gamma, dbar, *self._coefficients)
        outside = ~(
            (self.eps_range[0] <= eps)
            & (eps <= self.eps_range[1])
            & (self.gamma_range[0] <= gamma)
            & (gamma <= self.gamma_range[1])
            & (self.dbar_range[0] <= dbar)
            & (dbar <= self.dbar_range[1])
        )
        return w, w_eps, w_gamma, w_dbar, outside

    def sheared_gamma(self, eps: float) -> float:
        """gamma of the sheared rest state E at compression eps."""
        return self.g_1 * eps

    def rest_delta_bar(self, eps: float, gamma: float) -> float:
        """delta_bar of the unloaded rest state with shear gamma (0 or sheared_gamma)."""
        return -self.c_a * eps + self.m * gamma

    def switch_force_bar(self, eps: float) -> float:
        """Hole force f = dw/ddbar at which the lattice snaps (gamma free), dimensionless."""
        return math.sqrt(3.0) / 9.0 * self.k_g * self.sheared_gamma(eps) ** 3 / self.m

    def barrier(self, eps: float) -> float:
        """Energy barrier between the rest states along the valley, dimensionless."""
        return self.k_g * self.sheared_gamma(eps) ** 4 / 16.0

    def lattice_law(self) -> LatticeLaw:
        """This test law in the form the scene uses (numpy evaluate + numba kernel)."""
        return LatticeLaw(name="analytic test law", evaluate=self.evaluate, kernel=_kernel(self))


@lru_cache(maxsize=16)
def _kernel(law: AnalyticTestLaw):
    """numba kernel(eps, gamma, dbar, out) -> int with the force_law_kernel signature."""
    k_a, k_g, g_1, k_d, m, c_a = law._coefficients
    (e_lo, e_hi), (g_lo, g_hi), (d_lo, d_hi) = law.eps_range, law.gamma_range, law.dbar_range

    @numba.njit
    def kernel(eps, gamma, dbar, out):
        w, w_eps, w_gamma, w_dbar = _energy_jit(eps, gamma, dbar, k_a, k_g, g_1, k_d, m, c_a)
        out[0] = w
        out[1] = w_eps
        out[2] = w_gamma
        out[3] = w_dbar
        inside = e_lo <= eps <= e_hi and g_lo <= gamma <= g_hi and d_lo <= dbar <= d_hi
        return 0 if inside else 1

    return kernel
