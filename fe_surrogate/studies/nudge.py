"""Passive modal nudging: imperfections x_nudge = x0 + eta u_bar (docs/physics.md).

u_bar is the nodal displacement field of a chosen equilibrium, normalised to
unit Euclidean norm over all nodal displacement DOFs (so eta, in mm, depends
on the mesh: ||u||_2 grows like the square root of the number of nodes). The
mesh-independent measure of a nudge is the change of the central hole's
top-to-bottom distance it makes, ``eta * (u_bar_y(top) - u_bar_y(bottom))``
in mm (negative: the hole is squashed) and in % of the hole diameter 2r.

* `Nudge`: a typed record (mode, source eps, eta, mesh, closure, field),
  saved as ``.npz`` (field) plus ``.json`` (everything else).
* `symmetric_mode_state`: the reference mode, the symmetric ("polarized")
  mode on its isolated branch at eps = 0.0502 (homotopy, then continuation
  down the principal half of the branch).
* `NudgeFamily`: the lattice as a two-parameter problem R(q, lam, eta) on the
  nudged geometries (protocol of `fe_surrogate.continuation.critical`),
  sharing one sparsity pattern (`Assembler.with_mesh`).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from fe_surrogate.fem.bcs import LatticeBC, point_opening
from fe_surrogate.continuation import Branch
from fe_surrogate.studies.landscape import Tracer, find_symmetric_state
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState
from fe_surrogate.fem.mesh import Mesh
from fe_surrogate.fem.model import LatticeModel

__all__ = ["Nudge", "NudgeFamily", "antisymmetric_fraction", "describe_mesh", "field_from_states",
           "nudged_mesh", "symmetric_mode_state"]

# A field is mirror-symmetric if its antisymmetric part is below this fraction of its norm.
SYMMETRY_TOL = 1e-9


def describe_mesh(mesh: Mesh, options: dict | None = None) -> dict:
    """JSON-ready mesh description (order, elements, nodes, dofs, and the options if given)."""
    d = {"order": int(mesh.order), "elements": int(mesh.n_elements), "nodes": int(mesh.n_nodes),
         "dofs": int(mesh.n_dofs)}
    return d if options is None else {**d, "options": dict(options)}


def antisymmetric_fraction(mesh: Mesh, u: np.ndarray) -> float:
    """|u - S u| / (2 |u|) of a nodal field (N, 2) under the mirror about the vertical centre line.

    (S u)_x(i) = -u_x(m(i)), (S u)_y(i) = u_y(m(i)), m = ``mesh.mirror_nodes()``;
    0 for a mirror-symmetric field, 1 for an antisymmetric one.
    """
    u = np.asarray(u, dtype=float).reshape(mesh.n_nodes, 2)
    m = mesh.mirror_nodes()
    su = np.column_stack([-u[m, 0], u[m, 1]])
    return float(np.linalg.norm(u - su) / (2 * np.linalg.norm(u)))


@dataclass(frozen=True, eq=False)
class Nudge:
    """An imperfection eta * u_bar of a lattice mesh.

    mode: name of the source equilibrium or mode (e.g. "symmetric", "B1_mode").
    source_eps: compression of the source equilibrium (None for a critical mode).
    eta: amplitude (mm) in the unit-norm field's mesh (see ``mesh``).
    mesh: description of the mesh the field lives on (`describe_mesh`).
    closure_per_eta_mm: change of the central hole's top-to-bottom distance
        per unit eta (mm/mm; < 0: the nudge squashes the hole).
    hole_diameter_mm: 2r of the central hole.
    field: u_bar (N, 2), unit Euclidean norm over all 2N nodal DOFs.
    """

    mode: str
    source_eps: float | None
    eta: float
    mesh: dict
    closure_per_eta_mm: float
    hole_diameter_mm: float
    field: np.ndarray = field(repr=False)

    def __post_init__(self):
        f = np.array(self.field, dtype=float)
        if f.ndim != 2 or f.shape[1] != 2:
            raise ValueError(f"Nudge.field must have shape (N, 2), got {f.shape}")
        if not np.all(np.isfinite(f)) or abs(np.linalg.norm(f) - 1.0) > 1e-9:
            raise ValueError(f"Nudge.field must be finite with unit norm, got norm {np.linalg.norm(f):.6g}")
        if not np.isfinite(self.eta):
            raise ValueError(f"Nudge.eta must be finite, got {self.eta}")
        if not self.hole_diameter_mm > 0:
            raise ValueError(f"Nudge.hole_diameter_mm must be > 0, got {self.hole_diameter_mm}")
        f.setflags(write=False)
        object.__setattr__(self, "field", f)
        object.__setattr__(self, "eta", float(self.eta))

    @classmethod
    def from_displacement(cls, mode: str, u: np.ndarray, mesh: Mesh, eta: float = 0.0,
                          source_eps: float | None = None, mesh_options: dict | None = None) -> "Nudge":
        """Normalise the nodal displacement u ((2N,) interleaved or (N, 2), mm) of an equilibrium on mesh."""
        u = np.asarray(u, dtype=float)
        if u.size != mesh.n_dofs:
            raise ValueError(f"displacement has {u.size} values, the mesh has {mesh.n_dofs} DOFs")
        norm = np.linalg.norm(u)
        if not (np.isfinite(norm) and norm > 0):
            raise ValueError("cannot normalise a zero or non-finite displacement field")
        u_bar = u.reshape(mesh.n_nodes, 2) / norm
        opening = point_opening(mesh)
        radius = mesh.holes[mesh.central_hole].radius
        return cls(mode, None if source_eps is None else float(source_eps), eta,
                   describe_mesh(mesh, mesh_options), opening.value(u_bar.ravel()), 2.0 * radius, u_bar)

    @property
    def closure_mm(self) -> float:
        """Change of the central hole's top-to-bottom distance made by the nudge (mm)."""
        return self.eta * self.closure_per_eta_mm

    @property
    def closure_pct(self) -> float:
        """closure_mm in % of the hole diameter 2r."""
        return 100.0 * self.closure_mm / self.hole_diameter_mm

    def with_eta(self, eta: float) -> "Nudge":
        return replace(self, eta=float(eta))

    def with_closure(self, closure_mm: float) -> "Nudge":
        """The same mode at the amplitude whose hole-distance change is closure_mm."""
        if self.closure_per_eta_mm == 0:
            raise ValueError(f"mode {self.mode!r} does not change the central hole's height")
        return self.with_eta(closure_mm / self.closure_per_eta_mm)

    def displacement(self) -> np.ndarray:
        """eta * u_bar, (N, 2) mm."""
        return self.eta * self.field

    def apply(self, mesh: Mesh) -> Mesh:
        """The nudged mesh x0 + eta u_bar (ValueError if it does not fit the mesh or inverts elements)."""
        return nudged_mesh(mesh, [self])

    def summary(self) -> dict:
        return {"mode": self.mode, "source_eps": self.source_eps, "eta": self.eta, "eta_unit": "mm",
                "mesh": self.mesh, "closure_mm": self.closure_mm, "closure_pct": self.closure_pct,
                "closure_per_eta_mm": self.closure_per_eta_mm, "hole_diameter_mm": self.hole_diameter_mm}

    def save(self, path) -> None:
        """Write ``path.npz`` (the field) and ``path.json`` (the summary)."""
        base = Path(path).with_suffix("")
        base.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(base.with_suffix(".npz"), field=self.field)
        base.with_suffix(".json").write_text(json.dumps(self.summary(), indent=1))

    @classmethod
    def load(cls, path) -> "Nudge":
        base = Path(path).with_suffix("")
        d = json.loads(base.with_suffix(".json").read_text())
        with np.load(base.with_suffix(".npz")) as data:
            f = data["field"]
        return cls(d["mode"], d["source_eps"], d["eta"], d["mesh"], d["closure_per_eta_mm"],
                   d["hole_diameter_mm"], f)


