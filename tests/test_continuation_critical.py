"""Critical-point continuation on analytic two-parameter toys with known loci and cusps.

Pitchfork toy (Z2: S(a, p, q, r) = (a, q, p, -r); m = (p + q)/sqrt2 and a are
symmetric, b = (p - q)/sqrt2 and r antisymmetric):

    E = a^2/2 + a^4/4 - lam a + (m - a)^2/2 + c(a, eta) b^2/2 + b^4/4 + (2 + a^2) r^2/2,
    c(a, eta) = (a - 2)^2 - 1 + eta.

Symmetric states: b = r = 0, m = a, lam = a + a^3. Pitchforks where c = 0:
eta = 1 - (a - 2)^2, a in [1, 3]. At eta = 0: B1 at a = 1 (lam = 2) and B2 at
a = 3 (lam = 30); they meet at the cusp eta = 1, a = 2, lam = 10.

Fold toy: E = x1^4/4 - (1 - eta) x1^2/2 - lam x1 + x2^2/2 + x1^2 x2/2.
Equilibria: x2 = -x1^2/2, lam = x1^3/2 - (1 - eta) x1. Folds: eta = 1 - 1.5 x1^2,
lam = -x1^3; cusp at eta = 1, lam = 0.
"""

import numpy as np
import pytest

from fe_surrogate.continuation import ContinuationOptions, continuation
from fe_surrogate.continuation.critical import (CriticalOptions, FixedParameter, critical_locus, fold_system,
                                                mirror_bases, pitchfork_system)

R2 = np.sqrt(0.5)
Q = np.array([[1, 0, 0, 0], [0, R2, R2, 0], [0, R2, -R2, 0], [0, 0, 0, 1]])  # (a, m, b, r) = Q (a, p, q, r)


class PitchforkToy:
    def mirror(self, x):
        return np.array([x[0], x[2], x[1], -x[3]])

    def linearize(self, x, lam, eta):
        a, m, b, r = Q @ x
        c = (a - 2) ** 2 - 1 + eta
        grad = np.array([a + a**3 - lam - (m - a) + (a - 2) * b**2 + a * r**2, m - a, c * b + b**3,
                         (2 + a**2) * r])
        H = np.array([[2 + 3 * a**2 + b**2 + r**2, -1, 2 * (a - 2) * b, 2 * a * r],
                      [-1, 1, 0, 0],
                      [2 * (a - 2) * b, 0, c + 3 * b**2, 0],
                      [2 * a * r, 0, 0, 2 + a**2]])
        return Q.T @ grad, Q.T @ H @ Q, Q.T @ np.array([-1.0, 0, 0, 0])

    def monitor(self, x, lam, eta):
        return {"a": float((Q @ x)[0])}


class FoldToy:
    def linearize(self, x, lam, eta):
        x1, x2 = x
        R = np.array([x1**3 - (1 - eta) * x1 - lam + x1 * x2, x2 + 0.5 * x1**2])
        J = np.array([[3 * x1**2 - (1 - eta) + x2, x1], [x1, 1.0]])
        return R, J, np.array([-1.0, 0.0])


def plain_options(**kw):
    return ContinuationOptions(ds=0.05, ds_max=0.2, pinpoint_tol=1e-12, **kw)


def baseline_b1():
    branch = continuation(FixedParameter(PitchforkToy(), 0.0, symmetric=True), np.zeros(4), 0.0,
                          plain_options(lam_max=5.0))
    (bp,) = branch.points("bp")
    return bp


def test_mirror_bases_are_orthonormal_and_split_the_space():
    B_s, B_a = mirror_bases(PitchforkToy().mirror, 4)
    B = np.hstack([B_s.toarray(), B_a.toarray()])
    assert B_s.shape == (4, 2) and B_a.shape == (4, 2)
    np.testing.assert_allclose(B.T @ B, np.eye(4), atol=1e-15)
    S = np.array([PitchforkToy().mirror(e) for e in np.eye(4)]).T
    np.testing.assert_allclose(S @ B_s.toarray(), B_s.toarray(), atol=1e-15)
    np.testing.assert_allclose(S @ B_a.toarray(), -B_a.toarray(), atol=1e-15)


@pytest.mark.parametrize("mirror, match", [
    (lambda x: 2.0 * x, "signed permutation"),
    (lambda x: np.array([x[1], x[2], x[0], x[3]]), "involution"),
    (lambda x: np.array([x[0], x[1], x[2], -x[3]]) * (1.0 + (x[0] != 1.0)), "not linear"),  # exact on the probe
])
def test_mirror_bases_reject_other_operators(mirror, match):
    with pytest.raises(ValueError, match=match):
        mirror_bases(mirror, 4)


def test_plain_continuation_finds_baseline_b1():
    bp = baseline_b1()
    assert bp.lam == pytest.approx(2.0, abs=1e-8)
    assert bp.bracket_lam[0] < 2.0 < bp.bracket_lam[1]


