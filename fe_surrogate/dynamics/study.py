"""`python -m fe_surrogate modes`: vibration modes of the lattice at the gaits' stance states.

For each design (the robot's nudged lattice and the baseline) and each rest state its gait
visits (robot, local gait at eps = 0.06: the symmetric state EP1 and the sheared state ES1;
baseline, global gait: the fundamental state at eps_low = 0.03 and the sheared state at
eps_high = 0.0845, whose mirror image has the same modes), with the targets read from the
shipped FE switching records (assets/fe/robot_switching, assets/fe/global_switching):

* the FE rest state (fe_surrogate.dynamics.stance), its tangent K_t and the consistent mass
  M at robot scale (fe_surrogate.dynamics.mass);
* the Guyan basis on (u_a, u_s, delta) and M_r, K_r, C_r (3 x 3, cross terms kept), with
  K_r against the shipped law's Hessian (relative Frobenius difference);
* the lowest modes with the rigid top mass on u_s (fe_surrogate.dynamics.modes), classified,
  and the reduced (u_s, delta) model's modes;
* Rayleigh damping fitted to zeta = eta/2 at the state's lowest shear and hole-opening modes
  (fe_surrogate.dynamics.elastomer), and the modal damping ratios it gives every mode;
* the robot-layer parameters (`sim_parameters`): the lattice's share of the mass moving with
  each coordinate and the equivalent viscous dampings of the hysteretic loss, c = eta k / omega,
  as dimensionless numbers that scale with the lattice (see `sim_parameters`).

Writes modes.json and modes.png (mode shapes) into the output folder.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.collections import PolyCollection

from fe_surrogate.dynamics.elastomer import Elastomer, rayleigh_pair
from fe_surrogate.dynamics.mass import RobotScale, area_mass_matrix
from fe_surrogate.dynamics.modes import ModalResult, free_vibration, reduced_modes
from fe_surrogate.dynamics.reduction import COORDINATES, guyan_basis, law_stiffness
from fe_surrogate.dynamics.stance import StanceTarget, reach_stance
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw
from fe_surrogate.law.pipeline import design_by_name
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.figures import element_outlines, save_figure

Log = Callable[[str], None]
FORMAT, VERSION, FILENAME, FIGURE = "fe-modes", 1, "modes.json", "modes.png"
DESIGNS = ("robot", "baseline")
GAITS = {"robot": "local", "baseline": "global"}  # the gait whose stances each design's modes are taken at
SHEAR, HOLE = "shear", "hole opening"


@dataclass(frozen=True)
class ModesOptions:
    """Options of the modal study.

    top_mass_local: rigid mass moving with the top fixture along x in the local gait (kg): fixture
        0.2 + carriage 0.1 + pad 0.02, the robot layer's hardware defaults (the FE layer does not
        read them); the robot design's stances.
    top_mass_global: the same in the global gait, which adds the compression servo's slide 0.2 (kg);
        the baseline's stances.
    scale, depth: the robot's lattice (in-plane scale, depth m).
    n_modes: modes computed per state; half_angle_deg: the bellow's spread pair;
    elastomer: density and loss model (fe_surrogate.dynamics.elastomer).
    """

    top_mass_local: float = 0.32
    top_mass_global: float = 0.52
    scale: float = 2.5
    depth: float = 0.1
    n_modes: int = 10
    half_angle_deg: float = 15.0
    elastomer: Elastomer = field(default_factory=Elastomer)

    def __post_init__(self):
        for name in ("top_mass_local", "top_mass_global"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise ValueError(f"ModesOptions.{name} must be a number >= 0 (kg), got {getattr(self, name)!r}")

    def top_mass(self, design: str) -> float:
        """The rigid top mass of the design's gait (GAITS)."""
        return self.top_mass_local if GAITS[design] == "local" else self.top_mass_global
        if not (isinstance(self.n_modes, int) and 2 <= self.n_modes <= 40):
            raise ValueError(f"ModesOptions.n_modes must be an integer in [2, 40], got {self.n_modes!r}")
        RobotScale(self.scale, self.depth)


def stance_targets(design: str) -> list[StanceTarget]:
    """The rest states the design's gait visits, from the shipped FE switching records."""
    if design == "robot":
        fe = json.loads((ASSETS_DIR / "fe" / "robot_switching" / "robot_fe_reference.json").read_text())["fe"]
        return [StanceTarget(k, fe["eps_active"], fe["states"][k]["gamma"], fe["states"][k]["delta_bar"])
                for k in ("EP1", "ES1")]
    if design == "baseline":
        rec = json.loads((ASSETS_DIR / "fe" / "global_switching" / "global_switching.json").read_text())
        names = {"low": "fundamental", "high": "sheared"}
        return [StanceTarget(f"{names[k]} eps={rec['states'][k]['eps']:g}", rec["states"][k]["eps"],
                             rec["states"][k]["gamma"], rec["states"][k]["delta_bar"]) for k in ("low", "high")]
    raise ValueError(f"design must be one of {DESIGNS}, got {design!r}")


