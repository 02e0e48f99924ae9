"""The fitted force laws against direct FE (`python -m fe_surrogate fit --report DIR`).

Each design is validated where the robot uses it (``VALIDATION``): the robot's
design, which drives the local gait, by its local switching against direct FE on
the law's mesh (`fe_surrogate.law.validation_local`); the baseline, which drives the
global gait, by its global switching against the shipped FE record
(`fe_surrogate.law.validation_global`). Both give the same record keys and goals
(`fe_surrogate.law.record`).

Errors (relative; keys of ``fit_report.json``): ``rest_state_rel_err``,
``switch_force_rel_err``, ``switch_work_rel_err`` (defined by each validation),
``force_rms_rel`` / ``force_max_rel`` (held-out, worst component, from the law's
metadata; ``k_fold``: the out-of-fold errors, every sample held out once,
informative), ``eval_us`` (one state's w and gradient by the compiled kernel the
simulator calls each physics step, median; ``eval_numpy_us``: the scalar numpy
`ForceLaw.evaluate`); ``rest_state_component_rel_err`` (a goal: the worst relative error over
every component, gamma, delta_bar and where FE has it the compressive force sigma, of every compared
rest state; `fe_surrogate.law.validation_spec.component_errors` defines it, against the component's
own size except where that vanishes; ``rest_state_rel_err_by_component``: the worst of each
component; ``compared.rest_state_errors_by_state``: per state, with the law's shear and hole forces
at FE's state and the shift of the state they cause; ``compared.rest_state_components``: the rows
per state and component). The law's
evaluation against a bare MuJoCo step is measured where the robot lives: `python -m crawler bench`
(``law_eval_us`` beside ``bare_step_us``).

Units: forces F_bar = F_n / (mu L) (F_n per unit depth, N/mm; positive opens
the hole), works W_bar = W / (mu L^2) (W per unit depth, N = J/m; also given
in J/m), gamma = u_s/H, delta_bar = delta/(2r), eps = u_a/H.
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Sequence

from fe_surrogate.law.force_law import ForceLaw
from fe_surrogate.law.record import REPORT_KEYS, STEP_COMPARISON
from fe_surrogate.law.validation_global import (REFERENCE, global_figure, global_record, load_global_reference,
                                               with_rest_reference)
from fe_surrogate.law.validation_local import (_cached_fe_reference, local_record, paths_figure,
                                               resolve_eps_active)
from fe_surrogate.law.validation_spec import (GOALS, VALIDATION, VANISHING_FRACTION, ReportOptions, design_by_name,
                                               law_half_angle, law_model_spec, shipped_local_reference)
from fe_surrogate.numerics.jsonio import write_json

Log = Callable[[str], None]
DESIGNS = ("baseline", "robot")


def _fmt(v, pct: bool = True) -> str:
    if v is None:
        return "n/a"
    return f"{100 * v:.3g} %" if pct else f"{v:.3g}"


def markdown(records: dict[str, dict]) -> str:
    """The report's tables: the goals per design, then the compared values."""
    names = list(records)
    lines = ["# Force law against direct FE", "",
             "| quantity | goal | " + " | ".join(names) + " |", "|---|---|" + "---|" * len(names)]
    for k in REPORT_KEYS:
        goal = f"<= {_fmt(GOALS[k])}" if k in GOALS else ""
        cells = []
        for n in names:
            r = records[n]
            ok = r["passed"].get(k)
            mark = "" if ok is None else (" pass" if ok else " FAIL")
            cells.append((_fmt(r[k], k in GOALS) + (" us" if k.endswith("_us") and r[k] is not None else "")) + mark)
        lines.append(f"| {k} | {goal} | " + " | ".join(cells) + " |")
    lines.append(f"| all goals met | | " + " | ".join(str(records[n]["all_goals_met"]) for n in names) + " |")
    kf = {n: records[n].get("k_fold") for n in names}
    if any(kf.values()):
        lines.append("| out-of-fold forces, RMS / max (samples above the max goal) | informative | " + " | ".join(
            "n/a" if v is None else f"{_fmt(v['force_rms_rel'])} / {_fmt(v['force_max_rel'])} ({v['n_above']} of {v['n']}, "
            f"{v['k']} folds)" for v in kf.values()) + " |")
    lines.append("| rest_state_component_rel_err by component | worst of each | " + " | ".join(
        ", ".join(f"{k} {_fmt(v)}" for k, v in (records[n].get("rest_state_rel_err_by_component") or {}).items())
        or "n/a" for n in names) + " |")
    lines += ["", f"The {STEP_COMPARISON}."]
    for n in names:
        c, fe = records[n]["compared"], records[n]["fe"]
        if fe.get("validation") == "global switching":
            rest = fe.get("rest_reference")
            head = (f"## {n}: global switching (FE record {fe['file']}, {fe['dofs']} DOFs, "
                    f"eps {fe['eps_low']:g} -> {fe['eps_high']:g}"
                    + ("" if not rest else f"; symmetric rest states from direct FE, {rest['dofs']} DOFs") + ")")
        else:
            head = f"## {n}: local switching (FE: {fe['dofs']} DOFs, eps_active = {fe['eps_active']:g}, {fe['wall_time_s']:.0f} s)"
        lines += ["", head, "", "| compared | eps | FE | law | rel. error |", "|---|---|---|---|---|"]
        for r in c["rest_states"]:
            lines.append(f"| {r['state']} {r['compared']} | {r['eps']:.4g} | {r['fe']:.5g} | "
                         f"{_fmt(r['law'], False)} | {_fmt(r['rel_err'])} |")
        for r in c["switch_forces"]:
            lines.append(f"| {r['state']} {r.get('quantity', 'F_n/(mu L)')} | | {r['fe_F_bar']:.5g} | "
                         f"{_fmt(r['law_F_bar'], False)} | {_fmt(r['rel_err'])} |")
        for r in c["switch_work"]:
            lines.append(f"| switch work {r['way']} W/(mu L^2) | | {r['fe_W_bar']:.5g} | {_fmt(r['law_W_bar'], False)} | "
                         f"{_fmt(r['rel_err'])} |")
        lines += _by_state_lines(c)
        for e in c["missing"]:
            lines.append(f"\nno stable law state where FE has one: {e}")
        for e in c.get("fe_states_outside_domain", []):
            lines.append(f"\nFE rest state outside the law's validity domain (no samples there; not compared): {e}")
        for e in c["law_errors"]:
            lines.append(f"\nlaw side not computed: {e}")
    return "\n".join(lines) + "\n"



