"""Energy per gait cycle: the accounting rules on hand-computable signals, the energy balance of a whole
displacement-controlled cycle, the quasi-static convergence study, the FE in each control mode, and gaits that
work with their defaults or say why not."""

import json
import math

import numpy as np
import pytest

from crawler.gaits.accounting import RULES, energy_rules, rules_of_power
from crawler.gaits.definitions import GlobalGait, LocalGait
from crawler.gaits.quasi_static import convergence_study
from crawler.gaits.run import global_gait_for, local_gait_for, run_gait
from crawler.report.fe import ASSETS, GLOBAL_SWITCHING, ROBOT_SWITCHING, force_controlled_work_bar
from crawler.report.fe_modes import equal_stride_compression, global_rules, global_state, local_displacement_rules, local_force_rules
from crawler.robot.params import BellowParams, LatticeParams, RobotParams
from crawler.robot.testing import AnalyticTestLaw
from envs.crawler_v0 import CrawlerEnv
from envs.laws import resolve_law

LAW = AnalyticTestLaw()


# -- accounting rules --------------------------------------------------------------------
def test_rules_of_a_hand_computable_power_signal():
    """Steps' works +3, -1, +2 | -4, +1 | +1, -1: positive 7, per phase max(4,0)+max(-3,0)+max(0,0) = 4, net 1."""
    rules = rules_of_power(np.array([3.0, -1.0, 2.0, -4.0, 1.0, 1.0, -1.0]), np.array([3, 2, 2]))
    assert rules == {"positive_per_step": 7.0, "per_phase": 4.0, "net": 1.0}


def test_rules_of_a_sine_power():
    """P = sin t over two phases [0, pi], [pi, 2 pi], fine steps: positive 2, per phase 2, net 0."""
    n = 200000
    t = np.linspace(0.0, 2.0 * math.pi, 2 * n + 1)
    work = np.diff(-np.cos(t))  # exact step works of P = sin t
    rules = rules_of_power(work, np.array([n, n]))
    assert rules["positive_per_step"] == pytest.approx(2.0, rel=1e-9)
    assert rules["per_phase"] == pytest.approx(2.0, rel=1e-9)
    assert rules["net"] == pytest.approx(0.0, abs=1e-12)
    # one phase: per_phase is the net, clipped at 0
    assert rules_of_power(work, np.array([2 * n]))["per_phase"] == pytest.approx(0.0, abs=1e-12)


def test_rules_out_of_order_or_bad_bounds_raise():
    with pytest.raises(ValueError, match="out of order"):
        energy_rules(np.array([0.0, 1.0]), np.array([0.0, 2.0]), np.array([0, 1]))  # net > positive
    with pytest.raises(ValueError, match="increasing row indices"):
        energy_rules(np.zeros(3), np.zeros(3), np.array([0, 0, 2]))
    with pytest.raises(ValueError, match="sum to"):
        rules_of_power(np.zeros(4), np.array([2, 1]))


# -- a displacement-controlled bellow -----------------------------------------------------
def test_displacement_controlled_cycle_closes_its_energy_balance_and_orders_its_rules():
    """The stroke servo moves the hole between the TEST law's rest states: the lattice switches without a
    force-controlled snap; over the whole cycle actuator work = change of stored energy + dissipation (1 %)."""
    gait = local_gait_for(LAW, bellow_control="displacement")
    assert gait.rest_action[0] == gait.stroke_closed and gait.period == pytest.approx(2 * (0.5 + 1.0) + 4 * 0.2)
    robot = RobotParams(bellow=BellowParams(control="displacement"))
    env = CrawlerEnv(law=LAW, gait="local", robot=robot)
    try:
        result = run_gait(gait, n_cycles=1, env=env, warmup_cycles=0)
        ledger = env.scene.ledger(env.data)
    finally:
        env.close()
    summary = result.summary()
    assert summary["switches_ok"] and summary["stride_m"] > 0 and summary["failure_reason"] == ""
    stored = (ledger.elastic_energy - ledger.elastic_energy_start) + (ledger.kinetic_energy - ledger.kinetic_energy_start)
    other = ledger.work_normal + ledger.work_gravity + ledger.work_other_constraint
    assert ledger.actuation_work_net + other == pytest.approx(stored + ledger.dissipated,
                                                              abs=0.01 * ledger.actuation_work_positive)
    drive = {rule: summary[f"drive_energy_{rule}_J"] for rule in RULES}
    assert drive["net"] <= drive["per_phase"] <= drive["positive_per_step"]
    assert drive["positive_per_step"] == pytest.approx(summary["energy_positive_J_drive"], rel=1e-12)
    assert summary["steps_outside_domain"] == 0


