"""Folds (limit points): location, bracketing, kind, stability; Bratu convergence to lam_c."""

import numpy as np
import pytest

from toy_problems import Bratu

from fe_surrogate.continuation import ContinuationOptions, continuation

BRATU_LAM_C = 3.513830719125162  # fold of u'' + lam e^u = 0, u(0) = u(1) = 0


class ParabolaFold:
    """R = x^2 + lam: a fold at (0, 0); dR/dx = 2x, so n_negative is 1 for x < 0, 0 for x > 0."""

    def residual(self, x, lam):
        return x**2 + lam

    def linearize(self, x, lam):
        return x**2 + lam, np.array([[2 * x[0]]]), np.array([1.0])




def test_parabola_fold_located_bracketed_classified():
    opts = ContinuationOptions(ds=0.1, ds_max=0.3, lam_min=-1.0)
    branch = continuation(ParabolaFold(), np.array([-1.0]), -1.0, opts)
    assert branch.stop_reason == "lam_min"
    folds = branch.points("fold")
    assert len(folds) == 1 and len(branch.special_points) == 1
    fold = folds[0]
    assert fold.converged and fold.kind == "fold"
    assert abs(fold.lam) < 1e-14          # lam error ~ (arclength error)^2
    assert abs(fold.x[0]) < 1e-9
    lo, hi = fold.bracket_s
    assert lo < fold.s < hi and hi - lo > 0 and fold.precision < 1e-9 * (hi - lo) * 10
    assert branch.s[fold.index - 1] == lo and branch.s[fold.index] == hi
    assert (fold.n_negative_before, fold.n_negative_after) == (1, 0)
    np.testing.assert_allclose(np.abs(fold.null_vector), [1.0])
    assert abs(fold.tangent[-1]) < 1e-9
    # stability column: the x < 0 half is unstable, the x > 0 half stable
    np.testing.assert_array_equal(branch.stable, branch.x[:, 0] > 0)
    # the branch ends exactly on lam_min on the other leg
    assert branch.lam[-1] == -1.0 and branch.x[-1, 0] == pytest.approx(1.0, abs=1e-10)
    np.testing.assert_allclose(branch.x[:, 0] ** 2 + branch.lam, 0.0, atol=1e-10)


def bratu_fold(n):
    opts = ContinuationOptions(ds=0.3, ds_max=0.6, lam_min=1.0, max_steps=200)
    branch = continuation(Bratu(n), np.zeros(n), 1.0, opts)
    assert branch.stop_reason == "lam_min"
    (fold,) = branch.special_points
    assert fold.kind == "fold" and fold.converged
    assert (fold.n_negative_before, fold.n_negative_after) == (0, 1)
    assert np.all(branch.lam <= fold.lam + 1e-14)  # the fold is the maximum of lam
    assert min(fold.bracket_lam) < fold.lam and fold.bracket_s[0] < fold.s < fold.bracket_s[1]
    return fold, branch


def test_stop_at_fold_ends_the_branch_at_the_first_reversal_of_lam():
    """lam rises from -1 to the fold at 0 and then falls: the branch ends at the first falling step."""
    opts = ContinuationOptions(ds=0.1, ds_max=0.3, lam_min=-1.0, detect=False, stop_at_fold=True)
    branch = continuation(ParabolaFold(), np.array([-1.0]), -1.0, opts)
    assert branch.stop_reason == "fold"
    dlam = np.diff(branch.lam)
    assert np.all(dlam[:-1] > 0) and dlam[-1] < 0  # the point past the fold is the last
    assert branch.lam[-2] <= 0.0 and branch.x[-1][0] > 0.0
    free = continuation(ParabolaFold(), np.array([-1.0]), -1.0, ContinuationOptions(ds=0.1, ds_max=0.3, lam_min=-1.0,
                                                                                   detect=False))
    assert free.stop_reason == "lam_min" and len(free) > len(branch)


def test_bratu_fold_converges_to_continuous_value():
    (f1, b1), (f2, _) = bratu_fold(63), bratu_fold(127)
    e1, e2 = f1.lam - BRATU_LAM_C, f2.lam - BRATU_LAM_C
    assert abs(e1) < 1e-3 and abs(e2) < abs(e1) / 3.5  # O(h^2): error ratio ~4
    richardson = (4 * f2.lam - f1.lam) / 3
    assert abs(richardson - BRATU_LAM_C) < 1e-6
    # the fold's null vector is the positive sine-like mode, tangent lam-part ~ 0
    phi = f1.null_vector * np.sign(f1.null_vector.sum())
    assert np.all(phi > 0) and abs(f1.tangent[-1]) < 1e-8
    assert "u_max" in b1.monitor and b1.monitor["u_max"][0] == pytest.approx(0.1405, abs=2e-3)
    # the continuous fold has max u = 1.1868... (u(1/2) at lam_c); discretisation error O(h^2)
    assert f1.x.max() == pytest.approx(1.18684, abs=2e-3)


def _counting_factorizations(monkeypatch):
    import fe_surrogate.numerics.linalg as linalg

    count = {"n": 0}
    original = linalg._factorize_sparse

    def counted(A, symmetric):
        count["n"] += 1
        return original(A, symmetric)

    monkeypatch.setattr(linalg, "_factorize_sparse", counted)
    return count


def test_chord_corrector_finds_the_same_fold_with_fewer_factorizations(monkeypatch):
    count = _counting_factorizations(monkeypatch)
    results = {}
    for chord in (False, True):
        count["n"] = 0
        opts = ContinuationOptions(ds=0.3, ds_max=0.6, lam_min=1.0, max_steps=200, chord=chord)
        branch = continuation(Bratu(63), np.zeros(63), 1.0, opts)
        (fold,) = branch.special_points
        results[chord] = (fold, branch, count["n"])
    (f_off, b_off, n_off), (f_on, b_on, n_on) = results[False], results[True]
    assert f_on.kind == "fold" and f_on.converged and b_on.stop_reason == "lam_min"
    assert abs(f_on.lam - f_off.lam) < 1e-12 * f_off.lam
    np.testing.assert_allclose(f_on.x, f_off.x, rtol=0, atol=1e-9)
    assert (f_on.n_negative_before, f_on.n_negative_after) == (0, 1)
    # every chord-corrected point is an equilibrium to the corrector tolerance
    residuals = [np.linalg.norm(Bratu(63).residual(x, lam)) for x, lam in zip(b_on.x, b_on.lam)]
    assert max(residuals) < 1e-9
    assert n_on < 0.6 * n_off, (n_on, n_off)
