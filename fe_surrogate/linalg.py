"""Direct linear solves with inertia, and lowest eigenpairs of symmetric matrices.

`factorize(A)` returns a `Factorization` with `.solve(b)` and, for symmetric
A, the inertia count `.n_negative` (number of negative eigenvalues):

* sparse symmetric A: SuperLU in symmetric mode without pivoting,
  ``P A P^T = L U`` with unit lower-triangular L. Then ``U = D L^T`` and by
  Sylvester's law of inertia the signs of ``diag(U)`` are the signs of the
  eigenvalues of A. (SuperLU's equilibration scales rows and columns by positive
  factors, which changes no pivot sign.) Unpivoted elimination can break down
  (zero pivot) or lose accuracy (growth); both are detected (exception, or a
  relative residual check on a test solve) and the factorization falls back to
  partially pivoted LU, whose `n_negative` is None.
* dense symmetric A: Bunch-Kaufman ``scipy.linalg.ldl`` gives the inertia from
  the signs of D's 1x1 and 2x2 blocks; solves use ``lu_factor``.
* non-symmetric A (dense or sparse): pivoted LU, `n_negative` None.

An exactly singular matrix raises `SingularMatrixError`. Nearly singular
matrices are factorized (continuation needs them near critical points).
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["Factorization", "SingularMatrixError", "factorize", "is_symmetric", "lowest_eigenpairs"]

# Relative residual above which the unpivoted symmetric LU is deemed inaccurate.
_RESIDUAL_TOL = 1e-8
# Systems up to this size are solved densely in `lowest_eigenpairs` (ARPACK needs k < n).
_DENSE_EIG_MAX = 100


class SingularMatrixError(np.linalg.LinAlgError):
    """The matrix is exactly singular (a zero pivot in pivoted LU)."""


def is_symmetric(A, rtol: float = 1e-12) -> bool:
    """True if ``max|A - A^T| <= rtol * max|A|`` (dense or sparse, square)."""
    if sp.issparse(A):
        scale = abs(A).max() if A.nnz else 0.0
        diff = A - A.T
        return (abs(diff).max() if diff.nnz else 0.0) <= rtol * scale
    A = np.asarray(A)
    return bool(np.max(np.abs(A - A.T), initial=0.0) <= rtol * np.max(np.abs(A), initial=0.0))


class Factorization:
    """A factorized square matrix.

    Attributes: ``n`` (size), ``n_negative`` (number of negative eigenvalues of
    a symmetric matrix, or None when not available), ``method`` (a short
    label: "superlu-symmetric", "superlu", "ldl", "lu").
    """

    def __init__(self, solve, n: int, n_negative: int | None, method: str):
        self._solve = solve
        self.n = n
        self.n_negative = n_negative
        self.method = method

    def solve(self, b: np.ndarray) -> np.ndarray:
        """Solve ``A x = b`` for b of shape (n,) or (n, k)."""
        b = np.asarray(b, dtype=float)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, matrix has {self.n}")
        x = self._solve(b)
        if not np.all(np.isfinite(x)):
            raise SingularMatrixError("solve produced non-finite values (singular matrix)")
        return x

    def __repr__(self) -> str:
        return f"Factorization(n={self.n}, n_negative={self.n_negative}, method={self.method!r})"


def factorize(A, symmetric: bool | None = None) -> Factorization:
    """Factorize a square dense ndarray or scipy sparse matrix.

    ``symmetric`` None means detect (`is_symmetric`). Raises ValueError for
    non-square or non-finite input, `SingularMatrixError` if exactly singular.
    """
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"matrix must be square, got shape {A.shape}")
    data = A.data if sp.issparse(A) else np.asarray(A)
    if not np.all(np.isfinite(data)):
        raise ValueError("matrix has non-finite entries")
    if symmetric is None:
        symmetric = is_symmetric(A)
    if sp.issparse(A):
        return _factorize_sparse(A.tocsc().astype(float), symmetric)
    return _factorize_dense(np.asarray(A, dtype=float), symmetric)


def _factorize_sparse(A: sp.csc_matrix, symmetric: bool) -> Factorization:
    n = A.shape[0]
    if symmetric:
        try:
            lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options=dict(SymmetricMode=True))
        except RuntimeError:  # zero pivot without pivoting: fall back below
            lu = None
        if lu is not None and np.array_equal(lu.perm_r, lu.perm_c) and _accurate(A, lu.solve):
            n_neg = int(np.count_nonzero(lu.U.diagonal() < 0.0))
            return Factorization(lu.solve, n, n_neg, "superlu-symmetric")
    try:
        # Fill-reducing ordering of A + A^T: the matrices here (bordered
        # tangents) are symmetric up to a border, where COLAMD fills badly.
        lu = spla.splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1)
    except RuntimeError as exc:
        raise SingularMatrixError(f"sparse LU failed: {exc}") from exc
    return Factorization(lu.solve, n, None, "superlu")


def _accurate(A, solve) -> bool:
    """Relative residual of a solve with a fixed pseudo-random right-hand side."""
    b = np.random.default_rng(12345).standard_normal(A.shape[0])
    x = solve(b)
    if not np.all(np.isfinite(x)):
        return False
    r = A @ x - b
    scale = abs(A).max() * np.linalg.norm(x) + np.linalg.norm(b)
    return bool(np.linalg.norm(r) <= _RESIDUAL_TOL * scale)


def _factorize_dense(A: np.ndarray, symmetric: bool) -> Factorization:
    n = A.shape[0]
    with warnings.catch_warnings():  # the exact-zero-pivot warning is turned into an error below
        warnings.simplefilter("ignore", sla.LinAlgWarning)
        lu, piv = sla.lu_factor(A, check_finite=False)
    if np.any(np.diag(lu) == 0.0):
        raise SingularMatrixError("dense LU has an exactly zero pivot (singular matrix)")

    def solve(b):
        return sla.lu_solve((lu, piv), b, check_finite=False)

    if not symmetric:
        return Factorization(solve, n, None, "lu")
    _, d, _ = sla.ldl(A, lower=True, check_finite=False)
    return Factorization(solve, n, _block_diagonal_negatives(d), "ldl")


def _block_diagonal_negatives(d: np.ndarray) -> int:
    """Negative eigenvalues of the 1x1/2x2 block-diagonal Bunch-Kaufman factor D."""
    n, i, count = d.shape[0], 0, 0
    while i < n:
        if i + 1 < n and d[i + 1, i] != 0.0:
            a, b, c = d[i, i], d[i + 1, i], d[i + 1, i + 1]
            det = a * c - b * b
            # det < 0: one negative eigenvalue; det > 0: both have the sign of the trace.
            count += 1 if det < 0 else (2 if a + c < 0 else 0)
            i += 2
        else:
            count += int(d[i, i] < 0)
            i += 1
    return count


def lowest_eigenpairs(A, k: int, factorization: Factorization | None = None):
    """The k algebraically lowest eigenpairs of symmetric A, ascending.

    Returns ``(values (k,), vectors (n, k))`` with unit-norm columns.
    Dense or small (n <= 100) A: `scipy.linalg.eigh`. Sparse A: ARPACK in
    shift-invert mode about 0, reusing ``factorization`` of A (computed if not
    given; an exactly singular A is shifted by -1e-10 max|A|). The inertia certifies the result: the number of eigenvalues
    requested is raised until all ``n_negative`` negative eigenvalues are among
    those nearest 0, so the lowest k are exact even for indefinite A. Without
    inertia (unpivoted LU unavailable) ARPACK's "smallest algebraic" mode is
    used, which is slower but makes no assumption.
    """
    n = A.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k must be in [1, {n}], got {k}")
    if not sp.issparse(A) or n <= _DENSE_EIG_MAX:
        dense = A.toarray() if sp.issparse(A) else np.asarray(A, dtype=float)
        return sla.eigh(dense, subset_by_index=(0, k - 1))
    sigma = 0.0
    fact = factorization
    if fact is None:
        try:
            fact = factorize(A, symmetric=True)
        except SingularMatrixError:  # exactly singular: shift-invert about a tiny negative shift
            sigma = -1e-10 * abs(A).max()
            fact = factorize(A - sigma * sp.eye(n, format="csr"), symmetric=True)
    v0 = np.random.default_rng(0).standard_normal(n)
    if fact.n_negative is None:
        vals, vecs = spla.eigsh(A, k=k, which="SA", v0=v0)
        order = np.argsort(vals)
        return vals[order], vecs[:, order]
    op = spla.LinearOperator((n, n), matvec=fact.solve, dtype=float)
    m = min(k + fact.n_negative, n - 1)
    while True:
        vals, vecs = spla.eigsh(A, k=m, sigma=sigma, OPinv=op, v0=v0)
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        below = np.count_nonzero(vals < sigma)
        if below >= fact.n_negative or m == n - 1:
            break
        m = min(2 * m, n - 1)
    if below < fact.n_negative or vals.size < k:
        raise np.linalg.LinAlgError(f"eigsh found {below} of {fact.n_negative} eigenvalues below the shift")
    return vals[:k], vecs[:, :k]
