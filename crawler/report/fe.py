"""The FE side of the report: the shipped FE assets, each read with the command that made it
(`assets/fe/MANIFEST.json`, `Provenance`), the report sections made from them (landscape,
passive nudging and the robot design, active nudging, the FE energy comparison, global
switching at the global gait's compressions) and the FE references the simulated gaits are
compared with (`fe_reference`).

JSON and numpy only: the FE code is never imported. FE assets are per unit depth (N/m, J/m) at
scale 1 and are scaled to the robot by the exact hyperelastic similarity of the lattice (docs/physics.md)
(forces per depth x s, energies per depth x s^2, times the depth).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from fe_surrogate.law.force_law import ASSETS_DIR as ASSETS
from crawler.experiments.bench import FE_IN_THE_LOOP
from crawler.report import figures as figs
from crawler.robot.params import LatticeParams
from crawler.report.section import Section, missing_section



MANIFEST = "fe/MANIFEST.json"

# What builds each input when the manifest does not say (shown for missing assets only).
FALLBACK_COMMANDS = {
    "fe/landscape_sliding/landscape.json": "python -m fe_surrogate landscape --bc sliding --out out/landscape",
    "fe/active/active.json": "python -m fe_surrogate active --eps 0.0814 --bc sliding --out out/active",
    "fe/energy/energy.json": "python -m fe_surrogate energy --out out/energy",
    "robot_design.json": "python -m fe_surrogate design",
    "robot_design_cusp/cusp.json": "python -m fe_surrogate design",
    "fe/robot_switching/robot_fe_reference.json": "python -m fe_surrogate fit --design robot --report out/fit_report",
    "fe/global_switching/global_switching.json":
        "python -m fe_surrogate global --eps-low 0.03 --eps-high 0.0845 --out out/global_switching",
}

ROBOT_SWITCHING = "fe/robot_switching/robot_fe_reference.json"

GLOBAL_SWITCHING = "fe/global_switching/global_switching.json"


# The compressions of the shipped FE global switching (GLOBAL_SWITCHING), which the report's
# global gait runs at: the mirror-symmetric baseline lattice (the robot design is nudged to stay
# symmetric under compression) from below its B1 (eps = 0.039, bonded) to the sheared state at
# the FE energy comparison's eps* = 0.0845; the robot's shear bias
# (CompressionParams.shear_bias_force) sets the shear direction.
GLOBAL_COMPRESSION_LOW = 0.03

GLOBAL_COMPRESSION_HIGH = 0.0845


class MissingAsset(FileNotFoundError):
    """A shipped input is absent; `command` builds it."""

    def __init__(self, path: Path, command: str) -> None:
        super().__init__(f"missing asset: {path}; build with `{command}`")
        self.path, self.command = path, command


class Provenance:
    """Which command made each shipped file (assets/fe/MANIFEST.json), and loading with that check.

    Manifest entries list files relative to `assets/fe`; `command(path)` gives
    the entry's command, or "source: <path>" when no entry lists the file.
    """

    def __init__(self, assets: Path) -> None:
        self.assets = Path(assets)
        manifest = self.assets / MANIFEST
        self.manifest_found = manifest.exists()
        entries = json.loads(manifest.read_text())["entries"] if self.manifest_found else {}
        base = manifest.parent.resolve()
        self._commands = {(base / f).resolve(): e["command"] for e in entries.values() for f in e["files"]}

    def path(self, relative: str) -> Path:
        return self.assets / relative

    def command(self, relative: str) -> str:
        found = self._commands.get(self.path(relative).resolve())
        return f"`{found}`" if found else f"source: assets/{relative}"

    def json(self, relative: str) -> dict:
        """A shipped JSON file; MissingAsset when absent."""
        path = self.path(relative)
        if not path.exists():
            raise MissingAsset(path, self._build_command(relative))
        return json.loads(path.read_text())

    def npz(self, relative: str) -> dict[str, np.ndarray]:
        path = self.path(relative)
        if not path.exists():
            raise MissingAsset(path, self._build_command(relative))
        with np.load(path) as data:
            return {k: data[k] for k in data.files}

    def _build_command(self, relative: str) -> str:
        found = self._commands.get(self.path(relative).resolve())
        return found or FALLBACK_COMMANDS.get(relative, "(no known command)")


def _columns(arrays: Mapping[str, np.ndarray], prefix: str) -> dict[str, np.ndarray]:
    """The columns `prefix/<name>` of an npz as {name: array}."""
    return {k[len(prefix) + 1:]: v for k, v in arrays.items() if k.startswith(prefix + "/")}


def landscape_section(prov: Provenance, out: Path) -> Section:
    sec = Section("fe_landscape", "Baseline bifurcation landscape (FE, sliding BCs)")
    rel = "fe/landscape_sliding/landscape.json"
    land, branches = prov.json(rel), prov.npz("fe/landscape_sliding/branches.npz")
    sec.sources.append(f"{rel}, branches.npz: {prov.command(rel)}")
    names = sorted({k.split("/")[0] for k in branches})
    cols = {n: _columns(branches, n) for n in names}
    b1, b2 = land["B1"], land["symmetric"]["B2"]
    sec.put("mesh_dofs", land["mesh"]["dofs"])
    sec.put("B1_eps", b1["eps"])
    sec.put("B1_sigma", b1["sigma"])
    sec.put("B2_eps", b2["eps"])
    sec.put("symmetric_fold_eps", land["symmetric"]["lowest_eps"])
    for eps, s in land["sheared"]["samples"].items():
        sec.put(f"sheared_gamma_at_eps_{eps}", s["gamma"])
    for eps, s in land["symmetric"]["samples"].items():
        sec.put(f"symmetric_hole_closure_at_eps_{eps}", s["hole_closure_mm"], "mm")
    sec.put("fe_wall_time", land["wall_time_s"], "s")
    points = {"B1": b1, "B2": b2}
    sec.figures.append(figs.landscape_figure(out / "fe_landscape.png", cols, points,
                                             f"baseline lattice, sliding BCs, {land['mesh']['dofs']} DOFs").name)
    return sec


def robot_scale(lattice: LatticeParams) -> dict[str, float]:
    """Factors from FE (per unit depth, scale 1; N/m, J/m, mm) to the robot (N, J, m)."""
    s, depth = lattice.scale, lattice.depth
    return {"force_N_per_N_per_m": s * depth, "energy_J_per_J_per_m": s * s * depth, "length_m_per_mm": 1e-3 * s}


def switch_work(states: Mapping[str, Mapping[str, float]]) -> dict[str, float] | None:
    """Quasi-static positive work of a force-controlled bellow (J/m) for the two switches, from FE states.

    Forward: F_n rises from 0 at EP1 along the stable path to NB1 (work E_NB1 -
    E_EP1), the lattice snaps to ES0 at constant F_NB1 (work F_NB1 (delta_ES0 -
    delta_NB1)), then the released force does negative work down to ES1.
    Return: pulling from ES1 to NLP1 (E_NLP1 - E_ES1), the snap to EP0 at
    constant F_NLP1, release to EP1. None when the states carry no energies.
    States: F_n_N_per_m, delta_mm, energy_J_per_m.
    """
    need = ("EP1", "NB1", "ES0", "ES1", "NLP1", "EP0")
    if not all(n in states and states[n].get("energy_J_per_m") is not None for n in need):
        return None
    e = {n: states[n]["energy_J_per_m"] for n in need}
    f = {n: states[n]["F_n_N_per_m"] for n in need}
    d = {n: 1e-3 * states[n]["delta_mm"] for n in need}  # m, so that N/m x m = J/m
    forward = e["NB1"] - e["EP1"] + f["NB1"] * (d["ES0"] - d["NB1"])
    back = e["NLP1"] - e["ES1"] + f["NLP1"] * (d["EP0"] - d["NLP1"])
    return {"forward_J_per_m": forward, "return_J_per_m": back, "cycle_J_per_m": forward + back}


def robot_switch_work(prov: Provenance, lattice: LatticeParams) -> dict[str, float]:
    """Direct-FE quasi-static bellow work of the robot design's switches (ROBOT_SWITCHING), at the robot scale.

    The asset's fe.work_bar holds the positive bellow work of one forward and one return switch
    along the FE active path as w = W / (mu L^2) per unit depth (dimensionless; L = (n_cols + 1) a,
    the FE block width, 50.2 mm at scale 1). At the robot, W (J) = w mu L_robot^2 depth =
    w x LatticeParams.energy_scale. Returns work_bar_forward, work_bar_return (dimensionless),
    forward_J, return_J, cycle_J (J, forward + return), eps_active and fe_width_mm (mm).
    MissingAsset when the file is absent; ValueError when its FE width is not the lattice's L.
    """
    record = prov.json(ROBOT_SWITCHING)
    fe, geometry = record["fe"], record["key"]["spec"]["geometry"]
    width_mm = fe_width_mm(geometry, lattice, ROBOT_SWITCHING)
    fwd, ret = fe["work_bar"]["forward"], fe["work_bar"]["return"]
    fc = force_controlled_work_bar(fe, width_mm, 2.0 * geometry["r"], record["key"]["spec"]["material"]["mu"])
    scale = lattice.energy_scale
    return {"work_bar_forward": fwd, "work_bar_return": ret, "forward_J": fwd * scale, "return_J": ret * scale,
            "cycle_J": (fwd + ret) * scale, "eps_active": fe["eps_active"], "fe_width_mm": width_mm,
            **{f"force_control_{k}_J": v * scale for k, v in fc.items()}}


def fe_width_mm(geometry: Mapping[str, Any], lattice: LatticeParams, source: str) -> float:
    """The FE lattice width L = (n_cols + 1) a (mm, scale 1) of an asset's geometry record; ValueError
    naming source when it is not the robot lattice's L at scale 1 (the FE-to-robot scaling needs it)."""
    width_mm = (geometry["n_cols"] + 1) * geometry["a"]
    if not math.isclose(1e-3 * width_mm * lattice.scale, lattice.length, rel_tol=1e-9):
        raise ValueError(f"{source}: FE width {width_mm} mm at scale 1 is not the lattice's "
                         f"L = {1e3 * lattice.length / lattice.scale} mm")
    return width_mm


