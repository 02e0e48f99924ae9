"""The FE lattice as a continuation problem.

`LatticeProblem` adapts an `Assembler` (strain energy and its derivatives in
the full nodal displacement vector u) and a `ReducedSpace` (u = T q +
sum_c mu_c G_c) to the small protocol of `fe_surrogate.continuation`: the
state is the reduced vector q, and the one continuation parameter ``lam`` is
either a control (a prescribed displacement such as "u_a", "u_s" or "delta",
in mm) or the amplitude of an external load (a force pair per unit depth, in
N/mm).  Every other control and load keeps the value given at construction.

Residual (N/mm):  R(q, lam) = T^T (f_int(u) - sum_j P_j f_j),
with P_j the load amplitudes and f_j their unit load vectors.

Read-outs (`monitor`): eps = u_a/H, gamma = u_s/H, sigma = F_a/(L mu),
energy (N = J/m), F_n (N/mm, positive pushes the central hole open), delta
(mm), the central hole's top-to-bottom distance change (mm, positive = the
hole opens) and the contact gap (mm; negative once hole walls pass through
each other).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.bcs import LatticeBC
from fe_surrogate.fem.contact import contact_gap


@dataclass(frozen=True)
class LatticeState:
    """Values of all controls and load amplitudes, one of them the parameter.

    `controls` maps control names ("u_a", "u_s", "delta") to prescribed
    values in mm; `loads` maps load names to amplitudes in N/mm.
    """

    controls: Mapping[str, float] = field(default_factory=dict)
    loads: Mapping[str, float] = field(default_factory=dict)

    def with_value(self, name: str, value: float) -> "LatticeState":
        if name in self.controls:
            return replace(self, controls={**self.controls, name: float(value)})
        if name in self.loads:
            return replace(self, loads={**self.loads, name: float(value)})
        raise KeyError(f"{name!r} is neither a control nor a load of this state")

    def value(self, name: str) -> float:
        if name in self.controls:
            return float(self.controls[name])
        if name in self.loads:
            return float(self.loads[name])
        raise KeyError(f"{name!r} is neither a control nor a load of this state")


class LatticeProblem:
    """Continuation problem of the lattice in one parameter.

    Parameters
    ----------
    assembler, bc:
        The FE model and its boundary conditions (`bc.space` is the
        reduced space; `bc.loads` the named unit load vectors).
    parameter:
        Name of the control or load used as the continuation parameter.
    state:
        Values of all controls and loads (the parameter's entry is ignored
        and replaced by ``lam`` in every call).
    symmetric:
        Restrict Newton updates to the mirror-symmetric subspace (for
        symmetric branches; docs/physics.md).
    stop_on_contact:
        End branches where hole walls would touch (self-contact is not
        modelled).
    """

    is_symmetric = True  # the tangent of a hyperelastic potential

    def __init__(self, assembler: Assembler, bc: LatticeBC, parameter: str,
                 state: LatticeState, *, symmetric: bool = False,
                 stop_on_contact: bool = True):
        space = bc.space
        missing = [c for c in space.controls if c not in state.controls]
        if missing:
            raise ValueError(f"no value given for controls {missing}")
        unknown = [n for n in state.loads if n not in bc.loads]
        if unknown:
            raise ValueError(f"unknown loads {unknown}; this BC has {sorted(bc.loads)}")
        if parameter not in state.controls and parameter not in state.loads:
            raise ValueError(
                f"parameter {parameter!r} must be one of the controls "
                f"{sorted(state.controls)} or loads {sorted(state.loads)}")
        self.assembler = assembler
        self.bc = bc
        self.space = space
        self.parameter = parameter
        self.state = state
        self.symmetric = symmetric
        self.stop_on_contact = stop_on_contact
        self._param_is_control = parameter in state.controls
        self._load_vectors = {n: bc.loads[n] for n in state.loads}
        if symmetric:
            perm, sign = space.reduced_mirror(assembler.mesh.mirror_nodes())
            self._mirror_perm, self._mirror_sign = perm, sign
        mesh = assembler.mesh
        geo = mesh.geometry
        self._height = geo.height if geo is not None else np.ptp(mesh.nodes[:, 1])
        self._width = geo.width if geo is not None else np.ptp(mesh.nodes[:, 0])
        self._mu = assembler.material.mu

    # -- parameter handling -------------------------------------------------
    def state_at(self, lam: float) -> LatticeState:
        return self.state.with_value(self.parameter, lam)

    def displacement(self, q: np.ndarray, lam: float) -> np.ndarray:
        """Full nodal displacement vector u (mm) of reduced state q."""
        return self.space.expand(q, self.state_at(lam).controls)

    def _external(self, lam: float) -> np.ndarray | None:
        loads = self.state_at(lam).loads
        f = None
        for name, amp in loads.items():
            if amp != 0.0:
                term = amp * self._load_vectors[name]
                f = term if f is None else f + term
        return f

    # -- protocol ---------------------------------------------------------------
    def residual(self, q: np.ndarray, lam: float) -> np.ndarray:
        f = self.assembler.internal_force(self.displacement(q, lam))
        ext = self._external(lam)
        if ext is not None:
            f = f - ext
        return self.space.reduce(f)

    def linearize(self, q: np.ndarray, lam: float):
        u = self.displacement(q, lam)
        _, f, K = self.assembler.linearize(u)
        ext = self._external(lam)
        if ext is not None:
            f = f - ext
        R = self.space.reduce(f)
        J = self.space.reduce_matrix(K)
        if self._param_is_control:
            dR = self.space.reduce(K @ self.space.G[self.parameter])
        else:
            dR = -self.space.reduce(self._load_vectors[self.parameter])
        return R, J, dR

    @property
    def inner_weights(self) -> np.ndarray:
        """Metric of the arclength: the mean square over the reduced DOFs (mm^2),
        so a step's size reads as a typical nodal displacement change."""
        return np.full(self.space.n_red, 1.0 / self.space.n_red)

    def project(self, dq: np.ndarray) -> np.ndarray:
        if not self.symmetric:
            return dq
        return self.mirror_symmetric_part(dq)

    def mirror_symmetric_part(self, q: np.ndarray) -> np.ndarray:
        """(q + S q)/2 with S the mirror operator about the vertical centre line."""
        perm, sign = self._mirror_ops()
        return 0.5 * (q + sign * q[perm])

    def mirror(self, q: np.ndarray) -> np.ndarray:
        """S q: the mirror image of reduced state q."""
        perm, sign = self._mirror_ops()
        return sign * q[perm]

    def _mirror_ops(self):
        if not hasattr(self, "_mirror_perm"):
            self._mirror_perm, self._mirror_sign = self.space.reduced_mirror(
                self.assembler.mesh.mirror_nodes())
        return self._mirror_perm, self._mirror_sign

    def symmetry_of(self, q: np.ndarray) -> str:
        """Classify a mode as "symmetric" or "antisymmetric" (mirror about x = L/2)."""
        sym = np.linalg.norm(self.mirror_symmetric_part(q))
        anti = np.linalg.norm(q - self.mirror_symmetric_part(q))
        return "symmetric" if sym >= anti else "antisymmetric"

    def readouts(self, q: np.ndarray, lam: float) -> dict[str, float]:
        """Physical read-outs of an equilibrium (see module docstring)."""
        state = self.state_at(lam)
        u = self.displacement(q, lam)
        energy, f = self.assembler.energy_and_force(u)
        controls = state.controls
        bc = self.bc
        out = {"energy": energy}
        out["eps"] = controls["u_a"] / self._height
        out["sigma"] = self.space.reaction("u_a", f) / (self._width * self._mu)
        out["gamma"] = bc.shear_displacement(u) / self._height
        out["delta"] = bc.opening_value(u)
        out["hole_closure_mm"] = bc.central_hole_distance_change(u)
        if "delta" in controls:
            out["F_n"] = self.space.reaction("delta", f)
        else:
            out["F_n"] = float(sum(state.loads.get(n, 0.0) for n in bc.opening_loads))
        out["contact_gap"] = contact_gap(self.assembler.mesh, u)
        return out

    def monitor(self, q: np.ndarray, lam: float) -> dict[str, float]:
        return self.readouts(q, lam)

    def stop(self, q: np.ndarray, lam: float) -> str | None:
        if self.stop_on_contact and contact_gap(self.assembler.mesh,
                                                self.displacement(q, lam)) <= 0.0:
            return "contact"
        return None

    def with_parameter(self, parameter: str, state: LatticeState, *,
                       symmetric: bool | None = None) -> "LatticeProblem":
        """Same model and BCs, another parameter / state."""
        return LatticeProblem(self.assembler, self.bc, parameter, state,
                              symmetric=self.symmetric if symmetric is None else symmetric,
                              stop_on_contact=self.stop_on_contact)
