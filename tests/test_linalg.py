"""Inertia from factorize() against eigvalsh, the cached ordering, fallback, singular matrices, eigenpairs."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

import fe_surrogate.numerics.linalg as linalg
from fe_surrogate.numerics.linalg import SingularMatrixError, factorize, is_symmetric, lowest_eigenpairs


def random_symmetric_indefinite(n, seed, density=0.02, shift=0.0):
    rng = np.random.default_rng(seed)
    B = sp.random(n, n, density=density, random_state=rng)
    return (B + B.T + sp.diags(rng.normal(size=n) * 2.0 + shift)).tocsr()


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("shift", [-3.0, 0.0, 3.0])
def test_sparse_inertia_matches_eigvalsh(seed, shift):
    A = random_symmetric_indefinite(300, seed, shift=shift)
    fact = factorize(A)
    assert fact.method == "superlu-symmetric"
    expected = int(np.count_nonzero(np.linalg.eigvalsh(A.toarray()) < 0))
    assert fact.n_negative == expected
    b = np.random.default_rng(seed).normal(size=(300, 2))
    np.testing.assert_allclose(A @ fact.solve(b), b, atol=1e-8)


@pytest.mark.parametrize("seed", range(4))
def test_dense_inertia_matches_eigvalsh(seed):
    A = random_symmetric_indefinite(60, seed, density=0.2).toarray()
    fact = factorize(A)
    assert fact.method == "ldl"
    assert fact.n_negative == int(np.count_nonzero(np.linalg.eigvalsh(A) < 0))
    b = np.arange(60.0)
    np.testing.assert_allclose(A @ fact.solve(b), b, atol=1e-9)


def superlu_reference(A):
    """SuperLU in symmetric mode with the ordering recomputed (no cache): (n_negative, solve)."""
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    assert np.array_equal(lu.perm_r, lu.perm_c)
    return int(np.count_nonzero(lu.U.diagonal() < 0)), lu.solve


@pytest.mark.parametrize("seed", range(4))
def test_cached_ordering_matches_recomputed_ordering(seed):
    # several matrices of one pattern (as along a continuation path): the first computes the
    # ordering, the others reuse it; each must agree with an uncached factorization
    A = random_symmetric_indefinite(300, seed)
    rng = np.random.default_rng(seed)
    b = rng.normal(size=300)
    for step in range(3):
        M = ((1.0 + 0.3 * step) * A + sp.diags(0.5 * step * rng.normal(size=300))).tocsr()
        assert np.array_equal(M.indptr, A.indptr) and np.array_equal(M.indices, A.indices)
        fact = factorize(M, symmetric=True)
        ordering = linalg._orderings[0]
        n_neg, solve = superlu_reference(M)
        assert fact.method == "superlu-symmetric"
        assert fact.n_negative == n_neg == np.count_nonzero(np.linalg.eigvalsh(M.toarray()) < 0)
        # the same elimination up to round-off, amplified by the condition number
        x, x_ref = fact.solve(b), solve(b)
        assert np.linalg.norm(x - x_ref) <= 1e-13 * np.linalg.cond(M.toarray()) * np.linalg.norm(x_ref)
        if step:
            assert ordering is first_ordering
        first_ordering = ordering


def test_ordering_cache_follows_the_pattern():
    A1 = random_symmetric_indefinite(200, 10)
    A2 = random_symmetric_indefinite(200, 11)  # same size, other pattern
    assert A1.shape == A2.shape and not np.array_equal(A1.indices[:50], A2.indices[:50])
    b = np.linspace(-1.0, 1.0, 200)
    facts = {}
    for name, A in (("A1", A1), ("A2", A2), ("A1 again", A1)):
        facts[name] = (factorize(A, symmetric=True), linalg._orderings[0])
        np.testing.assert_allclose(A @ facts[name][0].solve(b), b, atol=1e-8)
        assert facts[name][0].n_negative == superlu_reference(A)[0]
    assert facts["A2"][1] is not facts["A1"][1] and facts["A1 again"][1] is facts["A1"][1]
    # the same pattern in the other format, and a non-canonical (COO, duplicated) input
    coo = A2.tocoo()
    dup = sp.coo_matrix((np.concatenate((coo.data / 2, coo.data / 2)), (np.tile(coo.row, 2), np.tile(coo.col, 2))),
                        shape=coo.shape)
    for M in (A2.tocsc(), dup):
        fact = factorize(M, symmetric=True)
        assert fact.n_negative == facts["A2"][0].n_negative
        np.testing.assert_allclose(fact.solve(b), facts["A2"][0].solve(b), rtol=1e-9, atol=1e-12)
    assert dup.data.size == 2 * coo.nnz  # the caller's matrix is left alone


def test_zero_pivot_with_cached_ordering_falls_back():
    # [[2, 1], [1, 2]] blocks cache an ordering; the same pattern with explicitly stored zero
    # diagonals meets a zero pivot in any order, so the pivoted LU must take over
    good = sp.kron(sp.eye(50), sp.csr_matrix([[2.0, 1.0], [1.0, 2.0]])).tocsr()
    assert factorize(good).method == "superlu-symmetric"
    bad = good.copy()
    bad.data[bad.data == 2.0] = 0.0
    assert bad.nnz == good.nnz
    fact = factorize(bad)
    assert linalg._orderings[0].matches(bad)
    assert fact.method == "superlu" and fact.n_negative is None
    b = np.linspace(-1.0, 1.0, 100)
    np.testing.assert_allclose(bad @ fact.solve(b), b, atol=1e-12)


def test_zero_diagonal_falls_back_to_pivoted_lu():
    # [[0, 1], [1, 0]] blocks: every unpivoted elimination order meets a zero pivot.
    A = sp.kron(sp.eye(50), sp.csr_matrix([[0.0, 1.0], [1.0, 0.0]])).tocsr()
    fact = factorize(A)
    assert fact.method == "superlu" and fact.n_negative is None
    b = np.linspace(-1.0, 1.0, 100)
    np.testing.assert_allclose(A @ fact.solve(b), b, atol=1e-12)


def test_nonsymmetric_has_no_inertia():
    A = sp.csr_matrix(np.array([[2.0, 1.0], [0.0, 3.0]]))
    assert not is_symmetric(A)
    fact = factorize(A)
    assert fact.n_negative is None
    np.testing.assert_allclose(fact.solve(np.array([3.0, 3.0])), [1.0, 1.0])


@pytest.mark.parametrize("as_sparse", [False, True])
def test_singular_matrix_raises(as_sparse):
    A = np.diag([1.0, 0.0, 2.0])
    with pytest.raises(SingularMatrixError):
        factorize(sp.csr_matrix(A) if as_sparse else A)


def test_bad_input_raises():
    with pytest.raises(ValueError, match="square"):
        factorize(np.ones((2, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        factorize(np.array([[1.0, np.nan], [np.nan, 1.0]]))


@pytest.mark.parametrize("shift, n_neg", [(1e-3, 4), (0.02, 18), (-1e-3, 0)])
def test_lowest_eigenpairs_sparse_indefinite(shift, n_neg):
    # FE-like stiff spectrum: a 1-D Laplacian (eigenvalues 2 - 2 cos(k pi/401)) shifted down
    # so that a few eigenvalues are negative, plus a small random symmetric perturbation.
    n = 400
    lap = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    B = sp.random(n, n, density=0.01, random_state=np.random.default_rng(3))
    A = (lap - shift * sp.eye(n) + 1e-6 * (B + B.T)).tocsr()
    exact = np.linalg.eigvalsh(A.toarray())
    fact = factorize(A)
    assert fact.n_negative == n_neg == np.count_nonzero(exact < 0)
    vals, vecs = lowest_eigenpairs(A, 4, factorization=fact)
    np.testing.assert_allclose(vals, exact[:4], rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(vecs, axis=0), 1.0, rtol=1e-10)
    np.testing.assert_allclose(A @ vecs, vecs * vals, atol=1e-7)


def test_lowest_eigenpairs_dense():
    A = np.diag([3.0, -1.0, 2.0, -5.0])
    vals, vecs = lowest_eigenpairs(A, 2)
    np.testing.assert_allclose(vals, [-5.0, -1.0])
    np.testing.assert_allclose(np.abs(vecs[3, 0]), 1.0)


def test_lowest_eigenpairs_finds_far_negative_eigenvalue():
    # One eigenvalue near -0.5, while ~60 positive ones lie closer to 0: the inertia
    # certificate must make the shift-invert search widen until it has all negatives.
    n = 400
    lap = sp.diags([-np.ones(n - 1), 2 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1]).tolil()
    lap[0, 0] = -0.5
    A = lap.tocsr()
    exact = np.linalg.eigvalsh(A.toarray())
    assert np.count_nonzero(np.abs(exact) < abs(exact[0])) > 40
    vals, _ = lowest_eigenpairs(A, 3)
    np.testing.assert_allclose(vals, exact[:3], rtol=1e-8)
