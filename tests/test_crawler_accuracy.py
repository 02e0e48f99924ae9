"""The time step / integrator accuracy table (crawler.experiments.accuracy): whole gait cycles through
run_gait with the analytic TEST law (fast), the contact time constant rule, bad options; and (slow) the
default time step on the shipped gaits against the converged small-step reference."""

import json
import math

import pytest

from crawler.experiments.accuracy import (TOLERANCE, AccuracyOptions, AccuracyResult, GaitCase, case_table, run_cycle,
                                          shipped_cases, table)
from crawler.gaits.for_law import local_gait_for
from crawler.robot.params import SceneParams
from crawler.robot.testing import AnalyticTestLaw

LAW = AnalyticTestLaw()
LOCAL = GaitCase("local", local_gait_for(LAW), {"law": LAW})  # 6.8 s cycle
FAST = dict(reference_timestep=2.5e-4, repeats=1)


@pytest.fixture(scope="module")
def euler_case():
    return case_table(LOCAL, AccuracyOptions(timesteps=(5e-4, 1e-3, 2e-3, 2.5e-3), integrators=("Euler",), **FAST))


def test_euler_errors_decrease_with_the_time_step(euler_case):
    rows = [row for row in euler_case.rows if not row.run.note]
    assert [row.run.timestep for row in rows] == [5e-4, 1e-3, 2e-3]
    for key in ("stride_error", "energy_error"):
        errors = [abs(getattr(row, key)) for row in rows]
        assert errors[0] < errors[1] < errors[2], (key, errors)
    # the reference is converged to well below the smallest error: halving its step changes it less
    ((ref),) = euler_case.references
    d_stride, d_energy, _ = ref.change
    assert abs(d_stride) < abs(rows[0].stride_error) and abs(d_energy) < abs(rows[0].energy_error)
    assert all(row.run.sim_per_wall > 0.0 for row in rows) and rows[1].speed_ratio == 1.0  # 1 ms Euler: the baseline


def test_a_time_step_the_scene_rejects_is_a_rejected_row_with_no_reference(euler_case):
    row = euler_case.rows[-1]
    assert row.run.timestep == 2.5e-3 and row.run.note.startswith("rejected: SceneParams: timestep 0.0025 s too large "
                                                                  "for the pad bellows")
    assert math.isnan(row.stride_error) and math.isnan(row.run.sim_per_wall)
    # its contact time constant (5 ms) is not referenced: only the 4 ms one the other runs use
    assert [r.run.contact_time_constant for r in euler_case.references] == [4e-3]


def test_runs_are_whole_gait_cycles_and_the_table_lists_each(euler_case):
    ref = euler_case.references[0].run
    result = run_cycle(LOCAL, 1e-3, "Euler", AccuracyOptions(**FAST), timed=False)
    assert euler_case.period == pytest.approx(LOCAL.gait.period)
    # the TEST law's local gait strides its sheared gamma times H per cycle (about 19 mm)
    assert ref.stride == pytest.approx(result.stride, rel=1e-3) and 0.015 < ref.stride < 0.025
    assert 0.0 < ref.drive_energy < ref.energy
    text = table(AccuracyResult((euler_case,), 0.02))
    assert text.splitlines()[-1].endswith("h = 2 ms, Euler")  # the fastest of the three within 0.5 %
    lines = [line.split() for line in text.splitlines()]
    assert [line[:2] for line in lines if line[:1] and line[0] in ("0.5", "1", "2", "2.5")] == [
        ["0.5", "Euler"], ["1", "Euler"], ["2", "Euler"], ["2.5", "Euler"]]


