"""Boundary conditions of the lattice (docs/physics.md) as reduced spaces.

Sign conventions (all per unit depth; u in mm, forces in N/mm, energy in N):
  * "u_a" (mm): compression; the top edge moves by u_y = -u_a, so u_a > 0
    compresses. F_a = space.reaction("u_a", f_int) = dE/du_a > 0 under
    compression. eps = u_a/H, sigma = F_a/(L mu).
  * "u_s" (mm): horizontal displacement of the top edge (its midpoint for
    `sliding`), positive to +x; gamma = u_s/H. For `bonded` the reaction
    F_s = dE/du_s is the horizontal force the top fixture exerts on the lattice.
  * "delta" (mm): opening of the central hole, delta = coeffs . u[dofs] (for
    the point pair: u_y(top point) - u_y(bottom point)), positive = the hole
    opens vertically. F_n = reaction of "delta" = dE/d delta, positive when the
    pair pushes the hole open; under force control the external load is
    F_n * opening.load_vector(n_dofs), whose work is F_n delta.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
from scipy.optimize import brentq

from fe_surrogate.fem.constraints import ConstraintBuilder, ReducedSpace
from fe_surrogate.fem.element import LagrangeLine, gauss_legendre_line

__all__ = ["OpeningFunctional", "LatticeBC", "point_opening", "spread_opening", "sliding", "bonded"]

_ARC_QUADRATURE = 10  # Gauss points per (partial) wall edge; |dx/ds| is not polynomial


@dataclass(frozen=True, eq=False)
class OpeningFunctional:
    """Vertical opening of the central hole, delta = coeffs . u[dofs] (mm).

    dofs: u_y DOFs of the wall nodes involved; coeffs: their weights (sum +1
    over the top arc, -1 over the bottom arc). top_node, bottom_node: the wall
    nodes nearest the top and bottom points (the top one's u_y is the DOF
    eliminated when delta is a control). half_angle_deg: 0 for the point pair.
    """

    dofs: np.ndarray
    coeffs: np.ndarray
    top_node: int
    bottom_node: int
    half_angle_deg: float

    @property
    def slave_dof(self) -> int:
        """DOF eliminated by the "delta" combination constraint (top point's u_y)."""
        return 2 * self.top_node + 1

    def value(self, u: np.ndarray) -> float:
        """delta (mm) of the full displacement u."""
        return float(self.coeffs @ np.asarray(u)[self.dofs])

    def load_vector(self, n_dofs: int) -> np.ndarray:
        """Unit force pair (N/mm per unit F_n), positive pushing the hole open; work = F_n delta."""
        f = np.zeros(n_dofs)
        f[self.dofs] = self.coeffs
        return f


def _central_wall(mesh):
    if mesh.central_hole is None:
        raise ValueError("the mesh has no central hole")
    hole = mesh.holes[mesh.central_hole]
    if not hole.full:
        raise ValueError("the central hole must be a full hole")
    return hole


def _relative_angle(points: np.ndarray, centre: np.ndarray, theta0: float) -> np.ndarray:
    """Angle of points about centre, measured from theta0, wrapped to (-pi, pi]."""
    d = points - centre
    return np.angle(np.exp(1j * (np.arctan2(d[..., 1], d[..., 0]) - theta0)))


def _nearest_wall_node(mesh, hole, theta0: float) -> int:
    phi = _relative_angle(mesh.nodes[hole.nodes], hole.centre, theta0)
    return int(hole.nodes[np.argmin(np.abs(phi))])


def point_opening(mesh) -> OpeningFunctional:
    """delta = u_y(top point) - u_y(bottom point) of the central hole."""
    hole = _central_wall(mesh)
    top = _nearest_wall_node(mesh, hole, 0.5 * np.pi)
    bottom = _nearest_wall_node(mesh, hole, -0.5 * np.pi)
    return OpeningFunctional(np.array([2 * top + 1, 2 * bottom + 1]), np.array([1.0, -1.0]), top, bottom, 0.0)


def _arc_weights(mesh, hole, theta0: float, half_angle: float) -> dict[int, float]:
    """Consistent nodal loads of a unit-total uniform line load on the wall arc |phi| <= half_angle."""
    line = LagrangeLine(mesh.order)
    t, w = gauss_legendre_line(_ARC_QUADRATURE)
    weights: dict[int, float] = {}
    for edge in hole.edges:
        x = mesh.nodes[edge]  # (p+1, 2)

        def phi(s: float) -> float:
            return float(_relative_angle(line.shape(np.array([s]))[0] @ x, hole.centre, theta0))

        if np.min(np.abs(_relative_angle(x, hole.centre, theta0))) > 0.5 * np.pi:
            continue  # far side of the hole: phi may wrap at +-pi there
        ends = np.array([phi(-1.0), phi(1.0)])
        lo, hi = (-1.0, 1.0) if ends[0] <= ends[1] else (1.0, -1.0)  # s where phi is smallest / largest
        if max(ends) < -half_angle or min(ends) > half_angle:
            continue
        s_a = lo if phi(lo) >= -half_angle else brentq(lambda s: phi(s) + half_angle, lo, hi, xtol=1e-14)
        s_b = hi if phi(hi) <= half_angle else brentq(lambda s: phi(s) - half_angle, lo, hi, xtol=1e-14)
        s0, s1 = min(s_a, s_b), max(s_a, s_b)
        s = s0 + 0.5 * (t + 1.0) * (s1 - s0)
        jac = np.linalg.norm(line.grad(s) @ x, axis=1)  # |dx/ds|, mm
        loads = line.shape(s).T @ (w * jac * 0.5 * (s1 - s0))
        for node, value in zip(edge, loads):
            weights[int(node)] = weights.get(int(node), 0.0) + float(value)
    total = sum(weights.values())
    return {node: value / total for node, value in weights.items()}


def spread_opening(mesh, half_angle_deg: float) -> OpeningFunctional:
    """Opening of the central hole by a pair spread over two wall arcs.

    Each arc spans +-half_angle_deg about the top (bottom) point, as seen
    from the hole's nominal centre; on it acts a uniform vertical line load
    per unit reference arc length with unit total force (up on the top arc,
    down on the bottom arc). coeffs are its consistent nodal loads, so delta
    is the work-conjugate mean opening. 0 < half_angle_deg < 90.
    """
    if not (np.isfinite(half_angle_deg) and 0.0 < half_angle_deg < 90.0):
        raise ValueError(f"spread_opening: half_angle_deg must lie in (0, 90), got {half_angle_deg!r}")
    hole = _central_wall(mesh)
    alpha = np.deg2rad(half_angle_deg)
    top = _arc_weights(mesh, hole, 0.5 * np.pi, alpha)
    bottom = _arc_weights(mesh, hole, -0.5 * np.pi, alpha)
    nodes = np.array(list(top) + list(bottom), dtype=np.int64)
    coeffs = np.array(list(top.values()) + [-v for v in bottom.values()])
    return OpeningFunctional(
        2 * nodes + 1,
        coeffs,
        _nearest_wall_node(mesh, hole, 0.5 * np.pi),
        _nearest_wall_node(mesh, hole, -0.5 * np.pi),
        float(half_angle_deg),
    )


@dataclass(frozen=True, eq=False)
class LatticeBC:
    """A lattice boundary condition: the reduced space plus read-outs.

    kind: "sliding" or "bonded"; shear: "free" or "controlled" (how u_s is set).
    space: u = T q + sum_c mu_c G_c with controls "u_a" (and "u_s" if
        controlled, "delta" if the opening is a control).
    opening: the central-hole opening functional (None: none requested);
        opening_mode: "control" (delta is the control "delta") or "load" (the
        unit pair is the load "F_n" in `loads`).
    loads: name -> unit external load vector (N/mm per unit amplitude).
    u_s_dof: DOF whose value is u_s (top midpoint's u_x).
    """

    kind: str
    shear: str
    space: ReducedSpace
    mesh: object
    u_s_dof: int
    opening: OpeningFunctional | None = None
    opening_mode: str | None = None
    loads: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def opening_loads(self) -> tuple[str, ...]:
        """Names of the loads that are the central-hole force pair."""
        return ("F_n",) if self.opening_mode == "load" else ()

    def shear_displacement(self, u: np.ndarray) -> float:
        """u_s (mm): the top midpoint's horizontal displacement."""
        return float(np.asarray(u)[self.u_s_dof])

    @functools.cached_property
    def point_opening(self) -> OpeningFunctional:
        """The central hole's point-pair opening (needs a mesh with a central hole)."""
        return point_opening(self.mesh)

    def opening_value(self, u: np.ndarray) -> float:
        """delta (mm) of the requested opening functional (point pair if none)."""
        return (self.opening or self.point_opening).value(u)

    def central_hole_distance_change(self, u: np.ndarray) -> float:
        """Change of the distance between the central hole's top and bottom points (mm, > 0 opens)."""
        return self.point_opening.value(u)


def _midpoint(mesh, name: str) -> int:
    nodes = np.asarray(mesh.node_sets[name])
    x = mesh.nodes[nodes, 0]
    return int(nodes[np.argmin(np.abs(x - 0.5 * (x.min() + x.max())))])


def _finish(builder: ConstraintBuilder, mesh, kind, shear, opening, opening_mode) -> LatticeBC:
    loads = {}
    if opening is not None:
        if opening_mode == "control":
            builder.combination(opening.dofs, opening.coeffs, "delta", slave=opening.slave_dof)
        elif opening_mode == "load":
            loads["F_n"] = opening.load_vector(mesh.n_dofs)
        else:
            raise ValueError(f"opening_mode must be 'control' or 'load', got {opening_mode!r}")
    return LatticeBC(
        kind, shear, builder.build(), mesh, 2 * _midpoint(mesh, "top"),
        opening, opening_mode if opening is not None else None, loads,
    )


def sliding(mesh, opening: OpeningFunctional | None = None, opening_mode: str = "control") -> LatticeBC:
    """The reference FE study's BCs.

    Bottom edge u_y = 0, bottom midpoint u_x = 0; top edge u_y = -u_a (control
    "u_a"), top u_x free; u_s is the top midpoint's u_x (`u_s_dof`).
    """
    bottom, top = np.asarray(mesh.node_sets["bottom"]), np.asarray(mesh.node_sets["top"])
    b = ConstraintBuilder(mesh.n_dofs)
    b.fix(2 * bottom + 1).fix([2 * _midpoint(mesh, "bottom")])
    b.tie(2 * top + 1, "u_a", controlled=True, scale=-1.0)
    return _finish(b, mesh, "sliding", "free", opening, opening_mode)


def bonded(mesh, shear: str = "free", opening: OpeningFunctional | None = None,
           opening_mode: str = "control") -> LatticeBC:
    """Edges glued into rigid fixtures (robot, test rig).

    Bottom edge fully fixed; top edge u_y = -u_a (control "u_a") and one common
    u_x = u_s: a free tie (`space.master_index("u_s")`, zero net horizontal
    force at equilibrium) for shear="free", or the control "u_s" for
    shear="controlled".
    """
    if shear not in ("free", "controlled"):
        raise ValueError(f"bonded: shear must be 'free' or 'controlled', got {shear!r}")
    bottom, top = np.asarray(mesh.node_sets["bottom"]), np.asarray(mesh.node_sets["top"])
    b = ConstraintBuilder(mesh.n_dofs)
    b.fix(np.concatenate([2 * bottom, 2 * bottom + 1]))
    b.tie(2 * top + 1, "u_a", controlled=True, scale=-1.0)
    b.tie(2 * top, "u_s", controlled=(shear == "controlled"))
    return _finish(b, mesh, "bonded", shear, opening, opening_mode)
