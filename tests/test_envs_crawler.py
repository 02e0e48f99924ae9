"""CrawlerEnv (Crawler-v0) with the analytic TEST law: gymnasium conformance, exact rewards
and ledger, the local gait's stride and modes, invalid input, instability handling."""

import pickle

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
import envs.laws
from crawler.robot.states import rest_state
from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.params import BellowParams, RobotParams
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw
from envs.crawler_v0 import OBSERVATION_NAMES, CrawlerEnv
from envs.modes import LatticeMode, ModeThresholds
from envs.options import law_switching, law_unbuckled_slope

LAW = AnalyticTestLaw()
EPS = 0.06


@pytest.fixture
def env():
    env = CrawlerEnv(law=LAW)
    yield env
    env.close()


def _gait_actions(env, phases):
    """The scripted phases as env actions (bellow, pad_top, pad_bottom), one per env step."""
    scene = env.scene
    start = np.array([0.0 if n == "bellow" else 1.0 for n in scene.actuator_names])
    table = control_table(scene.actuator_names, start, phases, env.dt)
    return table[:, [scene.actuators[n] for n in ("bellow", "pad_top", "pad_bottom")]]


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for action in actions:
        obs, reward, terminated, truncated, info = env.step(action)
        assert not terminated, info["instability"]
        out.append(obs)
        rewards.append(reward)
    return np.array(out), np.array(rewards)


def test_check_env_passes(env):
    check_env(env, skip_render_check=True)


def test_registered_and_made_by_module_path():
    made = gym.make("envs:Crawler-v0", law=LAW)
    assert made.spec.id == envs.ENV_ID and made.spec.max_episode_steps == envs.MAX_EPISODE_STEPS
    assert isinstance(made.unwrapped, CrawlerEnv)
    made.close()


def test_default_robot_law_names_the_command_that_builds_it(tmp_path, monkeypatch):
    """Without the shipped robot law (an empty assets folder), the default env says how to build it."""
    import envs.laws
    from fe_surrogate.law import force_law

    monkeypatch.setattr(force_law, "ASSETS_DIR", tmp_path)
    monkeypatch.setattr(envs.laws, "_LOADED", {})
    with pytest.raises(FileNotFoundError, match=force_law.BUILD_COMMAND.format(name="robot")):
        CrawlerEnv()


def test_seeded_rollout_is_bit_for_bit_reproducible():
    env = CrawlerEnv(law=LAW, reset_noise_scale=1e-4)
    env.action_space.seed(3)
    actions = [env.action_space.sample() for _ in range(60)]
    first, r1 = _rollout(env, actions, seed=7)
    second, r2 = _rollout(env, actions, seed=7)
    other, _ = _rollout(env, actions, seed=8)
    env.close()
    assert np.array_equal(first, second) and np.array_equal(r1, r2)
    assert not np.array_equal(first[0], other[0])


def test_observation_table_matches_the_named_readouts(env):
    env.reset(seed=0)
    obs, *_ = env.step(np.array([4.0, 1.0, 0.0], np.float32))
    scene, data = env.scene, env.data
    lattice = env.options.scene.robot.lattice
    expected = {
        "x_top": scene.qpos(data, "glide_top"),
        "x_bottom": scene.qpos(data, "glide_bottom"),
        "v_top": scene.qvel(data, "glide_top"),
        "v_bottom": scene.qvel(data, "glide_bottom"),
        "gamma": scene.reduced(data)[1],
        "gamma_rate": (scene.qvel(data, "glide_top") - scene.qvel(data, "glide_bottom")) / lattice.length,
        "delta_bar": scene.reduced(data)[2],
        "delta_bar_rate": scene.qvel(data, "delta") / (2 * lattice.hole_radius),
        "eps": EPS,
        "eps_rate": 0.0,
        "pad_top_inflation": data.act[env.model.actuator_actadr[scene.actuators["pad_top"]]],
        "pad_bottom_inflation": data.act[env.model.actuator_actadr[scene.actuators["pad_bottom"]]],
        "pad_top_height": scene.qpos(data, "pad_top"),
        "pad_bottom_height": scene.qpos(data, "pad_bottom"),
        "bellow_force": data.actuator_force[scene.actuators["bellow"]],
    }
    for k, name in enumerate(OBSERVATION_NAMES):
        assert obs[k] == pytest.approx(expected[name], rel=1e-12, abs=1e-15), name
    assert 0.0 < obs[14] < 4.0  # the bellow force rises towards its 4 N demand


