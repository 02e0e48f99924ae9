"""A fitted law against direct FE by its local switching (`python -m fe_surrogate fit --report DIR`).

From the law alone (equilibria of the reduced potential w(eps, gamma, delta_bar),
`fe_surrogate.law.switching_law`) and from direct FE on the law's own mesh (the
model and design named in the law's metadata, `bonded` BCs, the spread pair
of the sampling's half angle), at fixed compression eps:

1. rest states (F_s = F_n = 0, shear and opening free): the sheared state's
   gamma(eps) and the symmetric state's delta_bar(eps) at ``eps_samples``
   (law: Newton on (dw/dgamma, dw/ddelta_bar) = 0 with the exact Hessian
   `ForceLaw.hessian`, continued in eps; FE: continuation in u_a from ES1 and
   EP1 with the opening load F_n = 0 and free shear);
2. the active-nudging path at ``eps_active`` (the robot's compression): F_n
   against delta with gamma relaxed (F_s = 0). Law: pseudo-arclength
   continuation of dw/dgamma = 0 in the (gamma, delta_bar) plane from the law's
   EP1 and ES1. FE: `fe_surrogate.studies.active.trace_active` for a mirror-symmetric
   design, the design's switching check (`fe_surrogate.studies.design`) for a biased
   one. Named states as there: EP1 (symmetric rest), NB1 (forward switching
   force: where EP1's path loses force-control stability), ES1 (sheared rest),
   NLP1 (return switching force: the limit point met reducing F_n from ES1),
   ES0 / EP0 (where the snaps land);
3. the work of one switch each way along the equilibrium path from EP1 to
   ES1 (F_s = 0): forward, the positive work of F_n (int max(F_n d delta, 0));
   return (ES1 to EP1), the positive work the other way, int max(-F_n d delta,
   0); forward - return = E(ES1) - E(EP1).

`compare` gives the rows and the errors ``rest_state_rel_err`` (max over the
compared rest states of |gamma_law - gamma_FE| / |gamma_FE| for sheared states,
|delta_bar_law - delta_bar_FE| / |delta_bar_FE| for symmetric ones),
``rest_state_component_rel_err`` (every component of every compared rest state: gamma,
delta_bar and the compressive force sigma = F_a/(mu L), `validation_spec.component_errors`;
the worst per component in ``rest_state_rel_err_by_component``, per state in
``rest_state_errors_by_state`` with the law's shear and hole forces at FE's state,
`validation_spec.law_residual`), ``switch_force_rel_err`` (NB1, NLP1) and
``switch_work_rel_err`` (both ways).

Units: forces F_bar = F_n / (mu L) (F_n per unit depth, N/mm; positive opens
the hole), works W_bar = W / (mu L^2) (W per unit depth, N = J/m), gamma = u_s/H,
delta_bar = delta/(2r), eps = u_a/H.
"""
from __future__ import annotations

import json
import time
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from fe_surrogate.continuation.arclength import start_point
from fe_surrogate.continuation.problem import resolve
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.force_law import ForceLaw, OutOfDomainWarning
from fe_surrogate.law.record import design_record
from fe_surrogate.law.switching_law import law_eps_curve, law_state, law_switching, positive_work
from fe_surrogate.law.validation_spec import ReportOptions, rel_err, rest_state_entry, summarise_errors
from fe_surrogate.numerics.jsonio import json_default, write_json
from fe_surrogate.studies.active import ActiveOptions, restrict, symmetric_state, trace_active
from fe_surrogate.studies.design import Design, DesignOptions, _natural_path, _rest_state, _switching
from fe_surrogate.studies.figures import plot_branches, plt, save_figure
from fe_surrogate.studies.landscape import Tracer

Log = Callable[[str], None]


