"""The report's gait sections: each gait run at its default rate and slowed to its quasi-static limit, against
the FE in the same control mode, and the like-for-like energy ratios of the headline.

Gaits (report.json "gaits"):

* `local`: the local gait with a displacement-controlled bellow (crawler.gaits.run.local_gait_for(law,
  bellow_control="displacement")): the hole opening moved between the law's symmetric and sheared rest states;
* `local_force_control`: the local gait with a force-controlled (pressure-driven) bellow, local_gait_for(law);
* `global`: the global gait (displacement-controlled compression servo) on the baseline law, compressed just
  enough to give the local gait's stride (equal stride: the FE global path's compression whose sheared state
  has the FE local stride, crawler.report.fe_modes.equal_stride_compression).
* `global_force_control`: the global gait with a force-controlled servo (a prescribed compressive load, the law's
  loads at the gait's compressions, crawler.gaits.for_law.servo_loads). On the baseline law's flat post-buckling
  plateau a load ramp cannot hold every compression (the law's load ripples there: it snaps at constant load past
  the compressions where the load falls), so this gait is compressed to the middle (in load) of the range of
  compressions a load ramp holds nearest the equal-stride one (crawler.gaits.for_law.load_reachable_compression):
  not at equal stride, and not in the ratios.

Each record carries the drive's energy per cycle at the default rate by the three accounting rules
(`energy_per_cycle_J`), the quasi-static limit of the headline rule from the convergence study
(crawler.gaits.quasi_static), the FE in the same mode (crawler.report.fe_modes), their relative errors, the
dynamic excess at the default rate, the stride and the steps outside the law's domain.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from crawler.gaits.accounting import RULE_DEFINITIONS, RULES
from crawler.gaits.definitions import ACTION_NAMES, Gait
from crawler.gaits.for_law import FITTED_GLOBAL, global_gait_for, load_reachable_compression, local_gait_for
from crawler.gaits.quasi_static import RAMP_FIELDS, Convergence, convergence_study
from crawler.gaits.run import GaitResult, run_gait
from crawler.report import figures as figs
from crawler.report.fe import GLOBAL_SWITCHING, ROBOT_SWITCHING, MissingAsset, Provenance
from crawler.report.fe_modes import (equal_stride_compression, global_fe_path, global_force_rules, global_rules,
                                     local_displacement_rules, local_force_rules)
from crawler.report.laws import (global_gait_law, law_global_cycle, law_global_force_cycle, law_label, law_local_cycle,
                                 law_local_stroke_cycle)
from crawler.report.options import ReportOptions
from crawler.report.section import Section, rel_err, rel_ratio
from crawler.robot.params import LatticeParams

HEADLINE_RULE = "per_phase"
CONTROL = {"local": "displacement", "local_force_control": "force", "global": "displacement",
           "global_force_control": "force"}
RATIO_DEFINITION = (
    "energy_ratio_local_to_global = local drive energy per cycle / global drive energy per cycle, both at equal "
    "stride (the global gait compressed just enough to give the local gait's stride), drive work only (central "
    "bellow or compression servo; pads excluded), quasi-static (the limit of the convergence study: the gaits' "
    "ramps slowed until the energy stops changing), accounted per_phase (the positive part of the drive's net "
    "work summed over the gait's phases: what a supply charged per stroke pays), with a displacement-controlled "
    "bellow; _force_control: the same with a force-controlled (pressure-driven) bellow; _from_B1: the global "
    "gait's one-off loading from compression_low up to its first bifurcation B1 left out of its energy")


def _fe_records(prov: Provenance) -> tuple[dict | None, dict | None, list[str]]:
    records, notes = [], []
    for rel in (ROBOT_SWITCHING, GLOBAL_SWITCHING):
        try:
            records.append(prov.json(rel))
        except MissingAsset as error:
            records.append(None)
            notes.append(f"no FE in the same control mode from {rel}: {error}")
    return records[0], records[1], notes


def report_gaits(law: Any, lattice: LatticeParams, prov: Provenance) -> tuple[dict[str, tuple[Gait, Any]], dict, list[str]]:
    """The report's gaits {key: (gait, law)}, their FE in the same mode {key: fe_modes record or None}, notes."""
    design, global_record, notes = _fe_records(prov)
    global_law, global_note = global_gait_law(law)
    notes.append(global_note)
    local = local_gait_for(law, lattice, bellow_control="displacement")
    force = local_gait_for(law, lattice)
    fe: dict[str, Any] = dict.fromkeys(CONTROL)
    high = FITTED_GLOBAL["compression_high"]
    if design is not None:
        fe["local"] = local_displacement_rules(design, lattice)
        try:
            fe["local_force_control"] = local_force_rules(design, lattice, force.push_force, force.pull_force)
        except ValueError as error:
            notes.append(f"local_force_control: no FE force-controlled cycle at the gait's forces: {error}")
        if global_record is not None:
            high = equal_stride_compression(global_record, fe["local"]["stride_mm"] / (1e3 * lattice.length))
    if global_record is not None:
        fe["global"] = global_rules(global_record, lattice, high)
    gaits = {"local": (local, law), "local_force_control": (force, law),
             "global": (global_gait_for(global_law, compression_high=high), global_law)}
    try:
        force_high, reachable = load_reachable_compression(global_law, high)
        gaits["global_force_control"] = (global_gait_for(global_law, servo_control="force", compression_high=force_high),
                                         global_law)
    except ValueError as error:
        notes.append(f"global_force_control: no force-controlled global gait on this law: {error}")
        return gaits, fe, notes
    windows = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in reachable)
    notes.append(f"global_force_control: compressed to eps = {force_high:.5g} (the equal-stride compression is "
                 f"{high:.5g}): the middle, in load, of the range of compressions a load ramp holds nearest it on "
                 f"the law's path (with the robot's shear bias a load ramp holds the law's lattice at eps in "
                 f"{windows} only)")
    if global_record is not None:
        try:
            fe["global_force_control"] = global_force_rules(global_record, lattice, force_high)
            fe_path = global_fe_path(global_record, global_record["eps_high"])
            peak = int(np.argmax(fe_path.sigma))
            notes.append(f"FE under a load ramp: the FE load rises from B1 (eps = {global_record['eps_B1']:.4g}) to its "
                         f"maximum at eps = {fe_path.eps[peak]:.4g} (+{fe_path.sigma[peak] / global_record['sigma_B1'] - 1:.2%}"
                         f" over B1's) and falls beyond: no snap at B1, a limit load there; FE snaps below "
                         f"eps = {force_high:.4g}: {len(fe['global_force_control']['snaps'])}")
        except ValueError as error:
            notes.append(f"global_force_control: no FE force-controlled cycle: {error}")
    return gaits, fe, notes


