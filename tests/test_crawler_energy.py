"""The in-step energy ledger: each term against an independent per-step sum, and the
energy balance over a scripted switch cycle at the default time step, for Euler and RK4, and its
order in the time step."""

from contextlib import contextmanager

import mujoco
import numpy as np
import pytest

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()


@pytest.fixture(scope="module")
def scene():
    return CrawlerScene(SceneParams(), LAW.lattice_law())


@contextmanager
def integrator(scene, name):
    """The scene's model switched to MuJoCo integrator `name` for the block."""
    saved = scene.model.opt.integrator
    scene.model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}")
    try:
        yield
    finally:
        scene.model.opt.integrator = saved


@pytest.fixture(scope="module")
def cycle(scene):
    start = scene.make_data().ctrl.copy()
    return control_table(scene.actuator_names, start, switch_cycle(6.0, 6.0), scene.model.opt.timestep)


def test_ledger_terms_equal_independent_per_step_sums(scene, cycle):
    """Euler: work = force held during the step x h (v_k + v_{k+1}) / 2, summed in Python."""
    model, data = scene.model, scene.make_data()
    h = model.opt.timestep
    dof = {name: index.dof for name, index in scene.joints.items()}
    act_dof = [dof[model.joint(model.actuator_trnid[i, 0]).name] for i in range(model.nu)]
    positive, net = np.zeros(model.nu), np.zeros(model.nu)
    friction = normal = damping = 0.0
    glides = [dof["glide_top"], dof["glide_bottom"]]
    pads = [dof["pad_top"], dof["pad_bottom"]]
    with scene.lattice():
        for ctrl in cycle[:8000]:
            data.ctrl[:] = ctrl
            before = data.qvel.copy()
            mujoco.mj_step(model, data)
            dq = 0.5 * h * (before + data.qvel)
            work = data.actuator_force * dq[act_dof]
            positive += np.maximum(work, 0.0)
            net += work
            friction += data.qfrc_constraint[glides] @ dq[glides]
            normal += data.qfrc_constraint[pads] @ dq[pads]
            damping -= (model.dof_damping * data.qvel) @ dq
    ledger = scene.ledger(data)
    assert ledger.steps == 8000
    np.testing.assert_allclose(ledger.actuator_work_positive, positive, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(ledger.actuator_work_net, net, rtol=1e-9, atol=1e-15)
    assert ledger.work_friction == pytest.approx(friction, rel=1e-9, abs=1e-15)
    assert ledger.work_normal == pytest.approx(normal, rel=1e-9, abs=1e-15)
    assert ledger.work_joint_damping == pytest.approx(damping, rel=1e-9, abs=1e-15)
    assert ledger.elastic_energy == pytest.approx(scene.elastic_energy(data), rel=1e-12)
    assert ledger.actuator("bellow")[0] > 1e-3  # the push did work (J)


def _switch_cycle_ledger(scene, cycle, name):
    data = scene.make_data()
    with scene.lattice(), integrator(scene, name):
        for ctrl in cycle:
            data.ctrl[:] = ctrl
            mujoco.mj_step(scene.model, data)
    return scene.ledger(data)


@pytest.mark.parametrize("name", ["Euler", "RK4"])
def test_energy_balance_closes_over_a_switch_cycle(scene, cycle, name):
    """The kinetic energy closes exactly; what is left is the elastic quadrature error, O(h^2): measured
    3.5e-5 of the positive actuation work at 1 ms, 1.42e-4 at the default 2 ms (both integrators)."""
    ledger = _switch_cycle_ledger(scene, cycle, name)
    assert ledger.steps == len(cycle)
    h_ms = scene.model.opt.timestep / 1e-3
    assert abs(ledger.balance_error) < 4e-5 * h_ms**2 * ledger.actuation_work_positive
    # a full cycle returns to the symmetric rest state: the net drive work was dissipated
    assert ledger.elastic_energy == pytest.approx(ledger.elastic_energy_start, rel=1e-6)
    assert ledger.kinetic_energy < 1e-9
    assert ledger.dissipated > 0.0 and ledger.work_friction <= 0.0
    assert ledger.drive_work_net == pytest.approx(ledger.dissipated - ledger.pad_work_net, rel=0.02)


@pytest.mark.parametrize("name", ["Euler", "RK4"])
def test_forward_calls_between_steps_do_not_double_count(scene, cycle, name):
    plain, probed = scene.make_data(), scene.make_data()
    with scene.lattice(), integrator(scene, name):
        for k, ctrl in enumerate(cycle[:3000]):
            for data in (plain, probed):
                data.ctrl[:] = ctrl
                mujoco.mj_step(scene.model, data)
            if k % 7 == 0:
                mujoco.mj_forward(scene.model, probed)
    a, b = scene.ledger(plain), scene.ledger(probed)
    np.testing.assert_allclose(a.actuator_work_positive, b.actuator_work_positive, rtol=1e-9)
    assert a.steps == b.steps == 3000
    assert a.balance_error == pytest.approx(b.balance_error, rel=1e-6, abs=1e-12)


def test_ledger_restarts_on_reset(scene, cycle):
    data = scene.make_data()
    scene.step(data, 100)
    assert scene.ledger(data).steps == 100
    scene.reset(data)
    ledger = scene.ledger(data)
    assert ledger.steps == 0 and ledger.actuation_work_positive == 0.0
    assert ledger.elastic_energy == ledger.elastic_energy_start == pytest.approx(scene.elastic_energy(data))


@pytest.mark.parametrize("name", ["Euler", "RK4"])
def test_the_balance_error_is_second_order_in_the_time_step(scene, cycle, name):
    """Halving the step quarters what is left of the balance (the elastic work's quadrature error)."""
    h = scene.model.opt.timestep
    fine = CrawlerScene(SceneParams(timestep=0.5 * h), LAW.lattice_law())
    fine_cycle = control_table(fine.actuator_names, fine.make_data().ctrl.copy(), switch_cycle(6.0, 6.0), 0.5 * h)
    coarse, halved = _switch_cycle_ledger(scene, cycle, name), _switch_cycle_ledger(fine, fine_cycle, name)
    assert 3.5 < coarse.balance_error / halved.balance_error < 4.5
