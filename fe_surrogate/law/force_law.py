"""The lattice's reduced force law: evaluator and file format (numpy only).

This is the one contract between the FE layer and the robot layers: `crawler`
and `envs` import this module, so it depends on numpy alone (no scipy; of
`fe_surrogate` only its numpy-only bases, `fe_surrogate.law.basis`, whose
public names it re-exports).

Quantities
----------
The non-dimensional groups eps, gamma, delta_bar and w of the `fe_surrogate`
package docstring, which also gives the forces as w's gradients (the robot's
SI scales: the `crawler` package docstring). ``w(eps, gamma, delta_bar)`` is
the strain energy of the `bonded` lattice with those three quantities
controlled (delta by the spread pair, `fe_surrogate.law.sampling`) and every
other degree of freedom relaxed.

Families
--------
``"bspline3"`` (tensor-product cubic B-spline, the main family) and ``"poly"``
(a global polynomial, the comparison family): `fe_surrogate.law.basis`.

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

from fe_surrogate.law.basis import BASES, BSpline3Basis, PolyBasis, cubic_bspline_table, readonly, triple

__all__ = ["AXES", "ASSETS_DIR", "BUILD_COMMAND", "FORMAT_TAG", "FORMAT_VERSION", "NAMED_LAWS", "SATURATION_FRACTION",
           "BSpline3Basis", "Domain", "ForceLaw", "ForceLawFormatError", "KernelData", "LawValue",
           "OutOfDomainWarning", "PolyBasis", "cubic_bspline_table"]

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
        lo, hi = triple(self.lo, "domain lo"), triple(self.hi, "domain hi")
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
            object.__setattr__(self, "occupancy", readonly(occ))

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


#: A fitted law's coefficients stay within this multiple of its samples' energy scale (metadata.fit.energy_scale,
#: the RMS of w over the samples): a spline's coefficients are of the order of the values it fits (the shipped
#: laws: at most 5.8x). Past it a coefficient is corrupt (a law file edited by hand, a bit flip, a unit slip).
MAX_COEFFICIENT_RATIO = 100.0


def _check_plausible(coefficients: np.ndarray, metadata: dict) -> None:
    """ValueError naming the first coefficient that is not finite or is implausibly large for the law's own
    energy scale (`MAX_COEFFICIENT_RATIO`); laws without a fit record are checked for finiteness only."""
    bad = ~np.isfinite(coefficients)
    scale = (metadata.get("fit") or {}).get("energy_scale") if isinstance(metadata.get("fit"), dict) else None
    limit = None
    if isinstance(scale, (int, float)) and math.isfinite(scale) and scale > 0:
        limit = MAX_COEFFICIENT_RATIO * scale
        with np.errstate(invalid="ignore"):
            bad |= np.abs(coefficients) > limit
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        bound = "" if limit is None else f" (|c| must stay below {MAX_COEFFICIENT_RATIO:g} x the fit's energy scale {scale:.4g})"
        raise ValueError(f"coefficient {list(index)} = {float(coefficients[index])!r} is not plausible{bound}; "
                         f"{int(bad.sum())} such coefficient(s) in all")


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
        object.__setattr__(self, "coefficients", readonly(coef))
        stiffness = triple(self.outside_stiffness, "outside_stiffness")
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
            if data["family"] not in BASES:
                raise ValueError(f"unknown family {data['family']!r}, expected one of {sorted(BASES)}")
            if list(data["axes"]) != list(AXES):
                raise ValueError(f"axes must be {list(AXES)}, got {data['axes']}")
            if not isinstance(data["symmetric_in_gamma"], bool) or not isinstance(data["metadata"], dict):
                raise ValueError("symmetric_in_gamma must be a bool and metadata an object")
            basis = BASES[data["family"]].from_json(data["basis"])
            shape = tuple(int(n) for n in data["coefficients"]["shape"])
            values = np.array(data["coefficients"]["values"], dtype=float)
            if shape != basis.coefficient_shape or values.size != math.prod(shape):
                raise ValueError(
                    f"coefficient count {values.size} (shape {shape}) does not match the "
                    f"{data['family']} grid, which needs shape {basis.coefficient_shape}"
                )
            coefficients = values.reshape(shape)
            _check_plausible(coefficients, data["metadata"])
            return cls(basis, coefficients, Domain.from_json(data["domain"]), data["symmetric_in_gamma"],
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