def _ramps(gait: Gait, ramps: tuple[float, ...]) -> tuple[float, ...]:
    own = getattr(gait, RAMP_FIELDS[gait.kind][0])
    return tuple(sorted(set(ramps) | {own}))


def gait_record(gait: Gait, result: GaitResult, study: Convergence, fe: Mapping[str, Any] | None,
                law_qs: Mapping[str, Any] | None, control: str) -> dict[str, Any]:
    """The report.json record of one gait (SI, strides in mm; see the module docstring)."""
    summary = result.summary()
    rules = {rule: summary[f"drive_energy_{rule}_J"] for rule in RULES}
    limit = {rule: study.limit(rule) for rule in RULES}
    slowest = study.slowest
    below = slowest.below_operating_point
    fe_rules = None if fe is None else fe["rules"]
    fe_energy = None if fe is None else fe_rules[HEADLINE_RULE]
    fe_stride = None if fe is None else fe["stride_mm"]
    own = study.at(getattr(gait, RAMP_FIELDS[gait.kind][0]))
    return {
        "gait": gait.to_dict(),
        "control": control,
        "accounting_rule": HEADLINE_RULE,
        "stride_mm": 1e3 * summary["stride_m"],
        "speed_mm_s": 1e3 * summary["speed_m_s"],
        "period_s": summary["period_s"],
        "energy_per_cycle_J": rules,
        "energy_per_cycle_J_by_actuator": {a: summary[f"energy_positive_J_{a}"] for a in ACTION_NAMES},
        "energy_net_per_cycle_J_by_actuator": {a: summary[f"energy_net_J_{a}"] for a in ACTION_NAMES},
        "cost_of_transport": summary["cost_of_transport"],
        "switches_ok": summary["switches_ok"],
        "failure_reason": summary["failure_reason"],
        "slip_max_mm": 1e3 * summary["slip_max_m"],
        "steps_outside_domain": summary["steps_outside_domain"] + sum(p.steps_outside_domain for p in study.points),
        "instability": result.instability,
        "wall_ms_per_cycle": summary["wall_ms_per_cycle"],
        "quasi_static_limit_J": limit[HEADLINE_RULE],
        "quasi_static_limit_J_by_rule": limit,
        "quasi_static_extrapolated": study.extrapolated(HEADLINE_RULE),
        "quasi_static_stride_mm": 1e3 * slowest.stride_m,
        "energy_at_slowest_ramp_J": slowest.rules[HEADLINE_RULE],
        "slowest_ramp_s": slowest.ramp,
        "below_operating_point_J": below,
        "quasi_static_limit_from_operating_point_J": limit[HEADLINE_RULE] - below,
        "fe_same_mode_J": fe_energy,
        "fe_same_mode_J_by_rule": fe_rules,
        "fe_below_operating_point_J": None if fe is None else fe.get("below_B1_J", 0.0),
        "fe_stride_mm": fe_stride,
        "energy_rel_err_vs_fe": rel_err(limit[HEADLINE_RULE], fe_energy),
        "energy_rel_err_vs_fe_at_slowest_ramp": rel_err(slowest.rules[HEADLINE_RULE], fe_energy),
        "energy_rel_err_vs_fe_by_rule": {r: rel_err(limit[r], None if fe is None else fe_rules[r]) for r in RULES},
        "stride_rel_err_vs_fe": rel_err(1e3 * slowest.stride_m, fe_stride),
        "stride_rel_err_vs_fe_at_default_rate": rel_err(1e3 * summary["stride_m"], fe_stride),
        "dynamic_excess_J": {rule: own.rules[rule] - limit[rule] for rule in RULES},
        "energy_law_qs_per_cycle_J": None if law_qs is None else law_qs["work_J"],
        "energy_rel_err_vs_law": None if law_qs is None else rel_err(limit[HEADLINE_RULE], law_qs["work_J"]),
        "quasi_static_study": {"ramps_s": [p.ramp for p in study.points],
                               "energy_J": {r: study.values(r).tolist() for r in RULES},
                               "stride_mm": [1e3 * p.stride_m for p in study.points],
                               "switches_ok": [p.switches_ok for p in study.points],
                               "below_operating_point_J": [p.below_operating_point for p in study.points],
                               "wall_s": [p.wall_s for p in study.points], "wall_total_s": study.wall_s},
        "per_cycle": {"stride_mm": (1e3 * result.stride[result.warmup_cycles:]).tolist(),
                      "drive_energy_J": result.drive_energy[result.warmup_cycles:].tolist(),
                      "switched": result.switched[result.warmup_cycles:].tolist()},
    }


