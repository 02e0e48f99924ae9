"""The baseline force law against FE global switching (`python -m fe_surrogate fit --report DIR`).

The baseline lattice drives the robot's global gait: one glide moves between
two compressions eps_low (below B1, unbuckled) and eps_high (past B1, on the
sheared branch), shear and hole free (F_s = F_n = 0). Its law is validated
where it is used, against the FE record of `fe_surrogate.studies.global_switching`
(shipped as ``assets/fe/global_switching/global_switching.json``, written by
``python -m fe_surrogate global``), from the law alone:

1. rest states (dw/dgamma = dw/ddelta_bar = 0, `fe_surrogate.law.switching_law.law_state`): the
   unbuckled state's delta_bar at eps_low; the sheared state's gamma at
   eps_high and at the record's ``rest_eps`` (continued in eps from eps_high
   down to the law's B1, `fe_surrogate.law.switching_law.law_eps_curve`), and its delta_bar at
   eps_high;
2. the switching point B1, where the unbuckled state (gamma = 0 by the mirror
   symmetry) loses stability: its strain eps_B1 (bisected to ``b1_tol``) and
   the compressive force there, sigma_B1 = F_a/(mu L) = (dw/deps) L/H
   (> 0 resisting compression);
3. per state and component (`validation_spec.component_errors`): gamma, delta_bar and the
   compressive force sigma = F_a/(mu L) of the unbuckled state at eps_low and of the sheared
   states: ``rest_state_component_rel_err`` (the worst, a goal beside ``rest_state_rel_err``),
   ``rest_state_rel_err_by_component``, ``rest_state_errors_by_state``;
4. with ``ref["rest_reference"]`` (the baseline's direct-FE record of local switching at its
   eps_active, `fe_surrogate.law.validation_local.fe_reference`, shipped as
   ``assets/fe/baseline_switching/baseline_fe_reference.json``): the symmetric rest states (EP1, the
   squashed-hole state of the isolated branch, gamma = 0 by the mirror symmetry) at its strains,
   in the rows and per component (`fe_surrogate.law.validation_local.compare_rest_curve`): the
   global gait never visits them, a local gait on the baseline rests in EP1;
5. the work of the compressive force from eps_low to eps_high, w_high - w_low
   (= W/(mu L^2) per unit depth; the path is reversible, so the return gives it
   back and there is no second way to compare).

A cubic spline cannot hold the quartic term of the pitchfork at B1 (w ~ a
gamma^2/2 + b gamma^4/4 near gamma = 0): its curvature there is biased by about
-b h^2/2 for shear-knot spacing h, so the law's B1 comes early, by second order
in h (`tests/test_law_global.py`); the baseline's fit is chosen with this
comparison (`fe_surrogate.law.pipeline.switching_reference`), which asks for fine shear knots.

`compare_global` returns the rows and errors in the shape of
`fe_surrogate.law.validation_local.compare` (``rest_state_rel_err``, ``switch_force_rel_err``: B1's
strain and force, ``switch_work_rel_err``), so the report's record, goals and
tables are the same for both validations.
"""
from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw, OutOfDomainWarning
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.studies.global_switching import FORMAT
from fe_surrogate.studies.figures import plt, save_figure
from fe_surrogate.law import equilibrium as eq
from fe_surrogate.law.equilibrium import LawPoint
from fe_surrogate.law.record import design_record
from fe_surrogate.law.switching_law import MAX_JUMP, root_tol, law_eps_curve, law_state
from fe_surrogate.law.validation_local import compare_rest_curve
from fe_surrogate.law.validation_spec import ReportOptions, rel_err, rest_state_entry, summarise_errors

REFERENCE = ASSETS_DIR / "fe" / "global_switching" / "global_switching.json"
_MODEL_KEYS = (("mesh", "options"), ("material", "mu_MPa"), ("material", "nu"), ("geometry",))


def load_global_reference(path: str | Path, model: dict) -> dict:
    """The FE global-switching record at ``path``, checked to be of the FE ``model`` (a law's or its
    samples' metadata["model"]: mesh, material, geometry) under bonded BCs. ValueError with the
    reason for an unreadable, foreign or mismatched file."""
    path = Path(path)
    try:
        ref = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read the FE global-switching record {path}: {exc}") from None
    if not isinstance(ref, dict) or ref.get("format") != FORMAT:
        raise ValueError(f"{path} is not an FE global-switching record (format {FORMAT!r}); "
                         "write one with `python -m fe_surrogate global --out DIR`")
    missing = [k for k in ("eps_low", "eps_high", "eps_B1", "sigma_B1", "states", "sheared_curve", "work_bar",
                           "model", "width_mm", "height_mm") if k not in ref]
    if missing:
        raise ValueError(f"{path}: the FE global-switching record lacks {missing} (rerun `python -m fe_surrogate "
                         "global` to rewrite it)")
    for keys in _MODEL_KEYS:
        a, b = ref["model"], model
        for k in keys:
            a, b = (a or {}).get(k), (b or {}).get(k)
        if a != b:
            raise ValueError(f"{path}: the FE record's {'.'.join(keys)} = {a} differs from the law's model ({b}): "
                             "it is of another FE model")
    if ref["model"].get("bc") != "bonded":
        raise ValueError(f"{path}: global switching must be under bonded BCs, got {ref['model'].get('bc')!r}")
    return ref


