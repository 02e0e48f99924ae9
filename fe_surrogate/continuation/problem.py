"""The protocol the continuation engine sees, and its resolved form.

The engine knows nothing about what the problem is. A problem provides::

    class ContinuationProblem(Protocol):
        def residual(self, x, lam) -> ndarray                 # R(x, lam), shape (n,)
        def linearize(self, x, lam) -> (R, J, R_lam)          # J = dR/dx (n x n, dense or
                                                              # scipy sparse), R_lam = dR/dlam
    optional members (defaults in brackets):
        inner_weights: ndarray (n,) > 0   # diagonal metric: <a, b> = sum w a b   [ones]
        inner(a, b) -> float              # accepted only if it is the dot product [dot]
        project(dx) -> ndarray            # projection of updates onto a subspace [identity]
        monitor(x, lam) -> dict[str, float]   # scalars recorded per branch point [{}]
        stop(x, lam) -> str | None        # non-None ends the branch with that reason [None]
        is_symmetric: bool                # dR/dx symmetric => inertia, bifurcation
                                          # detection [detected from the first Jacobian]

The metric is diagonal (weights) rather than a general inner product because
the bordered arclength equation needs the Riesz representer W t of the
tangent as a matrix row; per-DOF weights cover the FE need (scaling
displacements against multipliers). ``linearize`` may raise
`fe_surrogate.numerics.newton.EvaluationError` where R is undefined.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from fe_surrogate.numerics.linalg import Factorization, SingularMatrixError, factorize, is_symmetric
from fe_surrogate.numerics.newton import dot

__all__ = ["ContinuationProblem", "ResolvedProblem", "resolve"]


@runtime_checkable
class ContinuationProblem(Protocol):
    """Required part of the protocol (see the module docstring for optional members)."""

    def residual(self, x: np.ndarray, lam: float) -> np.ndarray: ...

    def linearize(self, x: np.ndarray, lam: float) -> tuple[np.ndarray, object, np.ndarray]: ...


class ResolvedProblem:
    """A problem with its optional members resolved, and the augmented-variable helpers.

    z = (x, lam) is stored as one array of length n + 1. theta weights lam in
    the metric ``<a, b>_z = sum w a_x b_x + theta a_lam b_lam``.
    """

    def __init__(self, problem, theta: float):
        if not isinstance(problem, ContinuationProblem):
            raise TypeError("problem must define residual(x, lam) and linearize(x, lam)")
        self.problem = problem
        self.theta = float(theta)
        self._weights = getattr(problem, "inner_weights", None)
        self._project = getattr(problem, "project", None)
        self._monitor = getattr(problem, "monitor", None)
        self._stop = getattr(problem, "stop", None)
        self._symmetric = getattr(problem, "is_symmetric", None)
        self._inner_checked = self._weights is not None or not hasattr(problem, "inner")

    # --- problem calls -------------------------------------------------------------
    def residual(self, x, lam):
        R = np.asarray(self.problem.residual(x, lam), dtype=float)
        if R.shape != x.shape:
            raise ValueError(f"residual returned shape {R.shape} for x of size {x.size}")
        return R

    def linearize(self, x, lam):
        R, J, R_lam = self.problem.linearize(x, lam)
        R, R_lam = np.asarray(R, dtype=float), np.asarray(R_lam, dtype=float)
        if J.shape != (x.size, x.size) or R.shape != x.shape or R_lam.shape != x.shape:
            raise ValueError(f"linearize returned shapes R {R.shape}, J {J.shape}, R_lam {R_lam.shape} "
                             f"for x of size {x.size}")
        if self._symmetric is None:
            self._symmetric = is_symmetric(J, rtol=1e-10)
        if not self._inner_checked:
            self._check_inner(x.size)
        return R, J, R_lam

    def _check_inner(self, n):
        """A problem's ``inner(a, b)`` is accepted only if it is the Euclidean dot product."""
        a, b = np.random.default_rng(0).standard_normal((2, n))
        if not np.isclose(self.problem.inner(a, b), a @ b, rtol=1e-12, atol=0.0):
            raise TypeError("a non-Euclidean inner(a, b) is not supported: give inner_weights "
                            "(diagonal metric) instead; the bordered system needs the metric as a matrix")
        self._inner_checked = True

    @property
    def symmetric(self) -> bool:
        if self._symmetric is None:
            raise RuntimeError("symmetry is known after the first linearize call")
        return bool(self._symmetric)

    def project(self, dx):
        return dx if self._project is None else self._project(dx)

    def monitor(self, x, lam) -> dict[str, float]:
        return {} if self._monitor is None else {k: float(v) for k, v in self._monitor(x, lam).items()}

    def stop(self, x, lam) -> str | None:
        return None if self._stop is None else self._stop(x, lam)

    # --- metric on z = (x, lam) ----------------------------------------------------
    def riesz(self, t: np.ndarray) -> np.ndarray:
        """W_z t, so that <a, t>_z = a @ riesz(t)."""
        g = t.copy()
        if self._weights is not None:
            g[:-1] *= self._weights
        g[-1] *= self.theta
        return g

    def inner(self, a, b) -> float:
        return dot(a, self.riesz(b))

    def norm(self, a) -> float:
        return float(np.sqrt(self.inner(a, a)))

    def normalize(self, t) -> np.ndarray:
        return t / self.norm(t)

    def project_z(self, dz):
        """Project the x-part of an augmented update."""
        if self._project is None:
            return dz
        out = dz.copy()
        out[:-1] = self._project(dz[:-1])
        return out

    # --- bordered system ---------------------------------------------------------
    def bordered_fun(self, g: np.ndarray, c: float):
        """fun(z) -> (F, dF/dz) for F(z) = (R(x, lam), g . z - c) (Newton on z)."""

        def fun(z):
            x, lam = z[:-1], z[-1]
            R, J, R_lam = self.linearize(x, lam)
            return np.append(R, dot(g, z) - c), bordered_matrix(J, R_lam, g, self.symmetric)

        return fun

    def bordered_residual(self, g: np.ndarray, c: float):
        """F(z) = (R(x, lam), g . z - c) without derivatives (chord iterations)."""

        def fun(z):
            return np.append(self.residual(z[:-1], z[-1]), dot(g, z) - c)

        return fun


