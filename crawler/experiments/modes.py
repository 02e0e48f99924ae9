"""The FE vibration modes of the lattice's stance states, reproduced in the MuJoCo robot.

For each design and stance state of the shipped FE modal study (assets/fe/modes/modes.json,
`python -m fe_surrogate modes`), the robot's scene is built with that design's law and FE-derived
lattice parameters (crawler.robot.params.LatticeParams(dynamics_design=...)), in the scene of the
design's gait (the FE study's `gait`: robot local, baseline global), at the state's compression
and linearized there, as the FE modes are taken: the bottom fixture held (its pad
pressed; its glide DOF removed), u_a held (the glide spacing), the top fixture with its carriage
and pad free along x, the bellow slack (its filter state and force zero). The linear model

    M x'' + C x' + K x = 0,   x = (x_top, delta),

takes M from MuJoCo's joint-space inertia (mj_fullM), K and C from central differences of the
lattice's generalized force that the scene applies (law gradient and lattice damping through
crawler.robot.coupling, the forces of `CrawlerScene.step_reference`) with respect to qpos and
qvel. Its eigenvalues s give each mode's frequency |s| / 2 pi and damping ratio -Re s / |s|.
The glides' viscous damping (RobotParams.glide_damping) is hardware, not the elastomer's, and
is left out of C for the comparison with the loss model (reported separately with it).
Modes are named by the DOF carrying most of their kinetic energy (x_top: shear, delta: hole
opening). `ring_down` rings the stepped simulation instead and fits frequency and decay, the
check that the linearization is the simulator's.
"""

from __future__ import annotations

import json
import math
import mujoco
import numpy as np

from crawler.robot.law import LatticeLaw
from crawler.robot.params import MODES_ASSET, LatticeParams, RobotParams, SceneParams
from crawler.robot.scene import CrawlerScene
from crawler.robot.states import rest_state
from fe_surrogate.law.force_law import ASSETS_DIR

FREE_JOINTS = ("glide_top", "delta")
KINDS = {"glide_top": "shear", "delta": "hole opening"}
FE_KINDS = {"shear": "shear", "hole opening": "hole_opening"}
FREQUENCY_TOLERANCE = 0.05  # relative, sim against FE
DAMPING_TOLERANCE = 0.10  # relative, sim against the loss model
_FD_STEP = 1e-7  # (m, m/s) central-difference step of the force


def load_fe_modes(path=MODES_ASSET) -> dict:
    """The shipped FE modal study."""
    return json.loads(path.read_text())


def stance_scene(design: str, eps: float, law: LatticeLaw, gait: str = "local", timestep: float = 1e-3) -> CrawlerScene:
    """The `gait` scene of `design` at compression eps with its FE-derived lattice parameters (the global
    gait's compression servo holds u_a; its slide moves with the top fixture along x)."""
    lattice = LatticeParams(compression=eps, dynamics_design=design)
    return CrawlerScene(SceneParams(robot=RobotParams(lattice=lattice), gait=gait, timestep=timestep), law)


def stance_data(scene: CrawlerScene, gamma: float, delta_bar: float) -> mujoco.MjData:
    """MjData at the lattice state (gamma, delta_bar), bottom fixture at 0, at rest, bellow slack."""
    lat = scene.params.robot.lattice
    data = scene.make_data()
    data.qpos[scene.joints["glide_top"].qpos] = data.qpos[scene.joints["glide_bottom"].qpos] + gamma * lat.length
    data.qpos[scene.joints["delta"].qpos] = delta_bar * 2.0 * lat.hole_radius
    data.qvel[:] = 0.0
    data.act[:] = 0.0
    data.ctrl[:] = 0.0
    return data


