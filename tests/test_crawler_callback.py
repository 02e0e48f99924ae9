"""The compiled in-step lattice callback: same physics as the Python reference path,
works in rollout threads, serves only registered models, installs and removes safely."""

import ctypes
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from crawler.robot.callback import data_layout
from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()
NSTEP = 3000  # 3 s: the bottom pad lifts and the push snaps the lattice to the sheared state


@pytest.fixture(scope="module")
def scene():
    return CrawlerScene(SceneParams(), LAW.lattice_law())


@pytest.fixture(scope="module")
def controls(scene):
    start = scene.make_data().ctrl.copy()
    return control_table(scene.actuator_names, start, switch_cycle(6.0, 6.0), scene.model.opt.timestep)[:NSTEP]


def _run(scene, controls, step):
    data = scene.make_data()
    path = np.empty((len(controls), scene.model.nq))
    for k, ctrl in enumerate(controls):
        data.ctrl[:] = ctrl
        step(data)
        path[k] = data.qpos
    return path


def test_compiled_callback_and_reference_path_give_the_same_trajectory(scene, controls):
    with scene.lattice():
        compiled = _run(scene, controls, lambda d: mujoco.mj_step(scene.model, d))
    reference = _run(scene, controls, lambda d: scene.step_reference(d))
    gamma = (compiled[:, scene.joints["glide_top"].qpos] - compiled[:, scene.joints["glide_bottom"].qpos]) / 0.1255
    assert gamma[-1] > 0.1  # the run did switch to the sheared state
    np.testing.assert_allclose(compiled, reference, rtol=0, atol=1e-10)


def test_rollout_threads_apply_the_lattice(scene, controls):
    model, spec = scene.model, mujoco.mjtState.mjSTATE_FULLPHYSICS
    start = scene.make_data()
    state0 = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, start, state0, spec)
    with scene.lattice():
        serial = _run(scene, controls, lambda d: mujoco.mj_step(model, d))
        threads = [mujoco.MjData(model) for _ in range(2)]
        states, _ = rollout.rollout(model, threads, np.stack([state0] * 3), np.stack([controls] * 3))
    bare, _ = rollout.rollout(model, threads, state0[None], controls[None])
    qpos = slice(1, 1 + model.nq)  # FULLPHYSICS state: time, qpos, qvel, act
    for trajectory in states:
        np.testing.assert_array_equal(trajectory[:, qpos], serial)
    assert np.abs(bare[0, :, qpos] - serial).max() > 1e-3


def test_unregistered_models_are_left_alone(scene):
    other = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)  # same scene, not registered
    data = mujoco.MjData(other)
    mujoco.mj_resetDataKeyframe(other, data, 0)
    data.qpos[scene.joints["glide_top"].qpos] = 0.01  # sheared: the lattice would push back
    with scene.lattice():
        mujoco.mj_forward(other, data)
    assert np.all(data.qfrc_passive == 0.0)
    assert np.all(data.userdata == 0.0)


def test_registered_model_gets_the_lattice_force(scene):
    data = scene.make_data()
    data.qpos[scene.joints["glide_top"].qpos] = 0.01
    with scene.lattice():
        mujoco.mj_forward(scene.model, data)
    r = scene.reduced(data)
    _, *grad, _ = LAW.evaluate(*r)
    elastic, damping = scene.coupling.generalized_force(np.array(grad, dtype=float), data.qvel)
    np.testing.assert_allclose(data.qfrc_passive, elastic + damping, rtol=1e-14, atol=1e-14)
    assert abs(elastic[scene.joints["glide_top"].dof]) > 0.1  # N


def test_layout_matches_every_located_field(scene):
    layout = data_layout(scene.model)
    data = scene.make_data()
    for name in ("qpos", "qvel", "qfrc_passive", "actuator_force", "qfrc_constraint", "qfrc_bias", "userdata"):
        word = ctypes.c_uint64.from_address(data._address + 8 * getattr(layout, name)).value
        assert word == getattr(data, name).ctypes.data, name


def test_install_is_scoped_nested_and_refuses_foreign_callbacks(scene):
    assert mujoco.get_mjcb_passive() is None
    with scene.lattice():
        with scene.lattice():
            assert mujoco.get_mjcb_passive() is not None
        assert mujoco.get_mjcb_passive() is not None
    assert mujoco.get_mjcb_passive() is None
    with pytest.raises(ZeroDivisionError):
        with scene.lattice():
            1 / 0
    assert mujoco.get_mjcb_passive() is None
    mujoco.set_mjcb_passive(lambda m, d: None)
    try:
        with pytest.raises(RuntimeError, match="another mjcb_passive"):
            with scene.lattice():
                pass
        with pytest.raises(RuntimeError, match="without an mjcb_passive"):
            scene.step_reference(scene.make_data())
    finally:
        mujoco.set_mjcb_passive(None)


def test_a_new_process_loads_the_callback_from_the_disk_cache():
    # the cfunc reaches its registry through process symbols, so it holds no per-process constant:
    # once a process has filled numba's cache, a new one loads it (and its entry) instead of compiling
    script = (
        "from crawler.robot.params import SceneParams\n"
        "from crawler.robot.scene import CrawlerScene\n"
        "from crawler.robot.testing import AnalyticTestLaw\n"
        "import mujoco\n"
        "scene = CrawlerScene(SceneParams(), AnalyticTestLaw().lattice_law())\n"
        "data = scene.make_data()\n"
        "scene.step(data, 10)\n"
        "assert data.userdata[scene._u_nonfinite] == 0.0 and scene.ledger(data).steps == 10\n"
        "print(scene._callback._cfunc.cache_hits)\n"
    )
    runs = [subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True) for _ in range(2)]
    assert runs[1].stdout.split()[-1] == "1", runs[1].stderr