def _land_free(tracer: Tracer, load_bc, u: np.ndarray, u_a: float):
    """(problem, q) of the state near u at compression u_a with F_n = 0 and free shear (Newton)."""
    model = tracer.model
    problem = model.problem("u_a", LatticeState({"u_a": u_a}, {"F_n": 0.0}), bc=load_bc)
    q = restrict(load_bc, u, {"u_a": u_a})
    opts = tracer.options_for()
    return problem, start_point(resolve(problem, opts.theta), q, u_a, opts).x


def _fe_rest_curve(tracer: Tracer, load_bc, u: np.ndarray, eps0: float, eps_values: Sequence[float]) -> dict:
    """Continuation in u_a (F_n = 0, free shear) from the state near u at eps0, both ways over
    eps_values; columns (eps, gamma, delta_bar, stable) sorted by eps, and the target hits."""
    model = tracer.model
    H, two_r = model.height, 2 * model.spec.geometry.r
    problem, q = _land_free(tracer, load_bc, u, eps0 * H)
    targets = tuple(e * H for e in eps_values)
    lo, hi = min(eps_values + (eps0,)) * H, max(eps_values + (eps0,)) * H
    rows, hits = [], {}
    for ds in (tracer.options.ds, -tracer.options.ds):
        if (ds > 0 and hi <= eps0 * H) or (ds < 0 and lo >= eps0 * H):
            continue
        b = tracer.trace(f"rest state from eps = {eps0:g} ({'up' if ds > 0 else 'down'})", problem, q, eps0 * H,
                         tracer.options_for(ds=ds, lam_min=lo, lam_max=hi, targets=targets))
        m = b.monitor
        rows += [(m["eps"][k], m["gamma"][k], m["delta"][k] / two_r, b.n_negative[k] == 0) for k in range(len(b))]
        for p in b.points("target"):
            e = round(p.lam / H, 9)
            if e not in hits:
                hits[e] = {"eps": float(p.lam / H), "gamma": float(m["gamma"][p.index]),
                           "delta_bar": float(m["delta"][p.index] / two_r), "sigma": float(m["sigma"][p.index]),
                           "stable": bool(b.n_negative[p.index] == 0)}
    rows.sort(key=lambda r: r[0])
    e, g, d, st = (np.array(c) for c in zip(*rows))
    r = problem.readouts(q, eps0 * H)
    at_eps0 = {"gamma": float(r["gamma"]), "delta_bar": float(r["delta"] / two_r), "sigma": float(r["sigma"]),
               "energy": float(r["energy"])}
    return {"eps": e, "gamma": g, "delta_bar": d, "stable": st.astype(bool), "samples": hits, "at_eps0": at_eps0}


def _state_rec(gamma, delta_mm, F_n, two_r, mu_L) -> dict:
    return {"gamma": float(gamma), "delta_bar": float(delta_mm / two_r), "F_bar": float(F_n / mu_L)}


def _fe_switching_symmetric(tracer: Tracer, eps: float, half_angle: float, options: ReportOptions) -> tuple:
    """Named states, the path EP1 -> ES1 (F_bar, delta_bar) and the rest fields of a mirror-symmetric design."""
    model = tracer.model
    mu_L, two_r = model.spec.material.mu * model.width, 2 * model.spec.geometry.r
    aopts = ActiveOptions(eps=eps, openings=("spread",), half_angle_deg=half_angle, ds=options.ds,
                          ds_max=options.ds_max, newton_rtol=options.newton_rtol, max_steps=options.max_steps,
                          authority_gamma=0.0)
    path = trace_active(tracer, symmetric_state(tracer), "spread", aopts)
    st = path.states
    named = {k: _state_rec(s.gamma, s.delta, s.F_n, two_r, mu_L) for k, s in st.items()
             if k in ("EP1", "NB1", "ES0", "ES1", "NLP1", "EP0")}
    up, sh = path.columns["symmetric_up"], path.columns["sheared"]
    a, b = up["s"] <= st["NB1"].s, sh["s"] <= st["ES1"].s
    d = np.concatenate([up["delta"][a], [st["NB1"].delta], sh["delta"][b], [st["ES1"].delta]]) / two_r
    f = np.concatenate([up["F_n"][a], [st["NB1"].F_n], sh["F_n"][b], [0.0]]) / mu_L
    curves = {"symmetric_up": up, "symmetric_down": path.columns["symmetric_down"], "sheared": sh}
    return named, (d, f), {"EP1": st["EP1"].u, "ES1": st["ES1"].u}, curves


