"""The crawler.lattice engine plugin applies the same lattice force as the law's Python evaluator and
the compiled callback, with no mjcb_passive installed, in `mujoco.rollout` threads; each model carries
its own law."""

import ast
import contextlib
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from crawler.robot.callback import model_constants
from crawler.robot.plugin import build as plugin_build
from crawler.robot.plugin.build import PluginBuildError, compiler, load
from crawler.robot.plugin.model import NUMERIC, fitted_law, law_vector, plugin_model, plugin_xml, with_plugin, write_scene
from crawler.robot.ledger import USERDATA
from crawler.robot.scene import shear_tilt
from crawler.robot.testing import AnalyticTestLaw
from envs import GLOBAL_ENV_KWARGS
from envs.crawler_v0 import CrawlerEnv

ROOT = Path(__file__).resolve().parents[1]
ENV_STEPS = 100  # env steps of 20 ms: 2 s of random bellow and pad commands
FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
pytestmark = [
    pytest.mark.skipif(compiler() is None, reason="no C compiler (cc, gcc, clang or $CC) to build the plugin"),
    pytest.mark.filterwarnings("ignore::fe_surrogate.law.force_law.OutOfDomainWarning"),  # the random states leave the domain
]


def _env_scene(**kwargs):
    """The scene an env of `kwargs` runs (the env closed again: its callback is not left installed)."""
    env = CrawlerEnv(**kwargs)
    env.close()
    return env.scene


@pytest.fixture(scope="module")
def scene():
    return _env_scene(law="robot")


@pytest.fixture(scope="module")
def model(scene):
    return plugin_model(scene)


def _random_states(scene, rng, n):
    """States around home: small and large excursions (outside the law's domain too), random velocities."""
    home = scene.make_data()
    scale = np.array([1e-3, 1e-2, 4e-2])[rng.integers(0, 3, n)]
    qpos = home.qpos + rng.normal(size=(n, scene.model.nq)) * scale[:, None]
    qvel = rng.normal(0.0, 0.05, size=(n, scene.model.nv))
    qvel[::7] = 0.0  # at rest: no hysteretic damping term
    return qpos, qvel


def _reference_force(scene, qpos, qvel):
    """The lattice's generalized force from the law's numpy evaluator (the reference stepping path)."""
    c, law = scene.coupling, scene.law
    r = c.reduced(qpos)
    gradient = np.array(law.evaluate(r[0], r[1], r[2])[1:4], dtype=float)
    elastic, damping = c.generalized_force(gradient, qvel, np.asarray(law.hessian(r[0], r[1], r[2]), dtype=float))
    return elastic + damping


def _passive(model, data, qpos, qvel):
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, data)
    return data.qfrc_passive.copy()


def _check_forces(scene, model, rng, n):
    """Plugin force == the Python evaluator's == the callback's at n random states (1e-10 of the largest entry)."""
    qpos, qvel = _random_states(scene, rng, n)
    unregistered = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)  # the callback leaves it alone
    plugin, bare, registered = mujoco.MjData(model), mujoco.MjData(unregistered), mujoco.MjData(scene.model)
    outside = 0
    for q, v in zip(qpos, qvel):
        lattice = _passive(model, plugin, q, v) - _passive(unregistered, bare, q, v)  # MuJoCo's own passive forces removed
        expected = _reference_force(scene, q, v)
        assert np.abs(expected).max() > 1e-3  # N: the lattice acts
        np.testing.assert_allclose(lattice, expected, rtol=0, atol=1e-10 * np.abs(expected).max())
        with scene.lattice():
            callback = _passive(scene.model, registered, q, v)
        np.testing.assert_allclose(_passive(model, plugin, q, v), callback, rtol=0, atol=1e-10 * np.abs(callback).max())
        outside += bool(scene.law.evaluate(*scene.coupling.reduced(q))[4])
    assert 3 < outside < len(qpos) - 3  # both the spline and its outside extension were exercised


def test_plugin_force_equals_the_python_law_and_the_callback(scene, model):
    _check_forces(scene, model, np.random.default_rng(19), 60)


