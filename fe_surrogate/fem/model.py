"""One FE model of one lattice design: geometry + mesh + material + assembler.

`ModelSpec` says what the model is (frozen, hashable, JSON-describable);
`LatticeModel` builds it once (mesh, assembler with its sparsity pattern) and
hands out boundary conditions and continuation problems on it.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from fe_surrogate.fem.assembly import Assembler
from fe_surrogate.fem.bcs import LatticeBC, bonded, point_opening, sliding, spread_opening
from fe_surrogate.fem.geometry import LatticeGeometry
from fe_surrogate.fem.lattice_problem import LatticeProblem, LatticeState
from fe_surrogate.fem.material import NeoHookean
from fe_surrogate.fem.mesh import Mesh, MeshOptions, lattice_mesh

# Default mesh: the cheapest whose eps_B1 is within 0.5 % of the finest mesh of
# the study printed by `python -m fe_surrogate bench` (see README): order 3,
# level 2 of the arc_factor-3 family, 13.2k DOFs, eps_B1 0.09 % above the
# finest mesh (33.8k DOFs).
DEFAULT_ORDER = 3
DEFAULT_LEVEL = 2
DEFAULT_ARC_FACTOR = 3
BOUNDARY_CONDITIONS = ("sliding", "bonded")


@dataclass(frozen=True)
class ModelSpec:
    """What defines an FE model of the lattice.

    geometry: hole layout (mm); mesh: mesh options; material: Neo-Hookean
    (MPa); bc: "sliding" (reference FE study) or "bonded" (robot, rig).
    """

    geometry: LatticeGeometry = field(default_factory=LatticeGeometry)
    mesh: MeshOptions = field(default_factory=lambda: MeshOptions.refinement(
        DEFAULT_LEVEL, order=DEFAULT_ORDER, arc_factor=DEFAULT_ARC_FACTOR))
    material: NeoHookean = field(default_factory=NeoHookean)
    bc: str = "sliding"

    def __post_init__(self):
        if self.bc not in BOUNDARY_CONDITIONS:
            raise ValueError(f"bc must be one of {BOUNDARY_CONDITIONS}, got {self.bc!r}")

    @classmethod
    def default(cls, bc: str = "sliding", order: int | None = None, level: int | None = None,
                arc_factor: int | None = None) -> "ModelSpec":
        """Baseline lattice on the default mesh, optionally another member of the
        `MeshOptions.refinement` families (order, level, arc_factor)."""
        mesh = MeshOptions.refinement(DEFAULT_LEVEL if level is None else level,
                                      order=DEFAULT_ORDER if order is None else order,
                                      arc_factor=DEFAULT_ARC_FACTOR if arc_factor is None else arc_factor)
        return cls(mesh=mesh, bc=bc)


class LatticeModel:
    """The built model: `mesh`, `assembler`, and factories for BCs and problems."""

    def __init__(self, spec: ModelSpec, mesh: Mesh | None = None):
        self.spec = spec
        self.mesh = lattice_mesh(spec.geometry, spec.mesh) if mesh is None else mesh
        self.assembler = Assembler(self.mesh, spec.material)
        self._bcs: dict[tuple, LatticeBC] = {}

    @property
    def height(self) -> float:
        return self.spec.geometry.height

    @property
    def width(self) -> float:
        return self.spec.geometry.width

    def boundary(self, *, shear: str = "free", opening: str | None = None,
                 opening_mode: str = "control", half_angle_deg: float = 15.0) -> LatticeBC:
        """The spec's BC with an optional central-hole opening.

        opening: None, "point" (pair at the top/bottom points) or "spread"
        (pair spread over +-half_angle_deg arcs); opening_mode: "control"
        (delta prescribed) or "load" (force pair "F_n").
        """
        key = (shear, opening, opening_mode, half_angle_deg)
        if key not in self._bcs:
            if opening is None:
                functional = None
            elif opening == "point":
                functional = point_opening(self.mesh)
            elif opening == "spread":
                functional = spread_opening(self.mesh, half_angle_deg)
            else:
                raise ValueError(f"opening must be None, 'point' or 'spread', got {opening!r}")
            if self.spec.bc == "sliding":
                if shear != "free":
                    raise ValueError("sliding BCs leave the top edge free to shear")
                bc = sliding(self.mesh, opening=functional, opening_mode=opening_mode)
            else:
                bc = bonded(self.mesh, shear=shear, opening=functional, opening_mode=opening_mode)
            self._bcs[key] = bc
        return self._bcs[key]

    def problem(self, parameter: str, state: LatticeState, *, bc: LatticeBC | None = None,
                symmetric: bool = False, stop_on_contact: bool = True) -> LatticeProblem:
        return LatticeProblem(self.assembler, self.boundary() if bc is None else bc, parameter,
                              state, symmetric=symmetric, stop_on_contact=stop_on_contact)

    def describe(self) -> dict:
        """JSON-ready description: mesh (order, elements, dofs), material, geometry, bc."""
        return {
            "bc": self.spec.bc,
            "mesh": {"order": self.mesh.order, "elements": int(self.mesh.n_elements),
                     "nodes": int(self.mesh.n_nodes), "dofs": int(self.mesh.n_dofs),
                     "options": asdict(self.spec.mesh)},
            "material": {"model": "compressible Neo-Hookean, plane strain",
                         "W": "mu/2 (I1 - 3) - mu ln J + lambda/2 (ln J)^2, I1 = tr(F^T F) + 1",
                         "mu_MPa": self.spec.material.mu, "nu": self.spec.material.nu,
                         "lambda_MPa": self.spec.material.lame_lambda},
            "geometry": asdict(self.spec.geometry),
        }

    def zero_state(self, bc: LatticeBC | None = None) -> np.ndarray:
        return np.zeros((self.boundary() if bc is None else bc).space.n_red)
