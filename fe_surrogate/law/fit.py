"""Fit a reduced force law (`fe_surrogate.law.force_law.ForceLaw`) to FE samples.

Samples are states (eps, gamma, delta_bar) with the reduced potential w and its
exact gradient (the three nondimensional reactions) and a stability flag. The
fit is a weighted linear least-squares problem on values AND gradients,

    minimise  1/n sum_k c_k [ (w_fit - w_k)^2 / s_w^2
                              + gradient_weight * |grad w_fit - grad_k|^2 / s_g^2 ]
              + smoothing * R(w_fit) / s_w^2,

with c_k the sample's weight (`ForceSamples.weight`, 1 unless given: the
pipeline weights its samples on the rest curves, `fe_surrogate.law.sampling.rest`),
s_w = RMS of the sample energies and s_g = RMS of all sample gradient
components (the "force scale"), and R the roughness

    R(w) = integral over the unit cube of sum_ij (d^2 w / dxi_i dxi_j)^2 dxi,
    xi_i = (x_i - lo_i) / (hi_i - lo_i)   (box mapped to the unit cube),

discretised for bspline3 by second differences of the coefficients (each
scaled by the knot spacing in xi and summed with the cell volume: the P-spline
approximation of R; unlike the exact integral over the box it also ties the
outermost coefficients, which the data near faces and corners barely see) and
computed for poly by Gauss-Legendre quadrature (max exponent + 2 points per
axis). The smoothing keeps sparsely sampled regions
smooth and the system nonsingular where no data are.

Physics constraints are imposed exactly, not penalised:
* symmetry in gamma by parameterising the coefficients (bspline3: one shared
  coefficient per mirror pair on a symmetric gamma grid; poly: the variable
  gamma^2), so w(eps, -gamma, delta_bar) = w(eps, gamma, delta_bar) exactly;
* ``impose_origin``: w = 0 and grad w = 0 at the undeformed state, by a sparse
  null-space basis Z of the (rank-revealed) constraint rows: coefficients
  c = S Z q with free parameters q.

Only stable samples are used: the reduced potential is single-valued only on
the branch of stable relaxed equilibria; an unstable constrained equilibrium
may belong to another branch of the relaxed degrees of freedom. Unstable
samples neither enter the fit nor mark the validity domain.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import scipy.linalg
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fe_surrogate.law.force_law import AXES, BSpline3Basis, Domain, ForceLaw, OutOfDomainWarning, PolyBasis

SAMPLES_FORMAT_TAG = "crawler-force-samples"
SAMPLES_FORMAT_VERSION = 1
FAMILIES = ("bspline3", "poly")
_VALUE_AND_GRADIENT = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
_STIFFNESS_GRID = 9  # points per axis on which the outside stiffness k is measured


# --------------------------------------------------------------------------- samples


@dataclass(frozen=True, eq=False)
class ForceSamples:
    """FE samples of the reduced potential.

    ``eps, gamma, delta_bar, w`` (n,), ``grad`` (n, 3) = (dw/deps, dw/dgamma,
    dw/ddelta_bar), ``stable`` (n,) bool, all dimensionless (see
    `fe_surrogate.law.force_law`); ``metadata`` JSON data (material, geometry,
    design, mesh, boundary conditions, ...); ``weight`` (n,) > 0, each sample's
    weight in the fit (None: 1 for every sample; `fit`).
    """

    eps: np.ndarray
    gamma: np.ndarray
    delta_bar: np.ndarray
    w: np.ndarray
    grad: np.ndarray
    stable: np.ndarray
    metadata: dict = field(default_factory=dict)
    weight: np.ndarray | None = None

    def __post_init__(self):
        n = np.asarray(self.w).shape
        if len(n) != 1 or n[0] < 1:
            raise ValueError(f"w must be a non-empty 1-D array, got shape {n}")
        for name in ("eps", "gamma", "delta_bar", "w"):
            value = np.array(getattr(self, name), dtype=float)
            if value.shape != n:
                raise ValueError(f"{name} must have shape {n}, got {value.shape}")
            if not np.isfinite(value).all():
                raise ValueError(f"{name} contains non-finite values")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        grad = np.array(self.grad, dtype=float)
        if grad.shape != n + (3,) or not np.isfinite(grad).all():
            raise ValueError(f"grad must be a finite array of shape {n + (3,)}, got {grad.shape}")
        grad.setflags(write=False)
        object.__setattr__(self, "grad", grad)
        stable = np.asarray(self.stable)
        if stable.shape != n or stable.dtype != bool:
            raise ValueError(f"stable must be a boolean array of shape {n}, got {stable.dtype} {stable.shape}")
        stable = stable.copy()
        stable.setflags(write=False)
        object.__setattr__(self, "stable", stable)
        object.__setattr__(self, "metadata", json.loads(json.dumps(self.metadata, allow_nan=False)))
        weight = np.ones(n) if self.weight is None else np.array(self.weight, dtype=float)
        if weight.shape != n or not (np.isfinite(weight).all() and (weight > 0).all()):
            raise ValueError(f"weight must be a positive finite array of shape {n}, got {weight.shape}")
        weight.setflags(write=False)
        object.__setattr__(self, "weight", weight)

    def __len__(self) -> int:
        return len(self.w)

    @property
    def points(self) -> np.ndarray:
        """States (n, 3): columns eps, gamma, delta_bar."""
        return np.stack([self.eps, self.gamma, self.delta_bar], axis=1)

    @classmethod
    def from_columns(cls, columns: dict, metadata: dict) -> ForceSamples:
        """The samples of sample columns ("eps", "gamma", "delta_bar", "w", "grad", "stable", as the
        FE sampling writes them), weight 1."""
        return cls(columns["eps"], columns["gamma"], columns["delta_bar"], columns["w"], columns["grad"],
                   columns["stable"].astype(bool), metadata)

    def subset(self, mask: np.ndarray) -> ForceSamples:
        """The samples selected by a boolean mask or index array."""
        return ForceSamples(self.eps[mask], self.gamma[mask], self.delta_bar[mask], self.w[mask],
                            self.grad[mask], self.stable[mask], self.metadata, self.weight[mask])

    def joined(self, other: ForceSamples) -> ForceSamples:
        """These samples followed by ``other``'s (with their weights; these samples' metadata)."""
        return ForceSamples(*(np.concatenate([getattr(self, k), getattr(other, k)])
                              for k in ("eps", "gamma", "delta_bar", "w", "grad", "stable")),
                            self.metadata, np.concatenate([self.weight, other.weight]))

    def save(self, path: str | Path) -> Path:
        """Write an .npz of the arrays plus a JSON header (no pickles)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = {"format": SAMPLES_FORMAT_TAG, "version": SAMPLES_FORMAT_VERSION, "n": len(self),
                  "axes": list(AXES), "metadata": self.metadata}
        with path.open("wb") as handle:
            np.savez(handle, header=np.array(json.dumps(header, allow_nan=False)), eps=self.eps, gamma=self.gamma,
                     delta_bar=self.delta_bar, w=self.w, grad=self.grad, stable=self.stable, weight=self.weight)
        return path

    @classmethod
    def load(cls, path: str | Path) -> ForceSamples:
        """Read a file written by `save`; clear ValueError naming the file otherwise."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                header = json.loads(str(data["header"]))
                if header.get("format") != SAMPLES_FORMAT_TAG or header.get("version") != SAMPLES_FORMAT_VERSION:
                    raise ValueError(
                        f"not a {SAMPLES_FORMAT_TAG} file of version {SAMPLES_FORMAT_VERSION} "
                        f"(format {header.get('format')!r}, version {header.get('version')!r})"
                    )
                samples = cls(*(data[k] for k in ("eps", "gamma", "delta_bar", "w", "grad", "stable")),
                              metadata=header["metadata"], weight=data["weight"] if "weight" in data else None)
        except FileNotFoundError:
            raise
        except Exception as exc:  # zip, npz, JSON and validation errors all mean "bad file"
            raise ValueError(f"{path}: invalid force-sample file: {exc}") from exc
        if len(samples) != header["n"]:
            raise ValueError(f"{path}: header says {header['n']} samples, arrays hold {len(samples)}")
        return samples


# --------------------------------------------------------------------------- options


@dataclass(frozen=True)
class FitOptions:
    """Options of `fit`.

    family: "bspline3" (main) or "poly" (comparison).
    n_intervals: bspline3 knot intervals per axis (an int applies to all three).
    degree: poly total degree (in eps, gamma^2 or gamma, delta_bar).
    gradient_weight: weight of the gradient residuals relative to the value
        residuals, both nondimensionalised by their RMS scales (module docstring).
    smoothing: weight of the roughness R (>= 0; 0 only when data determine
        every coefficient). The default suits dense exact FE data (on the
        synthetic test potential it minimises the held-out corner error; 1e-8
        already biases corners by ~2% of the force scale); choose it by
        `cross_validate` for real data, larger where samples are sparse.
    symmetric_in_gamma: impose w(eps, -gamma, dbar) = w(eps, gamma, dbar) exactly.
    impose_origin: impose w = 0, grad w = 0 at eps = gamma = delta_bar = 0.
    box: ((lo...), (hi...)) of the law; None: bounding box of the stable
        samples (gamma made symmetric when symmetric_in_gamma, grown to contain
        the origin when impose_origin). Samples outside a given box are dropped.
    occupancy_cells: shape of the coarse occupancy grid, or None for none.
    occupancy_min_samples: stable samples (mirrored in gamma for symmetric
        laws) a cell needs to count as inside.
    solver: "direct" (sparse LU of the regularised normal equations) or "lsqr".
    """

    family: str = "bspline3"
    n_intervals: tuple[int, int, int] | int = (8, 8, 8)
    degree: int = 6
    gradient_weight: float = 1.0
    smoothing: float = 1e-12
    symmetric_in_gamma: bool = True
    impose_origin: bool = True
    box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    occupancy_cells: tuple[int, int, int] | None = (6, 6, 6)
    occupancy_min_samples: int = 1
    solver: str = "direct"

    def __post_init__(self):
        if self.family not in FAMILIES:
            raise ValueError(f"family must be one of {FAMILIES}, got {self.family!r}")
        n = (self.n_intervals,) * 3 if isinstance(self.n_intervals, (int, np.integer)) else tuple(self.n_intervals)
        if len(n) != 3 or not all(isinstance(v, (int, np.integer)) and v >= 1 for v in n):
            raise ValueError(f"n_intervals must be a positive int or three positive ints, got {self.n_intervals!r}")
        object.__setattr__(self, "n_intervals", tuple(int(v) for v in n))
        if not isinstance(self.degree, (int, np.integer)) or self.degree < 1:
            raise ValueError(f"degree must be an int >= 1, got {self.degree!r}")
        if not (np.isfinite(self.gradient_weight) and self.gradient_weight >= 0):
            raise ValueError(f"gradient_weight must be finite and >= 0, got {self.gradient_weight}")
        if not (np.isfinite(self.smoothing) and self.smoothing >= 0):
            raise ValueError(f"smoothing must be finite and >= 0, got {self.smoothing}")
        if self.box is not None:
            lo, hi = (np.asarray(b, dtype=float) for b in self.box)
            if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
                raise ValueError(f"box must be ((lo x3), (hi x3)) with lo < hi, got {self.box!r}")
            object.__setattr__(self, "box", (tuple(lo.tolist()), tuple(hi.tolist())))
        if self.occupancy_cells is not None:
            cells = tuple(self.occupancy_cells)
            if len(cells) != 3 or not all(isinstance(v, (int, np.integer)) and v >= 1 for v in cells):
                raise ValueError(f"occupancy_cells must be three positive ints or None, got {self.occupancy_cells!r}")
            object.__setattr__(self, "occupancy_cells", tuple(int(v) for v in cells))
        if not isinstance(self.occupancy_min_samples, (int, np.integer)) or self.occupancy_min_samples < 1:
            raise ValueError(f"occupancy_min_samples must be an int >= 1, got {self.occupancy_min_samples!r}")
        if self.solver not in ("direct", "lsqr"):
            raise ValueError(f"solver must be 'direct' or 'lsqr', got {self.solver!r}")

    @property
    def size(self):
        """The size parameter of the family (n_intervals or degree)."""
        return self.n_intervals if self.family == "bspline3" else self.degree


# --------------------------------------------------------------------------- fit


def fit_box(points: np.ndarray, options: FitOptions) -> tuple[np.ndarray, np.ndarray]:
    """The box (lo, hi) of the law `fit` fits to the stable states ``points`` (n, 3) with ``options``."""
    if options.box is not None:
        lo, hi = (np.array(b) for b in options.box)
        if options.impose_origin and not np.all((lo <= 0) & (hi >= 0)):
            raise ValueError(f"impose_origin needs the origin inside the box, got lo={lo}, hi={hi}")
        if options.symmetric_in_gamma and lo[1] != -hi[1]:
            raise ValueError(f"symmetric_in_gamma needs a gamma box [-G, G], got [{lo[1]}, {hi[1]}]")
        return lo, hi
    lo, hi = points.min(axis=0), points.max(axis=0)
    if options.symmetric_in_gamma:
        g = np.abs(points[:, 1]).max()
        lo[1], hi[1] = -g, g
    if options.impose_origin:
        lo, hi = np.minimum(lo, 0.0), np.maximum(hi, 0.0)
    if not np.all(lo < hi):
        raise ValueError(f"stable samples span a degenerate box lo={lo}, hi={hi}: sample every axis")
    return lo, hi


def _make_basis(options: FitOptions, lo: np.ndarray, hi: np.ndarray) -> BSpline3Basis | PolyBasis:
    if options.family == "bspline3":
        n = np.array(options.n_intervals)
        return BSpline3Basis(tuple(lo), tuple((hi - lo) / n), tuple(n))
    return PolyBasis.total_degree(options.degree, lo, hi, gamma_squared=options.symmetric_in_gamma)


def _design_matrix(basis, points: np.ndarray, orders) -> sp.csr_matrix:
    """Rows ordered (order, sample): len(orders) * n rows."""
    cols, vals = basis.design(points, orders)
    n, k = cols.shape
    n_coef = int(np.prod(basis.coefficient_shape))
    rows = np.arange(len(orders) * n).repeat(k)
    return sp.csr_matrix((vals.ravel(), (rows, np.tile(cols.ravel(), len(orders)))), shape=(len(orders) * n, n_coef))


def _symmetry_map(basis, symmetric: bool) -> sp.csr_matrix:
    """S: reduced parameters -> full coefficients (identity unless a symmetric spline)."""
    n_coef = int(np.prod(basis.coefficient_shape))
    if not (symmetric and isinstance(basis, BSpline3Basis)):
        return sp.identity(n_coef, format="csr")
    n0, n1, n2 = basis.coefficient_shape
    half = (n1 + 1) // 2
    i, j, k = np.meshgrid(np.arange(n0), np.arange(n1), np.arange(n2), indexing="ij")
    reduced = (i * half + np.minimum(j, n1 - 1 - j)) * n2 + k
    return sp.csr_matrix((np.ones(n_coef), (np.arange(n_coef), reduced.ravel())), shape=(n_coef, n0 * half * n2))


def _null_space(constraints: np.ndarray) -> sp.csr_matrix:
    """Sparse Z with constraints @ Z = 0 spanning the whole null space.

    The constraint rows touch few columns: their row space is rank-revealed by
    an SVD (redundant rows, e.g. d/dgamma at gamma = 0 of an even law, drop
    out), pivot columns chosen by pivoted QR are eliminated, all other
    parameters stay free.
    """
    n = constraints.shape[1]
    touched = np.flatnonzero(np.any(constraints != 0, axis=0))
    if touched.size == 0:
        return sp.identity(n, format="csr")
    _, sing, vt = np.linalg.svd(constraints[:, touched], full_matrices=False)
    rank = int(np.sum(sing > 1e-12 * sing[0]))
    rows = vt[:rank]
    _, _, perm = scipy.linalg.qr(rows, pivoting=True, mode="economic")
    pivots, rest = perm[:rank], perm[rank:]
    elimination = -np.linalg.solve(rows[:, pivots], rows[:, rest])  # pivot params as combos of the rest
    free = np.setdiff1d(np.arange(n), touched[pivots])
    column = np.full(n, -1)
    column[free] = np.arange(free.size)
    r_idx = [free, np.repeat(touched[pivots], rest.size)]
    c_idx = [column[free], np.tile(column[touched[rest]], rank)]
    v = [np.ones(free.size), elimination.ravel()]
    return sp.csr_matrix((np.concatenate(v), (np.concatenate(r_idx), np.concatenate(c_idx))), shape=(n, free.size))


def _difference(n: int, order: int) -> sp.csr_matrix:
    return sp.csr_matrix(np.diff(np.eye(n), n=order, axis=0))


def _roughness_operator(basis, lo: np.ndarray, hi: np.ndarray) -> sp.csr_matrix:
    """L with |L c|^2 ~ R(w) = int_unit cube sum_ij (d2w/dxi_i dxi_j)^2 (module docstring)."""
    pairs = [(i, j) for i in range(3) for j in range(i, 3)]
    orders = [tuple((a == i) + (a == j) for a in range(3)) for i, j in pairs]
    blocks = []
    if isinstance(basis, BSpline3Basis):
        h_xi = 1.0 / np.array(basis.n_intervals)
        for (i, j), order in zip(pairs, orders):
            f = [_difference(n + 3, o) / h ** o if o else sp.identity(n + 3, format="csr")
                 for n, o, h in zip(basis.n_intervals, order, h_xi)]
            weight = np.sqrt(np.prod(h_xi) * (1.0 if i == j else 2.0))
            blocks.append(weight * sp.kron(sp.kron(f[0], f[1]), f[2], format="csr"))
        return sp.vstack(blocks, format="csr")
    width = hi - lo
    nodes, gauss_w = np.polynomial.legendre.leggauss(int(basis.exponents.max()) + 2)
    xi, wt = 0.5 * (nodes + 1.0), 0.5 * gauss_w
    grid = np.stack(np.meshgrid(xi, xi, xi, indexing="ij"), axis=-1).reshape(-1, 3)
    weight = np.sqrt(np.prod(np.stack(np.meshgrid(wt, wt, wt, indexing="ij"), axis=-1).reshape(-1, 3), axis=1))
    _, vals = basis.design(lo + grid * width, orders)
    for (i, j), v in zip(pairs, vals):
        scale = width[i] * width[j] * (1.0 if i == j else np.sqrt(2.0))
        blocks.append(sp.csr_matrix(scale * weight[:, None] * v))
    return sp.vstack(blocks, format="csr")


def _solve(design: sp.csr_matrix, rhs: np.ndarray, penalty: sp.csr_matrix, solver: str) -> np.ndarray:
    """argmin |design q - rhs|^2 + |penalty q|^2."""
    if solver == "lsqr":  # Jacobi (column-norm) preconditioned
        stacked = sp.vstack([design, penalty], format="csr")
        norms = np.sqrt(np.asarray(stacked.multiply(stacked).sum(axis=0)).ravel())
        scale = 1.0 / np.where(norms > 0, norms, 1.0)
        result = spla.lsqr(stacked @ sp.diags(scale), np.concatenate([rhs, np.zeros(penalty.shape[0])]),
                           atol=1e-14, btol=1e-14, iter_lim=20 * stacked.shape[1])
        if result[1] not in (1, 2):
            raise RuntimeError(f"lsqr did not converge (istop={result[1]}, {result[2]} iterations)")
        return scale * result[0]
    normal = (design.T @ design + penalty.T @ penalty).tocsc()
    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            q = spla.splu(normal).solve(design.T @ rhs)
        except (RuntimeError, spla.MatrixRankWarning) as exc:
            raise ValueError(f"the fit is underdetermined ({exc}); increase smoothing or sample more") from exc
    if not np.isfinite(q).all():
        raise ValueError("the fit is underdetermined; increase smoothing or sample more")
    return q


def _occupancy(points: np.ndarray, domain: Domain, options: FitOptions) -> np.ndarray | None:
    if options.occupancy_cells is None:
        return None
    if options.symmetric_in_gamma:
        points = np.concatenate([points, points * [1.0, -1.0, 1.0]])
    probe = Domain(domain.lo, domain.hi, np.zeros(options.occupancy_cells, dtype=bool))
    idx = probe.cell_index(points)
    counts = np.zeros(options.occupancy_cells, dtype=np.int64)
    np.add.at(counts, (idx[:, 0], idx[:, 1], idx[:, 2]), 1)
    return counts >= options.occupancy_min_samples


def _residuals(law: ForceLaw, points: np.ndarray, w: np.ndarray, grad: np.ndarray, s_w: float,
               s_g: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per state: the energy error over s_w (n,), the gradient errors over s_g (n, 3), the outside flags."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        value = law.evaluate(points[:, 0], points[:, 1], points[:, 2])
    return (value.w - w) / s_w, (np.stack(value[1:4], axis=1) - grad) / s_g, value.outside


def _errors(law: ForceLaw, points: np.ndarray, w: np.ndarray, grad: np.ndarray, s_w: float, s_g: float) -> dict:
    dw, dg, outside = _residuals(law, points, w, grad, s_w, s_g)
    return {
        "energy_rms": float(np.sqrt(np.mean(dw**2))), "energy_max": float(np.abs(dw).max()),
        "force_rms": np.sqrt(np.mean(dg**2, axis=0)).tolist(), "force_max": np.abs(dg).max(axis=0).tolist(),
        "n_outside": int(outside.sum()),
    }


def fit(samples: ForceSamples, options: FitOptions = FitOptions(), metadata: dict | None = None) -> ForceLaw:
    """Fit a `ForceLaw` to the stable samples (module docstring for the problem solved).

    ``metadata`` (JSON data: design name, material, ...) is merged over the
    samples' metadata; the fit adds its options, training errors, the command
    line and the creation date under "fit".
    """
    stable = samples.stable
    points_all = samples.points[stable]
    if len(points_all) == 0:
        raise ValueError("no stable samples to fit")
    lo, hi = fit_box(points_all, options)
    keep = np.all((points_all >= lo) & (points_all <= hi), axis=1)
    points, w, grad = points_all[keep], samples.w[stable][keep], samples.grad[stable][keep]
    weight = samples.weight[stable][keep]
    s_w, s_g = float(np.sqrt(np.mean(w**2))), float(np.sqrt(np.mean(grad**2)))
    if s_w == 0.0 or s_g == 0.0:
        raise ValueError("stable samples carry zero energy or zero force: nothing to fit")

    basis = _make_basis(options, lo, hi)
    n = len(points)
    root = np.sqrt(weight / n)
    row_weight = np.concatenate([root / s_w, np.tile(root, 3) * np.sqrt(options.gradient_weight) / s_g])
    transform = _symmetry_map(basis, options.symmetric_in_gamma)
    if options.impose_origin:
        origin_rows = (_design_matrix(basis, np.zeros((1, 3)), _VALUE_AND_GRADIENT) @ transform).toarray()
        transform = transform @ _null_space(origin_rows)
    design = sp.diags(row_weight) @ _design_matrix(basis, points, _VALUE_AND_GRADIENT) @ transform
    rhs = row_weight * np.concatenate([w, grad.T.ravel()])
    penalty = (np.sqrt(options.smoothing) / s_w) * (_roughness_operator(basis, lo, hi) @ transform)

    start = time.perf_counter()
    coefficients = (transform @ _solve(design, rhs, penalty, options.solver)).reshape(basis.coefficient_shape)
    solve_seconds = time.perf_counter() - start

    domain = Domain(tuple(lo), tuple(hi), None)
    domain = Domain(tuple(lo), tuple(hi), _occupancy(points, domain, options))
    provisional = ForceLaw(basis, coefficients, domain, options.symmetric_in_gamma, (1.0, 1.0, 1.0))
    axes = [np.linspace(lo[a], hi[a], _STIFFNESS_GRID) for a in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)  # empty occupancy cells of the box
        hess = provisional.hessian(grid[:, 0], grid[:, 1], grid[:, 2])
    diag = np.abs(np.diagonal(hess, axis1=-2, axis2=-1))
    stiffness = np.maximum(diag.max(axis=0), s_g / (hi - lo))

    fit_info = {
        "options": {k: v for k, v in asdict(options).items()},
        "n_samples": len(samples), "n_stable": int(stable.sum()), "n_used": n,
        "n_dropped_outside_box": int((~keep).sum()), "n_coefficients": int(coefficients.size),
        "n_free_parameters": int(transform.shape[1]), "energy_scale": s_w, "force_scale": s_g,
        "solve_seconds": solve_seconds,
        "command": " ".join(sys.argv), "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    meta = {**samples.metadata, **(metadata or {})}
    law = ForceLaw(basis, coefficients, domain, options.symmetric_in_gamma, tuple(stiffness), {**meta, "fit": fit_info})
    fit_info["training_errors"] = _errors(law, points, w, grad, s_w, s_g)
    return ForceLaw(basis, coefficients, domain, options.symmetric_in_gamma, tuple(stiffness), {**meta, "fit": fit_info})


# --------------------------------------------------------------------------- cross-validation


def candidate_options(base: "FitOptions", family: str, size: int | tuple[int, int, int]) -> "FitOptions":
    """`base` with a candidate's family and size (n_intervals for bspline3, degree for poly)."""
    return replace(base, family=family, **({"n_intervals": size} if family == "bspline3" else {"degree": size}))