def test_reward_terms_sum_exactly_and_energies_match_the_ledger(env):
    env.reset(seed=0)
    actions = _gait_actions(env, switch_cycle(6.0, 6.0, hold=1.0, ramp=0.5))
    drive = pads = forward = 0.0
    for action in actions:
        _, reward, _, _, info = env.step(action)
        assert reward == info["reward_forward"] + info["reward_drive_energy"] + info["reward_pad_energy"]
        drive += info["drive_energy"]
        pads += info["pad_energy"]
        forward += info["reward_forward"]
    exact = env.scene.ledger(env.data)  # finalised independently of the env (crawler.robot.scene)
    ledger = info["ledger"]
    assert ledger.steps == exact.steps == len(actions) * env.frame_skip
    np.testing.assert_array_equal(ledger.actuator_work_positive, exact.actuator_work_positive)
    assert drive == pytest.approx(exact.drive_work_positive, rel=1e-12)
    assert pads == pytest.approx(exact.pad_work_positive, rel=1e-12)
    assert exact.drive_work_positive > 1e-4  # the switch costs work
    weights = env.options.reward
    assert forward * env.dt / weights.forward == pytest.approx(info["x_position"], rel=1e-9)
    assert abs(ledger.balance_error) < 0.01 * ledger.actuation_work_positive


def test_slow_switch_cycle_crawls_one_stride_through_the_modes(env):
    """At rest after each switch the lattice is in the analytic state; the robot moves one stride."""
    env.reset(seed=0)
    stride = LAW.sheared_gamma(EPS) * env.options.scene.robot.lattice.length
    phases = switch_cycle(6.0, 6.0)
    ends = np.cumsum([round(p.duration / env.dt) for p in phases])  # env step count at each phase end
    modes = {}
    for k, action in enumerate(_gait_actions(env, phases), start=1):
        _, _, _, _, info = env.step(action)
        modes[k] = info["lattice_mode"]
    assert [modes[ends[i]] for i in (0, 2, 7)] == [LatticeMode.SYMMETRIC, LatticeMode.SHEARED_RIGHT, LatticeMode.SYMMETRIC]
    assert -info["x_position"] == pytest.approx(stride, rel=0.01)
    assert info["law_outside_domain"] is False and info["ledger"].outside_evaluations == 0


@pytest.mark.parametrize(
    "action", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0], [[0, 0, 0]], ["a", 0, 0], np.zeros(4, np.float32), None]
)
def test_invalid_actions_raise(env, action):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_out_of_range_actions_are_clipped(env):
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([50.0, -3.0, 2.0]))
    assert info["action_clipped"] is True
    scene, ctrl = env.scene, env.data.ctrl
    assert (ctrl[scene.actuators["bellow"]], ctrl[scene.actuators["pad_top"]], ctrl[scene.actuators["pad_bottom"]]) == (10.0, 0.0, 1.0)
    _, _, _, _, info = env.step(env.action_space.high)
    assert info["action_clipped"] is False


def test_global_gait_commands_the_compression():
    env = CrawlerEnv(law=LAW, gait="global")
    env.reset(seed=0)
    assert env.action_space.low[0] == np.float32(0.001) and env.action_space.high[0] == np.float32(0.12)
    obs, *_ = env.step(np.array([0.09, 1.0, 1.0]))
    lattice = env.options.scene.robot.lattice
    assert env.data.ctrl[env.scene.actuators["compress"]] == pytest.approx((0.09 - EPS) * lattice.length, rel=1e-12)
    assert obs[8] == pytest.approx(env.scene.reduced(env.data)[0], rel=1e-12) and obs[8] > EPS
    assert obs[14] == 0.0
    env.close()


