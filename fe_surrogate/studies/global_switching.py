"""Global switching of the baseline lattice at the robot's compressions.

The robot's global gait moves one glide between two compressions: eps_low,
below B1 (unbuckled, on the fundamental path), and eps_high, past B1 (on the
sheared branch). `bonded` BCs, the top fixture free to shear (F_s = 0) and
the central hole free (F_n = 0). Procedure (`global_switching`):

1. the fundamental path from eps = 0 to eps_high (mirror-symmetric subspace,
   `landscape.trace_fundamental`); its first critical point is B1, a
   bifurcation point, and eps_low must lie below it;
2. the positive sheared half-branch (gamma > 0) from B1 to eps_high
   (`landscape.trace_sheared`);
3. both ends landed on exactly (`actuation_energy.land_first` on eps), and the
   quasi-static work of the compressive force F_a (N/mm per unit depth, > 0
   resisting compression) from eps_low to eps_high, int F_a du_a
   (`actuation_energy.path_work`): the fundamental piece eps_low -> B1 plus the
   sheared piece B1 -> eps_high, checked against the change of strain energy
   (`energy_mismatch`);
4. the sheared rest states on the way, landed on at the strains ``rest_eps``
   between B1 and eps_high (the curve gamma(eps) that the baseline force law
   must reproduce, `fit --report`);
5. the path itself (`path`: eps, sigma = F_a/(mu L), w and gamma at every
   continuation row of both pieces), from which a load-controlled servo's
   quasi-static cycle is read (it snaps wherever sigma falls along the path).

Reversible: u_a increases strictly along both pieces and every point on them
(but B1 itself) is stable under compression control. Quasi-static unloading
then retraces the path (a supercritical pitchfork has no hysteresis) and gives
the work back, so the servo's positive work per quasi-static cycle is the
loading work.

Read-outs at both ends (the groups of the `fe_surrogate` package docstring):
gamma, delta_bar with delta the force law's opening (the spread pair over
+-half_angle_deg arcs, as `fe_surrogate.law.sampling`), the strain energy E
and w = E/(mu L^2) with L the FE lattice width. `run_global_switching` repeats
everything with halved continuation steps and reports the halved-step run.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from fe_surrogate.studies.actuation_energy import (Log, branch_row, compression_segment, energy_mismatch, halved_step_runs,
                               halved_steps, land_first, path_work)
from fe_surrogate.fem.bcs import spread_opening
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.landscape import (REPORTED, LandscapeOptions, Tracer, check_path_resolution, first_critical_point,
                        trace_fundamental, trace_sheared)
from fe_surrogate.fem.model import LatticeModel, ModelSpec

FORMAT = "fe-global-switching"
FILENAME = "global_switching.json"


@dataclass(frozen=True)
class GlobalSwitchingOptions:
    """eps_low, eps_high: the two compressions u_a/H (0 < eps_low < eps_high < 0.3; eps_low below
    B1, eps_high past it). half_angle_deg: the spread opening that measures delta (deg). ds, ds_max:
    arclength steps (RMS nodal displacement, mm); the check repeats everything at half of both.
    newton_rtol: corrector tolerance relative to mu L. convergence_rtol: allowed relative change of
    the work and of gamma_high when the steps are halved. rest_eps: strains of the sheared rest
    states recorded between B1 and eps_high (each in (eps_low, eps_high); past B1 when run).
    """

    eps_low: float = 0.03
    eps_high: float = 0.0845
    half_angle_deg: float = 15.0
    ds: float = 0.05
    ds_max: float = 0.2
    newton_rtol: float = 1e-9
    max_steps: int = 400
    convergence_rtol: float = 1e-3
    rest_eps: tuple[float, ...] = (0.05, 0.06, 0.08)

    def __post_init__(self):
        if not (math.isfinite(self.eps_low) and math.isfinite(self.eps_high)
                and 0 < self.eps_low < self.eps_high < 0.3):
            raise ValueError(f"need 0 < eps_low < eps_high < 0.3, got {self.eps_low}, {self.eps_high}")
        if not 0 < self.half_angle_deg < 90:
            raise ValueError(f"half_angle_deg must lie in (0, 90), got {self.half_angle_deg}")
        check_path_resolution(self.ds, self.ds_max, self.newton_rtol, self.max_steps)
        if not 0 < self.convergence_rtol < 1:
            raise ValueError(f"convergence_rtol must lie in (0, 1), got {self.convergence_rtol}")
        rest = tuple(sorted({float(e) for e in self.rest_eps}))
        if any(not (math.isfinite(e) and self.eps_low < e < self.eps_high) for e in rest):
            raise ValueError(f"rest_eps must lie in (eps_low, eps_high) = ({self.eps_low}, {self.eps_high}), "
                             f"got {self.rest_eps}")
        object.__setattr__(self, "rest_eps", rest)

    def halved(self) -> "GlobalSwitchingOptions":
        return halved_steps(self)

    def landscape_options(self) -> LandscapeOptions:
        """Paths up to eps_high (landed on exactly), eps_low and eps_high as sample strains."""
        return LandscapeOptions(eps_max=self.eps_high, sheared_samples=(*self.rest_eps, self.eps_high),
                                symmetric_samples=(self.eps_low,), homotopy_eps=self.eps_high, ds=self.ds,
                                ds_max=self.ds_max, newton_rtol=self.newton_rtol, max_steps=self.max_steps)


def global_switching(model: LatticeModel, options: GlobalSwitchingOptions, log: Log) -> dict:
    """Steps 1-3 of the module docstring at one path resolution (segments included).

    Returns eps_B1, sigma_B1, the states "low" and "high" and the "sheared_curve" at rest_eps
    (`_state`s), the pieces "fundamental" and "sheared" (`PathSegment`s), work (J/m, by piece and
    "total"), mismatch, reversible and the rows' stability. ValueError when the model is not bonded
    or eps_low or a rest_eps strain is not on its side of B1; RuntimeError when B1 is not a
    bifurcation point or a path does not reach its end.
    """
    if model.spec.bc != "bonded":
        raise ValueError(f"global switching is computed under bonded BCs, got bc = {model.spec.bc!r}")
    H, L, mu = model.height, model.width, model.spec.material.mu
    tracer = Tracer(model, options.landscape_options(), log)
    fundamental, fproblem = trace_fundamental(tracer, pinpoint=REPORTED)
    b1 = first_critical_point(fundamental)
    if b1.lam <= options.eps_low * H:
        raise ValueError(f"eps_low = {options.eps_low:g} must lie below B1 (eps = {b1.lam / H:.6f}): the low state "
                         "of global switching is on the fundamental path")
    if b1.kind != "bp":
        raise RuntimeError(f"the first critical point of the fundamental path (eps = {b1.lam / H:.6f}) is a "
                           f"{b1.kind}, not the pitchfork B1")
    if options.rest_eps and options.rest_eps[0] * H <= b1.lam:
        raise ValueError(f"rest_eps {options.rest_eps} must lie past B1 (eps = {b1.lam / H:.6f}): they are "
                         "strains of the sheared branch")
    k_low, x_low, low = land_first(fproblem, fundamental, "eps", options.eps_low, tracer.base)
    at_b1 = (b1.s, b1.lam, fproblem.readouts(b1.x, b1.lam))
    sheared = trace_sheared(tracer, fproblem, b1, pinpoint=REPORTED)["sheared_pos"]
    problem = fproblem.with_parameter("u_a", fproblem.state, symmetric=False)
    k_high, x_high, high = land_first(problem, sheared, "eps", options.eps_high, tracer.base)
    pieces = {"fundamental": compression_segment(fundamental, low, at_b1, mu * L),
              "sheared": compression_segment(sheared, branch_row(sheared, 0), high, mu * L)}
    # rows the path passes: fundamental rows k_low .. before B1, sheared rows after B1 .. k_high + 1
    stable = {"fundamental": bool(np.all(fundamental.n_negative[k_low:b1.index] == 0)),
              "sheared": bool(np.all(sheared.n_negative[1:k_high + 2] == 0))}
    monotonic = all(bool(np.all(np.diff(seg.u) > 0)) for seg in pieces.values())
    opening = spread_opening(model.mesh, options.half_angle_deg)
    curve = []
    for eps in options.rest_eps:
        k, x, point = land_first(problem, sheared, "eps", eps, tracer.base)
        curve.append(_state(problem, x, point, opening, model, bool(np.all(sheared.n_negative[1:k + 2] == 0))))
    work = {name: path_work(seg) for name, seg in pieces.items()}
    work["total"] = work["fundamental"] + work["sheared"]
    path = {name: _path_rows(seg, branch, H, L, mu) for (name, seg), branch in zip(pieces.items(), (fundamental, sheared))}
    return {"eps_B1": b1.lam / H, "sigma_B1": at_b1[2]["sigma"], "path": path,
            "states": {"low": _state(fproblem, x_low, low, opening, model, stable["fundamental"]),
                       "high": _state(problem, x_high, high, opening, model, stable["sheared"])},
            "sheared_curve": curve,
            "pieces": pieces, "work": work, "mismatch": energy_mismatch(pieces["fundamental"], pieces["sheared"]),
            "reversible": monotonic and all(stable.values()), "stable": stable, "monotonic_in_eps": monotonic}


def _path_rows(seg, branch, H: float, L: float, mu: float) -> dict[str, list[float]]:
    """The rows of a path piece (u_a increasing) as eps = u_a/H, sigma = F_a/(mu L), w = E/(mu L^2) and gamma
    (the branch's readout, interpolated linearly in u_a between its rows): the load-displacement curve under
    which a load-controlled servo's quasi-static path is read (crawler.report.fe_modes)."""
    order = np.argsort(branch.lam)
    gamma = np.interp(seg.u, branch.lam[order], branch.monitor["gamma"][order])
    return {"eps": (seg.u / H).tolist(), "sigma": (seg.F / (mu * L)).tolist(), "w": (seg.energy / (mu * L ** 2)).tolist(),
            "gamma": gamma.tolist()}


def _state(problem, x: np.ndarray, point, opening, model: LatticeModel, stable: bool) -> dict:
    """JSON record of a landed end state: eps, gamma, sigma, delta (mm), delta_bar = delta/(2r), the
    point-pair hole closure (mm), energy (J/m), w = E/(mu L^2), and the stability of its path's rows."""
    r = point[2]
    delta = opening.value(problem.displacement(x, point[1]))
    return {"eps": float(r["eps"]), "gamma": float(r["gamma"]), "sigma": float(r["sigma"]), "delta_mm": delta,
            "delta_bar": delta / (2.0 * model.spec.geometry.r), "hole_closure_mm": float(r["hole_closure_mm"]),
            "energy_J_per_m": float(r["energy"]), "w": float(r["energy"]) / _energy_scale(model),
            "stable": stable}


def _energy_scale(model: LatticeModel) -> float:
    """mu L^2 (N = J/m per unit w)."""
    return model.spec.material.mu * model.width ** 2


def run_global_switching(spec: ModelSpec, options: GlobalSwitchingOptions = GlobalSwitchingOptions(),
                         out: Path | None = None, log: Log = lambda s: None) -> dict:
    """`global_switching` with the halved-step check; writes out/global_switching.json (the record returned)."""
    t0 = time.perf_counter()
    model = LatticeModel(spec)

    def checked(run: dict) -> dict[str, float]:
        return {"work": run["work"]["total"], "gamma_high": run["states"]["high"]["gamma"]}

    first, half, change, first_s = halved_step_runs(lambda o: global_switching(model, o, log), options, checked, log)
    scale = _energy_scale(model)
    low, high = half["states"]["low"], half["states"]["high"]
    result = {
        "format": FORMAT, "version": 1,
        "about": "quasi-static global switching of the baseline lattice (bonded BCs, shear and hole free: F_s = "
                 "F_n = 0): fundamental state at eps_low, positive sheared state at eps_high, and the work of the "
                 "compressive force from eps_low to eps_high; w = E/(mu L^2) per unit depth, L = FE lattice width",
        "eps_low": options.eps_low, "eps_high": options.eps_high,
        "eps_B1": half["eps_B1"], "sigma_B1": half["sigma_B1"],
        "states": {"low": low, "high": high},
        "sheared_curve": half["sheared_curve"],
        "path": half["path"],
        "stride_gamma": abs(high["gamma"] - low["gamma"]),
        "work_J_per_m": half["work"],
        "work_bar": {k: v / scale for k, v in half["work"].items()},
        "energy_change_bar": high["w"] - low["w"],
        "reversible": half["reversible"],
        "energy_scale_N": scale, "width_mm": model.width, "height_mm": model.height,
        "two_r_mm": 2.0 * spec.geometry.r,
        "model": model.describe(),
        "checks": {
            "work_vs_energy_rel_mismatch": half["mismatch"],
            "halved_step_rel_change": change,
            "converged": bool(max(change.values()) < options.convergence_rtol),
            "eps_B1_at_reported_and_double_step": [half["eps_B1"], first["eps_B1"]],
            "stable_rows": half["stable"], "monotonic_in_eps": half["monotonic_in_eps"],
        },
        "options": asdict(options),
        "wall_time_s": {"double_step": first_s, "total": time.perf_counter() - t0},
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / FILENAME, result)
    log(f"global switching done in {result['wall_time_s']['total']:.1f} s")
    return result
