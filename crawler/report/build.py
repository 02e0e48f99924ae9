"""The energy comparison report: `python -m crawler report --out DIR`.

Writes `DIR/index.html` (figures as PNG files in DIR, tables, the numbers and
the command that made each input) and `DIR/report.json` with every number the
figures show. Sections:

1. FE, from shipped assets (`crawler.report.fe`; read with json/numpy, the FE
   code is never imported): the baseline bifurcation landscape, passive nudging (B1 locus,
   cusp, the robot design and its switching forces), active nudging paths, the
   FE energy of local against global switching, and the baseline lattice's
   global switching at the global gait's compressions (bonded).
2. Simulated, in this run (MuJoCo, the fitted force law): both gaits over
   several cycles (fixture positions, a picture of the scene, energy per cycle
   and cost of transport), simulated against FE stride and switch energy (and
   against the law's own quasi-static stride), a small sweep over compression
   and bellow force (multiples of the law's switching forces), and run time
   against error (FE reference cost against the force law at several time steps), and the
   dynamics: each gait's drive work and stride against its drive ramp time, against the law's
   own quasi-static cycle (crawler.robot.states).
   The local gait's bellow forces follow the law (crawler.gaits.run.local_gait_for:
   margins over a fitted law's switching forces; the fixed defaults for a TEST law).

Every FE number carries the command that built its asset, read from
`assets/fe/MANIFEST.json` ("source: <path>" when the manifest does not list
it). A missing asset gives a section saying so and how to build it; the
report still completes.

Units: SI in the robot layer; FE assets are per unit depth (N/m, J/m) at scale
1 and are scaled to the robot by the exact hyperelastic similarity
(docs/physics.md; forces per depth x s, energies per depth x s^2, times the depth).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crawler.report import figures as figs
from crawler.robot.params import LatticeParams
from crawler.report.fe import (ASSETS, GLOBAL_COMPRESSION_HIGH, GLOBAL_COMPRESSION_LOW, Provenance, fe_costs,
                               fe_reference, fe_sections)
from crawler.report.section import Log, Section, energy_headline, missing_section, plain, rel_err, rel_ratio, write_html


REPORT_COMMAND = "python -m crawler report --out {out}"


@dataclass(frozen=True)
class ReportOptions:
    """What the simulated sections run (defaults keep the whole report to a few minutes on 2 cores).

    Attributes:
        n_cycles: gait cycles per simulated run (the first is reported apart from the steady ones).
        sweep_compressions: compressions eps of the sweep grid.
        sweep_force_factors: bellow force factors k of the sweep grid (1): push k F_fwd and pull
            k |F_ret|, F_fwd > 0 and F_ret < 0 the law's forward and return switching forces (N) at
            the robot's compression (LatticeParams().compression), so k < 1 does not switch there.
        sweep_cycles: measured cycles per sweep point (after 1 warm-up).
        timesteps: physics time steps (s) of the run-time-against-error study; each divides 4 ms.
        reference_timestep: its small-step Euler reference (s).
        accuracy_hold, accuracy_ramp: bellow hold and ramp times of its switch cycle (s);
            None: crawler.experiments.accuracy.AccuracyOptions' defaults.
        dynamics_ramps: drive ramp times (s) of the dynamics study: each gait rerun with its bellow
            force ramps (local) or compression ramps (global) this long, its holds unchanged.
        dynamics_cycles: measured cycles per dynamics point (after 1 warm-up).
        render: draw the scene (EGL offscreen); False skips the picture.
        workers: sweep worker processes (None: the sweep engine's default).
    """

    n_cycles: int = 3
    sweep_compressions: tuple[float, ...] = (0.05, 0.06, 0.07)
    sweep_force_factors: tuple[float, ...] = (0.75, 1.25, 1.75)
    sweep_cycles: int = 2
    timesteps: tuple[float, ...] = (2.5e-4, 5e-4, 1e-3, 2e-3)
    reference_timestep: float = 6.25e-5
    accuracy_hold: float | None = None
    accuracy_ramp: float | None = None
    dynamics_ramps: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
    dynamics_cycles: int = 1
    render: bool = True
    workers: int | None = None

    def __post_init__(self) -> None:
        for name in ("n_cycles", "sweep_cycles", "dynamics_cycles"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"ReportOptions.{name} must be an integer >= 1, got {value!r}")
        for name in ("sweep_compressions", "sweep_force_factors", "timesteps", "dynamics_ramps"):
            values = getattr(self, name)
            if not values or not all(isinstance(v, int | float) and math.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"ReportOptions.{name} must be a non-empty tuple of positive numbers, got {values!r}")
        if len(self.timesteps) < 2:
            raise ValueError("ReportOptions.timesteps needs at least two time steps")


# ----------------------------------------------------------------------------------------
# Simulated sections (MuJoCo, this run)
# ----------------------------------------------------------------------------------------
TEST_LAW_NAME = "test"
LAW_ASSETS = {"robot": "force_law_robot.json", "baseline": "force_law_baseline.json"}


def _law_object(law: Any) -> Any:
    """What the env, the sweep workers and the accuracy study take: "test" is the analytic TEST law."""
    from crawler.robot.testing import AnalyticTestLaw

    return AnalyticTestLaw() if law == TEST_LAW_NAME else law


def _law_label(law: Any) -> str:
    return "analytic TEST law (not fitted to FE)" if not isinstance(law, str | Path) else str(law)


def sweep_point(point: dict, law: Any, cycle: Mapping[str, float]) -> dict:
    """Sweep evaluator of the report: the local gait at one (compression, bellow force factor k).

    cycle: the law's `law_cycle` at the robot's compression; the gait pushes k forward_N and pulls
    k |return_N| (N) with its shear_sign. Module level so that sweep workers can unpickle it (with
    `functools.partial` binding the law and its cycle).
    """
    from crawler.gaits.run import evaluate_point

    k = point["bellow_force_factor"]
    # "cycles", not evaluate_point's "n_cycles": its summary has an n_cycles metric, which the sweep
    # table refuses beside a parameter of the same name.
    return evaluate_point({"gait": "local", "compression": point["compression"], "bellow_push_N": k * cycle["forward_N"],
                           "bellow_pull_N": k * abs(cycle["return_N"]), "shear_sign": cycle["shear_sign"],
                           "n_cycles": point["cycles"], "law": law})


def law_cycle(law: Any, lattice: LatticeParams) -> dict[str, float]:
    """The law's own local switching cycle at lattice.compression, at robot scale
    (crawler.robot.states.local_switching via the cached envs.options.law_switching).

    Keys: forward_N (> 0) and return_N (< 0), the bellow forces at which it switches (N, + opens
    the hole); shear_sign, the sign of gamma in its sheared rest state; stride_mm, its
    quasi-static stride (`LocalSwitching.stride_gamma` times H, mm).

    Raises:
        ValueError: the law has no local switching cycle at that compression.
    """
    from envs.laws import resolve_law
    from envs.options import law_switching

    switching = law_switching(resolve_law(law), lattice.compression)
    newtons = lattice.hole_force_scale
    return {"forward_N": switching.forward.force * newtons, "return_N": switching.back.force * newtons,
            "shear_sign": switching.shear_sign, "stride_mm": 1e3 * switching.stride_gamma * lattice.length}


def law_global_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, float] | None, str]:
    """The law's own quasi-static global switch between the global gait's compressions, at robot scale
    (crawler.robot.states.global_switching with gait.compression_low, compression_high, shear_sign), and a
    note saying what it is.

    Returns ({"stride_mm": |gamma_high - gamma_low| H (mm), "work_J": (w_high - w_low) x
    LatticeParams.energy_scale (J), "eps_critical": the law's B1 or None}, note), or (None, note
    saying why) when the law has no such switch (ValueError of global_switching).
    """
    from crawler.robot.states import global_switching
    from envs.laws import resolve_law

    try:
        switch = global_switching(resolve_law(law), gait.compression_low, gait.compression_high, gait.shear_sign)
    except ValueError as error:
        return None, f"global gait: the law has no quasi-static global switch ({error}): its stride_law_mm is n/a"
    record = {"stride_mm": 1e3 * switch.stride_gamma * lattice.length, "work_J": switch.work * lattice.energy_scale,
              "eps_critical": switch.eps_critical}
    critical = "stays stable" if switch.eps_critical is None else f"loses stability at eps = {switch.eps_critical:.5g}"
    return record, (f"global gait, the law's own quasi-static switch (crawler.robot.states.global_switching): natural "
                    f"path {critical}, stride {record['stride_mm']:.4g} mm, work w_high - w_low = "
                    f"{record['work_J']:.4g} J (the loading work where the path is reversible)")


def law_local_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, Any] | None, str]:
    """The law's own quasi-static local cycle at the local gait's bellow forces, at robot scale
    (crawler.robot.states.force_controlled_cycle at lattice.compression with the hole forces
    f = gait.push_force / hole_force_scale and -gait.pull_force / hole_force_scale, gait.shear_sign),
    and a note saying what it is.

    Returns ({"work_J": its positive bellow work (J), "work_net_J": its net bellow work (J; the energy
    its snaps dissipate), "legs": {leg: {"positive_J", "net_J", "snap_forces_N"}}}, note), or (None,
    note saying why) when the law has no such cycle at these forces (a ValueError of
    force_controlled_cycle, e.g. a force that does not switch).
    """
    from crawler.robot.states import force_controlled_cycle
    from envs.laws import resolve_law

    newtons, joules = lattice.hole_force_scale, lattice.energy_scale
    try:
        cycle = force_controlled_cycle(resolve_law(law), lattice.compression, gait.push_force / newtons,
                                       -gait.pull_force / newtons, shear_sign=gait.shear_sign)
    except ValueError as error:
        return None, (f"local gait: the law has no quasi-static force-controlled cycle at the gait's forces ({error}): "
                      "its energy_law_qs_per_cycle_J is n/a")
    legs = {leg.name: {"positive_J": leg.work_positive * joules, "net_J": leg.work_net * joules,
                       "snap_forces_N": [snap.force * newtons for snap in leg.snaps]} for leg in cycle.legs}
    record = {"work_J": cycle.work_positive * joules, "work_net_J": cycle.work_net * joules, "legs": legs}
    parts = ", ".join(f"{name} {leg['positive_J']:.4g} / {leg['net_J']:.4g} J" for name, leg in legs.items())
    snaps = ", ".join(f"{f:.4g} N" for leg in legs.values() for f in leg["snap_forces_N"])
    return record, (f"local gait, energy_law_qs_per_cycle_J: the law's own quasi-static cycle at the gait's bellow forces "
                    f"(push {gait.push_force:.4g} N, pull {gait.pull_force:.4g} N; crawler.robot.states."
                    "force_controlled_cycle): the force moved infinitely slowly between 0 and them, the lattice following "
                    f"its stable equilibrium and snapping at constant force where that is lost (at {snaps}); positive / "
                    f"net bellow work per leg: {parts}; positive work {record['work_J']:.4g} J (what a pump that "
                    f"recovers nothing supplies), net {record['work_net_J']:.4g} J (energy_net_law_qs_per_cycle_J: what "
                    "the snaps dissipate)")


def _gait_record(result, fe: Mapping[str, float | None], law_qs: Mapping[str, float | None]) -> dict:
    """The per-gait numbers of report.json (SI, stride in mm) from a GaitResult.

    fe: the FE references "stride_mm", "energy_J" and "energy_force_control_J" (None: not available);
    law_qs: the law's own quasi-static "stride_mm", "energy_J" (positive drive work per cycle) and
    "energy_net_J" (net drive work per cycle; None: not known).

    Strides: simulated (`stride_mm`), FE (`fe_stride_mm`, from the shipped FE assets: the same
    for every law) and the law's own quasi-static prediction (`stride_law_mm`); the errors
    simulated vs FE, simulated vs law (the dynamics) and law vs FE (the fit) are relative to the
    second one named. Energy: `energy_per_cycle_J` is the total positive work per cycle (J, drive +
    pads); the energy errors compare only the drive's positive work per cycle (J):
    `energy_rel_err_vs_fe` with `fe_energy_per_cycle_J`, for the local gait the FE quasi-static
    bellow work of one switch cycle (J, displacement control: docs/physics.md), for the global gait the FE
    quasi-static loading work of the compression from compression_low to compression_high (J);
    `energy_rel_err_vs_fe_force_control` with `fe_energy_force_control_per_cycle_J`, the local cycle
    under force control at the switching forces (J; `force_controlled_work_bar`);
    `energy_rel_err_vs_law` with `energy_law_qs_per_cycle_J`, the law's own quasi-static positive
    drive work of the gait's cycle (J; `law_local_cycle`, `law_global_cycle`), so that the error of
    the dynamics shows apart from that of the fit. `energy_net_law_qs_per_cycle_J` is the law's
    quasi-static net drive work per cycle (J), beside the simulated `energy_net_per_cycle_J_by_actuator`.
    """
    from crawler.gaits.definitions import ACTION_NAMES

    summary = result.summary()
    stride_mm = 1e3 * summary["stride_m"]
    energy, drive = summary["energy_positive_J"], summary["energy_positive_J_drive"]
    law_stride_mm, fe_stride_mm = law_qs["stride_mm"], fe["stride_mm"]
    k = result.warmup_cycles
    return {
        "gait": result.gait.to_dict(),
        "stride_mm": stride_mm,
        "speed_mm_s": 1e3 * summary["speed_m_s"],
        "period_s": summary["period_s"],
        "energy_per_cycle_J": energy,
        "energy_per_cycle_J_by_actuator": {a: summary[f"energy_positive_J_{a}"] for a in ACTION_NAMES},
        "energy_net_per_cycle_J_by_actuator": {a: summary[f"energy_net_J_{a}"] for a in ACTION_NAMES},
        "cost_of_transport": summary["cost_of_transport"],
        "switches_ok": summary["switches_ok"],
        "slip_max_mm": 1e3 * summary["slip_max_m"],
        "law_outside_domain": summary["law_outside_domain"],
        "instability": result.instability,
        "wall_ms_per_cycle": summary["wall_ms_per_cycle"],
        "fe_stride_mm": fe_stride_mm,
        "stride_rel_err_vs_fe": rel_err(stride_mm, fe_stride_mm),
        "stride_law_mm": law_stride_mm,
        "stride_rel_err_vs_law": rel_err(stride_mm, law_stride_mm),
        "law_stride_rel_err_vs_fe": rel_err(law_stride_mm, fe_stride_mm),
        "fe_energy_per_cycle_J": fe["energy_J"],
        "energy_rel_err_vs_fe": rel_err(drive, fe["energy_J"]),
        "fe_energy_force_control_per_cycle_J": fe["energy_force_control_J"],
        "energy_rel_err_vs_fe_force_control": rel_err(drive, fe["energy_force_control_J"]),
        "energy_law_qs_per_cycle_J": law_qs["energy_J"],
        "energy_rel_err_vs_law": rel_err(drive, law_qs["energy_J"]),
        "energy_net_law_qs_per_cycle_J": law_qs["energy_net_J"],
        "per_cycle": {"stride_mm": (1e3 * result.stride[k:]).tolist(),
                      "energy_positive_J": result.energy_positive[k:].tolist(),
                      "switched": result.switched[k:].tolist()},
    }


# Its compression ramps and holds (s), chosen from the dynamics study (dynamics_section) to make it
# as quasi-static as the local gait, whose stride no longer changes with its ramp time: with GlobalGait's
# 1 s ramp / 1 s hold the lattice still rings after buckling at the end of the hold (gamma overshoots
# 0.237 against 0.204), the stride is 4 % short of the law's and the servo's positive work 18 % above
# the quasi-static loading work; with a 4 s hold the stride is within 0.5 % of the law's for every ramp,
# and the 4 s ramp brings the positive work within ~4 % of it (baseline law: 0.114, 0.103, 0.097,
# 0.095 J for ramps 1, 2, 4, 8 s against 0.093 J) for a 16.8 s cycle.
GLOBAL_RAMP = 4.0
GLOBAL_HOLD = 4.0
# The drive ramp fields of each gait that the dynamics study varies (crawler.gaits.definitions).
RAMP_FIELDS = {"local": ("bellow_ramp",), "global": ("ramp_up", "ramp_down")}


def _global_gait_law(law: Any) -> tuple[Any, str]:
    """(the law the global gait runs, a note saying which): the shipped baseline law when present."""
    if (ASSETS / LAW_ASSETS["baseline"]).is_file():
        return "baseline", f"force law baseline (assets/{LAW_ASSETS['baseline']})"
    return law, (f"force law {_law_label(law)}: assets/{LAW_ASSETS['baseline']} is missing, so compression "
                 "may not switch this law")


def gait_sections(law: Any, out: Path, options: ReportOptions, fe: Mapping[str, Any]) -> tuple[list[Section], dict]:
    """Both gaits over several cycles: crawl traces, energy per cycle and cost of transport, simulated
    against FE; returns the sections and the per-gait records."""
    from crawler.gaits.run import local_gait_for, run_gait
    from crawler.gaits.definitions import GlobalGait

    lattice = LatticeParams()
    global_law, global_note = _global_gait_law(law)
    local = local_gait_for(law, lattice)
    gaits = {"local": local, "global": GlobalGait(compression_low=GLOBAL_COMPRESSION_LOW,
                                                  compression_high=GLOBAL_COMPRESSION_HIGH, ramp_up=GLOBAL_RAMP,
                                                  ramp_down=GLOBAL_RAMP, hold=GLOBAL_HOLD)}
    laws = {"local": law, "global": global_law}
    cycle = law_cycle(law, lattice)
    local_cycle, local_cycle_note = law_local_cycle(law, lattice, local)
    global_cycle, global_cycle_note = law_global_cycle(global_law, lattice, gaits["global"])
    law_qs = {"local": {"stride_mm": cycle["stride_mm"], "energy_J": _get(local_cycle, "work_J"),
                        "energy_net_J": _get(local_cycle, "work_net_J")},
              "global": {"stride_mm": _get(global_cycle, "stride_mm"), "energy_J": _get(global_cycle, "work_J"),
                         "energy_net_J": None}}
    results = {name: run_gait(g, n_cycles=options.n_cycles, env={"law": laws[name]}) for name, g in gaits.items()}
    records = {name: _gait_record(r, {k: fe[k].get(name) for k in ("stride_mm", "energy_J", "energy_force_control_J")},
                                  law_qs[name]) for name, r in results.items()}

    crawl = Section("sim_crawl", "Simulated crawl: fixture positions over several cycles")
    crawl.sources.append(f"this run: crawler.gaits.run.run_gait, {options.n_cycles} measured cycles after 1 warm-up, "
                         f"{_local_gait_label(law, local)}, force law {_law_label(law)}; GlobalGait(compression_low="
                         f"{GLOBAL_COMPRESSION_LOW}, compression_high={GLOBAL_COMPRESSION_HIGH}, ramp_up=ramp_down="
                         f"{GLOBAL_RAMP}, hold={GLOBAL_HOLD}), {global_note}")
    traces = {name: {k: r.series[k] for k in ("t", "x_top", "x_bottom")} for name, r in results.items()}
    crawl.figures.append(figs.fixture_traces(out / "sim_crawl.png", traces, "fixture x against time (warm-up cycle "
                                             "included)").name)
    crawl.data["series"] = {name: {k: np.round(v, 9).tolist() for k, v in t.items()} for name, t in traces.items()}
    for name, rec in records.items():
        for key, unit in (("stride", "mm"), ("speed", "mm/s"), ("period", "s"), ("slip_max", "mm")):
            crawl.put(f"{name}_{key}", rec[f"{key}_{unit.replace('/', '_')}"], unit)
        crawl.put(f"{name}_switches_ok", rec["switches_ok"])
        crawl.put(f"{name}_law_outside_domain", rec["law_outside_domain"])
        if rec["instability"]:
            crawl.notes.append(f"{name} gait stopped early: {rec['instability']}")

    energy = Section("sim_energy", "Simulated energy per cycle and cost of transport")
    energy.sources.append("this run: positive actuation work per cycle from the in-step energy ledger (crawler.robot.ledger)")
    by_actuator = {name: rec["energy_per_cycle_J_by_actuator"] for name, rec in records.items()}
    for name, rec in records.items():
        energy.put(f"{name}_energy_per_cycle", rec["energy_per_cycle_J"], "J")
        for a, v in rec["energy_per_cycle_J_by_actuator"].items():
            energy.put(f"{name}_energy_per_cycle_{a}", v, "J")
        energy.put(f"{name}_cost_of_transport", rec["cost_of_transport"])
    ratio = rel_ratio(records["local"]["energy_per_cycle_J"], records["global"]["energy_per_cycle_J"])
    ratio_drive = rel_ratio(by_actuator["local"]["drive"], by_actuator["global"]["drive"])
    energy.put("energy_ratio_local_to_global", ratio)
    energy.put("energy_ratio_local_to_global_drive_only", ratio_drive)
    energy.figures.append(figs.grouped_bars(
        out / "sim_energy.png",
        [("positive work per cycle (J)", {a: {g: by_actuator[g][a] for g in records} for a in by_actuator["local"]}),
         ("cost of transport", {g: {"simulated": records[g]["cost_of_transport"]} for g in records})],
        "energy per cycle by actuator, and cost of transport").name)

    compare = Section("sim_vs_fe", "Simulated against FE: stride and switch energy")
    compare.sources += fe["sources"]
    compare.notes += fe["notes"]
    for name, rec in records.items():
        for key in ("stride_mm", "fe_stride_mm", "stride_rel_err_vs_fe", "stride_law_mm", "stride_rel_err_vs_law",
                    "law_stride_rel_err_vs_fe", "fe_energy_per_cycle_J", "energy_rel_err_vs_fe",
                    "energy_law_qs_per_cycle_J", "energy_rel_err_vs_law"):
            compare.put(f"{name}_{key}", rec[key], "mm" if key.endswith("_mm") else "J" if key.endswith("_J") else "")
        compare.put(f"{name}_drive_energy_per_cycle", rec["energy_per_cycle_J_by_actuator"]["drive"], "J")
    compare.put("law_forward_switching_force", cycle["forward_N"], "N")
    compare.put("law_return_switching_force", cycle["return_N"], "N")
    compare.put("local_push_force", local.push_force, "N")
    compare.put("local_pull_force", local.pull_force, "N")
    compare.notes.append("stride_law_mm: the law's own quasi-static stride times H; local gait: the gamma change from "
                         f"its symmetric to its sheared rest state at eps = {lattice.compression} "
                         "(crawler.robot.states.local_switching); global gait: from its natural rest state at "
                         "compression_low to its sheared rest state at compression_high (crawler.robot.states."
                         "global_switching). law_stride_rel_err_vs_fe is the error of the fit, stride_rel_err_vs_law "
                         "that of the dynamics")
    compare.notes.append("energy_law_qs_per_cycle_J: the law's own quasi-static POSITIVE drive work of the gait's cycle "
                         "(J), against which energy_rel_err_vs_law compares the simulated drive positive work per cycle "
                         "(so that the dynamics' share of energy_rel_err_vs_fe shows apart from the fit's); local: the "
                         "bellow force-controlled at the gait's own push and pull forces, the snaps paid at the law's "
                         "switching forces; global: the law's loading work of the compression, w_high - w_low")
    compare.notes += [local_cycle_note, global_cycle_note]
    compare.figures.append(figs.grouped_bars(
        out / "sim_vs_fe.png",
        [("stride per cycle (mm)", {g: {"simulated": records[g]["stride_mm"], "law": _nan(records[g]["stride_law_mm"]),
                                        "FE": _nan(records[g]["fe_stride_mm"])} for g in records}),
         ("drive energy per cycle (J)", {g: {"simulated": records[g]["energy_per_cycle_J_by_actuator"]["drive"],
                                             "law quasi-static": _nan(records[g]["energy_law_qs_per_cycle_J"]),
                                             "FE quasi-static": _nan(records[g]["fe_energy_per_cycle_J"])}
                                         for g in records})],
        "simulated against the law's quasi-static stride and FE (missing bars: no value, see notes)").name)
    both = all(rec["switches_ok"] and rec["stride_mm"] > 0 for rec in records.values())
    energy.put("both_gaits_switch_and_advance", both)
    if not both:
        energy.notes.append("not every gait switched and advanced: the energy ratio compares a crawling gait with "
                            "one that does not crawl; compare cost of transport instead")
    if not isinstance(law, str | Path):
        compare.notes.append("the simulated law is a TEST fixture, not fitted to FE: these errors say nothing "
                             "about the FE agreement of the robot" + ("" if global_law is law else
                                                                      f" (the global gait runs the {global_note})"))
    dynamics = dynamics_section(gaits, laws, law_qs, out, options)
    return [crawl, energy, compare, dynamics], {"gaits": records, "energy_ratio_local_to_global": ratio,
                                      "energy_ratio_local_to_global_drive_only": ratio_drive,
                                      "both_gaits_switch_and_advance": both}


def _local_gait_label(law: Any, gait: Any) -> str:
    """How the local gait was chosen (crawler.gaits.run.local_gait_for) and its bellow forces."""
    from envs.options import is_fitted_law

    rule = "LocalGait.for_law" if is_fitted_law(law) else "default LocalGait (TEST law)"
    return f"{rule}: push {gait.push_force:.4g} N, pull {gait.pull_force:.4g} N"


def _nan(value: float | None) -> float:
    return math.nan if value is None else value


def _get(record: Mapping[str, Any] | None, key: str) -> Any:
    """record[key], None when there is no record."""
    return None if record is None else record[key]


def dynamics_section(gaits: Mapping[str, Any], laws: Mapping[str, Any], law_qs: Mapping[str, Mapping[str, float | None]],
                     out: Path, options: ReportOptions) -> Section:
    """Drive work per cycle and stride of each gait against its drive ramp time, against the law's quasi-static values.

    Each gait of `gaits` ("local", "global") is rerun (options.dynamics_cycles measured cycles after 1 warm-up, its
    force law from `laws`) with its drive ramps (RAMP_FIELDS) set to each of options.dynamics_ramps (s), its holds
    and pad times unchanged. law_qs[gait]: the law's quasi-static "stride_mm", "energy_J" (positive drive work per
    cycle) and "energy_net_J" (net; None when not known), as in `_gait_record`. Per point: drive positive and net
    work per cycle (J), stride (mm), their errors against the law, and the wall time per cycle (ms). Where the law's
    net work is known, the excess of the positive work over the law's splits exactly into net - law net (the
    extra energy dissipated) and (positive - net) - (law positive - law net) (the extra work the lattice pushes back
    to the drive, which positive-only accounting counts as spent).
    """
    from dataclasses import replace

    from crawler.gaits.run import run_gait

    sec = Section("sim_dynamics", "Dynamics: drive work and stride against the ramp time")
    columns = ["gait", "ramp (s)", "period (s)", "drive positive work (J)", "drive net work (J)",
               "positive err vs law", "net - law net (J)", "(positive - net) - law's (J)", "stride (mm)",
               "stride err vs law", "switches ok", "wall per cycle (ms)"]
    rows, series, panels = [], {}, []
    for name, gait in gaits.items():
        qs = law_qs[name]
        runs = [run_gait(replace(gait, **dict.fromkeys(RAMP_FIELDS[name], ramp)), n_cycles=options.dynamics_cycles,
                         env={"law": laws[name]}).summary() for ramp in options.dynamics_ramps]
        positive = [run["energy_positive_J_drive"] for run in runs]
        net = [run["energy_net_J_drive"] for run in runs]
        stride = [1e3 * run["stride_m"] for run in runs]
        known = qs["energy_J"] is not None and qs["energy_net_J"] is not None
        for ramp, run, p, n, x in zip(options.dynamics_ramps, runs, positive, net, stride, strict=True):
            rows.append([name, ramp, run["period_s"], p, n, rel_err(p, qs["energy_J"]),
                         n - qs["energy_net_J"] if known else None,
                         (p - n) - (qs["energy_J"] - qs["energy_net_J"]) if known else None, x,
                         rel_err(x, qs["stride_mm"]), run["switches_ok"], run["wall_ms_per_cycle"]])
        series[name] = {"ramp_s": list(options.dynamics_ramps), "drive_positive_J": positive, "drive_net_J": net,
                        "stride_mm": stride, "wall_ms_per_cycle": [run["wall_ms_per_cycle"] for run in runs]}
        sec.put(f"{name}_energy_law_qs_per_cycle", qs["energy_J"], "J")
        sec.put(f"{name}_energy_net_law_qs_per_cycle", qs["energy_net_J"], "J")
        sec.put(f"{name}_stride_law", qs["stride_mm"], "mm")
        sec.put(f"{name}_energy_rel_err_vs_law_at_longest_ramp", rel_err(positive[-1], qs["energy_J"]))
        ramps = np.array(options.dynamics_ramps)
        panels.append((f"{name} gait: drive work per cycle", "drive work per cycle (J)",
                       {"simulated, positive": (ramps, positive), "simulated, net": (ramps, net)},
                       {"law quasi-static, positive": qs["energy_J"], "law quasi-static, net": qs["energy_net_J"]}))
        panels.append((f"{name} gait: stride", "stride per cycle (mm)", {"simulated": (ramps, stride)},
                       {"law quasi-static": qs["stride_mm"]}))
    sec.data["tables"] = [{"columns": columns, "rows": rows}]
    sec.data["series"] = series
    sec.sources.append(f"this run: crawler.gaits.run.run_gait per ramp time, {options.dynamics_cycles} measured cycle(s) "
                       "after 1 warm-up; local: the report's local gait with bellow_ramp set, global: its global gait "
                       "with ramp_up = ramp_down set; holds and pad times as in the report's gaits")
    sec.notes += [
        "drive positive work: the sum over physics steps of the drive's work where it is > 0 (central bellow or "
        "compression servo; crawler.robot.ledger): what a pump that recovers nothing supplies. Drive net work: the signed "
        "sum (work the lattice pushes back to the drive subtracted).",
        "law quasi-static: the law's own cycle at infinitely slow driving (energy_law_qs_per_cycle_J of the gait "
        "records). Local: crawler.robot.states.force_controlled_cycle at the gait's push and pull forces; its positive "
        "work is the push and pull legs', its net work the energy its two snaps dissipate. Global: w_high - w_low "
        "(crawler.robot.states.global_switching), the loading work of the compression; its net work is not computed "
        "(0 for a reversible path).",
        "local gait: positive - law positive = (net - law net) + ((positive - net) - law's), exactly. net - law net is "
        "energy dissipated beyond the quasi-static snaps: with the shipped robot law the lattice snaps at a bellow "
        "force above the law's switching force (its shear follows the force only slowly near the fold), so the "
        "bellow pays force x jump at that higher force; longer ramps shrink it. (positive - net) - law's is work "
        "the lattice pushes back to the bellow beyond the quasi-static releases: chiefly the ringing of the hole "
        "opening after each snap (LatticeParams.delta_damping), whose every opening swing positive-only accounting "
        "counts as spent; the ramp time does not change it.",
    ]
    sec.figures.append(figs.convergence_panels(out / "sim_dynamics.png", panels, "ramp time (s)",
                                               "drive work and stride per cycle against the drive ramp time").name)
    return sec


def scene_section(law: Any, out: Path) -> Section:
    """A picture of the scene (offscreen EGL render of Crawler-v0): home, and after the first stroke."""
    from crawler.gaits.run import local_gait_for
    from envs.crawler_v0 import CrawlerEnv

    sec = Section("sim_scene", "The scene (MuJoCo offscreen render)")
    gait = local_gait_for(law)
    env = CrawlerEnv(law=law, gait="local", render_mode="rgb_array", width=480, height=360)
    try:
        env.reset(seed=0)
        frames = {"home: both pads on, lattice symmetric": env.render()}
        actions = gait.cycle_actions(env.dt)
        for action in actions[: len(actions) // 2]:
            env.step(action)
        frames["after stroke 1: lattice sheared"] = env.render()
        gamma = float(env.scene.reduced(env.data)[1])
    finally:
        env.close()
    sec.put("gamma_after_stroke_1", gamma)
    sec.sources.append(f"this run: Crawler-v0 render_mode='rgb_array' (envs.rendering, EGL), {_local_gait_label(law, gait)}")
    sec.figures.append(figs.image_panels(out / "sim_scene.png", frames).name)
    return sec


def sweep_section(law: Any, out: Path, options: ReportOptions, log: Log) -> Section:
    """Speed and energy per cycle of the local gait on a small (compression, bellow force factor) grid.

    The factor k scales the law's own switching forces at the robot's compression (`law_cycle`):
    push k forward_N, pull k |return_N| (N).
    """
    from functools import partial

    from crawler.experiments.sweep import run_sweep
    from crawler.experiments.sweep_spec import SweepSpec

    sec = Section("sim_sweep", "Sweep maps: local gait over compression and bellow force factor")
    lattice = LatticeParams()
    cycle = law_cycle(law, lattice)
    table = out / "sweep.csv"
    table.unlink(missing_ok=True)  # every number is computed in this run: never resume an older table
    spec = SweepSpec(grid={"compression": list(options.sweep_compressions),
                           "bellow_force_factor": list(options.sweep_force_factors)},
                     fixed={"cycles": options.sweep_cycles})
    rows = run_sweep(spec, evaluate=partial(sweep_point, law=law, cycle=cycle), out=table, workers=options.workers,
                     progress=log)
    x, y = np.array(options.sweep_compressions), np.array(options.sweep_force_factors)
    speed, energy = np.full((len(y), len(x)), math.nan), np.full((len(y), len(x)), math.nan)
    best, best_cot, table_rows = None, math.inf, []
    for row in rows:
        k = row["bellow_force_factor"]
        i, j = list(y).index(k), list(x).index(row["compression"])
        ok = row["status"] == "ok" and row.get("switches_ok") is True and row.get("stride_m", 0) > 0
        if ok:
            speed[i, j], energy[i, j] = 1e3 * row["speed_m_s"], row["energy_positive_J"]
            if row["cost_of_transport"] < best_cot:
                best, best_cot = (float(x[j]), float(y[i])), row["cost_of_transport"]
        table_rows.append([row["compression"], k, k * cycle["forward_N"], k * abs(cycle["return_N"]), row["status"],
                           row.get("switches_ok"), _scaled(row.get("speed_m_s"), 1e3), row.get("energy_positive_J"),
                           row.get("cost_of_transport"), row["error"]])
    sec.sources.append(f"this run: crawler.experiments.sweep.run_sweep over crawler.gaits.run.evaluate_point, table {table.name}")
    sec.data["tables"] = [{"columns": ["compression", "force factor k", "push (N)", "pull (N)", "status", "switches ok",
                                       "speed (mm/s)", "energy per cycle (J)", "cost of transport", "error"],
                           "rows": table_rows}]
    sec.data["grid"] = {"compression": x.tolist(), "bellow_force_factor": y.tolist(),
                        "speed_mm_s": plain(speed.tolist()), "energy_per_cycle_J": plain(energy.tolist())}
    sec.put("points", len(rows))
    sec.put("points_switching", int(np.isfinite(speed).sum()))
    sec.put("law_forward_switching_force", cycle["forward_N"], "N")
    sec.put("law_return_switching_force", cycle["return_N"], "N")
    sec.put("best_compression", None if best is None else best[0])
    sec.put("best_bellow_force_factor", None if best is None else best[1])
    sec.put("best_cost_of_transport", None if best is None else best_cot)
    sec.notes.append("best = lowest cost of transport among points where every switch happened; crossed cells "
                     f"failed or did not switch; push = k x {cycle['forward_N']:.4g} N, pull = k x "
                     f"{abs(cycle['return_N']):.4g} N: the law's forward and return switching forces at eps = "
                     f"{lattice.compression}")
    sec.figures.append(figs.sweep_maps(out / "sim_sweep.png", x, y, [("speed (mm/s)", speed),
                                                                      ("energy per cycle (J)", energy)], best,
                                       r"compression $\varepsilon$", "bellow force factor k (x switching force)",
                                       "local gait sweep").name)
    return sec


def _scaled(value: Any, factor: float) -> Any:
    return value * factor if isinstance(value, int | float) and not isinstance(value, bool) else value


def accuracy_section(law: Any, out: Path, options: ReportOptions, fe: Mapping[str, Any],
                     fe_costs: Mapping[str, float]) -> Section:
    """Run time against error: FE reference cost (asset wall times) and the force law in MuJoCo per time step."""
    from crawler.experiments.accuracy import AccuracyOptions, accuracy_table
    from crawler.gaits.run import local_gait_for
    from envs.laws import resolve_law

    sec = Section("sim_accuracy", "Run time against error")
    gait = local_gait_for(law)
    defaults = AccuracyOptions(push_force=gait.push_force, pull_force=gait.pull_force)
    accuracy = accuracy_table(resolve_law(law), replace_accuracy(defaults, options))
    ref = accuracy.reference
    fe_stride = fe["stride_mm"].get("local")
    sec.sources.append("this run: crawler.experiments.accuracy.accuracy_table (one scripted local switch cycle per time step "
                       f"and integrator, against a small-step Euler reference; bellow forces of the "
                       f"{_local_gait_label(law, gait)})")
    sec.sources += [f"FE cost: {k} wall time {v:.0f} s" for k, v in fe_costs.items()]
    sec.put("cycle_duration", accuracy.cycle_duration, "s")
    sec.put("reference_timestep", ref.timestep, "s")
    sec.put("reference_stride", 1e3 * abs(ref.stride), "mm")
    sec.put("reference_wall_per_cycle", ref.wall, "s")
    sec.put("reference_half_step_stride_change", accuracy.reference_change[0])
    sec.put("reference_stride_rel_err_vs_fe", rel_err(1e3 * abs(ref.stride), fe_stride))
    rows, points = [], []
    for row in accuracy.rows:
        run = row.run
        vs_fe = rel_err(1e3 * abs(run.stride), fe_stride) if math.isfinite(run.stride) else None
        rows.append([1e3 * run.timestep, run.integrator, 1e3 * abs(run.stride), row.stride_error, row.energy_error,
                     vs_fe, run.wall, run.note])
        if math.isfinite(run.wall):
            points.append({"label": f"{run.integrator} {1e3 * run.timestep:g} ms", "cost_s": run.wall,
                           "error": abs(row.stride_error)})
    sec.data["tables"] = [{"columns": ["h (ms)", "integrator", "stride (mm)", "stride err vs reference",
                                       "energy err vs reference", "stride err vs FE", "wall per cycle (s)", "note"],
                           "rows": rows}]
    for k, v in fe_costs.items():
        sec.put(f"fe_wall_{k}", v, "s")
    sec.notes.append("FE reference: the quasi-static FE computation of the switching (wall times read from the "
                     "assets) costs the time shown per cycle; its stride is the FE stride")
    sec.figures.append(figs.cost_error_figure(out / "sim_accuracy.png", points, fe_costs,
                                              "wall time per gait cycle against the time-step error").name)
    return sec


def replace_accuracy(accuracy, options: ReportOptions):
    """The accuracy study's options with the report's time steps, reference step and (if set) phase times."""
    from dataclasses import replace

    phases = {k: v for k, v in (("hold", options.accuracy_hold), ("ramp", options.accuracy_ramp)) if v is not None}
    return replace(accuracy, timesteps=tuple(options.timesteps), reference_timestep=options.reference_timestep,
                   **phases)


def _guarded(key: str, title: str, make: Callable[[], Any], log: Log) -> Any:
    """make(), or a section saying how it failed (the rest of the report still runs)."""
    try:
        return make()
    except Exception as error:  # noqa: BLE001 - a failed simulation is reported, not fatal
        log(f"report: section {key} failed: {type(error).__name__}: {error}")
        return missing_section(key, title, f"failed: {type(error).__name__}: {error}")


def build_report(out: str | Path, *, law: Any = "robot", assets: str | Path = ASSETS,
                 options: ReportOptions = ReportOptions(), log: Log = print) -> dict:
    """Write DIR/index.html, DIR/report.json and the figures; returns the report.json record.

    law: the force law the simulated sections run: "robot" (default) or "baseline" (shipped),
        a force-law JSON path, "test" or any object with `lattice_law()` such as
        `crawler.robot.testing.AnalyticTestLaw()` (a TEST fixture, not fitted to FE).
    assets: the folder of shipped assets (FE data, design record, manifest).
    A missing input gives a section naming the command that builds it; a failing simulated
    section gives a section with the error. The sweep table DIR/sweep.csv is rewritten.
    """
    from envs.laws import resolve_law

    started = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prov, lattice = Provenance(Path(assets)), LatticeParams()
    sections = fe_sections(prov, out, lattice)
    by_key = {sec.key: sec for sec in sections}
    fe = fe_reference(by_key, lattice)
    sim_law, top = _law_object(law), {"gaits": {}, "energy_ratio_local_to_global": None}
    try:
        resolve_law(sim_law)  # a missing law file: one section saying so instead of every simulated one failing
    except FileNotFoundError as error:
        sections.append(missing_section("sim", "Simulated gaits", f"missing asset: {error}"))
    else:
        if isinstance(law, str) and law in LAW_ASSETS:
            fe["sources"].append(f"force law assets/{LAW_ASSETS[law]}: {prov.command(LAW_ASSETS[law])}")
        made = _guarded("sim_gaits", "Simulated gaits", lambda: gait_sections(sim_law, out, options, fe), log)
        if isinstance(made, Section):
            sections.append(made)
        else:
            sections += made[0]
            top.update(made[1])
        if options.render:
            sections.append(_guarded("sim_scene", "The scene", lambda: scene_section(sim_law, out), log))
        sections.append(_guarded("sim_sweep", "Sweep maps", lambda: sweep_section(sim_law, out, options, log), log))
        sections.append(_guarded("sim_accuracy", "Run time against error",
                                 lambda: accuracy_section(sim_law, out, options, fe, fe_costs(by_key)), log))
    fe_energy = by_key["fe_energy"]
    command = REPORT_COMMAND.format(out=out) + ("" if law == "robot" else f" --law {law}" if isinstance(law, str | Path)
                                                 else " (law object)")
    report = {"format": "crawler-report", "version": 1, "command": command, "law": _law_label(law),
              "options": asdict(options), **top,
              "fe_energy_ratio_local_to_global_forward": fe_energy.numbers.get("ratio_forward", (None,))[0],
              "fe_energy_ratio_local_to_global_round_trip": fe_energy.numbers.get("ratio_round_trip", (None,))[0],
              "manifest_found": prov.manifest_found,
              "missing": [m for sec in sections for m in sec.missing],
              "sections": {sec.key: sec.as_dict() for sec in sections}}
    report["wall_time_s"] = time.perf_counter() - started
    report = plain(report)
    (out / "report.json").write_text(json.dumps(report, indent=1, allow_nan=False) + "\n")
    write_html(out / "index.html", report, sections, headline=energy_headline(report))
    log(f"report: {out / 'index.html'} ({report['wall_time_s']:.1f} s)")
    return report