def _law_qs(key: str, gait: Gait, law: Any, lattice: LatticeParams) -> tuple[dict | None, str, float | None]:
    """(the law's own quasi-static cycle record, a note, the law's B1 for the global gait)."""
    if key == "local_force_control":
        record, note = law_local_cycle(law, lattice, gait)
        return record, note, None
    if key == "global":
        record, note = law_global_cycle(law, lattice, gait)
        return (None if record is None else {"work_J": record["work_J"]}), note, None if record is None else record["eps_critical"]
    if key == "global_force_control":
        record, note = law_global_force_cycle(law, lattice, gait)
        return record, note, None if record is None else record["eps_critical"]
    record, note = law_local_stroke_cycle(law, lattice, gait)
    return record, note, None


def gait_sections(law: Any, out: Path, options: ReportOptions, prov: Provenance) -> tuple[list[Section], dict]:
    """The gait sections and the records of report.json ("gaits", the ratios, their definition, the headline)."""
    lattice = LatticeParams()
    gaits, fe, notes = report_gaits(law, lattice, prov)
    records, results, studies, law_notes = {}, {}, {}, []
    for key, (gait, gait_law) in gaits.items():
        law_qs, note, b1 = _law_qs(key, gait, gait_law, lattice)
        law_notes.append(note)
        results[key] = run_gait(gait, n_cycles=options.n_cycles, env={"law": gait_law}, keep_trajectory="all")
        ramps = options.convergence_ramps + dict(options.convergence_extra_ramps).get(key, ())
        studies[key] = convergence_study(gait, gait_law, _ramps(gait, ramps), operating_eps=b1)
        records[key] = gait_record(gait, results[key], studies[key], fe[key], law_qs, CONTROL[key])
    top = headline(records)
    crawl = _crawl_section(results, out, options, law, gaits)
    energy = _energy_section(records, out)
    compare = _compare_section(records, out, notes + law_notes)
    study = _study_section(records, out)
    return [crawl, energy, compare, study], {"gaits": records, **top}


