"""Bifurcation points: detection, pinpointing, classification, and branch switching.

Pitchfork problem (gradient of a potential, so dR/dz is symmetric), unknowns (x_1..x_n, y):

    V = sum_i [ (c_i + y - lam) x_i^2/2 + x_i^4/4 ] + kappa/2 sum_{i<j} x_i^2 x_j^2 + y^2/2 - y sin(lam)

Trivial branch: x = 0, y = sin(lam) (curved, so predictors are not exact); dR/dx_i = c_i + sin(lam) - lam
there, so pitchforks lie exactly where lam - sin(lam) = c_i. Branch k: x_k^2 = 2 (lam - sin(lam) - c_k),
y = sin(lam) - x_k^2/2, all other x_i = 0.
"""

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import brentq

from fe_surrogate.continuation import ContinuationOptions, continuation, switch_branch

C = np.array([0.2, 0.6, 1.2])


class Pitchforks:
    def __init__(self, n=120, kappa=0.3):
        self.c = np.concatenate([C, 20.0 + np.arange(n - C.size)])  # the rest never bifurcate here
        self.kappa = kappa
        self.n = n

    def residual(self, z, lam):
        return self.linearize(z, lam)[0]

    def linearize(self, z, lam):
        x, y = z[:-1], z[-1]
        x2 = x**2
        others = x2.sum() - x2
        R = np.append((self.c + y - lam) * x + x**3 + self.kappa * x * others, y - np.sin(lam) + 0.5 * x2.sum())
        diag = np.append(self.c + y - lam + 3 * x2 + self.kappa * others, 1.0)
        J = sp.diags(diag).tolil()
        nz = np.flatnonzero(x)
        for i in nz:
            J[i, self.n] = J[self.n, i] = x[i]
            for j in nz:
                if j != i:
                    J[i, j] = 2 * self.kappa * x[i] * x[j]
        R_lam = np.append(-x, -np.cos(lam))
        return R, J.tocsr(), R_lam


BP_LAM = np.array([brentq(lambda l, c=c: l - np.sin(l) - c, 0.0, 5.0) for c in C])


@pytest.fixture(scope="module")
def trivial_branch():
    problem = Pitchforks()
    opts = ContinuationOptions(ds=0.1, ds_max=0.25, lam_max=2.6)
    return problem, continuation(problem, np.zeros(problem.n + 1), 0.0, opts)


def test_pitchforks_detected_pinpointed_classified(trivial_branch):
    _, branch = trivial_branch
    assert branch.stop_reason == "lam_max"
    bps = branch.points("bp")
    assert len(bps) == 3 and len(branch.special_points) == 3
    for k, bp in enumerate(bps):
        assert bp.converged
        assert abs(bp.lam - BP_LAM[k]) < 1e-8 * BP_LAM[k]
        assert (bp.n_negative_before, bp.n_negative_after) == (k, k + 1)
        assert branch.lam[bp.index - 1] < bp.lam < branch.lam[bp.index]
        assert bp.bracket_lam == (branch.lam[bp.index - 1], branch.lam[bp.index])
        assert abs(bp.test_value) < 1e-8
        phi = np.zeros(branch.x.shape[1])
        phi[k] = 1.0
        assert abs(abs(bp.null_vector @ phi) - 1.0) < 1e-10
    np.testing.assert_array_equal(branch.n_negative, np.searchsorted(BP_LAM, branch.lam))
    np.testing.assert_allclose(branch.x[:, -1], np.sin(branch.lam), atol=1e-10)


@pytest.mark.parametrize("k", [0, 1])
@pytest.mark.parametrize("chord", [False, True])
def test_switching_gives_both_pitchfork_branches(trivial_branch, k, chord):
    problem, branch = trivial_branch
    bp = branch.points("bp")[k]
    opts = ContinuationOptions(ds=0.05, ds_max=0.2, lam_max=2.6, max_steps=60, chord=chord)
    signs = []
    for new in switch_branch(problem, bp, opts):
        assert new.stop_reason == "lam_max"
        xk, lam, y = new.x[1:, k], new.lam[1:], new.x[1:, -1]
        exact = np.sqrt(2 * (lam - np.sin(lam) - C[k]))
        np.testing.assert_allclose(np.abs(xk), exact, atol=1e-9)
        np.testing.assert_allclose(y, np.sin(lam) - xk**2 / 2, atol=1e-9)
        others = np.delete(new.x[1:, :-1], k, axis=1)
        assert np.abs(others).max() < 1e-9
        assert np.all(np.abs(xk[2:]) > 0.05)  # not the old (trivial) branch
        assert np.all(lam > bp.lam)  # supercritical
        signs.append(np.sign(xk[-1]))
    assert sorted(signs) == [-1.0, 1.0]


