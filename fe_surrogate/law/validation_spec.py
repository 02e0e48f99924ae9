"""What a fitted law is validated against: the goals, where each design is validated, the FE
model and design a law belongs to, the comparison's settings and its relative errors.

Shared by the fit (`fe_surrogate.law.pipeline`, which compares every candidate as the report does)
and the report (`fe_surrogate.law.report`, `fe_surrogate.law.validation_local`,
`fe_surrogate.law.validation_global`).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import MeshOptions
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw, OutOfDomainWarning
from fe_surrogate.studies.design import Design, baseline_design, load_design
from fe_surrogate.studies.landscape import check_path_resolution

# The law's goals (relative errors): held-out forces (of the force scale) and, against direct FE,
# resting states, switching forces and the work of one switch each way.
# ``rest_state_component_rel_err``: the worst over every compared rest state and every component of
# it (gamma, delta_bar, sigma; `component_errors`), so that no coordinate of a state the gaits rest
# in hides behind a norm or behind the one coordinate a state is known by.
GOALS = {"force_rms_rel": 0.01, "force_max_rel": 0.03, "rest_state_rel_err": 0.01,
         "rest_state_component_rel_err": 0.01, "switch_force_rel_err": 0.03, "switch_work_rel_err": 0.03}
SWITCHING_KEYS = ("rest_state_rel_err", "rest_state_component_rel_err", "switch_force_rel_err",
                  "switch_work_rel_err")
# How each design is validated against FE: where the robot uses it. The robot's design drives the
# local gait (bellow switching, `fe_surrogate.law.validation_local`); the baseline the global gait
# (compression switching, `fe_surrogate.law.validation_global`).
VALIDATION = {"robot": "local", "baseline": "global"}
ROBOT_DESIGN = ASSETS_DIR / "robot_design"


def shipped_local_reference(name: str, symmetric_only: bool = False):
    """Where a design's direct-FE record is shipped, written by ``fit --design NAME --report DIR`` into DIR
    under the same file name: of its local switching (`fe_surrogate.law.validation_local.fe_reference`,
    <name>_switching/<name>_fe_reference.json; the robot's validation) or, with symmetric_only, of its
    symmetric rest states alone (`fe_surrogate.law.validation_local.fe_symmetric_rest`,
    <name>_rest/<name>_rest_reference.json; the baseline's, `fe_surrogate.law.validation_global`)."""
    if symmetric_only:
        return ASSETS_DIR / "fe" / f"{name}_rest" / f"{name}_rest_reference.json"
    return ASSETS_DIR / "fe" / f"{name}_switching" / f"{name}_fe_reference.json"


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
    eval_calls, repeats: timing of the law's evaluation (calls per repeat; median over repeats).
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
        for name in ("eval_calls", "repeats"):
            if not (isinstance(getattr(self, name), int) and getattr(self, name) >= 1):
                raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")


def rel_err(a: float | None, b: float) -> float | None:
    """|a - b| / |b|, None when a is None (the law has no such state)."""
    return None if a is None else float(abs(a - b) / abs(b))


def worst(errors: list[float | None]) -> float | None:
    """Largest computed error (None if none was computed; missing ones are counted separately)."""
    errors = [e for e in errors if e is not None]
    return float(max(errors)) if errors else None


# Components of a rest state compared per state (`component_errors`): the shear gamma, the opening
# delta_bar and the compressive force sigma = F_a/(mu L), the rest state's one non-zero force (where
# the FE record has it). The shear and hole forces vanish at a rest state on both sides (the law's
# rest state is a root of dw/dgamma = dw/ddelta_bar = 0), and eps is the compression both are held
# at: those have no error of their own. What the law's shear and hole forces are AT the FE state
# is the cause of its state errors, given beside them (`law_residual`).
REST_COMPONENTS = ("gamma", "delta_bar", "sigma")
# A component vanishes at a state when its FE value is below this fraction of the component's range
# over the compared states: the shear of a symmetric state, zero by the mirror symmetry or, for the
# biased robot design, 3e-4 to 2e-3 against a range of 0.24 (0.1-0.8 %). Its relative error is then
# ill-posed and is formed against that range instead (`component_errors`). Every component with a
# size of its own is well above it (the smallest, the baseline's unbuckled delta_bar, is 8 % of its
# range) and is held to its own size.
VANISHING_FRACTION = 0.01


def component_errors(states: list[dict]) -> tuple[list[dict], dict, list[dict]]:
    """Per state and component, the law against FE.

    ``states``: {"state", "eps", "fe": {component: value or None}, "law": {component: value} or None
    (the law has no such state), optional "law_residual" (`law_residual`)}. The error of a component
    c at a state is |law - FE| / scale with scale = |FE| (the plain relative error), except where the
    FE value vanishes (below VANISHING_FRACTION of c's range over the states, max - min of its FE
    values): there scale = that range. Physically: a component that is zero by symmetry (the shear of
    the symmetric state) has no size of its own; what a gait sees of its error is against how far the
    component moves between the states the gait uses (the stride is gamma(ES1) - gamma(EP1)). The
    floor applies only to vanishing values; every other component is held to its own size.

    Returns (rows, worst, by_state): rows {"state", "eps", "component", "fe", "law", "abs_err", "scale",
    "scale_kind" ("|FE|" or "range"), "rel_err"} (rel_err None where the law has no state or the scale
    is 0); the worst rel_err per component of REST_COMPONENTS (None where none was formed); per state
    {"state", "eps", "rel_err" (its worst component), "components" {component: rel_err},
    "law_residual"}.
    """
    ranges = {}
    for key in REST_COMPONENTS:
        values = [s["fe"][key] for s in states if s["fe"].get(key) is not None]
        ranges[key] = float(max(values) - min(values)) if values else 0.0
    rows, by_state = [], []
    for s in states:
        per = {}
        for key in REST_COMPONENTS:
            fe = s["fe"].get(key)
            if fe is None:
                continue
            law = None if s["law"] is None else s["law"][key]
            own = abs(fe) >= VANISHING_FRACTION * ranges[key] and fe != 0.0
            scale = float(abs(fe)) if own else ranges[key]
            abs_err = None if law is None else float(abs(law - fe))
            rel = None if abs_err is None or scale == 0.0 else abs_err / scale
            rows.append({"state": s["state"], "eps": s["eps"], "component": key, "fe": fe, "law": law,
                         "abs_err": abs_err, "scale": scale, "scale_kind": "|FE|" if own else "range",
                         "rel_err": rel})
            per[key] = rel
        by_state.append({"state": s["state"], "eps": s["eps"], "rel_err": worst(list(per.values())),
                         "components": per, "law_residual": s.get("law_residual")})
    worst_by = {key: worst([r["rel_err"] for r in rows if r["component"] == key]) for key in REST_COMPONENTS}
    return rows, worst_by, by_state


def summarise_errors(out: dict, states: list[dict]) -> None:
    """The worst errors of a comparison `out` (its "rest_states", "switch_forces" and "switch_work"
    rows), written into it: rest_state_rel_err, the `component_errors` of `states` (rows, worst by
    component, by state) and their worst, rest_state_component_rel_err, switch_force_rel_err and
    switch_work_rel_err."""
    out["rest_state_rel_err"] = worst([r["rel_err"] for r in out["rest_states"]])
    (out["rest_state_components"], out["rest_state_rel_err_by_component"],
     out["rest_state_errors_by_state"]) = component_errors(states)
    out["rest_state_component_rel_err"] = worst(list(out["rest_state_rel_err_by_component"].values()))
    out["switch_force_rel_err"] = worst([r["rel_err"] for r in out["switch_forces"]])
    out["switch_work_rel_err"] = worst([r["rel_err"] for r in out["switch_work"]])


def failed_by_missing(cmp: dict) -> tuple[str, ...]:
    """The goals a comparison `cmp` fails whatever its errors: both rest-state goals when the law has no
    stable state where FE has one (cmp["missing"] not empty), else none."""
    return ("rest_state_rel_err", "rest_state_component_rel_err") if cmp["missing"] else ()


def rest_state_entry(law: ForceLaw, state: str, eps: float, fe: dict, law_state: tuple[float, float] | None) -> dict:
    """One state of `component_errors`: FE's components (those of REST_COMPONENTS it has), the law's
    rest state ``law_state`` = (gamma, delta_bar) at eps (None: the law has none) with its compressive
    force sigma = (dw/deps) L/H, and the law's residual forces at FE's state (`law_residual`)."""
    geo = LatticeGeometry(**law.metadata["geometry"])
    comps = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutOfDomainWarning)  # the validations flag the law's paths outside
        if law_state is not None:
            g, d = (float(x) for x in law_state)
            comps = {"gamma": g, "delta_bar": d,
                     "sigma": float(law.evaluate(eps, g, d).dw_deps) * geo.width / geo.height}
        residual = law_residual(law, geo, eps, fe["gamma"], fe["delta_bar"])
    return {"state": state, "eps": float(eps), "fe": {k: fe.get(k) for k in REST_COMPONENTS}, "law": comps,
            "law_residual": residual}


def law_residual(law: ForceLaw, geo: LatticeGeometry, eps: float, gamma: float, delta_bar: float) -> dict:
    """The law's shear and hole forces at an FE rest state, where FE has none, and the shift of the
    state they cause: F_s/(mu L) = dw/dgamma L/H and F_n/(mu L) = dw/ddelta_bar L/(2r) (per unit depth,
    positive shears forward / opens the hole), and the Newton step -K^-1 (dw/dgamma, dw/ddelta_bar)
    with K the law's Hessian in (gamma, delta_bar): to first order the law's rest state minus FE's
    (None where K is singular).
    `geo`: the law's geometry (its metadata's). A soft opening mode (small d2w/ddelta_bar^2) turns a small
    force error into a large delta_bar one."""
    v = law.evaluate(eps, gamma, delta_bar)
    r = np.array([float(v.dw_dgamma), float(v.dw_ddelta_bar)])
    k = np.asarray(law.hessian(eps, gamma, delta_bar), dtype=float)[1:, 1:]
    try:
        shift = [float(x) for x in -np.linalg.solve(k, r)]
    except np.linalg.LinAlgError:  # a singular Hessian (a fold at the FE state): no first-order shift
        shift = [None, None]
    return {"F_s_bar": float(r[0] * geo.width / geo.height), "F_n_bar": float(r[1] * geo.width / (2 * geo.r)),
            "k_delta_delta": float(k[1, 1]), "shift_gamma": shift[0], "shift_delta_bar": shift[1]}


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


def law_half_angle(law: ForceLaw) -> float:
    """Half angle (deg) of the spread force pair the law was sampled with, from its metadata."""
    try:
        return float(law.metadata["sampling"]["half_angle_deg"])
    except (KeyError, TypeError):
        raise ValueError("force law metadata has no sampling.half_angle_deg (the spread pair it was "
                         "sampled with)") from None
