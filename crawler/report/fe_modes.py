"""FE quasi-static energy of each gait in each control mode, by each accounting rule (crawler.gaits.accounting).

From the shipped FE records (read with json/numpy; the FE code is never imported), at the robot scale
(W = w x LatticeParams.energy_scale, J; w = W / (mu L^2) per unit depth, L the FE lattice width):

* `local_displacement_rules`: the robot design's local cycle with the hole opening prescribed (a
  plate stroke): delta from EP1 to ES1 (stroke 1) and back (stroke 2) along the FE delta-controlled
  path, single-valued in delta, so nothing snaps and the path is retraced: A+ and A-, the areas where
  the bellow force is positive and negative, give positive_per_step = A+ + A-, per_phase = |A+ - A-|
  (= |W_ES1 - W_EP1|) and net = 0.
* `local_force_rules`: the same lattice with the bellow force prescribed (a pressure), pushed to a
  given force and released, pulled to a given force and released: the snaps at NB1 (to ES0) and NLP1
  (to EP0) at constant force; per phase push, release, pull, unpull. The FE path covers the sheared
  branch beyond ES0 up to its last point; the pull beyond NLP1 runs on the symmetric branch past EP0,
  which the FE path does not hold: it is taken linear through EP1 (F = 0) and EP0 (F = F_NLP1).
* `global_force_rules`: the same global switching with the compressive load prescribed (a force-controlled
  servo), from the FE load at eps_low to the FE load at a given eps_high and back, along the FE path (the
  record's `path`: every continuation row of the fundamental piece and the sheared branch): the lattice snaps
  at constant load wherever the FE load falls along the path (crawler.robot.load_control.load_cycle); with
  none, the cycle is the displacement-controlled one (positive_per_step = per_phase = w_high - w_low, net 0).
* `global_rules`: the baseline lattice's global switching with the compression prescribed (a position
  servo), from eps_low to a given eps_high and back; a reversible path (the record's `reversible`)
  gives positive_per_step = per_phase = w_high - w_low and net = 0, of which w_B1 - w_low is the one-off
  loading below B1. States between the record's sheared samples are interpolated: w by cubic Hermite
  with dw/deps = sigma (the record's compressive stress), gamma^2 linearly in eps (gamma^2 grows about
  linearly past a pitchfork; from the curvature of gamma^2 between the samples, the error at the
  equal-stride compression, 0.0004 below the 0.06 sample, is ~2e-4 in gamma).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from crawler.gaits.accounting import check_order
from crawler.robot.load_control import CompressionPath, load_cycle
from crawler.robot.params import LatticeParams

_SAMPLES = 20001  # points of the resampled FE path for the signed areas (piecewise linear, exact to ~1e-8)


def _area(x: np.ndarray, y: np.ndarray, a: float, b: float) -> tuple[float, float]:
    """(int max(y, 0) dx, int max(-y, 0) dx) from a to b (a < b) of the piecewise-linear y(x)."""
    xs = np.linspace(a, b, _SAMPLES)
    ys = np.interp(xs, x, y)
    dx = np.diff(xs)
    pos, neg = np.maximum(ys, 0.0), np.maximum(-ys, 0.0)
    return float(np.sum(0.5 * (pos[1:] + pos[:-1]) * dx)), float(np.sum(0.5 * (neg[1:] + neg[:-1]) * dx))


def _active_path(fe: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    path = fe["_curves"]["active"]["up"]
    x, y = np.asarray(path["delta"], dtype=float), np.asarray(path["F_n"], dtype=float)
    if x.size < 2 or np.any(np.diff(x) <= 0):
        raise ValueError("the FE active path is not single-valued in delta: no displacement-controlled cycle")
    return x, y


def _rules(phases: list[float], positive: float) -> dict[str, float]:
    rules = {"positive_per_step": positive, "per_phase": float(sum(max(p, 0.0) for p in phases)), "net": float(sum(phases))}
    check_order(rules)
    return rules


def _design(record: Mapping[str, Any]) -> tuple[Mapping[str, Any], float, float, float]:
    """(fe record, width L (mm), 2r (mm), mu (MPa)) of the robot design's FE reference."""
    spec = record["key"]["spec"]
    geometry = spec["geometry"]
    return record["fe"], (geometry["n_cols"] + 1) * geometry["a"], 2.0 * geometry["r"], spec["material"]["mu"]


