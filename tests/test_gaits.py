"""Open-loop gaits (crawler.gaits.definitions) run on Crawler-v0 (crawler.gaits.run), with analytic TEST laws."""

import dataclasses
import json
import math

import numpy as np
import pytest

from crawler.gaits.run import POINT_KEYS, GaitResult, evaluate_point, robot_mass, run_gait
from crawler.gaits.definitions import ACTION_NAMES, GlobalGait, LocalGait, gait_from_json, load_gait
from crawler.robot.params import STANDARD_GRAVITY, LatticeParams, RobotParams
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw
from envs.crawler_v0 import CrawlerEnv

LAW = AnalyticTestLaw()
EPS = 0.06  # CrawlerEnv's default compression


# The global gait's TEST law: a supercritical pitchfork at eps = 0.04, biased towards gamma > 0.
PITCHFORK_LAW = PitchforkTestLaw()
PITCHFORK = PITCHFORK_LAW.lattice_law()


@pytest.fixture(scope="module")
def env():
    env = CrawlerEnv(law=LAW)
    yield env
    env.close()


def _switch_force():
    """The analytic switching force of the test law (N)."""
    lattice = RobotParams().lattice
    return LAW.switch_force_bar(EPS) * lattice.energy_scale / (2 * lattice.hole_radius)


# -- gait data -------------------------------------------------------------------------
@pytest.mark.parametrize("gait", [LocalGait(push_force=4.5, direction=-1, pad_time=0.1), GlobalGait(compression_high=0.09, hold=0.5)])
def test_gait_json_round_trip(gait, tmp_path):
    assert type(gait).from_json(gait.to_json()) == gait
    assert gait_from_json(gait.to_json()) == gait
    path = gait.save(tmp_path / "gait.json")
    assert type(gait).load(path) == gait and load_gait(path) == gait
    record = json.loads(path.read_text())
    assert (record["format"], record["version"], record["kind"]) == ("crawler-gait", 1, gait.kind)


@pytest.mark.parametrize(
    "text, match",
    [
        ('{"format": "crawler-lattice-design", "version": 1}', "not a gait record"),
        ('[1, 2]', "not a gait record"),
        ("not json", "JSON"),
        ('{"format": "crawler-gait", "version": 2, "kind": "local", "params": {}}', "version 2"),
        ('{"format": "crawler-gait", "version": 1, "kind": "walk", "params": {}}', "kind"),
        ('{"format": "crawler-gait", "version": 1, "kind": "local", "params": {"speed": 1}}', "unknown params .'speed'"),
        ('{"format": "crawler-gait", "version": 1, "kind": "global", "params": {}}', "'global' gait, not a 'local'"),
    ],
)
def test_foreign_or_mismatched_gait_files_raise_naming_the_file(text, match, tmp_path):
    path = tmp_path / "foreign.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        LocalGait.load(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: LocalGait(push_force=0.0), "push_force must be a finite number > 0 N"),
        (lambda: LocalGait(pull_force=-1.0), "pull_force"),
        (lambda: LocalGait(bellow_ramp=math.nan), "bellow_ramp"),
        (lambda: LocalGait(bellow_ramp=0.0, bellow_hold=0.0), "bellow_ramp \\+ bellow_hold"),
        (lambda: LocalGait(pad_time=0.0), "pad_time must be a finite number > 0 s"),
        (lambda: LocalGait(direction=2), "direction must be \\+1 or -1"),
        (lambda: LocalGait(direction=True), "direction"),
        (lambda: LocalGait(shear_sign=0), "shear_sign"),
        (lambda: GlobalGait(compression_low=0.08, compression_high=0.02), "compression_low < compression_high"),
        (lambda: GlobalGait(compression_high=math.inf), "compression_high"),
        (lambda: GlobalGait(hold=-1.0), "hold"),
    ],
)
def test_bad_gait_parameters_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()


@pytest.mark.parametrize("direction, first_free", [(1, "pad_top"), (-1, "pad_bottom")])
def test_cycle_runs_from_rest_to_rest_and_releases_the_pad_of_the_travel_direction(direction, first_free):
    gait = LocalGait(direction=direction)
    dt = 0.02
    actions = gait.cycle_actions(dt)
    assert len(actions) * dt == pytest.approx(gait.period) and gait.period == pytest.approx(4 * (0.5 + 1.0 + 0.2))
    np.testing.assert_array_equal(actions[-1], gait.rest_action)
    first_release = int(np.argmax(actions[:, 1:].min(axis=1) < 1.0))
    assert actions[first_release, ACTION_NAMES.index(first_free)] == 0.0
    assert actions[:, 0].max() == gait.push_force and actions[:, 0].min() == -gait.pull_force
    with pytest.raises(ValueError, match="shorter than the env step"):
        LocalGait(pad_time=0.005).cycle_actions(dt)


