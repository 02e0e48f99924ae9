"""Several crawler envs in one process and in vector envs: the passive-callback lease,
laws mixed in one SyncVectorEnv, sync and async vector envs equal to single envs."""

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import envs  # noqa: F401  (registers Crawler-v0)
from crawler.robot.testing import AnalyticTestLaw
from envs import lease
from envs.crawler_v0 import CrawlerEnv
from envs.options import EnvOptions

LAW = AnalyticTestLaw()
OTHER = AnalyticTestLaw(k_g=4.0)
NSTEP = 40


def _actions(seed):
    rng = np.random.default_rng(seed)
    return np.column_stack((rng.uniform(-10, 10, NSTEP), rng.uniform(0, 1, (NSTEP, 2)))).astype(np.float32)


def _single(law, actions, seed=0):
    env = CrawlerEnv(law=law)
    obs = [env.reset(seed=seed)[0]]
    obs += [env.step(a)[0] for a in actions]
    env.close()
    return np.array(obs)


def test_lease_installs_once_and_uninstalls_with_the_last_close():
    first, second = CrawlerEnv(law=LAW), CrawlerEnv(law=LAW)
    callback = first._callback
    assert second._callback is callback and second.model is first.model  # one callback, one shared model
    assert lease.leases(callback) == 2 and mujoco.get_mjcb_passive() is callback.pointer
    first.close()
    first.close()  # idempotent
    assert lease.leases(callback) == 1 and mujoco.get_mjcb_passive() is callback.pointer
    second.close()
    assert lease.leases(callback) == 0 and mujoco.get_mjcb_passive() is None


def test_a_foreign_passive_callback_is_refused():
    env = CrawlerEnv(law=LAW)
    env.reset(seed=0)
    foreign = mujoco.get_mjcb_passive()
    mujoco.set_mjcb_passive(None)
    try:
        mujoco.set_mjcb_passive(lambda m, d: None)
        with pytest.raises(RuntimeError, match="foreign"):
            env.step(np.zeros(3, np.float32))
    finally:
        mujoco.set_mjcb_passive(foreign)
        env.close()
    assert mujoco.get_mjcb_passive() is None


def test_sync_vector_env_mixing_two_laws_matches_single_envs():
    actions = _actions(0)
    vec = gym.vector.SyncVectorEnv([lambda: CrawlerEnv(law=LAW), lambda: CrawlerEnv(law=OTHER)])
    obs = [vec.reset(seed=0)[0]]
    obs += [vec.step(np.stack([a, a]))[0] for a in actions]
    vec.close()
    obs = np.array(obs)
    assert mujoco.get_mjcb_passive() is None
    np.testing.assert_array_equal(obs[:, 0], _single(LAW, actions, seed=0))
    np.testing.assert_array_equal(obs[:, 1], _single(OTHER, actions, seed=1))  # vector seeds are seed + index
    assert not np.array_equal(obs[-1, 0], obs[-1, 1])  # the two laws do act differently


def test_async_vector_env_matches_single_envs():
    actions = _actions(1)
    vec = gym.make_vec("envs:Crawler-v0", num_envs=2, vectorization_mode="async", law=LAW)
    obs = [vec.reset(seed=5)[0]]
    infos = []
    for a in actions:
        o, reward, terminated, truncated, info = vec.step(np.stack([a, a]))
        obs.append(o)
        infos.append(info)
    vec.close()
    obs = np.array(obs)
    np.testing.assert_array_equal(obs[:, 0], _single(LAW, actions, seed=5))
    np.testing.assert_array_equal(obs[:, 0], obs[:, 1])  # no reset noise: the seed does not matter
    assert infos[-1]["ledger"][0].steps == NSTEP * EnvOptions().frame_skip  # physics steps: env steps x the default frame_skip