@pytest.fixture(scope="module")
def env_run(scene):
    """An env run of random commands: (initial FULLPHYSICS state, per-physics-step controls, qpos after
    each env step, the final userdata (energy ledger), frame_skip)."""
    env = CrawlerEnv(law="robot")
    assert env.scene is scene
    env.reset(seed=3)
    state0 = np.zeros(mujoco.mj_stateSize(env.model, FULL))
    mujoco.mj_getState(env.model, env.data, state0, FULL)
    rng = np.random.default_rng(3)
    ctrl, path = [], []
    for _ in range(ENV_STEPS):
        env.step(rng.uniform(env.action_space.low, env.action_space.high))
        ctrl.append(env.data.ctrl.copy())
        path.append(env.data.qpos.copy())
    userdata = env.data.userdata.copy()
    env.close()
    return state0, np.repeat(np.array(ctrl), env.frame_skip, axis=0), np.array(path), userdata, env.frame_skip


def test_the_plugin_books_the_callbacks_energy_ledger(scene, model, env_run):
    """Stepped like the env (keyframe reset, mj_forward, mj_step, then one more force evaluation at the
    reached state flagged book_only, which books the last substep and applies no force: the env calls
    the callback, here mj_passive runs the plugin), the plugin model's userdata is the env's."""
    _, controls, _, userdata, frame_skip = env_run
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    for ctrl in controls[::frame_skip]:
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data, frame_skip)
        data.userdata[USERDATA["book_only"]] = 1.0
        mujoco.mj_passive(model, data)
    assert data.userdata[USERDATA["book_only"]] == 0.0  # the plugin cleared the flag
    bare = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    own = _passive(bare, mujoco.MjData(bare), data.qpos, data.qvel)  # MuJoCo's own passive forces only
    np.testing.assert_array_equal(data.qfrc_passive, own)  # the book-only evaluation added no lattice force
    assert userdata[USERDATA["steps"]] == len(controls)
    assert np.abs(userdata[USERDATA["work_lattice_elastic"] : USERDATA["qvel_start"]]).max() > 1e-6  # J: works were booked
    np.testing.assert_allclose(data.userdata, userdata, rtol=0, atol=1e-10 * np.abs(userdata).max())
    assert scene.ledger(data).steps == len(controls)  # the scene's reader reads a plugin model's ledger


def test_rollout_threads_with_the_plugin_follow_the_env(scene, model, env_run):
    state0, controls, path, _, frame_skip = env_run
    assert mujoco.get_mjcb_passive() is None  # the plugin alone applies the lattice
    states, _ = rollout.rollout(model, [mujoco.MjData(model) for _ in range(2)], np.stack([state0] * 4), np.stack([controls] * 4))
    qpos = slice(1, 1 + model.nq)  # FULLPHYSICS state: time, qpos, qvel, act
    for trajectory in states:
        np.testing.assert_allclose(trajectory[frame_skip - 1 :: frame_skip, qpos], path, rtol=0, atol=1e-9)
    bare = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    free, _ = rollout.rollout(bare, [mujoco.MjData(bare)], state0[None], controls[None])
    assert np.abs(free[0, frame_skip - 1 :: frame_skip, qpos] - path).max() > 1e-4  # the lattice mattered


def test_each_model_carries_its_own_law(scene, model):
    """A second model with a stiffer copy of the law (coefficients doubled) gets twice the elastic force."""
    law = fitted_law(scene.law)
    vector = law_vector(law, model_constants(scene.model, scene.coupling), 0.0)
    stiffer = vector.copy()
    head = len(vector) - law.coefficients.size - law.kernel_data().occupancy.size  # the coefficients come last but one
    stiffer[head : head + law.coefficients.size] *= 2.0
    other = mujoco.MjModel.from_xml_string(with_plugin(scene.xml, stiffer), scene.assets)
    bare = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    q = scene.make_data().qpos.copy()
    q[scene.joints["glide_top"].qpos] += 2e-3
    v = np.zeros(scene.model.nv)
    once = _passive(model, mujoco.MjData(model), q, v) - _passive(bare, mujoco.MjData(bare), q, v)
    twice = _passive(other, mujoco.MjData(other), q, v) - _passive(bare, mujoco.MjData(bare), q, v)
    np.testing.assert_allclose(twice, 2.0 * once, rtol=1e-12, atol=1e-12)