def test_for_law_sets_the_bellow_forces_by_margins_over_the_switching_forces():
    gait = LocalGait.for_law(LAW.lattice_law(), bellow_hold=0.8, direction=-1)
    # the analytic TEST law switches at +-f_switch both ways
    assert gait.push_force == pytest.approx(1.1 * _switch_force(), rel=1e-8)
    assert gait.pull_force == pytest.approx(2.0 * _switch_force(), rel=1e-8)
    assert (gait.shear_sign, gait.bellow_hold, gait.direction) == (1, 0.8, -1)
    thin = LatticeParams(depth=0.05)  # forces scale with the depth: half the force, twice the margin
    assert LocalGait.for_law(LAW.lattice_law(), thin, push_margin=2.2).push_force == pytest.approx(gait.push_force, rel=1e-8)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"push_margin": 1.0}, "push_margin must be a finite number > 1"),
        ({"pull_margin": math.inf}, "pull_margin"),
        ({"push_force": 3.0}, "derives \\['push_force'\\] from the law"),
        ({"lattice": 0.06}, "lattice must be a LatticeParams"),
    ],
)
def test_for_law_rejects_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LocalGait.for_law(LAW.lattice_law(), **kwargs)


def test_with_period_scales_every_duration():
    gait = GlobalGait().with_period(2.4)
    assert gait.period == pytest.approx(2.4)
    assert gait.ramp_up / gait.pad_time == pytest.approx(GlobalGait().ramp_up / GlobalGait().pad_time)
    with pytest.raises(ValueError, match="period"):
        gait.with_period(0.0)


# -- running gaits ---------------------------------------------------------------------
@pytest.mark.parametrize("direction", [1, -1])
def test_slow_local_gait_crawls_the_analytic_stride_in_its_direction(env, direction):
    result = run_gait(LocalGait(direction=direction), n_cycles=1, env=env)
    summary = result.summary()
    lattice = env.options.scene.robot.lattice
    stride = LAW.sheared_gamma(EPS) * lattice.length
    assert summary["stride_m"] == pytest.approx(stride, rel=0.01)
    x_c = 0.5 * (result.series["x_top"] + result.series["x_bottom"])
    assert np.sign(x_c[-1] - x_c[0]) == direction  # reversal = swapped pad order
    assert summary["switches_ok"] and summary["slip_max_m"] < 1e-6
    assert summary["speed_m_s"] == pytest.approx(summary["stride_m"] / result.period, rel=1e-12)
    assert not summary["law_outside_domain"] and not summary["unstable"]


def test_law_derived_local_gait_crawls_the_analytic_stride(env):
    # near the switching forces the snap comes late (slow passage of the fold): a 3 s hold lets the
    # lattice settle before the pad presses (1 s leaves the stride 1% long)
    summary = run_gait(LocalGait.for_law(LAW.lattice_law(), bellow_hold=3.0), n_cycles=1, env=env).summary()
    assert summary["switches_ok"] and not summary["unstable"]
    assert summary["stride_m"] == pytest.approx(LAW.sheared_gamma(EPS) * env.options.scene.robot.lattice.length, rel=0.01)


@pytest.mark.parametrize("factor, switches", [(0.9, False), (1.1, True)])
def test_switch_flag_follows_the_analytic_switching_force(env, factor, switches):
    force = factor * _switch_force()
    summary = run_gait(LocalGait(push_force=force, pull_force=force), n_cycles=1, env=env, warmup_cycles=0).summary()
    assert summary["switches_ok"] is switches
    stride = LAW.sheared_gamma(EPS) * env.options.scene.robot.lattice.length
    assert (summary["stride_m"] > 0.9 * stride) is switches


def test_cycle_energies_by_actuator_sum_to_the_ledger_totals(env):
    result = run_gait(LocalGait(bellow_ramp=0.2, bellow_hold=0.4, pad_time=0.1), n_cycles=2, env=env)
    exact = env.scene.ledger(env.data)  # finalised independently of the env and of run_gait
    scene_names = {"drive": "bellow", "pad_top": "pad_top", "pad_bottom": "pad_bottom"}
    for j, name in enumerate(ACTION_NAMES):
        positive, net = exact.actuator(scene_names[name])
        assert result.energy_positive[:, j].sum() == pytest.approx(positive, rel=1e-12)
        assert result.energy_net[:, j].sum() == pytest.approx(net, rel=1e-12)
    assert np.all(result.energy_positive >= result.energy_net - 1e-15) and result.energy_positive[:, 0].min() > 1e-3
    summary = result.summary()
    weight = robot_mass(env.options.scene.robot, "local") * STANDARD_GRAVITY
    assert summary["cost_of_transport"] == pytest.approx(summary["energy_positive_J"] / (weight * summary["stride_m"]), rel=1e-12)
    assert summary["energy_positive_J"] == pytest.approx(np.mean(result.energy_positive[1:].sum(axis=1)), rel=1e-12)


