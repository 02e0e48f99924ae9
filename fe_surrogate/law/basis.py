"""Coefficient bases of the reduced force law (numpy only; `force_law` evaluates them).

Families
--------
* ``"bspline3"`` (`BSpline3Basis`): tensor-product uniform cubic B-spline (C2,
  local support, 4 x 4 x 4 = 64 coefficients per evaluation). The main family.
* ``"poly"`` (`PolyBasis`): a global polynomial of total degree N in affinely
  mapped variables (eps, q, delta_bar), q = gamma^2 for laws symmetric in gamma
  and q = gamma otherwise. The comparison family.

Both map coefficients to the derivative jet ``J[n, a, b, c] = d^(a,b,c) w``
(`jet`) and to its linear design matrix (`design`, for the fitter), and read
and write their JSON fields. `readonly` and `triple` are the field checks
shared with `force_law`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


def readonly(array: np.ndarray) -> np.ndarray:
    """A read-only C-contiguous copy of ``array``."""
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


def triple(value: Any, name: str, kind: type = float) -> tuple:
    """Three finite numbers of ``kind`` (eps, gamma, delta_bar order); ValueError naming ``name`` otherwise."""
    try:
        items = tuple(_number(v, kind) for v in value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f"{name} must be a sequence of three numbers, got {value!r}") from exc
    if len(items) != 3:
        raise ValueError(f"{name} must have three entries (eps, gamma, delta_bar), got {len(items)}")
    if kind is float and not all(math.isfinite(v) for v in items):
        raise ValueError(f"{name} must be finite, got {items}")
    return items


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
        object.__setattr__(self, "origin", triple(self.origin, "bspline3 origin"))
        object.__setattr__(self, "spacing", triple(self.spacing, "bspline3 spacing"))
        object.__setattr__(self, "n_intervals", triple(self.n_intervals, "bspline3 n_intervals", int))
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
        object.__setattr__(self, "exponents", readonly(exps.astype(np.int64)))
        object.__setattr__(self, "shift", triple(self.shift, "poly shift"))
        object.__setattr__(self, "scale", triple(self.scale, "poly scale"))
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


BASES = {"bspline3": BSpline3Basis, "poly": PolyBasis}