def _integral(x: np.ndarray, y: np.ndarray, a: float, b: float) -> float:
    """Exact integral from a to b of the piecewise-linear interpolant of y(x) (x increasing)."""
    lo, hi = min(a, b), max(a, b)
    xs = np.concatenate([[lo], x[(x > lo) & (x < hi)], [hi]])
    value = float(np.sum(0.5 * (np.interp(xs[1:], x, y) + np.interp(xs[:-1], x, y)) * np.diff(xs)))
    return value if b >= a else -value


def force_controlled_work_bar(fe: Mapping[str, Any], width_mm: float, two_r_mm: float, mu: float) -> dict[str, float]:
    """Quasi-static work of a force-controlled bellow that pushes just to NB1's force and pulls just
    to NLP1's, as w = W/(mu L^2) per depth, from the FE record of `fe_surrogate.law.report`.

    The FE delta-controlled path F_n(delta) (fe._curves.active.up, delta in mm increasing,
    F_n in N/mm: EP1 -> NB1 -> NLP1 -> ES1 -> ES0) is single-valued in delta. Under force control:
    forward = int_EP1^NB1 F_n d delta + F_NB1 (delta_ES0 - delta_NB1) (the snap to ES0 at
    constant force); return = int_ES1^NLP1 F_n d delta + F_NLP1 (delta_EP0 - delta_NLP1); the
    releases (ES0 -> ES1, EP0 -> EP1) do no positive work. Returns forward, return and cycle.
    Unlike the displacement-controlled FE work (fe.work_bar), this pays for each snap.
    """
    path = fe["_curves"]["active"]["up"]
    x, y = np.asarray(path["delta"], dtype=float), np.asarray(path["F_n"], dtype=float)
    if x.size < 2 or np.any(np.diff(x) <= 0):
        raise ValueError("the FE active path is not single-valued in delta: no force-controlled work")
    states, mu_L = fe["states"], mu * width_mm
    delta = {k: v["delta_bar"] * two_r_mm for k, v in states.items()}
    force = {k: v["F_bar"] * mu_L for k, v in states.items()}
    forward = _integral(x, y, delta["EP1"], delta["NB1"]) + force["NB1"] * (delta["ES0"] - delta["NB1"])
    back = _integral(x, y, delta["ES1"], delta["NLP1"]) + force["NLP1"] * (delta["EP0"] - delta["NLP1"])
    scale = mu * width_mm**2  # N: W per depth (N mm / mm) -> w
    return {"forward": forward / scale, "return": back / scale, "cycle": (forward + back) / scale}


