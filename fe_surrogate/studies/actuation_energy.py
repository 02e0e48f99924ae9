"""Actuation energy: global compression versus local active nudging (docs/physics.md).

Target: shear amplitude u_s/L = target_shear (baseline lattice, `sliding`
BCs), energies per unit depth in N = J/m.

(a) global: from B1 along the sheared branch (compression u_a controlled)
    until u_s/L = target_shear, at u_a* = eps* H (landed on exactly); the
    energy is the work of the compressive force, int F_a du_a from B1.
(b) local, at eps*: the delta-controlled active path of `fe_surrogate.studies.active`;
    forward: EP1 -> NB1 on the symmetric path, then on to NDLP1 along the
    sheared path if NDLP1 lies beyond NB1 (where delta control snaps to the
    sheared state); return: from ES1 along the same sheared path to NDLP2
    (where it snaps back to the symmetric path, which returns to EP1 with
    F_n delta-dot < 0: no actuator work). Local energies are the *positive*
    work of F_n, int max(F_n d delta/dt, 0) dt.

Quadrature (`path_work`): force and displacement are cubic splines in the
path's arclength (so limit points in the control are harmless), integrated
by Gauss-Legendre on every step. Checks: along an equilibrium path the work
of the one controlled load equals the change of strain energy (reported as
a relative mismatch; docs/physics.md), and every integral is recomputed with
halved continuation steps (relative change reported and checked against
`EnergyOptions.convergence_rtol`).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import CubicSpline  # noqa: E402

from fe_surrogate.studies.active import OPENINGS, ActiveOptions, ActivePath, symmetric_state, trace_active  # noqa: E402
from fe_surrogate.continuation import Branch  # noqa: E402
from fe_surrogate.continuation.arclength import start_point  # noqa: E402
from fe_surrogate.continuation.problem import resolve  # noqa: E402
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.landscape import (LandscapeOptions, Tracer, first_critical_point,  # noqa: E402
                        trace_fundamental, trace_sheared)
from fe_surrogate.fem.lattice_problem import LatticeProblem  # noqa: E402
from fe_surrogate.fem.model import LatticeModel, ModelSpec  # noqa: E402

Log = Callable[[str], None]
_GAUSS = np.polynomial.legendre.leggauss(8)


@dataclass(frozen=True)
class EnergyOptions:
    """target_shear: u_s/L of the target state. opening, half_angle_deg: the
    local force pair ("point" or "spread", deg). ds, ds_max: arclength steps
    (RMS nodal displacement, mm) of the resolution reported; the check
    repeats everything at half of both. eps_max: end of the global search.
    newton_rtol: corrector tolerance relative to mu L. convergence_rtol:
    allowed relative change of an integral when the steps are halved.
    """

    target_shear: float = 0.20
    opening: str = "point"
    half_angle_deg: float = 15.0
    ds: float = 0.05
    ds_max: float = 0.2
    eps_max: float = 0.12
    newton_rtol: float = 1e-9
    max_steps: int = 400
    convergence_rtol: float = 1e-3

    def __post_init__(self):
        if not 0 < self.target_shear < 1:
            raise ValueError(f"target_shear must lie in (0, 1), got {self.target_shear}")
        if self.opening not in OPENINGS:
            raise ValueError(f"opening must be one of {OPENINGS}, got {self.opening!r}")
        if not 0 < self.ds <= self.ds_max:
            raise ValueError(f"need 0 < ds <= ds_max, got {self.ds}, {self.ds_max}")
        if not 0 < self.eps_max < 0.3:
            raise ValueError(f"eps_max must lie in (0, 0.3), got {self.eps_max}")
        if not 0 < self.convergence_rtol < 1:
            raise ValueError(f"convergence_rtol must lie in (0, 1), got {self.convergence_rtol}")

    def halved(self) -> "EnergyOptions":
        return halved_steps(self)


def halved_steps(options):
    """options (a frozen dataclass with ds, ds_max, max_steps) with both steps halved and twice the steps."""
    return replace(options, ds=0.5 * options.ds, ds_max=0.5 * options.ds_max, max_steps=2 * options.max_steps)


def halved_step_runs(compute: Callable, options, values: Callable[[dict], dict[str, float]], log: Log
                     ) -> tuple[dict, dict, dict[str, float], float]:
    """The halved-step convergence check (`run_energy`, `global_switching.run_global_switching`):
    compute(options) and compute(options.halved()).

    Returns (first result, halved-step result, relative change |b - a| / |b| of each entry of
    values(result) from the first (a) to the halved-step run (b), wall time of the first run in s).
    The halved-step result is the one reported.
    """
    t0 = time.perf_counter()
    first = compute(options)
    first_s = time.perf_counter() - t0
    log("repeating with halved steps (convergence check)")
    half = compute(options.halved())
    a, b = values(first), values(half)
    return first, half, {k: abs(b[k] - a[k]) / abs(b[k]) for k in b}, first_s


# -- quadrature ----------------------------------------------------------------------------

@dataclass(frozen=True)
class PathSegment:
    """A piece of an equilibrium path in traversal order.

    t: increasing path parameter (arclength); u: the controlled displacement
    (mm); F: its work-conjugate force (N/mm); energy: strain energy (N = J/m).
    """

    t: np.ndarray
    u: np.ndarray
    F: np.ndarray
    energy: np.ndarray

    def __post_init__(self):
        n = len(self.t)
        if n < 3 or any(len(a) != n for a in (self.u, self.F, self.energy)):
            raise ValueError("a path segment needs >= 3 points and columns of equal length")
        if np.any(np.diff(self.t) <= 0):
            raise ValueError("the path parameter t must increase strictly")

    def then(self, other: "PathSegment") -> "PathSegment":
        """This segment followed by other (which starts where this one ends)."""
        shift = self.t[-1] - other.t[0]
        return PathSegment(*(np.concatenate([a, b[1:]]) for a, b in
                             ((self.t, other.t + shift), (self.u, other.u), (self.F, other.F),
                              (self.energy, other.energy))))


def path_work(seg: PathSegment, positive_only: bool = False) -> float:
    """int F du along the segment (N = J/m); positive_only: int max(F du/dt, 0) dt.

    For the positive work the quadrature intervals are also split at the sign
    changes of F du/dt (the roots of the splines F and du/dt), so that the kink
    of max(., 0) falls on an interval end and the quadrature keeps the order of
    the splines instead of dropping to second order there."""
    u, F = CubicSpline(seg.t, seg.u), CubicSpline(seg.t, seg.F)
    du = u.derivative()
    x, w = _GAUSS
    nodes = seg.t
    if positive_only:
        roots = np.concatenate([F.roots(extrapolate=False), du.roots(extrapolate=False)])
        roots = roots[np.isfinite(roots) & (roots > seg.t[0]) & (roots < seg.t[-1])]
        nodes = np.union1d(seg.t, roots)
    a, b = nodes[:-1, None], nodes[1:, None]
    t = 0.5 * (a + b) + 0.5 * (b - a) * x[None, :]
    integrand = F(t) * du(t)
    if positive_only:
        integrand = np.maximum(integrand, 0.0)
    return float(np.sum(0.5 * (b - a) * w[None, :] * integrand))


def energy_mismatch(*pieces: PathSegment) -> float:
    """|int F du - Delta E| / max(|Delta E|, |int F du|): work against strain energy (docs/physics.md),
    along consecutive pieces of a path (each integrated with its own splines)."""
    work, dE = sum(path_work(p) for p in pieces), pieces[-1].energy[-1] - pieces[0].energy[0]
    return float(abs(work - dE) / max(abs(dE), abs(work), 1e-300))


# -- (a) global ------------------------------------------------------------------------------

def land_on_readout(problem: LatticeProblem, branch: Branch, key: str, value: float, k: int,
                    options, tol: float) -> tuple[np.ndarray, float]:
    """Equilibrium with readout `key` = value between branch rows k and k + 1 (Illinois on lam)."""
    ad = resolve(problem, options.theta)

    def at(lam):
        w = (lam - branch.lam[k]) / (branch.lam[k + 1] - branch.lam[k])
        x = start_point(ad, (1 - w) * branch.x[k] + w * branch.x[k + 1], lam, options).x
        return x, problem.readouts(x, lam)[key] - value

    a, b = branch.lam[k], branch.lam[k + 1]
    fa, fb = branch.monitor[key][k] - value, branch.monitor[key][k + 1] - value
    side = 0
    for _ in range(60):
        c = (a * fb - b * fa) / (fb - fa)
        x, fc = at(c)
        if abs(fc) <= tol:
            return x, float(c)
        if fc * fb > 0:
            b, fb = c, fc
            fa = 0.5 * fa if side == -1 else fa
            side = -1
        else:
            a, fa = c, fc
            fb = 0.5 * fb if side == 1 else fb
            side = 1
    raise RuntimeError(f"could not land on {key} = {value} between rows {k} and {k + 1}")


# A branch point as `compression_segment` takes it: (arclength s, u_a in mm, readouts of
# `LatticeProblem.readouts`, of which sigma and energy are used).
BranchPoint = tuple[float, float, dict]


def branch_row(branch: Branch, k: int) -> BranchPoint:
    """Row k of a branch as a BranchPoint."""
    return float(branch.s[k]), float(branch.lam[k]), {name: col[k] for name, col in branch.monitor.items()}


def land_first(problem: LatticeProblem, branch: Branch, key: str, value: float, options,
               tol: float = 1e-10) -> tuple[int, np.ndarray, BranchPoint]:
    """The first equilibrium along the branch where readout `key` (e.g. "gamma", "eps") = value,
    landed on exactly (`land_on_readout`; lam must be the branch's parameter in mm).

    Returns (k, x, point): it lies between rows k and k + 1; x is its state and point its
    (s, lam, readouts), s interpolated linearly in lam between the rows.
    RuntimeError when the branch does not reach the value.
    """
    g = branch.monitor[key]
    hits = np.nonzero((g[:-1] - value) * (g[1:] - value) <= 0)[0]
    if not hits.size:
        raise RuntimeError(f"the branch does not reach {key} = {value:g} up to eps = {branch.monitor['eps'][-1]:.4f} "
                           f"(stopped: {branch.stop_reason})")
    k = int(hits[0])
    x, lam = land_on_readout(problem, branch, key, value, k, options, tol)
    w = (lam - branch.lam[k]) / (branch.lam[k + 1] - branch.lam[k])
    return k, x, (float(branch.s[k] + w * (branch.s[k + 1] - branch.s[k])), lam, problem.readouts(x, lam))


def _rows_between(branch: Branch, t0: float, t1: float) -> np.ndarray:
    return np.nonzero((branch.s > t0) & (branch.s < t1))[0]


def _segment(branch: Branch, start: tuple, end: tuple, force: np.ndarray | None = None) -> PathSegment:
    """Rows of a branch strictly between two end states (s, u, F, E), in the order start -> end
    (either direction along the branch): u the branch's parameter, F its conjugate force
    (column `force` of the rows; default: the monitor's F_n, for a delta-controlled branch)."""
    lo, hi = sorted((start[0], end[0]))
    rows = _rows_between(branch, lo, hi)
    if start[0] > end[0]:
        rows = rows[::-1]
    force = branch.monitor["F_n"] if force is None else force
    s = np.concatenate([[start[0]], branch.s[rows], [end[0]]])
    cols = [np.concatenate([[start[i]], col[rows], [end[i]]]) for i, col in
            ((1, branch.lam), (2, force), (3, branch.monitor["energy"]))]
    return PathSegment(np.abs(s - s[0]), *cols)


def compression_segment(branch: Branch, start: BranchPoint, end: BranchPoint, mu_L: float) -> PathSegment:
    """The piece of a compression-controlled branch (lam = u_a, mm) from start to end (points on
    it), with the rows strictly between: u = u_a (mm, > 0 compresses), F = F_a = sigma mu L
    (N/mm per unit depth, > 0 resists compression), energy (J/m); mu_L = mu L (N/mm)."""
    start_, end_ = ((p[0], p[1], p[2]["sigma"] * mu_L, p[2]["energy"]) for p in (start, end))
    return _segment(branch, start_, end_, branch.monitor["sigma"] * mu_L)


def global_actuation(model: LatticeModel, options: EnergyOptions, log: Log) -> dict:
    """(a): the sheared branch from B1 to u_s/L = target_shear; work of F_a from B1."""
    H, L, mu = model.height, model.width, model.spec.material.mu
    lopts = LandscapeOptions(eps_max=options.eps_max, sheared_samples=(options.eps_max,),
                             symmetric_samples=(options.eps_max,), homotopy_eps=options.eps_max,
                             ds=options.ds, ds_max=options.ds_max, newton_rtol=options.newton_rtol,
                             max_steps=options.max_steps)
    tracer = Tracer(model, lopts, log)
    fundamental, fproblem = trace_fundamental(tracer)
    b1 = first_critical_point(fundamental)
    branch = trace_sheared(tracer, fproblem, b1)["sheared_pos"]
    problem = fproblem.with_parameter("u_a", fproblem.state, symmetric=False)
    _, _, end = land_first(problem, branch, "gamma", options.target_shear * L / H, tracer.base)
    seg = compression_segment(branch, branch_row(branch, 0), end, mu * L)
    return {"eps_star": end[1] / H, "eps_B1": b1.lam / H, "segment": seg, "work": path_work(seg),
            "energy_change": seg.energy[-1] - seg.energy[0], "mismatch": energy_mismatch(seg)}


# -- (b) local ---------------------------------------------------------------------------------

def _ends(state) -> tuple:
    return state.s, state.delta, state.F_n, state.energy


def local_actuation(path: ActivePath) -> dict:
    """(b): forward EP1 -> NDLP1 and return ES1 -> NDLP2 on the active path (module docstring)."""
    st = path.states
    pieces = [_segment(path.branches["symmetric_up"], _ends(st["EP1"]), _ends(st["NB1"]))]
    if st["NDLP1"].path == "sheared":
        nb1_on_sheared = (0.0,) + _ends(st["NB1"])[1:]
        pieces.append(_segment(path.branches["sheared"], nb1_on_sheared, _ends(st["NDLP1"])))
    forward = pieces[0] if len(pieces) == 1 else pieces[0].then(pieces[1])
    ret = _segment(path.branches["sheared"], _ends(st["ES1"]), _ends(st["NDLP2"]))
    # Each branch gets its own splines: at NB1 the path turns onto another branch (a kink in
    # t), and one spline through the kink rings, which the positive part of F du/dt picks up.
    return {"forward": forward, "return": ret,
            "forward_work": sum(path_work(p, positive_only=True) for p in pieces),
            "return_work": path_work(ret, positive_only=True),
            "forward_mismatch": energy_mismatch(*pieces), "return_mismatch": energy_mismatch(ret),
            "forward_net_work": sum(path_work(p) for p in pieces), "return_net_work": path_work(ret)}


# -- the whole comparison -----------------------------------------------------------------------

def actuation_energy(spec: ModelSpec, options: EnergyOptions, log: Log) -> dict:
    """Global and local energies at one path resolution (segments included)."""
    model = LatticeModel(spec)
    g = global_actuation(model, options, log)
    log(f"global: eps* = {g['eps_star']:.6f}, work = {g['work']:.6g} J/m")
    aopts = ActiveOptions(eps=g["eps_star"], openings=(options.opening,), half_angle_deg=options.half_angle_deg,
                          ds=options.ds, ds_max=options.ds_max, newton_rtol=options.newton_rtol,
                          max_steps=options.max_steps, authority_gamma=0.0)
    tracer = Tracer(model, aopts.landscape_options(), log)
    path = trace_active(tracer, symmetric_state(tracer), options.opening, aopts)
    loc = local_actuation(path)
    log(f"local: forward {loc['forward_work']:.6g} J/m, return {loc['return_work']:.6g} J/m")
    return {"model": model, "global": g, "local": loc, "path": path}


def run_energy(spec: ModelSpec, options: EnergyOptions = EnergyOptions(), out: Path | None = None,
               log: Log = lambda s: None) -> dict:
    """The local against global energy comparison (docs/physics.md); writes energy.json and energy.png to out."""
    t0 = time.perf_counter()

    def works(run: dict) -> dict[str, float]:
        return {"global": run["global"]["work"], "local_forward": run["local"]["forward_work"],
                "local_return": run["local"]["return_work"]}

    first, half, change, coarse_t = halved_step_runs(lambda o: actuation_energy(spec, o, log), options, works, log)
    g, loc = half["global"], half["local"]
    values = works(half)
    model = half["model"]
    result = {
        "eps_star": g["eps_star"], "eps_B1": g["eps_B1"], "target_shear_us_over_L": options.target_shear,
        "opening": options.opening,
        "global_J_per_m": values["global"],
        "local_forward_J_per_m": values["local_forward"],
        "local_return_J_per_m": values["local_return"],
        "ratio_forward": values["local_forward"] / values["global"],
        "ratio_round_trip": (values["local_forward"] + values["local_return"]) / values["global"],
        "NDLP1_at_NB1": half["path"].states["NDLP1"].path == "symmetric",
        "mesh": model.describe()["mesh"],
        "checks": {
            "work_vs_energy_rel_mismatch": {"global": g["mismatch"], "local_forward": loc["forward_mismatch"],
                                            "local_return": loc["return_mismatch"]},
            "net_work_J_per_m": {"local_forward": loc["forward_net_work"], "local_return": loc["return_net_work"]},
            "halved_step_rel_change": change,
            "converged": bool(max(change.values()) < options.convergence_rtol),
            "eps_star_at_reported_and_double_step": [g["eps_star"], first["global"]["eps_star"]],
        },
        "options": asdict(options),
        "wall_time_s": {"double_step": coarse_t, "total": time.perf_counter() - t0},
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "energy.json", result)
        energy_figure(out / "energy.png", g["segment"], loc["forward"], loc["return"], result)
    log(f"energy done in {result['wall_time_s']['total']:.1f} s")
    return result


def energy_figure(out: Path, glob: PathSegment, forward: PathSegment, ret: PathSegment, result: dict) -> Path:
    """Both force-displacement curves with the work shaded (mN/mm = N/m)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    ax = axes[0]
    ax.plot(glob.u, glob.F * 1e3, color="k")
    ax.fill_between(glob.u, glob.F * 1e3, color="tab:blue", alpha=0.3,
                    label=f"global {result['global_J_per_m'] * 1e3:.3g} mJ/m")
    ax.set_xlabel(r"$u_a$ (mm), from B1")
    ax.set_ylabel(r"$F_a$ (N/m)")
    ax.set_title(f"global: B1 to $u_s/L$ = {result['target_shear_us_over_L']:g} (eps* = {result['eps_star']:.4f})",
                 fontsize=9)
    ax = axes[1]
    for seg, colour, label in ((forward, "tab:orange", "forward EP1 -> NDLP1"),
                               (ret, "tab:green", "return ES1 -> NDLP2")):
        ax.plot(seg.u, seg.F * 1e3, color=colour)
        ax.fill_between(seg.u, seg.F * 1e3, color=colour, alpha=0.3, label=label)
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_xlabel(r"$\delta$ (mm)")
    ax.set_ylabel(r"$F_n$ (N/m)")
    ax.set_title(f"local ({result['opening']} pair): {result['local_forward_J_per_m'] * 1e3:.3g} + "
                 f"{result['local_return_J_per_m'] * 1e3:.3g} mJ/m", fontsize=9)
    for a in axes:
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=130)
    plt.close(fig)
    return out
