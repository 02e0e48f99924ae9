"""Stress tests of the continuation engine through its public API on analytic toys (issue 7):
starting exactly at a bifurcation point, steps far too large and too small, Newton failure
recovery (EvaluationError regions), reversal of a traced path, and no silent branch jumping."""

import numpy as np
import pytest

from fe_surrogate.continuation import ContinuationOptions, SingularStartError, continuation, switch_branch
from fe_surrogate.numerics.newton import EvaluationError, NewtonOptions, newton
from test_continuation_bifurcation import BP_LAM, Pitchforks


class Fold:
    """R(x, lam) = x^2 + lam - 1 (1 unknown): folds at lam = 1, x = 0; the branch is a parabola."""

    def residual(self, x, lam):
        return np.array([x[0] ** 2 + lam - 1.0])

    def linearize(self, x, lam):
        return self.residual(x, lam), np.array([[2.0 * x[0]]]), np.array([1.0])


class Forbidden(Fold):
    """Fold whose residual cannot be evaluated for x in (lo, hi) (e.g. inverted elements)."""

    def __init__(self, lo, hi):
        self.lo, self.hi = lo, hi

    def residual(self, x, lam):
        if self.lo < x[0] < self.hi:
            raise EvaluationError(f"undefined at x = {x[0]}")
        return super().residual(x, lam)

    def linearize(self, x, lam):
        self.residual(x, lam)
        return super().linearize(x, lam)


def _step_angles_deg(branch):
    """Angles between consecutive secants in (x, lam) (unit weights, theta = 1)."""
    z = np.column_stack([branch.x, branch.lam])
    d = np.diff(z, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    return np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1.0, 1.0)))


@pytest.mark.timeout(30)
def test_fold_is_passed_with_huge_steps_without_jumping():
    """ds_max of 10 on a parabola of curvature 2: the step-angle guard cuts back, the branch
    stays on x^2 = 1 - lam through the fold and no secant turns by more than the guard."""
    opts = ContinuationOptions(ds=5.0, ds_max=10.0, lam_min=-3.0, max_steps=200)
    branch = continuation(Fold(), np.array([-2.0]), -3.0, opts)
    assert branch.stop_reason == "lam_min"
    np.testing.assert_allclose(branch.x[:, 0] ** 2, 1.0 - branch.lam, atol=1e-9)
    assert branch.x[0, 0] < 0 < branch.x[-1, 0] and len(branch.points("fold")) == 1
    assert _step_angles_deg(branch).max() <= opts.max_step_angle_deg + 1e-9


@pytest.mark.timeout(30)
def test_tiny_steps_end_at_max_steps_not_in_a_loop():
    opts = ContinuationOptions(ds=1e-9, ds_min=1e-10, ds_max=1e-9, max_steps=50, lam_min=-3.0)
    branch = continuation(Fold(), np.array([-2.0]), -3.0, opts)
    assert branch.stop_reason == "max_steps" and len(branch) == 51
    assert np.all(np.diff(branch.lam) > 0) and branch.lam[-1] - branch.lam[0] < 1e-7


@pytest.mark.parametrize("kwargs", [dict(ds=0.0), dict(ds=1.0, ds_max=0.5), dict(ds=1e-9, ds_min=1e-8),
                                    dict(ds=np.inf), dict(ds=np.nan), dict(max_steps=0), dict(lam_min=1.0, lam_max=1.0)])
def test_meaningless_step_options_raise(kwargs):
    with pytest.raises(ValueError):
        ContinuationOptions(**kwargs)


@pytest.mark.timeout(30)
def test_an_unevaluable_region_ends_the_branch_with_a_clear_reason():
    """x in (-0.5, 0.5) cannot be evaluated: the corrector's failures cut the step back to ds_min
    and the branch stops before the region (no infinite loop, no point inside it)."""
    opts = ContinuationOptions(ds=0.2, ds_max=0.2, ds_min=1e-6, lam_min=-3.0, max_steps=500)
    branch = continuation(Forbidden(-0.5, 0.5), np.array([-2.0]), -3.0, opts)
    assert "ds_min" in branch.stop_reason
    assert np.all(branch.x[:, 0] <= -0.5) and branch.x[-1, 0] > -0.6
    np.testing.assert_allclose(branch.x[:, 0] ** 2, 1.0 - branch.lam, atol=1e-9)


def test_newton_recovers_from_an_unevaluable_trial_by_cutting_back():
    """Newton from x0 = 3 on x^2 = 4 - its full first step lands in (-1, 1.9): cut back, converges to 2."""
    def fun(x):
        if -1.0 < x[0] < 1.9:
            raise EvaluationError("undefined")
        return np.array([x[0] ** 2 - 4.0]), np.array([[2.0 * x[0]]])

    result = newton(fun, np.array([12.0]), NewtonOptions(max_backtracks=8))
    assert result.converged and result.x[0] == pytest.approx(2.0, rel=1e-12)
    failed = newton(fun, np.array([0.0]) + 1.0, NewtonOptions(max_iter=3))  # x0 itself unevaluable
    assert not failed.converged and failed.message