def nudging_section(prov: Provenance, out: Path, lattice: LatticeParams) -> Section:
    sec = Section("fe_nudging", "Passive nudging: B1 locus, cusp and the robot design (FE, bonded BCs)")
    cusp_rel, design_rel = "robot_design_cusp/cusp.json", "robot_design.json"
    cusp, design = prov.json(cusp_rel), prov.json(design_rel)
    sec.sources += [f"{cusp_rel}: {prov.command(cusp_rel)}", f"{design_rel}: {prov.command(design_rel)}"]
    sym = design["design"]["symmetric_nudge"]
    rest, switching = design["checks"]["rest"], design["checks"]["switching"]["force_control"]
    scale = robot_scale(lattice)
    sec.put("eta_cusp", cusp["eta_cusp"], "mm")
    sec.put("cusp_hole_closure_pct", cusp["hole_closure_pct"], "% of 2r")
    sec.put("cusp_eps", cusp["eps_cusp"])
    sec.put("design_eta", sym["eta"], "mm")
    sec.put("design_eta_over_cusp", sym["eta"] / cusp["eta_cusp"])
    sec.put("design_hole_closure_pct", sym["closure_pct"], "% of 2r")
    sec.put("rest_eps", rest["eps"])
    sec.put("rest_gamma", rest["gamma"])
    sec.put("rest_hole_closure_mm", rest["hole_closure_mm"], "mm")
    for name in ("NB1", "NLP1"):
        sec.put(f"{name}_F_n", switching[name]["F_n_N_per_m"], "N/m")
        sec.put(f"{name}_F_n_robot", switching[name]["F_n_N_per_m"] * scale["force_N_per_N_per_m"], "N")
    gamma_es1 = switching["ES1"]["gamma"]
    sec.put("ES1_gamma", gamma_es1)
    # each stroke slides the free fixture by the change of u_s = gamma H, from the rest state to ES1
    sec.put("fe_stride_robot", 1e3 * abs(gamma_es1 - rest["gamma"]) * lattice.length, "mm")
    work = switch_work(switching)
    if work is None:
        _robot_switching_numbers(sec, prov, lattice)
    else:
        for k, v in work.items():
            sec.put(f"switch_work_{k}", v, "J/m")
        sec.put("switch_work_cycle_robot", work["cycle_J_per_m"] * scale["energy_J_per_J_per_m"], "J")
    sec.put("natural_path_max_abs_gamma", design["checks"]["natural_path"]["max_abs_gamma"])
    sec.put("fe_wall_time_design", design["wall_time_s"], "s")
    sec.put("fe_wall_time_cusp", cusp["wall_time_s"]["total"], "s")
    if abs(rest["eps"] - lattice.compression) > 1e-12:
        sec.notes.append(f"the design's rest compression {rest['eps']} differs from the robot's {lattice.compression}")
    locus = cusp["locus"]
    sec.figures.append(figs.nudging_figure(
        out / "fe_nudging.png", locus, {"eta": cusp["eta_cusp"], "closure_pct": cusp["hole_closure_pct"],
                                        "eps": cusp["eps_cusp"]},
        sym["eta"], sym["closure_pct"], "B1 locus of the symmetric-mode nudge (bonded): the cusp and the robot design").name)
    return sec