def _ratio(records: Mapping[str, Mapping[str, Any]], local: str, key: str, below: bool) -> tuple[Any, Any]:
    """(simulated, FE) quasi-static ratio of `local` to the global gait, the global one from B1 if `below`."""
    glob, loc = records["global"], records[local]
    sim_global = glob["quasi_static_limit_J"] - (glob["below_operating_point_J"] if below else 0.0)
    fe_global = None if glob["fe_same_mode_J"] is None else glob["fe_same_mode_J"] - (glob["fe_below_operating_point_J"] if below else 0.0)
    return rel_ratio(loc[key], sim_global), rel_ratio(loc["fe_same_mode_J"], fe_global)


def headline(records: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The like-for-like ratios (simulated quasi-static and FE), their definition and the report's opening lines."""
    out: dict[str, Any] = {"energy_ratio_definition": RATIO_DEFINITION, "accounting_rules": RULE_DEFINITIONS}
    lines = []
    for suffix, local, below in (("", "local", False), ("_force_control", "local_force_control", False),
                                 ("_from_B1", "local", True)):
        sim, fe = _ratio(records, local, "quasi_static_limit_J", below)
        name = f"energy_ratio_local_to_global{suffix}"
        out[name], out[f"fe_{name}"], out[f"{name}_rel_err_vs_fe"] = sim, fe, rel_err(sim, fe)
        lines.append(f"{name} = {_fmt(sim)} (FE {_fmt(fe)}, {_pct(rel_err(sim, fe))} from FE)")
    for key, rec in records.items():
        lines.append(f"{key} gait ({rec['control']} control): {_fmt(rec['quasi_static_limit_J'])} J per cycle "
                     f"({HEADLINE_RULE}, quasi-static; FE {_fmt(rec['fe_same_mode_J'])} J, "
                     f"{_pct(rec['energy_rel_err_vs_fe'])}), stride {_fmt(rec['quasi_static_stride_mm'])} mm (FE "
                     f"{_fmt(rec['fe_stride_mm'])} mm, {_pct(rec['stride_rel_err_vs_fe'])}); at the default rate "
                     f"{_fmt(rec['energy_per_cycle_J'][HEADLINE_RULE])} J, dynamic excess "
                     f"{_fmt(rec['dynamic_excess_J'][HEADLINE_RULE])} J")
    out["headline"] = [*lines, RATIO_DEFINITION]
    out["both_gaits_switch_and_advance"] = all(r["switches_ok"] and r["stride_mm"] > 0 for r in records.values())
    return out


def _fmt(value: Any) -> str:
    return "n/a" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.4g}"


def _pct(value: Any) -> str:
    return "n/a" if value is None else f"{100 * value:+.2f} %"


