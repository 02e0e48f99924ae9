"""Arclength engine: targets, bounds, retracing, step-angle rejection, stops, results I/O, options."""

import dataclasses

import numpy as np
import pytest

from toy_problems import Bratu

from fe_surrogate.continuation import Branch, ContinuationOptions, continuation
from fe_surrogate.numerics.newton import EvaluationError




TARGETS = (1.5, 2.5, 3.4)


@pytest.fixture(scope="module")
def forward():
    opts = ContinuationOptions(ds=0.3, ds_max=0.6, lam_min=1.0, targets=TARGETS, max_steps=200)
    return continuation(Bratu(), np.zeros(40), 1.0, opts)


def test_targets_hit_exactly_on_both_legs(forward):
    targets = forward.points("target")
    # each target is crossed once on the lower and once on the upper leg
    assert [t.lam for t in targets] == [1.5, 2.5, 3.4, 3.4, 2.5, 1.5]
    for t in targets:
        assert forward.lam[t.index] == t.lam  # exactly, and stored as a branch point
        np.testing.assert_array_equal(forward.x[t.index], t.x)
        assert np.linalg.norm(Bratu().residual(t.x, t.lam)) < 1e-9
    lower, upper = targets[0], targets[-1]
    assert upper.x.max() > lower.x.max() + 1.0 and lower.n_negative_before == 0 and upper.n_negative_after == 1
    assert np.all(np.diff(forward.s) > 0)


def test_backward_run_retraces_forward_run(forward):
    # start at the end of the forward run (upper leg, lam = 1) and go back (lam increasing first)
    opts = ContinuationOptions(ds=0.2, ds_max=0.4, lam_min=1.0, targets=TARGETS, max_steps=200)
    backward = continuation(Bratu(), forward.x[-1], 1.0, opts)
    assert backward.stop_reason == "lam_min"
    np.testing.assert_allclose(backward.x[-1], forward.x[0], atol=1e-9)  # back on the lower leg
    fwd_t, bwd_t = forward.points("target"), backward.points("target")
    assert [t.lam for t in bwd_t] == [t.lam for t in fwd_t[::-1]]
    for a, b in zip(fwd_t, bwd_t[::-1]):
        np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    (f1,), (f2,) = forward.points("fold"), backward.points("fold")
    assert abs(f1.lam - f2.lam) < 1e-12 and np.allclose(f1.x, f2.x, atol=1e-6)
    # reversed() of the forward run orders its special points like the backward run
    rev = forward.reversed()
    assert [p.kind for p in rev.special_points] == [p.kind for p in backward.special_points]
    np.testing.assert_array_equal(rev.lam, forward.lam[::-1])
    assert rev.s[0] == 0 and np.all(np.diff(rev.s) > 0)
    fold_rev = rev.points("fold")[0]
    assert rev.s[fold_rev.index - 1] < fold_rev.s < rev.s[fold_rev.index]
    assert (fold_rev.n_negative_before, fold_rev.n_negative_after) == (1, 0)


def test_save_load_roundtrip(forward, tmp_path):
    forward.save(tmp_path / "bratu")
    assert (tmp_path / "bratu.json").exists() and (tmp_path / "bratu.npz").exists()
    loaded = Branch.load(tmp_path / "bratu.npz")
    for name in ("lam", "x", "s", "n_negative", "step_size", "newton_iterations"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(forward, name))
    np.testing.assert_array_equal(loaded.monitor["u_max"], forward.monitor["u_max"])
    assert loaded.stop_reason == forward.stop_reason
    assert [dataclasses.astuple(p)[:3] for p in loaded.special_points] == \
        [dataclasses.astuple(p)[:3] for p in forward.special_points]
    np.testing.assert_array_equal(loaded.special_points[3].null_vector, forward.special_points[3].null_vector)


A_START = -0.5
PRED = np.array([np.cos(A_START), np.sin(A_START)]) + 0.8 * np.array([-np.sin(A_START), np.cos(A_START)])
_ROT = np.radians(-30.0)
_NORMAL = np.array([[np.cos(_ROT), -np.sin(_ROT)], [np.sin(_ROT), np.cos(_ROT)]]) @ [-np.sin(A_START), np.cos(A_START)]
CENTER2, R2 = PRED + 0.2 * _NORMAL, 0.2


