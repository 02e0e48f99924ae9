"""The fitted force law against direct FE (`python -m fe_surrogate fit --report DIR`).

Each design is validated where the robot uses it (``VALIDATION``): the robot's
design, which drives the local gait, by its local switching below; the
baseline, which drives the global gait, by its global switching
(`fe_surrogate.law.validation_global`, against the shipped FE record). Both give the
same record keys and goals.

Local switching. From the law alone (equilibria of the reduced potential w(eps, gamma,
delta_bar), docs/physics.md) and from direct FE on the law's own mesh (the
model and design named in the law's metadata, `bonded` BCs, the spread pair
of the sampling's half angle), at fixed compression eps:

1. rest states (F_s = F_n = 0, shear and opening free): the sheared state's
   gamma(eps) and the symmetric state's delta_bar(eps) at ``eps_samples``
   (law: scipy root of (dw/dgamma, dw/ddelta_bar) = 0 with the Hessian from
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

Errors (relative; keys of ``fit_report.json``): ``rest_state_rel_err`` (max
over the compared rest states of |gamma_law - gamma_FE| / |gamma_FE| for
sheared states, |delta_bar_law - delta_bar_FE| / |delta_bar_FE| for symmetric
ones), ``switch_force_rel_err`` (NB1, NLP1), ``switch_work_rel_err`` (both
ways), ``force_rms_rel`` / ``force_max_rel`` (held-out, worst component, from
the law's metadata; ``k_fold``: the out-of-fold errors, every sample held
out once, informative), ``eval_us`` (one state's w and gradient by the compiled
kernel the simulator calls each physics step, median; ``eval_numpy_us``: the
scalar numpy `ForceLaw.evaluate`) and
``mj_step_us`` (a bare `mujoco.mj_step` of the robot scene, same run; null if
mujoco or crawler is not importable).

Units: forces F_bar = F_n / (mu L) (F_n per unit depth, N/mm; positive opens
the hole), works W_bar = W / (mu L^2) (W per unit depth, N = J/m; also given
in J/m), gamma = u_s/H, delta_bar = delta/(2r), eps = u_a/H.
"""
from __future__ import annotations

import json

import math
import statistics
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import root

from fe_surrogate.studies.active import ActiveOptions, restrict, symmetric_state, trace_active
from fe_surrogate.continuation.arclength import start_point
from fe_surrogate.continuation.problem import resolve
from fe_surrogate.studies.design import Design, DesignOptions, _natural_path, _rest_state, _switching
from fe_surrogate.studies.figures import plot_branches, plt, save_figure
from fe_surrogate.law.force_law import ForceLaw, OutOfDomainWarning
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.numerics.jsonio import json_default, write_json
from fe_surrogate.studies.landscape import Tracer, check_path_resolution
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.law.pipeline import GOALS, VALIDATION, design_by_name
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import MeshOptions
from fe_surrogate.fem.model import ModelSpec

Log = Callable[[str], None]
DESIGNS = ("baseline", "robot")
# Goals of the issue (relative errors) and the measured keys of each design's record.
REPORT_KEYS = ("force_rms_rel", "force_max_rel", "rest_state_rel_err", "switch_force_rel_err",
               "switch_work_rel_err", "eval_us", "mj_step_us")
_ROOT_TOL = 1e-9  # residual of a law equilibrium relative to a force scale of the law


