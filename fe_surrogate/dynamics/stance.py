"""FE rest states of the gaits' stances, reached along the force law's own sampling route.

A stance state is a rest state of the bonded lattice at a compression eps: u_a held, the top
fixture free along x (F_s = 0) and the bellow slack (F_n = 0). It is reached by continuation
only (never a cold start), the route on which the law was sampled
(fe_surrogate.law.sampling): compression along the fundamental path with the shear and the
opening free (inside the mirror-symmetric subspace for a mirror-symmetric design); then, if
the target is sheared, the shear u_s and then the spread opening delta swept to the target
values with all three controls held; finally the state is released (shear and opening free)
and corrected by Newton to the exact rest state. The result is checked: reactions F_s, F_n
zero to the Newton tolerance and no negative eigenvalue of the released tangent.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fe_surrogate.continuation import ContinuationOptions, continuation
from fe_surrogate.dynamics.reduction import controlled_bc
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.model import LatticeModel
from fe_surrogate.numerics.newton import NewtonOptions, newton
from fe_surrogate.studies.active import n_negative, restrict

__all__ = ["StanceTarget", "StanceState", "reach_stance"]

_SWEEP_MIN_GAMMA = 0.01  # below this shear the fundamental state is the target itself


@dataclass(frozen=True)
class StanceTarget:
    """Where a stance is: name, compression eps and the (gamma, delta_bar) it should land near."""

    name: str
    eps: float
    gamma: float
    delta_bar: float


@dataclass(frozen=True, eq=False)
class StanceState:
    """A reached rest state: full displacement u (mm, scale 1) and its read-outs."""

    target: StanceTarget
    u: np.ndarray
    gamma: float
    delta_bar: float
    n_negative: int
    residual: float

    def describe(self) -> dict:
        return {"name": self.target.name, "eps": self.target.eps, "gamma": self.gamma,
                "delta_bar": self.delta_bar, "target_gamma": self.target.gamma,
                "target_delta_bar": self.target.delta_bar, "n_negative": self.n_negative,
                "residual_N_per_mm": self.residual}


def _options(lam0: float, lam1: float, newton_opts: NewtonOptions, ds: float) -> ContinuationOptions:
    lo, hi = min(lam0, lam1), max(lam0, lam1)
    return ContinuationOptions(ds=ds if lam1 > lam0 else -ds, ds_min=1e-7, ds_max=4 * ds, max_steps=600,
                               lam_min=lo, lam_max=hi, targets=(lam1,), detect=False, newton=newton_opts)


def _landed(branch, lam1: float, what: str) -> np.ndarray:
    if not np.isclose(branch.lam[-1], lam1, rtol=0, atol=1e-9 * max(1.0, abs(lam1))):
        raise RuntimeError(f"{what}: continuation stopped at {branch.lam[-1]:.6g} before {lam1:.6g} "
                           f"({branch.stop_reason})")
    return branch.x[-1]


def reach_stance(model: LatticeModel, target: StanceTarget, *, symmetric_spine: bool,
                 half_angle_deg: float = 15.0, newton_rtol: float = 1e-9, ds: float = 0.1) -> StanceState:
    """The rest state of `target` on `model` (bonded), by the route in the module docstring."""
    H, two_r = model.height, 2.0 * model.spec.geometry.r
    mu_L = model.spec.material.mu * model.width
    nopts = NewtonOptions(atol=newton_rtol * mu_L, rtol=0.0, xtol=1e-10, max_iter=20, max_backtracks=4)
    free_bc = model.boundary(shear="free", opening="spread", opening_mode="load", half_angle_deg=half_angle_deg)
    u_a = target.eps * H
    spine = model.problem("u_a", LatticeState({"u_a": 0.0}, {"F_n": 0.0}), bc=free_bc, symmetric=symmetric_spine)
    q = _landed(continuation(spine, model.zero_state(free_bc), 0.0, _options(0.0, u_a, nopts, ds)), u_a, "spine")
    u = spine.displacement(q, u_a)
    if abs(target.gamma - free_bc.shear_displacement(u) / H) > _SWEEP_MIN_GAMMA:
        bc = controlled_bc(model, half_angle_deg)
        controls = {"u_a": u_a, "u_s": free_bc.shear_displacement(u), "delta": bc.opening.value(u)}
        for name, value in (("u_s", target.gamma * H), ("delta", target.delta_bar * two_r)):
            problem = model.problem(name, LatticeState(dict(controls)), bc=bc)
            q = _landed(continuation(problem, restrict(bc, u, controls), controls[name],
                                     _options(controls[name], value, nopts, ds)), value, f"{target.name}: {name} sweep")
            controls[name] = value
            u = problem.displacement(q, value)
    release = model.problem("u_a", LatticeState({"u_a": u_a}, {"F_n": 0.0}), bc=free_bc)
    result = newton(lambda x: release.linearize(x, u_a)[:2], restrict(free_bc, u, {"u_a": u_a}), nopts)
    result.raise_if_failed()
    q = result.x
    u = release.displacement(q, u_a)
    return StanceState(target, u, free_bc.shear_displacement(u) / H, free_bc.opening.value(u) / two_r,
                       n_negative(release, q, u_a), float(np.linalg.norm(release.residual(q, u_a))))