def test_extended_jacobian_matches_finite_differences_of_the_residual():
    system, y0 = pitchfork_system(PitchforkToy(), baseline_b1(), 0.0)
    rng = np.random.default_rng(1)
    y = y0 + 0.1 * rng.standard_normal(y0.size)
    eta = 0.3
    G, jac, G_eta = system.linearize(y, eta)
    h = 1e-6
    for d in rng.standard_normal((3, y.size)):
        fd = (system.residual(y + h * d, eta) - system.residual(y - h * d, eta)) / (2 * h)
        np.testing.assert_allclose(jac @ d, fd, rtol=0, atol=1e-8 * np.abs(fd).max())
    fd_eta = (system.residual(y, eta + h) - system.residual(y, eta - h)) / (2 * h)
    np.testing.assert_allclose(G_eta, fd_eta, rtol=0, atol=1e-8)
    np.testing.assert_allclose(G, system.residual(y, eta), rtol=0, atol=1e-15)


def test_werner_spence_is_regular_where_the_fold_system_is_singular():
    bp = baseline_b1()
    system, y0 = pitchfork_system(PitchforkToy(), bp, 0.0)
    s_ws = np.linalg.svd(system.linearize(y0, 0.0)[1].toarray(), compute_uv=False)
    fold_like = fold_system(PitchforkToy(), _as_fold(bp), 0.0)[0]
    y_full = fold_like.pack(bp.x, bp.null_vector / np.linalg.norm(bp.null_vector), bp.lam)
    s_ms = np.linalg.svd(fold_like.linearize(y_full, 0.0)[1].toarray(), compute_uv=False)
    assert s_ws[-1] / s_ws[0] > 1e-3
    assert s_ms[-1] / s_ms[0] < 1e-8


def _as_fold(bp):
    from dataclasses import replace
    return replace(bp, kind="fold")


def test_pitchfork_locus_and_cusp():
    bp = baseline_b1()
    system, y0 = pitchfork_system(PitchforkToy(), bp, 0.0)
    locus = critical_locus(system, y0, 0.0, ContinuationOptions(ds=0.05, ds_max=0.5, lam_min=0.0,
                                                                 pinpoint_tol=1e-12))
    # passes through the eta = 0 critical point of plain continuation
    assert locus.monitor["lam"][0] == pytest.approx(bp.lam, abs=1e-10)
    # every sample on the closed-form locus eta = 1 - (a - 2)^2, lam = a + a^3, in Fix(S)
    a = locus.monitor["a"]
    np.testing.assert_allclose(locus.lam, 1 - (a - 2) ** 2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(locus.monitor["lam"], a + a**3, rtol=0, atol=1e-9)
    for y in locus.x:
        x, phi, _ = system.unpack(y)
        np.testing.assert_allclose(PitchforkToy().mirror(x), x, atol=1e-14)
        np.testing.assert_allclose(PitchforkToy().mirror(phi), -phi, atol=1e-14)
    # the cusp: a fold of the locus in eta, bracketed
    (cusp,) = locus.points("fold")
    assert cusp.converged
    assert cusp.lam == pytest.approx(1.0, abs=1e-9)
    assert system.unpack(cusp.x)[2] == pytest.approx(10.0, abs=1e-5)
    lo, hi = sorted(cusp.bracket_s)
    assert lo <= cusp.s <= hi
    i = cusp.index
    assert locus.monitor["a"][i - 1] < 2.0 < locus.monitor["a"][i]
    # past the cusp it is the locus of B2 and ends on the baseline B2 (eta = 0, lam = 30)
    assert locus.stop_reason == "lam_min"
    assert locus.lam[-1] == 0.0
    assert locus.monitor["lam"][-1] == pytest.approx(30.0, abs=1e-8)


def test_fold_locus_and_cusp():
    toy = FoldToy()
    branch = continuation(FixedParameter(toy, 0.0), np.array([-2.0, -2.0]), -2.0,
                          plain_options(lam_max=3.0, max_steps=200))
    fold = branch.points("fold")[0]
    x1 = -np.sqrt(2 / 3)
    assert fold.lam == pytest.approx(-x1**3, abs=1e-8)
    system, y0 = fold_system(toy, fold, 0.0)
    locus = critical_locus(system, y0, 0.0, ContinuationOptions(ds=0.05, ds_max=0.2, lam_min=0.0,
                                                                 pinpoint_tol=1e-12))
    x1 = np.array([system.unpack(y)[0][0] for y in locus.x])
    np.testing.assert_allclose(locus.lam, 1 - 1.5 * x1**2, rtol=0, atol=1e-9)
    np.testing.assert_allclose(locus.monitor["lam"], -x1**3, rtol=0, atol=1e-9)
    (cusp,) = locus.points("fold")
    assert cusp.lam == pytest.approx(1.0, abs=1e-9)
    assert system.unpack(cusp.x)[2] == pytest.approx(0.0, abs=1e-5)
    assert locus.monitor["lam"][-1] == pytest.approx(x1[0] ** 3, abs=1e-8)


def test_bad_starts_are_rejected():
    bp = baseline_b1()
    with pytest.raises(ValueError, match="antisymmetric"):
        from dataclasses import replace
        pitchfork_system(PitchforkToy(), replace(bp, null_vector=np.array([1.0, 0, 0, 0])), 0.0)
    with pytest.raises(ValueError, match="mirror"):
        pitchfork_system(FoldToy(), bp, 0.0)
    with pytest.raises(ValueError, match="'fold'"):
        fold_system(PitchforkToy(), bp, 0.0)
    with pytest.raises(ValueError, match="fd_step"):
        CriticalOptions(fd_step=0.1)
