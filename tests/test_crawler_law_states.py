"""Rest states, switching points and the global switch of a force law from the law alone (crawler.robot.law),
on TEST laws with analytic answers and on the shipped baseline law, and the mode thresholds derived
from them (envs.modes)."""

import math
from pathlib import Path

import numpy as np
import pytest

from crawler.robot.law import LatticeLaw
from crawler.robot.force_cycle import LEG_NAMES, force_controlled_cycle
from crawler.robot.global_switching import global_switching
from crawler.robot.states import StateSearch, _descend, local_switching, rest_state
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw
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


def _even_hessian(eps, gamma, dbar):
    """The exact Hessian of `_even_evaluate` (axes eps, gamma, dbar)."""
    eps, gamma, dbar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (eps, gamma, dbar)))
    u = gamma * gamma
    e = dbar + C * eps - M * u
    w_gg = 2.0 * K * (15.0 * u * u - 12.0 * u * G**2 + G**4) + K_D * (4.0 * M * M * u - 2.0 * M * e)
    one = np.ones_like(u)
    rows = ((K_A + K_D * C * C) * one, -2.0 * M * gamma * K_D * C, K_D * C * one), \
           (-2.0 * M * gamma * K_D * C, w_gg, -2.0 * M * gamma * K_D), \
           (K_D * C * one, -2.0 * M * gamma * K_D, K_D * one)
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


EVEN = LatticeLaw(name="even triple-well test law", evaluate=_even_evaluate, kernel=None, hessian=_even_hessian)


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


# -- the quasi-static force-controlled cycle --------------------------------------------------
def _assert_net_work_is_what_the_snaps_dissipate(law, cycle):
    """A closed quasi-static cycle: the bellow's net work is the sum over the snaps of the drop of w - f delta_bar."""
    def potential(state, force):
        return float(law.evaluate(cycle.eps, *state)[0]) - force * state[1]

    snaps = [snap for leg in cycle.legs for snap in leg.snaps]
    dissipated = sum(potential(s.before, s.force) - potential(s.after, s.force) for s in snaps)
    assert cycle.work_net == pytest.approx(dissipated, rel=1e-8) and dissipated > 0
    assert cycle.work_positive == pytest.approx(sum(leg.work_positive for leg in cycle.legs), rel=1e-12)


def _loaded_far_well(force):
    """V(gamma_f) + f^2/(2 k_d) of the analytic TEST law at EPS, gamma_f the far well's equilibrium under the
    tilting force |f|: the largest root of V'(gamma) = |f| m, V = k_g gamma^2 (gamma - g)^2."""
    k, g = LAW.k_g, LAW.sheared_gamma(EPS)
    roots = np.roots([4 * k, -6 * k * g, 2 * k * g * g, -abs(force) * LAW.m])
    gamma = max(r.real for r in roots if abs(r.imag) < 1e-12)
    return k * gamma**2 * (gamma - g) ** 2 + force**2 / (2 * LAW.k_d)


