"""Rest states and switching points of a force law from the law alone (crawler.law), on TEST laws
with analytic answers, and the mode thresholds derived from them (envs.modes)."""

import math
from pathlib import Path

import numpy as np
import pytest

from crawler.law import LatticeLaw
from crawler.law_states import StateSearch, local_switching, rest_state
from crawler.testing import AnalyticTestLaw, PitchforkTestLaw
from envs.modes import LatticeMode, ModeThresholds

LAW = AnalyticTestLaw()
EPS = 0.06

# An even (mirror-symmetric) TEST law: a triple well in shear, V = k gamma^2 (gamma^2 - g^2)^2, and
# a hole that opens with shear squared,
#     w = 1/2 k_a eps^2 + V(gamma) + 1/2 k_d (dbar + c eps - m gamma^2)^2.
# With dbar relaxed under a hole force f the shear sees V - f m gamma^2 (u = gamma^2): the symmetric
# state gamma = 0 loses stability in a pitchfork at f = k g^4 / m, the sheared states gamma = +-g
# (dbar = -c eps + m g^2 unloaded) at the fold u = 2 g^2 / 3, f = -k g^4 / (3 m).
K, G, K_D, M, C, K_A = 3.0, 0.15, 0.1, 1.0, 1.0, 0.5


def _even_evaluate(eps, gamma, dbar):
    eps, gamma, dbar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, dbar)))
    u = gamma * gamma
    e = dbar + C * eps - M * u
    w = 0.5 * K_A * eps**2 + K * u * (u - G**2) ** 2 + 0.5 * K_D * e * e
    w_gamma = 2.0 * K * gamma * (u - G**2) * (3.0 * u - G**2) - 2.0 * M * gamma * K_D * e
    outside = (np.abs(gamma) > 0.4) | (np.abs(dbar) > 0.6) | (eps < 0.0) | (eps > 0.15)
    return w, K_A * eps + C * K_D * e, w_gamma, K_D * e, outside


EVEN = LatticeLaw(name="even triple-well test law", evaluate=_even_evaluate, kernel=None)


# -- rest states ------------------------------------------------------------------------
@pytest.mark.parametrize("eps", [0.0, 0.013, 0.06, 0.12])
def test_natural_rest_state_of_the_analytic_law_is_its_symmetric_well(eps):
    assert rest_state(LAW.lattice_law(), eps) == pytest.approx((0.0, LAW.rest_delta_bar(eps, 0.0)), abs=1e-10)


@pytest.mark.parametrize("bias", [1e-4, -1e-4])
def test_natural_rest_state_follows_the_biased_pitchfork_branch(bias):
    law = PitchforkTestLaw(bias=bias)
    sign = 1 if bias > 0 else -1
    gamma, dbar = rest_state(law.lattice_law(), 0.08)
    assert (gamma, dbar) == pytest.approx((law.rest_gamma(0.08, sign), law.rest_delta_bar(0.08)), abs=1e-10)


def test_natural_rest_state_rejects_the_unbiased_pitchfork_past_its_bifurcation():
    with pytest.raises(ValueError, match="unstable at eps=0.08.*unstable since eps=0.04"):
        rest_state(PitchforkTestLaw(bias=0.0).lattice_law(), 0.08)


def test_rest_state_from_a_guess_relaxes_into_its_basin():
    g = LAW.sheared_gamma(EPS)
    start = (0.55 * g, LAW.rest_delta_bar(EPS, 0.55 * g))  # just past the barrier top at g / 2
    assert rest_state(LAW.lattice_law(), EPS, start) == pytest.approx((g, LAW.rest_delta_bar(EPS, g)), abs=1e-10)


def test_switching_converges_where_energy_decreases_are_below_round_off():
    """A robot-design law fitted during development (tests/data), on which the landing search
    stalled: near the minimum a step's energy decrease is below the round-off of w, so a line
    search on w cannot accept it (|grad w| stayed at 1.1e-12). Plain Newton steps finish it."""
    law = LatticeLaw.load(Path(__file__).parent / "data" / "robot_law_line_search_stall.json")
    switching = local_switching(law, EPS)
    assert switching.forward.force > 0 > switching.back.force
    assert switching.sheared[0] == pytest.approx(0.143, abs=2e-3)


@pytest.mark.parametrize(
    "eps, match",
    [(0.16, "leaves its validity domain at eps=0.15"), (-0.01, "finite number >= 0"), (math.nan, "finite number >= 0")],
)
def test_rest_state_rejects_bad_compressions(eps, match):
    with pytest.raises(ValueError, match=match):
        rest_state(LAW.lattice_law(), eps)