def _robot_switching_numbers(sec: Section, prov: Provenance, lattice: LatticeParams) -> None:
    """Put the robot design's FE switch work (robot_switch_work) into sec, or a note when the asset is missing."""
    try:
        fe = robot_switch_work(prov, lattice)
    except MissingAsset as error:
        sec.notes.append(f"The design record holds no energies at its switching states, and {error}: the FE "
                         "quasi-static switch energy of the robot design is not available.")
        return
    sec.sources.append(f"{ROBOT_SWITCHING}: {prov.command(ROBOT_SWITCHING)}")
    sec.put("switch_work_bar_forward", fe["work_bar_forward"], "W/(mu L^2 depth)")
    sec.put("switch_work_bar_return", fe["work_bar_return"], "W/(mu L^2 depth)")
    sec.put("switch_work_forward_robot", fe["forward_J"], "J")
    sec.put("switch_work_return_robot", fe["return_J"], "J")
    sec.put("switch_work_cycle_robot", fe["cycle_J"], "J")
    sec.put("switch_work_force_control_cycle_robot", fe["force_control_cycle_J"], "J")
    sec.put("switch_work_eps_active", fe["eps_active"])
    sec.notes.append(f"switch work: direct FE of the robot design ({ROBOT_SWITCHING}, fe.work_bar), positive bellow "
                     f"work of one forward and one return switch along the FE active path at eps = "
                     f"{fe['eps_active']}, w = W/(mu L^2) per depth with L = {fe['fe_width_mm']:.4g} mm; robot: "
                     f"W = w mu L^2 depth = w x {lattice.energy_scale:.4g} J (L = {1e3 * lattice.length:.4g} mm, "
                     f"depth {lattice.depth} m); cycle = forward + return")
    if abs(fe["eps_active"] - lattice.compression) > 1e-12:
        sec.notes.append(f"the FE switch work is at eps = {fe['eps_active']}, the robot's compression is "
                         f"{lattice.compression}")