@pytest.mark.parametrize("push, pull", [(1.5, 2.0), (1.1, 3.0)])  # multiples of the switching force
def test_force_controlled_cycle_of_the_analytic_law_is_its_tilted_double_well(push, pull):
    """With delta_bar relaxed under the hole force f the TEST law is w = const + V(gamma) + f^2/(2 k_d), V tilted by
    -f m gamma, delta_bar = -c_a eps + m gamma + f/k_d. Push 0 -> F: up the near well to its fold a = (3 - sqrt 3) g/6
    at f_s (work V(a) + f_s^2/(2 k_d)), the snap at f_s to c = (1/2 + 1/sqrt 3) g (work f_s m (c - a)), on to F in the
    far well (V(gamma_F) + F^2/(2 k_d) - V(c) - f_s^2/(2 k_d)); the release gives V(gamma_F) + F^2/(2 k_d) back. The
    pull to -P is the push to P mirrored (gamma -> g - gamma)."""
    g, f_s = LAW.sheared_gamma(EPS), LAW.switch_force_bar(EPS)
    cycle = force_controlled_cycle(LAW.lattice_law(), EPS, push * f_s, -pull * f_s)
    a, c = (3 - math.sqrt(3)) / 6 * g, (0.5 + 1 / math.sqrt(3)) * g
    V = lambda x: LAW.k_g * x**2 * (x - g) ** 2  # noqa: E731
    snap_work = f_s * LAW.m * (c - a)
    assert [leg.name for leg in cycle.legs] == list(LEG_NAMES)
    for loading, unloading, force, before, after in (("push", "release", push * f_s, a, c),
                                                     ("pull", "unpull", -pull * f_s, g - a, g - c)):
        leg, back = cycle.leg(loading), cycle.leg(unloading)
        expected = V(a) - V(c) + snap_work + _loaded_far_well(force)
        assert leg.work_positive == pytest.approx(expected, rel=1e-8) and leg.work_net == leg.work_positive
        (snap,) = leg.snaps
        assert snap.force == pytest.approx(math.copysign(f_s, force), rel=1e-8)
        assert (snap.before[0], snap.after[0]) == pytest.approx((before, after), rel=1e-6)
        assert snap.work == pytest.approx(snap_work, rel=1e-6)
        assert back.snaps == () and back.work_positive == 0.0
        assert back.work_net == pytest.approx(-_loaded_far_well(force), rel=1e-8)
    assert cycle.symmetric == pytest.approx((0.0, LAW.rest_delta_bar(EPS, 0.0)), abs=1e-10)
    assert cycle.sheared == pytest.approx((g, LAW.rest_delta_bar(EPS, g)), abs=1e-10)
    assert cycle.work_net == pytest.approx(2 * (snap_work - V(c) + V(a)), rel=1e-8)
    _assert_net_work_is_what_the_snaps_dissipate(LAW.lattice_law(), cycle)


def test_force_controlled_snap_work_is_the_limit_of_small_force_steps():
    """Stepping the push force in n steps (each to the energy minimum of w - f delta_bar from the last state,
    trapezoid work) converges to the exact leg work; the step over the snap errs by at most a step times the jump."""
    law, f_s = LAW.lattice_law(), LAW.switch_force_bar(EPS)
    push = force_controlled_cycle(law, EPS, 1.5 * f_s, -2 * f_s).leg("push")
    jump = push.snaps[0].after[1] - push.snaps[0].before[1]

    def stepped(n):
        x, work = np.array(rest_state(law, EPS)), 0.0
        forces = np.linspace(0.0, push.force_end, n + 1)
        for f0, f1 in zip(forces[:-1], forces[1:], strict=True):
            y = _descend(law, EPS, x, f1, StateSearch(), "force step")
            x, work = y, work + 0.5 * (f0 + f1) * (y[1] - x[1])
        assert x == pytest.approx(push.end, abs=1e-9)
        return work

    for n in (40, 400):
        assert abs(stepped(n) - push.work_positive) <= push.force_end / n * jump


@pytest.mark.parametrize("shear_sign", [1, -1])
def test_force_controlled_cycle_of_an_even_law_snaps_at_its_pitchfork_to_the_chosen_side(shear_sign):
    f = K * G**4 / M
    cycle = force_controlled_cycle(EVEN, EPS, 1.5 * f, -f / 2, shear_sign=shear_sign)
    (push,), (pull,) = cycle.leg("push").snaps, cycle.leg("pull").snaps
    assert (push.force, push.before[0]) == pytest.approx((f, 0.0), rel=1e-8, abs=1e-9)
    assert push.after[0] * shear_sign > 0 and pull.force == pytest.approx(-f / 3, rel=1e-8)
    assert cycle.sheared == pytest.approx((shear_sign * G, -C * EPS + M * G**2), abs=1e-10)
    _assert_net_work_is_what_the_snaps_dissipate(EVEN, cycle)