def _crawl_section(results: Mapping[str, GaitResult], out: Path, options: ReportOptions, law: Any,
                   gaits: Mapping[str, tuple[Gait, Any]]) -> Section:
    sec = Section("sim_crawl", "Simulated crawl: fixture positions over several cycles")
    for key, (gait, gait_law) in gaits.items():
        sec.sources.append(f"this run: crawler.gaits.run.run_gait, {options.n_cycles} measured cycles after 1 warm-up, "
                           f"{key}: {type(gait).__name__}({', '.join(f'{k}={v!r}' for k, v in gait.to_dict()['params'].items())}), "
                           f"force law {law_label(gait_law)}")
    traces = {key: {k: r.series[k] for k in ("t", "x_top", "x_bottom")} for key, r in results.items()}
    sec.figures.append(figs.fixture_traces(out / "sim_crawl.png", traces, "fixture x against time (warm-up cycle "
                                           "included)").name)
    sec.data["series"] = {key: {k: np.round(v, 9).tolist() for k, v in t.items()} for key, t in traces.items()}
    for key, result in results.items():
        summary = result.summary()
        sec.put(f"{key}_stride", 1e3 * summary["stride_m"], "mm")
        sec.put(f"{key}_period", summary["period_s"], "s")
        sec.put(f"{key}_switches_ok", summary["switches_ok"])
        sec.put(f"{key}_steps_outside_domain", summary["steps_outside_domain"])
        if summary["failure_reason"]:
            sec.notes.append(f"{key} gait failed: {summary['failure_reason']}")
    if not isinstance(law, str | Path):
        sec.notes.append("the simulated law is a TEST fixture, not fitted to FE: its errors against FE say nothing "
                         "about the robot")
    return sec


def _energy_section(records: Mapping[str, Mapping[str, Any]], out: Path) -> Section:
    sec = Section("sim_energy", "Drive energy per cycle by accounting rule, and cost of transport")
    sec.sources.append("this run: the drive's work per physics step from the in-step energy ledger "
                       "(crawler.robot.ledger), accounted per cycle by crawler.gaits.accounting")
    sec.notes += [f"{rule}: {text}" for rule, text in RULE_DEFINITIONS.items()]
    sec.notes.append("always net <= per_phase <= positive_per_step (checked for every cycle); pads' work is "
                     "reported per actuator (energy_per_cycle_J_by_actuator), not in the drive's rules")
    for key, rec in records.items():
        for rule in RULES:
            sec.put(f"{key}_{rule}", rec["energy_per_cycle_J"][rule], "J")
        sec.put(f"{key}_cost_of_transport", rec["cost_of_transport"])
    sec.figures.append(figs.grouped_bars(
        out / "sim_energy.png",
        [("drive energy per cycle at the default rate (J)", {rule: {k: r["energy_per_cycle_J"][rule] for k, r in records.items()}
                                                             for rule in RULES}),
         ("quasi-static limit (J)", {rule: {k: r["quasi_static_limit_J_by_rule"][rule] for k, r in records.items()}
                                     for rule in RULES})],
        "drive energy per cycle by accounting rule").name)
    return sec


def _compare_section(records: Mapping[str, Mapping[str, Any]], out: Path, notes: list[str]) -> Section:
    sec = Section("sim_vs_fe", "Simulated against FE in the same control mode: stride and drive energy")
    sec.notes += notes
    sec.notes.append("FE in the same mode (crawler.report.fe_modes): local displacement control along the FE "
                     "delta-controlled path (nothing snaps, the path is retraced); local force control pushed and "
                     "pulled to the gait's bellow forces (snaps at constant force); global with the compression "
                     "prescribed (a reversible path), from compression_low, the loading up to B1 "
                     "(below_operating_point_J) included in the cycle and reported apart; global in force control "
                     "with the FE's own loads at the gait's compressions ramped along the FE load-compression path "
                     "(fe_modes.global_force_rules: it snaps wherever the FE load falls; the FE and the law are "
                     "compared at equal compressions, not equal loads: on the plateau a load error of 1e-4 of the "
                     "load moves the compression by ~1e-3)")
    for key, rec in records.items():
        for name in ("quasi_static_limit_J", "fe_same_mode_J", "energy_rel_err_vs_fe", "quasi_static_stride_mm",
                     "fe_stride_mm", "stride_rel_err_vs_fe", "energy_law_qs_per_cycle_J", "energy_rel_err_vs_law"):
            sec.put(f"{key}_{name}", rec[name], "J" if name.endswith("_J") else "mm" if name.endswith("_mm") else "")
    sec.figures.append(figs.grouped_bars(
        out / "sim_vs_fe.png",
        [("stride per cycle (mm)", {k: {"simulated, slowest": r["quasi_static_stride_mm"],
                                        "FE": _or_nan(r["fe_stride_mm"])}
                                    for k, r in records.items()}),
         (f"drive energy per cycle, {HEADLINE_RULE} (J)", {k: {"simulated, default rate": r["energy_per_cycle_J"][HEADLINE_RULE],
                                                             "simulated, quasi-static": r["quasi_static_limit_J"],
                                                             "law alone, quasi-static": _or_nan(r["energy_law_qs_per_cycle_J"]),
                                                             "FE": _or_nan(r["fe_same_mode_J"])}
                                                         for k, r in records.items()})],
        "simulated against FE in the same control mode (missing bars: no value, see notes)").name)
    return sec


