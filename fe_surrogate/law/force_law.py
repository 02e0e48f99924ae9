"""The lattice's reduced force law: evaluator and file format (numpy only).

This is the one contract between the FE layer and the robot layers: `crawler`
and `envs` import this module, so it depends on numpy alone (no scipy, nothing
else from `fe_surrogate`).

Quantities (all dimensionless)
------------------------------
* ``eps = u_a / H``: vertical compression of the lattice (positive = shorter).
* ``gamma = u_s / H``: shear, horizontal displacement of the top edge relative
  to the bottom edge (positive = top edge moves towards +x).
* ``delta_bar = delta / (2 r)``: opening of the central hole, change of the
  distance between its top and bottom points (positive = hole opens
  vertically), over the hole diameter.
* ``w(eps, gamma, delta_bar)``: strain energy per unit depth of the `bonded`
  lattice with those three quantities controlled and every other degree of
  freedom relaxed, divided by ``mu L^2``.

The reactions follow as gradients, per unit depth (N/mm when mu is in MPa and
lengths in mm): ``F_a = mu L^2 / H * dw/deps`` (compressive force), ``F_s =
mu L^2 / H * dw/dgamma`` (shear force on the top fixture along +x) and
``F_n = mu L^2 / (2 r) * dw/ddelta_bar`` (force pair opening the hole).

Families
--------
* ``"bspline3"``: tensor-product uniform cubic B-spline (C2, local support,
  4 x 4 x 4 = 64 coefficients per evaluation). The main family.
* ``"poly"``: a global polynomial of total degree N in affinely mapped
  variables (eps, q, delta_bar), q = gamma^2 for laws symmetric in gamma and
  q = gamma otherwise. The comparison family.

Validity domain and the outside extension
-----------------------------------------
A law states its domain (`Domain`): a box ``lo <= x <= hi`` and optionally a
coarse occupancy grid over it. A state is *inside* iff it lies in the closed
box and, when an occupancy grid is present, the occupancy cell containing it
is True (cells split the box uniformly; cell index ``floor((x - lo) / (hi - lo)
* n)`` clipped to ``n - 1``, so the upper faces belong to the last cells).
Inside the box the fitted function is evaluated as is (states in empty
occupancy cells are evaluated but flagged). Outside the box the law is never
extrapolated freely; with ``p`` the nearest point of the box and ``d = x - p``
it returns the C1 extension

    w_ext(x) = sum_{S subset of axes} (prod_{i in S} phi_i(d_i)) d^S w(p)
               + sum_i k_i psi_i(d_i),
    phi_i(d) = l_i tanh(d / l_i),   psi_i(d) = d^2 / 2 - l_i^2 ln cosh(d / l_i),
    l_i = SATURATION_FRACTION * (hi_i - lo_i),

where ``d^S`` is the mixed derivative taking each axis in ``S`` once (near the
box: the first-order Taylor expansion in each crossed axis, applied axis after
axis; ``phi`` saturates it so it stays bounded far away) and ``k =
outside_stiffness`` (one per axis, stored with the law; the fitter sets ``k_i``
to the largest ``|d^2 w / dx_i^2|`` found over the box). The spring ``psi``
takes over what ``phi`` gives up: ``psi' = d - phi`` and ``psi'' = tanh^2(d /
l) = 1 - phi'``, so along a crossed axis the spring's stiffness rises smoothly
from 0 at the face to ``k_i`` beyond about ``l_i``, where the law's own face
force has faded. It never jumps to ``k_i`` at the face: ``k_i`` is the stiffest
curvature anywhere in the box (empty occupancy cells included) and can exceed
the law's stiffness near a face many times over (the robot law: ~50x in
delta_bar), and a jump by that factor is an impact that an explicit physics
step resolving the law does not resolve (its state rattles and runs away).
Value and gradient are continuous everywhere, also across the edge and corner
regions; the gradient is the exact gradient of ``w_ext`` (energy-consistent)
and equals a bounded term plus the restoring spring ``k_i (d_i - phi_i(d_i))``:
forces grow linearly with the distance from the box (as ``k_i (|d_i| - l_i)``
far away), and the energy quadratically. Every outside evaluation is flagged,
and the first one warns (`OutOfDomainWarning`, once per law object).

File format
-----------
One JSON document: ``{"format": "crawler-force-law", "version": 1, "family",
"symmetric_in_gamma", "axes", "domain", "outside_stiffness", "basis",
"coefficients", "metadata"}``; see `ForceLaw.to_json`. Floats are written in
shortest round-trip form, so save/load is exact.
"""

from __future__ import annotations

import copy
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

FORMAT_TAG = "crawler-force-law"
FORMAT_VERSION = 1
AXES = ("eps", "gamma", "delta_bar")
ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"  # the one definition of the asset root
NAMED_LAWS = ("baseline", "robot")
BUILD_COMMAND = "python -m fe_surrogate fit --design {name}"
SATURATION_FRACTION = 0.25  # saturation length of the outside extension / box width (module docstring)
_CHUNK = 4096  # points per vectorised block (keeps the gathered coefficients in cache)


