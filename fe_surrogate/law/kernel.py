"""Compiled (numba) evaluator of a bspline3 `ForceLaw`, for per-physics-step use.

Evaluates exactly what `ForceLaw.evaluate` does (same spline, same outside
extension, same inside test; see `fe_surrogate.law.force_law`) for one state,
without allocating. `force_law` itself never imports this module (it must stay
numpy-only); simulators that want the fast path import it explicitly.
"""

from __future__ import annotations

import math
import statistics
import time

import numpy as np
from numba import njit

from fe_surrogate.law.force_law import ForceLaw


@njit(cache=True, inline="always")
def _span(x, origin, inv_h, n_int, b0, b1):
    """Span start of x and the 4 basis values (b0) and derivatives (b1) on it."""
    u = (x - origin) * inv_h
    i = math.floor(u)
    if i < 0:
        i = 0
    elif i > n_int - 1:
        i = n_int - 1
    t = u - i
    s = 1.0 - t
    t2 = t * t
    b0[0] = s * s * s / 6.0
    b0[1] = (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0
    b0[2] = (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
    b0[3] = t2 * t / 6.0
    b1[0] = -0.5 * s * s * inv_h
    b1[1] = (1.5 * t2 - 2.0 * t) * inv_h
    b1[2] = (-1.5 * t2 + t + 0.5) * inv_h
    b1[3] = 0.5 * t2 * inv_h
    return int(i)


@njit(cache=True, inline="always")
def _spring_profile(x):
    """x^2 / 2 - ln cosh(x) as `fe_surrogate.law.force_law._spring_profile` computes it."""
    a = abs(x)
    if a < 1.0:
        return 0.5 * a * a - math.log1p(2.0 * math.sinh(0.5 * a) ** 2)
    return a * (0.5 * a - 1.0) + (math.log(2.0) - math.log1p(math.exp(-2.0 * a)))


@njit(cache=True)
def evaluate_state(coefficients, origin, inv_spacing, n_intervals, lo, hi, stiffness, saturation, occupancy,
                   eps, gamma, dbar, out):
    """w and gradient of one state into ``out[0:4]``; returns True if outside the domain.

    Arguments after ``occupancy`` are the state; the others are the fields of
    `fe_surrogate.law.force_law.KernelData`. Raises ValueError on non-finite input.
    """
    if not (math.isfinite(eps) and math.isfinite(gamma) and math.isfinite(dbar)):
        raise ValueError("force-law kernel evaluated at a non-finite state")
    x = np.empty(3)
    x[0] = eps
    x[1] = gamma
    x[2] = dbar
    p = np.empty(3)
    d = np.empty(3)
    in_box = True
    for a in range(3):
        p[a] = min(max(x[a], lo[a]), hi[a])
        d[a] = x[a] - p[a]
        if d[a] != 0.0:
            in_box = False
    outside = not in_box
    if in_box:
        cell = np.empty(3, np.int64)
        for a in range(3):
            n_cells = occupancy.shape[a]
            c = int(math.floor((x[a] - lo[a]) / (hi[a] - lo[a]) * n_cells))
            cell[a] = min(max(c, 0), n_cells - 1)
        outside = occupancy[cell[0], cell[1], cell[2]] == 0

    table = np.empty((3, 2, 4))
    start = np.empty(3, np.int64)
    for a in range(3):
        start[a] = _span(p[a], origin[a], inv_spacing[a], n_intervals[a], table[a, 0], table[a, 1])
    # jet[a, b, c] = d^(a, b, c) w at p for orders 0/1, contracted axis 2, then 1, then 0.
    t12 = np.zeros((4, 2, 2))
    for i in range(4):
        for j in range(4):
            c0 = 0.0
            c1 = 0.0
            for k in range(4):
                coef = coefficients[start[0] + i, start[1] + j, start[2] + k]
                c0 += coef * table[2, 0, k]
                c1 += coef * table[2, 1, k]
            for ob in range(2):
                t12[i, ob, 0] += table[1, ob, j] * c0
                t12[i, ob, 1] += table[1, ob, j] * c1
    jet = np.zeros((2, 2, 2))
    for oa in range(2):
        for i in range(4):
            for ob in range(2):
                for oc in range(2):
                    jet[oa, ob, oc] += table[0, oa, i] * t12[i, ob, oc]
    if in_box:
        out[0] = jet[0, 0, 0]
        out[1] = jet[1, 0, 0]
        out[2] = jet[0, 1, 0]
        out[3] = jet[0, 0, 1]
        return outside
    # Outside extension: sum over subsets S of prod_{S} phi(d_i) d^S w(p) + sum_i k_i psi(d_i).
    phi = np.empty(3)
    dphi = np.empty(3)
    energy = 0.0
    spring = np.empty(3)
    for a in range(3):
        x = d[a] / saturation[a]
        th = math.tanh(x)
        phi[a] = saturation[a] * th
        dphi[a] = 1.0 - th * th
        energy += stiffness[a] * (saturation[a] * saturation[a]) * _spring_profile(x)
        spring[a] = stiffness[a] * (d[a] - phi[a])
    w = 0.0
    g0 = 0.0
    g1 = 0.0
    g2 = 0.0
    for oa in range(2):
        for ob in range(2):
            for oc in range(2):
                jv = jet[oa, ob, oc]
                f0 = phi[0] if oa else 1.0
                f1 = phi[1] if ob else 1.0
                f2 = phi[2] if oc else 1.0
                w += jv * f0 * f1 * f2
                if oa:
                    g0 += jv * f1 * f2
                if ob:
                    g1 += jv * f0 * f2
                if oc:
                    g2 += jv * f0 * f1
    out[0] = w + energy
    out[1] = g0 * dphi[0] + spring[0]
    out[2] = g1 * dphi[1] + spring[1]
    out[3] = g2 * dphi[2] + spring[2]
    return outside


def make_kernel(law: ForceLaw):
    """A numba-jitted ``kernel(eps, gamma, dbar, out4) -> outside`` for a bspline3 law.

    ``out4`` (float64, length >= 4) receives w, dw/deps, dw/dgamma,
    dw/ddelta_bar. The law's arrays are frozen into the compiled function, so
    it can be called from other jitted code.
    """
    data = law.kernel_data()
    coefficients, origin, inv_spacing, n_intervals, lo, hi, stiffness, saturation, occupancy = data

    @njit
    def kernel(eps, gamma, dbar, out4):
        return evaluate_state(coefficients, origin, inv_spacing, n_intervals, lo, hi, stiffness, saturation,
                              occupancy, eps, gamma, dbar, out4)

    return kernel


def kernel_eval_us(kernel, points: np.ndarray, calls: int = 20000, repeats: int = 7) -> float:
    """Median over repeats of one call of a compiled law kernel (``kernel(eps, gamma, delta_bar, out)``,
    this module's or a `crawler.robot.law.LatticeLaw`'s: w and its gradient, µs), timed from a
    compiled loop over the states ``points`` (n, 3) in turn."""
    points = np.ascontiguousarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3 or len(points) == 0:
        raise ValueError(f"points must be a non-empty (n, 3) array of states, got shape {points.shape}")

    @njit
    def loop(states, n, out):
        total = 0.0
        for i in range(n):
            s = states[i % states.shape[0]]
            kernel(s[0], s[1], s[2], out)
            total += out[1]
        return total

    out = np.empty(4)
    loop(points, 1, out)  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(points, calls, out)
        times.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(times)