def test_a_gait_and_an_env_in_different_control_modes_are_refused():
    env = CrawlerEnv(law=LAW, gait="local")
    try:
        with pytest.raises(ValueError, match="bellow_control is 'displacement'"):
            run_gait(local_gait_for(LAW, bellow_control="displacement"), n_cycles=1, env=env)
    finally:
        env.close()
    with pytest.raises(ValueError, match="stroke_open > stroke_closed"):
        LocalGait(bellow_control="displacement", stroke_open=-0.001, stroke_closed=0.001)
    with pytest.raises(ValueError, match="bellow_control must be one of"):
        LocalGait(bellow_control="pressure")
    with pytest.raises(ValueError, match="BellowParams.control"):
        BellowParams(control="pressure")


def test_convergence_study_approaches_the_laws_quasi_static_global_work():
    """The global gait on the baseline law slowed down (short ramps for CI): the servo's per_phase work falls
    towards the law's quasi-static loading work w_high - w_low (a reversible path), and the loading below B1
    is reported apart."""
    from crawler.robot.global_switching import global_switching

    gait = global_gait_for("baseline", compression_high=0.06)
    switch = global_switching(resolve_law("baseline"), gait.compression_low, gait.compression_high)
    study = convergence_study(gait, "baseline", (1.0, 2.0, 4.0), operating_eps=switch.eps_critical)
    values = study.values("per_phase")
    quasi_static = switch.work * LatticeParams().energy_scale
    assert np.all(np.diff(values) < 0) and values[-1] > quasi_static, values
    assert values[-1] == pytest.approx(quasi_static, rel=0.05)
    assert abs(study.limit("per_phase") - quasi_static) < abs(values[-1] - quasi_static)
    assert all(p.switches_ok and p.steps_outside_domain == 0 for p in study.points)
    assert study.slowest.stride_m == pytest.approx(switch.stride_gamma * LatticeParams().length, rel=0.01)
    below = study.slowest.below_operating_point
    assert 0.2 * values[-1] < below < 0.4 * values[-1]  # the loading from eps 0.03 up to B1 = 0.0385


# -- FE in each control mode ------------------------------------------------------------
def test_fe_local_modes_reproduce_the_assets_own_works():
    record = json.loads((ASSETS / ROBOT_SWITCHING).read_text())
    lattice = LatticeParams()
    scale = lattice.energy_scale
    fe = record["fe"]
    disp = local_displacement_rules(record, lattice)
    assert disp["A_plus_J"] == pytest.approx(fe["work_bar"]["forward"] * scale, rel=1e-4)
    assert disp["A_minus_J"] == pytest.approx(fe["work_bar"]["return"] * scale, rel=1e-3)
    assert disp["rules"]["net"] == 0.0 and disp["rules"]["per_phase"] == pytest.approx(disp["A_plus_J"] - disp["A_minus_J"])
    spec = record["key"]["spec"]
    width, two_r, mu = (spec["geometry"]["n_cols"] + 1) * spec["geometry"]["a"], 2 * spec["geometry"]["r"], spec["material"]["mu"]
    per_robot_newton = 1e3 * lattice.scale * lattice.depth
    nb1 = fe["states"]["NB1"]["F_bar"] * mu * width * per_robot_newton
    nlp1 = -fe["states"]["NLP1"]["F_bar"] * mu * width * per_robot_newton
    at_switching = local_force_rules(record, lattice, nb1 * (1 + 1e-9), nlp1 * (1 + 1e-9))
    expected = force_controlled_work_bar(fe, width, two_r, mu)
    assert at_switching["phases_J"]["push"] == pytest.approx(expected["forward"] * scale, rel=1e-6)
    assert at_switching["phases_J"]["pull"] == pytest.approx(expected["return"] * scale, rel=1e-6)
    harder = local_force_rules(record, lattice, 1.3 * nb1, 2.0 * nlp1)["rules"]
    assert harder["net"] < harder["per_phase"] == harder["positive_per_step"]
    assert harder["net"] == pytest.approx(at_switching["rules"]["net"], rel=1e-3)  # the snaps' dissipation
    with pytest.raises(ValueError, match="do not pass the FE switching forces"):
        local_force_rules(record, lattice, 0.9 * nb1, nlp1 * 2)