def test_instability_terminates_with_finite_outputs(env):
    env.reset(seed=0)
    env.data.qvel[env.scene.joints["delta"].dof] = 1e30
    obs, reward, terminated, _, info = env.step(np.array([0.0, 1.0, 1.0]))
    assert terminated and info["instability"]
    assert np.isfinite(obs).all() and np.isfinite(reward)
    assert np.isfinite(info["ledger"].actuator_work_positive).all() and np.isfinite(info["ledger"].balance_error)


def test_speed_limit_terminates():
    env = CrawlerEnv(law=LAW, max_speed=1e-3)
    env.reset(seed=0)
    terminated = False
    for _ in range(100):
        _, _, terminated, _, info = env.step(np.array([10.0, 1.0, 0.0]))
        if terminated:
            break
    env.close()
    assert terminated and "max_speed" in info["instability"]


def test_ledger_snapshot_pickles_and_decodes(env):
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, 1.0, 0.0]))
    copy = pickle.loads(pickle.dumps(info["ledger"]))
    assert copy.actuator("bellow") == info["ledger"].actuator("bellow") and copy.steps == env.frame_skip


def test_mode_thresholds_count_the_symmetric_closure_from_the_unbuckled_hole():
    """Compression alone closes the hole (delta_bar = slope eps): the unbuckled baseline law at the
    global gait's low compression is unbuckled, not symmetric, which the fixed threshold said."""
    law = envs.laws.resolve_law("baseline")
    slope = law_unbuckled_slope(law)
    assert -1.6 < slope < -1.4  # the baseline lattice's fundamental path (FE-fitted law)
    modes = ModeThresholds(unbuckled_slope=slope)
    for eps in (0.005, 0.02, 0.03):
        gamma, delta_bar = rest_state(law, eps)
        if eps != 0.02:  # the fixed threshold's -0.03 lies near the closure at eps = 0.02: either side
            assert ModeThresholds().classify(gamma, delta_bar, eps) is (LatticeMode.SYMMETRIC if eps >= 0.03 else
                                                                        LatticeMode.UNBUCKLED)
        assert modes.classify(gamma, delta_bar, eps) is LatticeMode.UNBUCKLED
    assert modes.classify(0.0, slope * 0.05 - 0.031, 0.05) is LatticeMode.SYMMETRIC
    with pytest.raises(ValueError, match="unbuckled_slope"):
        ModeThresholds(unbuckled_slope=0.5)
    with pytest.raises(ValueError, match="unbuckled_slope"):
        ModeThresholds(unbuckled_slope=float("nan"))


def test_mode_thresholds_classify_and_check():
    modes = ModeThresholds(sheared_gamma=0.05, symmetric_delta_bar=-0.02)
    assert modes.classify(0.05, 0.3) is LatticeMode.SHEARED_RIGHT
    assert modes.classify(-0.06, -0.3) is LatticeMode.SHEARED_LEFT
    assert modes.classify(0.01, -0.02) is LatticeMode.SYMMETRIC
    assert modes.classify(0.01, -0.01) is LatticeMode.UNBUCKLED
    with pytest.raises(ValueError, match="sheared_gamma"):
        ModeThresholds(sheared_gamma=0.0)


@pytest.mark.parametrize("kwargs, match", [({"frame_skip": 0}, "frame_skip"), ({"forward_direction": 2}, "forward_direction"),
                                           ({"gait": "walk"}, "gait"), ({"forward_reward_weight": -1.0}, "forward"),
                                           ({"render_mode": "movie"}, "render_mode"), ({"law": 3}, "law"),
                                           ({"timestep": 3e-3}, "pass contact_time_constant=0.006"),
                                           ({"contact_impedance": 1.0}, "contact_impedance"),
                                           ({"solver_iterations": 0}, "solver_iterations"),
                                           ({"contact_time_constant": -1.0}, "contact_time_constant")])  # fmt: skip