def test_coarse_steps_use_twice_the_step_and_a_reference_of_the_same_contact():
    """c(h) = max(c, 2 h): with c = 2 ms the 2 ms run uses 4 ms, compared with a 4 ms reference; the physics
    change of the softer contact is reported apart, and is small for the pressed pads."""
    options = AccuracyOptions(timesteps=(1e-3, 2e-3), integrators=("Euler",), contact_time_constant=2e-3, **FAST)
    assert [options.contact_for(h) for h in (5e-4, 1e-3, 2e-3, 3e-3)] == [2e-3, 2e-3, 4e-3, 6e-3]
    case = case_table(LOCAL, options)
    assert [r.run.contact_time_constant for r in case.references] == [2e-3, 4e-3]
    assert [row.run.contact_time_constant for row in case.rows] == [2e-3, 4e-3]
    coarse = case.rows[1]
    assert coarse.stride_error == pytest.approx((coarse.run.stride - case.reference(4e-3).run.stride)
                                                / abs(case.reference(4e-3).run.stride))
    ((c, d_stride, d_energy, _),) = case.contact_change
    assert c == 4e-3 and abs(d_stride) < 1e-3 and abs(d_energy) < 1e-2


def test_rk4_and_implicitfast_cycles_have_ledger_energies_close_to_euler():
    """The ledger books RK4 with its stage weights, and implicitfast (whose implicit pad damping it does
    not follow: measured 1.5e-3 above Euler at 1 ms on this cycle)."""
    options = AccuracyOptions(**FAST)
    euler, rk4, implicit = (run_cycle(LOCAL, 1e-3, name, options, timed=False) for name in ("Euler", "RK4", "implicitfast"))
    assert euler.note == rk4.note == implicit.note == ""
    assert rk4.energy == pytest.approx(euler.energy, rel=1e-3)
    assert implicit.energy == pytest.approx(euler.energy, rel=5e-3)
    assert rk4.stride == pytest.approx(euler.stride, rel=1e-3)


def test_the_fastest_setting_within_tolerance_and_json(euler_case):
    result = AccuracyResult((euler_case,), 0.02)
    assert [row.within(TOLERANCE) for row in euler_case.rows] == [True, True, True, False]  # 2.5 ms: rejected
    assert result.fastest_within() == (2e-3, "Euler")  # fewest steps per simulated second
    finest = euler_case.rows[0]  # 0.5 ms: the only one within its own largest error (errors grow with h)
    assert result.fastest_within(tolerance=max(abs(finest.stride_error), abs(finest.energy_error))) == (5e-4, "Euler")
    assert result.fastest_within(tolerance=1e-9) is None
    record = json.loads(json.dumps(result.as_dict(), allow_nan=False))
    assert record["cases"][0]["rows"][0]["run"]["integrator"] == "Euler"


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(timesteps=()), "at least one"),
        (dict(integrators=("Verlet",)), "not one of"),
        (dict(timesteps=(3e-4,)), "does not divide"),
        (dict(timesteps=(-1e-3,)), "positive finite"),
        (dict(timesteps=(math.nan,)), "positive finite"),
        (dict(reference_timestep=5e-4), "below every compared"),
        (dict(env_step=0.0), "env_step"),
        (dict(contact_time_constant=math.inf), "contact_time_constant"),
        (dict(warmup_cycles=-1), "warmup_cycles"),
        (dict(repeats=True), "repeats"),
    ],
)
def test_bad_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AccuracyOptions(**kwargs)


def test_a_case_may_not_set_what_the_study_sets():
    with pytest.raises(ValueError, match="timestep"):
        GaitCase("local", LOCAL.gait, {"law": LAW, "timestep": 1e-3})


@pytest.mark.slow
def test_the_default_time_step_is_within_half_a_percent_on_the_shipped_gaits():
    """SceneParams' default step and integrator: stride and energy of a whole cycle of each shipped gait
    within 0.5 % of the converged Euler reference at 62.5 us with the same contact constant (measured,
    docs/physics.md: energy -0.30 % local, -0.005 % global; strides within 2e-5)."""
    default = SceneParams()
    options = AccuracyOptions(timesteps=(default.timestep,), integrators=(default.integrator,), repeats=1)
    for case in shipped_cases():
        result = case_table(case, options)
        (row,) = result.rows
        assert row.run.note == "" and row.run.contact_time_constant == default.contact_time_constant
        assert row.within(TOLERANCE), (case.name, row)
        stride, energy, _ = result.references[0].change
        assert abs(stride) < 0.1 * TOLERANCE and abs(energy) < 0.2 * TOLERANCE  # the reference is converged
