"""The one equilibrium solver of the reduced law (fe_surrogate.law.equilibrium): the exact Hessians it
uses against finite differences of the gradient, and the tie between its two callers on the shipped
laws: the FE validation (law_switching, law_eps_curve, law_b1 as `fit --report` runs them) and the
gaits (rest_state, local_switching, global_switching) find the same states and stability labels."""
from __future__ import annotations

import json

import numpy as np
import pytest

from crawler.robot.global_switching import global_switching
from crawler.robot.law import LatticeLaw
from crawler.robot.states import local_switching, rest_state
from crawler.robot.testing import AnalyticTestLaw, PitchforkTestLaw
from fe_surrogate.law import equilibrium as eq
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw
from fe_surrogate.law.switching_law import law_eps_curve, law_state, law_switching
from fe_surrogate.law.validation_global import REFERENCE, law_b1
from fe_surrogate.law.validation_spec import ReportOptions

pytestmark = pytest.mark.filterwarnings("ignore::fe_surrogate.law.force_law.OutOfDomainWarning")

# Both callers solve the same equations with the same Newton; they stop at residuals of 1e-12
# (gaits) and 1e-10 of the law's force scale (validation): states agree to this in (gamma, delta_bar).
SOLVER_TOL = 1e-9
# The validation's switching points (NB1, NLP1) are linear interpolations of the crossing on its
# path of law_step = 2e-3; the gaits bisect the step to 1e-10. They agree to the interpolation.
PATH_TOL_STATE, PATH_TOL_FORCE = 2e-5, 2e-3


def _fd_hessian(evaluate, x, h=1e-6):
    """fd[i, j] = d grad_j / dx_i by central differences of the gradient."""
    fd = np.empty((3, 3))
    for i in range(3):
        d = np.zeros(3)
        d[i] = h
        fd[i] = (np.array(evaluate(*(x + d))[1:4], float) - np.array(evaluate(*(x - d))[1:4], float)) / (2 * h)
    return fd


@pytest.fixture(scope="module")
def laws():
    out = {}
    for name in ("robot", "baseline"):
        fitted = ForceLaw.load(ASSETS_DIR / f"force_law_{name}.json")
        out[name] = fitted, LatticeLaw.from_force_law(fitted, name=name)
    return out


@pytest.mark.parametrize("law", [AnalyticTestLaw(), PitchforkTestLaw(), PitchforkTestLaw(bias=0.0)],
                         ids=["analytic", "pitchfork", "even pitchfork"])
def test_test_law_hessian_is_the_derivative_of_its_gradient(law):
    rng = np.random.default_rng(1)
    points = rng.uniform((0.0, -0.1, -0.4), (0.15, 0.35, 0.5), (40, 3))
    for x in points:
        np.testing.assert_allclose(law.hessian(*x), _fd_hessian(law.evaluate, x), rtol=1e-6, atol=1e-8)
    lattice = law.lattice_law()
    batch = lattice.hessian(points[:, 0], points[:, 1], points[:, 2])
    assert batch.shape == (40, 3, 3)
    np.testing.assert_array_equal(batch, np.transpose(batch, (0, 2, 1)))
    np.testing.assert_allclose(batch[7], law.hessian(*points[7]), rtol=1e-15)


@pytest.mark.parametrize("name", ["robot", "baseline"])
def test_fitted_law_hessian_is_the_derivative_of_its_gradient(laws, name):
    fitted, lattice = laws[name]
    lo, hi = np.array(fitted.domain.lo), np.array(fitted.domain.hi)
    rng = np.random.default_rng(2)
    for x in lo + (hi - lo) * rng.uniform(0.05, 0.95, (25, 3)):
        h = 1e-6 * (hi - lo)
        fd = np.empty((3, 3))
        for i in range(3):
            d = np.zeros(3)
            d[i] = h[i]
            fd[i] = (np.array(fitted.evaluate(*(x + d))[1:4]) - np.array(fitted.evaluate(*(x - d))[1:4])) / (2 * h[i])
        scale = np.abs(fd).max()
        np.testing.assert_allclose(lattice.hessian(*x), fd, rtol=0, atol=1e-6 * scale)


