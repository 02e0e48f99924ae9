"""The observation vector of the crawler env: names, units, and its map from the MuJoCo state.

`OBSERVATION_NAMES[k]` names entry k of the full observation, `OBSERVATION_UNITS[k]` gives its
unit (docs/environment.md has the table). The observation is affine in the MuJoCo state,
observation = M @ [qpos, qvel, act, actuator_force] + b (`observation_map`), so one matrix
product per step computes it. `CrawlerEnv(exclude_current_positions_from_observation=True)`
drops the two absolute fixture positions (`POSITION_NAMES`), as the MuJoCo envs drop x.
"""

from __future__ import annotations

import numpy as np

OBSERVATION_NAMES = (
    "x_top",
    "x_bottom",
    "v_top",
    "v_bottom",
    "gamma",
    "gamma_rate",
    "delta_bar",
    "delta_bar_rate",
    "eps",
    "eps_rate",
    "pad_top_inflation",
    "pad_bottom_inflation",
    "pad_top_height",
    "pad_bottom_height",
    "bellow_force",
)
OBSERVATION_UNITS = ("m", "m", "m/s", "m/s", "1", "1/s", "1", "1/s", "1", "1/s", "1", "1", "m", "m", "N")
#: The absolute positions, left out with exclude_current_positions_from_observation=True.
POSITION_NAMES = ("x_top", "x_bottom")


def observation_names(exclude_current_positions: bool) -> tuple[str, ...]:
    """The names of the observation entries, in order, with or without the absolute positions."""
    return tuple(n for n in OBSERVATION_NAMES if not (exclude_current_positions and n in POSITION_NAMES))


def observation_map(scene) -> tuple[np.ndarray, np.ndarray]:
    """(M, b) with full observation = M @ [qpos, qvel, act, actuator_force] + b for a
    `crawler.robot.scene.CrawlerScene` (rows in `OBSERVATION_NAMES` order)."""
    model = scene.model
    nq, nv, na = model.nq, model.nv, model.na
    M = np.zeros((len(OBSERVATION_NAMES), nq + nv + na + model.nu))
    b = np.zeros(len(OBSERVATION_NAMES))
    row = {name: k for k, name in enumerate(OBSERVATION_NAMES)}
    for k, joint in ((0, "glide_top"), (1, "glide_bottom")):
        M[k, scene.joints[joint].qpos] = 1.0
        M[k + 2, nq + scene.joints[joint].dof] = 1.0
    A, r0 = scene.coupling.jacobian, scene.coupling.offset  # nq == nv: slide joints only
    for reduced, name in ((1, "gamma"), (2, "delta_bar"), (0, "eps")):
        M[row[name], :nq] = A[reduced]
        M[row[name] + 1, nq : nq + nv] = A[reduced]
        b[row[name]] = r0[reduced]
    for side in ("top", "bottom"):
        actuator = scene.actuators[f"pad_{side}"]
        M[row[f"pad_{side}_inflation"], nq + nv + model.actuator_actadr[actuator]] = 1.0
        M[row[f"pad_{side}_height"], scene.joints[f"pad_{side}"].qpos] = 1.0
    if "bellow" in scene.actuators:
        M[row["bellow_force"], nq + nv + na + scene.actuators["bellow"]] = 1.0
    return M, b
