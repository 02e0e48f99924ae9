"""The per-step arithmetic of the crawler env, compiled: controls in, observation and ledger out.

`CrawlerEnv.step` spends a few microseconds beyond its physics; on vectors this small one numpy
call costs as much as dozens of float operations, so the work around `mj_step` is two compiled
calls (numba, cached on disk): `apply_action` (clip and write the controls) and `read_state` (the
observation in one pass over the MuJoCo state, a copy of the energy ledger, its finiteness and
the largest joint speed). Neither allocates: they write into arrays given (the env's controls;
the observation and ledger arrays a step returns).
"""

from __future__ import annotations

import math

from numba import njit

NONFINITE_ACTION = -1  # apply_action's return value for a NaN or infinite action entry


@njit(cache=True)
def apply_action(action, ctrl, index, low, high, scale, offset) -> int:
    """Clip `action` (3,) entrywise to [low, high] and write ctrl[index[i]] = clipped * scale + offset.

    Returns 1 if any entry was clipped, 0 if none, NONFINITE_ACTION (writing nothing) if an entry
    is not finite.
    """
    for i in range(action.shape[0]):
        if not math.isfinite(action[i]):
            return NONFINITE_ACTION
    clipped = 0
    for i in range(action.shape[0]):
        value = float(action[i])
        inside = min(max(value, low[i]), high[i])
        if inside != value:
            clipped = 1
        ctrl[index[i]] = inside * scale[i] + offset[i]
    return clipped


@njit(cache=True)
def read_state(matrix, qpos, qvel, act, actuator_force, userdata, observation, ledger):
    """observation = matrix @ [qpos, qvel, act, actuator_force, 1] (`envs.observations.observation_map`
    with the offset as the last column) and ledger = userdata, written into the given arrays
    (returning new arrays would cost more than the arithmetic); returns (all finite, largest |qvel|
    in m/s, inf if one is not finite). Finite: the observation and every ledger entry are finite
    (observation entries whose sum overflows count as not finite)."""
    check = 0.0
    for i in range(matrix.shape[0]):
        total = matrix[i, matrix.shape[1] - 1]
        k = 0
        for part in (qpos, qvel, act, actuator_force):
            for j in range(part.shape[0]):
                total += matrix[i, k] * part[j]
                k += 1
        observation[i] = total
        check += total
    finite = math.isfinite(check)
    for i in range(userdata.shape[0]):
        ledger[i] = userdata[i]
        finite = finite and math.isfinite(userdata[i])
    speed = 0.0
    for j in range(qvel.shape[0]):
        speed = max(speed, abs(qvel[j])) if math.isfinite(qvel[j]) else math.inf
    return finite, speed