def test_a_determinant_zero_to_round_off_counts_as_stable_and_a_negative_one_does_not():
    assert eq.is_stable(np.array([[0.1, -0.1], [-0.1, 0.1]]))  # the analytic TEST law at eps = 0
    assert not eq.is_stable(np.array([[0.1, -0.1], [-0.1, 0.1 - 1e-9]]))
    assert not eq.is_stable(np.array([[-1e-3, 0.0], [0.0, 1.0]]))


@pytest.mark.slow  # about 100 s: the validation's active path on the fitted robot law
def test_robot_law_local_switching_is_the_same_for_validation_and_gait(laws):
    fitted, lattice = laws["robot"]
    fe = json.loads((ASSETS_DIR / "fe" / "robot_switching" / "robot_fe_reference.json").read_text())["fe"]
    eps, st = fe["eps_active"], fe["states"]
    options = ReportOptions()
    validation = law_switching(fitted, eps, (st["EP1"]["gamma"], st["EP1"]["delta_bar"]),
                               (st["ES1"]["gamma"], st["ES1"]["delta_bar"]), options)["states"]
    gait = local_switching(lattice, eps)
    for name, state in (("EP1", gait.symmetric), ("ES1", gait.sheared)):
        assert (validation[name]["gamma"], validation[name]["delta_bar"]) == pytest.approx(state, abs=SOLVER_TOL), name
    assert rest_state(lattice, eps) == pytest.approx(gait.symmetric, abs=SOLVER_TOL)  # the natural path lands in EP1
    for name, point in (("NB1", gait.forward), ("NLP1", gait.back)):
        v = validation[name]
        assert (v["gamma"], v["delta_bar"]) == pytest.approx((point.gamma, point.delta_bar), abs=PATH_TOL_STATE), name
        assert v["f"] == pytest.approx(point.force, rel=PATH_TOL_FORCE), name
    # the rest states continued in eps (validation) are the gait's relaxed from them, with the same labels
    for start in (gait.symmetric, gait.sheared):
        seed = law_state(fitted, eps, start)
        curve = law_eps_curve(fitted, seed, eps - 0.01, eps + 0.01, options.law_eps_step)
        assert len(curve) > 5
        for p in curve[:: max(1, len(curve) // 4)]:
            assert rest_state(lattice, p.eps, start=(p.gamma, p.delta_bar)) == pytest.approx(
                (p.gamma, p.delta_bar), abs=SOLVER_TOL)
            assert p.force_stable == eq.is_stable(eq.hessian(lattice, p.eps, (p.gamma, p.delta_bar))) is True


def test_baseline_law_global_switching_is_the_same_for_validation_and_gait(laws):
    fitted, lattice = laws["baseline"]
    ref = json.loads(REFERENCE.read_text())
    eps_low, eps_high, st = ref["eps_low"], ref["eps_high"], ref["states"]
    low = law_state(fitted, eps_low, (0.0, st["low"]["delta_bar"]))
    unbuckled, b1 = law_b1(fitted, low, eps_high, ReportOptions().law_eps_step)
    high = law_state(fitted, eps_high, (st["high"]["gamma"], st["high"]["delta_bar"]))
    gait = global_switching(lattice, eps_low, eps_high)
    assert (low.gamma, low.delta_bar) == pytest.approx(gait.low, abs=SOLVER_TOL)
    assert (high.gamma, high.delta_bar) == pytest.approx(gait.high, abs=SOLVER_TOL)
    assert low.force_stable and high.force_stable
    assert b1.eps == pytest.approx(gait.eps_critical, abs=1e-7)  # law_b1 bisects to 1e-7, the gait to 1e-9
    # on the unbuckled branch both label every state stable up to B1 and the state just past it unstable
    for p in unbuckled[:: max(1, len(unbuckled) // 5)]:
        assert rest_state(lattice, p.eps) == pytest.approx((p.gamma, p.delta_bar), abs=SOLVER_TOL)
        assert p.force_stable
    past = law_state(fitted, gait.eps_critical + 1e-4, (b1.gamma, b1.delta_bar))
    assert not past.force_stable
    with pytest.raises(ValueError, match="unstable"):
        rest_state(lattice, gait.eps_critical + 1e-4)