def test_force_controlled_cycle_of_the_robot_law_at_its_gait_forces():
    """The shipped robot law at the local gait's bellow forces (1.5 and 2 x its switching forces): the push and the
    pull each snap once, where local_switching says; the releases do only negative work; the cycle closes."""
    from envs.laws import resolve_law

    law = resolve_law("robot")
    s = local_switching(law, EPS)
    cycle = force_controlled_cycle(law, EPS, 1.5 * s.forward.force, 2 * s.back.force)
    assert [len(leg.snaps) for leg in cycle.legs] == [1, 0, 1, 0]
    assert cycle.leg("push").snaps[0].force == pytest.approx(s.forward.force, rel=1e-6)
    assert cycle.leg("pull").snaps[0].force == pytest.approx(s.back.force, rel=1e-6)
    assert cycle.symmetric == pytest.approx(s.symmetric, abs=1e-9)
    assert cycle.sheared == pytest.approx(s.sheared, abs=1e-7)
    for name in ("release", "unpull"):
        assert cycle.leg(name).work_positive == 0.0 > cycle.leg(name).work_net
    assert cycle.work_positive == pytest.approx(cycle.leg("push").work_net + cycle.leg("pull").work_net, rel=1e-12)
    assert cycle.work_positive > cycle.work_net > 0
    _assert_net_work_is_what_the_snaps_dissipate(law, cycle)


@pytest.mark.parametrize(
    "push, pull, kw, match",
    [
        (0.9, -2.0, {}, "push force f = .* does not switch .* forward switching force there is f = 0.0019485"),
        (1.5, -0.9, {}, "pull force f = .* does not switch .* return switching force there is f = -0.0019485"),
        (0.0, -2.0, {}, "push must be a finite hole force > 0"),
        (math.nan, -2.0, {}, "push must be a finite hole force > 0"),
        (1.5, 2.0, {}, "pull must be a finite hole force < 0"),
        (1.5, -2.0, {"shear_sign": 0}, "shear_sign must be \\+1 or -1"),
    ],
)
def test_force_controlled_cycle_rejects_forces_that_do_not_switch(push, pull, kw, match):
    f_s = LAW.switch_force_bar(EPS)
    with pytest.raises(ValueError, match=match):
        force_controlled_cycle(LAW.lattice_law(), EPS, push * f_s, pull * f_s, **kw)


def test_force_controlled_cycle_names_its_legs():
    f_s = LAW.switch_force_bar(EPS)
    cycle = force_controlled_cycle(LAW.lattice_law(), EPS, 1.5 * f_s, -1.5 * f_s)
    with pytest.raises(ValueError, match="leg must be one of"):
        cycle.leg("hold")


# -- global switching -------------------------------------------------------------------
@pytest.mark.parametrize("shear_sign", [1, -1])
def test_global_switching_of_the_even_pitchfork_law_is_its_analytic_branch(shear_sign):
    """w = 1/2 k_a eps^2 + k_4/4 gamma^4 - k_2/2 (eps - eps_c) gamma^2 + 1/2 k_d (dbar + c_a eps)^2: unbuckled
    below eps_c, gamma^2 = k_2 (eps - eps_c) / k_4 above it, w there lowered by k_2^2 (eps - eps_c)^2 / (4 k_4)."""
    law = PitchforkTestLaw(bias=0.0)
    s = global_switching(law.lattice_law(), 0.02, 0.08, shear_sign)
    gamma = math.sqrt(law.k_2 * (0.08 - law.eps_c) / law.k_4)
    assert s.low == pytest.approx((0.0, -law.c_a * 0.02), abs=1e-10)
    assert s.high == pytest.approx((shear_sign * gamma, -law.c_a * 0.08), abs=1e-10)
    assert s.eps_critical == pytest.approx(law.eps_c, abs=1e-8)
    assert s.stride_gamma == pytest.approx(gamma, rel=1e-9)
    drop = law.k_2**2 * (0.08 - law.eps_c) ** 2 / (4 * law.k_4)
    assert s.work == pytest.approx(0.5 * law.k_a * (0.08**2 - 0.02**2) - drop, rel=1e-9)


