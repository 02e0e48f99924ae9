"""Accounting rules for actuator energy per gait cycle: what an actuator's work costs its supply.

For an actuator of power P(t) (W, > 0 when it works on the robot) over one cycle:

* `positive_per_step` = int max(P, 0) dt: a drive that cannot take energy back (a motor
  without regeneration), summed over the physics steps (crawler.robot.ledger books
  max(work, 0) per step);
* `per_phase` = sum over the gait's phases of max(int_phase P dt, 0): a supply charged
  per stroke, e.g. a pneumatic bellow vented between strokes;
* `net` = int P dt over the cycle: work in minus work out (the energy dissipated per
  cycle in a steady state).

Always net <= per_phase <= positive_per_step: max(x, 0) >= x for the first, and the
positive part of a phase's sum is at most the sum of its steps' positive parts for
the second. `energy_rules` checks it.
"""

from __future__ import annotations

import numpy as np

RULES = ("positive_per_step", "per_phase", "net")
RULE_DEFINITIONS = {
    "positive_per_step": "int max(P, 0) dt over the cycle, P the actuator power summed per physics step: what a "
                         "drive that cannot take energy back pays",
    "per_phase": "sum over the gait's phases of max(int_phase P dt, 0): what a supply charged per stroke (a "
                 "pneumatic bellow vented between strokes) pays",
    "net": "int P dt over the cycle: work in minus work out, the energy dissipated per cycle in a steady state",
}
_ROUNDING = 1e-9  # relative slack of the ordering check (J per J of positive work): float sums of many steps


def energy_rules(positive: np.ndarray, net: np.ndarray, bounds: np.ndarray) -> dict[str, float]:
    """The three rules (J) of one actuator over rows bounds[0] .. bounds[-1] of its cumulative works.

    Args:
        positive: cumulative positive work (J) at each row (sum of max(step work, 0)).
        net: cumulative net work (J) at each row.
        bounds: increasing row indices of the phase boundaries, first the cycle's start,
            last its end (len = phases + 1).

    Raises:
        ValueError: bounds not increasing or out of range, or the works break
            net <= per_phase <= positive_per_step (beyond float rounding).
    """
    positive, net, bounds = np.asarray(positive, float), np.asarray(net, float), np.asarray(bounds, int)
    if positive.shape != net.shape or positive.ndim != 1:
        raise ValueError(f"positive and net must be 1-d arrays of one shape, got {positive.shape} and {net.shape}")
    if bounds.size < 2 or np.any(np.diff(bounds) <= 0) or bounds[0] < 0 or bounds[-1] >= positive.size:
        raise ValueError(f"bounds must be increasing row indices within [0, {positive.size}), got {bounds.tolist()}")
    rules = {
        "positive_per_step": float(positive[bounds[-1]] - positive[bounds[0]]),
        "per_phase": float(np.sum(np.maximum(np.diff(net[bounds]), 0.0))),
        "net": float(net[bounds[-1]] - net[bounds[0]]),
    }
    check_order(rules)
    return rules


def rules_of_power(step_work: np.ndarray, phase_steps: np.ndarray) -> dict[str, float]:
    """The three rules (J) of a cycle given the work of each step (J, P dt) and the steps per phase."""
    step_work = np.asarray(step_work, float)
    phase_steps = np.asarray(phase_steps, int)
    if np.any(phase_steps < 1) or phase_steps.sum() != step_work.size:
        raise ValueError(f"phase_steps must be >= 1 and sum to the {step_work.size} steps, got {phase_steps.tolist()}")
    zero = np.zeros(1)
    positive = np.concatenate((zero, np.cumsum(np.maximum(step_work, 0.0))))
    net = np.concatenate((zero, np.cumsum(step_work)))
    return energy_rules(positive, net, np.concatenate(([0], np.cumsum(phase_steps))))


def check_order(rules: dict[str, float]) -> None:
    """ValueError unless net <= per_phase <= positive_per_step (to float rounding)."""
    slack = _ROUNDING * max(abs(rules["positive_per_step"]), abs(rules["net"]), 1e-300)
    if not (rules["net"] <= rules["per_phase"] + slack and rules["per_phase"] <= rules["positive_per_step"] + slack):
        raise ValueError(f"accounting rules out of order (need net <= per_phase <= positive_per_step): {rules}")
