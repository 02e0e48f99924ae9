"""The report's section on the lattice's reduced dynamics: masses, damping and vibration modes.

Numbers from the shipped FE modal study (assets/fe/modes/modes.json, `python -m fe_surrogate
modes`) and from the MuJoCo robot linearized at the same stance states this run
(crawler.experiments.modes). report.json gets, under `dynamics`:

* `modes`: rows {design, state, mode, fe_hz, sim_hz, rel_err, damping_ratio_model,
  damping_ratio_sim, ...} for the lowest shear and hole-opening modes of every stance of both
  designs, with `within_tolerance` (frequency within 5 % of FE, damping ratio within 10 % of the
  loss model's);
* `masses`: per design and stance the reduced consistent mass M_r on (u_a, u_s, delta) (kg, cross
  terms kept) and the lattice-mass fractions the robot uses, with their provenance;
* `damping`: the loss model (loss factor, its source and band), the Rayleigh pairs fitted per
  stance, the robot's lattice dampings (N s/m) and their provenance.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from crawler.experiments.modes import DAMPING_TOLERANCE, FREQUENCY_TOLERANCE, load_fe_modes, mode_table, within_tolerance
from crawler.report.fe import Provenance
from crawler.report.section import Section, plain
from crawler.robot.params import MODES_ASSET

KEY, TITLE = "lattice_dynamics", "Reduced dynamics from FE: masses, damping, vibration modes"
MODES_FILE = "fe/modes/modes.json"  # relative to the assets folder, as Provenance reads it
FIGURE = "modes.png"
COLUMNS = ("design", "state", "mode", "fe_hz", "sim_hz", "rel_err", "damping_ratio_model", "damping_ratio_sim",
           "within_tolerance")


def _masses(fe: dict, source: str) -> dict:
    out = {}
    for design, rec in fe["designs"].items():
        out[design] = {"source": source, "mass_fractions": rec["sim_parameters"]["mass_fractions"],
                       "stances": {s["state"]["name"]: {"M_r_kg": s["reduced"]["M"], "coordinates": s["reduced"]["coordinates"],
                                                        **s["masses"]} for s in rec["states"]}}
    return out


def _damping(fe: dict, source: str, rows: list[dict]) -> dict:
    out = {"loss_model": fe["elastomer"], "source": source,
           "robot": "hysteretic loss on each lattice coordinate, c_i = loss_factor sqrt(|k_ii(r)| m_i) "
                    "(crawler.robot.coupling; LatticeParams dampings left at None)", "designs": {}}
    for design, rec in fe["designs"].items():
        out["designs"][design] = {
            "robot_at_stances_N_s_per_m": {f"{r['state']}: {r['mode']}": r["sim_damping_N_s_per_m"]
                                           for r in rows if r["design"] == design},
            "fe_rayleigh": {s["state"]["name"]: s["rayleigh"] for s in rec["states"]},
            "fe_C_r_N_s_per_m": {s["state"]["name"]: s["reduced"]["C"] for s in rec["states"]}}
    return out


def section(out: Path, prov: Provenance) -> Section:
    """The section (module docstring); its data["dynamics"] is report.json's `dynamics`."""
    fe = prov.json(MODES_FILE)
    source = f"assets/{MODES_FILE}: {prov.command(MODES_FILE)}"
    rows = [{**r, "within_tolerance": within_tolerance(r)} for r in mode_table(fe)]
    sec = Section(KEY, TITLE)
    sec.sources.append(source)
    figure = prov.path(MODES_FILE).parent / FIGURE
    if figure.exists():
        shutil.copyfile(figure, out / FIGURE)
        sec.figures.append(FIGURE)
    else:
        sec.missing.append(f"missing figure assets/fe/modes/{FIGURE}: {prov.command(MODES_FILE)}")
    sec.put("rows_within_tolerance", sum(r["within_tolerance"] for r in rows))
    sec.put("rows", len(rows))
    sec.put("worst_frequency_rel_err", max(abs(r["rel_err"]) for r in rows))
    sec.put("worst_damping_rel_err", max(abs(r["damping_rel_err"]) for r in rows))
    sec.put("loss_factor", fe["elastomer"]["loss_factor"])
    sec.put("density", fe["elastomer"]["density_kg_m3"], "kg/m^3")
    for design, rec in fe["designs"].items():
        for s in rec["states"]:
            sec.put(f"{design} {s['state']['name']}: K_r vs law Hessian", s["reduced"]["K_vs_law_rel_diff"])
    sec.data["tables"] = [{"columns": list(COLUMNS), "rows": [[r[c] for c in COLUMNS] for r in rows]}]
    sec.notes.append(f"Tolerances: frequency {FREQUENCY_TOLERANCE:.0%} of FE, damping ratio {DAMPING_TOLERANCE:.0%} of the "
                     "loss model's (zeta = tan delta_m / 2; the glides' hardware damping excluded, "
                     "damping_ratio_sim_with_glide in report.json includes it).")
    sec.notes.append(f"Elastomer: {fe['elastomer']['density_source']}; {fe['elastomer']['loss_source']}.")
    sec.data["dynamics"] = plain({"modes": rows, "masses": _masses(fe, source), "damping": _damping(fe, source, rows),
                                  "asset": str(MODES_ASSET.name)})
    return sec