# -- switching --------------------------------------------------------------------------
@pytest.mark.parametrize("eps", [0.04, 0.06])
def test_switching_of_the_analytic_law_is_its_tilted_double_well(eps):
    s = local_switching(LAW.lattice_law(), eps)
    g, f = LAW.sheared_gamma(eps), LAW.switch_force_bar(eps)
    assert s.symmetric == pytest.approx((0.0, LAW.rest_delta_bar(eps, 0.0)), abs=1e-10)
    assert s.sheared == pytest.approx((g, LAW.rest_delta_bar(eps, g)), abs=1e-10) and s.shear_sign == 1
    # the double well tilted by -f m gamma loses a well at gamma = (3 -+ sqrt 3) g / 6, f = +-f_switch
    assert s.forward.force == pytest.approx(f, rel=1e-8) and s.back.force == pytest.approx(-f, rel=1e-8)
    assert s.forward.gamma == pytest.approx((3 - math.sqrt(3)) / 6 * g, rel=1e-4)
    assert s.back.gamma == pytest.approx((3 + math.sqrt(3)) / 6 * g, rel=1e-4)
    assert s.forward.delta_bar == pytest.approx(LAW.rest_delta_bar(eps, s.forward.gamma) + f / LAW.k_d, rel=1e-4)


@pytest.mark.parametrize("shear_sign", [1, -1])
def test_switching_of_an_even_law_is_a_pitchfork_to_the_chosen_side(shear_sign):
    s = local_switching(EVEN, EPS, shear_sign=shear_sign)
    f = K * G**4 / M
    assert s.symmetric == pytest.approx((0.0, -C * EPS), abs=1e-10)
    assert (s.forward.gamma, s.forward.force) == pytest.approx((0.0, f), rel=1e-8, abs=1e-12)
    assert s.sheared == pytest.approx((shear_sign * G, -C * EPS + M * G**2), abs=1e-10) and s.shear_sign == shear_sign
    assert s.back.force == pytest.approx(-f / 3, rel=1e-8)
    assert s.back.gamma == pytest.approx(shear_sign * G * math.sqrt(2 / 3), rel=1e-4)


def test_switching_needs_a_hole_force_that_shears_the_lattice():
    with pytest.raises(ValueError, match="forward .* leaves the validity domain"):
        local_switching(PitchforkTestLaw().lattice_law(), 0.08)  # its hole opening does not couple to shear


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: local_switching(LAW.lattice_law(), EPS, shear_sign=0), "shear_sign must be \\+1 or -1"),
        (lambda: local_switching(LAW.lattice_law(), EPS, options=StateSearch(max_arclength=0.01)), "stays stable over arclength 0.01"),
        (lambda: StateSearch(tol=0.0), "StateSearch.tol must be a positive"),
        (lambda: StateSearch(release_steps=0), "StateSearch.release_steps must be an int >= 1"),
    ],
)
def test_bad_switching_input_raises(make, match):
    with pytest.raises(ValueError, match=match):
        make()


# -- mode thresholds --------------------------------------------------------------------
def test_mode_thresholds_lie_halfway_between_the_rest_states():
    modes = ModeThresholds.for_law(LAW.lattice_law(), EPS)
    assert (modes.sheared_gamma, modes.symmetric_delta_bar) == pytest.approx((0.075, -0.03), abs=1e-10)
    assert modes.classify(0.0, -0.06) is LatticeMode.SYMMETRIC and modes.classify(0.15, 0.09) is LatticeMode.SHEARED_RIGHT
    assert modes.classify(0.07, 0.0) is LatticeMode.UNBUCKLED and modes.classify(-0.08, 0.0) is LatticeMode.SHEARED_LEFT
    assert ModeThresholds() == ModeThresholds(sheared_gamma=0.03, symmetric_delta_bar=-0.03)  # the defaults stay
    even = ModeThresholds.for_law(EVEN, EPS)
    assert even.sheared_gamma == pytest.approx(G / 2, abs=1e-10)


@pytest.mark.parametrize(
    "symmetric, sheared, match",
    [((0.0, -0.1), (0.0, 0.1), "larger \\|gamma\\|"), ((0.0, 0.01), (0.15, 0.1), "squashed hole")],
)
def test_mode_thresholds_reject_rest_states_out_of_order(symmetric, sheared, match):
    with pytest.raises(ValueError, match=match):
        ModeThresholds.from_rest_states(symmetric, sheared)