class ForceLawFormatError(ValueError):
    """A force-law file is unreadable, foreign, of an unsupported version or inconsistent."""


class OutOfDomainWarning(UserWarning):
    """A force law was evaluated outside its validity domain."""


class LawValue(NamedTuple):
    """Value and gradient of the reduced potential at one or many states.

    Arrays broadcast like the inputs (Python floats and a bool for scalar input).
    """

    w: Any
    dw_deps: Any
    dw_dgamma: Any
    dw_ddelta_bar: Any
    outside: Any


class KernelData(NamedTuple):
    """Raw arrays of a bspline3 law for compiled evaluators (all C-contiguous).

    ``coefficients[i, j, k]`` multiplies ``B_i(eps) B_j(gamma) B_k(delta_bar)``,
    where ``B_i`` is the uniform cubic B-spline supported on knots
    ``origin + (i - 3 .. i + 1) * spacing``; ``occupancy`` is uint8 (all ones
    of shape (1, 1, 1) when the law has no occupancy grid).
    """

    coefficients: np.ndarray  # (N0, N1, N2) float64, N = n_intervals + 3
    origin: np.ndarray  # (3,) float64
    inv_spacing: np.ndarray  # (3,) float64
    n_intervals: np.ndarray  # (3,) int64
    lo: np.ndarray  # (3,) float64, domain box
    hi: np.ndarray  # (3,) float64
    outside_stiffness: np.ndarray  # (3,) float64
    saturation: np.ndarray  # (3,) float64, l_i of the outside extension
    occupancy: np.ndarray  # (n0, n1, n2) uint8


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.array(array, copy=True, order="C")
    array.setflags(write=False)
    return array


def _number(v: Any, kind: type) -> float | int:
    """``kind(v)`` for a real number v (not a string or bool); ints must be integral."""
    if isinstance(v, (str, bytes, bool, np.bool_)):
        raise TypeError(f"{v!r} is not a number")
    if kind is int and float(v) != math.floor(float(v)):
        raise ValueError(f"{v!r} is not an integer")
    return kind(v)


