"""The law's side of the local-switching validation (`fe_surrogate.law.validation_local`), from the
law alone, by the one equilibrium solver of the reduced law (`fe_surrogate.law.equilibrium`):

* `law_state`: an equilibrium (gamma, delta_bar) at fixed eps with F_s = dw/dgamma = 0 and a given
  hole force f = dw/ddelta_bar, from a guess;
* `law_eps_curve`: rest states (F_s = F_n = 0) continued in eps;
* `law_path`: the path F_s = 0 at fixed eps in the (gamma, delta_bar) plane (pseudo-arclength);
* `law_switching`: the active-nudging path at eps and its named states EP1, NB1, ES0, ES1, NLP1,
  EP0 (as `fe_surrogate.studies.active` names them), and the work of one switch each way
  (`positive_work`).

Units: dimensionless, as the law's: f = dw/ddelta_bar (> 0 opens the hole), w = W/(mu L^2 depth),
gamma = u_s/H, delta_bar = delta/(2r), eps = u_a/H.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from fe_surrogate.law import equilibrium as eq
from fe_surrogate.law.equilibrium import LawPoint
from fe_surrogate.law.force_law import ForceLaw
from fe_surrogate.law.validation_spec import ReportOptions

_ROOT_TOL = 1e-10  # residual of a law equilibrium relative to a force scale of the law
MAX_JUMP = 0.05  # the longest Newton step (in (gamma, delta_bar)) from a guess
_CORRECTOR_ITER = 20  # Newton steps of a path's corrector


def root_tol(law: ForceLaw, f: float = 0.0) -> float:
    """The residual a law equilibrium must reach: _ROOT_TOL of the force f or of a force scale of the law."""
    return _ROOT_TOL * max(abs(f), float(np.abs(law.outside_stiffness).max()) * 1e-3)


def law_state(law: ForceLaw, eps: float, guess: Sequence[float], f: float = 0.0) -> LawPoint:
    """The law's equilibrium (gamma, delta_bar) at eps with dw/dgamma = 0 (F_s = 0) and
    dw/ddelta_bar = f (dimensionless hole force), by Newton from guess with the exact Hessian
    (`equilibrium.solve`). RuntimeError if it does not converge."""
    try:
        x = eq.solve(law, eps, guess, f, tol=root_tol(law, f), max_jump=MAX_JUMP)
    except eq.NoSolution as exc:
        raise RuntimeError(f"no law equilibrium at eps = {eps:g} near (gamma, delta_bar) = {tuple(guess)}: "
                           f"{exc}") from None
    return eq.law_point(law, eps, x)


def law_eps_curve(law: ForceLaw, seed: LawPoint, eps_lo: float, eps_hi: float, step: float,
                  include: Sequence[float] = ()) -> list[LawPoint]:
    """Rest states (F_s = F_n = 0) continued in eps from seed both ways to [eps_lo, eps_hi]
    (the eps values in ``include`` landed on exactly); stops where the law's state loses
    force stability, leaves the domain box or is not found. A stretch through cells of the box
    without stable samples (the occupancy grid) is followed, its states flagged ``outside``:
    the free path may cross controls the all-controlled sampling could not reach stably
    (the robot's sheared path at eps 0.09 to 0.1). Sorted by eps."""
    out = [seed]
    for sign, end in ((1.0, eps_hi), (-1.0, eps_lo)):
        n = int(math.floor(abs(end - seed.eps) / step + 1e-9))
        extra = [e for e in include if (e - seed.eps) * sign > 0 and (end - e) * sign >= 0]
        grid = np.unique(np.round(np.concatenate([seed.eps + sign * step * np.arange(1, n + 1), [end], extra]), 12))
        grid = grid[(grid - seed.eps) * sign > 0]
        grid = grid if sign > 0 else grid[::-1]
        prev = seed
        for e in grid:
            try:
                p = law_state(law, e, (prev.gamma, prev.delta_bar))
            except RuntimeError:
                break
            in_box = bool(np.all((law.domain.lo_array <= (e, p.gamma, p.delta_bar))
                                 & ((e, p.gamma, p.delta_bar) <= law.domain.hi_array)))
            if not p.force_stable or not in_box or abs(p.gamma - prev.gamma) + abs(p.delta_bar - prev.delta_bar) > 0.1:
                break
            out.append(p)
            prev = p
    return sorted(out, key=lambda p: p.eps)



def law_path(law: ForceLaw, start: LawPoint, direction: np.ndarray, *, step: float, span: float,
             stop: Callable[[list[LawPoint]], bool] = lambda pts: False) -> tuple[list[LawPoint], str]:
    """Pseudo-arclength continuation of dw/dgamma = 0 (F_s = 0) at fixed eps in the
    (gamma, delta_bar) plane from start, initially along ``direction`` (a 2-vector), for
    arclength span or until ``stop(points)`` or the path leaves the domain box by 5 %
    of a width (`equilibrium.walk`). Returns the points and the stop reason."""
    lo, hi = np.array(law.domain.lo[1:]), np.array(law.domain.hi[1:])
    margin = 0.05 * (hi - lo)
    t = eq.tangent(start.hess, np.asarray(direction, dtype=float))
    pts, s = [start], 0.0
    walk = eq.walk(law, start.eps, np.array([start.gamma, start.delta_bar]), t, step=step, tol=root_tol(law),
                   max_iter=_CORRECTOR_ITER)
    try:
        while s < span:
            p = next(walk)
            s += p.length
            pts.append(eq.law_point(law, start.eps, p.x))
            if np.any(p.x < lo - margin) or np.any(p.x > hi + margin):
                return pts, "left the domain"
            if stop(pts):
                return pts, "stop"
    except eq.NoSolution:
        return pts, "corrector failed"
    return pts, "span"



def _crossing(pts: list[LawPoint], values: np.ndarray, k_from: int = 0) -> tuple[int, float] | None:
    """First k >= k_from with values[k] and values[k + 1] of opposite sign: (k, weight of k + 1)."""
    for k in range(k_from, len(values) - 1):
        if values[k] == 0 or values[k] * values[k + 1] < 0:
            return k, float(values[k] / (values[k] - values[k + 1]))
    return None


def _interp(pts: list[LawPoint], k: int, w: float) -> dict:
    a, b = pts[k], pts[k + 1]
    return {key: (1 - w) * getattr(a, key) + w * getattr(b, key) for key in ("gamma", "delta_bar", "f", "w")}


def _first_critical(pts: list[LawPoint]) -> tuple[int, dict] | None:
    """The first point where the path loses force-control stability (det or w_gg through 0)."""
    crit = np.array([min(p.det, p.hess[0, 0] * abs(p.hess[1, 1])) if p.hess[1, 1] > 0 else p.det for p in pts])
    c = _crossing(pts, np.where(np.array([p.force_stable for p in pts]), np.abs(crit), -np.abs(crit)))
    if c is None:
        return None
    k, w = c
    return k, _interp(pts, k, w)


def _stable_crossing(pts: list[LawPoint], f: float, k_from: int = 0) -> dict | None:
    """First force-stable crossing of dw/ddelta_bar = f on the path (from row k_from)."""
    vals = np.array([p.f - f for p in pts])
    k = k_from
    while True:
        c = _crossing(pts, vals, k)
        if c is None:
            return None
        k, w = c
        if pts[k].force_stable and pts[k + 1].force_stable:
            return _interp(pts, k, w)
        k += 1


def positive_work(delta_bar: np.ndarray, f: np.ndarray) -> tuple[float, float]:
    """(forward, return) positive works of f along the path delta_bar (dimensionless, trapezoid;
    segments are split where f changes sign): forward int max(f d delta_bar, 0), return
    int max(-f d delta_bar, 0)."""
    fwd = ret = 0.0
    for d0, d1, f0, f1 in zip(delta_bar[:-1], delta_bar[1:], f[:-1], f[1:]):
        parts = [(d0, d1, f0, f1)]
        if f0 * f1 < 0:
            dz = d0 + (d1 - d0) * f0 / (f0 - f1)
            parts = [(d0, dz, f0, 0.0), (dz, d1, 0.0, f1)]
        for a, b, fa, fb in parts:
            dw = 0.5 * (fa + fb) * (b - a)
            fwd, ret = fwd + max(dw, 0.0), ret + max(-dw, 0.0)
    return fwd, ret


def law_switching(law: ForceLaw, eps: float, ep1_guess: Sequence[float], es1_guess: Sequence[float],
                  options: ReportOptions = ReportOptions()) -> dict:
    """The law's active-nudging path at eps (module docstring), from rest states found near the
    guesses (gamma, delta_bar). Returns named states (gamma, delta_bar, f = dw/ddelta_bar, w),
    the paths (columns) and the positive works of f along EP1 -> ES1 (dimensionless)."""
    ep1 = law_state(law, eps, ep1_guess)
    es1 = law_state(law, eps, es1_guess)
    for name, p in (("EP1", ep1), ("ES1", es1)):
        if not p.force_stable:
            raise RuntimeError(f"the law's {name} at eps = {eps:g} (gamma {p.gamma:.4g}, delta_bar "
                               f"{p.delta_bar:.4g}) is not force-stable")
    kw = dict(step=options.law_step, span=options.law_span)
    sign = math.copysign(1.0, es1.gamma)

    def past_landing(pts):  # F rose back above 1.5 x its first maximum (past ES0)
        f = np.array([p.f for p in pts])
        k = int(np.argmax(f))
        return k < len(f) - 1 and f[-1] > 1.5 * f[k] and f.min() < f[k]

    up, up_stop = law_path(law, ep1, (0.0, 1.0), stop=lambda pts: past_landing(pts) and _first_critical(pts) is not None, **kw)
    crit = _first_critical(up)
    if crit is None:
        raise RuntimeError(f"the law's path from EP1 at eps = {eps:g} never loses force stability ({up_stop})")
    k_nb1, nb1 = crit
    # from ES1 both ways; the return is the way in which f decreases
    t = eq.tangent(es1.hess, None)
    df = es1.hess[1] @ t
    ret_dir = -t if df > 0 else t
    flips = lambda pts: np.sign(pts[-1].gamma) != sign  # noqa: E731 - onto the mirror branch
    down_s, _ = law_path(law, es1, ret_dir, stop=flips, **kw)
    up_s, _ = law_path(law, es1, -ret_dir, stop=lambda pts: flips(pts) or pts[-1].f > 1.5 * nb1["f"], **kw)
    c = _first_critical(down_s)
    if c is None:
        raise RuntimeError(f"no return limit point (NLP1) on the law's sheared path from ES1 at eps = {eps:g}")
    nlp1 = c[1]
    es0 = _stable_crossing(up_s, nb1["f"]) or _stable_crossing(up, nb1["f"], k_nb1 + 1)
    sym = up
    if nlp1["f"] < 0:
        sym, _ = law_path(law, ep1, (0.0, -1.0), stop=lambda pts: pts[-1].f < 1.5 * nlp1["f"], **kw)
    ep0 = _stable_crossing(sym, nlp1["f"])
    # the equilibrium path EP1 -> ES1
    dist = [math.hypot(p.gamma - es1.gamma, p.delta_bar - es1.delta_bar) for p in up]
    j = int(np.argmin(dist[k_nb1:])) + k_nb1
    if dist[j] < 3 * options.law_step:  # the path from EP1 runs on to ES1 (a biased design)
        chain = [(p.delta_bar, p.f) for p in up[:j]] + [(es1.delta_bar, es1.f)]
    else:  # through NB1 (a pitchfork) onto a sheared path from ES1, whichever way reaches it
        best = None
        for side in (down_s, up_s):
            to_nb1 = [math.hypot(p.gamma - nb1["gamma"], p.delta_bar - nb1["delta_bar"]) for p in side]
            i = int(np.argmin(to_nb1))
            if best is None or to_nb1[i] < best[0]:
                best = (to_nb1[i], side, i)
        gap, side, i = best
        if gap > 10 * options.law_step:
            raise RuntimeError(f"no law path from ES1 reaches NB1 (closest {gap:.3g} in (gamma, delta_bar))")
        chain = ([(p.delta_bar, p.f) for p in up[:k_nb1 + 1]] + [(nb1["delta_bar"], nb1["f"])]
                 + [(p.delta_bar, p.f) for p in side[i::-1]])
    d, f = np.array(chain).T
    fwd, ret = positive_work(d, f)

    def cols(pts):
        return {"gamma": np.array([p.gamma for p in pts]), "delta_bar": np.array([p.delta_bar for p in pts]),
                "f": np.array([p.f for p in pts]), "stable": np.array([p.force_stable for p in pts]),
                "outside": np.array([p.outside for p in pts])}

    def rec(p):
        return {k: float(getattr(p, k)) for k in ("gamma", "delta_bar", "f", "w")}

    paths = {"from_EP1": cols(up), "from_ES1_return": cols(down_s), "from_ES1_forward": cols(up_s)}
    if sym is not up:
        paths["from_EP1_down"] = cols(sym)
    return {"eps": eps, "states": {"EP1": rec(ep1), "NB1": nb1, "ES0": es0, "ES1": rec(es1), "NLP1": nlp1,
                                   "EP0": ep0},
            "work": {"forward": fwd, "return": ret, "energy_difference": es1.w - ep1.w,
                     "path": {"delta_bar": d, "f": f}},
            "paths": paths, "outside_domain": bool(any(c["outside"].any() for c in paths.values()))}