def _or_nan(value: Any) -> float:
    return math.nan if value is None else value


def _study_section(records: Mapping[str, Mapping[str, Any]], out: Path) -> Section:
    sec = Section("sim_quasi_static", "Quasi-static convergence: drive energy and stride against the ramp time")
    sec.sources.append("this run: crawler.gaits.quasi_static.convergence_study, one cycle per ramp time, holds and "
                       "pad times unchanged; the limit is Aitken's extrapolation of the three slowest ramps (geometric) "
                       "or the slowest ramp's value")
    rows, panels = [], []
    for key, rec in records.items():
        study = rec["quasi_static_study"]
        for k, ramp in enumerate(study["ramps_s"]):
            rows.append([key, ramp, *(study["energy_J"][r][k] for r in RULES), study["stride_mm"][k],
                         study["below_operating_point_J"][k], study["switches_ok"][k], study["wall_s"][k]])
        sec.put(f"{key}_quasi_static_limit", rec["quasi_static_limit_J"], "J")
        sec.put(f"{key}_extrapolated", rec["quasi_static_extrapolated"])
        sec.put(f"{key}_dynamic_excess_{HEADLINE_RULE}", rec["dynamic_excess_J"][HEADLINE_RULE], "J")
        sec.put(f"{key}_study_wall_time", study["wall_total_s"], "s")
        ramps = study["ramps_s"]
        panels.append((f"{key} ({rec['control']} control): drive energy", "drive energy per cycle (J)",
                       {rule: (ramps, study["energy_J"][rule]) for rule in RULES},
                       {f"FE {rule}": (rec["fe_same_mode_J_by_rule"] or {}).get(rule) for rule in RULES}))
        panels.append((f"{key}: stride", "stride (mm)", {"simulated": (ramps, study["stride_mm"])},
                       {"FE": rec["fe_stride_mm"]}))
    sec.data["tables"] = [{"columns": ["gait", "ramp (s)", *(f"{r} (J)" for r in RULES), "stride (mm)",
                                       "below operating point (J)", "switches ok", "wall (s)"], "rows": rows}]
    sec.notes.append("dynamic excess: the energy at the gait's default ramp minus the quasi-static limit: ringing "
                     "after snaps, late snaps near a fold, accelerating pads and carriages. Under force control the "
                     "snaps' dissipation stays in the limit (the work is F x stroke at constant force); under "
                     "displacement control the limit is the area under the equilibrium force-stroke path")
    sec.notes.append("positive_per_step under force control does not fall to the FE's as the ramps slow: after each "
                     "snap the hole rings at constant bellow force, and every opening swing counts as spent whatever "
                     "the rate; per_phase nets the swings within the phase. Under force control the late snap at "
                     "the fold (the lattice passes the switching force before it leaves) decays only like "
                     "T^(-2/3), so the slowest ramp stays a few per cent above the extrapolated limit")
    sec.figures.append(figs.convergence_panels(out / "sim_quasi_static.png", panels, "ramp time (s)",
                                               "drive energy and stride against the drive ramp time").name)
    return sec
