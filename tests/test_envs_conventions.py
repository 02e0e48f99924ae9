"""Conventions of the MuJoCo envs that Crawler-v0 follows: named observations, positions left out
on request, physical quantities in info, the global gait as its own id, and a default reward that
is O(1) per step, exactly 0 standing still and positive for the shipped gaits."""

import gymnasium as gym
import numpy as np
import pytest

import envs
from crawler.gaits.for_law import global_gait_for, local_gait_for
from crawler.robot.testing import AnalyticTestLaw
from envs.crawler_v0 import CrawlerEnv
from envs.observations import OBSERVATION_NAMES, OBSERVATION_UNITS

LAW = AnalyticTestLaw()


def test_observations_are_named_with_units_and_positions_can_be_left_out():
    assert len(OBSERVATION_NAMES) == len(OBSERVATION_UNITS) == 15
    full, short = CrawlerEnv(law=LAW), CrawlerEnv(law=LAW, exclude_current_positions_from_observation=True)
    assert full.obs_names == OBSERVATION_NAMES and full.observation_space.shape == (15,)
    assert short.obs_names == OBSERVATION_NAMES[2:] and short.observation_space.shape == (13,)
    a, _ = full.reset(seed=1)
    b, _ = short.reset(seed=1)
    for _ in range(20):
        action = np.array([5.0, 1.0, 0.0], np.float32)
        a, *_ = full.step(action)
        b, *_ = short.step(action)
    assert short.observation_space.contains(b)
    np.testing.assert_array_equal(a[2:], b)
    assert dict(zip(full.obs_names, a))["bellow_force"] == b[short.obs_names.index("bellow_force")]
    with pytest.raises(ValueError, match="exclude_current_positions_from_observation must be a bool"):
        CrawlerEnv(law=LAW, exclude_current_positions_from_observation="yes")
    full.close(), short.close()


def test_info_holds_the_distance_and_energy_so_far():
    env = CrawlerEnv(law=LAW)
    _, info = env.reset(seed=0)
    assert info["distance_travelled"] == 0.0 and info["energy_used"] == 0.0 and "lattice_mode" in info
    x0, energy = info["x_position"], 0.0
    for _ in range(100):
        _, _, _, _, info = env.step(np.array([8.0, 1.0, 0.0], np.float32))
        energy += info["drive_energy"] + info["pad_energy"]
    assert info["distance_travelled"] == pytest.approx(info["x_position"] - x0, rel=1e-12)
    assert info["distance_travelled"] != 0.0
    assert info["energy_used"] == pytest.approx(energy, rel=1e-9) and energy > 0.0
    assert info["energy_used"] == pytest.approx(info["ledger"].actuation_work_positive, rel=1e-9)
    env.close()


def test_global_gait_has_its_own_id():
    made = gym.make(envs.GLOBAL_ENV_ID, law=LAW)
    assert made.spec.id == "CrawlerGlobal-v0" and made.unwrapped.options.scene.gait == "global"
    assert "compress" in made.unwrapped.scene.actuators and "bellow" not in made.unwrapped.scene.actuators
    made.close()


@pytest.mark.parametrize("gait, hold, settle", [("local", [0.0, 1.0, 1.0], 0), ("global", [0.06, 1.0, 1.0], 20)])
def test_standing_still_earns_zero(gait, hold, settle):
    """Pads held, drive at rest: no motion, and the only work is the pressed pads' contact ringing
    at ~1e-12 J per step (positive-work accounting), a reward below 1e-7 against ~0.6 crawling.
    The global gait's servo first takes up the lattice's load (~1e-5 J in the first 0.4 s)."""
    env = CrawlerEnv(law=LAW, gait=gait)
    try:
        env.reset(seed=0)
        rewards = [env.step(np.array(hold, np.float32))[1] for _ in range(100)]
    finally:
        env.close()
    assert max(map(abs, rewards[settle:])) < 1e-6


def _mean_reward(gait, env_id, cycles=2):
    """Mean reward per step of `env_id` with its defaults over the cycles after one warm-up cycle,
    and its largest |reward|."""
    env = gym.make(env_id).unwrapped
    try:
        env.reset(seed=0)
        table = gait.cycle_actions(env.dt)
        rewards = []
        for action in np.tile(table, (cycles + 1, 1)):
            _, reward, terminated, _, info = env.step(action.astype(np.float32))
            assert not terminated, info["instability"]
            assert reward == info["reward_forward"] + info["reward_drive_energy"] + info["reward_pad_energy"]
            rewards.append(reward)
    finally:
        env.close()
    measured = np.array(rewards[len(table):])
    return measured.mean(), np.abs(measured).max()


def test_shipped_local_gait_earns_a_positive_reward_of_order_one():
    mean, largest = _mean_reward(local_gait_for("robot"), envs.ENV_ID)
    assert 0.1 < mean < 3.0 and largest < 100.0


@pytest.mark.slow  # the baseline law's biased kernel compiles (20-80 s), a 16.8 s cycle
def test_shipped_global_gait_earns_a_positive_reward_of_order_one():
    """The baseline law's own global gait (crawler.gaits.for_law.global_gait_for) on CrawlerGlobal-v0's defaults."""
    gait = global_gait_for("baseline")
    assert envs.GLOBAL_ENV_KWARGS["compression"] == gait.compression_low
    mean, largest = _mean_reward(gait, envs.GLOBAL_ENV_ID)
    assert 0.1 < mean < 3.0 and largest < 100.0


def test_xml_file_replaces_the_generated_scene(tmp_path):
    """An edited copy of the generated MJCF (an extra, non-colliding marker geom) is what the env compiles."""
    base = CrawlerEnv(law=LAW)
    xml = base.scene.xml
    assert 'name="home"' in xml
    edited = tmp_path / "scene.xml"
    edited.write_text(xml.replace("<worldbody>", '<worldbody><geom name="marker" type="sphere" size="0.01" '
                                                  'pos="0 0 1" contype="0" conaffinity="0"/>', 1))
    env = CrawlerEnv(law=LAW, xml_file=edited)
    try:
        assert env.model.geom("marker").size[0] == pytest.approx(0.01)
        assert env.model.ngeom == base.model.ngeom + 1
        a, _ = base.reset(seed=0)
        b, _ = env.reset(seed=0)
        for _ in range(20):
            a, *_ = base.step(np.array([5.0, 1.0, 0.0], np.float32))
            b, *_ = env.step(np.array([5.0, 1.0, 0.0], np.float32))
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)  # same physics
    finally:
        env.close(), base.close()
    with pytest.raises(ValueError, match="xml_file .*cannot read it"):
        CrawlerEnv(law=LAW, xml_file=tmp_path / "missing.xml")