ACTIVE_PATHS = ("symmetric_up", "symmetric_down", "sheared")

ACTIVE_STATES = ("EP1", "NB1", "ES0", "ES1", "NLP1", "EP0")


def active_section(prov: Provenance, out: Path) -> Section:
    sec = Section("fe_active", "Active nudging: F_n against delta (FE, baseline, sliding BCs)")
    rel = "fe/active/active.json"
    active, paths = prov.json(rel), prov.npz("fe/active/active_paths.npz")
    sec.sources.append(f"{rel}, active_paths.npz: {prov.command(rel)}")
    pairs, states = {}, {}
    for pair in ("point", "spread"):
        record = active[f"{pair}_pair"]
        pairs[pair] = {p: _columns(paths, f"{pair}/{p}") for p in ACTIVE_PATHS}
        for cols in pairs[pair].values():
            cols["F_n"] = 1e3 * cols["F_n"]  # the npz holds FE units, N/mm of depth; the JSON N/m
        states[pair] = {n: (record[n]["delta_mm"], record[n]["F_n_N_per_m"]) for n in ACTIVE_STATES}
        for n in ("NB1", "NLP1", "NDLP1", "NDLP2"):
            sec.put(f"{pair}_{n}_F_n", record[n]["F_n_N_per_m"], "N/m")
        sec.put(f"{pair}_ES1_gamma", record["ES1"]["gamma"])
        work = switch_work(record)
        for k, v in (work or {}).items():
            sec.put(f"{pair}_force_controlled_switch_work_{k}", v, "J/m")
    sec.put("eps", active["eps"])
    sec.put("fe_wall_time", active["wall_time_s"], "s")
    sec.notes.append("switch work under force control: E_NB1 - E_EP1 + F_NB1 (delta_ES0 - delta_NB1) forward, "
                     "E_NLP1 - E_ES1 + F_NLP1 (delta_EP0 - delta_NLP1) back (computed here from the asset's states)")
    sec.figures.append(figs.active_figure(out / "fe_active.png", pairs, states,
                                          f"active nudging at eps = {active['eps']} (baseline, sliding)").name)
    return sec


def fe_energy_section(prov: Provenance, out: Path) -> Section:
    sec = Section("fe_energy", "Actuation energy, local against global switching (FE, baseline, sliding BCs)")
    rel = "fe/energy/energy.json"
    energy = prov.json(rel)
    sec.sources.append(f"{rel}: {prov.command(rel)}")
    for key, unit in (("eps_star", ""), ("eps_B1", ""), ("target_shear_us_over_L", ""), ("global_J_per_m", "J/m"),
                      ("local_forward_J_per_m", "J/m"), ("local_return_J_per_m", "J/m"), ("ratio_forward", ""),
                      ("ratio_round_trip", "")):
        sec.put(key, energy[key], unit)
    sec.put("converged", bool(energy["checks"]["converged"]))
    sec.put("local_forward_halved_step_rel_change", energy["checks"]["halved_step_rel_change"]["local_forward"])
    sec.put("fe_wall_time", energy["wall_time_s"]["total"], "s")
    if not energy["checks"]["converged"]:
        sec.notes.append("the asset says converged: false (halving the step changes the local forward energy by "
                         f"{energy['checks']['halved_step_rel_change']['local_forward']:.2%})")
    bars = {"global": energy["global_J_per_m"], "local forward": energy["local_forward_J_per_m"],
            "local round trip": energy["local_forward_J_per_m"] + energy["local_return_J_per_m"]}
    ratios = {"forward": energy["ratio_forward"], "round trip": energy["ratio_round_trip"]}
    sec.figures.append(figs.bar_panels(out / "fe_energy.png", [("energy per unit depth (J/m)", bars),
                                                               ("local / global", ratios)],
                                       f"u_s/L = {energy['target_shear_us_over_L']}: global compression from B1 "
                                       f"against local active nudging at eps* = {energy['eps_star']:.4f}",
                                       colours=["#c0392b", "#1f5fbf", "#5dade2"]).name)
    return sec


