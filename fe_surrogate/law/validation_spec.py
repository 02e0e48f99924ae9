"""What a fitted law is validated against: the goals, where each design is validated, the FE
model and design a law belongs to, the comparison's settings and its relative errors.

Shared by the fit (`fe_surrogate.law.pipeline`, which compares every candidate as the report does)
and the report (`fe_surrogate.law.report`, `fe_surrogate.law.validation_local`,
`fe_surrogate.law.validation_global`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import MeshOptions
from fe_surrogate.fem.model import ModelSpec
from fe_surrogate.law.force_law import ASSETS_DIR, ForceLaw
from fe_surrogate.studies.design import Design, baseline_design, load_design
from fe_surrogate.studies.landscape import check_path_resolution

# The law's goals (relative errors): held-out forces (of the force scale) and, against direct FE,
# resting states, switching forces and the work of one switch each way.
GOALS = {"force_rms_rel": 0.01, "force_max_rel": 0.03, "rest_state_rel_err": 0.01,
         "switch_force_rel_err": 0.03, "switch_work_rel_err": 0.03}
SWITCHING_KEYS = ("rest_state_rel_err", "switch_force_rel_err", "switch_work_rel_err")
# How each design is validated against FE: where the robot uses it. The robot's design drives the
# local gait (bellow switching, `fe_surrogate.law.validation_local`); the baseline the global gait
# (compression switching, `fe_surrogate.law.validation_global`).
VALIDATION = {"robot": "local", "baseline": "global"}
ROBOT_DESIGN = ASSETS_DIR / "robot_design"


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


# Components of a rest state compared per state (`component_errors`): the shear, the opening and
# the compressive force sigma = F_a/(mu L) (where the FE record has it); the hole and shear forces
# vanish at a rest state on both sides.
REST_COMPONENTS = ("gamma", "delta_bar", "sigma")
# |FE value| below which a component's relative error is not formed (it vanishes, as the shear
# of an unbuckled state, or nearly: its absolute error is given).
VANISHING = 1e-2


def component_errors(states: list[dict]) -> tuple[list[dict], dict]:
    """Per state and component, the law against FE. ``states``: {"state", "eps", "fe": {component:
    value}, "law": {component: value} or None} (None: the law has no such state). Returns the rows
    ({"state", "eps", "component", "fe", "law", "abs_err", "rel_err"}; rel_err None where the FE
    value is below VANISHING or the law has no state) and the worst rel_err per component of
    REST_COMPONENTS (None where none was formed)."""
    rows = []
    for s in states:
        for key in REST_COMPONENTS:
            fe = s["fe"].get(key)
            if fe is None:
                continue
            law = None if s["law"] is None else s["law"][key]
            rows.append({"state": s["state"], "eps": s["eps"], "component": key, "fe": fe, "law": law,
                         "abs_err": None if law is None else float(abs(law - fe)),
                         "rel_err": rel_err(law, fe) if abs(fe) >= VANISHING else None})
    return rows, {key: worst([r["rel_err"] for r in rows if r["component"] == key]) for key in REST_COMPONENTS}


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