def _fe_switching_biased(tracer: Tracer, eps: float, half_angle: float, options: ReportOptions) -> tuple:
    """As `_fe_switching_symmetric` for a biased design, by the design's switching check."""
    model = tracer.model
    mu_L, two_r = model.spec.material.mu * model.width, 2 * model.spec.geometry.r
    dopts = DesignOptions(eps_rest=eps, eps_max=eps + 0.005, half_angle_deg=half_angle, ds=options.ds,
                          ds_max=options.ds_max, newton_rtol=options.newton_rtol, max_steps=options.max_steps)
    natural, _, problem = _natural_path(tracer, dopts)
    x, lam, rest = _rest_state(natural, problem, dopts, model)
    rec, cols, states = _switching(tracer, x, lam, problem, dopts)
    fc = rec["force_control"]
    if not fc.get("switches_and_returns"):
        raise RuntimeError(f"the FE switching check at eps = {eps:g} did not switch and return: {fc}")
    named = {"EP1": _state_rec(rec["EP1"]["gamma"], rec["delta_EP1_mm"], 0.0, two_r, mu_L)}
    for k in ("NB1", "ES0", "ES1", "NLP1", "EP0"):
        named[k] = _state_rec(fc[k]["gamma"], fc[k]["delta_mm"], fc[k]["F_bar"] * mu_L, two_r, mu_L)
    c = cols["up"]
    F, d = c["F_n"], c["delta"]
    es1 = fc["ES1"]
    ks = [k for k in range(len(F) - 1) if F[k] * F[k + 1] <= 0 and F[k] != F[k + 1] and c["stable"][k]]
    k = min(ks, key=lambda k: abs(d[k] - F[k] * (d[k + 1] - d[k]) / (F[k + 1] - F[k]) - es1["delta_mm"]))
    path = (np.append(d[:k + 1], es1["delta_mm"]) / two_r, np.append(F[:k + 1], 0.0) / mu_L)
    return named, path, {"EP1": states["EP1"], "ES1": states["ES1"]}, {"up": c}


def _tracer(design: Design, spec: ModelSpec, eps_active: float, options: ReportOptions, log: Log) -> Tracer:
    """The tracer of the comparison on the design's model: the active study's settings for a
    mirror-symmetric design, the design check's for a biased one."""
    if design.is_mirror_symmetric():
        lopts = ActiveOptions(eps=eps_active, newton_rtol=options.newton_rtol,
                              max_steps=options.max_steps).landscape_options()
    else:
        lopts = DesignOptions(eps_rest=eps_active, eps_max=eps_active + 0.005, newton_rtol=options.newton_rtol,
                              max_steps=options.max_steps).landscape_options()
    return Tracer(design.model(spec), lopts, log)


