"""The FE stance modes in the MuJoCo robot (crawler.experiments.modes): the linearization is the
stepped simulator's, and the simulated frequencies and damping ratios meet FE and the loss model."""
from __future__ import annotations

import pytest

from crawler.experiments.modes import (DAMPING_TOLERANCE, FREQUENCY_TOLERANCE, linearize, load_fe_modes,
                                       mode_table, modes, ring_down, stance_data, stance_scene)
from crawler.robot.law import LatticeLaw
from crawler.robot.states import rest_state
from fe_surrogate.law.force_law import ASSETS_DIR


@pytest.fixture(scope="module")
def table():
    return mode_table()


def test_linearization_matches_a_ring_down_of_the_stepped_simulation():
    """Robot design, symmetric stance: kick the top fixture (bottom held), fit frequency and decay of
    the stepped MuJoCo run (lattice callback, glide damping included) against the linear model's
    eigenvalues with the same damping."""
    fe = load_fe_modes()
    st = fe["designs"]["robot"]["states"][0]["state"]
    law = LatticeLaw.load(ASSETS_DIR / "force_law_robot.json")
    scene = stance_scene("robot", st["eps"], law, "local", timestep=2.5e-4)
    gamma, dbar = rest_state(scene.law, st["eps"], start=(st["gamma"], st["delta_bar"]))
    data = stance_data(scene, gamma, dbar)
    M, C, K = linearize(scene, data, glide=True)
    shear = next(r for r in modes(M, C, K) if r["kind"] == "shear")
    rung = ring_down(scene, data, "glide_top", 1e-3, 5.0 / shear["hz"])
    assert rung["hz"] == pytest.approx(shear["hz"], rel=0.01)
    assert rung["damping_ratio"] == pytest.approx(shear["damping_ratio"], rel=0.05)


def test_every_stance_has_shear_and_hole_rows_for_both_designs(table):
    keys = {(r["design"], r["state"], r["mode"]) for r in table}
    fe = load_fe_modes()
    for design in ("robot", "baseline"):
        for s in fe["designs"][design]["states"]:
            for mode in ("shear", "hole opening"):
                assert (design, s["state"]["name"], mode) in keys


def test_simulated_frequencies_within_tolerance_of_fe(table):
    bad = [(r["design"], r["state"], r["mode"], r["rel_err"]) for r in table if abs(r["rel_err"]) > FREQUENCY_TOLERANCE]
    assert not bad


def test_simulated_damping_ratios_within_tolerance_of_the_loss_model(table):
    bad = [(r["design"], r["state"], r["mode"], r["damping_rel_err"]) for r in table
           if abs(r["damping_rel_err"]) > DAMPING_TOLERANCE]
    assert not bad


def test_callback_applies_the_hysteretic_damping_of_the_reference_path():
    """At a moving, sheared state the compiled callback's lattice force equals the coupling's reference
    (law gradient + the hysteretic damping matrix), and every mode of the linearization there has the
    loss model's damping ratio eta / 2 (the matrix is built for that; the exact Hessian)."""
    import mujoco
    import numpy as np

    from crawler.robot.params import RobotParams, SceneParams
    from crawler.robot.scene import CrawlerScene

    law = LatticeLaw.load(ASSETS_DIR / "force_law_robot.json")
    scene = CrawlerScene(SceneParams(robot=RobotParams(glide_damping=0.0)), law)
    sheared = load_fe_modes()["designs"]["robot"]["states"][1]["state"]
    gamma, dbar = rest_state(scene.law, sheared["eps"], start=(sheared["gamma"], sheared["delta_bar"]))
    data = stance_data(scene, gamma, dbar)
    data.qvel[scene.joints["glide_top"].dof] = 0.01
    data.qvel[scene.joints["delta"].dof] = -0.02
    with scene.lattice():
        mujoco.mj_forward(scene.model, data)
    r = scene.reduced(data)
    _, *grad, _ = scene.law.evaluate(*r)
    grad = np.array(grad, dtype=float)
    hessian = np.asarray(scene.law.hessian(*r), dtype=float)
    elastic, damping = scene.coupling.generalized_force(grad, data.qvel, hessian)
    np.testing.assert_allclose(data.qfrc_passive, elastic + damping, rtol=1e-12, atol=1e-12)
    assert np.all(scene.coupling.modal_mass[1:] > 0) and scene.coupling.modal_mass[0] == 0  # no u_a joint (local)
    data.qvel[:] = 0.0
    M, C, K = linearize(scene, data)
    assert abs(K[0, 1]) > 0.1 * np.sqrt(K[0, 0] * K[1, 1])  # coupled shear and opening
    for mode in modes(M, C, K):
        assert mode["damping_ratio"] == pytest.approx(scene.params.robot.lattice.loss_factor / 2, rel=1e-3)