def nudged_mesh(mesh: Mesh, nudges: Sequence[Nudge]) -> Mesh:
    """mesh moved by the sum of the nudges' displacements (e.g. a symmetric nudge plus a sheared bias)."""
    total = np.zeros_like(mesh.nodes)
    for n in nudges:
        if n.field.shape != mesh.nodes.shape:
            raise ValueError(f"nudge {n.mode!r} has a field of shape {n.field.shape}, the mesh has "
                             f"{mesh.nodes.shape} nodes: it belongs to another mesh")
        total += n.displacement()
    return mesh.perturbed(total)


def field_from_states(path, key: str = "symmetric@eps=0.0502") -> np.ndarray:
    """A nodal displacement field (2N,) from a landscape's ``states.npz``."""
    with np.load(Path(path)) as data:
        if key not in data.files:
            raise KeyError(f"{key!r} not in {path}; available: {sorted(data.files)}")
        return np.array(data[key])


def symmetric_mode_state(tracer: Tracer, fundamental: Branch, eps: float = 0.0502) -> tuple[np.ndarray, dict]:
    """Nodal displacement (2N,) of the symmetric mode on its isolated branch at compression eps.

    fundamental: the tracer's fundamental path (`landscape.trace_fundamental`,
    with its target at the homotopy strain). The symmetric state is found
    there (`landscape.find_symmetric_state`) and its branch followed down to
    eps, which must be reached before any fold (the principal half).
    Returns the field (mm) and a record of the state (eps, sigma, hole closure...).
    """
    model, opts = tracer.model, tracer.options
    if not 0 < eps < opts.homotopy_eps:
        raise ValueError(f"eps must lie in (0, homotopy_eps = {opts.homotopy_eps}), got {eps}")
    load_bc = model.boundary(opening="point", opening_mode="load")
    load_problem = model.problem("u_a", LatticeState({"u_a": 0.0}, {"F_n": 0.0}), bc=load_bc, symmetric=True)
    q0, how = find_symmetric_state(tracer, fundamental, load_problem)
    u_h = opts.homotopy_eps * model.height
    problem = load_problem.with_parameter("u_a", LatticeState({"u_a": u_h}, {"F_n": 0.0}))
    down = tracer.trace("symmetric down", problem, q0, u_h,
                        tracer.options_for(ds=-opts.ds, lam_min=eps * model.height))
    if down.stop_reason != "lam_min" or down.points("fold"):
        raise RuntimeError(f"the symmetric branch did not reach eps = {eps} on its principal half "
                           f"(stopped: {down.stop_reason}, folds: {len(down.points('fold'))})")
    record = {k: float(v) for k, v in problem.readouts(down.x[-1], down.lam[-1]).items()}
    record.update(found_by=how, n_negative=int(down.n_negative[-1]))
    return problem.displacement(down.x[-1], down.lam[-1]), record