def _mode_rows(res: ModalResult, alpha: float, beta: float) -> list[dict]:
    zeta = res.damping_ratios(alpha, beta)
    return [{"index": i, "hz": float(res.hz[i]), "kind": kind, "overlap_shear": float(res.overlaps[i, 0]),
             "overlap_hole": float(res.overlaps[i, 1]), "vertical_share": float(res.vertical[i]),
             "lattice_share": float(res.lattice_fraction[i]), "damping_ratio": float(zeta[i])}
            for i, kind in enumerate(res.kinds)]


def analyse_state(model, law: ForceLaw, target: StanceTarget, options: ModesOptions, symmetric: bool,
                  area_mass, top_mass: float, log: Log) -> tuple[dict, dict]:
    """One stance with the rigid `top_mass` (kg) on u_s: (JSON record, fields for the figure)."""
    t0 = time.perf_counter()
    scale, el = RobotScale(options.scale, options.depth), options.elastomer
    state = reach_stance(model, target, symmetric_spine=symmetric, half_angle_deg=options.half_angle_deg)
    K = scale.stiffness(model.assembler.tangent(state.u))
    M = scale.mass(area_mass, el.density)
    basis = guyan_basis(model, K, options.half_angle_deg)
    M_r, K_r = basis.project(M), basis.project(K)
    K_law = law_stiffness(law, target.eps, state.gamma, state.delta_bar, model.spec.geometry, scale,
                          model.spec.material.mu * 1e6)
    bc = model.boundary(shear="free")
    res = free_vibration(bc.space, bc.u_s_dof, K, M, top_mass, basis, options.n_modes)
    i_s, i_h = res.first(SHEAR), res.first(HOLE)
    if i_s is None or i_h is None:
        raise RuntimeError(f"{target.name}: no {'shear' if i_s is None else 'hole-opening'} mode among the "
                           f"lowest {options.n_modes}: raise n_modes")
    alpha, beta = rayleigh_pair(res.omega[[i_s, i_h]], el.damping_ratio, res.lattice_fraction[[i_s, i_h]])
    M2 = M_r[1:, 1:].copy()
    M2[0, 0] += top_mass
    w_red, _ = reduced_modes(M2, K_r[1:, 1:])
    rigid_x = np.zeros(M.shape[0])
    rigid_x[0::2] = 1.0
    lattice_mass = float(rigid_x @ (M @ rigid_x))
    bottom_share = lattice_mass - 2.0 * float(rigid_x @ (M @ basis.phi[:, 1])) + float(M_r[1, 1])
    C_r = alpha * M_r + beta * K_r
    record = {
        "state": state.describe(), "wall_time_s": None,
        "reduced": {"coordinates": list(COORDINATES), "units": {"M": "kg", "K": "N/m", "C": "N s/m"},
                    "M": M_r, "K": K_r, "C": C_r, "K_law": K_law,
                    "K_vs_law_rel_diff": float(np.linalg.norm(K_r - K_law) / np.linalg.norm(K_law)),
                    "K_vs_law_rel_diff_us_delta": float(np.linalg.norm(K_r[1:, 1:] - K_law[1:, 1:])
                                                        / np.linalg.norm(K_law[1:, 1:]))},
        "masses": {"lattice_kg": lattice_mass, "top_share_kg": float(M_r[1, 1]), "bottom_share_kg": bottom_share,
                   "compression_kg": float(M_r[0, 0]), "delta_guyan_kg": float(M_r[2, 2]),
                   "delta_mode_matched_kg": float(K_law[2, 2] / res.omega[i_h] ** 2),
                   "cross_us_delta_kg": float(M_r[1, 2]), "cross_ua_delta_kg": float(M_r[0, 2]),
                   "cross_ua_us_kg": float(M_r[0, 1]), "top_rigid_kg": top_mass},
        "rayleigh": {"alpha_per_s": alpha, "beta_s": beta, "fitted_at_hz": [float(res.hz[i_s]), float(res.hz[i_h])]},
        "modes": _mode_rows(res, alpha, beta), "lowest": {"shear": i_s, "hole_opening": i_h},
        "guyan_us_delta_hz": (w_red / (2 * np.pi)).tolist(),
    }
    record["wall_time_s"] = time.perf_counter() - t0
    log(f"  {target.name}: shear {res.hz[i_s]:.3f} Hz (mode {i_s}), hole {res.hz[i_h]:.3f} Hz (mode {i_h}); "
        f"Guyan {record['guyan_us_delta_hz']}; K_r vs law {record['reduced']['K_vs_law_rel_diff']:.2%} "
        f"({record['wall_time_s']:.0f} s)")
    shapes = {f"{target.name}: {k} {res.hz[i]:.2f} Hz": (state.u, res.shapes[:, i])
              for k, i in ((SHEAR, i_s), (HOLE, i_h))}
    return record, shapes


