"""The global gait's compression servo in force control: the servo's load on a hand-checkable law, the
quasi-static load cycle on a hand-made path, and the force-controlled gait crawling on the baseline law."""

from __future__ import annotations

import numpy as np
import pytest

from crawler.gaits.definitions import GlobalGait
from crawler.gaits.for_law import FITTED_GLOBAL_FORCE_HOLD, global_gait_for, load_reachable_compression, servo_loads
from crawler.gaits.run import run_gait
from crawler.report.laws import law_global_force_cycle
from crawler.robot.load_control import CompressionPath, load_cycle, reachable_windows
from crawler.robot.params import CompressionParams, LatticeParams, RobotParams
from crawler.robot.testing import PitchforkTestLaw
from envs.crawler_v0 import CrawlerEnv


def _path(eps: np.ndarray, sigma: np.ndarray) -> CompressionPath:
    w = np.concatenate(([0.0], np.cumsum(0.5 * (sigma[1:] + sigma[:-1]) * np.diff(eps))))
    return CompressionPath(eps, sigma, w, eps.copy())


def test_a_load_servo_holds_the_compression_whose_lattice_load_it_prescribes():
    """Pitchfork TEST law without bias, below its B1: gamma = 0, delta_bar = -c_a eps, so the lattice's load is
    k_a eps E / H; a load ramped to k_a eps_1 E / H settles at eps_1 and does the work E k_a (eps_1^2 - eps_0^2) / 2."""
    law = PitchforkTestLaw(bias=0.0)
    robot = RobotParams(compression_drive=CompressionParams(control="force", shear_bias_force=0.0))
    env = CrawlerEnv(law=law, gait="global", compression=0.01, robot=robot, frame_skip=100)
    lattice = env.options.scene.robot.lattice
    newtons = lattice.energy_scale / lattice.length
    assert env.scene.home.compression_load == pytest.approx(law.k_a * 0.01 * newtons, rel=1e-9)
    env.reset(seed=0)
    start = env.unwrapped.scene.ledger(env.data).actuator_work_net[env.scene.actuators["compress"]]
    # a 120 s ramp, then 30 s at the final load (env step 0.1 s): the slide's damping (190 N s/m against the
    # lattice's 120 N/m, time constant 1.6 s) then costs < 1 % of the work and the lag has decayed
    ramp = np.linspace(law.k_a * 0.01, law.k_a * 0.02, 1200) * newtons
    for load in [*ramp, *[ramp[-1]] * 300]:
        obs, *_ = env.step(np.array([load, 1.0, 1.0]))
    assert obs[8] == pytest.approx(0.02, rel=1e-6)  # eps
    work = env.scene.ledger(env.data).actuator_work_net[env.scene.actuators["compress"]] - start
    assert work == pytest.approx(lattice.energy_scale * law.k_a * (0.02**2 - 0.01**2) / 2, rel=0.01)
    env.close()


def test_the_pitchfork_law_cannot_be_held_past_its_B1_by_a_load():
    """Its post-buckling load falls (d sigma / d eps = k_a - k_2^2 / (2 k_4) < 0): a load ramp snaps past B1."""
    with pytest.raises(ValueError, match="cannot hold the lattice"):
        global_gait_for(PitchforkTestLaw(), servo_control="force")


def test_load_cycle_snaps_at_a_limit_load_and_books_the_dissipation():
    """sigma rises to 1 at eps 0.4, falls to 0.8 at 0.6 and rises again with slope 1: loading snaps from 0.4 to 0.8
    at load 1 (dissipation 1 x 0.4 - int sigma over [0.4, 0.8]); unloading from eps = 1 snaps back from 0.6 (load
    0.8) to eps 0.32 on the first rise."""
    eps = np.linspace(0.0, 1.0, 1001)
    sigma = np.where(eps <= 0.4, 2.5 * eps, np.where(eps <= 0.6, 1.0 - (eps - 0.4), 0.8 + (eps - 0.6)))
    path = _path(eps, sigma)
    cycle = load_cycle(path)
    assert cycle.reaches_end and len(cycle.loading_snaps) == 1 and len(cycle.unloading_snaps) == 1
    up, down = cycle.loading_snaps[0], cycle.unloading_snaps[0]
    assert (up.sigma, up.eps_from, up.eps_to) == pytest.approx((1.0, 0.4, 0.8), abs=1e-9)
    jumped = 0.5 * (1.0 + 0.8) * 0.2 + 0.5 * (0.8 + 1.0) * 0.2  # int sigma from 0.4 to 0.8
    assert up.dissipation == pytest.approx(0.4 - jumped, abs=1e-9)
    assert (down.sigma, down.eps_from, down.eps_to) == pytest.approx((0.8, 0.6, 0.32), abs=1e-9)
    assert down.dissipation == pytest.approx(0.5 * (0.8 + 1.0) * 0.08 + 0.5 * (1.0 + 0.8) * 0.2 - 0.8 * 0.28, abs=1e-9)
    rules = cycle.rules
    assert rules["per_phase"] == rules["positive_per_step"] == pytest.approx(path.w[-1] + up.dissipation, abs=1e-12)
    assert rules["net"] == pytest.approx(up.dissipation + down.dissipation, abs=1e-12)
    assert reachable_windows(path) == [(0.0, 0.4), pytest.approx((0.8, 1.0), abs=1e-3)]
    short = eps <= 0.7
    stops = load_cycle(_path(eps[short], sigma[short]))  # the end's load ~0.9 < 1: held on the first rise
    assert not stops.reaches_end and stops.eps_reached == pytest.approx(sigma[short][-1] / 2.5, abs=1e-9)


def test_the_force_controlled_global_gait_crawls_on_the_baseline_law():
    """At a compression a load ramp holds (the baseline law's load ripples on its plateau), the gait switches both
    ways and strides the law's own quasi-static load cycle's stride (crawler.report.laws.law_global_force_cycle)."""
    high, _ = load_reachable_compression("baseline", 0.0596)
    gait = global_gait_for("baseline", servo_control="force", compression_high=high)
    low_N, high_N = servo_loads("baseline", LatticeParams(), gait.compression_low, high)
    assert (gait.load_low, gait.load_high) == pytest.approx((low_N, high_N)) and gait.hold == FITTED_GLOBAL_FORCE_HOLD
    summary = run_gait(gait, n_cycles=1, warmup_cycles=0, env={"law": "baseline"}).summary()
    assert summary["switches_ok"] and summary["steps_outside_domain"] == 0, summary["failure_reason"]
    record, _ = law_global_force_cycle("baseline", LatticeParams(), gait)
    assert record["reaches_end"]
    assert 1e3 * summary["stride_m"] == pytest.approx(record["stride_mm"], rel=0.01)
    assert summary["drive_energy_per_phase_J"] == pytest.approx(record["work_J"], rel=0.03)


def test_force_control_fields_are_checked():
    with pytest.raises(ValueError, match="load_low and load_high are for servo_control='force'"):
        GlobalGait(load_low=1.0, load_high=2.0)
    with pytest.raises(ValueError, match="0 < load_low < load_high"):
        GlobalGait(servo_control="force", load_low=2.0, load_high=1.0)
    with pytest.raises(ValueError, match="servo_control must be one of"):
        GlobalGait(servo_control="pressure")
    with pytest.raises(ValueError, match="CompressionParams.control must be one of"):
        CompressionParams(control="pressure")