def _by_state_lines(c: dict) -> list[str]:
    """The rest states per state (worst component, each component's error, the law's residual forces at
    the FE state and the shift of the state they cause) and per component (with the error's scale)."""
    if not c.get("rest_state_components"):
        return []
    lines = ["", "Rest states, per state: the error of each component (goal <= "
             f"{_fmt(GOALS['rest_state_component_rel_err'])} each); the law's shear and hole forces at FE's state "
             "(zero in FE) and the first-order shift of the law's state they cause (Newton step on the law's Hessian).",
             "", "| state | eps | worst | gamma | delta_bar | sigma | law F_s/(mu L) | law F_n/(mu L) | shift gamma | "
             "shift delta_bar |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in c.get("rest_state_errors_by_state") or []:
        res = r.get("law_residual") or {}
        lines.append(f"| {r['state']} | {r['eps']:.4g} | {_fmt(r['rel_err'])} | "
                     + " | ".join(_fmt(r["components"].get(k)) for k in ("gamma", "delta_bar", "sigma")) + " | "
                     + " | ".join(_fmt(res.get(k), False) for k in ("F_s_bar", "F_n_bar", "shift_gamma", "shift_delta_bar"))
                     + " |")
    lines += ["", "Per component: error / scale, scale = |FE| except where FE's value vanishes (below "
              f"{VANISHING_FRACTION:g} of the component's range over these states, e.g. the shear of a symmetric "
              "state): there the range.", "",
              "| rest state by component | eps | FE | law | abs. error | scale | rel. error |",
              "|---|---|---|---|---|---|---|"]
    for r in c["rest_state_components"]:
        lines.append(f"| {r['state']} {r['component']} | {r['eps']:.4g} | {r['fe']:.5g} | {_fmt(r['law'], False)} | "
                     f"{_fmt(r['abs_err'], False)} | {r['scale']:.3g} ({r['scale_kind']}) | {_fmt(r['rel_err'])} |")
    return lines


def _other_designs(path: Path, designs: Sequence[str], log: Log) -> dict:
    """Records of designs not reported now, from an earlier report in the same folder (so that
    ``fit --design robot --report DIR`` then ``--design baseline`` give one report of both)."""
    if not path.exists():
        return {}
    try:
        old = json.loads(path.read_text())["designs"]
        kept = {n: r for n, r in old.items() if n not in designs and isinstance(r, dict) and "all_goals_met" in r}
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        log(f"ignoring the unreadable earlier report {path} ({exc})")
        return {}
    if kept:
        log(f"keeping the earlier records of {sorted(kept)} from {path}")
    return kept


def _local_reference(name: str, law: ForceLaw, out: Path, options: ReportOptions, log: Log,
                     symmetric_only: bool = False) -> dict:
    """The direct-FE record of a law's local switching (`fe_reference`; with symmetric_only of its
    symmetric rest states alone, `fe_symmetric_rest`), cached in out/ under the shipped file's name
    (seeded from the shipped copy, `shipped_local_reference`, when that is of the same comparison)."""
    spec = law_model_spec(law)
    design = design_by_name(law.metadata.get("design", name), spec)
    dofs = law.metadata.get("fe_mesh", {}).get("dofs")
    eps0 = resolve_eps_active(design, options)
    lo, hi = law.domain.lo[0], law.domain.hi[0]
    eps_values = tuple(e for e in options.eps_samples if lo <= e <= hi)
    if not lo <= eps0 <= hi:
        raise ValueError(f"{name}: eps_active = {eps0:g} lies outside the law's eps range [{lo:g}, {hi:g}]")
    log(f"[{name}] local switching: FE reference on the law's mesh ({dofs} DOFs), eps_active = {eps0:g}, "
        f"eps samples {eps_values}")
    shipped = shipped_local_reference(law.metadata.get("design", name), symmetric_only)
    fe = _cached_fe_reference(out / (f"{name}_rest_reference.json" if symmetric_only else f"{name}_fe_reference.json"),
                              design, spec, eps0, eps_values, law_half_angle(law), options, log, shipped=shipped,
                              symmetric_only=symmetric_only)
    if dofs is not None and fe["dofs"] != dofs:
        raise ValueError(f"{name}: rebuilt FE model has {fe['dofs']} DOFs, the law's metadata says {dofs}")
    return fe


def _local_validation(name: str, law: ForceLaw, out: Path, options: ReportOptions, log: Log) -> tuple:
    """The direct-FE local-switching reference of a law (cached), the record and figure makers."""
    return _local_reference(name, law, out, options, log), local_record, paths_figure


def _global_validation(name: str, law: ForceLaw, path: str | Path | None, out: Path, options: ReportOptions,
                       log: Log) -> tuple:
    """The FE global-switching record of a law (`fe_surrogate.law.validation_global`) with, as its
    "rest_reference", the direct-FE record of the law's symmetric rest states (`_local_reference`;
    None for a law whose metadata names no FE model), the record and figure makers.
    FileNotFoundError when the record is missing."""
    path = Path(path) if path is not None else REFERENCE
    if not path.exists():
        raise FileNotFoundError(f"no FE global-switching record at {path}: write it with "
                                "`python -m fe_surrogate global --out DIR`")
    ref = load_global_reference(path, law.metadata.get("model", {}))
    log(f"[{law.metadata.get('design')}] global switching: FE record {path} ({ref['model']['mesh']['dofs']} DOFs), "
        f"eps {ref['eps_low']:g} -> {ref['eps_high']:g}")
    try:
        rest = _local_reference(name, law, out, options, log, symmetric_only=True)
    except ValueError as exc:  # a law that names no FE model (an analytic test law): nothing to compute it on
        rest = None
        log(f"[{name}] symmetric rest states not compared: {exc}")
    ref = with_rest_reference(ref, rest)

    def make_record(law, fe, options):
        return global_record(law, fe, path, options)

    return ref, make_record, global_figure


def run_report(designs: Sequence[str], out: str | Path, options: ReportOptions = ReportOptions(), *,
               laws: dict[str, str | Path] | None = None, global_reference: str | Path | None = None,
               validation: dict[str, str] | None = None, log: Log = print) -> dict:
    """The report for the named designs from their laws (default the shipped
    ``assets/force_law_<name>.json``; ``laws`` maps a name to another file): writes
    ``out/fit_report.json``, ``out/fit_report.md`` and ``out/<name>_paths.png``; returns the
    JSON record ``{"designs": {name: record}, "failed": {name: why}, ...}`` (a design whose
    FE reference fails or is missing is named in "failed", the others are still compared).

    Each design is validated where the robot uses it (VALIDATION): the robot's design by its local
    switching against direct FE (`fe_reference`, cached in ``out/<name>_fe_reference.json``), the
    baseline by the global switching against the FE record ``global_reference`` (default the
    shipped ``assets/fe/global_switching/global_switching.json``; `fe_surrogate.law.validation_global`).
    ``validation`` maps a design name to "local" or "global" over VALIDATION (e.g. a coarse-mesh
    baseline law, for which no global record exists, validated locally)."""
    if not designs:
        raise ValueError("no design to report on")
    bad = [d for d in designs if d not in DESIGNS and d not in (laws or {})]
    if bad:
        raise ValueError(f"unknown design(s) {bad}: choose from {DESIGNS} or pass their law files")
    how = {**VALIDATION, **(validation or {})}
    if set(how.values()) - {"local", "global"}:
        raise ValueError(f"validation must map design names to 'local' or 'global', got {validation}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    records, failed = {}, {}
    for name in designs:
        t0 = time.perf_counter()
        law = ForceLaw.load((laws or {}).get(name, name))
        design_name = law.metadata.get("design", name)
        try:
            if how.get(design_name) == "global":
                fe, make_record, figure = _global_validation(name, law, global_reference, out, options, log)
            else:
                fe, make_record, figure = _local_validation(name, law, out, options, log)
        except (RuntimeError, FileNotFoundError) as exc:  # one design's failure must not lose the others
            failed[name] = f"FE reference failed: {exc}"
            log(f"[{name}] {failed[name]}")
            continue
        rec = make_record(law, fe, options)
        rec["report_seconds"] = time.perf_counter() - t0
        figure(out / f"{name}_paths.png", name, rec)
        records[name] = rec
        log(f"[{name}] ({rec['fe']['validation']}) " + ", ".join(f"{k} = {_fmt(rec[k], k in GOALS)}" for k in REPORT_KEYS)
            + f"; all goals met: {rec['all_goals_met']} ({rec['report_seconds']:.0f} s)")
    clean = {n: {k: v for k, v in r.items() if not k.startswith("_")} for n, r in records.items()}
    kept = _other_designs(out / "fit_report.json", designs, log)
    records = {**kept, **records}
    clean = {**kept, **clean}
    result = {"designs": clean, "failed": failed, "goals": dict(GOALS), "step_comparison": STEP_COMPARISON,
              "options": asdict(options), "wall_time_s": time.perf_counter() - t_start}
    write_json(out / "fit_report.json", result)
    (out / "fit_report.md").write_text(markdown(records)
                                       + "".join(f"\n## {n}: not compared\n\n{why}\n" for n, why in failed.items()))
    log(f"wrote {out}/fit_report.json, fit_report.md and " + ", ".join(f"{n}_paths.png" for n in records))
    return result