def sim_parameters(states: list[dict], options: ModesOptions, mu_pa: float) -> dict:
    """The robot layer's lattice masses and dampings from the stance records of one design.

    Masses as fractions of the lattice mass (geometric mean over the stances): top_share, bottom_share
    (the lattice mass moving with the top / bottom fixture along x when the other is held; the
    diagonal of the consistent kinetic energy in (x_top, x_bottom)), compression (on u_a), delta (the
    mode-matched effective mass of the hole opening: the law's static opening stiffness over the FE
    hole mode's omega^2, since the Guyan shape misses the internal cell motion the mode carries).
    damping_bar: the equivalent constant viscous dampings of the hysteretic loss at the stances'
    modes, c = eta k_ii / omega (shear, delta) and c = eta sqrt(k_aa m_aa) (compression), geometric
    mean over the stances, in units of eta sqrt(mu rho) L D (dimensionless). The robot layer uses
    the compression one; on shear and opening it applies the loss model state by state instead
    (crawler.robot.coupling): a constant c cannot give the loss model's damping ratio at stances
    whose stiffness differs (2.6x in shear between the robot's two stances).
    """
    el = options.elastomer
    L = RobotScale(options.scale, options.depth).length(50.2)
    unit = el.loss_factor * math.sqrt(mu_pa * el.density) * L * options.depth

    def gmean(values):
        return float(np.exp(np.mean(np.log(values))))

    def omega(rec, kind):
        return 2 * np.pi * rec["modes"][rec["lowest"][kind]]["hz"]

    m_lat = [s["masses"]["lattice_kg"] for s in states]
    frac = {k: gmean([s["masses"][key] / m for s, m in zip(states, m_lat)])
            for k, key in (("top_share", "top_share_kg"), ("bottom_share", "bottom_share_kg"),
                           ("compression", "compression_kg"), ("delta", "delta_mode_matched_kg"))}
    K = [np.asarray(s["reduced"]["K_law"]) for s in states]
    damp = {"shear": gmean([el.loss_factor * k[1, 1] / omega(s, "shear") for s, k in zip(states, K)]) / unit,
            "delta": gmean([el.loss_factor * k[2, 2] / omega(s, "hole_opening") for s, k in zip(states, K)]) / unit,
            "compression": gmean([el.loss_factor * math.sqrt(k[0, 0] * s["masses"]["compression_kg"])
                                  for s, k in zip(states, K)]) / unit}
    return {"mass_fractions": frac, "damping_bar": damp,
            "damping_unit": "eta sqrt(mu rho) L D (N s/m), L the lattice side, D its depth",
            "loss_factor": el.loss_factor, "density_kg_m3": el.density, "lattice_mass_kg_at_default": m_lat[0]}


def run_modes(options: ModesOptions = ModesOptions(), out: Path | None = None, designs=DESIGNS,
              log: Log = print) -> dict:
    """The study of the module docstring; writes modes.json and modes.png into `out` if given."""
    t0 = time.perf_counter()
    spec = ModelSpec.default(bc="bonded")
    result: dict = {"format": FORMAT, "version": VERSION, "command": "python -m fe_surrogate modes --out DIR",
                    "about": __doc__.strip().splitlines()[0], "options": asdict(options),
                    "elastomer": options.elastomer.describe(), "designs": {}}
    figure_fields = {}
    for name in designs:
        design = design_by_name(name, spec)
        model = design.model(spec)
        law = ForceLaw.load(ASSETS_DIR / f"force_law_{name}.json")
        area_mass = area_mass_matrix(model.assembler)
        log(f"{name}: {model.mesh.n_dofs} DOFs")
        states = []
        for target in stance_targets(name):
            rec, shapes = analyse_state(model, law, target, options, design.is_mirror_symmetric(), area_mass,
                                        options.top_mass(name), log)
            states.append(rec)
            figure_fields.update({f"{name} {k}": (model.mesh, *v) for k, v in shapes.items()})
        result["designs"][name] = {"model": model.describe(), "gait": GAITS[name], "states": states,
                                   "sim_parameters": sim_parameters(states, options, spec.material.mu * 1e6)}
    result["wall_time_s"] = time.perf_counter() - t0
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / FILENAME, result)
        mode_figure(out / FIGURE, figure_fields)
    return result


def mode_figure(path: Path, fields: dict) -> Path:
    """Mode shapes drawn on their rest states (mm, scale 1; each scaled to a 3 mm largest displacement)."""
    n = len(fields)
    cols = 4
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.3 * cols, 3.5 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, (label, (mesh, u, shape)) in zip(axes.ravel(), fields.items()):
        ax.add_collection(PolyCollection(element_outlines(mesh, u), facecolor="none", edgecolor="#bbbbbb",
                                         linewidths=0.2))
        moved = u + 3.0 / np.max(np.abs(shape)) * shape
        ax.add_collection(PolyCollection(element_outlines(mesh, moved), facecolor="#9ecae1",
                                         edgecolor="#3b6e99", linewidths=0.2, alpha=0.8))
        ax.autoscale_view()
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=8)
    return save_figure(fig, path, "lowest shear and hole-opening modes on their rest states (grey)")