def with_rest_reference(ref: dict, rest: dict | None) -> dict:
    """The FE global-switching record `ref` (`load_global_reference`) with `rest`, the direct-FE record of the
    design's symmetric rest states (None: there is none), as "rest_reference", where `compare_global` (step 4
    of the module docstring) and `fe_summary` read it."""
    return {**ref, "rest_reference": rest}


def law_b1(law: ForceLaw, low: LawPoint, eps_high: float, step: float,
           tol: float = 1e-7) -> tuple[list[LawPoint], LawPoint | None]:
    """The law's B1: the first eps in (low.eps, eps_high] where the unbuckled rest state continued
    from ``low`` (in eps steps of ``step``) loses force stability, bisected to ``tol`` in eps.
    Returns the continued stable states and the last stable state at B1 (None if the state stays
    stable up to eps_high)."""
    curve = law_eps_curve(law, low, low.eps, eps_high, step)
    stable = curve[-1]
    if stable.eps >= eps_high - 1e-12:
        return curve, None
    unstable = min(stable.eps + step, eps_high)
    x = np.array([stable.gamma, stable.delta_bar])
    eps_b1, x_b1, _ = eq.stability_boundary(law, stable.eps, x, unstable, x, eps_tol=tol, tol=root_tol(law),
                                            max_jump=MAX_JUMP, same_branch=0.1)
    return curve, eq.law_point(law, eps_b1, x_b1)


def compare_global(law: ForceLaw, ref: dict, options: ReportOptions = ReportOptions()) -> dict:
    """Law against the FE global-switching record (module docstring): the rows and errors of
    `fe_surrogate.law.validation_local.compare`, the law's states and curves (for the figure), and "_law_points" (the
    states the law was evaluated at, for its timing)."""
    geo = LatticeGeometry(**law.metadata["geometry"])
    sigma_scale = geo.width / geo.height  # dw/deps -> F_a / (mu L)
    st, eps_low, eps_high = ref["states"], float(ref["eps_low"]), float(ref["eps_high"])
    out: dict = {"rest_states": [], "switch_forces": [], "switch_work": [], "law_errors": [], "law_states": {}}
    low = high = b1 = None
    unbuckled: list[LawPoint] = []
    curve: list[LawPoint] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)  # flagged in the records instead
        try:
            low = law_state(law, eps_low, (0.0, st["low"]["delta_bar"]))
            if not low.force_stable:
                raise RuntimeError(f"the law's unbuckled state at eps = {eps_low:g} is unstable")
            unbuckled, b1 = law_b1(law, low, eps_high, options.law_eps_step)
            if b1 is None:
                raise RuntimeError(f"the law's unbuckled state stays stable up to eps = {eps_high:g}: no B1")
        except RuntimeError as exc:
            out["law_errors"].append(f"unbuckled state and B1: {exc}")
        try:
            high = law_state(law, eps_high, (st["high"]["gamma"], st["high"]["delta_bar"]))
            if not high.force_stable:
                raise RuntimeError(f"the law's sheared state at eps = {eps_high:g} is unstable")
            rest_eps = [float(c["eps"]) for c in ref["sheared_curve"]]
            curve = law_eps_curve(law, high, law.domain.lo[0] if b1 is None else b1.eps, eps_high,
                                  options.law_eps_step, include=rest_eps)
        except RuntimeError as exc:
            high = None
            out["law_errors"].append(f"sheared state: {exc}")
    by_eps = {round(p.eps, 9): p for p in curve}

    def row(state, eps, key, fe, p):
        law_value = None if p is None else float(getattr(p, key))
        out["rest_states"].append({"state": state, "eps": eps, "compared": key, "fe": fe, "law": law_value,
                                   "rel_err": rel_err(law_value, fe),
                                   "law_path_outside_domain": None if p is None else bool(p.outside)})

    row("unbuckled", eps_low, "delta_bar", st["low"]["delta_bar"], low)
    for c in ref["sheared_curve"]:
        row("sheared", float(c["eps"]), "gamma", c["gamma"], by_eps.get(round(float(c["eps"]), 9)))
    row("sheared", eps_high, "gamma", st["high"]["gamma"], high)
    row("sheared", eps_high, "delta_bar", st["high"]["delta_bar"], high)
    sigma_b1 = None if b1 is None else float(law.evaluate(b1.eps, b1.gamma, b1.delta_bar).dw_deps) * sigma_scale
    for quantity, fe, value in (("eps_B1", ref["eps_B1"], None if b1 is None else b1.eps),
                                ("sigma_B1 = F_a/(mu L)", ref["sigma_B1"], sigma_b1)):
        out["switch_forces"].append({"state": "B1", "quantity": quantity, "fe_F_bar": fe, "law_F_bar": value,
                                     "rel_err": rel_err(value, fe)})
    work = None if low is None or high is None else high.w - low.w
    out["switch_work"].append({"way": f"loading eps {eps_low:g} -> {eps_high:g}", "fe_W_bar": ref["work_bar"]["total"],
                               "law_W_bar": work, "rel_err": rel_err(work, ref["work_bar"]["total"])})
    for name, p in (("low", low), ("B1", b1), ("high", high)):
        out["law_states"][name] = None if p is None else {"eps": p.eps, "gamma": p.gamma, "delta_bar": p.delta_bar,
                                                          "w": p.w, "outside": p.outside}
    unbuckled = unbuckled + ([b1] if b1 is not None else [])
    out["_law_curves"] = {name: {"eps": [p.eps for p in c], "gamma": [p.gamma for p in c],
                                 "delta_bar": [p.delta_bar for p in c],
                                 "sigma": [float(law.evaluate(p.eps, p.gamma, p.delta_bar).dw_deps) * sigma_scale
                                           for p in c]}
                          for name, c in (("unbuckled", unbuckled), ("sheared", curve))}
    out["_law_points"] = [(p.eps, p.gamma, p.delta_bar) for p in unbuckled + curve]
    fe_states = ([("unbuckled", eps_low, st["low"], low)]
                 + [("sheared", float(c["eps"]), c, by_eps.get(round(float(c["eps"]), 9))) for c in ref["sheared_curve"]]
                 + [("sheared", eps_high, st["high"], high)])
    entries = [rest_state_entry(law, name, eps, s, None if p is None else (p.gamma, p.delta_bar))
               for name, eps, s, p in fe_states]
    if ref.get("rest_reference") is not None:  # the symmetric rest states (EP1) of direct FE (module docstring)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OutOfDomainWarning)  # flagged in the rows
            compare_rest_curve(law, ref["rest_reference"], "symmetric", options, out, entries)
    out["missing"] = [f"{r['state']} {r['compared']} at eps = {r['eps']:g}" for r in out["rest_states"]
                      if r["rel_err"] is None]
    summarise_errors(out, entries)
    return out