@dataclass(frozen=True)
class ReportOptions:
    """Settings of the comparison.

    eps_samples: strains of the rest-state comparison (those inside the law's
        eps range are used). eps_active: compression of the active path (None:
        the design's rest compression, else `DesignOptions().eps_rest`).
    law_step: arclength step of the law's paths in the (gamma, delta_bar) plane.
    law_span: arclength of each law path (dimensionless, as the FE paths'
        delta_span x 2r). law_eps_step: eps step of the law's rest-state curves.
    ds, ds_max, newton_rtol, max_steps: the FE continuation (mm, relative to mu L).
    eval_calls, mj_steps, repeats: timing (calls per repeat; median over repeats).
    """

    eps_samples: tuple[float, ...] = (0.05, 0.06, 0.08, 0.1)
    eps_active: float | None = None
    law_step: float = 2e-3
    law_span: float = 1.5
    law_eps_step: float = 2e-3
    ds: float = 0.05
    ds_max: float = 0.2
    newton_rtol: float = 1e-9
    max_steps: int = 400
    eval_calls: int = 2000
    mj_steps: int = 2000
    repeats: int = 7

    def __post_init__(self):
        if not self.eps_samples or any(not 0 < e < 0.3 for e in self.eps_samples):
            raise ValueError(f"eps_samples must be a non-empty tuple in (0, 0.3), got {self.eps_samples}")
        if self.eps_active is not None and not 0 < self.eps_active < 0.3:
            raise ValueError(f"eps_active must lie in (0, 0.3), got {self.eps_active}")
        for name in ("law_step", "law_span", "law_eps_step"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.law_span < 10 * self.law_step:
            raise ValueError(f"law_span must be >= 10 law_step, got {self.law_span}, {self.law_step}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)
        for name in ("eval_calls", "mj_steps", "repeats"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")


# ============================================================================ the law side


@dataclass(frozen=True)
class LawPoint:
    """An equilibrium of the law at fixed eps with F_s = 0: (gamma, delta_bar), f = dw/ddelta_bar
    (dimensionless hole force), w, and the (gamma, delta_bar) Hessian block."""

    eps: float
    gamma: float
    delta_bar: float
    f: float
    w: float
    hess: np.ndarray
    outside: bool

    @property
    def force_stable(self) -> bool:
        """Stable with F_n prescribed (gamma and delta_bar free): the 2 x 2 block is positive definite."""
        return bool(self.hess[0, 0] > 0 and np.linalg.det(self.hess) > 0)

    @property
    def det(self) -> float:
        return float(np.linalg.det(self.hess))


def _law_point(law: ForceLaw, eps: float, x) -> LawPoint:
    v = law.evaluate(float(eps), float(x[0]), float(x[1]))
    h = law.hessian(float(eps), float(x[0]), float(x[1]))[1:, 1:]
    return LawPoint(float(eps), float(x[0]), float(x[1]), float(v.dw_ddelta_bar), float(v.w), h, bool(v.outside))


def law_state(law: ForceLaw, eps: float, guess: Sequence[float], f: float = 0.0) -> LawPoint:
    """The law's equilibrium (gamma, delta_bar) at eps with dw/dgamma = 0 (F_s = 0) and
    dw/ddelta_bar = f (dimensionless hole force), by scipy's root finder from guess
    with the exact Jacobian (`ForceLaw.hessian`). RuntimeError if it does not converge."""
    def fun(x):
        v = law.evaluate(float(eps), float(x[0]), float(x[1]))
        jac = law.hessian(float(eps), float(x[0]), float(x[1]))[1:, 1:]
        return np.array([v.dw_dgamma, v.dw_ddelta_bar - f]), jac

    sol = root(fun, np.asarray(guess, dtype=float), jac=True, method="hybr")
    x = sol.x
    for _ in range(4):  # Newton polish with the exact Hessian (hybr stops at its xtol ~ 1.5e-8)
        r, jac = fun(x)
        try:
            x = x - np.linalg.solve(jac, r)
        except np.linalg.LinAlgError:
            break
    r, _ = fun(x)
    scale = max(abs(f), float(np.abs(law.outside_stiffness).max()) * 1e-3)
    if not (np.all(np.isfinite(x)) and np.linalg.norm(r) <= _ROOT_TOL * scale):
        raise RuntimeError(f"no law equilibrium at eps = {eps:g} near (gamma, delta_bar) = {tuple(guess)}: "
                           f"{sol.message} (residual {np.linalg.norm(r):.3g})")
    return _law_point(law, eps, x)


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


def _tangent(hess: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Unit tangent of the curve dw/dgamma = 0: orthogonal to its gradient (w_gg, w_gd)."""
    t = np.array([-hess[0, 1], hess[0, 0]])
    n = np.linalg.norm(t)
    if n < 1e-14:
        return previous
    t /= n
    return t if previous is None or t @ previous >= 0 else -t


def law_path(law: ForceLaw, start: LawPoint, direction: np.ndarray, *, step: float, span: float,
             stop: Callable[[list[LawPoint]], bool] = lambda pts: False) -> tuple[list[LawPoint], str]:
    """Pseudo-arclength continuation of dw/dgamma = 0 (F_s = 0) at fixed eps in the
    (gamma, delta_bar) plane from start, initially along ``direction`` (a 2-vector), for
    arclength span or until ``stop(points)`` or the path leaves the domain box by 5 %
    of a width. Returns the points and the stop reason."""
    lo, hi = np.array(law.domain.lo[1:]), np.array(law.domain.hi[1:])
    margin = 0.05 * (hi - lo)
    t = _tangent(start.hess, np.asarray(direction, dtype=float))
    pts, x = [start], np.array([start.gamma, start.delta_bar])
    scale = max(abs(start.f), 1e-12)
    s = 0.0
    while s < span:
        h = step
        while True:
            xp = x + h * t
            xn = xp.copy()
            for _ in range(20):
                v = law.evaluate(start.eps, float(xn[0]), float(xn[1]))
                H = law.hessian(start.eps, float(xn[0]), float(xn[1]))[1:, 1:]
                r = np.array([v.dw_dgamma, t @ (xn - xp)])
                dx = np.linalg.solve(np.array([H[0], t]), -r)
                xn += dx
                if np.linalg.norm(dx) < 1e-13:
                    break
            ok = np.linalg.norm(dx) < 1e-10 and np.linalg.norm(xn - x) < 2 * h
            if ok:
                break
            h /= 2
            if h < 1e-4 * step:
                return pts, "corrector failed"
        p = _law_point(law, start.eps, xn)
        t = _tangent(p.hess, t)
        s += float(np.linalg.norm(xn - x))
        x = xn
        pts.append(p)
        scale = max(scale, abs(p.f))
        if np.any(x < lo - margin) or np.any(x > hi + margin):
            return pts, "left the domain"
        if stop(pts):
            return pts, "stop"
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
    t = _tangent(es1.hess, None)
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


# ============================================================================ the FE side


def law_model_spec(law: ForceLaw) -> ModelSpec:
    """The bonded FE model the law was sampled on, from its metadata (geometry, mesh, material)."""
    meta = law.metadata
    try:
        geometry = LatticeGeometry(**meta["geometry"])
        mesh = MeshOptions(**meta["fe_mesh"]["options"])
        material = NeoHookean(mu=meta["material"]["mu_MPa"], nu=meta["material"]["nu"])
    except (KeyError, TypeError) as exc:
        raise ValueError(f"force law ({meta.get('design', 'unnamed')}): metadata does not name its FE model "
                         f"(geometry, fe_mesh.options, material): {exc}") from None
    return ModelSpec(geometry=geometry, mesh=mesh, material=material, bc="bonded")


def _half_angle(law: ForceLaw) -> float:
    try:
        return float(law.metadata["sampling"]["half_angle_deg"])
    except (KeyError, TypeError):
        raise ValueError("force law metadata has no sampling.half_angle_deg (the spread pair it was "
                         "sampled with)") from None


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
                           "delta_bar": float(m["delta"][p.index] / two_r),
                           "stable": bool(b.n_negative[p.index] == 0)}
    rows.sort(key=lambda r: r[0])
    e, g, d, st = (np.array(c) for c in zip(*rows))
    r = problem.readouts(q, eps0 * H)
    at_eps0 = {"gamma": float(r["gamma"]), "delta_bar": float(r["delta"] / two_r), "energy": float(r["energy"])}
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


def fe_reference(design: Design, spec: ModelSpec, eps_active: float, eps_values: Sequence[float],
                 half_angle: float, options: ReportOptions = ReportOptions(), log: Log = lambda s: None) -> dict:
    """Direct FE of the comparison (module docstring) on the design's model with spec (bonded).

    Returns named states (gamma, delta_bar, F_bar), the rest-state curves and samples, the path
    EP1 -> ES1 (delta_bar, F_bar), its positive works W_bar both ways and E(ES1) - E(EP1) over
    mu L^2; arrays for the figure under "_curves".
    """
    t0 = time.perf_counter()
    model = design.model(spec)
    mu_L, L, two_r = spec.material.mu * model.width, model.width, 2 * spec.geometry.r
    if design.is_mirror_symmetric():
        lopts = ActiveOptions(eps=eps_active, newton_rtol=options.newton_rtol,
                              max_steps=options.max_steps).landscape_options()
        switching = _fe_switching_symmetric
    else:
        lopts = DesignOptions(eps_rest=eps_active, eps_max=eps_active + 0.005, newton_rtol=options.newton_rtol,
                              max_steps=options.max_steps).landscape_options()
        switching = _fe_switching_biased
    tracer = Tracer(model, lopts, log)
    named, (d, f), seeds, curves = switching(tracer, eps_active, half_angle, options)
    load_bc = model.boundary(opening="spread", opening_mode="load", half_angle_deg=half_angle)
    eps_values = tuple(sorted(set(float(e) for e in eps_values)))
    rest = {k: _fe_rest_curve(tracer, load_bc, seeds[k], eps_active, eps_values) for k in ("EP1", "ES1")}
    for k in ("EP1", "ES1"):  # the rest states exactly at F_n = 0 (the landed states)
        named[k] = {**named[k], "gamma": rest[k]["at_eps0"]["gamma"],
                    "delta_bar": rest[k]["at_eps0"]["delta_bar"], "F_bar": 0.0}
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


# ============================================================================ comparison


def _rel(a: float | None, b: float) -> float | None:
    return None if a is None else float(abs(a - b) / abs(b))


def _worst(errors: list[float | None]) -> float | None:
    """Largest computed error (None if none was computed; missing ones are counted separately)."""
    errors = [e for e in errors if e is not None]
    return float(max(errors)) if errors else None


def compare(law: ForceLaw, fe: dict, options: ReportOptions = ReportOptions()) -> dict:
    """Law against the FE record of `fe_reference`: compared values and the three FE errors."""
    geo = LatticeGeometry(**law.metadata["geometry"])
    f_to_F = geo.width / (2 * geo.r)  # dw/ddelta_bar -> F_n / (mu L)
    eps0, st = fe["eps_active"], fe["states"]
    lo, hi = law.domain.lo[0], law.domain.hi[0]
    out: dict = {"rest_states": [], "switch_forces": [], "switch_work": [], "law_errors": []}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)  # flagged in the records instead
        try:
            sw = law_switching(law, eps0, (st["EP1"]["gamma"], st["EP1"]["delta_bar"]),
                               (st["ES1"]["gamma"], st["ES1"]["delta_bar"]), options)
        except RuntimeError as exc:
            sw = None
            out["law_errors"].append(f"active path: {exc}")
        for kind, name, key, samples in (("sheared", "ES1", "gamma", fe["sheared_samples"]),
                                         ("symmetric", "EP1", "delta_bar", fe["symmetric_samples"])):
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
            for s in sorted(samples.values(), key=lambda s: s["eps"]):
                if not (s["stable"] and lo <= s["eps"] <= hi):
                    continue
                p = by_eps.get(round(s["eps"], 9))
                out["rest_states"].append({
                    "state": kind, "eps": s["eps"], "compared": key, "fe": s[key],
                    "law": None if p is None else getattr(p, key),
                    "fe_other": s["delta_bar" if key == "gamma" else "gamma"],
                    "law_other": None if p is None else getattr(p, "delta_bar" if key == "gamma" else "gamma"),
                    "rel_err": None if p is None else _rel(getattr(p, key), s[key]),
                    "law_path_outside_domain": None if p is None else any(q.outside for q in curve if
                                                                           min(eps0, p.eps) <= q.eps <= max(eps0, p.eps))})
    if sw is not None:
        ls = sw["states"]
        for name, key in (("EP1", "delta_bar"), ("ES1", "gamma")):
            out["rest_states"].append({"state": name, "eps": eps0, "compared": key, "fe": st[name][key],
                                       "law": ls[name][key], "rel_err": _rel(ls[name][key], st[name][key])})
        for name in ("NB1", "NLP1"):
            F = ls[name]["f"] * f_to_F
            out["switch_forces"].append({"state": name, "fe_F_bar": st[name]["F_bar"], "law_F_bar": F,
                                         "rel_err": _rel(F, st[name]["F_bar"])})
        for way in ("forward", "return"):
            W = sw["work"][way]
            out["switch_work"].append({"way": way, "fe_W_bar": fe["work_bar"][way], "law_W_bar": W,
                                       "rel_err": _rel(W, fe["work_bar"][way])})
        out["law_states"] = {k: (None if v is None else {**v, "F_bar": v["f"] * f_to_F}) for k, v in ls.items()}
        out["law_energy_difference_bar"] = sw["work"]["energy_difference"]
        out["law_path_outside_domain"] = sw["outside_domain"]
        out["_law_paths"] = {k: {**v, "F_bar": v["f"] * f_to_F} for k, v in sw["paths"].items()}
        out["_law_points"] = [(eps0, g, d) for c in sw["paths"].values() for g, d in zip(c["gamma"], c["delta_bar"])]
    out["missing"] = [f"{r['state']} at eps = {r['eps']:g}" for r in out["rest_states"] if r["rel_err"] is None]
    out["rest_state_rel_err"] = _worst([r["rel_err"] for r in out["rest_states"]])
    out["switch_force_rel_err"] = _worst([r["rel_err"] for r in out["switch_forces"]])
    out["switch_work_rel_err"] = _worst([r["rel_err"] for r in out["switch_work"]])
    return out


# ============================================================================ timing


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


def kernel_eval_us(law: ForceLaw, points: np.ndarray, calls: int = 20000, repeats: int = 7) -> float | None:
    """Median over repeats of one evaluation (w and its gradient) of the compiled kernel that the
    simulator calls every physics step (`fe_surrogate.law.kernel`, µs), timed from a compiled
    loop over the states ``points`` (n, 3); None if numba is not importable or the law is not bspline3."""
    try:
        from numba import njit
        from fe_surrogate.law.kernel import make_kernel
    except ImportError:
        return None
    if law.family != "bspline3":
        return None
    kernel = make_kernel(law)

    @njit
    def loop(states, n, out):
        total = 0.0
        for i in range(n):
            s = states[i % states.shape[0]]
            kernel(s[0], s[1], s[2], out)
            total += out[1]
        return total

    states, out = np.ascontiguousarray(points, dtype=float), np.empty(4)
    loop(states, 1, out)  # compile
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(states, calls, out)
        times.append((time.perf_counter() - t0) / calls)
    return 1e6 * statistics.median(times)


def mj_step_us(home: tuple[float, float] = (0.0, 0.0), steps: int = 2000, repeats: int = 7) -> float | None:
    """Median over repeats of one bare `mujoco.mj_step` of the default robot scene (µs, no lattice
    callback), home pose (gamma, delta_bar); None if mujoco or crawler cannot be imported."""
    try:
        import mujoco
        from crawler.robot.ledger import USERDATA_SIZE
        from crawler.robot.mjcf import HOME_KEY, HomePose, scene_mjcf
        from crawler.robot.params import SceneParams
    except ImportError:
        return None
    model = mujoco.MjModel.from_xml_string(*scene_mjcf(SceneParams(), HomePose(*home), USERDATA_SIZE))
    data = mujoco.MjData(model)
    times = []
    for _ in range(repeats):
        mujoco.mj_resetDataKeyframe(model, data, model.key(HOME_KEY).id)
        t0 = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(model, data)
        times.append((time.perf_counter() - t0) / steps)
    return 1e6 * statistics.median(times)


# ============================================================================ the report


def _held_out(law: ForceLaw) -> tuple[float | None, float | None]:
    h = law.metadata.get("held_out_errors") or {}
    try:
        return float(max(h["force_rms"])), float(max(h["force_max"]))
    except (KeyError, TypeError, ValueError):
        return None, None


def _k_fold(law: ForceLaw) -> dict | None:
    """The law's out-of-fold force errors (metadata of `law_pipeline.run_fit`), worst component; None if absent."""
    kf = law.metadata.get("k_fold_errors")
    if not kf:
        return None
    return {"k": kf["k"], "n": kf["n"], "force_rms_rel": max(kf["force_rms"]), "force_max_rel": max(kf["force_max"]),
            "n_above": kf["n_above"], "threshold": kf["threshold"], "worst": kf["worst"]}


def design_record(law: ForceLaw, cmp: dict, fe: dict, curves: dict, options: ReportOptions = ReportOptions(),
                  mj_us: float | None = None) -> dict:
    """One design's report record from its comparison ``cmp`` (`compare`, or
    `law_global.compare_global`): REPORT_KEYS, the goals, pass/fail of each, the compared values,
    ``fe`` (what the FE side was) and ``curves`` (for the figure, kept under "_curves")."""
    rms, mx = _held_out(law)
    pts = cmp.get("_law_points") or [tuple(0.5 * (np.array(law.domain.lo) + np.array(law.domain.hi)))]
    numpy_us = eval_us(law, np.array(pts), options.eval_calls, options.repeats)
    compiled_us = kernel_eval_us(law, np.array(pts), repeats=options.repeats)
    e_us = numpy_us if compiled_us is None else compiled_us  # what the simulator calls per physics step
    values = {"force_rms_rel": rms, "force_max_rel": mx, "rest_state_rel_err": cmp["rest_state_rel_err"],
              "switch_force_rel_err": cmp["switch_force_rel_err"], "switch_work_rel_err": cmp["switch_work_rel_err"],
              "eval_us": e_us, "mj_step_us": mj_us}
    passed = {k: (None if values[k] is None else bool(values[k] <= g)) for k, g in GOALS.items()}
    if cmp["missing"] and passed["rest_state_rel_err"]:
        passed["rest_state_rel_err"] = False  # a state FE has and the law does not
    passed["eval_within_mj_step"] = None if mj_us is None else bool(e_us <= mj_us)
    missing = [k for k in GOALS if values[k] is None]
    passed_all = bool(all(v for k, v in passed.items() if k in GOALS) and not missing)
    return {**values, "goals": dict(GOALS), "passed": passed, "all_goals_met": passed_all,
            "not_computed": missing,
            "eval_over_mj_step": None if mj_us is None else e_us / mj_us,
            "eval_kind": "compiled kernel (numba)" if compiled_us is not None else "numpy scalar ForceLaw.evaluate",
            "eval_numpy_us": numpy_us,
            "k_fold": _k_fold(law),
            "compared": {k: v for k, v in cmp.items() if not k.startswith("_") and not k.endswith("_curve")},
            "fe": fe,
            "law": {"design": law.metadata.get("design"), "family": law.family,
                    "domain_lo": list(law.domain.lo), "domain_hi": list(law.domain.hi),
                    "fe_mesh_dofs": law.metadata.get("fe_mesh", {}).get("dofs")},
            "_curves": curves}


def local_record(law: ForceLaw, fe: dict, options: ReportOptions = ReportOptions(),
                 mj_us: float | None = None) -> dict:
    """The record of a design validated by its local (bellow) switching against the FE record of
    `fe_reference`."""
    cmp = compare(law, fe, options)
    curves = {"fe": fe["_curves"], "law": cmp.get("_law_paths", {}),
              "law_rest": {k: cmp[k] for k in ("sheared_curve", "symmetric_curve") if k in cmp}}
    summary = {"validation": "local switching", **{k: v for k, v in fe.items() if not k.startswith("_")}}
    return design_record(law, cmp, summary, curves, options, mj_us)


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
        goal = f"<= {_fmt(GOALS[k])}" if k in GOALS else ("<= mj_step_us" if k == "eval_us" else "")
        cells = []
        for n in names:
            r = records[n]
            ok = r["passed"].get(k if k in GOALS else "eval_within_mj_step") if k != "mj_step_us" else None
            mark = "" if ok is None else (" pass" if ok else " FAIL")
            cells.append((_fmt(r[k], k in GOALS) + (" us" if k.endswith("_us") and r[k] is not None else "")) + mark)
        lines.append(f"| {k} | {goal} | " + " | ".join(cells) + " |")
    lines.append(f"| all goals met | | " + " | ".join(str(records[n]["all_goals_met"]) for n in names) + " |")
    kf = {n: records[n].get("k_fold") for n in names}
    if any(kf.values()):
        lines.append("| out-of-fold forces, RMS / max (samples above the max goal) | informative | " + " | ".join(
            "n/a" if v is None else f"{_fmt(v['force_rms_rel'])} / {_fmt(v['force_max_rel'])} ({v['n_above']} of {v['n']}, "
            f"{v['k']} folds)" for v in kf.values()) + " |")
    for n in names:
        c, fe = records[n]["compared"], records[n]["fe"]
        if fe.get("validation") == "global switching":
            head = (f"## {n}: global switching (FE record {fe['file']}, {fe['dofs']} DOFs, "
                    f"eps {fe['eps_low']:g} -> {fe['eps_high']:g})")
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
        for e in c["missing"]:
            lines.append(f"\nno stable law state where FE has one: {e}")
        for e in c["law_errors"]:
            lines.append(f"\nlaw side not computed: {e}")
    return "\n".join(lines) + "\n"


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
                         options: ReportOptions, log: Log) -> dict:
    """`fe_reference`, reused from ``path`` when that file holds the same comparison (design, mesh,
    strains, pair, options): refitting a law then costs no FE."""
    key = _reference_key(design, spec, eps_active=eps0, eps_values=list(eps_values), half_angle_deg=half_angle,
                         options=asdict(options))
    if path.exists():
        fe = load_fe_reference(path, design, spec, log, key)
        if fe is not None:
            log(f"FE reference reused from {path}")
            return fe
    fe = fe_reference(design, spec, eps0, eps_values, half_angle, options, log)
    write_json(path, {"key": key, "fe": fe})
    return fe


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


def _local_validation(name: str, law: ForceLaw, out: Path, options: ReportOptions, log: Log) -> tuple:
    """The direct-FE local-switching reference of a law (cached), the robot's home pose at its EP1,
    the record and figure makers."""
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
    fe = _cached_fe_reference(out / f"{name}_fe_reference.json", design, spec, eps0, eps_values,
                              _half_angle(law), options, log)
    if dofs is not None and fe["dofs"] != dofs:
        raise ValueError(f"{name}: rebuilt FE model has {fe['dofs']} DOFs, the law's metadata says {dofs}")
    ep1 = fe["states"]["EP1"]
    return fe, (ep1["gamma"], ep1["delta_bar"]), local_record, paths_figure


def _global_validation(law: ForceLaw, path: str | Path | None, log: Log) -> tuple:
    """The FE global-switching record of a law (`law_global`), the home pose at its unbuckled state,
    the record and figure makers. FileNotFoundError when the record is missing."""
    from fe_surrogate.law.validation_global import REFERENCE, global_figure, global_record, load_global_reference  # it imports this module

    path = Path(path) if path is not None else REFERENCE
    if not path.exists():
        raise FileNotFoundError(f"no FE global-switching record at {path}: write it with "
                                "`python -m fe_surrogate global --out DIR`")
    ref = load_global_reference(path, law.metadata.get("model", {}))
    log(f"[{law.metadata.get('design')}] global switching: FE record {path} ({ref['model']['mesh']['dofs']} DOFs), "
        f"eps {ref['eps_low']:g} -> {ref['eps_high']:g}")

    def make_record(law, fe, options, mj_us):
        return global_record(law, fe, path, options, mj_us)

    return ref, (0.0, ref["states"]["low"]["delta_bar"]), make_record, global_figure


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
    records, mj_us, mj_note, failed = {}, None, None, {}
    for name in designs:
        t0 = time.perf_counter()
        law = ForceLaw.load((laws or {}).get(name, name))
        design_name = law.metadata.get("design", name)
        try:
            if how.get(design_name) == "global":
                fe, home, make_record, figure = _global_validation(law, global_reference, log)
            else:
                fe, home, make_record, figure = _local_validation(name, law, out, options, log)
        except (RuntimeError, FileNotFoundError) as exc:  # one design's failure must not lose the others
            failed[name] = f"FE reference failed: {exc}"
            log(f"[{name}] {failed[name]}")
            continue
        if mj_us is None and mj_note is None:
            mj_us = mj_step_us(home, options.mj_steps, options.repeats)
            mj_note = "measured" if mj_us is not None else "mujoco or crawler not importable: null"
        rec = make_record(law, fe, options, mj_us)
        rec["report_seconds"] = time.perf_counter() - t0
        figure(out / f"{name}_paths.png", name, rec)
        records[name] = rec
        log(f"[{name}] ({rec['fe']['validation']}) " + ", ".join(f"{k} = {_fmt(rec[k], k in GOALS)}" for k in REPORT_KEYS)
            + f"; all goals met: {rec['all_goals_met']} ({rec['report_seconds']:.0f} s)")
    clean = {n: {k: v for k, v in r.items() if not k.startswith("_")} for n, r in records.items()}
    kept = _other_designs(out / "fit_report.json", designs, log)
    records = {**kept, **records}
    clean = {**kept, **clean}
    result = {"designs": clean, "failed": failed, "goals": dict(GOALS), "mj_step": mj_note,
              "options": asdict(options), "wall_time_s": time.perf_counter() - t_start}
    write_json(out / "fit_report.json", result)
    (out / "fit_report.md").write_text(markdown(records)
                                       + "".join(f"\n## {n}: not compared\n\n{why}\n" for n, why in failed.items()))
    log(f"wrote {out}/fit_report.json, fit_report.md and " + ", ".join(f"{n}_paths.png" for n in records))
    return result