def global_switching_section(prov: Provenance, lattice: LatticeParams) -> Section:
    """The baseline lattice's quasi-static global switching (GLOBAL_SWITCHING; bonded, shear and hole free)
    at the robot scale: FE stride |gamma_high - gamma_low| H (mm) and the loading work of the compression,
    W = w mu L_robot^2 depth = w x LatticeParams.energy_scale (J; w = work_bar.total, per unit depth over
    mu L^2 with L the FE width). matches_global_gait: the asset's compressions are the global gait's."""
    sec = Section("fe_global", "Global switching at the global gait's compressions (FE, baseline, bonded BCs)")
    record = prov.json(GLOBAL_SWITCHING)
    sec.sources.append(f"{GLOBAL_SWITCHING}: {prov.command(GLOBAL_SWITCHING)}")
    width_mm = fe_width_mm(record["model"]["geometry"], lattice, GLOBAL_SWITCHING)
    low, high, checks = record["states"]["low"], record["states"]["high"], record["checks"]
    for key in ("eps_low", "eps_high", "eps_B1"):
        sec.put(key, record[key])
    for name, state in (("low", low), ("high", high)):
        sec.put(f"gamma_{name}", state["gamma"])
        sec.put(f"delta_bar_{name}", state["delta_bar"])
    sec.put("work_bar", record["work_bar"]["total"], "W/(mu L^2 depth)")
    sec.put("fe_stride_robot", 1e3 * record["stride_gamma"] * lattice.length, "mm")
    sec.put("work_robot", record["work_bar"]["total"] * lattice.energy_scale, "J")
    sec.put("reversible", bool(record["reversible"]))
    sec.put("work_vs_energy_rel_mismatch", checks["work_vs_energy_rel_mismatch"])
    sec.put("halved_step_rel_change_work", checks["halved_step_rel_change"]["work"])
    sec.put("converged", bool(checks["converged"]))
    sec.put("mesh_dofs", record["model"]["mesh"]["dofs"])
    sec.put("fe_wall_time", record["wall_time_s"]["total"], "s")
    matches = (record["eps_low"], record["eps_high"]) == (GLOBAL_COMPRESSION_LOW, GLOBAL_COMPRESSION_HIGH)
    sec.put("matches_global_gait", matches)
    sec.notes.append(f"quasi-static work of the compressive force from eps = {record['eps_low']} (fundamental) to "
                     f"{record['eps_high']} (sheared, gamma > 0), w = W/(mu L^2) per depth with L = {width_mm:.4g} mm; "
                     f"robot: W = w x {lattice.energy_scale:.4g} J (L = {1e3 * lattice.length:.4g} mm, depth "
                     f"{lattice.depth} m). Reversible (no fold or snap in eps on the path): "
                     f"{bool(record['reversible'])}, so unloading " + ("gives the work back" if record["reversible"]
                                                                       else "does not retrace the path"))
    if not matches:
        sec.notes.append(f"the asset's compressions ({record['eps_low']}, {record['eps_high']}) are not the global "
                         f"gait's ({GLOBAL_COMPRESSION_LOW}, {GLOBAL_COMPRESSION_HIGH}): the gait's FE stride and "
                         "energy are n/a")
    if not checks["converged"]:
        sec.notes.append("the asset says converged: false (halving the steps changes the work by "
                         f"{checks['halved_step_rel_change']['work']:.2%})")
    return sec


