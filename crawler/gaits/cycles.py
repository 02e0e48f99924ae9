"""Recording a gait run cycle by cycle in constant memory (crawler.gaits.run.run_gait).

`CycleRows` holds the rows of the cycle in progress in fixed buffers; when the cycle ends,
`CycleMetrics` computes its metrics from them (stride, drive energy by accounting rule, the
intended switches, the held fixture's slip, why a switch failed) and appends fixed-size
records (float64 `array`s: 14 numbers per cycle), and `KeptRows` keeps the rows that
`keep_trajectory` asks for. Units and definitions: crawler.gaits.run.
"""

from __future__ import annotations

from array import array

import numpy as np

from crawler.gaits.accounting import RULES, energy_rules
from crawler.gaits.definitions import ACTION_NAMES, Gait, GlobalGait
from envs.crawler_v0 import OBSERVATION_NAMES

SERIES = ("t", "x_top", "x_bottom", "gamma", "delta_bar", "eps")  # t (s), x (m), reduced coordinates (1)
# cumulative drive works since reset (J) at every row of the series, beside SERIES
DRIVE_SERIES = ("drive_work_positive", "drive_work_net")
_OBS = {name: OBSERVATION_NAMES.index(name) for name in SERIES[1:]}
_OBS_INDEX = list(_OBS.values())
TRAJECTORIES = ("ends", "all", "none")  # run_gait's keep_trajectory choices (KeptRows), the default first
MAX_FAILURES = 20  # failed switches a result describes (the rest are counted): bounded memory


def stroke_windows(gait: Gait, ends: np.ndarray) -> list[tuple[str, int, int, int, str]]:
    """Per stroke: (held fixture, first row, mode-check row, last row, expected mode), rows within a cycle;
    `ends`: the row of each phase boundary, 0 first (`CycleMetrics.phase_ends`)."""
    windows, phase = [], 0
    for stroke in gait.strokes():
        n = len(stroke.drive) + 2  # release, drive phases, press
        windows.append((stroke.held_fixture, int(ends[phase]), int(ends[phase + n - 1]), int(ends[phase + n]), stroke.mode_after))
        phase += n
    return windows


class CycleRows:
    """The rows of one cycle in progress, in fixed buffers reused cycle after cycle (constant memory).

    Row 0 is the previous cycle's last row (at reset: the reset state), row k the state after the
    cycle's k-th env step; columns of `values`: SERIES[1:] then DRIVE_SERIES.
    """

    def __init__(self, n: int) -> None:
        self.values = np.empty((n + 1, len(_OBS) + len(DRIVE_SERIES)))
        self.modes = [""] * (n + 1)
        self.rows = 0

    def add(self, obs: np.ndarray, mode: str, drive_work: tuple[float, float]) -> None:
        row = self.values[self.rows]
        row[: len(_OBS)] = obs[_OBS_INDEX]
        row[len(_OBS):] = drive_work
        self.modes[self.rows] = mode
        self.rows += 1

    def restart(self) -> None:
        """The next cycle: its row 0 is this cycle's last row."""
        self.values[0] = self.values[self.rows - 1]
        self.modes[0] = self.modes[self.rows - 1]
        self.rows = 1

    def series(self, first_step: int, dt: float, copy: bool) -> dict[str, np.ndarray]:
        """The rows so far as a SERIES + "mode" + DRIVE_SERIES dict; row 0 is env step `first_step`.

        copy: the SERIES[1:] and DRIVE_SERIES entries are copies (rows to keep), else views of the
        buffers, valid until the next `add` or `restart`.
        """
        k = self.rows
        out = {"t": dt * np.arange(first_step, first_step + k)}
        out.update((name, self.values[:k, j].copy() if copy else self.values[:k, j])
                   for j, name in enumerate((*_OBS, *DRIVE_SERIES)))
        out["mode"] = np.array(self.modes[:k])
        return out


class KeptRows:
    """The series rows `keep_trajectory` keeps: every cycle ("all"), the first and the last ("ends"), none."""

    def __init__(self, keep: str) -> None:
        self.keep = keep
        self.first: list[tuple[int, dict[str, np.ndarray]]] = []  # (first env step, rows) of kept chunks
        self.last: tuple[int, dict[str, np.ndarray]] | None = None

    def offer(self, cycle: int, first_step: int, rows: dict[str, np.ndarray]) -> None:
        """Cycle `cycle` ended with `rows` (row 0 at env step `first_step`; copies, `CycleRows.series`):
        keep them if asked."""
        if self.keep == "all" or (self.keep == "ends" and cycle == 0):
            self.first.append((first_step, rows))
        elif self.keep == "ends":
            self.last = (first_step, rows)  # replaces the previous one: constant memory

    def series(self, tail: tuple[int, dict[str, np.ndarray]] | None) -> dict[str, np.ndarray]:
        """The kept chunks in order, a row shared by two chunks (a cycle boundary) once, then `tail`."""
        chunks = [*self.first, *([self.last] if self.last else []), *([tail] if tail else [])]
        if not chunks:
            return {}
        pieces, done = [], -1
        for first_step, rows in chunks:
            skip = max(done - first_step + 1, 0)
            pieces.append({name: values[skip:] for name, values in rows.items()})
            done = first_step + len(rows["t"]) - 1
        return {name: np.concatenate([p[name] for p in pieces]) for name in pieces[0]}