def fe_summary(ref: dict, path: Path) -> dict:
    """What the report says of the FE side: the record's file, mesh, compressions and B1."""
    return {"validation": "global switching", "file": str(path), "dofs": ref["model"]["mesh"]["dofs"],
            "eps_low": ref["eps_low"], "eps_high": ref["eps_high"], "eps_B1": ref["eps_B1"],
            "sigma_B1": ref["sigma_B1"], "states": ref["states"], "sheared_curve": ref["sheared_curve"],
            "work_bar": ref["work_bar"], "reversible": ref.get("reversible"),
            "command": "python -m fe_surrogate global --out DIR",
            "rest_reference": None if ref.get("rest_reference") is None else {
                k: ref["rest_reference"][k] for k in ("eps_active", "dofs", "half_angle_deg", "symmetric_samples")}}


def global_record(law: ForceLaw, ref: dict, path: Path, options: ReportOptions = ReportOptions()) -> dict:
    """The report record of a design validated by global switching (`fe_surrogate.law.record.design_record`)."""
    cmp = compare_global(law, ref, options)
    return design_record(law, cmp, fe_summary(ref, path), {"fe": ref, "law": cmp["_law_curves"]}, options)


def global_figure(path: Path, name: str, record: dict) -> Path:
    """Law (black) against FE (blue squares) along the global switch: gamma(eps) and delta_bar(eps)
    of the rest states, and the compressive force sigma = F_a/(mu L)."""
    fe, law = record["_curves"]["fe"], record["_curves"]["law"]
    fe_points = [{**fe["states"]["low"]}, *fe["sheared_curve"], {**fe["states"]["high"]},
                 {"eps": fe["eps_B1"], "gamma": 0.0, "sigma": fe["sigma_B1"], "delta_bar": None}]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for ax, key, label in ((axes[0], "gamma", r"$\gamma$"), (axes[1], "delta_bar", r"$\bar\delta = \delta/(2r)$"),
                           (axes[2], "sigma", r"$\sigma = F_a/(\mu L)$")):
        for kind, style in (("unbuckled", "k--"), ("sheared", "k:")):
            c = law.get(kind, {})
            ax.plot(c.get("eps", []), c.get(key, []), style, lw=1.6, label=f"law, {kind}")
        pts = [(p["eps"], p[key]) for p in fe_points if p.get(key) is not None]
        ax.plot(*zip(*pts), "bs", ms=5, label="FE (global switching)")
        b1 = (record["compared"].get("law_states") or {}).get("B1")
        if b1 is not None and key != "sigma":
            ax.plot(b1["eps"], b1[key], "kx", ms=7, label="law B1")
        ax.axvline(fe["eps_B1"], color="0.6", lw=0.6)
        ax.set_xlabel(r"$\varepsilon = u_a/H$")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return save_figure(fig, path, f"{name}: force law against FE global switching (bonded, shear and hole free, "
                       f"{record['fe']['dofs']} DOFs), eps {fe['eps_low']:g} -> {fe['eps_high']:g}")
