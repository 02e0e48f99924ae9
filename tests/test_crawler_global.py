"""The global-compression robot: a stiff compression servo, pads that compressing never drags,
and a shear bias that sets the buckling direction of a lattice whose law is even in gamma."""

import dataclasses
import math

import numpy as np
import pytest

from crawler.gaits.run import run_gait
from crawler.gaits.definitions import GlobalGait
from crawler.robot.states import rest_state
from crawler.robot.params import CompressionParams, LatticeParams, RobotParams, SceneParams
from crawler.robot.scene import CrawlerScene, shear_biased
from crawler.robot.testing import PitchforkTestLaw
from envs.crawler_v0 import CrawlerEnv

# The pitchfork TEST law without its own bias: even in gamma, a supercritical pitchfork at eps = 0.04.
EVEN_LAW = PitchforkTestLaw(bias=0.0)
EVEN = EVEN_LAW.lattice_law()
LOW, HIGH = 0.02, 0.08
# more shear damping than the default lattice, so the snapped shear settles within the hold
ROBOT = RobotParams(lattice=LatticeParams(shear_damping=10.0))


def _robot(bias: float) -> RobotParams:
    return dataclasses.replace(ROBOT, compression_drive=dataclasses.replace(ROBOT.compression_drive, shear_bias_force=bias))


def _gait(direction: int = 1, shear_sign: int = 1) -> GlobalGait:
    return GlobalGait(compression_low=LOW, compression_high=HIGH, hold=2.0, direction=direction, shear_sign=shear_sign)


def test_servo_reaches_its_target_to_its_quasi_static_offset_with_a_pad_pressed():
    env = CrawlerEnv(law=EVEN, gait="global", compression=LOW, robot=ROBOT)
    try:
        env.reset(seed=0)
        for k in range(150):  # ramp the target 0.02 -> 0.08 over 1 s with both pads pressed, hold 2 s (20 filter times)
            env.step(np.array([LOW + (HIGH - LOW) * min((k + 1) / 50, 1.0), 1.0, 1.0]))
        eps, gamma, dbar = env.scene.reduced(env.data)
        lattice, kp = env.options.scene.robot.lattice, env.options.scene.robot.compression_drive.stiffness
        lattice_force = -lattice.energy_scale / lattice.length * float(env.scene.law.evaluate(eps, gamma, dbar)[1])  # (N, + compresses)
        offset = lattice_force / kp / lattice.length  # servo spring balances the lattice: q - q_target = F / kp
        assert abs(eps - HIGH) < 1e-3 * (HIGH - LOW)  # well under 1% of the stroke
        assert eps - HIGH == pytest.approx(offset, rel=0.02)
    finally:
        env.close()


def test_compressing_never_drags_a_pressed_pad():
    env = CrawlerEnv(law=EVEN, gait="global", compression=LOW, robot=_robot(3e-3))
    try:
        result = run_gait(_gait(), n_cycles=1, env=env, warmup_cycles=0)
        ledger = env.scene.ledger(env.data)
    finally:
        env.close()
    top, bottom = result.energy_positive[0, 1], result.energy_positive[0, 2]
    print(f"pad energy per cycle: top {top * 1e3:.3f} mJ, bottom {bottom * 1e3:.3f} mJ; friction work {ledger.work_friction:.2e} J")
    assert top == pytest.approx(bottom, rel=0.02)  # each pad only lifts and presses once per cycle
    assert abs(ledger.work_friction) < 1e-6 and result.slip.max() < 1e-6


