"""Scenes compile, step cleanly, hold only what their gait needs, and read state by name."""

import subprocess
import sys

import mujoco
import numpy as np
import pytest

from crawler.robot.mjcf import SceneContent
from crawler.robot.states import rest_state
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()


@pytest.fixture(scope="module", params=["local", "global"])
def scene(request):
    return CrawlerScene(SceneParams(gait=request.param), LAW.lattice_law())


def _controls(scene, t):
    """Deterministic commands: pads alternate, the drive oscillates (no switching)."""
    ctrl = np.zeros(scene.model.nu)
    ctrl[scene.actuators["pad_top"]] = 1.0 if t < 1.0 else 0.0
    ctrl[scene.actuators["pad_bottom"]] = 0.0 if t < 1.0 else 1.0
    if "bellow" in scene.actuators:
        ctrl[scene.actuators["bellow"]] = 2.0 * np.sin(2 * np.pi * t)
    else:
        ctrl[scene.actuators["compress"]] = 1e-3 * np.sin(2 * np.pi * t)
    return ctrl


def test_scene_steps_with_zero_warnings(scene):
    data = scene.make_data()
    with scene.lattice():
        for k in range(2000):
            data.ctrl[:] = _controls(scene, k * scene.model.opt.timestep)
            mujoco.mj_step(scene.model, data)
    assert scene.warnings(data) == {}
    assert np.all(np.isfinite(data.qpos))
    assert scene.ledger(data).outside_evaluations == 0


def _trajectory(scene, steps=2000):
    data = scene.make_data()
    states = np.empty((steps, scene.model.nq + scene.model.nv))
    with scene.lattice():
        for k in range(steps):
            data.ctrl[:] = _controls(scene, k * scene.model.opt.timestep)
            mujoco.mj_step(scene.model, data)
            states[k] = np.concatenate((data.qpos, data.qvel))
    return states, data.userdata.copy()  # the energy ledger's raw record


def test_a_scene_without_visuals_has_the_same_trajectory(scene):
    """Leaving the visual geoms out (SceneContent(visuals=False)) changes nothing in the physics: the
    trajectory and the energy ledger are bit for bit the full scene's."""
    bare = CrawlerScene(scene.params, LAW.lattice_law(), content=SceneContent(visuals=False))
    assert bare.model.ngeom < scene.model.ngeom and np.all(bare.model.geom_group != 2)
    full_states, full_ledger = _trajectory(scene)
    bare_states, bare_ledger = _trajectory(bare)
    assert np.array_equal(full_states, bare_states)
    assert np.array_equal(full_ledger, bare_ledger)


def test_scene_content_leaves_out_pad_contacts_and_the_servo():
    one_pad = CrawlerScene(SceneParams(), LAW.lattice_law(), content=SceneContent(pad_contacts=("pad_bottom",)))
    pair = {one_pad.model.pair_geom1[0], one_pad.model.pair_geom2[0]}
    assert one_pad.model.npair == 1 and pair == {one_pad.model.geom("pad_bottom").id, one_pad.model.geom("worktop").id}
    assert "pad_top" not in {one_pad.model.geom(i).name for i in range(one_pad.model.ngeom)}
    nothing = CrawlerScene(SceneParams(), LAW.lattice_law(), content=SceneContent(visuals=False, pad_contacts=()))
    assert nothing.model.npair == 0 and nothing.model.ngeom == 0
    fixed = CrawlerScene(SceneParams(gait="global"), LAW.lattice_law(), content=SceneContent(servo=False))
    assert "compress" not in fixed.joints and set(fixed.actuators) == {"pad_top", "pad_bottom"}
    for bad in ({"pad_contacts": ("pad_left",)}, {"pad_contacts": ("pad_top", "pad_top")}, {"visuals": 1}):
        with pytest.raises(ValueError, match="SceneContent"):
            SceneContent(**bad)


def test_scene_holds_only_what_its_gait_needs(scene):
    joints, actuators = set(scene.joints), set(scene.actuators)
    common = {"glide_top", "glide_bottom", "pad_top", "pad_bottom", "delta"}
    if scene.params.gait == "local":
        assert joints == common and actuators == {"pad_top", "pad_bottom", "bellow"}
    else:
        assert joints == common | {"compress"} and actuators == {"pad_top", "pad_bottom", "compress"}
    model = scene.model
    assert model.nsensor == 0 and model.nlight == 0 and model.ntex == 0
    assert np.all(model.geom_contype == 0) and np.all(model.geom_conaffinity == 0)
    pairs = {frozenset((model.geom(model.pair_geom1[i]).name, model.geom(model.pair_geom2[i]).name)) for i in range(model.npair)}
    assert pairs == {frozenset(("pad_top", "worktop")), frozenset(("pad_bottom", "worktop"))}


