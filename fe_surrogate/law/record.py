"""One design's record of the fit report: the law's errors against their goals and its evaluation cost.

``eval_us``: one state's w and gradient by the compiled kernel the simulator calls each physics
step (`fe_surrogate.law.kernel`, median, µs; ``eval_numpy_us``: the scalar numpy
`ForceLaw.evaluate`), timed over the states the validation evaluated the law at. The comparison
with a bare MuJoCo step lives with the robot: `python -m crawler bench` (``law_eval_us`` beside
``bare_step_us``, same run).
"""
from __future__ import annotations

import statistics
import time
import warnings

import numpy as np

from fe_surrogate.law.force_law import ForceLaw, OutOfDomainWarning
from fe_surrogate.law.validation_spec import GOALS, SWITCHING_KEYS, ReportOptions, failed_by_missing

# The measured keys of each design's record (relative errors, then µs).
REPORT_KEYS = ("force_rms_rel", "force_max_rel", "rest_state_rel_err", "rest_state_component_rel_err",
               "switch_force_rel_err", "switch_work_rel_err", "eval_us")
STEP_COMPARISON = ("law evaluation against a bare MuJoCo step: `python -m crawler bench` "
                   "(law_eval_us beside bare_step_us, measured in the same run)")


def eval_us(law: ForceLaw, points: np.ndarray, calls: int = 2000, repeats: int = 7) -> float:
    """Median over repeats of the time of one scalar ``law.evaluate`` (µs) over the states
    ``points`` (n, 3) in turn."""
    states = [tuple(float(v) for v in points[i % len(points)]) for i in range(calls)]
    times = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)
        for _ in range(repeats):
            t0 = time.perf_counter()
            for e, g, d in states:
                law.evaluate(e, g, d)
            times.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(times)


def compiled_eval_us(law: ForceLaw, points: np.ndarray, repeats: int = 7) -> float | None:
    """`fe_surrogate.law.kernel.kernel_eval_us` of the law's compiled kernel, the one the simulator
    calls every physics step, over the states ``points`` (n, 3); None if numba is not importable or
    the law is not bspline3."""
    try:  # numba takes about a second to import: only this timing needs it
        from fe_surrogate.law.kernel import kernel_eval_us, make_kernel
    except ImportError:
        return None
    if law.family != "bspline3":
        return None
    return kernel_eval_us(make_kernel(law), points, repeats=repeats)


def _held_out(law: ForceLaw) -> tuple[float | None, float | None]:
    h = law.metadata.get("held_out_errors") or {}
    try:
        return float(max(h["force_rms"])), float(max(h["force_max"]))
    except (KeyError, TypeError, ValueError):
        return None, None


def _k_fold(law: ForceLaw) -> dict | None:
    """The law's out-of-fold force errors (metadata of `fe_surrogate.law.pipeline.run_fit`), worst component; None if absent."""
    kf = law.metadata.get("k_fold_errors")
    if not kf:
        return None
    return {"k": kf["k"], "n": kf["n"], "force_rms_rel": max(kf["force_rms"]), "force_max_rel": max(kf["force_max"]),
            "n_above": kf["n_above"], "threshold": kf["threshold"], "worst": kf["worst"]}


def design_record(law: ForceLaw, cmp: dict, fe: dict, curves: dict, options: ReportOptions = ReportOptions()) -> dict:
    """One design's report record from its comparison ``cmp`` (`fe_surrogate.law.validation_local.compare`
    or `fe_surrogate.law.validation_global.compare_global`): REPORT_KEYS, the goals, pass/fail of
    each, the compared values, ``fe`` (what the FE side was) and ``curves`` (for the figure, kept
    under "_curves")."""
    rms, mx = _held_out(law)
    pts = cmp.get("_law_points") or [tuple(0.5 * (np.array(law.domain.lo) + np.array(law.domain.hi)))]
    numpy_us = eval_us(law, np.array(pts), options.eval_calls, options.repeats)
    compiled_us = compiled_eval_us(law, np.array(pts), repeats=options.repeats)
    e_us = numpy_us if compiled_us is None else compiled_us  # what the simulator calls per physics step
    values = {"force_rms_rel": rms, "force_max_rel": mx, **{k: cmp[k] for k in SWITCHING_KEYS}, "eval_us": e_us}
    passed = {k: (None if values[k] is None else bool(values[k] <= g)) for k, g in GOALS.items()}
    for k in failed_by_missing(cmp):
        if passed[k]:
            passed[k] = False  # a state FE has and the law does not
    missing = [k for k in GOALS if values[k] is None]
    passed_all = bool(all(v for k, v in passed.items() if k in GOALS) and not missing)
    return {**values, "goals": dict(GOALS), "passed": passed, "all_goals_met": passed_all,
            "not_computed": missing,
            "step_comparison": STEP_COMPARISON,
            "rest_state_rel_err_by_component": cmp.get("rest_state_rel_err_by_component"),
            "eval_kind": "compiled kernel (numba)" if compiled_us is not None else "numpy scalar ForceLaw.evaluate",
            "eval_numpy_us": numpy_us,
            "k_fold": _k_fold(law),
            "compared": {k: v for k, v in cmp.items() if not k.startswith("_") and not k.endswith("_curve")},
            "fe": fe,
            "law": {"design": law.metadata.get("design"), "family": law.family,
                    "domain_lo": list(law.domain.lo), "domain_hi": list(law.domain.hi),
                    "fe_mesh_dofs": law.metadata.get("fe_mesh", {}).get("dofs")},
            "_curves": curves}