def _triple(value: Any, name: str, kind: type = float) -> tuple:
    try:
        items = tuple(_number(v, kind) for v in value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be a sequence of three numbers, got {value!r}") from exc
    if len(items) != 3:
        raise ValueError(f"{name} must have three entries (eps, gamma, delta_bar), got {len(items)}")
    if kind is float and not all(math.isfinite(v) for v in items):
        raise ValueError(f"{name} must be finite, got {items}")
    return items


# --------------------------------------------------------------------------- domain


@dataclass(frozen=True, eq=False)
class Domain:
    """Validity domain: box ``lo <= x <= hi`` plus an optional occupancy grid.

    ``occupancy`` is a boolean array of shape (n_eps, n_gamma, n_delta_bar)
    splitting the box into equal cells; True marks cells where the FE samples
    were stable and dense. See the module docstring for "inside".
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    occupancy: np.ndarray | None = None

    def __post_init__(self):
        lo, hi = _triple(self.lo, "domain lo"), _triple(self.hi, "domain hi")
        if not all(a < b for a, b in zip(lo, hi)):
            raise ValueError(f"domain box needs lo < hi on every axis, got lo={lo}, hi={hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        if self.occupancy is not None:
            occ = np.asarray(self.occupancy)
            if occ.ndim != 3 or min(occ.shape) < 1 or occ.dtype != bool:
                raise ValueError(
                    f"occupancy must be a 3-D boolean array, got dtype {occ.dtype}, shape {occ.shape}"
                )
            object.__setattr__(self, "occupancy", _readonly(occ))

    @property
    def lo_array(self) -> np.ndarray:
        return np.array(self.lo)

    @property
    def hi_array(self) -> np.ndarray:
        return np.array(self.hi)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Nearest point of the box for each row of ``points`` (n, 3)."""
        return np.clip(points, self.lo, self.hi)

    def cell_index(self, points: np.ndarray) -> np.ndarray:
        """Occupancy cell (n, 3) of each in-box row of ``points``."""
        shape = np.array(self.occupancy.shape)
        rel = (points - self.lo_array) / (self.hi_array - self.lo_array)
        return np.clip(np.floor(rel * shape).astype(np.int64), 0, shape - 1)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """Boolean (n,): row of ``points`` (n, 3) is inside the domain."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        inside = np.all((points >= self.lo_array) & (points <= self.hi_array), axis=1)
        if self.occupancy is not None and inside.any():
            idx = self.cell_index(points[inside])
            inside[inside] = self.occupancy[idx[:, 0], idx[:, 1], idx[:, 2]]
        return inside

    def to_json(self) -> dict:
        occ = None
        if self.occupancy is not None:
            occ = {"shape": list(self.occupancy.shape), "cells": self.occupancy.astype(int).ravel().tolist()}
        return {"lo": list(self.lo), "hi": list(self.hi), "occupancy": occ}

    @classmethod
    def from_json(cls, data: dict) -> Domain:
        occ = data["occupancy"]
        if occ is not None:
            shape = tuple(int(n) for n in occ["shape"])
            cells = np.asarray(occ["cells"])
            if cells.size != math.prod(shape) or not np.isin(cells, (0, 1)).all():
                raise ValueError(f"occupancy needs {math.prod(shape)} cells of 0/1, got {cells.size}")
            occ = cells.reshape(shape).astype(bool)
        return cls(data["lo"], data["hi"], occ)


# --------------------------------------------------------------------------- bases


def cubic_bspline_table(t: np.ndarray, inv_h: float, max_order: int) -> np.ndarray:
    """Uniform cubic B-spline values and derivatives on one span.

    ``t`` (n,) is the position inside the span in [0, 1]; returns (n, max_order
    + 1, 4): derivative order (per unit of x, via ``inv_h`` = 1/spacing) and the
    four basis functions that are nonzero on the span.
    """
    s = 1.0 - t
    t2 = t * t
    table = np.empty(t.shape + (max_order + 1, 4))
    table[:, 0, 0] = s * s * s / 6.0
    table[:, 0, 1] = (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0
    table[:, 0, 2] = (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0
    table[:, 0, 3] = t2 * t / 6.0
    if max_order >= 1:
        table[:, 1, 0] = -0.5 * s * s * inv_h
        table[:, 1, 1] = (1.5 * t2 - 2.0 * t) * inv_h
        table[:, 1, 2] = (-1.5 * t2 + t + 0.5) * inv_h
        table[:, 1, 3] = 0.5 * t2 * inv_h
    if max_order >= 2:
        h2 = inv_h * inv_h
        table[:, 2, 0] = s * h2
        table[:, 2, 1] = (3.0 * t - 2.0) * h2
        table[:, 2, 2] = (1.0 - 3.0 * t) * h2
        table[:, 2, 3] = t * h2
    return table


@dataclass(frozen=True)
class BSpline3Basis:
    """Tensor-product uniform cubic B-splines.

    Per axis a: knots ``origin[a] + j * spacing[a]``; the spline is defined on
    ``[origin, origin + n_intervals * spacing]`` with ``n_intervals + 3``
    basis functions (coefficients) per axis.
    """

    origin: tuple[float, float, float]
    spacing: tuple[float, float, float]
    n_intervals: tuple[int, int, int]
    family = "bspline3"

    def __post_init__(self):
        object.__setattr__(self, "origin", _triple(self.origin, "bspline3 origin"))
        object.__setattr__(self, "spacing", _triple(self.spacing, "bspline3 spacing"))
        object.__setattr__(self, "n_intervals", _triple(self.n_intervals, "bspline3 n_intervals", int))
        if min(self.spacing) <= 0 or min(self.n_intervals) < 1:
            raise ValueError(
                f"bspline3 needs positive spacing and n_intervals >= 1, got {self.spacing}, {self.n_intervals}"
            )

    @property
    def coefficient_shape(self) -> tuple[int, int, int]:
        return tuple(n + 3 for n in self.n_intervals)

    @property
    def support(self) -> tuple[np.ndarray, np.ndarray]:
        """Box (lo, hi) on which the spline is defined."""
        origin = np.array(self.origin)
        return origin, origin + np.array(self.spacing) * np.array(self.n_intervals)

    def knots(self, axis: int) -> np.ndarray:
        """Knot positions (breakpoints) of ``axis`` inside the support."""
        return self.origin[axis] + self.spacing[axis] * np.arange(self.n_intervals[axis] + 1)

    def axis_tables(self, points: np.ndarray, max_order: int) -> tuple[np.ndarray, list[np.ndarray]]:
        """Span start index (n, 3) and per-axis tables [(n, max_order + 1, 4)] * 3."""
        starts = np.empty(points.shape, dtype=np.int64)
        tables = []
        for a in range(3):
            u = (points[:, a] - self.origin[a]) / self.spacing[a]
            i = np.clip(np.floor(u), 0, self.n_intervals[a] - 1)
            starts[:, a] = i
            tables.append(cubic_bspline_table(u - i, 1.0 / self.spacing[a], max_order))
        return starts, tables

    def _flat_indices(self, starts: np.ndarray) -> np.ndarray:
        n0, n1, n2 = self.coefficient_shape
        offsets = (np.arange(4)[:, None, None] * (n1 * n2) + np.arange(4)[None, :, None] * n2 + np.arange(4)).ravel()
        base = (starts[:, 0] * n1 + starts[:, 1]) * n2 + starts[:, 2]
        return base[:, None] + offsets  # (n, 64)

    def jet(self, coefficients: np.ndarray, points: np.ndarray, max_order: int) -> np.ndarray:
        """Derivatives ``J[n, a, b, c] = d^(a,b,c) w`` for orders 0..max_order per axis."""
        starts, (t0, t1, t2) = self.axis_tables(points, max_order)
        local = coefficients.reshape(-1)[self._flat_indices(starts)].reshape(-1, 4, 4, 4)
        tmp = np.matmul(local, t2.transpose(0, 2, 1)[:, None])  # (n, 4, 4, m): axis 2 contracted
        tmp = np.matmul(t1[:, None], tmp)  # (n, 4, m, m): axis 1 contracted
        return np.einsum("nai,nibc->nabc", t0, tmp)

    def scalar_jet(self, coefficients: np.ndarray, x: tuple[float, float, float]) -> np.ndarray:
        """`jet` with max_order 1 at one in-support point, (2, 2, 2): the fast scalar path."""
        rows, start = [], []
        for a in range(3):
            u = (x[a] - self.origin[a]) / self.spacing[a]
            i = min(max(math.floor(u), 0), self.n_intervals[a] - 1)
            t = u - i
            s, t2, inv_h = 1.0 - t, t * t, 1.0 / self.spacing[a]
            rows.append([[s * s * s / 6.0, (3.0 * t2 * t - 6.0 * t2 + 4.0) / 6.0,
                          (-3.0 * t2 * t + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t2 * t / 6.0],
                         [-0.5 * s * s * inv_h, (1.5 * t2 - 2.0 * t) * inv_h, (-1.5 * t2 + t + 0.5) * inv_h,
                          0.5 * t2 * inv_h]])
            start.append(i)
        t0, t1, t2 = np.array(rows)
        i, j, k = start
        local = coefficients[i:i + 4, j:j + 4, k:k + 4] @ t2.T  # (4, 4, 2)
        return (t0 @ (t1 @ local).reshape(4, 4)).reshape(2, 2, 2)

    def design(self, points: np.ndarray, orders: list[tuple[int, int, int]]) -> tuple[np.ndarray, np.ndarray]:
        """Linear map from coefficients to derivatives: columns (n, 64), values (len(orders), n, 64)."""
        max_order = max(max(o) for o in orders)
        starts, (t0, t1, t2) = self.axis_tables(points, max_order)
        vals = np.stack(
            [(t0[:, a, :, None, None] * t1[:, b, None, :, None] * t2[:, c, None, None, :]).reshape(-1, 64)
             for a, b, c in orders]
        )
        return self._flat_indices(starts), vals

    def is_symmetric_in_gamma(self, coefficients: np.ndarray) -> bool:
        """w(eps, -gamma, delta_bar) == w(eps, gamma, delta_bar) exactly.

        True iff the gamma knot grid is symmetric about 0 (to 1e-12 relative)
        and the coefficients are exactly mirror-symmetric in their gamma index.
        """
        half = 0.5 * self.n_intervals[1] * self.spacing[1]
        return abs(self.origin[1] + half) <= 1e-12 * half and np.array_equal(coefficients[:, ::-1, :], coefficients)

    def to_json(self) -> dict:
        return {"origin": list(self.origin), "spacing": list(self.spacing), "n_intervals": list(self.n_intervals)}

    @classmethod
    def from_json(cls, data: dict) -> BSpline3Basis:
        return cls(data["origin"], data["spacing"], data["n_intervals"])


@dataclass(frozen=True, eq=False)
class PolyBasis:
    """Monomials ``z0^a z1^b z2^c`` of mapped variables, one row of ``exponents`` each.

    ``z_i = (v_i - shift_i) / scale_i`` with ``v = (eps, gamma^2, delta_bar)``
    when ``gamma_squared`` else ``v = (eps, gamma, delta_bar)``.
    """

    exponents: np.ndarray  # (T, 3) int
    shift: tuple[float, float, float]
    scale: tuple[float, float, float]
    gamma_squared: bool
    family = "poly"

    def __post_init__(self):
        exps = np.asarray(self.exponents)
        if exps.ndim != 2 or exps.shape[1] != 3 or exps.shape[0] < 1 or not np.issubdtype(exps.dtype, np.integer):
            raise ValueError(f"poly exponents must be an integer (T, 3) array, got {exps.dtype} {exps.shape}")
        if exps.min() < 0:
            raise ValueError("poly exponents must be non-negative")
        object.__setattr__(self, "exponents", _readonly(exps.astype(np.int64)))
        object.__setattr__(self, "shift", _triple(self.shift, "poly shift"))
        object.__setattr__(self, "scale", _triple(self.scale, "poly scale"))
        object.__setattr__(self, "gamma_squared", bool(self.gamma_squared))
        if min(self.scale) <= 0:
            raise ValueError(f"poly scale must be positive, got {self.scale}")

    @classmethod
    def total_degree(cls, degree: int, lo, hi, gamma_squared: bool) -> PolyBasis:
        """All monomials of total degree <= ``degree``, variables mapped from the box to [-1, 1]."""
        if degree < 1:
            raise ValueError(f"poly degree must be >= 1, got {degree}")
        lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
        if gamma_squared:
            g2 = [0.0 if lo[1] <= 0.0 <= hi[1] else min(lo[1] ** 2, hi[1] ** 2), max(lo[1] ** 2, hi[1] ** 2)]
            lo[1], hi[1] = g2
        exps = [(a, b, c) for a in range(degree + 1) for b in range(degree + 1 - a) for c in range(degree + 1 - a - b)]
        return cls(np.array(exps), tuple(0.5 * (lo + hi)), tuple(0.5 * (hi - lo)), gamma_squared)

    @property
    def coefficient_shape(self) -> tuple[int]:
        return (len(self.exponents),)

    def axis_tables(self, points: np.ndarray, max_order: int) -> list[np.ndarray]:
        """Per axis (n, max_order + 1, max exponent + 1): d^o/dx^o of z^k."""
        tables = []
        for a in range(3):
            x = points[:, a]
            squared = a == 1 and self.gamma_squared
            z = ((x * x if squared else x) - self.shift[a]) / self.scale[a]
            dz = 2.0 * x / self.scale[a] if squared else np.full_like(x, 1.0 / self.scale[a])
            ddz = 2.0 / self.scale[a] if squared else 0.0
            k = np.arange(int(self.exponents[:, a].max()) + 1)
            zk = z[:, None] ** k  # z^k
            zk1 = np.where(k >= 1, z[:, None] ** np.maximum(k - 1, 0), 0.0) * k  # k z^(k-1)
            table = np.empty(x.shape + (max_order + 1, k.size))
            table[:, 0] = zk
            if max_order >= 1:
                table[:, 1] = zk1 * dz[:, None]
            if max_order >= 2:
                zk2 = np.where(k >= 2, z[:, None] ** np.maximum(k - 2, 0), 0.0) * k * (k - 1)
                table[:, 2] = zk2 * (dz * dz)[:, None] + zk1 * ddz
            tables.append(table)
        return tables

    def design(self, points: np.ndarray, orders: list[tuple[int, int, int]]) -> tuple[np.ndarray, np.ndarray]:
        """Linear map from coefficients to derivatives: columns (n, T), values (len(orders), n, T)."""
        t0, t1, t2 = self.axis_tables(points, max(max(o) for o in orders))
        e = self.exponents
        vals = np.stack([t0[:, a, e[:, 0]] * t1[:, b, e[:, 1]] * t2[:, c, e[:, 2]] for a, b, c in orders])
        cols = np.broadcast_to(np.arange(len(e)), (len(points), len(e)))
        return cols, vals

    def jet(self, coefficients: np.ndarray, points: np.ndarray, max_order: int) -> np.ndarray:
        """Derivatives ``J[n, a, b, c] = d^(a,b,c) w`` for orders 0..max_order per axis."""
        t0, t1, t2 = self.axis_tables(points, max_order)
        e = self.exponents
        n, m = len(points), max_order + 1
        pair = (t0[:, :, None, e[:, 0]] * coefficients) * t1[:, None, :, e[:, 1]]  # (n, m, m, T)
        return np.matmul(pair.reshape(n, m * m, -1), t2[:, :, e[:, 2]].transpose(0, 2, 1)).reshape(n, m, m, m)

    def is_symmetric_in_gamma(self, coefficients: np.ndarray) -> bool:
        """Even in gamma by construction iff the gamma variable is gamma^2."""
        return self.gamma_squared

    def to_json(self) -> dict:
        return {"exponents": self.exponents.tolist(), "shift": list(self.shift), "scale": list(self.scale),
                "gamma_variable": "gamma^2" if self.gamma_squared else "gamma"}

    @classmethod
    def from_json(cls, data: dict) -> PolyBasis:
        variable = data["gamma_variable"]
        if variable not in ("gamma", "gamma^2"):
            raise ValueError(f"poly gamma_variable must be 'gamma' or 'gamma^2', got {variable!r}")
        return cls(np.array(data["exponents"], dtype=np.int64).reshape(-1, 3), data["shift"], data["scale"],
                   variable == "gamma^2")


_BASES = {"bspline3": BSpline3Basis, "poly": PolyBasis}


# --------------------------------------------------------------------------- the law


def _contract(sub: np.ndarray, weights: list[np.ndarray]) -> np.ndarray:
    """Contract the trailing axes of ``sub`` (n, 2, ..., 2) with weights [(n, 2)] in order."""
    for weight in reversed(weights):
        sub = np.einsum("n...k,nk->n...", sub, weight)
    return sub


def _as_points(eps, gamma, delta_bar) -> tuple[np.ndarray, tuple]:
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, delta_bar)))
    points = np.stack([a.ravel() for a in arrays], axis=1)
    if not np.isfinite(points).all():
        bad = [name for name, a in zip(AXES, arrays) if not np.isfinite(a).all()]
        raise ValueError(f"force law evaluated at non-finite {', '.join(bad)}")
    return points, arrays[0].shape


def _spring_profile(x: np.ndarray) -> np.ndarray:
    """x^2 / 2 - ln cosh(x) = psi(d) / l^2 at x = d / l: accurate near 0 (cosh x - 1 = 2 sinh^2(x / 2)),
    and +inf, never inf - inf, where x^2 overflows."""
    a = np.abs(x)
    near = 0.5 * a * a - np.log1p(2.0 * np.sinh(0.5 * np.minimum(a, 1.0)) ** 2)
    far = a * (0.5 * a - 1.0) + (math.log(2.0) - np.log1p(np.exp(-2.0 * a)))
    return np.where(a < 1.0, near, far)


def _require_finite(points: np.ndarray, finite: np.ndarray) -> None:
    """Raise ValueError where a finite state gave a non-finite result: so far outside the
    box (|d| ~ 1e150 box widths) that the extension's quadratic well overflows float64."""
    if not finite.all():
        bad = points[~finite][0].tolist()
        raise ValueError(f"force law evaluated so far outside its domain that its extension overflows, at {bad}")


@dataclass(frozen=True, eq=False)
class ForceLaw:
    """A fitted reduced potential w(eps, gamma, delta_bar) with its validity domain.

    Immutable: arrays are read-only copies. ``coefficients`` has the basis'
    ``coefficient_shape``; ``outside_stiffness`` is k of the outside extension
    (module docstring). ``metadata`` is JSON data (material, geometry, design,
    FE mesh, fit errors, command, creation date, ...).
    """

    basis: BSpline3Basis | PolyBasis
    coefficients: np.ndarray
    domain: Domain
    symmetric_in_gamma: bool
    outside_stiffness: tuple[float, float, float]
    metadata: dict = field(default_factory=dict)
    _warned: list = field(default_factory=lambda: [False], init=False, repr=False)

    def __post_init__(self):
        coef = np.asarray(self.coefficients, dtype=float)
        if coef.shape != self.basis.coefficient_shape:
            raise ValueError(
                f"{self.family} coefficients need shape {self.basis.coefficient_shape}, got {coef.shape}"
            )
        if not np.isfinite(coef).all():
            raise ValueError("force-law coefficients must be finite")
        object.__setattr__(self, "coefficients", _readonly(coef))
        stiffness = _triple(self.outside_stiffness, "outside_stiffness")
        if min(stiffness) <= 0:
            raise ValueError(f"outside_stiffness must be positive, got {stiffness}")
        object.__setattr__(self, "outside_stiffness", stiffness)
        object.__setattr__(self, "symmetric_in_gamma", bool(self.symmetric_in_gamma))
        try:
            meta = json.loads(json.dumps(self.metadata, allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"force-law metadata must be finite JSON data: {exc}") from exc
        object.__setattr__(self, "metadata", meta)
        if isinstance(self.basis, BSpline3Basis):
            lo, hi = self.basis.support
            slack = 1e-12 * (hi - lo)
            if np.any(self.domain.lo_array < lo - slack) or np.any(self.domain.hi_array > hi + slack):
                raise ValueError(f"domain box {self.domain.lo}..{self.domain.hi} exceeds the spline support")
        if self.symmetric_in_gamma:
            g_lo, g_hi = self.domain.lo[1], self.domain.hi[1]
            if abs(g_lo + g_hi) > 1e-12 * (g_hi - g_lo):
                raise ValueError(f"a law symmetric in gamma needs a symmetric gamma box, got [{g_lo}, {g_hi}]")
            if not self.basis.is_symmetric_in_gamma(self.coefficients):
                raise ValueError(
                    "a law marked symmetric in gamma needs a symmetric gamma grid and mirror-symmetric "
                    "coefficients (bspline3) or the gamma^2 variable (poly)"
                )

    @property
    def family(self) -> str:
        return self.basis.family

    # ----------------------------------------------------------- evaluation

    def evaluate(self, eps, gamma, delta_bar) -> LawValue:
        """w and its gradient at states broadcast from the three inputs.

        Raises ValueError for NaN/inf input and for states so far outside the box
        (~1e150 box widths) that the extension overflows float64. Outside the box the C1 extension
        of the module docstring is returned; ``outside`` flags every state not
        inside the domain, and the first such call warns once per law.
        """
        if isinstance(self.basis, BSpline3Basis) and all(isinstance(v, (float, int)) for v in (eps, gamma, delta_bar)):
            scalar = self._evaluate_scalar(float(eps), float(gamma), float(delta_bar))
            if scalar is not None:
                return scalar
        points, shape = _as_points(eps, gamma, delta_bar)
        with np.errstate(over="ignore"):
            w, grad = self._value_and_gradient(points)
        _require_finite(points, np.isfinite(w) & np.isfinite(grad).all(axis=1))
        outside = ~self.domain.contains(points)
        self._warn_if_outside(outside)
        if shape == ():
            return LawValue(float(w[0]), float(grad[0, 0]), float(grad[0, 1]), float(grad[0, 2]), bool(outside[0]))
        return LawValue(w.reshape(shape), *(grad[:, a].reshape(shape) for a in range(3)), outside.reshape(shape))

    def _evaluate_scalar(self, *x: float) -> LawValue | None:
        """Fast path for one state of a bspline3 law inside the box (None otherwise)."""
        lo, hi = self.domain.lo, self.domain.hi
        if not all(lo[a] <= x[a] <= hi[a] for a in range(3)):  # also False for NaN
            return None
        outside = False
        occ = self.domain.occupancy
        if occ is not None:
            cell = [min(int((x[a] - lo[a]) / (hi[a] - lo[a]) * occ.shape[a]), occ.shape[a] - 1) for a in range(3)]
            outside = not occ[cell[0], cell[1], cell[2]]
            if outside:
                self._warn_if_outside(np.array([True]), stacklevel=4)
        jet = self.basis.scalar_jet(self.coefficients, x).tolist()
        return LawValue(jet[0][0][0], jet[1][0][0], jet[0][1][0], jet[0][0][1], outside)

    def hessian(self, eps, gamma, delta_bar) -> np.ndarray:
        """Second derivatives, shape broadcast(inputs) + (3, 3), axes (eps, gamma, delta_bar).

        Exact from the fitted function inside the box; outside, the exact
        Hessian of the extension (a crossed axis' diagonal: the saturated
        first-order term's curvature plus the spring's k_i tanh^2(d_i / l_i)).
        """
        points, shape = _as_points(eps, gamma, delta_bar)
        p = self.domain.project(points)
        with np.errstate(over="ignore"):
            d = points - p
            phi, dphi, ddphi = self._saturation(d)
            spring = self._spring(d, phi)[2]
        jet = self._jet(p, 2)
        weights = [np.stack([np.ones(len(p)), phi[:, a]], axis=1) for a in range(3)]
        hess = np.empty((len(points), 3, 3))
        for i in range(3):
            for j in range(i, 3):
                index = [slice(0, 2)] * 3
                index[i] = index[j] = 2 if i == j else 1
                rest = [weights[a] for a in range(3) if a not in (i, j)]
                hess[:, i, j] = _contract(jet[(slice(None), *index)], rest)
                if i != j:
                    hess[:, i, j] *= dphi[:, i] * dphi[:, j]
                    hess[:, j, i] = hess[:, i, j]
            crossed = phi[:, i] != 0.0
            if crossed.any():  # d/dx_i of dphi_i * (first derivative term), plus the spring
                index = [slice(0, 2)] * 3
                index[i] = 1
                others = [weights[a][crossed] for a in range(3) if a != i]
                first = _contract(jet[crossed][(slice(None), *index)], others)
                hess[crossed, i, i] = ddphi[crossed, i] * first + spring[crossed, i]
        _require_finite(points, np.isfinite(hess).all(axis=(1, 2)))
        self._warn_if_outside(~self.domain.contains(points))
        return hess.reshape(shape + (3, 3))

    def _jet(self, points: np.ndarray, max_order: int) -> np.ndarray:
        m = max_order + 1
        jet = np.empty((len(points), m, m, m))
        for start in range(0, len(points), _CHUNK):
            block = slice(start, start + _CHUNK)
            jet[block] = self.basis.jet(self.coefficients, points[block], max_order)
        return jet

    def _value_and_gradient(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        p = self.domain.project(points)
        jet = self._jet(p, 1)
        w = jet[:, 0, 0, 0].copy()
        grad = np.stack([jet[:, 1, 0, 0], jet[:, 0, 1, 0], jet[:, 0, 0, 1]], axis=1)
        out = np.flatnonzero(np.any(points != p, axis=1))
        if out.size:
            d = points[out] - p[out]
            phi, dphi, _ = self._saturation(d)
            energy, force, _ = self._spring(d, phi)
            j = jet[out]
            weights = [np.stack([np.ones(len(d)), phi[:, a]], axis=1) for a in range(3)]
            w[out] = _contract(j, weights) + energy.sum(axis=1)
            grad[out, 0] = _contract(j[:, 1], weights[1:]) * dphi[:, 0] + force[:, 0]
            grad[out, 1] = _contract(j[:, :, 1], [weights[0], weights[2]]) * dphi[:, 1] + force[:, 1]
            grad[out, 2] = _contract(j[:, :, :, 1], weights[:2]) * dphi[:, 2] + force[:, 2]
        return w, grad

    @property
    def _saturation_length(self) -> np.ndarray:
        """l_i of the outside extension, (3,)."""
        return SATURATION_FRACTION * (self.domain.hi_array - self.domain.lo_array)

    def _saturation(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """phi(d), phi'(d), phi''(d) of the outside extension, each (n, 3)."""
        length = self._saturation_length
        tanh = np.tanh(d / length)
        dphi = 1.0 - tanh * tanh
        return length * tanh, dphi, -2.0 * tanh * dphi / length

    def _spring(self, d: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """k psi(d), k psi'(d) = k (d - phi) and k psi''(d) = k (phi / l)^2 of the outside extension,
        each (n, 3); ``phi`` is `_saturation`'s phi(d)."""
        length, k = self._saturation_length, np.array(self.outside_stiffness)
        energy = k * length**2 * _spring_profile(d / length)
        return energy, k * (d - phi), k * (phi / length) ** 2

    def _warn_if_outside(self, outside: np.ndarray, stacklevel: int = 3) -> None:
        if outside.any() and not self._warned[0]:
            self._warned[0] = True
            warnings.warn(
                OutOfDomainWarning(
                    f"force law ({self.metadata.get('design', 'unnamed design')}) evaluated outside its validity "
                    f"domain (box lo={self.domain.lo}, hi={self.domain.hi}) at {int(outside.sum())} of "
                    f"{outside.size} states (flagged in `outside`; outside the box the law returns a bounded "
                    "extension). This warning is shown once per law."
                ),
                stacklevel=stacklevel,
            )

    def kernel_data(self) -> KernelData:
        """Raw contiguous arrays for a compiled evaluator (bspline3 only)."""
        if not isinstance(self.basis, BSpline3Basis):
            raise ValueError(f"kernel_data is defined for the bspline3 family, this law is {self.family!r}")
        b = self.basis
        occ = np.ones((1, 1, 1), np.uint8) if self.domain.occupancy is None else self.domain.occupancy
        return KernelData(
            np.ascontiguousarray(self.coefficients, dtype=np.float64),
            np.array(b.origin, np.float64), 1.0 / np.array(b.spacing, np.float64),
            np.array(b.n_intervals, np.int64), self.domain.lo_array, self.domain.hi_array,
            np.array(self.outside_stiffness, np.float64),
            self._saturation_length, np.ascontiguousarray(occ, dtype=np.uint8),
        )

    # ----------------------------------------------------------- file format

    def to_json(self) -> dict:
        """The JSON document of the file format (version 1)."""
        return {
            "format": FORMAT_TAG,
            "version": FORMAT_VERSION,
            "family": self.family,
            "symmetric_in_gamma": self.symmetric_in_gamma,
            "axes": list(AXES),
            "domain": self.domain.to_json(),
            "outside_stiffness": list(self.outside_stiffness),
            "basis": self.basis.to_json(),
            "coefficients": {"shape": list(self.coefficients.shape), "values": self.coefficients.ravel().tolist()},
            "metadata": copy.deepcopy(self.metadata),
        }

    def save(self, path: str | Path) -> Path:
        """Write the law as one JSON document; returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), allow_nan=False, indent=1) + "\n")
        return path

    @classmethod
    def from_json(cls, data: Any, source: str = "<json>") -> ForceLaw:
        """Validate and build a law from its JSON document (errors name ``source``)."""
        if not isinstance(data, dict) or data.get("format") != FORMAT_TAG:
            tag = data.get("format") if isinstance(data, dict) else type(data).__name__
            raise ForceLawFormatError(f"{source}: not a crawler force-law file (format tag {tag!r}, expected {FORMAT_TAG!r})")
        version = data.get("version")
        if type(version) is not int or version != FORMAT_VERSION:  # not True, 1.0 or "1"
            raise ForceLawFormatError(
                f"{source}: unsupported force-law version {data.get('version')!r}; this reader supports "
                f"version {FORMAT_VERSION}"
            )
        required = ("family", "symmetric_in_gamma", "axes", "domain", "outside_stiffness", "basis",
                    "coefficients", "metadata")
        missing = [key for key in required if key not in data]
        if missing:
            raise ForceLawFormatError(f"{source}: missing keys {missing}")
        try:
            if data["family"] not in _BASES:
                raise ValueError(f"unknown family {data['family']!r}, expected one of {sorted(_BASES)}")
            if list(data["axes"]) != list(AXES):
                raise ValueError(f"axes must be {list(AXES)}, got {data['axes']}")
            if not isinstance(data["symmetric_in_gamma"], bool) or not isinstance(data["metadata"], dict):
                raise ValueError("symmetric_in_gamma must be a bool and metadata an object")
            basis = _BASES[data["family"]].from_json(data["basis"])
            shape = tuple(int(n) for n in data["coefficients"]["shape"])
            values = np.array(data["coefficients"]["values"], dtype=float)
            if shape != basis.coefficient_shape or values.size != math.prod(shape):
                raise ValueError(
                    f"coefficient count {values.size} (shape {shape}) does not match the "
                    f"{data['family']} grid, which needs shape {basis.coefficient_shape}"
                )
            return cls(basis, values.reshape(shape), Domain.from_json(data["domain"]), data["symmetric_in_gamma"],
                       data["outside_stiffness"], data["metadata"])
        except (KeyError, TypeError, ValueError) as exc:
            detail = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
            raise ForceLawFormatError(f"{source}: invalid force-law file: {detail}") from exc

    @classmethod
    def load(cls, name_or_path: str | Path) -> ForceLaw:
        """Load ``"baseline"`` / ``"robot"`` (from ``assets/force_law_<name>.json``) or any path."""
        if str(name_or_path) in NAMED_LAWS:
            path = ASSETS_DIR / f"force_law_{name_or_path}.json"
            if not path.is_file():
                raise FileNotFoundError(
                    f"force law {name_or_path!r} not found at {path}; build it with "
                    f"`{BUILD_COMMAND.format(name=name_or_path)}`"
                )
        else:
            path = Path(name_or_path)
            if not path.is_file():
                raise FileNotFoundError(f"force-law file {path} does not exist (named laws: {NAMED_LAWS})")
        try:
            data = json.loads(path.read_text())
        except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:  # RecursionError: absurd nesting
            raise ForceLawFormatError(f"{path}: corrupt or truncated force-law file ({exc})") from exc
        return cls.from_json(data, source=str(path))
