"""The crawler on the shipped robot force law (assets/force_law_robot.json; issues 5 and 7).

* quasi-static: a slow law-derived local gait cycle crawls the stride the law's own rest
  states predict, and the energy ledger closes over it;
* robustness: the central bellow at its force limit, held for a long time, and the pushes
  that used to make delta run away (the outside extension's stiffness jump, see
  fe_surrogate.law.force_law) leave the lattice bounded, finite and flagged outside its domain;
* long rollout (slow): 200 cycles without drift of stride or energy per cycle.
"""

import numpy as np
import pytest

from crawler.gaits.run import local_gait_for, run_gait
from crawler.gaits.definitions import LocalGait
from crawler.robot.states import local_switching
from envs.crawler_v0 import OBSERVATION_NAMES, CrawlerEnv
from envs.laws import resolve_law
from fe_surrogate.law.force_law import SATURATION_FRACTION, ForceLaw

EPS = 0.06  # CrawlerEnv's default compression
GAMMA, DELTA_BAR = OBSERVATION_NAMES.index("gamma"), OBSERVATION_NAMES.index("delta_bar")


@pytest.fixture(scope="module")
def law():
    return resolve_law("robot")


@pytest.fixture(scope="module")
def box():
    """(lo, hi) of the robot law's domain box and one saturation length of its outside extension."""
    domain = ForceLaw.load("robot").domain
    return domain.lo_array, domain.hi_array, SATURATION_FRACTION * (domain.hi_array - domain.lo_array)


@pytest.fixture(scope="module")
def switching(law):
    return local_switching(law, EPS)


@pytest.fixture(scope="module")
def env(law):
    env = CrawlerEnv(law=law)  # mode thresholds halfway between the law's rest states
    yield env
    env.close()


def _law_stride(env, switching) -> float:
    """The stride of one local cycle from the law's rest states: (gamma_ES1 - gamma_EP1) H (m)."""
    return switching.stride_gamma * env.options.scene.robot.lattice.length


def _assert_bounded(box, gamma, delta_bar):
    """gamma and delta_bar are finite and stay within one saturation length of the law's box."""
    lo, hi, reach = box
    assert np.all(np.isfinite(gamma)) and np.all(np.isfinite(delta_bar))
    assert lo[1] - reach[1] < np.min(gamma) and np.max(gamma) < hi[1] + reach[1]
    assert lo[2] - reach[2] < np.min(delta_bar) and np.max(delta_bar) < hi[2] + reach[2]


# -- quasi-static ------------------------------------------------------------------------
def test_slow_local_gait_crawls_the_law_stride_and_the_ledger_closes(env, law, switching):
    """The law-derived push (1.1 x the forward switching force; 1.5 snapped the lattice through the
    delta_bar face of the box for ~10 ms, and with a stiffness jump at the face (the previous outside
    extension) that impact alone put 13% of the actuation work into the balance error)."""
    gait = local_gait_for(law)  # 1.1 / 2 x the law's switching forces, settling holds
    result = run_gait(gait, n_cycles=1, env=env, warmup_cycles=0)
    assert result.instability == "" and result.switched.all() and result.slip.max() < 1e-6
    assert result.stride[0] == pytest.approx(_law_stride(env, switching), rel=0.01)
    ledger = env.scene.ledger(env.data)  # since the reset at the cycle start, default time step
    assert ledger.steps == result.steps_per_cycle * env.frame_skip
    assert abs(ledger.balance_error) < 0.01 * ledger.actuation_work_positive


# -- robustness --------------------------------------------------------------------------
@pytest.mark.parametrize("push", [2.2, 2.75])
def test_pushes_past_the_sheared_branch_no_longer_run_away(env, box, push):
    """The reported blow-ups (delta at 10.7 m/s for 2.2 N, 1.3e6 m/s for 2.75 N): these pushes carry
    the law's pushed sheared branch out of its domain to the delta_bar face of the box."""
    result = run_gait(LocalGait(push_force=push, pad_time=0.5, bellow_ramp=1.0), n_cycles=1, env=env, warmup_cycles=0)
    assert result.instability == "" and result.n_cycles == 1
    assert result.law_outside_domain.all()
    _assert_bounded(box, result.series["gamma"], result.series["delta_bar"])


@pytest.mark.parametrize("free_pad", ["pad_top", None])
@pytest.mark.parametrize("opening", [True, False])
def test_bellow_at_its_limit_for_long_keeps_the_lattice_bounded_and_flagged(env, box, opening, free_pad):
    """The bellow force ramped to its limit in 1 s, held 30 s, released in 1 s, 2 s of rest:
    the state leaves the box and is held by the outside extension, never faster than 2 m/s."""
    bellow = env.options.scene.robot.bellow
    limit = bellow.open_force if opening else -bellow.close_force
    ramp, hold, rest = (round(t / env.dt) for t in (1.0, 30.0, 2.0))
    force = limit * np.concatenate([np.arange(1, ramp + 1) / ramp, np.ones(hold), 1.0 - np.arange(1, ramp + 1) / ramp,
                                    np.zeros(rest)])
    env.reset()
    rows, flagged, speed = [], [], 0.0
    for f in force:
        action = np.array([f, 0.0 if free_pad == "pad_top" else 1.0, 1.0])
        obs, _, terminated, _, info = env.step(action)
        assert not terminated, info["instability"]
        rows.append(obs)
        flagged.append(info["law_outside_domain"])
        speed = max(speed, float(np.abs(env.data.qvel).max()))
    rows = np.array(rows)
    _assert_bounded(box, rows[:, GAMMA], rows[:, DELTA_BAR])
    lo, hi, _ = box
    assert (rows[:, DELTA_BAR].max() > hi[2]) if opening else (rows[:, DELTA_BAR].min() < lo[2])  # past the face
    assert speed < 2.0
    ledger = info["ledger"]
    assert any(flagged) and ledger.outside_evaluations > 0 and ledger.nonfinite_evaluations == 0
    assert abs(ledger.balance_error) < 0.01 * ledger.actuation_work_positive


# -- long rollout ------------------------------------------------------------------------
@pytest.mark.slow
def test_200_cycles_of_the_law_gait_do_not_drift(env, law, switching):
    """Stride and positive actuation energy per cycle: the last 20 cycles' means within 0.5% of
    the first 20's (about 30 s of wall time)."""
    result = run_gait(local_gait_for(law), n_cycles=200, env=env, warmup_cycles=0)
    assert result.instability == "" and result.n_cycles == 200 and result.switched.all()
    energy = result.energy_positive.sum(axis=1)
    for per_cycle in (result.stride, energy):
        assert per_cycle[-20:].mean() == pytest.approx(per_cycle[:20].mean(), rel=0.005)
    assert result.stride.mean() == pytest.approx(_law_stride(env, switching), rel=0.01)