def test_fe_global_interpolation_and_the_equal_stride_compression():
    record = json.loads((ASSETS / GLOBAL_SWITCHING).read_text())
    lattice = LatticeParams()
    full = global_rules(record, lattice, record["eps_high"])
    assert full["rules"]["per_phase"] == pytest.approx(record["work_bar"]["total"] * lattice.energy_scale, rel=1e-6)
    assert full["below_B1_J"] == pytest.approx(record["work_bar"]["fundamental"] * lattice.energy_scale, rel=1e-9)
    # leaving the 0.06 sample out, it is interpolated from its neighbours 0.05 and 0.08 (three times the
    # 0.01 bracket of the equal-stride compression) to 1 % in gamma and 1e-4 in w
    sample = record["sheared_curve"][1]
    thinned = {**record, "sheared_curve": [r for r in record["sheared_curve"] if r is not sample]}
    state = global_state(thinned, sample["eps"])
    assert state["gamma"] == pytest.approx(sample["gamma"], rel=1e-2)
    assert state["w"] == pytest.approx(sample["w"], rel=1e-4)
    eps = equal_stride_compression(record, 0.14)
    assert global_state(record, eps)["gamma"] == pytest.approx(0.14, rel=1e-12)


# -- defaults that work, failures that say why ------------------------------------------
@pytest.mark.parametrize("law", ["robot", "baseline"])
def test_default_gaits_on_the_shipped_laws_crawl_or_name_the_law_they_were_made_for(law):
    for gait, made_for in ((LocalGait(), "analytic TEST law"), (GlobalGait(), "pitchfork TEST law")):
        with pytest.raises(ValueError, match=made_for):
            run_gait(gait, n_cycles=1, env={"law": law})
    for make in (local_gait_for, global_gait_for):
        try:
            gait = make(law)
        except ValueError as error:  # the law has no such cycle: the message names it
            assert law in str(error)
            continue
        summary = run_gait(gait, n_cycles=1, env={"law": law}, warmup_cycles=0).summary()
        assert summary["switches_ok"] and summary["stride_m"] > 0 and summary["failure_reason"] == "", summary
        assert summary["steps_outside_domain"] == 0


def test_a_gait_made_for_one_law_is_refused_on_another():
    gait = local_gait_for(LAW)
    assert gait.made_for == "" and local_gait_for("robot").made_for == resolve_law("robot").name == "robot"
    with pytest.raises(ValueError, match="made for force law 'robot'"):
        run_gait(local_gait_for("robot"), n_cycles=1, env={"law": LAW})


def test_a_failing_gait_says_why():
    """A push below the TEST law's switching force (2.7 N): nothing switches, and the summary says where and why."""
    summary = run_gait(LocalGait(push_force=1.0, pull_force=1.0), n_cycles=1, env={"law": LAW}, warmup_cycles=0).summary()
    assert not summary["switches_ok"]
    reason = summary["failure_reason"]
    assert reason.startswith("switch 1 (cycle 1, stroke 1): lattice did not switch") and "push 1 N" in reason
    assert "t=" in reason


def test_a_push_past_the_opposite_barrier_snaps_to_the_wrong_side_and_says_so():
    """Five times the law's own push (its switching force with margin) carries the lattice past the
    sheared state's barrier, and the summary says which switch failed, when and with what drive."""
    push = 5.0 * local_gait_for("robot").push_force
    summary = run_gait(local_gait_for("robot", push_force=push), n_cycles=1, env={"law": "robot"},
                       warmup_cycles=0).summary()
    assert not summary["switches_ok"]
    assert f"push {push:.4g} N" in summary["failure_reason"] and "t=" in summary["failure_reason"]


def test_aitken_limit_is_exact_on_a_power_law_and_refuses_slow_or_sign_changing_decay():
    from crawler.gaits.quasi_static import MAX_AITKEN_RATIO, _aitken

    ramps = np.array([1.0, 2.0, 4.0, 8.0])
    assert _aitken(ramps, 3.0 + 0.5 / ramps) == pytest.approx(3.0, rel=1e-12)  # viscous excess ~ 1/T
    assert _aitken(ramps, 3.0 + 0.5 * ramps ** (-2 / 3)) == pytest.approx(3.0, rel=1e-12)  # late snap ~ T^-2/3
    slow = 2.0 ** -0.1  # ratio 0.93 > MAX_AITKEN_RATIO: amplifies noise, not trusted
    assert slow > MAX_AITKEN_RATIO and _aitken(ramps, 1.0 + ramps ** -0.1) is None
    assert _aitken(ramps, np.array([0.02, 0.013, 0.0068, 0.003])) is None  # would extrapolate below zero
    assert _aitken(ramps[:2], np.array([1.0, 0.5])) is None  # fewer than three ramps
