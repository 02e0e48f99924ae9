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

It keeps its symmetric well at every compression, so compressing never switches
it. `PitchforkTestLaw`, the global gait's TEST law, has a supercritical pitchfork
in gamma at eps = eps_c instead, optionally biased towards gamma > 0:

    w = 1/2 k_a eps^2 + k_4/4 gamma^4 - k_2/2 (eps - eps_c) gamma^2 - b gamma
        + 1/2 k_d (dbar + c_a eps)^2
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from crawler.robot.law import LatticeLaw
from fe_surrogate.law.kernel import JET_SIZE, cached_closure, pin_module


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


def _energy_hessian(eps, gamma, dbar, k_a, k_g, g_1, k_d, m, c_a):
    """The exact Hessian of `_energy`, (w_ee, w_eg, w_ed, w_gg, w_gd, w_dd) (constants as scalars): the
    shear well k_g gamma^2 s^2 (s = gamma - g_1 eps) plus 1/2 k_d e^2 with e linear, grad e = (c_a, -m, 1)."""
    g = g_1 * eps
    w_ee = k_a + 2.0 * g_1 * g_1 * k_g * gamma * gamma + k_d * c_a * c_a
    w_eg = -2.0 * g_1 * k_g * gamma * (3.0 * gamma - 2.0 * g) - k_d * c_a * m
    w_gg = 2.0 * k_g * (6.0 * gamma * gamma - 6.0 * gamma * g + g * g) + k_d * m * m
    return w_ee, w_eg, k_d * c_a, w_gg, -k_d * m, k_d


_energy_hessian_jit = numba.njit(cache=True)(_energy_hessian)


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
        _validate(self, positive=("k_a", "k_g", "g_1", "k_d", "m", "c_a"))

    @property
    def _coefficients(self) -> tuple[float, ...]:
        return (self.k_a, self.k_g, self.g_1, self.k_d, self.m, self.c_a)

    def evaluate(self, eps, gamma, dbar):
        """(w, dw/deps, dw/dgamma, dw/ddbar, outside) as numpy arrays, broadcasting."""
        return _evaluate(_energy, self, eps, gamma, dbar)

    def hessian(self, eps, gamma, dbar):
        """The exact second derivatives of w, shape broadcast(inputs) + (3, 3), axes (eps, gamma, dbar)."""
        return _hessian(_energy_hessian, self, eps, gamma, dbar)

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
        return LatticeLaw(name="analytic test law", evaluate=self.evaluate, kernel=_kernel(_energy_jit, _energy_hessian_jit, self),
                          hessian=self.hessian)


def _pitchfork_energy(eps, gamma, dbar, k_a, k_2, k_4, eps_c, k_d, c_a, bias):
    """w and its gradient of PitchforkTestLaw; plain arithmetic (scalars, numpy arrays, numba)."""
    e = dbar + c_a * eps
    w = 0.5 * k_a * eps * eps + 0.25 * k_4 * gamma**4 - 0.5 * k_2 * (eps - eps_c) * gamma * gamma - bias * gamma + 0.5 * k_d * e * e
    w_eps = k_a * eps - 0.5 * k_2 * gamma * gamma + c_a * k_d * e
    w_gamma = k_4 * gamma**3 - k_2 * (eps - eps_c) * gamma - bias
    return w, w_eps, w_gamma, k_d * e


_pitchfork_energy_jit = numba.njit(cache=True)(_pitchfork_energy)


def _pitchfork_hessian(eps, gamma, dbar, k_a, k_2, k_4, eps_c, k_d, c_a, bias):
    """The exact Hessian of `_pitchfork_energy`, (w_ee, w_eg, w_ed, w_gg, w_gd, w_dd) (constants as scalars)."""
    return (k_a + k_d * c_a * c_a, -k_2 * gamma, k_d * c_a, 3.0 * k_4 * gamma * gamma - k_2 * (eps - eps_c), 0.0, k_d)


_pitchfork_hessian_jit = numba.njit(cache=True)(_pitchfork_hessian)


