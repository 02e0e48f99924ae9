"""Quasi-static checks of the local gait with the analytic TEST law, and the law's default local gait."""

import dataclasses

import mujoco
import numpy as np
import pytest

from crawler.gaits.definitions import LocalGait, Phase, control_table, switch_cycle
from crawler.gaits.for_law import FITTED_LAW_TIMING, local_gait_for
from crawler.gaits.run import evaluate_point
from crawler.robot.params import LatticeParams, SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw

LAW = AnalyticTestLaw()


@pytest.fixture(scope="module")
def scene():
    return CrawlerScene(SceneParams(), LAW.lattice_law())


def _run(scene, phases):
    data = scene.make_data()
    table = control_table(scene.actuator_names, data.ctrl.copy(), phases, scene.model.opt.timestep)
    with scene.lattice():
        for ctrl in table:
            data.ctrl[:] = ctrl
            mujoco.mj_step(scene.model, data)
    assert scene.warnings(data) == {}
    return data


def _switch_force(scene):
    """The analytic switching force of the test law in newtons."""
    lattice = scene.params.robot.lattice
    return LAW.switch_force_bar(lattice.compression) * lattice.energy_scale / (2 * lattice.hole_radius)


def test_slow_switch_cycle_moves_the_robot_by_the_sheared_gamma_times_H(scene):
    data = _run(scene, switch_cycle(6.0, 6.0))
    lattice = scene.params.robot.lattice
    stride = LAW.sheared_gamma(lattice.compression) * lattice.length
    for fixture in ("glide_top", "glide_bottom"):
        assert -scene.qpos(data, fixture) == pytest.approx(stride, rel=0.01)
    assert scene.reduced(data)[1] == pytest.approx(0.0, abs=1e-4)


@pytest.mark.parametrize("factor, switches", [(0.9, False), (1.1, True)])
def test_the_bellow_switches_the_lattice_at_the_analytic_force(scene, factor, switches):
    push = factor * _switch_force(scene)
    phases = (Phase(0.5, (("pad_bottom", 0.0),)), Phase(6.0, (("bellow", push),), 2.0), Phase(3.0, (("bellow", 0.0),), 1.0))
    data = _run(scene, phases)
    gamma = scene.reduced(data)[1]
    expected = LAW.sheared_gamma(scene.params.robot.lattice.compression) if switches else 0.0
    assert gamma == pytest.approx(expected, abs=1e-3)


def test_local_gait_for_matches_a_fitted_law_and_keeps_the_test_fixture_defaults():
    """A LatticeLaw (fitted, as a file law would be) gets LocalGait.for_law with the fitted-law timing (given
    fields win); the TEST fixture object LocalGait()."""
    lattice = dataclasses.replace(LatticeParams(), compression=0.05)
    gait = local_gait_for(LAW.lattice_law(), lattice, direction=-1, bellow_hold=2.0)
    assert gait == LocalGait.for_law(LAW.lattice_law(), lattice, **{**FITTED_LAW_TIMING, "bellow_hold": 2.0}, direction=-1)
    newtons = lattice.energy_scale / (2 * lattice.hole_radius)
    assert gait.push_force == pytest.approx(1.1 * LAW.switch_force_bar(0.05) * newtons, rel=1e-4)
    assert local_gait_for(LAW, lattice, pad_time=0.1) == LocalGait(pad_time=0.1)


class _RecordedRun:
    """Stands in for run_gait: records (gait, env kwargs) and returns itself with an empty summary."""

    def __init__(self):
        self.calls = []

    def __call__(self, gait, **kwargs):
        self.calls.append((gait, kwargs["env"]))
        return self

    def summary(self):
        return {}


def test_sweep_point_gait_follows_the_law_unless_every_field_is_given(monkeypatch):
    """evaluate_point's local gait: the law's (at the point's compression) for the fields not given."""
    import crawler.gaits.run as gait_run

    run = _RecordedRun()
    monkeypatch.setattr(gait_run, "run_gait", run)
    law = LAW.lattice_law()
    evaluate_point({"compression": 0.05, "bellow_pull_N": 3.0, "law": law})
    lattice = dataclasses.replace(LatticeParams(), compression=0.05)
    assert run.calls[-1][0] == dataclasses.replace(LocalGait.for_law(law, lattice, **FITTED_LAW_TIMING), pull_force=3.0)
    assert run.calls[-1][1]["compression"] == 0.05
    no_cycle = PitchforkTestLaw().lattice_law()  # no local switching cycle: only a fully given gait runs
    evaluate_point({"bellow_push_N": 2.0, "bellow_pull_N": 1.0, "shear_sign": -1, "law": no_cycle})
    assert run.calls[-1][0] == LocalGait(push_force=2.0, pull_force=1.0, shear_sign=-1, **FITTED_LAW_TIMING,
                                         made_for=no_cycle.name)
    evaluate_point({"bellow_push_N": 2.0, "law": LAW})  # a TEST fixture: LocalGait's own defaults
    assert run.calls[-1][0] == LocalGait(push_force=2.0)
    with pytest.raises(ValueError, match="bellow-force path"):
        evaluate_point({"bellow_push_N": 2.0, "law": no_cycle})
    with pytest.raises(ValueError, match="do not apply to the global gait"):
        evaluate_point({"gait": "global", "shear_sign": 1})
