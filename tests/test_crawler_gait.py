"""Quasi-static checks of the local gait with the analytic TEST law."""

import mujoco
import numpy as np
import pytest

from crawler.gaits import Phase, control_table, switch_cycle
from crawler.params import SceneParams
from crawler.scene import CrawlerScene
from crawler.testing import AnalyticTestLaw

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
