"""The TEST force laws (analytic double well, pitchfork): gradients, kernel, rest states and switching force."""

import numpy as np
import pytest

from crawler.robot.states import rest_state
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw

LAW = AnalyticTestLaw()
PITCHFORK = PitchforkTestLaw()
BOTH = pytest.mark.parametrize("law", [LAW, PITCHFORK], ids=["analytic", "pitchfork"])
EPS = 0.06


def _points(n=50, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 0.12, n), rng.uniform(-0.05, 0.3, n), rng.uniform(-0.3, 0.4, n)


@BOTH
def test_gradient_matches_central_differences(law):
    eps, gamma, dbar = _points()
    _, *grad, _ = law.evaluate(eps, gamma, dbar)
    step = 1e-6
    for k, g in enumerate(grad):
        plus, minus = [list((eps, gamma, dbar)) for _ in range(2)]
        plus[k] = plus[k] + step
        minus[k] = minus[k] - step
        fd = (law.evaluate(*plus)[0] - law.evaluate(*minus)[0]) / (2 * step)
        np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-10)


@BOTH
def test_kernel_equals_numpy_evaluate_and_flags_outside(law):
    kernel = law.lattice_law().kernel
    eps, gamma, dbar = _points()
    gamma[:5] = 0.5  # outside the gamma range
    w, we, wg, wd, outside = law.evaluate(eps, gamma, dbar)
    out = np.zeros(4)
    for i in range(eps.size):
        flag = kernel(eps[i], gamma[i], dbar[i], out)
        np.testing.assert_allclose(out, [w[i], we[i], wg[i], wd[i]], rtol=1e-14, atol=1e-16)
        assert flag == int(outside[i])
    assert outside[:5].all() and not outside[5:].any()


@BOTH
def test_kernel_jet_adds_the_exact_hessian(law):
    """With JET_SIZE outputs the kernel also writes the Hessian (w_ee, w_eg, w_ed, w_gg, w_gd, w_dd),
    equal to the numpy hessian; the first four entries are the gradient call's."""
    from fe_surrogate.law.kernel import JET_SIZE

    kernel = law.lattice_law().kernel
    eps, gamma, dbar = _points()
    hess = law.hessian(eps, gamma, dbar)
    jet, four = np.zeros(JET_SIZE), np.zeros(4)
    for i in range(eps.size):
        kernel(eps[i], gamma[i], dbar[i], jet)
        kernel(eps[i], gamma[i], dbar[i], four)
        assert np.array_equal(jet[:4], four)
        expected = [hess[i, a, b] for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))]
        np.testing.assert_allclose(jet[4:], expected, rtol=1e-14, atol=1e-16)


def test_rest_states_are_the_analytic_wells():
    law = LAW.lattice_law()
    gamma_s = LAW.sheared_gamma(EPS)
    assert gamma_s == pytest.approx(0.15)
    symmetric = rest_state(law, EPS)
    sheared = rest_state(law, EPS, start=(0.9 * gamma_s, LAW.rest_delta_bar(EPS, gamma_s) + 0.01))
    assert symmetric == pytest.approx((0.0, -LAW.c_a * EPS), abs=1e-10)
    assert sheared == pytest.approx((gamma_s, LAW.rest_delta_bar(EPS, gamma_s)), abs=1e-10)


@pytest.mark.parametrize("bias", [1e-4, 0.0])
def test_pitchfork_rest_shears_are_its_rest_states_and_buckle_past_eps_c(bias):
    law = PitchforkTestLaw(bias=bias)
    lattice_law = law.lattice_law()
    for eps in (0.02, 0.08):
        for sign in (1, -1):
            gamma = law.rest_gamma(eps, sign)
            start = (gamma + 0.01 * sign, law.rest_delta_bar(eps) + 0.01)
            assert rest_state(lattice_law, eps, start=start) == pytest.approx((gamma, law.rest_delta_bar(eps)), abs=1e-10)
    buckled = np.sqrt(law.k_2 * (0.08 - law.eps_c) / law.k_4)  # the even law's pitchfork branches
    assert law.rest_gamma(0.08) == pytest.approx(buckled, rel=0.05) and law.rest_gamma(0.08, -1) == pytest.approx(-buckled, rel=0.05)
    # below eps_c the bias's linear response, to its cubic correction k_4 gamma^2 / (k_2 (eps_c - eps)) ~ 2e-3
    assert law.rest_gamma(0.02) == pytest.approx(bias / (law.k_2 * (law.eps_c - 0.02)), rel=5e-3, abs=1e-12)


def test_rest_state_rejects_the_barrier_top():
    with pytest.raises(ValueError, match="unstable"):
        g = 0.5 * LAW.sheared_gamma(EPS)
        rest_state(LAW.lattice_law(), EPS, start=(g, LAW.rest_delta_bar(EPS, g)))


@pytest.mark.parametrize("factor, has_well", [(0.99, True), (1.01, False)])
def test_hole_force_tilts_the_well_away_at_the_switch_force(factor, has_well):
    """Along the relaxed valley dbar = d(gamma) + f/k_d, dw/dgamma = V'(gamma) - f m: the
    symmetric well survives (a root of dw/dgamma in (0, g/2)) only below f_switch."""
    f = factor * LAW.switch_force_bar(EPS)
    gamma = np.linspace(1e-6, 0.5 * LAW.sheared_gamma(EPS), 20001)
    _, _, w_gamma, _, _ = LAW.evaluate(EPS, gamma, LAW.rest_delta_bar(EPS, gamma) + f / LAW.k_d)
    assert (w_gamma.max() > 0.0) == has_well


def test_bad_coefficients_raise():
    with pytest.raises(ValueError, match="k_g"):
        AnalyticTestLaw(k_g=-1.0)
    with pytest.raises(ValueError, match="gamma_range"):
        AnalyticTestLaw(gamma_range=(0.3, 0.1))