def fe_symmetric_rest(design: Design, spec: ModelSpec, eps_active: float, eps_values: Sequence[float],
                      half_angle: float, options: ReportOptions = ReportOptions(), log: Log = lambda s: None) -> dict:
    """Direct FE of a mirror-symmetric design's symmetric rest states alone: EP1 at eps_active
    (`fe_surrogate.studies.active.symmetric_state`) with F_n = 0 and free shear, continued in eps over
    eps_values (`_fe_rest_curve`). The record has the keys of `fe_reference` that
    `compare_rest_curve` reads for the symmetric states (no switching: the baseline's sheared state
    is its natural one, and the return from it has no limit point in delta)."""
    if not design.is_mirror_symmetric():
        raise ValueError(f"design {design.name!r} is biased: its symmetric rest state is part of `fe_reference`")
    t0 = time.perf_counter()
    tracer = _tracer(design, spec, eps_active, options, log)
    problem, q, lam = symmetric_state(tracer)
    load_bc = tracer.model.boundary(opening="spread", opening_mode="load", half_angle_deg=half_angle)
    eps_values = tuple(sorted(set(float(e) for e in eps_values)))
    rest = _fe_rest_curve(tracer, load_bc, problem.displacement(q, lam), eps_active, eps_values)
    return {"eps_active": eps_active, "dofs": int(tracer.model.mesh.n_dofs), "half_angle_deg": half_angle,
            "mirror_symmetric": True, "states": {"EP1": {**rest["at_eps0"], "F_bar": 0.0}},
            "symmetric_samples": rest["samples"], "wall_time_s": time.perf_counter() - t0,
            "_curves": {"symmetric": rest}}


def fe_reference(design: Design, spec: ModelSpec, eps_active: float, eps_values: Sequence[float],
                 half_angle: float, options: ReportOptions = ReportOptions(), log: Log = lambda s: None) -> dict:
    """Direct FE of the comparison (module docstring) on the design's model with spec (bonded).

    Returns named states (gamma, delta_bar, F_bar), the rest-state curves and samples, the path
    EP1 -> ES1 (delta_bar, F_bar), its positive works W_bar both ways and E(ES1) - E(EP1) over
    mu L^2; arrays for the figure under "_curves".
    """
    t0 = time.perf_counter()
    tracer = _tracer(design, spec, eps_active, options, log)
    model = tracer.model
    mu_L, L, two_r = spec.material.mu * model.width, model.width, 2 * spec.geometry.r
    switching = _fe_switching_symmetric if design.is_mirror_symmetric() else _fe_switching_biased
    named, (d, f), seeds, curves = switching(tracer, eps_active, half_angle, options)
    load_bc = model.boundary(opening="spread", opening_mode="load", half_angle_deg=half_angle)
    eps_values = tuple(sorted(set(float(e) for e in eps_values)))
    rest = {k: _fe_rest_curve(tracer, load_bc, seeds[k], eps_active, eps_values) for k in ("EP1", "ES1")}
    for k in ("EP1", "ES1"):  # the rest states exactly at F_n = 0 (the landed states)
        named[k] = {**named[k], "gamma": rest[k]["at_eps0"]["gamma"],
                    "delta_bar": rest[k]["at_eps0"]["delta_bar"], "sigma": rest[k]["at_eps0"]["sigma"], "F_bar": 0.0}
    fwd, ret = positive_work(d, f)
    work_scale = two_r / L  # int F_bar d delta_bar -> W / (mu L^2)
    return {"eps_active": eps_active, "dofs": int(model.mesh.n_dofs), "half_angle_deg": half_angle,
            "mirror_symmetric": design.is_mirror_symmetric(), "states": named,
            "sheared_samples": rest["ES1"]["samples"], "symmetric_samples": rest["EP1"]["samples"],
            "work_bar": {"forward": fwd * work_scale, "return": ret * work_scale,
                         "energy_difference": (rest["ES1"]["at_eps0"]["energy"]
                                               - rest["EP1"]["at_eps0"]["energy"]) / (mu_L * L)},
            "wall_time_s": time.perf_counter() - t0,
            "_curves": {"path": {"delta_bar": d, "F_bar": f}, "sheared": rest["ES1"], "symmetric": rest["EP1"],
                        "active": curves}}



REST_CURVES = {"sheared": ("ES1", "gamma"), "symmetric": ("EP1", "delta_bar")}  # kind: (named state, compared)