def size_label(size: int | tuple[int, int, int]) -> str:
    """A candidate's size as text: "12" (one size for every axis, or a poly degree) or "10x16x12"
    (bspline3 knot intervals in eps, gamma, delta_bar); `parse_size` reads it back."""
    return str(int(size)) if isinstance(size, (int, np.integer)) else "x".join(str(int(v)) for v in size)


def parse_size(label: str) -> int | tuple[int, int, int]:
    """The size of a `size_label` ("12" or "10x16x12"). ValueError on anything else."""
    parts = label.split("x")
    if len(parts) not in (1, 3) or not all(p.isdigit() and int(p) >= 1 for p in parts):
        raise ValueError(f"a size is a positive int or three joined by 'x' (e.g. 12 or 10x16x12), got {label!r}")
    return int(parts[0]) if len(parts) == 1 else tuple(int(p) for p in parts)


@dataclass(frozen=True)
class CVRecord:
    """Held-out errors of one (family, size): energies relative to the RMS of the
    energies, forces (per component eps, gamma, delta_bar) relative to the force
    scale (RMS of all gradient components); cost of `ForceLaw.evaluate` in µs
    per state (scalar call, and a batch of ``n_batch`` states)."""

    family: str
    size: str
    n_coeffs: int
    energy_rms: float
    energy_max: float
    force_rms: tuple[float, float, float]
    force_max: tuple[float, float, float]
    n_holdout: int
    n_outside: int
    us_scalar: float
    us_batched: float