class TwoCircles:
    """R = f1 f2: the unit circle f1 and a disjoint circle f2 placed so that the first step of size
    0.8 from angle -0.5 on the unit circle lands exactly on circle 2, whose tangent there is turned
    by 60 degrees from the predictor's tangent: a branch jump."""

    def residual(self, x, lam):
        return self.linearize(x, lam)[0]

    def linearize(self, x, lam):
        f1 = x[0] ** 2 + lam**2 - 1
        f2 = (x[0] - CENTER2[0]) ** 2 + (lam - CENTER2[1]) ** 2 - R2**2
        J = 2 * x[0] * f2 + 2 * (x[0] - CENTER2[0]) * f1
        return np.array([f1 * f2]), np.array([[J]]), np.array([2 * lam * f2 + 2 * (lam - CENTER2[1]) * f1])


def test_step_angle_check_rejects_branch_jump():
    assert np.linalg.norm(CENTER2) - R2 > 1.2  # the circles are disjoint
    run = lambda angle: continuation(TwoCircles(), np.array([np.cos(A_START)]), np.sin(A_START),
                                     ContinuationOptions(ds=0.8, ds_max=0.8, max_steps=10,
                                                         max_step_angle_deg=angle, detect=False))
    f1 = lambda b: b.x[:, 0] ** 2 + b.lam**2 - 1
    unchecked = run(180.0)
    np.testing.assert_allclose([unchecked.x[1, 0], unchecked.lam[1]], PRED, atol=1e-12)  # jumped
    assert abs(f1(unchecked)[1]) > 0.5
    checked = run(30.0)
    assert np.abs(f1(checked)).max() < 1e-12  # every point stays on the unit circle
    assert checked.step_size[1] == 0.4  # the 0.8 step was rejected and halved


class Stopper:
    """R = x - lam^2 with problem.stop at lam >= 0.5, and an EvaluationError region lam > 0.7."""

    calls = 0

    def residual(self, x, lam):
        return x - lam**2

    def linearize(self, x, lam):
        if lam > 0.7:
            raise EvaluationError("outside the domain")
        return x - lam**2, np.eye(1), np.array([-2 * lam])

    def stop(self, x, lam):
        return "contact" if lam >= 0.5 else None


def test_problem_stop_and_callback():
    infos = []
    branch = continuation(Stopper(), np.zeros(1), 0.0, ContinuationOptions(ds=0.1), callback=infos.append)
    assert branch.stop_reason == "contact" and branch.lam[-1] >= 0.5 and branch.lam[-2] < 0.5
    assert len(infos) == len(branch) - 1 and infos[-1]["lam"] == branch.lam[-1]
    assert {"step", "lam", "s", "ds", "n_negative", "iterations", "monitor"} <= set(infos[0])


def test_step_failure_ends_branch_at_ds_min():
    problem = Stopper()
    problem.stop = lambda x, lam: None
    opts = ContinuationOptions(ds=0.1, ds_min=1e-4)
    branch = continuation(problem, np.zeros(1), 0.0, opts)
    assert branch.stop_reason.startswith("step size below ds_min")
    assert 0.69 < branch.lam[-1] <= 0.7


def test_non_euclidean_inner_rejected():
    problem = Stopper()
    problem.inner = lambda a, b: 2.0 * float(a @ b)
    with pytest.raises(TypeError, match="inner_weights"):
        continuation(problem, np.zeros(1), 0.0)


@pytest.mark.parametrize("changes, match", [
    (dict(ds=0.0), "ds"), (dict(ds_min=1.0), "ds_min"), (dict(theta=-1.0), "theta"),
    (dict(lam_min=1.0, lam_max=0.0), "lam_min"), (dict(max_step_angle_deg=0.0), "angle"),
    (dict(targets=(np.nan,)), "targets"), (dict(newton=1), "NewtonOptions"),
    (dict(chord_max_iter=0), "chord_max_iter"), (dict(chord_contraction=1.0), "chord_contraction"),
    (dict(chord_refactorizations=-1), "chord_refactorizations")])
def test_options_are_checked(changes, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(ContinuationOptions(), **changes)


def test_start_outside_bounds_rejected():
    with pytest.raises(ValueError, match="outside"):
        continuation(Stopper(), np.zeros(1), 2.0, ContinuationOptions(lam_max=1.0))