class Transcritical:
    """V = -lam u^2/2 + u^3/3 + (v - u^2)^2/2: branches (u, v) = (0, 0) and (lam, lam^2), bp at lam = 0."""

    def residual(self, z, lam):
        return self.linearize(z, lam)[0]

    def linearize(self, z, lam):
        u, v = z
        R = np.array([-lam * u + u**2 - 2 * u * (v - u**2), v - u**2])
        J = np.array([[-lam + 2 * u - 2 * v + 6 * u**2, -2 * u], [-2 * u, 1.0]])
        return R, J, np.array([-u, 0.0])


def test_transcritical_detection_and_switching():
    problem = Transcritical()
    opts = ContinuationOptions(ds=0.07, ds_max=0.1, lam_min=-0.8, lam_max=0.8)
    branch = continuation(problem, np.zeros(2), -0.8, opts)
    (bp,) = branch.special_points
    assert bp.kind == "bp" and abs(bp.lam) < 1e-10 and (bp.n_negative_before, bp.n_negative_after) == (0, 1)
    halves = switch_branch(problem, bp, opts, ds=0.05)
    ends = []
    for new in halves:
        u, v, lam = new.x[:, 0], new.x[:, 1], new.lam
        np.testing.assert_allclose(u, lam, atol=1e-9)
        np.testing.assert_allclose(v, lam**2, atol=1e-9)
        assert np.all(np.abs(u[1:]) > 0.01)  # off the trivial branch
        ends.append(new.lam[-1])
        assert new.stop_reason in ("lam_min", "lam_max")
    assert sorted(ends) == [-0.8, 0.8]
    # stability exchange: the new branch is stable for lam > 0 (J_uu = lam there)
    up = halves[0] if halves[0].lam[-1] > 0 else halves[1]
    assert np.all(up.stable[1:])


def test_chord_corrector_does_not_move_the_pitchforks(trivial_branch):
    problem, newton_only = trivial_branch  # full Newton (the default)
    branch = continuation(problem, np.zeros(problem.n + 1), 0.0,
                          ContinuationOptions(ds=0.1, ds_max=0.25, lam_max=2.6, chord=True))
    on, off = branch.points("bp"), newton_only.points("bp")
    assert len(on) == len(off) == 3
    for a, b in zip(on, off):
        assert abs(a.lam - b.lam) < 1e-10 * b.lam
        assert (a.n_negative_before, a.n_negative_after) == (b.n_negative_before, b.n_negative_after)
    np.testing.assert_array_equal(branch.n_negative[[0, -1]], newton_only.n_negative[[0, -1]])
    # the chord corrector needed no refactorization on most steps (iterations counts them)
    assert np.mean(branch.newton_iterations[1:] == 0) > 0.5
    assert newton_only.newton_iterations[1:].min() >= 1


@pytest.mark.parametrize("policy", ["stability", "none"])
def test_only_the_requested_points_are_pinpointed(trivial_branch, policy):
    """pinpoint="stability": only the pitchfork where the trivial branch loses stability (0 -> 1)
    is pinpointed; the others are detected, bracketed by their step and recorded at its end.
    The traced points themselves do not depend on the policy."""
    problem, full = trivial_branch
    branch = continuation(problem, np.zeros(problem.n + 1), 0.0,
                          ContinuationOptions(ds=0.1, ds_max=0.25, lam_max=2.6, pinpoint=policy))
    np.testing.assert_array_equal(branch.lam, full.lam)
    np.testing.assert_array_equal(branch.n_negative, full.n_negative)
    bps = branch.points("bp")
    assert len(bps) == 3
    for k, (bp, ref) in enumerate(zip(bps, full.points("bp"))):
        assert (bp.n_negative_before, bp.n_negative_after) == (k, k + 1) and bp.index == ref.index
        assert bp.bracket_lam == ref.bracket_lam
        if policy == "stability" and k == 0:
            assert bp.pinpointed and bp.converged and abs(bp.lam - BP_LAM[0]) < 1e-8 * BP_LAM[0]
            continue
        assert not bp.pinpointed and not bp.converged and bp.null_vector is None
        assert bp.lam == branch.lam[bp.index] and bp.s == branch.s[bp.index]
        assert branch.lam[bp.index - 1] < BP_LAM[k] < bp.lam
        assert bp.precision == pytest.approx(branch.s[bp.index] - branch.s[bp.index - 1], rel=1e-12)
    with pytest.raises(ValueError, match="pinpoint"):
        ContinuationOptions(pinpoint="some")