def _timings(law: ForceLaw, points: np.ndarray, n_scalar: int, n_batch: int) -> tuple[float, float]:
    states = [tuple(float(v) for v in points[i % len(points)]) for i in range(n_scalar)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            for state in states:
                law.evaluate(*state)
            best = min(best, (time.perf_counter() - start) / n_scalar)
        batch = points[np.arange(n_batch) % len(points)]
        start = time.perf_counter()
        law.evaluate(batch[:, 0], batch[:, 1], batch[:, 2])
        batched = (time.perf_counter() - start) / n_batch
    return 1e6 * best, 1e6 * batched


def _with(samples: ForceSamples, fixed: ForceSamples | None) -> ForceSamples:
    return samples if fixed is None else samples.joined(fixed)


def k_fold_errors(samples: ForceSamples, options: FitOptions, k: int = 5, seed: int = 0, threshold: float = 0.03,
                  n_worst: int = 5, fixed: ForceSamples | None = None) -> dict:
    """Out-of-fold force errors of one candidate (``options``): the stable samples split at random
    (seeded) into k folds, each predicted by the law fitted on the other k - 1, so that every stable
    sample is held out once. Relative to the force scale, as `cross_validate`: "force_rms" and
    "force_max" per component (eps, gamma, delta_bar), "n_above" of "n" samples whose worst
    component exceeds ``threshold``, and the ``n_worst`` worst states with their errors. One
    seeded split (`cross_validate`) sees a fifth of the samples; the worst few lie where a smooth
    potential cannot follow the FE data, and this says how many and where. ``fixed``: samples in
    every fold's training set and never held out (the rest curves' samples, which the rest-state
    comparison with FE validates instead)."""
    stable = np.flatnonzero(samples.stable)
    if not (isinstance(k, int) and 2 <= k <= stable.size):
        raise ValueError(f"k must be an int in [2, {stable.size}] (the stable samples), got {k!r}")
    order = np.random.default_rng(seed).permutation(stable)
    s_g = float(np.sqrt(np.mean(samples.grad[stable] ** 2)))
    s_w = float(np.sqrt(np.mean(samples.w[stable] ** 2)))
    errors = np.zeros((len(samples), 3))
    for fold in range(k):
        hold = np.sort(order[fold::k])
        law = fit(_with(samples.subset(np.setdiff1d(stable, hold)), fixed), options)
        errors[hold] = np.abs(_residuals(law, samples.points[hold], samples.w[hold], samples.grad[hold], s_w, s_g)[1])
    e = errors[stable]
    worst = np.argsort(e.max(axis=1))[::-1][:n_worst]
    return {"k": k, "seed": seed, "n": int(stable.size), "force_rms": np.sqrt(np.mean(e**2, axis=0)).tolist(),
            "force_max": e.max(axis=0).tolist(), "threshold": threshold,
            "n_above": int(np.sum(e.max(axis=1) > threshold)),
            "worst": [{"state": samples.points[stable[i]].tolist(), "force_error": e[i].tolist()} for i in worst]}


def format_cv_table(records: list[CVRecord]) -> str:
    """A readable table of cross-validation records."""
    head = (f"{'family':9s} {'size':>10s} {'ncoef':>6s} {'E rms':>9s} {'E max':>9s} "
            + " ".join(f"{'F' + a[0] + ' rms':>9s} {'F' + a[0] + ' max':>9s}" for a in ("eps", "gam", "dbar"))
            + f" {'out':>4s} {'us/1':>7s} {'us/batch':>8s}")
    lines = [head, "-" * len(head)]
    for r in records:
        forces = " ".join(f"{rms:9.2e} {mx:9.2e}" for rms, mx in zip(r.force_rms, r.force_max))
        lines.append(f"{r.family:9s} {r.size:>10s} {r.n_coeffs:6d} {r.energy_rms:9.2e} {r.energy_max:9.2e} "
                     f"{forces} {r.n_outside:4d} {r.us_scalar:7.1f} {r.us_batched:8.3f}")
    return "\n".join(lines)


def cross_validate(samples: ForceSamples, families_and_sizes, holdout_fraction: float = 0.2, seed: int = 0,
                   options: FitOptions = FitOptions(), n_scalar: int = 200, n_batch: int = 100_000,
                   verbose: bool = True, fixed: ForceSamples | None = None) -> list[CVRecord]:
    """Hold out a seeded random fraction of the stable samples, fit each
    ``(family, size)`` (size: n_intervals for bspline3, an int or one per axis, degree for poly; other
    settings from ``options``) on the rest and measure held-out errors and
    evaluation cost. Prints the table when ``verbose``. ``fixed``: samples always trained on, never
    held out (as `k_fold_errors`'s); the split of ``samples`` does not depend on them."""
    if not 0.0 < holdout_fraction < 1.0:
        raise ValueError(f"holdout_fraction must be in (0, 1), got {holdout_fraction}")
    stable = np.flatnonzero(samples.stable)
    n_hold = int(round(holdout_fraction * stable.size))
    if n_hold < 1 or n_hold == stable.size:
        raise ValueError(f"{stable.size} stable samples cannot be split with holdout_fraction={holdout_fraction}")
    order = np.random.default_rng(seed).permutation(stable)
    hold, train = np.sort(order[:n_hold]), np.sort(order[n_hold:])
    points = samples.points[hold]
    s_w = float(np.sqrt(np.mean(samples.w[stable] ** 2)))
    s_g = float(np.sqrt(np.mean(samples.grad[stable] ** 2)))
    records = []
    for family, size in families_and_sizes:
        law = fit(_with(samples.subset(train), fixed), candidate_options(options, family, size))
        err = _errors(law, points, samples.w[hold], samples.grad[hold], s_w, s_g)
        us_scalar, us_batched = _timings(law, points, n_scalar, n_batch)
        records.append(CVRecord(family, size_label(size), int(law.coefficients.size), err["energy_rms"], err["energy_max"],
                                tuple(err["force_rms"]), tuple(err["force_max"]), n_hold, err["n_outside"],
                                us_scalar, us_batched))
    if verbose:
        print(format_cv_table(records))
    return records
