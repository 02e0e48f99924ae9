"""The energy comparison report: `python -m crawler report --out DIR`.

Writes `DIR/index.html` (figures as PNG files in DIR, tables, the numbers and
the command that made each input) and `DIR/report.json` with every number the
figures show. It opens with the headline: the like-for-like local/global energy
ratios (equal stride, drive work only, quasi-static, one accounting rule; with a
displacement- and a force-controlled bellow, and the global gait counted from B1),
their definition and how far each is from FE. Sections:

1. FE, from shipped assets (`crawler.report.fe`; read with json/numpy, the FE
   code is never imported): the baseline bifurcation landscape, passive nudging (B1 locus,
   cusp, the robot design and its switching forces), active nudging paths, the
   FE energy of local against global switching, and the baseline lattice's
   global switching (bonded).
2. Simulated, in this run (MuJoCo, the fitted force law; `crawler.report.gaits`): the local gait with a
   displacement- and with a force-controlled bellow and the equal-stride global gait, each at its default
   rate (crawl traces, energy per cycle by accounting rule) and slowed to its quasi-static limit
   (crawler.gaits.quasi_static), against the FE in the same control mode (crawler.report.fe_modes);
   then (`crawler.report.runs`) a picture of the scene, a small sweep over compression and bellow force
   (multiples of the law's switching forces), and run time against error.

Every FE number carries the command that built its asset, read from
`assets/fe/MANIFEST.json` ("source: <path>" when the manifest does not list
it). A missing asset gives a section saying so and how to build it; the
report still completes.

Units: SI in the robot layer; FE assets are per unit depth (N/m, J/m) at scale
1 and are scaled to the robot by the exact hyperelastic similarity of the lattice
(forces per depth x s, energies per depth x s^2, times the depth).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from crawler.report import dynamics as lattice_dynamics
from crawler.report.fe import ASSETS, Provenance, fe_costs, fe_in_the_loop, fe_reference, fe_sections
from crawler.report.gaits import gait_sections
from crawler.report.laws import LAW_ASSETS, law_label, law_object
from crawler.report.options import ReportOptions
from crawler.report.runs import accuracy_section, scene_section, sweep_section
from crawler.report.section import Log, Section, energy_headline, missing_section, plain, write_html
from crawler.robot.params import LatticeParams
from envs.laws import resolve_law
from fe_surrogate.numerics.paths import OutputLockedError, exclusive_lock

__all__ = ["FAILED", "REPORT_COMMAND", "ReportOptions", "build_report"]

REPORT_COMMAND = "python -m crawler report --out {out}"
LOCK_NAME = ".report.lock"  # in the report folder while a report writes it (report_lock)
FAILED = "failed:"  # how a section whose computation raised says so (report.json "failed_sections")


def _guarded(key: str, title: str, make: Callable[[], Any], log: Log) -> Any:
    """make(), or a section saying how it failed (the rest of the report still runs)."""
    try:
        return make()
    except Exception as error:  # noqa: BLE001 - a failed simulation is reported, not fatal
        log(f"report: section {key} failed: {type(error).__name__}: {error}")
        return missing_section(key, title, f"{FAILED} {type(error).__name__}: {error}")


def _headline_section(top: dict) -> Section:
    sec = Section("headline", "Headline: local against global energy per cycle, like for like")
    sec.notes += top.get("headline", ["the simulated gaits failed: no like-for-like ratio (see below)"])
    for key in ("", "_force_control", "_from_B1"):
        name = f"energy_ratio_local_to_global{key}"
        sec.put(name, top.get(name))
        sec.put(f"fe_{name}", top.get(f"fe_{name}"))
    return sec


def build_report(out: str | Path, *, law: Any = "robot", assets: str | Path = ASSETS,
                 options: ReportOptions = ReportOptions(), log: Log = print) -> dict:
    """Write DIR/index.html, DIR/report.json and the figures; returns the report.json record.

    law: the force law the simulated sections run: "robot" (default) or "baseline" (shipped),
        a force-law JSON path, "test" or any object with `lattice_law()` such as
        `crawler.robot.testing.AnalyticTestLaw()` (a TEST fixture, not fitted to FE).
    assets: the folder of shipped assets (FE data, design record, manifest).
    A missing input gives a section naming the command that builds it; a failing simulated
    section gives a section with the error. The sweep table DIR/sweep.csv is rewritten.
    One report at a time writes a folder: it holds DIR/.report.lock (`report_lock`) while it runs.

    Raises:
        OutputLockedError (a ValueError): another running report writes this folder (by its
            real path, so also through a symlink); the message names its pid.
    """
    out = Path(os.path.realpath(out))
    out.mkdir(parents=True, exist_ok=True)
    with report_lock(out):
        return _build(out, law, Path(assets), options, log)


def report_lock(out: Path):
    """Context manager: the exclusive lock of report folder `out` (a real path), DIR/.report.lock holding
    this pid (fe_surrogate.numerics.paths.exclusive_lock: removed afterwards; a killed report's lock,
    whose pid is dead, is taken over)."""
    lock = out / LOCK_NAME

    def busy(pid: int | None) -> OutputLockedError:
        holder = f" (pid {pid})" if pid else ""
        return OutputLockedError(f"another report{holder} is writing {out} (it holds {lock}); wait for it or "
                                 "choose another --out")

    return exclusive_lock(lock, busy)


def _build(out: Path, law: Any, assets: Path, options: ReportOptions, log: Log) -> dict:
    """build_report's work, in the locked real folder `out`."""
    started = time.perf_counter()
    prov, lattice = Provenance(assets), LatticeParams()
    sections = fe_sections(prov, out, lattice)
    by_key = {sec.key: sec for sec in sections}
    fe = fe_reference(by_key, lattice)
    sim_law, top = law_object(law), {"gaits": {}, "energy_ratio_local_to_global": None}
    try:
        resolve_law(sim_law)  # a missing law file: one section saying so instead of every simulated one failing
    except FileNotFoundError as error:
        sections.append(missing_section("sim", "Simulated gaits", f"missing asset: {error}"))
    else:
        if isinstance(law, str) and law in LAW_ASSETS:
            fe["sources"].append(f"force law assets/{LAW_ASSETS[law]}: {prov.command(LAW_ASSETS[law])}")
        made = _guarded("sim_gaits", "Simulated gaits", lambda: gait_sections(sim_law, out, options, prov), log)
        if isinstance(made, Section):
            sections.append(made)
        else:
            sections += made[0]
            top.update(made[1])
        if options.render:
            sections.append(_guarded("sim_scene", "The scene", lambda: scene_section(sim_law, out), log))
        sections.append(_guarded("sim_sweep", "Sweep maps", lambda: sweep_section(sim_law, out, options, log), log))
        sections.append(_guarded("sim_accuracy", "Run time against error",
                                 lambda: accuracy_section(sim_law, out, options, fe, fe_costs(by_key),
                                                          fe_in_the_loop(prov)), log))
    sections.append(dyn := _guarded(lattice_dynamics.KEY, lattice_dynamics.TITLE, lambda: lattice_dynamics.section(out, prov), log))
    sections.insert(0, _headline_section(top))
    fe_energy = by_key["fe_energy"]
    command = REPORT_COMMAND.format(out=out) + ("" if law == "robot" else f" --law {law}" if isinstance(law, str | Path)
                                                 else " (law object)")
    report = {"format": "crawler-report", "version": 2, "command": command, "law": law_label(law),
              "options": asdict(options), **top, "dynamics": dyn.data.get("dynamics"),
              "fe_energy_ratio_local_to_global_forward": fe_energy.numbers.get("ratio_forward", (None,))[0],
              "fe_energy_ratio_local_to_global_round_trip": fe_energy.numbers.get("ratio_round_trip", (None,))[0],
              "manifest_found": prov.manifest_found,
              "missing": [m for sec in sections for m in sec.missing],
              "failed_sections": [sec.key for sec in sections if any(m.startswith(FAILED) for m in sec.missing)],
              "sections": {sec.key: sec.as_dict() for sec in sections}}
    report["wall_time_s"] = time.perf_counter() - started
    report = plain(report)
    (out / "report.json").write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    write_html(out / "index.html", report, sections, headline=energy_headline(report))
    log(f"report: {out / 'index.html'} ({report['wall_time_s']:.1f} s)")
    return report
