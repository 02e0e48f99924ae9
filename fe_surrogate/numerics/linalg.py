"""Direct linear solves with inertia, and lowest eigenpairs of symmetric matrices.

`factorize(A)` returns a `Factorization` with `.solve(b)` and, for symmetric
A, the inertia count `.n_negative` (number of negative eigenvalues):

* sparse symmetric A: SuperLU in symmetric mode without pivoting,
  ``P A P^T = L U`` with unit lower-triangular L. Then ``U = D L^T`` and by
  Sylvester's law of inertia the signs of ``diag(U)`` are the signs of the
  eigenvalues of A. (scipy's `splu` does not equilibrate, whatever its
  ``Equil`` option.) Unpivoted elimination can break down
  (zero pivot) or lose accuracy (growth); both are detected (exception, or a
  relative residual check on a test solve) and the factorization falls back to
  partially pivoted LU, whose `n_negative` is None.
  The fill-reducing permutation P (minimum degree on A + A^T) depends on the
  sparsity pattern only. Continuation factorizes many matrices of one pattern,
  so P is computed once per pattern and kept (`_SymmetricOrdering`, a few most
  recently used patterns); this function forms ``P A P^T`` itself and SuperLU
  factorizes it in its natural order.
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
# Sparsity patterns whose fill-reducing ordering is kept (most recently used first).
_ORDERING_CACHE_SIZE = 4
# SuperLU panel width (columns updated together). Its default, 20, is 15-20 % slower on the
# FE tangents of 4k-50k DOFs (benchmarks/linalg_ordering.py); the factors agree to round-off.
_PANEL_SIZE = 4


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
        return _factorize_sparse(_canonical(A), symmetric)
    return _factorize_dense(np.asarray(A, dtype=float), symmetric)


def _canonical(A):
    """Sparse A as float CSR or CSC with sorted, unique indices; A itself if it is one.

    CSR is kept, not converted: the permuted CSC matrix is gathered from it directly.
    """
    if A.format not in ("csr", "csc"):
        A = A.tocsc()
    if A.dtype != np.float64 or not A.has_canonical_format:
        A = A.astype(np.float64)  # a copy, so that summing duplicates leaves the caller's matrix alone
        A.sum_duplicates()
    return A


def _factorize_sparse(A, symmetric: bool) -> Factorization:
    """Factorize canonical float CSR/CSC A: symmetric mode if asked and it succeeds, else pivoted LU."""
    if symmetric:
        fact = _symmetric_lu(A)
        if fact is not None:
            return fact
    try:
        # Fill-reducing ordering of A + A^T: the matrices here (bordered
        # tangents) are symmetric up to a border, where COLAMD fills badly.
        lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1)
    except RuntimeError as exc:
        raise SingularMatrixError(f"sparse LU failed: {exc}") from exc
    return Factorization(lu.solve, A.shape[0], None, "superlu")


def _symmetric_lu(A) -> Factorization | None:
    """Unpivoted SuperLU of ``P A P^T`` with the cached ordering of A's pattern, with inertia;
    None if it meets a zero pivot (SuperLU then pivots off the diagonal, or fails) or is inaccurate."""
    ordering = _ordering_of(A)
    try:
        lu = spla.splu(ordering.permuted(A), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                       panel_size=_PANEL_SIZE, options=dict(SymmetricMode=True))
    except RuntimeError:
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return None

    def solve(b):
        return lu.solve(b[ordering.perm])[ordering.position]

    if not _accurate(A, solve):
        return None
    return Factorization(solve, A.shape[0], int(np.count_nonzero(lu.U.diagonal() < 0.0)), "superlu-symmetric")


class _SymmetricOrdering:
    """SuperLU's minimum degree ordering of one sparsity pattern (of A + A^T), and
    the map that gathers the CSC form of ``P A P^T`` from A's data.

    ``position[i]``: the new index of row/column i; ``perm = argsort(position)``,
    so ``(P A P^T)[i, j] = A[perm[i], perm[j]]``. Built from a canonical CSR or
    CSC matrix; `matches` any matrix of the same format and pattern.
    """

    def __init__(self, A):
        n = A.shape[0]
        self.format, self.shape = A.format, A.shape
        self.indptr, self.indices = A.indptr.copy(), A.indices.copy()
        major = np.repeat(np.arange(n), np.diff(A.indptr))  # the column (CSC) or row (CSR) of each entry
        rows, cols = (A.indices, major) if A.format == "csc" else (major, A.indices)
        self.position = _minimum_degree_position(rows, cols, n)
        self.perm = np.argsort(self.position)
        new_rows, new_cols = self.position[rows], self.position[cols]
        # the A.data index of each entry of P A P^T, in CSC order (A's index dtype holds nnz)
        self.source = np.lexsort((new_rows, new_cols)).astype(A.indices.dtype)
        self.new_indices = new_rows[self.source].astype(np.intc)
        self.new_indptr = np.concatenate(([0], np.cumsum(np.bincount(new_cols, minlength=n))))

    def matches(self, A) -> bool:
        return (A.format == self.format and A.shape == self.shape and np.array_equal(A.indptr, self.indptr)
                and np.array_equal(A.indices, self.indices))

    def permuted(self, A) -> sp.csc_matrix:
        """``P A P^T`` (CSC, canonical) for A of this pattern."""
        B = sp.csc_matrix((A.data[self.source], self.new_indices, self.new_indptr), shape=self.shape)
        B.has_canonical_format = True
        return B


_orderings: list[_SymmetricOrdering] = []


def _ordering_of(A) -> _SymmetricOrdering:
    """The cached ordering of A's pattern, computed and cached (LRU) on a miss."""
    for i, ordering in enumerate(_orderings):
        if ordering.matches(A):
            _orderings.insert(0, _orderings.pop(i))
            return ordering
    _orderings.insert(0, _SymmetricOrdering(A))
    del _orderings[_ORDERING_CACHE_SIZE:]
    return _orderings[0]


def _minimum_degree_position(rows: np.ndarray, cols: np.ndarray, n: int) -> np.ndarray:
    """New index of each row/column under SuperLU's MMD ordering of the pattern (rows, cols) + its transpose.

    The ordering depends on the pattern only, so it is taken from the symmetric-mode
    factorization of a matrix of that pattern that needs no pivoting: ``diag(rowsum(S) + 1) - S``
    with S > 0 on the off-diagonal pattern, symmetric and strictly diagonally dominant.
    """
    off = rows != cols
    r, c = np.concatenate((rows[off], cols[off])), np.concatenate((cols[off], rows[off]))
    S = sp.csc_matrix((np.ones(r.size), (r, c)), shape=(n, n))
    M = (sp.diags(np.asarray(S.sum(axis=1)).ravel() + 1.0) - S).tocsc()
    lu = spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    return lu.perm_c


def _accurate(A, solve) -> bool:
    """Relative residual of a solve with a fixed pseudo-random right-hand side."""
    b = np.random.default_rng(12345).standard_normal(A.shape[0])
    x = solve(b)
    if not np.all(np.isfinite(x)):
        return False
    r = A @ x - b
    scale = np.abs(A.data).max(initial=0.0) * np.linalg.norm(x) + np.linalg.norm(b)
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