class NudgeFamily:
    """The lattice on the geometries x0 + eta u_bar as a two-parameter problem.

    State q and parameter lam as in `LatticeProblem` (default: lam = u_a, mm,
    every other control/load as in ``state``); eta in mm. One `LatticeProblem`
    per eta (cached), all sharing the BCs and the sparsity pattern of
    ``model.assembler``. ``mirror`` exists for mirror-symmetric fields only
    (the imperfect lattice is then Z2-equivariant for every eta).
    """

    _CACHE = 8  # problems kept (a Newton step of an extended system evaluates 3 etas)

    def __init__(self, model: LatticeModel, field: np.ndarray, *, bc: LatticeBC | None = None,
                 parameter: str = "u_a", state: LatticeState | None = None, stop_on_contact: bool = True):
        f = np.asarray(field, dtype=float)
        if f.shape != model.mesh.nodes.shape:
            raise ValueError(f"field must have the mesh's shape {model.mesh.nodes.shape}, got {f.shape}")
        self.model, self.field = model, f
        self.base = model.problem(parameter, state or LatticeState({"u_a": 0.0}), bc=bc,
                                  stop_on_contact=stop_on_contact)
        self.symmetric_field = antisymmetric_fraction(model.mesh, f) <= SYMMETRY_TOL
        self._problems: dict[float, LatticeProblem] = {}
        self.inner_weights = self.base.inner_weights

    def mesh_at(self, eta: float) -> Mesh:
        return self.model.mesh.perturbed(float(eta) * self.field)

    def problem_at(self, eta: float, *, symmetric: bool = False) -> LatticeProblem:
        """The `LatticeProblem` of the lattice nudged by eta (cached unless symmetric)."""
        eta = float(eta)
        if symmetric:
            self._require_symmetry()
            return LatticeProblem(self._problem(eta).assembler, self.base.bc, self.base.parameter,
                                  self.base.state, symmetric=True, stop_on_contact=self.base.stop_on_contact)
        return self._problem(eta)

    def _problem(self, eta: float) -> LatticeProblem:
        p = self._problems.get(eta)
        if p is None:
            if eta == 0.0:
                p = self.base
            else:
                assembler = self.model.assembler.with_mesh(self.mesh_at(eta))
                p = LatticeProblem(assembler, self.base.bc, self.base.parameter, self.base.state,
                                   stop_on_contact=self.base.stop_on_contact)
            if len(self._problems) >= self._CACHE:
                self._problems.pop(next(iter(self._problems)))
            self._problems[eta] = p
        return p

    # -- two-parameter protocol -------------------------------------------------------
    def residual(self, q, lam, eta):
        return self._problem(float(eta)).residual(q, lam)

    def linearize(self, q, lam, eta):
        return self._problem(float(eta)).linearize(q, lam)

    @property
    def mirror(self):
        """S q, the mirror image of a reduced state (mirror-symmetric fields only)."""
        self._require_symmetry()
        return self.base.mirror

    def _require_symmetry(self) -> None:
        if not self.symmetric_field:
            raise ValueError("the nudge field is not mirror-symmetric: the nudged lattice has no Z2 symmetry")

    def monitor(self, q, lam, eta):
        return self._problem(float(eta)).readouts(q, lam)

    def stop(self, q, lam, eta):
        return self._problem(float(eta)).stop(q, lam)

    def displacement(self, q, lam) -> np.ndarray:
        return self.base.displacement(q, lam)

