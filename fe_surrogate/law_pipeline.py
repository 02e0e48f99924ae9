"""Sample -> cross-validate -> fit -> ship one lattice design's force law.

`run_fit(design, ...)` (the `python -m fe_surrogate fit --design NAME` command):

1. FE samples of w(eps, gamma, delta_bar) (`fe_surrogate.law_sampling`; resumable
   in ``out_dir/samples``), the branch sheet checks;
2. cross-validation of the candidate (family, size) pairs on a seeded held-out
   fraction of the stable samples; table printed and written to ``out_dir``;
3. choice by measurement: the cheapest candidate (scalar evaluation time)
   whose held-out forces meet the goal (RMS <= force_rms_goal and max <=
   force_max_goal, relative to the force scale, every component); if none
   does, the one nearest the goal: the smallest worst ratio of its held-out
   RMS and max to their goals;
4. the chosen law refitted on all stable samples, with metadata (material,
   geometry, nudge, FE mesh, held-out errors, the command, format version),
   saved as ``assets/force_law_<design>.json`` (or ``asset_path``).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

from .force_fit import FAMILIES, CVRecord, FitOptions, cross_validate, fit, format_cv_table
from .force_law import ASSETS_DIR, BUILD_COMMAND, FORMAT_VERSION, ForceLaw
from .design import Design, baseline_design, load_design
from .law_sampling import SamplingOptions, branch_checks, sample
from .model import ModelSpec

Log = Callable[[str], None]
DEFAULT_CANDIDATES = (("bspline3", 6), ("bspline3", 8), ("bspline3", 10), ("bspline3", 12), ("bspline3", 14),
                      ("poly", 6), ("poly", 8), ("poly", 10))


@dataclass(frozen=True)
class PipelineOptions:
    """Options of `run_fit`.

    spec: FE model (bonded BCs). sampling: the sample grid. fit: base fit
    options (family and size are set per candidate). candidates: (family,
    size) pairs cross-validated. holdout_fraction, seed: the held-out split.
    force_rms_goal, force_max_goal: held-out force errors relative to the
    force scale that a candidate must meet. check_eps: grid strains of the
    branch sheet checks (empty: none). candidate: (family, size), one of the
    candidates, to fit instead of the one the held-out errors choose (for a
    choice made on another measurement, e.g. the switching forces of `fit
    --report`); None: by the held-out errors.
    """

    spec: ModelSpec = field(default_factory=lambda: ModelSpec.default(bc="bonded"))
    sampling: SamplingOptions = field(default_factory=SamplingOptions)
    fit: FitOptions = field(default_factory=FitOptions)
    candidates: tuple[tuple[str, int], ...] = DEFAULT_CANDIDATES
    holdout_fraction: float = 0.2
    seed: int = 0
    force_rms_goal: float = 0.01
    force_max_goal: float = 0.03
    check_eps: tuple[float, ...] = (0.06, 0.08, 0.1)
    candidate: tuple[str, int] | None = None

    def __post_init__(self):
        if self.spec.bc != "bonded":
            raise ValueError(f"the force law needs bonded BCs, got spec.bc = {self.spec.bc!r}")
        if not self.candidates:
            raise ValueError("candidates must not be empty")
        for family, size in self.candidates:
            if family not in FAMILIES or not (isinstance(size, int) and size >= 1):
                raise ValueError(f"candidate ({family!r}, {size!r}) must be (one of {FAMILIES}, int >= 1)")
        if not 0 < self.holdout_fraction < 1:
            raise ValueError(f"holdout_fraction must lie in (0, 1), got {self.holdout_fraction}")
        if not (0 < self.force_rms_goal <= self.force_max_goal):
            raise ValueError(f"need 0 < force_rms_goal <= force_max_goal, got "
                             f"{self.force_rms_goal}, {self.force_max_goal}")
        if self.candidate is not None and tuple(self.candidate) not in self.candidates:
            raise ValueError(f"candidate {self.candidate!r} is not one of the candidates {self.candidates}")
        if any(not 0 < e <= self.sampling.eps_max for e in self.check_eps):
            raise ValueError(f"check_eps must lie in (0, sampling.eps_max], got {self.check_eps}")


def choose(records: list[CVRecord], rms_goal: float, max_goal: float) -> tuple[CVRecord, bool]:
    """The candidate picked by measurement (module docstring) and whether it meets the goal."""
    meets = [r for r in records if max(r.force_rms) <= rms_goal and max(r.force_max) <= max_goal]
    if meets:
        return min(meets, key=lambda r: r.us_scalar), True
    return min(records, key=lambda r: max(max(r.force_rms) / rms_goal, max(r.force_max) / max_goal)), False


ROBOT_DESIGN = ASSETS_DIR / "robot_design"


def design_by_name(name: str, spec: ModelSpec) -> Design:
    """The named designs the CLI knows: "baseline" (the un-nudged lattice of
    spec) and "robot" (the shipped `assets/robot_design`, made by
    `python -m fe_surrogate design`)."""
    if name == "baseline":
        return baseline_design(spec)
    if name == "robot":
        if not ROBOT_DESIGN.with_suffix(".json").exists():
            raise FileNotFoundError(f"no robot design at {ROBOT_DESIGN}.json: build it with "
                                    "`python -m fe_surrogate design`")
        return load_design(ROBOT_DESIGN)
    raise ValueError(f"unknown design {name!r}: 'baseline' or 'robot', or pass a Design")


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
    records = cross_validate(samples, options.candidates, holdout_fraction=options.holdout_fraction,
                             seed=options.seed, options=fit_base, verbose=False)
    table = format_cv_table(records)
    log(table)
    best, meets = choose(records, options.force_rms_goal, options.force_max_goal)
    command = BUILD_COMMAND.format(name=name)
    if options.candidate is not None:
        family, size = options.candidate
        log(f"held-out errors choose {best.family} size {best.size}; fitting the given candidate {family} {size}")
        best = next(r for r in records if (r.family, int(r.size)) == (family, int(size)))
        meets = max(best.force_rms) <= options.force_rms_goal and max(best.force_max) <= options.force_max_goal
        command += f" --candidate {family}:{size}"
    log(f"chosen: {best.family} size {best.size} (held-out force RMS {max(best.force_rms):.2%}, "
        f"max {max(best.force_max):.2%} of the force scale; goal {options.force_rms_goal:.0%} / "
        f"{options.force_max_goal:.0%}: {'met' if meets else 'NOT met'})")

    size = int(best.size)
    chosen = replace(fit_base, family=best.family,
                     **({"n_intervals": size} if best.family == "bspline3" else {"degree": size}))
    held_out = asdict(best)
    meta = samples.metadata
    law = fit(samples, chosen, metadata={
        "design": name, "design_record": design.name, "nudge": meta["design"]["nudge"], "material": meta["model"]["material"],
        "geometry": meta["model"]["geometry"], "fe_mesh": meta["model"]["mesh"], "bc": meta["bc"],
        "held_out_errors": held_out, "goal_met": meets, "sheet_checks": checks,
        "build_command": command, "format_version": FORMAT_VERSION})
    law.save(asset)
    summary = {"design": name, "asset": str(asset), "n_samples": len(samples),
               "n_stable": int(samples.stable.sum()), "sampling_seconds_this_run": t_sample,
               "task_seconds_per_sample": meta["diagnostics"]["task_seconds_per_sample"],
               "diagnostics": meta["diagnostics"], "sheet_checks": checks,
               "cv": [asdict(r) for r in records], "chosen": held_out, "goal_met": meets,
               "training_errors": law.metadata["fit"]["training_errors"],
               "wall_seconds": time.perf_counter() - t0}
    out.mkdir(parents=True, exist_ok=True)
    (out / "cv_table.txt").write_text(table + "\n")
    (out / "fit_summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False))
    log(f"wrote {asset} ({summary['wall_seconds']:.0f} s)")
    return summary