def test_bad_options_raise(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        CrawlerEnv(**{"law": LAW, **kwargs})
    assert mujoco.get_mjcb_passive() is None


def test_mode_thresholds_default_to_the_fitted_laws_rest_states_computed_once():
    """A LatticeLaw counts as fitted: its local env's thresholds are ModeThresholds.for_law, cached per
    (law, compression); the TEST fixture object, the global gait and explicit values keep theirs."""
    law = LAW.lattice_law()
    law_switching.cache_clear()
    first, second = CrawlerEnv(law=law), CrawlerEnv(law=law)
    try:
        assert first.options.modes == second.options.modes == ModeThresholds.for_law(law, EPS)
        assert first.options.modes.sheared_gamma == pytest.approx(0.5 * LAW.sheared_gamma(EPS), rel=1e-6)
        assert law_switching.cache_info().misses == 1 and law_switching.cache_info().hits == 1
    finally:
        first.close(), second.close()
    explicit = ModeThresholds(sheared_gamma=0.05)
    global_modes = ModeThresholds(unbuckled_slope=law_unbuckled_slope(law))
    assert global_modes.unbuckled_slope == pytest.approx(-1.0, abs=1e-9)  # the TEST law's hole: delta_bar = -eps
    for kwargs, modes in (({"law": LAW}, ModeThresholds()), ({"law": law, "gait": "global"}, global_modes),
                          ({"law": law, "mode_thresholds": explicit}, explicit)):
        env = CrawlerEnv(**kwargs)
        assert env.options.modes == modes
        env.close()


def test_a_fitted_law_without_a_switching_cycle_or_beyond_the_bellow_warns():
    no_cycle = PitchforkTestLaw().lattice_law()  # its hole opening does not couple to shear: no local switch
    with pytest.warns(UserWarning, match="no mode thresholds from the local switching cycle.*mode_thresholds="):
        env = CrawlerEnv(law=no_cycle)
    assert env.options.modes == ModeThresholds()
    env.close()
    weak = RobotParams(bellow=BellowParams(open_force=1.0, close_force=1.0))  # the TEST law switches at 2.7 N
    with pytest.warns(UserWarning, match="beyond the bellow's range"):
        CrawlerEnv(law=LAW.lattice_law(), robot=weak).close()


def test_solver_constants_are_env_arguments_and_pickle():
    """gymnasium.make passes the contact and solver constants like `timestep`; a coarser step than the
    default contact constant allows runs once the contact constant is given, and the ledger closes."""
    kwargs = dict(law=LAW, timestep=3e-3, integrator="implicitfast", contact_time_constant=6e-3,
                  contact_damping_ratio=0.8, solver_iterations=30)
    env = gym.make("Crawler-v0", **kwargs)
    try:
        model = env.unwrapped.model
        assert model.opt.timestep == 3e-3 and model.opt.iterations == 30
        assert model.pair_solref[0].tolist() == [6e-3, 0.8]
        assert env.unwrapped.options.scene.contact_time_constant == 6e-3
        assert env.unwrapped.frame_skip == 7  # round(20 ms / 3 ms)
        env.reset(seed=0)
        for _ in range(20):
            *_, info = env.step(np.array([1.0, 1.0, 0.0]))
        assert abs(info["ledger"].balance_error) < 1e-6
        copy = pickle.loads(pickle.dumps(env.unwrapped))
        assert copy.options == env.unwrapped.options
        copy.close()
    finally:
        env.close()


def test_the_default_env_step_is_20_ms_at_any_time_step():
    """frame_skip=None: round(20 ms / timestep) (10 at the default 2 ms, 20 at 1 ms); an explicit one wins."""
    for kwargs, frame_skip in (({}, 10), ({"timestep": 1e-3}, 20), ({"timestep": 1e-3, "frame_skip": 3}, 3)):
        env = CrawlerEnv(law=LAW, **kwargs)
        try:
            assert env.frame_skip == env.options.frame_skip == frame_skip
            assert env.dt == pytest.approx(frame_skip * env.model.opt.timestep)
        finally:
            env.close()