@pytest.mark.parametrize("bias", [3e-3, -3e-3, 0.0])
def test_even_law_buckles_towards_the_shear_bias_with_the_law_stride(bias):
    sign = 1 if bias >= 0 else -1
    robot = _robot(bias)
    result = run_gait(_gait(shear_sign=sign), n_cycles=1, warmup_cycles=0, env={"law": EVEN, "robot": robot})
    gamma = result.series["gamma"]
    if bias == 0.0:  # exact symmetry: the lattice stays on the unstable gamma = 0 branch past B1
        assert np.abs(gamma).max() < 1e-9 and not result.switched.any()
        return
    scene = CrawlerScene(SceneParams(robot=dataclasses.replace(robot, lattice=dataclasses.replace(robot.lattice, compression=LOW)),
                                     gait="global"), EVEN)
    low = rest_state(scene.law, LOW)[0]
    high = rest_state(scene.law, HIGH, start=(sign * 0.2, EVEN_LAW.rest_delta_bar(HIGH)))[0]
    stride = abs(high - low) * robot.lattice.length
    assert np.sign(gamma[np.argmax(np.abs(gamma))]) == sign and np.sign(high) == sign
    assert result.switched.all()
    assert result.stride[0] == pytest.approx(stride, rel=0.01)


def test_shear_bias_is_a_tilt_of_the_global_scene_law_only():
    robot = _robot(0.05)
    lattice = dataclasses.replace(robot.lattice, compression=LOW)
    robot = dataclasses.replace(robot, lattice=lattice)
    local, glob = (CrawlerScene(SceneParams(robot=robot, gait=g), EVEN) for g in ("local", "global"))
    assert local.law is EVEN
    beta = 0.05 * lattice.length / lattice.energy_scale
    base, tilted = EVEN.evaluate(LOW, 0.1, 0.0), glob.law.evaluate(LOW, 0.1, 0.0)
    assert tilted[0] == pytest.approx(base[0] - beta * 0.1, abs=1e-15) and tilted[2] == pytest.approx(base[2] - beta, abs=1e-15)
    out = np.zeros(4)
    glob.law.kernel(LOW, 0.1, 0.0, out)
    np.testing.assert_allclose(out, [tilted[0], tilted[1], tilted[2], tilted[3]], rtol=0, atol=1e-15)
    assert shear_biased(EVEN, beta) is glob.law  # cached per (base law, tilt): one kernel per law and bias
    assert shear_biased(EVEN, 0.0) is EVEN and shear_biased(glob.law, -beta) is EVEN  # tilts add
    # the tilt of the even law is the pitchfork law with that bias (written out independently)
    biased = PitchforkTestLaw(bias=beta)
    np.testing.assert_allclose(glob.law.evaluate(LOW, 0.1, 0.0)[:4], biased.evaluate(LOW, 0.1, 0.0)[:4], rtol=1e-14, atol=1e-15)


def test_bad_global_hardware_raises():
    with pytest.raises(ValueError, match="shear_bias_force must be a finite number"):
        CompressionParams(shear_bias_force=math.nan)
    with pytest.raises(ValueError, match="command_time_constant"):
        CompressionParams(command_time_constant=0.0)
    stiff = RobotParams(compression_drive=CompressionParams(stiffness=2e7, damping=0.0))
    SceneParams(robot=stiff, gait="local")  # the local robot has no compression servo
    with pytest.raises(ValueError, match="too large for the compression servo"):
        SceneParams(robot=stiff, gait="global")


def test_energy_balance_closes_over_a_global_cycle_at_the_default_time_step():
    """The stiff compression servo rings at omega h ~ 1 and the pads land hard: the ledger's
    centred displacement keeps that from booking spurious work (forward displacements: 2.0%)."""
    gait = GlobalGait()
    env = CrawlerEnv(law=PitchforkTestLaw().lattice_law(), gait="global", compression=gait.compression_low)
    try:
        assert env.model.opt.timestep == SceneParams().timestep
        result = run_gait(gait, n_cycles=1, env=env, warmup_cycles=0)
        ledger = env.scene.ledger(env.data)
    finally:
        env.close()
    assert result.switched.all() and ledger.steps == result.steps_per_cycle * env.frame_skip
    print(f"balance error {ledger.balance_error:.3e} J of {ledger.actuation_work_positive:.4e} J positive actuation work")
    assert abs(ledger.balance_error) < 0.01 * ledger.actuation_work_positive