@pytest.mark.parametrize("direction", [1, -1])
def test_global_gait_crawls_by_the_pitchfork_shear(direction):
    # The snapped shear rings at ~0.4 s with an amplitude decay time 2 m / c = 0.64-0.8 s (free fixture
    # 0.8-1.0 kg, shear + glide damping 2.5 N s/m): a 4 s hold (5 decay times) lets it settle before the
    # pad presses (a 2 s hold leaves a swing of ~2% of the stride).
    # The decay times are those of a constant shear damping of 2 N s/m (set here): the loss-model damping
    # of the analytic PITCHFORK law's shear is lighter and would need a longer hold.
    gait = GlobalGait(compression_low=0.02, compression_high=0.08, ramp_up=1.0, ramp_down=1.0, hold=4.0, direction=direction)
    robot = RobotParams(lattice=LatticeParams(shear_damping=2.0))
    result = run_gait(gait, n_cycles=1, env={"law": PITCHFORK, "robot": robot})
    summary = result.summary()
    # the global scene adds the robot's shear bias pair F_b to the law's own bias, as a tilt F_b H / E
    lattice = robot.lattice
    tilt = robot.compression_drive.shear_bias_force * lattice.length / lattice.energy_scale
    law = dataclasses.replace(PITCHFORK_LAW, bias=PITCHFORK_LAW.bias + tilt)
    stride = (law.rest_gamma(0.08) - law.rest_gamma(0.02)) * lattice.length
    assert summary["switches_ok"] and not summary["unstable"]
    assert summary["stride_m"] == pytest.approx(stride, rel=0.01)
    assert set(result.series["mode"]) == {"unbuckled", "sheared_right"}
    assert summary["energy_positive_J_drive"] > 0.0
    # the servo's slide crawls with the global robot's top fixture
    assert summary["robot_mass_kg"] == pytest.approx(robot_mass(robot, "local") + robot.compression_drive.rail_mass)


def test_run_gait_rejects_bad_input(env):
    with pytest.raises(ValueError, match="n_cycles must be an integer >= 1"):
        run_gait(LocalGait(), n_cycles=0, env=env)
    with pytest.raises(ValueError, match="warmup_cycles"):
        run_gait(LocalGait(), n_cycles=1, warmup_cycles=-1, env=env)
    with pytest.raises(ValueError, match="needs an env with gait='global'"):
        run_gait(GlobalGait(), n_cycles=1, env=env)
    with pytest.raises(ValueError, match="drive in .* outside the env's action range"):
        run_gait(LocalGait(push_force=12.0), n_cycles=1, env=env)
    with pytest.raises(ValueError, match="compression_low"):
        run_gait(GlobalGait(), n_cycles=1, env={"law": LAW, "compression": 0.05})


def test_an_instability_ends_the_run_with_flagged_nan_metrics():
    result = run_gait(LocalGait(), n_cycles=2, env={"law": LAW, "max_speed": 1e-3})
    summary = result.summary()
    assert "max_speed" in result.instability and summary["unstable"] and summary["cycles_measured"] == 0
    assert math.isnan(summary["stride_m"]) and not summary["switches_ok"]


def test_result_json_round_trip(env):
    result = run_gait(LocalGait(bellow_ramp=0.1, bellow_hold=0.2, pad_time=0.1), n_cycles=1, env=env)
    copy = GaitResult.from_dict(json.loads(result.to_json(series=True)))
    assert copy.summary() == result.summary() and copy.gait == result.gait
    np.testing.assert_array_equal(copy.series["x_top"], result.series["x_top"])


# -- sweep points ----------------------------------------------------------------------
def test_evaluate_point_runs_a_point_and_rejects_unknown_keys():
    base = {"law": LAW, "n_cycles": 1, "bellow_push_N": 6.0, "bellow_pull_N": 6.0}
    held = evaluate_point(base)
    slipping = evaluate_point({**base, "pad_friction": 0.02})  # 0.2 N of friction cannot hold a fixture
    assert held["switches_ok"] and held["slip_max_m"] < 1e-6
    assert slipping["slip_max_m"] > 1e-3
    with pytest.raises(ValueError, match="unknown sweep point keys \\['speed'\\]; allowed: .*bellow_push_N"):
        evaluate_point({"speed": 1.0})
    with pytest.raises(ValueError, match="do not apply to the global gait"):
        evaluate_point({"gait": "global", "bellow_push_N": 5.0})
    assert set(POINT_KEYS) >= {"gait", "compression", "bellow_push_N", "bellow_pull_N", "period_s", "pad_friction", "law", "n_cycles"}


# -- long rollouts (issue 7) -----------------------------------------------------------
@pytest.mark.slow
def test_a_thousand_cycles_keep_stride_and_energy_per_cycle_steady(env):
    result = run_gait(LocalGait(), n_cycles=1000, env=env, warmup_cycles=0)
    assert not result.instability and result.switched.all()
    energy = result.energy_positive.sum(axis=1)
    for name, values in (("stride", result.stride), ("energy per cycle", energy)):
        drift = values[-100:].mean() / values[:100].mean() - 1.0
        print(f"{name}: last 100 vs first 100 cycles {drift:+.2e}")
        assert abs(drift) < 0.005
    print(f"wall time per {result.period:.2f} s gait cycle: {result.wall_ms_per_cycle:.1f} ms")
