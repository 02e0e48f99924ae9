"""Fault suite (issue: reliability under faults): a long gait run holds constant memory.

A gait result kept every env step's row (~ 390 kB per cycle of the shipped gait), so
`n_cycles=10**9` grew without bound. Now its metrics are computed as each cycle ends and only the
first and the last cycle's rows are kept (run_gait's keep_trajectory="ends", the default), with
the analytic TEST law (crawler.robot.testing) for speed.
"""
from __future__ import annotations

import dataclasses
import tracemalloc

import numpy as np
import pytest

from crawler.gaits.cycles import MAX_FAILURES
from crawler.gaits.definitions import LocalGait
from crawler.gaits.run import run_gait
from crawler.robot.testing import AnalyticTestLaw
from envs.crawler_v0 import CrawlerEnv

pytestmark = pytest.mark.faults
SHORT = LocalGait(bellow_ramp=0.2, bellow_hold=0.4, pad_time=0.1)  # 140 env steps a cycle; switches every time
WRONG_SIDE = LocalGait(bellow_ramp=0.1, bellow_hold=0.2, pad_time=0.1)  # snaps to the wrong side every cycle
N = 2


@pytest.fixture(scope="module")
def env():
    env = CrawlerEnv(law=AnalyticTestLaw())
    run_gait(SHORT, n_cycles=1, env=env)  # compile and warm every cache outside the measurements
    yield env
    env.close()


def _nbytes(result) -> tuple[int, int]:
    """(bytes of the kept series, bytes of the per-cycle arrays: every other array field) of a result."""
    arrays = [getattr(result, f.name) for f in dataclasses.fields(result) if f.name != "series"]
    return (sum(v.nbytes for v in result.series.values()), sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)))


def _measured(env, n_cycles: int, **kwargs):
    tracemalloc.start()
    try:
        result = run_gait(SHORT, n_cycles=n_cycles, env=env, warmup_cycles=0, **kwargs)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return result, peak


def test_memory_per_cycle_is_constant_after_the_first_cycles(env):
    short, peak_short = _measured(env, N)
    long, peak_long = _measured(env, 4 * N)
    assert short.switched.all() and long.switched.all() and long.n_cycles == 4 * N
    series_short, cycles_short = _nbytes(short)
    series_long, cycles_long = _nbytes(long)
    row = series_short // (2 * short.steps_per_cycle + 1)  # N = 2 cycles: every row kept
    per_cycle_rows = short.steps_per_cycle * row  # what every cycle used to keep: ~ 10 kB here, 390 kB shipped
    assert per_cycle_rows > 10_000
    assert series_long <= series_short + row  # the first and the last cycle
    assert (cycles_long - cycles_short) / (3 * N) <= 14 * 8  # fixed-size records: 14 numbers a cycle
    growth = (peak_long - peak_short) / (3 * N)
    print(f"peak memory: {peak_short / 1e3:.1f} kB for {N} cycles, {peak_long / 1e3:.1f} kB for {4 * N}: "
          f"{growth:.0f} B per extra cycle against {per_cycle_rows / 1e3:.1f} kB of rows per cycle")
    assert growth < 0.05 * per_cycle_rows


def test_ends_keeps_the_first_and_the_last_cycles_rows_of_the_full_run(env):
    full = run_gait(SHORT, n_cycles=4, env=env, keep_trajectory="all")
    ends = run_gait(SHORT, n_cycles=4, env=env)
    n = full.steps_per_cycle
    rows = np.r_[0 : n + 1, 4 * n : 5 * n + 1]
    assert len(full.series["t"]) == 5 * n + 1
    for name, values in full.series.items():
        np.testing.assert_array_equal(ends.series[name], values[rows])
    np.testing.assert_array_equal(full.stride, ends.stride)  # the per-cycle metrics are those of the full run
    np.testing.assert_array_equal(full.drive_energy, ends.drive_energy)
    assert full.summary() | {"wall_ms_per_cycle": 0} == ends.summary() | {"wall_ms_per_cycle": 0}
    assert run_gait(SHORT, n_cycles=1, env=env, keep_trajectory="none").series == {}
    with pytest.raises(ValueError, match="keep_trajectory must be one of"):
        run_gait(SHORT, n_cycles=1, env=env, keep_trajectory="last")


def test_an_instability_keeps_the_rows_up_to_it():
    result = run_gait(SHORT, n_cycles=3, env={"law": AnalyticTestLaw(), "max_speed": 1e-3})
    assert result.instability and result.n_cycles == 0
    assert len(result.series["t"]) >= 2 and np.all(np.diff(result.series["t"]) > 0)


def test_failed_switches_are_described_up_to_a_bound_then_counted(env):
    result = run_gait(WRONG_SIDE, n_cycles=MAX_FAILURES + 2, env=env, warmup_cycles=0)
    assert not result.switched.any() and len(result.failures) == MAX_FAILURES + 1
    assert "snapped to the wrong side" in result.failures[0] and result.summary()["failure_reason"] == result.failures[0]
    assert result.failures[-1].startswith(f"... and {result.n_cycles - MAX_FAILURES} more failed switches")