class CycleMetrics:
    """Per-cycle records, appended as each cycle ends from its rows (`CycleRows.series`) and the ledger's
    cumulative actuator works at its end: float64 `array`s of RECORDS (14 numbers a cycle); the failure
    messages kept are at most MAX_FAILURES (the rest are counted).

    Args:
        gait: the gait that runs.
        dt: env step (s).
        warmup: leading cycles whose failed switches are not described.
        positive, net: (3,) cumulative positive and net works (J) of ACTION_NAMES at reset.
    """

    RECORDS = {"stride": 1, "energy_positive": len(ACTION_NAMES), "energy_net": len(ACTION_NAMES), "switched": 1,
               "slip": 2, "steps_outside_domain": 1, "drive_energy": len(RULES)}  # name: numbers per cycle

    def __init__(self, gait: Gait, dt: float, warmup: int, positive: np.ndarray, net: np.ndarray) -> None:
        self.gait, self.warmup = gait, warmup
        self.phase_ends = np.concatenate(([0], np.cumsum(gait.phase_steps(dt))))
        self.windows = stroke_windows(gait, self.phase_ends)
        self.records = {name: array("d") for name in self.RECORDS}
        self.positive, self.net = np.array(positive, dtype=float), np.array(net, dtype=float)
        self.failures: list[str] = []
        self.more_failures = 0

    def add(self, c: int, rows: dict[str, np.ndarray], positive: np.ndarray, net: np.ndarray, outside: int) -> None:
        """Cycle `c` ended: its rows 0..N, the cumulative works at its end, its env steps outside the law's domain."""
        records = self.records
        x_c = 0.5 * (rows["x_top"] + rows["x_bottom"])
        records["stride"].append(self.gait.direction * (x_c[-1] - x_c[0]))
        records["energy_positive"].extend((positive - self.positive).tolist())
        records["energy_net"].extend((net - self.net).tolist())
        self.positive, self.net = np.array(positive, dtype=float), np.array(net, dtype=float)
        rules = energy_rules(rows["drive_work_positive"], rows["drive_work_net"], self.phase_ends)
        records["drive_energy"].extend(rules[rule] for rule in RULES)
        records["steps_outside_domain"].append(outside)
        switched = True
        for s, (held, first, check, last, mode_after) in enumerate(self.windows):
            window = rows[f"x_{held}"][first : last + 1]
            records["slip"].append(float(np.max(np.abs(window - window[0]))))
            ok = bool(rows["mode"][check] == mode_after)
            switched &= ok
            if not ok and c >= self.warmup:
                if len(self.failures) < MAX_FAILURES:
                    self.failures.append(switch_failure(self.gait, rows, c, s, first, check, mode_after))
                else:
                    self.more_failures += 1
        records["switched"].append(switched)

    def arrays(self) -> dict[str, np.ndarray]:
        """RECORDS name -> (n,) or (n, k) array over the completed cycles (switched: bool, steps_outside_domain: int)."""
        out = {name: np.array(self.records[name], dtype=float).reshape(-1, k) if k > 1 else np.array(self.records[name])
               for name, k in self.RECORDS.items()}
        out["switched"] = out["switched"].astype(bool)
        out["steps_outside_domain"] = out["steps_outside_domain"].astype(int)
        return out

    def failure_list(self) -> tuple[str, ...]:
        """Why the failed switches after the warm-up failed, in order; a last line counts those not described."""
        more = (f"... and {self.more_failures} more failed switches (only the first {MAX_FAILURES} are described)",)
        return tuple(self.failures) + (more if self.more_failures else ())


def switch_failure(gait: Gait, series: dict[str, np.ndarray], cycle: int, stroke: int, first: int, check: int,
                    expected: str) -> str:
    """Why stroke `stroke` of cycle `cycle` did not end in the `expected` mode: where the lattice went and when."""
    modes, t = series["mode"], series["t"]
    got = str(modes[check])
    changed = [k for k in range(first + 1, check + 1) if modes[k] != modes[k - 1]]
    when = t[changed[-1]] if changed else t[first]
    what = "did not switch (no mode change in the stroke)" if not changed else f"ended {got!r}"
    if got.startswith("sheared") and expected.startswith("sheared"):
        what = "snapped to the wrong side"
    drive = stroke_drive(gait, stroke)
    return (f"switch {2 * cycle + stroke + 1} (cycle {cycle + 1}, stroke {stroke + 1}): lattice {what} at "
            f"t={when:.4g} s, {got!r} instead of {expected!r}; {drive}")


def stroke_drive(gait: Gait, stroke: int) -> str:
    """What drove the stroke, in words, with the likely cause of a failed switch."""
    if isinstance(gait, GlobalGait) and gait.servo_control == "force":
        load = (gait.load_high, gait.load_low)[stroke]
        return (f"compressive load to {load:.4g} N: the load must exceed every load on the law's path before "
                "compression_high, or the lattice stops short (global_gait_for derives the loads from the law)")
    if isinstance(gait, GlobalGait):
        level = (gait.compression_high, gait.compression_low)[stroke]
        return (f"compression to {level:.4g}: the lattice's B1 must lie between compression_low and compression_high "
                "(global_gait_for derives them from the law)")
    if gait.bellow_control == "displacement":
        target = (gait.stroke_open, gait.stroke_closed)[stroke]
        return f"hole opening to {1e3 * target:.4g} mm: the stroke must reach the other rest state (local_gait_for)"
    force = (gait.push_force, -gait.pull_force)[stroke]
    return (f"bellow {'push' if stroke == 0 else 'pull'} {force:.4g} N: too weak to reach the switching point, or so "
            "strong it carries the lattice past the opposite state's barrier (local_gait_for derives the forces "
            "from the law's switching forces)")