def _lattice_force(scene: CrawlerScene, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    r = scene.coupling.reduced(qpos)
    _, w_eps, w_gamma, w_dbar, _ = scene.law.evaluate(r[0], r[1], r[2])
    gradient = np.array([w_eps, w_gamma, w_dbar], dtype=float)
    hessian = np.asarray(scene.law.hessian(r[0], r[1], r[2]), dtype=float)
    elastic, damping = scene.coupling.generalized_force(gradient, qvel, hessian)
    return elastic + damping


def linearize(scene: CrawlerScene, data: mujoco.MjData, glide: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M kg, C N s/m, K N/m) on FREE_JOINTS at the state of `data` (module docstring); glide: add the
    glides' joint damping to C."""
    model = scene.model
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    dofs = [scene.joints[j].dof for j in FREE_JOINTS]
    M = full[np.ix_(dofs, dofs)]
    K, C = np.zeros((2, 2)), np.zeros((2, 2))
    q0, v0 = data.qpos.copy(), data.qvel.copy()
    for col, dof in enumerate(dofs):
        e = np.zeros(model.nv)
        e[dof] = _FD_STEP
        K[:, col] = -(_lattice_force(scene, q0 + e, v0) - _lattice_force(scene, q0 - e, v0))[dofs] / (2 * _FD_STEP)
        C[:, col] = -(_lattice_force(scene, q0, v0 + e) - _lattice_force(scene, q0, v0 - e))[dofs] / (2 * _FD_STEP)
    if glide:
        C = C + np.diag(model.dof_damping[dofs])
    return M, C, 0.5 * (K + K.T)


def modes(M: np.ndarray, C: np.ndarray, K: np.ndarray) -> list[dict]:
    """Damped modes of M x'' + C x' + K x = 0, lowest first: hz (|s| / 2 pi), damping_ratio, kind."""
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    s, vec = np.linalg.eig(A)
    rows = []
    for k in np.flatnonzero(s.imag > 0):
        x = vec[:n, k]
        energy = np.abs(x) ** 2 * np.diag(M)
        rows.append({"hz": float(abs(s[k]) / (2 * math.pi)), "damping_ratio": float(-s[k].real / abs(s[k])),
                     "kind": KINDS[FREE_JOINTS[int(np.argmax(energy))]]})
    if len(rows) != n:
        raise ValueError(f"expected {n} underdamped modes, got eigenvalues {s}")
    return sorted(rows, key=lambda r: r["hz"])


def ring_down(scene: CrawlerScene, data: mujoco.MjData, joint: str, speed: float, duration: float) -> dict:
    """Kick `joint` by `speed` (m/s) with the bottom glide locked (its DOF's velocity zeroed each step,
    the held pad) and fit the free response of that joint: frequency from the mean period between
    upward zero crossings of its displacement from rest, damping ratio from the logarithmic decrement
    of successive peaks. Returns hz and damping_ratio."""
    model = scene.model
    i, b = scene.joints[joint], scene.joints["glide_bottom"]
    rest = data.qpos[i.qpos]
    data.qvel[i.dof] = speed
    n = round(duration / model.opt.timestep)
    x = np.empty(n)
    with scene.lattice():
        for k in range(n):
            data.qvel[b.dof] = 0.0
            mujoco.mj_step(model, data)
            x[k] = data.qpos[i.qpos] - rest
    t = np.arange(1, n + 1) * model.opt.timestep
    up = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    t_up = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    if t_up.size < 3:
        raise ValueError(f"ring_down: fewer than 3 oscillations of {joint} in {duration} s")
    period = float(np.mean(np.diff(t_up)))
    peaks = np.array([np.max(x[a:c]) for a, c in zip(up[:-1], up[1:])])
    decrement = float(np.mean(np.log(peaks[:-1] / peaks[1:])))
    return {"hz": 1.0 / period, "damping_ratio": decrement / math.sqrt(4 * math.pi**2 + decrement**2)}


def compare_state(design: str, gait: str, state: dict, law: LatticeLaw, zeta_model: float) -> list[dict]:
    """Report rows {design, state, mode, fe_hz, sim_hz, rel_err, damping_ratio_model, damping_ratio_sim}
    for the lowest shear and hole-opening modes of one FE stance record, in the scene of `gait` (the one
    whose rigid masses the FE study attached)."""
    st = state["state"]
    scene = stance_scene(design, st["eps"], law, gait)
    gamma, dbar = rest_state(scene.law, st["eps"], start=(st["gamma"], st["delta_bar"]))
    data = stance_data(scene, gamma, dbar)
    M, C, K = linearize(scene, data)
    sim = {r["kind"]: r for r in modes(M, C, K)}
    _, C_glide, _ = linearize(scene, data, glide=True)
    with_glide = {r["kind"]: r for r in modes(M, C_glide, K)}
    rows = []
    for j, kind in enumerate(("shear", "hole opening")):  # FREE_JOINTS order
        fe = state["modes"][state["lowest"][FE_KINDS[kind]]]
        s = sim[kind]
        rows.append({"design": design, "state": st["name"], "mode": kind, "fe_hz": fe["hz"], "sim_hz": s["hz"],
                     "rel_err": (s["hz"] - fe["hz"]) / fe["hz"], "damping_ratio_model": zeta_model,
                     "damping_ratio_fe": fe["damping_ratio"], "damping_ratio_sim": s["damping_ratio"],
                     "damping_rel_err": (s["damping_ratio"] - zeta_model) / zeta_model,
                     "damping_ratio_sim_with_glide": with_glide[kind]["damping_ratio"],
                     "sim_damping_N_s_per_m": float(C[j, j]), "sim_mass_kg": float(M[j, j]),
                     "sim_stiffness_N_per_m": float(K[j, j]),
                     "sim_rest_state": {"gamma": gamma, "delta_bar": dbar}})
    return rows


def mode_table(fe: dict | None = None) -> list[dict]:
    """All rows of `compare_state` over the designs and stances of the FE modal study."""
    fe = load_fe_modes() if fe is None else fe
    zeta = fe["elastomer"]["damping_ratio"]
    rows = []
    for design, rec in fe["designs"].items():
        law = LatticeLaw.load(ASSETS_DIR / f"force_law_{design}.json")
        for state in rec["states"]:
            rows.extend(compare_state(design, rec["gait"], state, law, zeta))
    return rows


def within_tolerance(row: dict) -> bool:
    """Frequency within 5 % of FE and damping ratio within 10 % of the loss model's."""
    return abs(row["rel_err"]) <= FREQUENCY_TOLERANCE and abs(row["damping_rel_err"]) <= DAMPING_TOLERANCE