def fe_reference(sections: Mapping[str, Section], lattice: LatticeParams) -> dict:
    """FE stride and quasi-static switch energy of each gait at the robot scale, where the assets hold them."""
    ref: dict[str, Any] = {"stride_mm": {}, "energy_J": {}, "energy_force_control_J": {}, "sources": [], "notes": []}
    _global_reference(ref, sections.get("fe_global"))
    nudging = sections.get("fe_nudging")
    if nudging is None or nudging.missing:
        ref["notes"].append("no robot design record: no FE stride or switch energy")
        return ref
    numbers = {k: v for k, (v, _) in nudging.numbers.items()}
    ref["sources"] += nudging.sources
    ref["stride_mm"]["local"] = numbers["fe_stride_robot"]
    ref["notes"].append(f"FE stride of the local gait: |gamma_ES1 - gamma_rest| x H = "
                        f"|{numbers['ES1_gamma']:.5g} - {numbers['rest_gamma']:.3g}| x "
                        f"{1e3 * lattice.length:.4g} mm (robot design at eps = {numbers['rest_eps']})")
    if "switch_work_force_control_cycle_robot" in numbers:
        ref["energy_force_control_J"]["local"] = numbers["switch_work_force_control_cycle_robot"]
    if "switch_work_cycle_robot" in numbers:
        ref["energy_J"]["local"] = numbers["switch_work_cycle_robot"]
        ref["notes"].append("FE switch energy of the robot design: the positive bellow work of one forward and one "
                            "return switch along the FE delta-controlled path (displacement control) and the force-"
                            "controlled cycle at the switching forces; the gaits are compared with the FE in their own "
                            "control mode and accounting rule by crawler.report.fe_modes")
    else:
        ref["notes"].append("no FE switch energy of the robot design (no energies in the design record, no "
                            f"{ROBOT_SWITCHING}): the local gait's FE energy is n/a")
    return ref


def _global_reference(ref: dict[str, Any], glob: Section | None) -> None:
    """Put the global gait's FE stride and energy (global_switching_section) into ref, or a note saying why not."""
    if glob is None or glob.missing:
        ref["notes"].append(f"global gait: no FE global switching ({GLOBAL_SWITCHING} missing): its FE stride and "
                            "energy are n/a")
        return
    numbers = {k: v for k, (v, _) in glob.numbers.items()}
    ref["sources"] += glob.sources
    if not numbers["matches_global_gait"]:
        ref["notes"].append(f"global gait: the FE global switching is at eps = ({numbers['eps_low']}, "
                            f"{numbers['eps_high']}), the gait runs at ({GLOBAL_COMPRESSION_LOW}, "
                            f"{GLOBAL_COMPRESSION_HIGH}): its FE stride and energy are n/a")
        return
    ref["stride_mm"]["global"] = numbers["fe_stride_robot"]
    ref["energy_J"]["global"] = numbers["work_robot"]
    ref["notes"].append("global gait, against the FE of the baseline lattice (bonded, shear and hole free) at the same "
                        f"compressions: stride |gamma_high - gamma_low| x H = |{numbers['gamma_high']:.5g} - "
                        f"{numbers['gamma_low']:.3g}| x H; energy: the FE quasi-static loading work of the compression "
                        f"from eps = {numbers['eps_low']} to {numbers['eps_high']} (path reversible: "
                        f"{numbers['reversible']})")


def fe_sections(prov: Provenance, out: Path, lattice: LatticeParams) -> list[Section]:
    makers = (("fe_landscape", "Baseline bifurcation landscape (FE)", lambda: landscape_section(prov, out)),
              ("fe_nudging", "Passive nudging and the robot design (FE)", lambda: nudging_section(prov, out, lattice)),
              ("fe_active", "Active nudging (FE)", lambda: active_section(prov, out)),
              ("fe_energy", "Actuation energy, local against global (FE)", lambda: fe_energy_section(prov, out)),
              ("fe_global", "Global switching at the global gait's compressions (FE)",
               lambda: global_switching_section(prov, lattice)))
    sections = []
    for key, title, make in makers:
        try:
            sections.append(make())
        except MissingAsset as error:
            sections.append(missing_section(key, title, str(error)))
    return sections


def fe_in_the_loop(prov: Provenance) -> tuple[dict, str] | None:
    """(the shipped FE-in-the-loop record, its source line); None when it is not shipped."""
    if not prov.path(FE_IN_THE_LOOP).is_file():
        return None
    return prov.json(FE_IN_THE_LOOP), f"FE in the loop: assets/{FE_IN_THE_LOOP}: {prov.command(FE_IN_THE_LOOP)}"


def fe_costs(sections: Mapping[str, Section]) -> dict[str, float]:
    """FE wall times of the switching computations (s), from the assets."""
    costs = {}
    for key, number, label in (("fe_nudging", "fe_wall_time_design", "robot design + switching (design)"),
                               ("fe_active", "fe_wall_time", "active nudging, 2 pairs (active)")):
        sec = sections.get(key)
        if sec is not None and number in sec.numbers:
            costs[label] = sec.numbers[number][0]
    return costs