@pytest.mark.timeout(30)
def test_reversed_trace_retraces_the_same_points():
    opts = ContinuationOptions(ds=0.3, ds_max=0.3, lam_min=-3.0, lam_max=0.9, targets=(-2.0, 0.0))
    forward = continuation(Fold(), np.array([-2.0]), -3.0, opts)
    back = continuation(Fold(), forward.x[-1], forward.lam[-1], ContinuationOptions(
        ds=-0.3, ds_max=0.3, lam_min=-3.0, lam_max=0.9, targets=(-2.0, 0.0)))
    assert forward.stop_reason == "lam_max" and back.stop_reason == "lam_min"
    for target in (-2.0, 0.0):
        f = forward.x[forward.lam == target, 0]
        b = back.x[back.lam == target, 0]
        np.testing.assert_allclose(b, f, atol=1e-10)
    flipped = forward.reversed()
    assert flipped.lam[0] == forward.lam[-1] and np.all(np.diff(flipped.s) > 0)


def _at_first_bp(n=10):
    """The trivial equilibrium exactly at the first pitchfork (dR/dx exactly singular there)."""
    problem = Pitchforks(n=n)
    lam = float(BP_LAM[0])
    x0 = np.zeros(n + 1)
    x0[-1] = np.sin(lam)
    assert np.linalg.norm(problem.residual(x0, lam)) == 0.0
    return problem, x0, lam


@pytest.mark.timeout(30)
def test_a_start_exactly_at_a_bifurcation_point_fails_clearly():
    problem, x0, lam = _at_first_bp()
    with pytest.raises(SingularStartError, match=rf"bifurcation point .* at lam = {lam:.8f}.*switch_branch") as info:
        continuation(problem, x0, lam, ContinuationOptions(ds=0.1, lam_max=2.6))
    assert info.value.lam == lam


@pytest.mark.timeout(30)
@pytest.mark.parametrize("branch_name", ["trivial", "bifurcated"])
def test_a_start_at_a_bifurcation_point_follows_the_branch_of_the_given_direction(branch_name):
    """From the bp, direction (0, cos lam, 1) (the trivial branch's tangent) stays on x = 0,
    y = sin(lam); direction (e_0, 0) (the critical mode) follows x_0^2 = 2 (lam - sin lam - c_0)."""
    problem, x0, lam = _at_first_bp()
    direction = np.zeros(12)
    if branch_name == "trivial":
        direction[10:] = np.cos(lam), 1.0
    else:
        direction[0] = 1.0
    opts = ContinuationOptions(ds=0.05, ds_max=0.2, lam_max=2.0, lam_min=0.0)
    branch = continuation(problem, x0, lam, opts, direction=direction)
    assert branch.stop_reason == "lam_max" and branch.n_negative[0] == -1  # the bp's inertia is unknown
    lam_b, x = branch.lam[1:], branch.x[1:]
    if branch_name == "trivial":
        np.testing.assert_allclose(x[:, :10], 0.0, atol=1e-12)
        np.testing.assert_allclose(x[:, 10], np.sin(lam_b), atol=1e-10)
        assert np.all(branch.n_negative[1:] == np.searchsorted(BP_LAM, lam_b))
    else:
        np.testing.assert_allclose(x[:, 0], np.sqrt(2.0 * (lam_b - np.sin(lam_b) - problem.c[0])), atol=1e-8)
        assert np.abs(x[:, 1:10]).max() < 1e-10 and branch.n_negative[1] == 0  # supercritical: stable
    assert _step_angles_deg(branch)[1:].max() <= opts.max_step_angle_deg + 1e-9


def test_a_direction_only_orients_a_regular_start():
    """Away from critical points the direction only chooses the sign of the (unique) tangent:
    (1, -1) at x = -sqrt(3), lam = -2 points down the parabola although ds > 0."""
    opts = ContinuationOptions(ds=0.3, ds_max=0.3, lam_min=-3.0, lam_max=0.9)
    x0 = np.array([-np.sqrt(3.0)])
    down = continuation(Fold(), x0, -2.0, opts, direction=np.array([1.0, -1.0]))
    up = continuation(Fold(), x0, -2.0, opts)
    assert down.stop_reason == "lam_min" and np.all(np.diff(down.lam) < 0) and down.x[-1, 0] == pytest.approx(-2.0)
    assert up.stop_reason == "lam_max" and np.all(np.diff(up.lam) > 0)
    assert down.n_negative[0] == up.n_negative[0] == 1  # dR/dx = 2 x < 0 on this half


@pytest.mark.timeout(60)
def test_switching_at_a_bp_gives_two_mirror_sheets_and_no_jumps():
    """Both half-branches off the first pitchfork: x_0 = +-sqrt(2 (lam - sin lam - c_0)) exactly,
    opposite signs, continuous (secant angles bounded) and with equal energies."""
    problem = Pitchforks(n=10)
    trivial = continuation(problem, np.zeros(11), 0.0, ContinuationOptions(ds=0.1, ds_max=0.25, lam_max=1.3))
    bp = trivial.points("bp")[0]
    opts = ContinuationOptions(ds=0.05, ds_max=0.2, lam_max=2.0, lam_min=0.0, detect=False)
    a, b = switch_branch(problem, bp, opts)
    for branch, sign in ((a, np.sign(a.x[-1, 0])), (b, -np.sign(a.x[-1, 0]))):
        assert branch.stop_reason == "lam_max"
        lam = branch.lam[1:]
        exact = sign * np.sqrt(2.0 * (lam - np.sin(lam) - problem.c[0]))
        np.testing.assert_allclose(branch.x[1:, 0], exact, atol=1e-8)
        assert np.abs(branch.x[:, 1:10]).max() < 1e-10  # never wanders onto the other modes
        assert _step_angles_deg(branch)[1:].max() <= opts.max_step_angle_deg + 1e-9
    np.testing.assert_allclose(np.abs(a.x[-1]), np.abs(b.x[-1]), atol=1e-10)
