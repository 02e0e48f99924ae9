"""Sample -> cross-validate -> fit -> ship one lattice design's force law.

`run_fit(design, ...)` (the `python -m fe_surrogate fit --design NAME` command):

1. FE samples of w(eps, gamma, delta_bar) (`fe_surrogate.law.sampling`; resumable
   in ``out_dir/samples``), the branch sheet checks; and samples on the rest curves through the
   named rest states of the design's FE switching reference (`fe_surrogate.law.sampling.rest`, at
   strains the validations do not use; weight ``rest_weight`` each, trained on in every fit and
   never held out: the gaits rest in these states, whose shear and hole forces vanish, and a
   law fitted to the grid's lines alone misplaces them by up to 3 % where the hole is soft);
2. cross-validation of the candidate (family, size) pairs on a seeded held-out
   fraction of the stable samples; table printed and written to ``out_dir``;
   where the design has a shipped FE switching reference (`switching_reference`:
   for the robot the local switching that `fit --report` writes, shipped in
   assets/fe/robot_switching/; for the baseline the global switching of
   assets/fe/global_switching/), every candidate is also fitted on all samples
   and compared with it as `fit --report` does (rest states, switching forces,
   switch work): held-out errors alone do not see the curvature of a shallow
   fold (the robot's return switch) or at a pitchfork (the baseline's B1),
   which decide the switching forces;
3. choice by measurement (`choose`): the candidate with the smallest worst
   ratio of its errors to their GOALS (held-out force RMS and max relative to
   the force scale, every component; and the switching errors where
   compared); it meets the goal if that ratio is <= 1. Evaluation cost is in
   the table but does not decide: every cubic B-spline costs the same per
   state (4^3 basis products), whatever its knot count;
4. the chosen candidate's out-of-fold errors (`force_fit.k_fold_errors`:
   every stable sample held out once; informative, they do not decide);
5. the chosen law refitted on all stable samples, with metadata (material,
   geometry, nudge, FE mesh, held-out and out-of-fold errors, the command, format version),
   saved as ``assets/force_law_<design>.json`` (or ``asset_path``).
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from fe_surrogate.law.fit import (FAMILIES, CVRecord, FitOptions, ForceSamples, candidate_options, cross_validate,
                                  fit, fit_box, format_cv_table, k_fold_errors, parse_size, size_label)
from fe_surrogate.law.force_law import ASSETS_DIR, BUILD_COMMAND, FORMAT_VERSION, ForceLaw
from fe_surrogate.law.sampling import SamplingOptions, branch_checks, sample
from fe_surrogate.law.sampling.rest import rest_samples, rest_strains
from fe_surrogate.law.validation_global import REFERENCE, compare_global, load_global_reference, with_rest_reference
from fe_surrogate.law.validation_local import compare, load_fe_reference
from fe_surrogate.law.validation_spec import (GOALS, SWITCHING_KEYS, VALIDATION, design_by_name, failed_by_missing,
                                               shipped_local_reference)
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.studies.design import Design

Log = Callable[[str], None]
# Knot intervals per axis (eps, gamma, delta_bar) besides equal ones: the shear axis (the
# sheared states' wells and the folds between them) needs the finest knots.
DEFAULT_CANDIDATES = (("bspline3", 6), ("bspline3", 8), ("bspline3", 10), ("bspline3", 12), ("bspline3", 14),
                      ("bspline3", (8, 16, 12)), ("bspline3", (10, 16, 12)), ("bspline3", (10, 16, 14)),
                      ("bspline3", (12, 16, 12)), ("bspline3", (12, 16, 16)), ("bspline3", (12, 20, 12)),
                      ("bspline3", (12, 24, 12)), ("bspline3", (10, 18, 14)), ("bspline3", (10, 20, 14)),
                      ("poly", 6), ("poly", 8), ("poly", 10))


# Sampling per design (`SamplingOptions` fields over the defaults).
# Refinement lines (`refine_gamma`, `refine_eps`). The robot's local
# switching cycle at its compression eps = 0.06 (docs/physics.md) runs between gamma = 0 and 0.15; its
# return switch (NLP1: gamma 0.137, a shallow fold of the free-shear path) lies between the grid
# shears 0.10 and 0.15, whose opening lines leave the potential's curvature there unpinned:
# opening lines every 0.0125 to 0.025 in gamma over eps = 0.04 to 0.08. (Measured: extending
# them to eps = 0.1 and gamma = 0.225 made the law worse, the sheared state at eps = 0.1 by
# 1-4 %: at eps = 0.1 the opening lines at gamma 0.2-0.25 fold before they reach the free
# sheared state, and their stable samples lie on another sheet. For the baseline, opening lines
# at gamma 0.075 to 0.325 over eps 0.03 to 0.12 raised the held-out max from 5.4 % to 9 %.)
# Compression continuity (`compression_continuity`): the baseline's opening lines at gamma >= 0.1
# fold at eps 0.08 to 0.09 and closing the hole beyond delta_bar -0.25; the stable states past
# those folds at higher strains bent its fit (held-out dw/deps error 5.4 % of the force scale at
# eps 0.05 to 0.07); without them the held-out max is 3.0 %. The robot's rule would drop 35 stable
# samples at eps 0.09 to 0.11 near folds, and the fits' return switch (NLP1, at eps 0.06) moved
# by up to 2 % of its force with them (bspline3 10x16x14: 2.0 % -> 4.3 %), no size then meeting
# every goal: it keeps them.
DESIGN_SAMPLING = {
    "robot": {"refine_gamma": (0.025, 0.075, 0.125, 0.1375, 0.1625, 0.175), "refine_eps": (0.04, 0.08)},
    "baseline": {"compression_continuity": True},
}

# Fit settings per design (`FitOptions` fields over the defaults). The baseline's smoothing, chosen by
# its held-out errors with the rest-curve samples (bspline3 10x20x14, rest weight 3000; held-out
# force max of the force scale): 3.23 % at 1e-12 (the default), 2.73 % at 2e-12, 2.74 % at 3e-12,
# 3.18 % at 5e-12; the worst held-out sample is the box's corner (eps, gamma, delta_bar) =
# (0.12, 0.3, -0.7) throughout, and the rest states and B1 do not move (0.54-0.55 %, 1.32 %).
DESIGN_FIT = {"baseline": {"smoothing": 2e-12}}
# Rest-curve samples per design (`PipelineOptions` fields over the defaults): the robot switches by its
# bellow, so its opening-load paths are sampled too (up to F_n = 0.02 mu L, five times its switching
# forces). Measured (bspline3, held-out force max of the force scale / worst rest-state component /
# switching forces / switch work; goals 3 / 1 / 3 / 3 %): robot 10x16x12 with the paths, weight 300:
# 2.30 / 0.29 / 2.88 / 1.45 %; 600: 2.29 / 0.19 / 1.53 / 0.20 %; 1000: 2.28 / 0.18 / 0.59 / 1.51 %; 3000:
# 2.27 / 0.16 / 0.81 / 3.89 %; without the paths, 10x16x14 at weight 1000: 4.1 / 0.86 / 6.0 / 4.3 % (the
# rest states alone bend the shallow fold of the return switch NLP1, whose force is 1.4 % of the force
# scale); the shipped 12x20x12 at weight 1000: 2.72 / 0.36 / 0.18 / 1.49 %. Baseline 10x20x14: weight
# 1000: 3.17 / 0.89 / 1.15 / 0.00 % (smoothing 1e-12); 3000: 2.73 / 0.54 / 1.32 / 0.00 % (smoothing 2e-12); 10^4: 4.5 /
# 0.84 / 1.6 / 0.00 % (smoothing 1e-12).
DESIGN_REST = {"robot": {"rest_weight": 1e3, "rest_path_load": 0.02}, "baseline": {"rest_weight": 3e3}}


@dataclass(frozen=True)
class PipelineOptions:
    """Options of `run_fit`.

    spec: FE model (bonded BCs). sampling: the sample grid. fit: base fit
    options (family and size are set per candidate). candidates: (family,
    size) pairs cross-validated. holdout_fraction, seed: the held-out split.
    force_rms_goal, force_max_goal: held-out force errors relative to the
    force scale that a candidate must meet. check_eps: grid strains of the
    branch sheet checks (empty: none). candidate: (family, size), one of the
    candidates, to fit instead of the one `choose` picks; None: by `choose`.
    use_switching: compare every candidate with the design's shipped FE
    switching reference, when there is one (module docstring).
    rest_eps_step: strain step of the rest-curve samples (`fe_surrogate.law.sampling.rest.rest_strains`;
    0: none). They need the switching reference (its named rest states seed the curves).
    rest_weight: each rest-curve sample's weight in the fit (`fe_surrogate.law.fit.ForceSamples.weight`;
    a grid sample's is 1; the designs' in DESIGN_REST, with what it was chosen by).
    rest_path_load: the opening load F_n/(mu L) up to which the rest curves' opening-load paths are
    sampled next to the named states' strain (`fe_surrogate.law.sampling.rest.rest_curve`; 0: none).
    k_folds: the chosen candidate's out-of-fold errors over that many folds
    (`force_fit.k_fold_errors`, in the law's metadata; 0: none). They do not
    decide the choice.
    """

    spec: ModelSpec = field(default_factory=lambda: ModelSpec.default(bc="bonded"))
    sampling: SamplingOptions = field(default_factory=SamplingOptions)
    fit: FitOptions = field(default_factory=FitOptions)
    candidates: tuple[tuple[str, int], ...] = DEFAULT_CANDIDATES
    holdout_fraction: float = 0.2
    seed: int = 0
    force_rms_goal: float = GOALS["force_rms_rel"]
    force_max_goal: float = GOALS["force_max_rel"]
    check_eps: tuple[float, ...] = (0.06, 0.08, 0.1)
    candidate: tuple[str, int | tuple[int, int, int]] | None = None
    use_switching: bool = True
    k_folds: int = 5
    rest_eps_step: float = 0.005
    rest_weight: float = 1e3
    rest_path_load: float = 0.0

    def __post_init__(self):
        if self.spec.bc != "bonded":
            raise ValueError(f"the force law needs bonded BCs, got spec.bc = {self.spec.bc!r}")
        if not self.candidates:
            raise ValueError("candidates must not be empty")
        for family, size in self.candidates:
            per_axis = family == "bspline3" and isinstance(size, tuple) and len(size) == 3
            if family not in FAMILIES or not all(isinstance(v, int) and v >= 1 for v in (size if per_axis else (size,))):
                raise ValueError(f"candidate ({family!r}, {size!r}) must be (one of {FAMILIES}, int >= 1, or for "
                                 "bspline3 three of them, one per axis)")
        if not 0 < self.holdout_fraction < 1:
            raise ValueError(f"holdout_fraction must lie in (0, 1), got {self.holdout_fraction}")
        if not (0 < self.force_rms_goal <= self.force_max_goal):
            raise ValueError(f"need 0 < force_rms_goal <= force_max_goal, got "
                             f"{self.force_rms_goal}, {self.force_max_goal}")
        if self.candidate is not None and tuple(self.candidate) not in self.candidates:
            raise ValueError(f"candidate {self.candidate!r} is not one of the candidates {self.candidates}")
        if not (math.isfinite(self.rest_weight) and self.rest_weight > 0):
            raise ValueError(f"rest_weight must be finite and > 0, got {self.rest_weight}")
        if not (math.isfinite(self.rest_path_load) and self.rest_path_load >= 0):
            raise ValueError(f"rest_path_load must be finite and >= 0, got {self.rest_path_load}")
        if self.rest_eps_step != 0:
            rest_strains(self.sampling.eps_max, self.rest_eps_step)  # raises on a bad step
        if not (isinstance(self.k_folds, int) and (self.k_folds == 0 or self.k_folds >= 2)):
            raise ValueError(f"k_folds must be 0 (none) or an int >= 2, got {self.k_folds!r}")
        if any(not 0 < e <= self.sampling.eps_max for e in self.check_eps):
            raise ValueError(f"check_eps must lie in (0, sampling.eps_max], got {self.check_eps}")

    @classmethod
    def for_design(cls, name: str, **kw) -> "PipelineOptions":
        """The options `fit --design NAME` uses: the default grid with the design's refinement
        lines and sample selection (DESIGN_SAMPLING), its fit settings (DESIGN_FIT) and its rest-curve
        samples (DESIGN_REST; the defaults for an unlisted design); kw as the constructor's (they win)."""
        sampling = kw.pop("sampling", SamplingOptions())
        fit_options = kw.pop("fit", FitOptions())
        return cls(sampling=replace(sampling, **DESIGN_SAMPLING.get(name, {})),
                   fit=replace(fit_options, **DESIGN_FIT.get(name, {})), **{**DESIGN_REST.get(name, {}), **kw})


def goal_ratio(record: CVRecord, rms_goal: float, max_goal: float, switching: dict | None = None,
               missing: float = math.inf) -> float:
    """The worst ratio of a candidate's errors to their goals: held-out force RMS / rms_goal, max /
    max_goal and, with `switching` (SWITCHING_KEYS -> relative error, None where the law could
    not reproduce a state FE has), each switching error over its GOALS entry (`missing` for None)."""
    ratios = [max(record.force_rms) / rms_goal, max(record.force_max) / max_goal]
    for key in SWITCHING_KEYS if switching is not None else ():
        ratios.append(missing if switching[key] is None else switching[key] / GOALS[key])
    return max(ratios)


def choose(records: list[CVRecord], rms_goal: float, max_goal: float,
           switching: dict[tuple[str, str], dict] | None = None) -> tuple[CVRecord, bool]:
    """The candidate picked by measurement (module docstring): the smallest `goal_ratio` (switching
    keyed by (family, size label), for every candidate or none; among candidates that all miss a
    state, the smallest ratio of what they have), and whether it meets the goals."""
    def ratio(r: CVRecord) -> tuple[float, float]:
        sw = None if switching is None else switching[(r.family, r.size)]
        return goal_ratio(r, rms_goal, max_goal, sw), goal_ratio(r, rms_goal, max_goal, sw, missing=0.0)

    best = min(records, key=ratio)
    return best, ratio(best)[0] <= 1.0


def switching_reference(name: str, design: Design, spec: ModelSpec, model: dict,
                        log: Log) -> tuple[Callable[[ForceLaw, dict], dict], dict] | None:
    """The design's shipped FE switching reference and the comparison of a law with it, as
    `fit --report` makes them (VALIDATION): local, the direct-FE reference of
    `fe_surrogate.law.validation_local.fe_reference` (assets/fe/<name>_switching/<name>_fe_reference.json)
    and `fe_surrogate.law.validation_local.compare`; global, the record of
    `fe_surrogate.studies.global_switching` (checked against the samples' FE ``model``) with, as
    "rest_reference", the design's shipped record of its symmetric rest states where there is one,
    and `fe_surrogate.law.validation_global.compare_global`. None (logged) when there is
    none or it was computed for another design or mesh."""
    if VALIDATION.get(name) == "global":
        path, kind = REFERENCE, "global"
    else:
        path, kind = shipped_local_reference(name), "local"
    if not path.is_file():
        log(f"no FE switching reference of {name} ({path}): the choice uses the held-out errors alone")
        return None
    if kind == "global":
        try:
            ref = load_global_reference(path, model)
        except ValueError as exc:
            log(f"ignoring the FE global-switching record: {exc}")
            return None
        local = shipped_local_reference(name, symmetric_only=True)
        rest = load_fe_reference(local, design, spec, log) if local.is_file() else None
        if rest is None:
            log(f"no direct-FE record of {name}'s symmetric rest states ({local}): they are not compared")
        return compare_global, with_rest_reference(ref, rest)
    fe = load_fe_reference(path, design, spec, log)
    return None if fe is None else (compare, fe)


def rest_states(fe: dict) -> list[dict]:
    """The named rest states ({"name", "eps", "gamma", "delta_bar"}) of an FE switching reference
    (`switching_reference`) that seed the rest-curve samples: EP1 and ES1 of a local reference at its
    eps_active; of a global one, its unbuckled state (eps_low), its sheared curve's state at the rest
    record's eps_active (else its first) and that record's EP1."""
    def named(name, eps, state):
        return {"name": name, "eps": float(eps), "gamma": float(state["gamma"]), "delta_bar": float(state["delta_bar"])}

    if "sheared_curve" not in fe:
        return [named(k, fe["eps_active"], fe["states"][k]) for k in ("ES1", "EP1")]
    rest = fe.get("rest_reference")
    eps0 = fe["sheared_curve"][0]["eps"] if rest is None else rest["eps_active"]
    sheared = min(fe["sheared_curve"], key=lambda c: abs(c["eps"] - eps0))
    low = fe["states"]["low"]
    return [named("unbuckled", low["eps"], low), named("sheared", sheared["eps"], sheared)] + (
        [] if rest is None else [named("EP1", rest["eps_active"], rest["states"]["EP1"])])


def within_samples(extra: ForceSamples | None, samples: ForceSamples, options: FitOptions,
                   log: Log) -> ForceSamples | None:
    """``extra`` without its states outside the box a law fitted to the stable ``samples`` with
    ``options`` has (`fe_surrogate.law.fit.fit_box`; logged): the law's box and knots stay those of
    the grid's samples (a rest curve reaching beyond the strains the grid sampled would otherwise
    stretch them)."""
    if extra is None:
        return None
    lo, hi = fit_box(samples.points[samples.stable], options)
    inside = np.all((extra.points >= lo) & (extra.points <= hi), axis=1)
    if not inside.all():
        log(f"[rest curves] {int((~inside).sum())} of {len(extra)} samples outside the grid samples' box: not used")
    return extra.subset(inside) if inside.any() else None


def _rest_training(design: Design, samples: ForceSamples, fe: dict, fit_base: FitOptions, options: PipelineOptions,
                   folder: Path, log: Log) -> tuple[ForceSamples | None, dict | None]:
    """The rest-curve samples (`fe_surrogate.law.sampling.rest.rest_samples`, seeded by the FE switching
    reference ``fe``, cached in ``folder``) inside the grid ``samples``' box (`within_samples`) that every
    fit trains on: the rest states and paths weighted ``options.rest_weight``, the shear lines 1; and
    their record for the law's metadata. (None, None) when there are none."""
    if not options.rest_eps_step:
        return None, None
    found = rest_samples(options.spec, design, options.sampling, rest_states(fe), options.rest_eps_step, folder,
                         samples.metadata, log, options.rest_path_load)
    states, shear = (None, None) if found is None else (within_samples(f, samples, fit_base, log) for f in found)
    if states is None:
        return None, None
    rest = replace(states, weight=np.full(len(states), options.rest_weight))
    return (rest if shear is None else rest.joined(shear)), {
        "n_states": len(states), "n_shear_line_samples": 0 if shear is None else len(shear),
        "weight": options.rest_weight, "eps_step": options.rest_eps_step, "path_load": options.rest_path_load,
        "states": states.metadata["rest_curves"]["states"]}


def run_fit(design: str | Design = "baseline", *, out_dir: str | Path | None = None,
            asset_path: str | Path | None = None, options: PipelineOptions = PipelineOptions(),
            log: Log = print) -> dict:
    """Sample, cross-validate, fit and save one design's law; returns a JSON-ready summary.

    out_dir: work folder (samples, cv table, summary; resumable); default
    ``out/force_law_<name>_work`` below the current directory. asset_path:
    the law file; default ``assets/force_law_<name>.json``.
    """
    name = design if isinstance(design, str) else design.name  # the law's name: "robot", not "robot_design"
    design = design_by_name(design, options.spec) if isinstance(design, str) else design
    out = Path(out_dir) if out_dir is not None else Path("out") / f"force_law_{name}_work"
    asset = Path(asset_path) if asset_path is not None else ASSETS_DIR / f"force_law_{name}.json"
    t0 = time.perf_counter()
    samples = sample(options.spec, design, options.sampling, out / "samples", log=log)
    t_sample = time.perf_counter() - t0
    # The sheet checks start from the mirror-symmetric landscape; a biased design has none (its
    # free states are checked against FE by `fit --report`).
    checks = (branch_checks(options.spec, design, options.sampling, options.check_eps, log=log)
              if options.check_eps and samples.metadata["mirror_symmetric"] else [])

    fit_base = replace(options.fit, symmetric_in_gamma=samples.metadata["mirror_symmetric"])
    meta = samples.metadata
    law_meta = {"design": name, "design_record": design.name, "nudge": meta["design"]["nudge"],
                "material": meta["model"]["material"], "geometry": meta["model"]["geometry"],
                "fe_mesh": meta["model"]["mesh"], "bc": meta["bc"]}
    reference = (switching_reference(name, design, options.spec, meta["model"], log)
                 if options.use_switching else None)
    rest, rest_meta = (None, None) if reference is None else _rest_training(
        design, samples, reference[1], fit_base, options, out / "samples", log)
    records = cross_validate(samples, options.candidates, holdout_fraction=options.holdout_fraction,
                             seed=options.seed, options=fit_base, verbose=False, fixed=rest)
    trained = samples if rest is None else samples.joined(rest)
    switching = (None if reference is None
                 else _switching_errors(trained, options.candidates, fit_base, law_meta, *reference, log))
    table = format_cv_table(records) + ("" if switching is None else "\n" + _switching_table(switching))
    log(table)
    best, meets = choose(records, options.force_rms_goal, options.force_max_goal, switching)
    command = BUILD_COMMAND.format(name=name)
    if options.candidate is not None:
        family, label = options.candidate[0], size_label(options.candidate[1])
        log(f"held-out errors choose {best.family} size {best.size}; fitting the given candidate {family} {label}")
        best = next(r for r in records if (r.family, r.size) == (family, label))
        chosen_switching = None if switching is None else switching[(family, label)]
        meets = goal_ratio(best, options.force_rms_goal, options.force_max_goal, chosen_switching) <= 1.0
        command += f" --candidate {family}:{label}"
    switched = {} if switching is None else switching[(best.family, best.size)]
    log(f"chosen: {best.family} size {best.size} (held-out force RMS {max(best.force_rms):.2%}, "
        f"max {max(best.force_max):.2%} of the force scale; goal {options.force_rms_goal:.0%} / "
        f"{options.force_max_goal:.0%}" + "".join(f"; {k} {_pct(v)}" for k, v in switched.items())
        + f": {'met' if meets else 'NOT met'})")

    held_out = asdict(best)
    chosen = candidate_options(fit_base, best.family, parse_size(best.size))
    k_fold = (k_fold_errors(samples, chosen, options.k_folds, options.seed, options.force_max_goal, fixed=rest)
              if options.k_folds else None)
    if k_fold is not None:
        log(f"{options.k_folds}-fold out-of-fold errors of {best.family} {best.size}: force RMS "
            f"{max(k_fold['force_rms']):.2%}, max {max(k_fold['force_max']):.2%} of the force scale; "
            f"{k_fold['n_above']} of {k_fold['n']} samples above {options.force_max_goal:.0%}, the worst at "
            + ", ".join(f"({', '.join(f'{v:.3g}' for v in w['state'])})" for w in k_fold["worst"][:3]))
    law = fit(trained, chosen, metadata={
        **law_meta, "held_out_errors": held_out, "k_fold_errors": k_fold, "switching_errors": switched or None,
        "rest_curve_samples": rest_meta,
        "goal_met": meets,
        "sheet_checks": checks, "build_command": command, "format_version": FORMAT_VERSION})
    law.save(asset)
    summary = {"design": name, "asset": str(asset), "n_samples": len(samples), "rest_curve_samples": rest_meta,
               "n_stable": int(samples.stable.sum()), "sampling_seconds_this_run": t_sample,
               "task_seconds_per_sample": meta["diagnostics"]["task_seconds_per_sample"],
               "diagnostics": meta["diagnostics"], "sheet_checks": checks,
               "cv": [asdict(r) for r in records], "chosen": held_out, "k_fold": k_fold, "goal_met": meets,
               "switching": None if switching is None else [{"family": f, "size": z, **v} for (f, z), v in switching.items()],
               "training_errors": law.metadata["fit"]["training_errors"],
               "wall_seconds": time.perf_counter() - t0}
    out.mkdir(parents=True, exist_ok=True)
    (out / "cv_table.txt").write_text(table + "\n")
    (out / "fit_summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    log(f"wrote {asset} ({summary['wall_seconds']:.0f} s)")
    return summary


def _switching_errors(samples, candidates, fit_base: FitOptions, law_meta: dict,
                      compare: Callable[[ForceLaw, dict], dict], fe: dict, log: Log) -> dict[tuple[str, str], dict]:
    """Per candidate (family, size label): SWITCHING_KEYS of the candidate fitted on all stable samples
    (metadata law_meta: the comparison reads the geometry) against the FE switching reference fe
    (`switching_reference`)."""
    errors = {}
    for family, size in candidates:
        law = fit(samples, candidate_options(fit_base, family, size), metadata=law_meta)
        cmp = compare(law, fe)
        failed = failed_by_missing(cmp)  # None there (a failed goal, `goal_ratio`), as in fit --report
        errors[(family, size_label(size))] = {k: None if k in failed else cmp[k] for k in SWITCHING_KEYS}
        notes = cmp["law_errors"] + ([f"missing: {', '.join(cmp['missing'])}"] if cmp["missing"] else [])
        log(f"[switching] {family} {size_label(size)}: " + ", ".join(f"{k} {_pct(cmp[k])}" for k in SWITCHING_KEYS)
            + "".join(f" ({note})" for note in notes))
    return errors


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2%}"


def _switching_table(switching: dict[tuple[str, str], dict]) -> str:
    head = f"{'family':9s} {'size':>10s} " + " ".join(f"{k:>22s}" for k in SWITCHING_KEYS)
    rows = [f"{f:9s} {z:>10s} " + " ".join(f"{_pct(v[k]):>22s}" for k in SWITCHING_KEYS) for (f, z), v in switching.items()]
    return "\n".join(["against the FE switching reference (fit on all samples):", head, *rows])