def test_global_switching_of_a_biased_law_follows_its_natural_path():
    law = PitchforkTestLaw()  # bias > 0: no loss of stability, the natural path shears to gamma > 0
    s = global_switching(law.lattice_law(), 0.02, 0.08)
    assert s.eps_critical is None
    assert s.low[0] == pytest.approx(law.rest_gamma(0.02), abs=1e-10)
    assert s.high[0] == pytest.approx(law.rest_gamma(0.08), abs=1e-10)
    with pytest.raises(ValueError, match="does not shear to the side -1"):
        global_switching(law.lattice_law(), 0.02, 0.08, shear_sign=-1)


@pytest.fixture(scope="module")
def baseline_law():
    from envs.laws import resolve_law

    return resolve_law("baseline")


def test_global_switching_of_the_baseline_law_reaches_a_stable_sheared_state(baseline_law):
    s = global_switching(baseline_law, 0.03, 0.0845)
    assert s.low[0] == pytest.approx(0.0, abs=1e-12) and s.eps_critical < 0.0845
    assert s.high[0] > 0.1 and s.stride_gamma == pytest.approx(s.high[0], abs=1e-12)
    assert s.work > 0
    # a stable minimum: a descent from it stays there
    assert rest_state(baseline_law, 0.0845, s.high) == pytest.approx(s.high, abs=1e-9)
    mirror = global_switching(baseline_law, 0.03, 0.0845, shear_sign=-1)  # the law is even in gamma
    assert mirror.high == pytest.approx((-s.high[0], s.high[1]), abs=1e-9)
    assert mirror.work == pytest.approx(s.work, rel=1e-9)


@pytest.mark.parametrize(
    "eps_low, eps_high, shear_sign, match",
    [
        (0.03, 0.0845, 0, "shear_sign must be \\+1 or -1"),
        (0.05, 0.03, 1, "0 <= eps_low < eps_high"),
        (math.nan, 0.0845, 1, "eps_low must be a finite number"),
        (0.06, 0.0845, 1, "unstable"),  # the natural state at eps_low is past the law's B1
    ],
)
def test_bad_global_switching_input_raises(baseline_law, eps_low, eps_high, shear_sign, match):
    with pytest.raises(ValueError, match=match):
        global_switching(baseline_law, eps_low, eps_high, shear_sign)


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
    [((0.0, -0.1), (0.0, 0.1), "larger \\|gamma\\|"), ((0.0, 0.01), (0.15, 0.1), "squashed beyond")],
)
def test_mode_thresholds_reject_rest_states_out_of_order(symmetric, sheared, match):
    with pytest.raises(ValueError, match=match):
        ModeThresholds.from_rest_states(symmetric, sheared)


def test_mode_thresholds_count_the_closure_beyond_the_unbuckled_hole():
    """With the unbuckled slope, the symmetric threshold lies halfway between the unbuckled hole at eps
    and the symmetric state's; a symmetric state no more closed than the unbuckled one is refused."""
    modes = ModeThresholds.from_rest_states((0.0, -0.3), (0.15, 0.1), eps=0.06, unbuckled_slope=-1.5)
    assert modes.symmetric_delta_bar == pytest.approx(0.5 * (-0.3 + 0.09))
    assert modes.classify(0.0, -0.09, 0.06) is LatticeMode.UNBUCKLED and modes.classify(0.0, -0.3, 0.06) is LatticeMode.SYMMETRIC
    with pytest.raises(ValueError, match="squashed beyond"):
        ModeThresholds.from_rest_states((0.0, -0.08), (0.15, 0.1), eps=0.06, unbuckled_slope=-1.5)