def test_bad_plugin_models_are_refused(scene):
    load()
    xml = plugin_xml(scene)
    broken = xml.replace(f'name="{NUMERIC}" size="', f'name="{NUMERIC}_other" size="')
    with pytest.raises(ValueError, match="model has no custom numeric 'crawler_lattice'"):
        mujoco.MjModel.from_xml_string(broken, scene.assets)  # the compiler's MjData runs the plugin's init
    vector = law_vector(fitted_law(scene.law), model_constants(scene.model, scene.coupling), 0.0)
    with pytest.raises(ValueError, match="its header says"):
        mujoco.MjModel.from_xml_string(with_plugin(scene.xml, vector[:-1]), scene.assets)
    with pytest.raises(ValueError, match="fitted force laws only"):
        fitted_law(AnalyticTestLaw().lattice_law())
    with pytest.raises(ValueError, match="already has a custom numeric"):
        with_plugin(xml, np.zeros(3))


def test_the_entry_point_gives_any_host_the_lattice(scene, model, tmp_path):
    """A fresh process that only imports mujoco (as `python -m mujoco.viewer` does) loads the plugin through
    the `mujoco.plugins` entry point declared in pyproject.toml (here from a stand-in dist-info) and gets
    the lattice force of a written scene."""
    tomllib = pytest.importorskip("tomllib", reason="reading pyproject.toml needs Python >= 3.11")
    path = write_scene(scene, tmp_path / "scene")
    info = tmp_path / "site" / "crawler_lattice_probe-0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: crawler-lattice-probe\nVersion: 0\n")
    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["entry-points"]["mujoco.plugins"]
    (info / "entry_points.txt").write_text("[mujoco.plugins]\n" + "".join(f"{k} = {v}\n" for k, v in entry.items()))
    probe = (
        "import mujoco; m = mujoco.MjModel.from_xml_path(%r); d = mujoco.MjData(m); "
        "mujoco.mj_resetDataKeyframe(m, d, 0); d.qpos[m.joint('glide_top').qposadr[0]] += 2e-3; "
        "mujoco.mj_forward(m, d); print(repr(d.qfrc_passive.tolist()))" % str(path)
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(ROOT)])}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120)
    assert done.returncode == 0, done.stderr
    q = scene.make_data().qpos.copy()
    q[scene.joints["glide_top"].qpos] += 2e-3
    bare = mujoco.MjModel.from_xml_string(scene.xml, scene.assets)
    expected = _passive(model, mujoco.MjData(model), q, np.zeros(scene.model.nv))
    assert np.abs(expected - _passive(bare, mujoco.MjData(bare), q, np.zeros(scene.model.nv))).max() > 1e-3
    np.testing.assert_allclose(ast.literal_eval(done.stdout.strip()), expected, rtol=0, atol=1e-12)


def test_no_compiler_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-for-crawler")
    assert plugin_build.compiler() is None
    with pytest.raises(PluginBuildError, match="needs a C compiler"):
        plugin_build.build()


def test_the_global_gait_carries_its_shear_tilt_and_compression():
    """The global env (baseline law, shear bias, compression servo): the plugin's force is the callback's."""
    scene = _env_scene(**GLOBAL_ENV_KWARGS)
    assert shear_tilt(scene.law) != 0.0 and "compress" in scene.joints
    _check_forces(scene, plugin_model(scene), np.random.default_rng(7), 30)


@pytest.mark.parametrize("integrator", ["mjINT_RK4", "mjINT_IMPLICITFAST"])
def test_ledger_and_trajectory_match_the_callback_for_other_integrators(scene, model, env_run, integrator):
    """RK4 (four evaluations per step, the ledger's stage logic) and implicitfast: plugin == callback."""
    _, controls, _, _, frame_skip = env_run
    chosen = getattr(mujoco.mjtIntegrator, integrator)
    saved = scene.model.opt.integrator
    scene.model.opt.integrator = model.opt.integrator = chosen
    try:
        runs = []
        for m, installed in ((scene.model, scene.lattice), (model, contextlib.nullcontext)):
            data = mujoco.MjData(m)
            mujoco.mj_resetDataKeyframe(m, data, m.key("home").id)
            with installed():
                for ctrl in controls[: 500 : frame_skip]:
                    data.ctrl[:] = ctrl
                    mujoco.mj_step(m, data, frame_skip)
            runs.append(data)
    finally:
        scene.model.opt.integrator = model.opt.integrator = saved
    callback, plugin = runs
    assert callback.userdata[USERDATA["steps"]] == 500 - 1  # the last step is booked at the next evaluation
    np.testing.assert_allclose(plugin.qpos, callback.qpos, rtol=0, atol=1e-10)
    np.testing.assert_allclose(plugin.userdata, callback.userdata, rtol=0, atol=1e-10 * np.abs(callback.userdata).max())
