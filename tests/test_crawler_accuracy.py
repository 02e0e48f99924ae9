"""The time step / integrator accuracy table (crawler.experiments.accuracy) on a short switch cycle, with the
analytic TEST law: Euler converges to the small-step reference as h decreases, and bad
options raise clearly."""

import math

import pytest

from crawler.experiments.accuracy import AccuracyOptions, accuracy_table, run_cycle, table, with_law_forces
from crawler.gaits.run import local_gait_for
from crawler.robot.params import LatticeParams, RobotParams, SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.testing import AnalyticTestLaw
from envs import lease

LAW = AnalyticTestLaw().lattice_law()
# 3.2 s cycle: the snaps settle well within the 0.5 s holds (shear mode damped in ~0.1 s) with constant
# dampings of 2, 1, 2 N s/m on u_s, delta, u_a (the loss model's, zeta = 0.05, rings for seconds); the 6 N
# forces of the TEST law's default LocalGait
DAMPED = SceneParams(robot=RobotParams(lattice=LatticeParams(shear_damping=2.0, delta_damping=1.0, compression_damping=2.0)))
SHORT = dict(hold=0.5, ramp=0.2, pads=0.1, reference_timestep=1.25e-4, push_force=6.0, pull_force=6.0, scene=DAMPED)


@pytest.fixture(scope="module")
def euler_result():
    with lease.suspended():  # scenes are built with no passive callback installed
        return accuracy_table(LAW, AccuracyOptions(timesteps=(2.5e-4, 1e-3, 2e-3), integrators=("Euler",), **SHORT))


def test_euler_errors_decrease_with_the_time_step(euler_result):
    rows = sorted(euler_result.rows, key=lambda row: row.run.timestep)
    assert [row.run.note for row in rows] == ["", "", ""]
    for key in ("stride_error", "drive_energy_error"):
        errors = [abs(getattr(row, key)) for row in rows]
        assert errors[0] < errors[1] < errors[2], (key, errors)
    # the reference is converged to well below the smallest error: halving its step changes it less
    d_stride, _, d_drive = euler_result.reference_change
    assert abs(d_stride) < abs(rows[0].stride_error) and abs(d_drive) < abs(rows[0].drive_energy_error)


def test_table_lists_every_run(euler_result):
    lines = table(euler_result).splitlines()
    assert len(lines) == 4 + len(euler_result.rows)
    assert [line.split()[:2] for line in lines[4:]] == [["0.25", "Euler"], ["1", "Euler"], ["2", "Euler"]]


def test_rk4_runs_have_ledger_energies_close_to_euler():
    """RK4 steps are booked with its stage weights: energies like Euler's at 1 ms (measured: drive 6e-4
    apart, total 4e-3, Euler's pad landing work being the slow part to converge)."""
    options = AccuracyOptions(**SHORT)
    with lease.suspended():
        scene = CrawlerScene(DAMPED, LAW)
        euler, rk4 = (run_cycle(scene, name, options) for name in ("Euler", "RK4"))
    assert euler.note == rk4.note == ""
    assert rk4.energy == pytest.approx(euler.energy, rel=1e-2)
    assert rk4.drive_energy == pytest.approx(euler.drive_energy, rel=2e-3)


def test_a_time_step_the_scene_rejects_is_a_rejected_row():
    options = AccuracyOptions(timesteps=(4e-3,), integrators=("Euler",), **SHORT)
    with lease.suspended():
        (row,) = accuracy_table(LAW, options).rows
    assert row.run.note.startswith("rejected: SceneParams.timestep") and math.isnan(row.stride_error)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(timesteps=()), "at least one"),
        (dict(integrators=("Verlet",)), "not one of"),
        (dict(timesteps=(3e-4,)), "does not divide"),
        (dict(timesteps=(-1e-3,)), "positive finite"),
        (dict(timesteps=(math.nan,)), "positive finite"),
        (dict(reference_timestep=5e-4), "below every compared"),
        (dict(hold=0.0), "hold"),
        (dict(push_force=math.inf), "push_force"),
        (dict(control_period=True), "control_period"),
        (dict(scene=SceneParams(gait="global")), "local-gait"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AccuracyOptions(**kwargs)


def test_default_bellow_forces_are_those_of_the_measured_laws_own_gait():
    """`crawler accuracy` measures the gait of the law it runs (not the TEST law's 6 N on another law)."""
    gait = local_gait_for(LAW)
    options = with_law_forces(AccuracyOptions(), LAW)
    assert (options.push_force, options.pull_force) == (gait.push_force, gait.pull_force)
    assert gait.made_for == LAW.name and gait.push_force != 6.0
    assert with_law_forces(AccuracyOptions(push_force=2.0), LAW).push_force == 2.0