def local_displacement_rules(record: Mapping[str, Any], lattice: LatticeParams) -> dict[str, Any]:
    """FE displacement-controlled local cycle of the robot design (ROBOT_SWITCHING record) at robot scale.

    Returns {"rules": {rule: J}, "phases_J": [stroke 1, stroke 2] net works (J), "A_plus_J", "A_minus_J",
    "stride_mm": |gamma_ES1 - gamma_EP1| H (mm)}.
    """
    fe, width, two_r, mu = _design(record)
    x, y = _active_path(fe)
    states = fe["states"]
    d0, d1 = states["EP1"]["delta_bar"] * two_r, states["ES1"]["delta_bar"] * two_r
    plus, minus = _area(x, y, d0, d1)
    joules = lattice.energy_scale / (mu * width**2)  # J per (N/mm x mm) of FE work per depth
    a_plus, a_minus = plus * joules, minus * joules
    phases = [a_plus - a_minus, a_minus - a_plus]
    return {"rules": _rules(phases, a_plus + a_minus), "phases_J": phases, "A_plus_J": a_plus, "A_minus_J": a_minus,
            "stride_mm": 1e3 * abs(states["ES1"]["gamma"] - states["EP1"]["gamma"]) * lattice.length}


def local_force_rules(record: Mapping[str, Any], lattice: LatticeParams, push_N: float, pull_N: float) -> dict[str, Any]:
    """FE force-controlled local cycle of the robot design pushed to push_N and pulled to -pull_N (N, robot).

    Returns {"rules": {rule: J}, "phases_J": {push, release, pull, unpull} net works (J), "stride_mm"}.

    Raises:
        ValueError: a force that does not switch (below F_NB1 or |F_NLP1|) or a push beyond the FE path.
    """
    fe, width, two_r, mu = _design(record)
    x, y = _active_path(fe)
    st = fe["states"]
    delta = {k: v["delta_bar"] * two_r for k, v in st.items()}  # mm
    force = {k: v["F_bar"] * mu * width for k, v in st.items()}  # N/mm of depth
    per_fe = 1e3 * lattice.scale * lattice.depth  # robot N per FE N/mm
    push, pull = push_N / per_fe, -pull_N / per_fe
    if not push > force["NB1"] or not pull < force["NLP1"]:
        raise ValueError(f"bellow forces push {push_N:.4g} N, pull {pull_N:.4g} N do not pass the FE switching forces "
                         f"{force['NB1'] * per_fe:.4g} N and {force['NLP1'] * per_fe:.4g} N")
    beyond = x > delta["ES0"]  # the sheared branch from ES0 (F = F_NB1) on, F rising with delta
    xs, ys = np.concatenate(([delta["ES0"]], x[beyond])), np.concatenate(([force["NB1"]], y[beyond]))
    if push > ys.max():
        raise ValueError(f"push {push_N:.4g} N exceeds the FE path's sheared branch (up to {ys.max() * per_fe:.4g} N)")
    top = int(np.argmax(ys >= push))
    d_push = float(np.interp(push, ys[: top + 1], xs[: top + 1]))
    rise = sum(_area(x, y, delta["EP1"], delta["NB1"])) + force["NB1"] * (delta["ES0"] - delta["NB1"])
    rise += _area(x, y, delta["ES0"], d_push)[0]
    release = -_area(x, y, delta["ES1"], d_push)[0]
    k = force["NLP1"] / (delta["EP0"] - delta["EP1"])  # symmetric branch, linear through EP1 and EP0
    d_pull = delta["EP1"] + pull / k
    pull_work = _area(x, y, delta["NLP1"], delta["ES1"])[1] + force["NLP1"] * (delta["EP0"] - delta["NLP1"])
    pull_work += 0.5 * k * ((d_pull - delta["EP1"]) ** 2 - (delta["EP0"] - delta["EP1"]) ** 2)
    unpull = -0.5 * k * (d_pull - delta["EP1"]) ** 2
    joules = lattice.energy_scale / (mu * width**2)
    phases = {"push": rise * joules, "release": release * joules, "pull": pull_work * joules, "unpull": unpull * joules}
    return {"rules": _rules(list(phases.values()), phases["push"] + phases["pull"]), "phases_J": phases,
            "stride_mm": 1e3 * abs(st["ES1"]["gamma"] - st["EP1"]["gamma"]) * lattice.length}


