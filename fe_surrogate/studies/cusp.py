"""The cusp of passive modal nudging: the locus of B1 against the nudge amplitude (docs/physics.md).

Procedure (`run_cusp`):

1. baseline fundamental path (mirror-symmetric subspace) and its B1, a
   symmetry-breaking pitchfork with an antisymmetric (sheared) mode;
2. the nudge mode: the symmetric mode on its isolated branch at
   eps = ``mode_eps`` (homotopy, `nudge.symmetric_mode_state`), normalised to
   unit Euclidean norm over all nodal DOFs;
3. the locus of B1 on the nudged lattices x0 + eta u_bar, traced directly in
   eta by continuation of the Werner-Spence system (symmetric state,
   antisymmetric null vector, `continuation.critical.pitchfork_system`)
   from the baseline B1 at eta = 0. The nudge keeps the mirror symmetry, so
   B1 stays a symmetry-breaking pitchfork. The locus turns in eta at the
   cusp, where B1 meets B2; past the turn it is the locus of B2, traced back
   to eta = 0 where it ends on the baseline B2.

The cusp is reported as eta (mm, on this mesh) and mesh-independently as the
nudge's change of the central hole's top-to-bottom distance (mm, % of 2r);
eps_cusp, sigma_cusp are the compression and load of the critical state there.

Outputs in ``out``: cusp.json, locus.npz/.json (the locus as a `Branch`; rows
of x are Werner-Spence states), nudge.npz/.json (the mode at the cusp
amplitude), cusp.png (eps and sigma of the critical point against eta and
against the hole closure).
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from fe_surrogate.continuation import Branch
from fe_surrogate.continuation.critical import CriticalOptions, critical_locus, pitchfork_system
from fe_surrogate.numerics.jsonio import write_json
from fe_surrogate.studies.landscape import LandscapeOptions, Tracer, first_critical_point, trace_fundamental
from fe_surrogate.fem.model import LatticeModel, ModelSpec
from fe_surrogate.studies.nudge import Nudge, NudgeFamily, symmetric_mode_state

__all__ = ["CuspOptions", "locus_figure", "locus_table", "run_cusp"]

Log = Callable[[str], None]


def _landscape_defaults() -> LandscapeOptions:
    # Only what the nudge mode needs: the fundamental path up to the homotopy strain.
    return LandscapeOptions(eps_max=0.08, homotopy_eps=0.08, sheared_samples=(0.08,), symmetric_samples=(0.08,))


@dataclass(frozen=True)
class CuspOptions:
    """Settings of the cusp procedure.

    mode_eps: compression of the symmetric-mode equilibrium used as the nudge.
    landscape: options of the baseline paths (fundamental, homotopy).
    ds, ds_max: arclength steps of the locus in the metric
        sqrt(|dq|_rms^2 + du_a^2 + deta^2) (mm).
    max_steps: steps of the locus.
    past_cusp: trace the locus past its turn back to eta = 0 (the B2 locus);
        False stops at the first step after the cusp.
    fd_step: relative finite-difference step of the extended system's derivatives.
    """

    mode_eps: float = 0.0502
    landscape: LandscapeOptions = field(default_factory=_landscape_defaults)
    ds: float = 0.05
    ds_max: float = 0.4
    max_steps: int = 200
    past_cusp: bool = True
    fd_step: float = 6e-6

    def __post_init__(self):
        if not 0 < self.mode_eps < self.landscape.homotopy_eps:
            raise ValueError(f"mode_eps must lie in (0, landscape.homotopy_eps = {self.landscape.homotopy_eps}),"
                             f" got {self.mode_eps}")
        if not 0 < self.ds <= self.ds_max:
            raise ValueError(f"need 0 < ds <= ds_max, got {self.ds}, {self.ds_max}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 2):
            raise ValueError(f"max_steps must be an int >= 2, got {self.max_steps}")
        CriticalOptions(fd_step=self.fd_step)  # checks fd_step


class _StopAfterCusp:
    """Wraps the extended system: ends the locus one step after its eta turned (past_cusp=False)."""

    def __init__(self, system):
        self._system, self._eta_max = system, -math.inf

    def __getattr__(self, name):
        return getattr(self._system, name)

    def stop(self, y, eta):
        if eta < self._eta_max:
            return "past the cusp"
        self._eta_max = eta
        return self._system.stop(y, eta)


def locus_table(locus: Branch, nudge: Nudge) -> dict[str, np.ndarray]:
    """Columns of the locus: eta (mm), the nudge's hole closure (mm, %), and the critical state's
    eps, sigma, gamma and hole closure (mm)."""
    closure = locus.lam * nudge.closure_per_eta_mm
    return {"eta": locus.lam, "nudge_closure_mm": closure,
            "nudge_closure_pct": 100.0 * closure / nudge.hole_diameter_mm,
            **{k: locus.monitor[k] for k in ("eps", "sigma", "gamma", "hole_closure_mm")}}


def run_cusp(spec: ModelSpec, options: CuspOptions = CuspOptions(), out: Path | None = None,
             log: Log = lambda s: None) -> dict:
    """Trace the B1 locus against the symmetric-mode nudge amplitude and locate the cusp.

    Returns the cusp.json record; writes the outputs listed in the module
    docstring to ``out`` (if given). Raises RuntimeError if B1 is not a
    symmetry-breaking pitchfork or the locus does not turn.
    """
    t_start = time.perf_counter()
    model = LatticeModel(spec)
    H = model.height
    log(f"lattice {spec.bc}: {model.mesh.n_elements} elements of order {model.mesh.order}, "
        f"{model.mesh.n_dofs} DOFs")
    tracer = Tracer(model, options.landscape, log)
    fundamental, fproblem = trace_fundamental(tracer)
    b1 = first_critical_point(fundamental)
    if b1.kind != "bp" or fproblem.symmetry_of(b1.null_vector) != "antisymmetric":
        raise RuntimeError(f"B1 is not a symmetry-breaking pitchfork (kind {b1.kind!r}, "
                           f"{fproblem.symmetry_of(b1.null_vector)} mode)")
    b1_rec = {k: float(v) for k, v in fproblem.readouts(b1.x, b1.lam).items() if k in ("eps", "sigma")}
    log(f"baseline B1 at eps = {b1_rec['eps']:.6f}, sigma = {b1_rec['sigma']:.6f}")

    u_mode, mode_rec = symmetric_mode_state(tracer, fundamental, options.mode_eps)
    mode = Nudge.from_displacement("symmetric", u_mode, model.mesh, 0.0, source_eps=options.mode_eps,
                                   mesh_options=asdict(spec.mesh))
    log(f"nudge mode: symmetric state at eps = {options.mode_eps} (hole closure "
        f"{mode_rec['hole_closure_mm']:.4f} mm), u_bar closes the hole by {mode.closure_per_eta_mm:.5g} mm per mm "
        f"of eta; t = {time.perf_counter() - t_start:.1f} s")

    t_locus = time.perf_counter()
    family = NudgeFamily(model, mode.field)
    critical = CriticalOptions(fd_step=options.fd_step, x_scale=1.0,
                               eta_scale=1.0 / float(np.abs(mode.field).max()))  # eta moving nodes by <= 1 mm
    system, y0 = pitchfork_system(family, b1, 0.0, critical)
    locus_options = replace(tracer.base, ds=options.ds, ds_max=options.ds_max, max_steps=options.max_steps,
                            lam_min=0.0, lam_max=math.inf, targets=())

    def progress(info):
        m = info["monitor"]
        log(f"  [B1 locus] step {info['step']:3d}  eta={info['lam']:.5f} mm  "
            f"closure={info['lam'] * mode.closure_per_eta_mm:+.5f} mm  eps={m['eps']:.6f}  "
            f"sigma={m['sigma']:.6f}  newton={info['iterations']}")

    traced = system if options.past_cusp else _StopAfterCusp(system)
    locus = critical_locus(traced, y0, 0.0, locus_options, callback=progress)
    t_locus = time.perf_counter() - t_locus
    folds = locus.points("fold")
    if not folds:
        raise RuntimeError(f"the B1 locus did not turn in eta (stopped: {locus.stop_reason}, "
                           f"eta up to {locus.lam.max():.5g} mm)")
    cusp = folds[0]
    x_c, _, lam_c = system.unpack(cusp.x)
    at_cusp = family.monitor(x_c, lam_c, cusp.lam)
    nudge = mode.with_eta(cusp.lam)
    log(f"cusp at eta = {cusp.lam:.6g} mm: hole closure {nudge.closure_mm:.5f} mm "
        f"({nudge.closure_pct:.4f} % of 2r), eps = {at_cusp['eps']:.6f}, sigma = {at_cusp['sigma']:.6f}")

    table = locus_table(locus, mode)
    result = {
        "eta_cusp": cusp.lam,
        "eta_unit": "mm: amplitude of the unit-norm (all nodal DOFs) nudge field on this mesh",
        "hole_closure_mm": nudge.closure_mm,
        "hole_closure_pct": nudge.closure_pct,
        "eps_cusp": float(at_cusp["eps"]),
        "sigma_cusp": float(at_cusp["sigma"]),
        "cusp": {"bracket_eta": list(cusp.bracket_lam), "bracket_s": list(cusp.bracket_s),
                 "precision_s": cusp.precision, "converged": cusp.converged,
                 "critical_state_hole_closure_mm": float(at_cusp["hole_closure_mm"]),
                 "critical_state_gamma": float(at_cusp["gamma"])},
        "mesh": model.describe()["mesh"],
        "bc": spec.bc,
        "baseline_B1": b1_rec,
        "end_of_locus": _end_record(locus, table),
        "nudge": nudge.summary(),
        "nudge_source_state": mode_rec,
        "locus": {k: v.tolist() for k, v in table.items()},
        "locus_stop_reason": locus.stop_reason,
        "options": asdict(options),
        "wall_time_s": {"locus": t_locus, "total": time.perf_counter() - t_start},
    }
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "cusp.json", result)
        locus.save(out / "locus")
        nudge.save(out / "nudge")
        locus_figure(out / "cusp.png", table, result, f"{spec.bc} BCs, order {model.mesh.order}, "
                     f"{model.mesh.n_dofs} DOFs")
    log(f"cusp done in {result['wall_time_s']['total']:.1f} s (locus {t_locus:.1f} s)")
    return result


def _end_record(locus: Branch, table: dict) -> dict:
    """The last locus point; at eta = 0 after the turn it is the baseline B2."""
    return {"eta": float(locus.lam[-1]), "eps": float(table["eps"][-1]), "sigma": float(table["sigma"][-1]),
            "is_baseline_B2": bool(locus.stop_reason == "lam_min" and locus.lam[-1] == 0.0)}


def locus_figure(path: Path, table: dict, result: dict, title: str) -> Path:
    """eps and sigma of the critical point against eta (top) and the nudge's hole closure (bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    cusp_pct = result["hole_closure_pct"]
    for row, (xkey, xlabel, x_cusp) in enumerate((
            ("eta", r"nudge amplitude $\eta$ (mm, this mesh)", result["eta_cusp"]),
            ("nudge_closure_pct", "nudge: central-hole height change (% of 2r)", cusp_pct))):
        for col, (ykey, ylabel, y_cusp) in enumerate((
                ("eps", r"critical $\varepsilon = u_a/H$", result["eps_cusp"]),
                ("sigma", r"critical $\sigma = F_a/(L\mu)$", result["sigma_cusp"]))):
            ax = axes[row, col]
            ax.plot(table[xkey], table[ykey], "-o", ms=2.5, lw=1.4, color="#1f5fbf")
            ax.plot(x_cusp, y_cusp, "k*", ms=11, label="cusp (B1 = B2)")
            ax.annotate("B1", (table[xkey][0], table[ykey][0]), xytext=(5, -10), textcoords="offset points")
            if result["end_of_locus"]["is_baseline_B2"]:
                ax.annotate("B2", (table[xkey][-1], table[ykey][-1]), xytext=(5, 2), textcoords="offset points")
            ax.set_xlabel(xlabel)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"locus of the symmetry-breaking pitchfork against the symmetric-mode nudge\n{title}")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)

