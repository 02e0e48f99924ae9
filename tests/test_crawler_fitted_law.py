"""The scene with a real fitted `fe_surrogate.law.force_law.ForceLaw` and its numba kernel.

The law is fitted (fe_surrogate.law.fit) to samples of the analytic TEST law,
so its equilibria are known to the fit accuracy; the point is the plumbing:
`LatticeLaw.from_force_law` -> `make_kernel` inside the physics step, and the
law's states (crawler.robot.law) computed from a real `ForceLaw`.
"""

import mujoco
import numpy as np
import pytest

from crawler.gaits.definitions import control_table, switch_cycle
from crawler.robot.law import LatticeLaw
from crawler.robot.states import local_switching, rest_state
from crawler.robot.params import SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw

force_fit = pytest.importorskip("fe_surrogate.law.fit")
TEST_LAW = AnalyticTestLaw()
LO, HI = (0.0, -0.1, -0.5), (0.15, 0.4, 0.6)


@pytest.fixture(scope="module")
def scene():
    x = np.random.default_rng(0).uniform(LO, HI, (6000, 3))
    w, *grad, _ = TEST_LAW.evaluate(x[:, 0], x[:, 1], x[:, 2])
    samples = force_fit.ForceSamples(x[:, 0], x[:, 1], x[:, 2], w, np.stack(grad, axis=1), np.ones(len(x), bool))
    options = force_fit.FitOptions(box=(LO, HI), n_intervals=(4, 10, 6), symmetric_in_gamma=False, smoothing=1e-12)
    law = LatticeLaw.from_force_law(force_fit.fit(samples, options), name="fitted analytic test law")
    return CrawlerScene(SceneParams(), law)


def test_fitted_kernel_and_numpy_law_give_the_same_trajectory(scene):
    start = scene.make_data().ctrl.copy()
    controls = control_table(scene.actuator_names, start, switch_cycle(6.0, 6.0), scene.model.opt.timestep)[:3000]
    paths = []
    for compiled in (True, False):
        data, path = scene.make_data(), []
        for ctrl in controls:
            data.ctrl[:] = ctrl
            scene.step(data) if compiled else scene.step_reference(data)
            path.append(data.qpos.copy())
        paths.append(np.array(path))
    assert scene.reduced(data)[1] > 0.1  # switched to the sheared state
    np.testing.assert_allclose(paths[0], paths[1], rtol=0, atol=1e-9)


def test_stride_is_the_fitted_law_sheared_rest_state(scene):
    lattice = scene.params.robot.lattice
    eps = lattice.compression
    gamma_s = TEST_LAW.sheared_gamma(eps)
    sheared, _ = rest_state(scene.law, eps, start=(gamma_s, TEST_LAW.rest_delta_bar(eps, gamma_s)))
    data = scene.make_data()
    controls = control_table(scene.actuator_names, data.ctrl.copy(), switch_cycle(6.0, 6.0), scene.model.opt.timestep)
    with scene.lattice():
        for ctrl in controls:
            data.ctrl[:] = ctrl
            mujoco.mj_step(scene.model, data)
    stride = (sheared - scene.home.gamma) * lattice.length
    assert -scene.qpos(data, "glide_bottom") == pytest.approx(stride, rel=0.01)
    assert scene.warnings(data) == {} and scene.ledger(data).outside_evaluations == 0


def test_fitted_law_switching_matches_the_analytic_one(scene):
    """The fit's (4, 10, 6) cubic intervals give the switching forces to ~2.4% and the states to ~1e-4;
    its symmetric well is unstable at eps < 0.02 (the analytic law has no shear stiffness at eps = 0),
    which the natural rest path passes through."""
    eps = scene.params.robot.lattice.compression
    s = local_switching(scene.law, eps)
    g, f = TEST_LAW.sheared_gamma(eps), TEST_LAW.switch_force_bar(eps)
    assert s.symmetric == pytest.approx((0.0, TEST_LAW.rest_delta_bar(eps, 0.0)), abs=1e-4)
    assert s.sheared == pytest.approx((g, TEST_LAW.rest_delta_bar(eps, g)), abs=1e-4)
    assert s.forward.force == pytest.approx(f, rel=0.03) and s.back.force == pytest.approx(-f, rel=0.03)
    assert (scene.home.gamma, scene.home.delta_bar) == s.symmetric  # the scene's home is the natural rest state