def _global_states(record: Mapping[str, Any]) -> list[dict[str, float]]:
    """The record's stable states on the path, increasing eps: low, B1, the sheared samples, high."""
    low, high = record["states"]["low"], record["states"]["high"]
    b1 = {"eps": record["eps_B1"], "gamma": 0.0, "w": low["w"] + record["work_bar"]["fundamental"],
          "sigma": record["sigma_B1"]}
    rows = [low, b1, *record["sheared_curve"], high]
    return sorted(({k: float(r[k]) for k in ("eps", "gamma", "w", "sigma")} for r in rows), key=lambda r: r["eps"])


def global_state(record: Mapping[str, Any], eps: float) -> dict[str, float]:
    """gamma and w of the FE global path at compression eps between B1 and eps_high (interpolated, see module)."""
    rows = [r for r in _global_states(record) if r["eps"] >= record["eps_B1"]]
    if not rows[0]["eps"] <= eps <= rows[-1]["eps"]:
        raise ValueError(f"eps {eps} outside the FE global path past B1 [{rows[0]['eps']}, {rows[-1]['eps']}]")
    i = max(j for j in range(len(rows) - 1) if rows[j]["eps"] <= eps) if eps < rows[-1]["eps"] else len(rows) - 2
    a, b = rows[i], rows[i + 1]
    h, t = b["eps"] - a["eps"], (eps - a["eps"]) / (b["eps"] - a["eps"])
    h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
    w = h00 * a["w"] + h10 * h * a["sigma"] + h01 * b["w"] + h11 * h * b["sigma"]
    gamma = math.sqrt((1 - t) * a["gamma"] ** 2 + t * b["gamma"] ** 2)
    return {"eps": eps, "gamma": gamma, "w": w}


def equal_stride_compression(record: Mapping[str, Any], stride_gamma: float) -> float:
    """The compression eps_high whose sheared state has gamma = stride_gamma (the FE global path from
    gamma 0 at eps_low), gamma^2 interpolated linearly in eps between the record's states."""
    rows = [r for r in _global_states(record) if r["eps"] >= record["eps_B1"]]
    g2 = [r["gamma"] ** 2 for r in rows]
    target = stride_gamma**2
    if not g2[0] < target <= g2[-1]:
        raise ValueError(f"stride gamma {stride_gamma} is beyond the FE global path (up to {math.sqrt(g2[-1]):.4g})")
    i = max(j for j in range(len(rows) - 1) if g2[j] < target)
    return rows[i]["eps"] + (target - g2[i]) / (g2[i + 1] - g2[i]) * (rows[i + 1]["eps"] - rows[i]["eps"])