def compare_rest_curve(law: ForceLaw, fe: dict, kind: str, options: ReportOptions, out: dict, by_state: list) -> None:
    """The law's rest states of ``kind`` ("sheared" or "symmetric", REST_CURVES) against FE's samples of
    them in the FE record ``fe`` of `fe_reference`: the law's state at eps_active from FE's named state,
    continued in eps over the samples' strains (stable samples inside the law's eps range). Appends the
    curve (``out[kind + "_curve"]``), one row per sample (``out["rest_states"]``, its named coordinate)
    and one entry per sample to ``by_state`` (`validation_spec.rest_state_entry`); a law-side failure to
    ``out["law_errors"]``; an FE state outside the law's validity domain (box and occupancy: no
    stable sample near it, the law claims nothing there) is not compared but named in
    ``out["fe_states_outside_domain"]``. Call with `OutOfDomainWarning` silenced (the rows flag it)."""
    name, key = REST_CURVES[kind]
    eps0, st, samples = fe["eps_active"], fe["states"], fe[f"{kind}_samples"]
    lo, hi = law.domain.lo[0], law.domain.hi[0]
    try:
        seed = law_state(law, eps0, (st[name]["gamma"], st[name]["delta_bar"]))
        eps_list = [s["eps"] for s in samples.values() if s["stable"] and lo <= s["eps"] <= hi]
        curve = law_eps_curve(law, seed, max(lo, min(eps_list + [eps0]) - 0.01),
                              min(hi, max(eps_list + [eps0]) + 0.01), options.law_eps_step,
                              include=eps_list) if seed.force_stable else []
    except RuntimeError as exc:
        curve = []
        out["law_errors"].append(f"{kind} rest state: {exc}")
    out[f"{kind}_curve"] = {"eps": [p.eps for p in curve], "gamma": [p.gamma for p in curve],
                            "delta_bar": [p.delta_bar for p in curve]}
    by_eps = {round(p.eps, 9): p for p in curve}
    other = "delta_bar" if key == "gamma" else "gamma"
    for s in sorted(samples.values(), key=lambda s: s["eps"]):
        if not (s["stable"] and lo <= s["eps"] <= hi):
            continue
        if not law.domain.contains(np.array([[s["eps"], s["gamma"], s["delta_bar"]]]))[0]:
            out.setdefault("fe_states_outside_domain", []).append(f"{kind} at eps = {s['eps']:g}")
            continue  # where the law has no samples it claims nothing (its paths there are flagged)
        p = by_eps.get(round(s["eps"], 9))
        by_state.append(rest_state_entry(law, kind, s["eps"], s, None if p is None else (p.gamma, p.delta_bar)))
        out["rest_states"].append({
            "state": kind, "eps": s["eps"], "compared": key, "fe": s[key],
            "law": None if p is None else getattr(p, key), "fe_other": s[other],
            "law_other": None if p is None else getattr(p, other),
            "rel_err": None if p is None else rel_err(getattr(p, key), s[key]),
            "law_path_outside_domain": None if p is None else any(q.outside for q in curve if
                                                                   min(eps0, p.eps) <= q.eps <= max(eps0, p.eps))})