def test_home_keyframe_is_the_law_rest_state(scene):
    data = scene.make_data()
    robot = scene.params.robot
    lattice = robot.lattice
    eps, gamma, dbar = scene.reduced(data)
    assert eps == pytest.approx(lattice.compression, abs=1e-12)
    if scene.params.gait == "local":
        assert (gamma, dbar) == pytest.approx((0.0, -LAW.c_a * lattice.compression), abs=1e-12)
    else:  # the shear bias pair F_b (dimensionless F_b H / E) shears the symmetric rest state towards sign(F_b)
        bias = robot.compression_drive.shear_bias_force * lattice.length / lattice.energy_scale
        assert (gamma, dbar) == pytest.approx(rest_state(scene.law, lattice.compression), abs=1e-12)
        # the lattice's shear force balances the bias: dw/dgamma = bias (of the unbiased law), dw/ddbar = 0
        _, _, w_gamma, w_dbar, _ = LAW.evaluate(eps, gamma, dbar)
        assert (float(w_gamma), float(w_dbar)) == pytest.approx((bias, 0.0), abs=1e-12)
        # compressed from eps = 0 with the bias, the lattice follows the well on the bias side
        assert np.sign(gamma) == np.sign(bias)
    assert data.joint("delta").qpos[0] == pytest.approx(dbar * 2 * lattice.hole_radius)
    assert scene.home.pad_top < 0.0 and scene.home.pad_bottom < 0.0  # pressed into the soft contact
    assert data.ctrl[scene.actuators["pad_top"]] == 1.0 and data.act[scene.actuators["pad_top"]] == 1.0
    # the fixtures' lattice edges are H (1 - eps) apart
    top, bottom = scene.model.body("top"), scene.model.body("bottom")
    mujoco.mj_forward(scene.model, data)
    gap = data.xpos[top.id][1] - data.xpos[bottom.id][1] - scene.params.robot.fixture_width
    assert gap == pytest.approx(lattice.compressed_height, rel=1e-12)


def test_masses_by_name(scene):
    robot = scene.params.robot
    data = scene.make_data()
    mujoco.mj_forward(scene.model, data)
    full = np.zeros((scene.model.nv, scene.model.nv))
    mujoco.mj_fullM(scene.model, data, full)
    glide = robot.fixture_body_mass + robot.pad.mass
    # the top glide: its fixture body (the lattice's top share), carriage and pad; in the global gait
    # also the compression servo's slide (rail_mass) with the fixture
    glide_top = (robot.top_body_mass + robot.carriage_mass + robot.pad.mass
                 + (robot.compression_drive.rail_mass if "compress" in scene.joints else 0.0))
    assert full[scene.joints["glide_bottom"].dof, scene.joints["glide_bottom"].dof] == pytest.approx(glide)
    assert full[scene.joints["glide_top"].dof, scene.joints["glide_top"].dof] == pytest.approx(glide_top)
    assert full[scene.joints["pad_top"].dof, scene.joints["pad_top"].dof] == pytest.approx(robot.pad.mass)
    assert full[scene.joints["delta"].dof, scene.joints["delta"].dof] == pytest.approx(robot.lattice.delta_mass)
    if "compress" in scene.joints:
        j = scene.joints["compress"].dof
        # the slide moves the top fixture (its half lattice and the servo's slide), not the carriage or its pad
        assert full[j, j] == pytest.approx(robot.compression_slide_mass)


def test_lattice_force_is_minus_the_energy_gradient(scene):
    """Generalized force from the coupling equals -dW/dq by central differences."""
    data = scene.make_data()
    data.qpos[scene.joints["glide_top"].qpos] = 0.01
    data.qpos[scene.joints["delta"].qpos] += 0.002
    r = scene.reduced(data)
    _, *grad, _ = scene.law.evaluate(*r)  # global scenes: the law with the shear bias, as the callback applies it
    elastic, _ = scene.coupling.generalized_force(np.array(grad, dtype=float), np.zeros(scene.model.nv))
    for name, index in scene.joints.items():
        step = 1e-7
        data.qpos[index.qpos] += step
        up = scene.elastic_energy(data)
        data.qpos[index.qpos] -= 2 * step
        down = scene.elastic_energy(data)
        data.qpos[index.qpos] += step
        assert elastic[index.dof] == pytest.approx(-(up - down) / (2 * step), rel=1e-6, abs=1e-8), name


def test_importing_crawler_is_light():
    code = "import sys, crawler; bad = [m for m in ('mujoco', 'numba', 'fe_surrogate') if m in sys.modules]; print(bad)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