def global_rules(record: Mapping[str, Any], lattice: LatticeParams, eps_high: float) -> dict[str, Any]:
    """FE displacement-controlled global cycle from the record's eps_low to eps_high and back, at robot scale.

    Returns {"rules": {rule: J}, "below_B1_J": w_B1 - w_low (J), "from_B1_J": w_high - w_B1 (J),
    "stride_mm": gamma(eps_high) H (mm), "eps_high", "eps_B1"}.

    Raises:
        ValueError: the record's path is not reversible (its unloading is not the loading reversed).
    """
    if not record["reversible"]:
        raise ValueError("the FE global path is not reversible: its cycle is not the loading reversed")
    scale = lattice.energy_scale
    states = _global_states(record)
    high = global_state(record, eps_high)
    w_low, w_b1 = states[0]["w"], states[1]["w"]
    up = (high["w"] - w_low) * scale
    return {"rules": _rules([up, -up], up), "below_B1_J": (w_b1 - w_low) * scale, "from_B1_J": (high["w"] - w_b1) * scale,
            "stride_mm": 1e3 * abs(high["gamma"] - states[0]["gamma"]) * lattice.length, "eps_high": eps_high,
            "eps_B1": record["eps_B1"]}


def global_fe_path(record: Mapping[str, Any], eps_high: float) -> CompressionPath:
    """The FE global path (the record's `path`: fundamental piece, then the sheared branch from B1) from eps_low up
    to eps_high (the last row interpolated).

    Raises:
        ValueError: the record has no path (an asset written before it was recorded: rebuild it with the command
            in docs/assets.md), or eps_high is not on it.
    """
    if "path" not in record:
        raise ValueError("the FE global switching record has no `path` (rebuild assets/fe/global_switching with "
                         "`python -m fe_surrogate global`, docs/assets.md)")
    pieces = [record["path"][name] for name in ("fundamental", "sheared")]
    cols = {k: np.concatenate([np.asarray(pieces[0][k], float), np.asarray(pieces[1][k], float)[1:]])
            for k in ("eps", "sigma", "w", "gamma")}
    eps = cols["eps"]
    if not eps[0] < eps_high <= eps[-1]:
        raise ValueError(f"eps_high {eps_high} is not on the FE global path ({eps[0]:.4g}, {eps[-1]:.4g}]")
    keep = eps < eps_high
    end = {k: float(np.interp(eps_high, eps, v)) for k, v in cols.items()}
    return CompressionPath(*(np.append(cols[k][keep], end[k]) for k in ("eps", "sigma", "w", "gamma")))


def global_force_rules(record: Mapping[str, Any], lattice: LatticeParams, eps_high: float) -> dict[str, Any]:
    """FE force-controlled global cycle: the load ramped from the FE load at the record's eps_low to the FE load at
    eps_high and back (`global_fe_path`, crawler.robot.load_control.load_cycle), at robot scale.

    Returns {"rules": {rule: J}, "below_B1_J", "from_B1_J", "stride_mm", "eps_high", "eps_B1", "snaps":
    [{"sigma", "eps_from", "eps_to", "dissipation_J"}] on the way up and down}.

    Raises:
        ValueError: no FE path (`global_fe_path`), or a load ramp does not hold the FE lattice at eps_high (it
            stops short or snaps past).
    """
    path = global_fe_path(record, eps_high)
    cycle = load_cycle(path, record["eps_B1"])
    if not cycle.reaches_end:
        raise ValueError(f"a load ramp does not hold the FE lattice at eps = {eps_high}: it stops at "
                         f"{cycle.eps_reached:.5g} (the FE load falls on the way)")
    scale = lattice.energy_scale
    rules = {k: v * scale for k, v in cycle.rules.items()}
    check_order(rules)
    snaps = [{"sigma": s.sigma, "eps_from": s.eps_from, "eps_to": s.eps_to, "dissipation_J": s.dissipation * scale}
             for s in (*cycle.loading_snaps, *cycle.unloading_snaps)]
    return {"rules": rules, "below_B1_J": cycle.below * scale, "from_B1_J": (cycle.work_loading - cycle.below) * scale,
            "stride_mm": 1e3 * abs(cycle.gamma_reached - float(path.gamma[0])) * lattice.length, "eps_high": eps_high,
            "eps_B1": record["eps_B1"], "snaps": snaps}