def compare(law: ForceLaw, fe: dict, options: ReportOptions = ReportOptions()) -> dict:
    """Law against the FE record of `fe_reference`: compared values and the FE errors (module docstring)."""
    geo = LatticeGeometry(**law.metadata["geometry"])
    f_to_F = geo.width / (2 * geo.r)  # dw/ddelta_bar -> F_n / (mu L)
    eps0, st = fe["eps_active"], fe["states"]
    out: dict = {"rest_states": [], "switch_forces": [], "switch_work": [], "law_errors": []}
    by_state = []  # every compared rest state, all its components (`component_errors`)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)  # flagged in the records instead
        try:
            sw = law_switching(law, eps0, (st["EP1"]["gamma"], st["EP1"]["delta_bar"]),
                               (st["ES1"]["gamma"], st["ES1"]["delta_bar"]), options)
        except RuntimeError as exc:
            sw = None
            out["law_errors"].append(f"active path: {exc}")
        for kind in ("sheared", "symmetric"):
            compare_rest_curve(law, fe, kind, options, out, by_state)
    if sw is not None:
        ls = sw["states"]
        for name, key in (("EP1", "delta_bar"), ("ES1", "gamma")):
            out["rest_states"].append({"state": name, "eps": eps0, "compared": key, "fe": st[name][key],
                                       "law": ls[name][key], "rel_err": rel_err(ls[name][key], st[name][key])})
            by_state.append(rest_state_entry(law, name, eps0, st[name], (ls[name]["gamma"], ls[name]["delta_bar"])))
        for name in ("NB1", "NLP1"):
            F = ls[name]["f"] * f_to_F
            out["switch_forces"].append({"state": name, "fe_F_bar": st[name]["F_bar"], "law_F_bar": F,
                                         "rel_err": rel_err(F, st[name]["F_bar"])})
        for way in ("forward", "return"):
            W = sw["work"][way]
            out["switch_work"].append({"way": way, "fe_W_bar": fe["work_bar"][way], "law_W_bar": W,
                                       "rel_err": rel_err(W, fe["work_bar"][way])})
        out["law_states"] = {k: (None if v is None else {**v, "F_bar": v["f"] * f_to_F}) for k, v in ls.items()}
        out["law_energy_difference_bar"] = sw["work"]["energy_difference"]
        out["law_path_outside_domain"] = sw["outside_domain"]
        out["_law_paths"] = {k: {**v, "F_bar": v["f"] * f_to_F} for k, v in sw["paths"].items()}
        out["_law_points"] = [(eps0, g, d) for c in sw["paths"].values() for g, d in zip(c["gamma"], c["delta_bar"])]
    out["missing"] = [f"{r['state']} at eps = {r['eps']:g}" for r in out["rest_states"] if r["rel_err"] is None]
    summarise_errors(out, by_state)
    return out



def local_record(law: ForceLaw, fe: dict, options: ReportOptions = ReportOptions()) -> dict:
    """The record of a design validated by its local (bellow) switching against the FE record of
    `fe_reference`."""
    cmp = compare(law, fe, options)
    curves = {"fe": fe["_curves"], "law": cmp.get("_law_paths", {}),
              "law_rest": {k: cmp[k] for k in ("sheared_curve", "symmetric_curve") if k in cmp}}
    summary = {"validation": "local switching", **{k: v for k, v in fe.items() if not k.startswith("_")}}
    return design_record(law, cmp, summary, curves, options)


def paths_figure(path: Path, name: str, record: dict) -> Path:
    """Law (black) against FE (colour: stable blue, unstable dashed orange): gamma(eps) of the
    sheared state, delta_bar(eps) of the symmetric state, F_n/(mu L) against delta_bar at eps_active."""
    fe, law = record["_curves"]["fe"], record["_curves"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4))
    for ax, kind, key, label in ((axes[0], "sheared", "gamma", r"$\gamma$ (sheared state)"),
                                 (axes[1], "symmetric", "delta_bar", r"$\bar\delta$ (symmetric state)")):
        plot_branches(ax, {f"FE {kind}": fe[kind]}, "eps", key)
        c = law["law_rest"].get(f"{kind}_curve", {})
        ax.plot(c.get("eps", []), c.get(key, []), "k:", lw=1.6, label="law")
        for r in record["compared"]["rest_states"]:
            if r["state"] == kind:
                ax.plot(r["eps"], r["fe"], "bs", ms=4)
                if r["law"] is not None:
                    ax.plot(r["eps"], r["law"], "kx", ms=6)
        ax.set_xlabel(r"$\varepsilon = u_a/H$")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    ax = axes[2]
    p = fe["path"]
    ax.plot(p["delta_bar"], p["F_bar"], color="#1f5fbf", lw=2.5, alpha=0.5, label="FE, EP1 -> ES1")
    for k, c in law["law"].items():
        ax.plot(c["delta_bar"], c["F_bar"], "k:", lw=1.4, label="law" if k == "from_EP1" else None)
    st = record["fe"]["states"]
    law_st = record["compared"].get("law_states", {})
    for n, s in st.items():
        ax.plot(s["delta_bar"], s["F_bar"], "bs", ms=4)
        ax.annotate(n, (s["delta_bar"], s["F_bar"]), xytext=(4, 4), textcoords="offset points", fontsize=8)
        if law_st.get(n):
            ax.plot(law_st[n]["delta_bar"], law_st[n]["F_bar"], "kx", ms=6)
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_xlabel(r"$\bar\delta = \delta/(2r)$")
    ax.set_ylabel(r"$F_n/(\mu L)$, $\gamma$ relaxed")
    ax.legend(fontsize=8)
    for a in axes:
        a.grid(alpha=0.3)
    return save_figure(fig, path, f"{name}: force law (black, x) against FE (blue squares), bonded, "
                       f"{record['fe']['dofs']} DOFs, eps = {record['fe']['eps_active']:g}")