@dataclass(frozen=True)
class PitchforkTestLaw:
    """Coefficients (dimensionless) of the pitchfork TEST law of the global gait (module docstring).

    Below eps_c the only rest shear is gamma ~ b / (k_2 (eps_c - eps)); above it the lattice
    buckles to gamma ~ +-sqrt(k_2 (eps - eps_c) / k_4), towards sign(b) (b = `bias`, 0 for a
    law even in gamma). Defaults: gamma = 0.15 at eps = 0.08. Not fitted to FE.
    """

    k_a: float = 0.05
    k_2: float = 1.0
    k_4: float = 1.78
    eps_c: float = 0.04
    k_d: float = 0.1
    c_a: float = 0.5
    bias: float = 1e-4
    eps_range: tuple[float, float] = (0.0, 0.15)
    gamma_range: tuple[float, float] = (-0.4, 0.4)
    dbar_range: tuple[float, float] = (-0.5, 0.5)

    def __post_init__(self) -> None:
        _validate(self, positive=("k_a", "k_2", "k_4", "eps_c", "k_d", "c_a"), finite=("bias",))

    @property
    def _coefficients(self) -> tuple[float, ...]:
        return (self.k_a, self.k_2, self.k_4, self.eps_c, self.k_d, self.c_a, self.bias)

    def evaluate(self, eps, gamma, dbar):
        """(w, dw/deps, dw/dgamma, dw/ddbar, outside) as numpy arrays, broadcasting."""
        return _evaluate(_pitchfork_energy, self, eps, gamma, dbar)

    def hessian(self, eps, gamma, dbar):
        """The exact second derivatives of w, shape broadcast(inputs) + (3, 3), axes (eps, gamma, dbar)."""
        return _hessian(_pitchfork_hessian, self, eps, gamma, dbar)

    def rest_gamma(self, eps: float, sign: int = 1) -> float:
        """The rest shear of the branch towards sign(sign): the largest (sign > 0) or smallest real
        root of dw/dgamma = 0 (below eps_c, or for a weak bias, the one rest shear of the law)."""
        roots = [r.real for r in np.roots([self.k_4, 0.0, -self.k_2 * (eps - self.eps_c), -self.bias]) if abs(r.imag) < 1e-9]
        return max(roots) if sign > 0 else min(roots)

    def rest_delta_bar(self, eps: float) -> float:
        """delta_bar of the unloaded rest states (any shear)."""
        return -self.c_a * eps

    def lattice_law(self) -> LatticeLaw:
        """This test law in the form the scene uses (numpy evaluate + numba kernel)."""
        name = "pitchfork test law" + (f" (bias {self.bias:.3g})" if self.bias else " (even)")
        return LatticeLaw(name=name, evaluate=self.evaluate, kernel=_kernel(_pitchfork_energy_jit, _pitchfork_hessian_jit, self),
                          hessian=self.hessian)


def _validate(law, positive: tuple[str, ...], finite: tuple[str, ...] = ()) -> None:
    """Raise ValueError for a test law's non-positive (or, in `finite`, non-finite) coefficient or
    a validity range that is not an increasing pair."""
    kind = type(law).__name__
    for name in positive + finite:
        value = getattr(law, name)
        if not math.isfinite(value) or (name in positive and value <= 0.0):
            raise ValueError(f"{kind}.{name} must be {'positive' if name in positive else 'finite'}, got {value}")
    for name in ("eps_range", "gamma_range", "dbar_range"):
        lo, hi = getattr(law, name)
        if not lo < hi:
            raise ValueError(f"{kind}.{name} must be an increasing pair, got {(lo, hi)}")


def _evaluate(energy, law, eps, gamma, dbar):
    """A test law's (w, dw/deps, dw/dgamma, dw/ddbar, outside) from its energy function, broadcasting."""
    eps, gamma, dbar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, dbar)))
    w, w_eps, w_gamma, w_dbar = energy(eps, gamma, dbar, *law._coefficients)
    outside = ~(
        (law.eps_range[0] <= eps)
        & (eps <= law.eps_range[1])
        & (law.gamma_range[0] <= gamma)
        & (gamma <= law.gamma_range[1])
        & (law.dbar_range[0] <= dbar)
        & (dbar <= law.dbar_range[1])
    )
    return w, w_eps, w_gamma, w_dbar, outside


def _hessian(second, law, eps, gamma, dbar):
    """A test law's Hessian, shape broadcast(inputs) + (3, 3), from its `second` derivatives function."""
    eps, gamma, dbar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, dbar)))
    w_ee, w_eg, w_ed, w_gg, w_gd, w_dd = (np.broadcast_to(np.asarray(v, dtype=float), eps.shape)
                                          for v in second(eps, gamma, dbar, *law._coefficients))
    rows = ((w_ee, w_eg, w_ed), (w_eg, w_gg, w_gd), (w_ed, w_gd, w_dd))
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


@lru_cache(maxsize=16)
def _kernel(energy_jit, hessian_jit, law):
    """numba kernel(eps, gamma, dbar, out) -> int with the kernel contract of fe_surrogate.law.kernel
    (the Hessian too when out has JET_SIZE entries), of a test law's jitted energy and Hessian
    functions and its coefficients and validity box."""
    coefficients = law._coefficients
    (e_lo, e_hi), (g_lo, g_hi), (d_lo, d_hi) = law.eps_range, law.gamma_range, law.dbar_range

    def kernel(eps, gamma, dbar, out):
        w, w_eps, w_gamma, w_dbar = energy_jit(eps, gamma, dbar, *coefficients)
        out[0] = w
        out[1] = w_eps
        out[2] = w_gamma
        out[3] = w_dbar
        if out.shape[0] >= JET_SIZE:
            out[4], out[5], out[6], out[7], out[8], out[9] = hessian_jit(eps, gamma, dbar, *coefficients)
        inside = e_lo <= eps <= e_hi and g_lo <= gamma <= g_hi and d_lo <= dbar <= d_hi
        return 0 if inside else 1

    return cached_closure(kernel, "test law kernel", energy_jit.py_func.__name__, coefficients, law.eps_range,
                        law.gamma_range, law.dbar_range)


pin_module(globals())  # stable identities for the on-disk cache of closures over these