class BorderedMatrix:
    """The bordered matrix ``[[J, b], [c_x, c_lam]]`` kept in its blocks.

    J: dR/dx (dense or sparse, n x n); b = R_lam (n,); c = g (n + 1,), the
    constraint row. ``M @ z`` and ``M[:n, :n]``-style access to J via ``.J``.
    """

    def __init__(self, J, b: np.ndarray, c: np.ndarray, symmetric: bool):
        self.J, self.b, self.c, self.symmetric = J, b, c, symmetric
        self.shape = (b.size + 1, b.size + 1)

    def __matmul__(self, z: np.ndarray) -> np.ndarray:
        return np.append(self.J @ z[:-1] + self.b * z[-1], dot(self.c, z))

    def assembled(self):
        """The whole matrix (sparse CSC if J is sparse)."""
        J, b, c = self.J, self.b, self.c
        if sp.issparse(J):
            return sp.bmat([[J, sp.csc_matrix(b[:, None])],
                            [sp.csr_matrix(c[None, :-1]), sp.csr_matrix([[c[-1]]])]], format="csc")
        return np.block([[np.asarray(J), b[:, None]], [c[None, :-1], np.array([[c[-1]]])]])


def bordered_matrix(J, R_lam: np.ndarray, g: np.ndarray, symmetric: bool = False) -> BorderedMatrix:
    return BorderedMatrix(J, R_lam, g, symmetric)


# Block elimination is used while the Schur complement is not tiny relative to
# the size of its terms; closer to singular J the whole matrix is factorized.
_SCHUR_RTOL = 1e-10


def bordered_solver(M: BorderedMatrix) -> Factorization:
    """Factorize a bordered matrix.

    Block elimination with one step of iterative refinement: one
    factorization of J (symmetric mode for symmetric J, which also gives its
    inertia, kept as ``.of_J``) and two solves per right-hand side. Where J is
    singular or the Schur complement ``c_lam - c_x J^-1 b`` is tiny (at or
    very near a fold in lam), falls back to a pivoted LU of the whole
    matrix (a plain `Factorization`, without ``of_J``).
    """
    n = M.b.size
    try:
        fJ = factorize(M.J, symmetric=M.symmetric)
        v = fJ.solve(M.b)
        schur = M.c[-1] - dot(M.c[:-1], v)
        scale = abs(M.c[-1]) + np.linalg.norm(M.c[:-1]) * np.linalg.norm(v)
        ok = np.isfinite(schur) and abs(schur) > _SCHUR_RTOL * scale
    except SingularMatrixError:
        ok = False
    if not ok:
        return factorize(M.assembled(), symmetric=False)

    def eliminate(f: np.ndarray) -> np.ndarray:
        w = fJ.solve(f[:n])
        y = (f[n] - dot(M.c[:-1], w)) / schur
        return np.append(w - y * v, y)

    def solve(f):
        f = np.asarray(f, dtype=float)
        if f.ndim == 2:
            return np.column_stack([solve(col) for col in f.T])
        z = eliminate(f)
        return z + eliminate(f - M @ z)

    return BorderedFactorization(solve, n + 1, fJ, M.b, v)


class BorderedFactorization(Factorization):
    """Factorization of a bordered matrix by block elimination.

    ``of_J``: J's factorization; ``b``: the border column (R_lam); ``v = J^-1 b``.
    """

    def __init__(self, solve, n: int, of_J: Factorization, b: np.ndarray, v: np.ndarray):
        super().__init__(solve, n, None, f"bordered({of_J.method})")
        self.of_J, self.b, self.v = of_J, b, v

    def with_row(self, g: np.ndarray):
        """solve(f) for ``[[J, b], [g]] z = f`` with this J and b and another row g.

        Block elimination reusing J's factorization (one solve of J per call,
        no refinement: meant for chord iterations). None where the Schur
        complement ``g_lam - g_x . v`` is tiny relative to its terms (g nearly
        orthogonal to the null vector (-v, 1) of [J, b]).
        """
        n, v = self.b.size, self.v
        schur = g[-1] - dot(g[:-1], v)
        scale = abs(g[-1]) + np.linalg.norm(g[:-1]) * np.linalg.norm(v)
        if not (np.isfinite(schur) and abs(schur) > _SCHUR_RTOL * scale):
            return None

        def solve(f):
            w = self.of_J.solve(f[:n])
            y = (f[n] - dot(g[:-1], w)) / schur
            return np.append(w - y * v, y)

        return solve


def resolve(problem, theta: float) -> ResolvedProblem:
    return problem if isinstance(problem, ResolvedProblem) else ResolvedProblem(problem, theta)