def resolve_eps_active(design: Design, options: ReportOptions) -> float:
    """options.eps_active, else the design's rest compression, else `DesignOptions().eps_rest`."""
    if options.eps_active is not None:
        return options.eps_active
    return float((design.checks.get("rest") or {}).get("eps", DesignOptions().eps_rest))


def _as_arrays(value):
    """JSON lists of numbers back to arrays (the inverse of `json_default` for `fe_reference`)."""
    if isinstance(value, dict):
        return {k: _as_arrays(v) for k, v in value.items()}
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                  for v in value):
        return np.array(value, dtype=float)
    if isinstance(value, list):
        return [_as_arrays(v) for v in value]
    return value


def _reference_key(design: Design, spec: ModelSpec, **comparison) -> dict:
    """The JSON key an FE reference is stored under: the design, the mesh (spec) and the comparison's settings."""
    return json.loads(json.dumps({"design": design.describe(), "spec": asdict(spec), **comparison},
                                 default=json_default))


def load_fe_reference(path: Path, design: Design, spec: ModelSpec, log: Log, key: dict | None = None) -> dict | None:
    """An FE reference written by `fit --report` (``{"key", "fe"}``) if its key has `key`'s entries (default:
    this design on this mesh, whatever the comparison's settings), else None (logged; also for an
    unreadable file)."""
    try:
        cached = json.loads(Path(path).read_text())
        saved, fe = cached["key"], cached["fe"]
        want = key if key is not None else _reference_key(design, spec)
        same = {k: saved.get(k) for k in want} == want
    except (OSError, json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        log(f"ignoring the unreadable FE reference {path} ({exc})")
        return None
    if not same:
        log(f"ignoring the FE reference {path}: it is of another design or mesh, or of other comparison settings")
        return None
    return _as_arrays(fe)


def _cached_fe_reference(path: Path, design: Design, spec: ModelSpec, eps0: float, eps_values, half_angle: float,
                         options: ReportOptions, log: Log, shipped: Path | None = None,
                         symmetric_only: bool = False) -> dict:
    """`fe_reference` (`fe_symmetric_rest` with symmetric_only), reused from ``path``, else from
    ``shipped`` (copied to ``path``), when that file holds the same comparison (design, mesh, strains,
    pair, options, what is computed): refitting a law then costs no FE."""
    key = _reference_key(design, spec, eps_active=eps0, eps_values=list(eps_values), half_angle_deg=half_angle,
                         options=asdict(options), **({"symmetric_only": True} if symmetric_only else {}))
    path.parent.mkdir(parents=True, exist_ok=True)
    for source in (path, shipped):
        if source is not None and Path(source).exists():
            fe = load_fe_reference(Path(source), design, spec, log, key)
            if fe is not None:
                log(f"FE reference reused from {source}")
                if Path(source) != path:
                    path.write_text(Path(source).read_text())
                return fe
    compute = fe_symmetric_rest if symmetric_only else fe_reference
    fe = compute(design, spec, eps0, eps_values, half_angle, options, log)
    write_json(path, {"key": key, "fe": fe})
    return fe
