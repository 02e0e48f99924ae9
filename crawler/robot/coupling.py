"""How the lattice couples to the scene's generalized coordinates.

The reduced coordinates are affine in the joint positions q (all joints are
slides, nq = nv):

    r = (eps, gamma, delta_bar) = r0 + A q
    eps       = eps0 + q_compress / H            (global gait only)
    gamma     = (q_glide_top - q_glide_bottom) / H
    delta_bar = q_delta / (2 r)

so the lattice's generalized force is exact and energy-consistent:

    f = -E A^T grad w(r)  -  A^T (c_bar * (A qdot))

with E = mu L^2 depth (J) and c_bar_i = c_i s_i^2 (N s m) the physical viscous
damping c_i (N s/m) of u_a, u_s, delta scaled by their lengths s = (H, H, 2r).
Sign convention: f is the force the lattice exerts on the joints (N),
positive along each joint axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from crawler.robot.params import LatticeParams

LATTICE_JOINTS = ("compress", "glide_top", "glide_bottom", "delta")


@dataclass(frozen=True, eq=False)
class LatticeCoupling:
    """The affine map q -> r and the lattice's generalized force.

    Attributes:
        offset: r0, the reduced coordinates at q = 0, shape (3,).
        jacobian: A = dr/dq, shape (3, nv), 1/m.
        energy_scale: E = mu L^2 depth (J).
        damping: c_bar, shape (3,), N s m.
    """

    offset: np.ndarray
    jacobian: np.ndarray
    energy_scale: float
    damping: np.ndarray

    @classmethod
    def from_model(cls, model: mujoco.MjModel, lattice: LatticeParams) -> LatticeCoupling:
        """Resolve the lattice joints of `model` by name (compress is optional)."""
        if model.nq != model.nv:
            raise ValueError("the crawler coupling needs slide joints only (nq == nv)")
        H, two_r = lattice.length, 2.0 * lattice.hole_radius
        jacobian = np.zeros((3, model.nv))
        rows = {"compress": (0, 1.0 / H), "glide_top": (1, 1.0 / H), "glide_bottom": (1, -1.0 / H), "delta": (2, 1.0 / two_r)}
        names = {model.joint(j).name for j in range(model.njnt)}
        for name in LATTICE_JOINTS:
            if name in names:
                row, value = rows[name]
                jacobian[row, model.joint(name).dofadr[0]] = value
            elif name != "compress":
                raise ValueError(f"model has no lattice joint {name!r}")
        scales = np.array([H, H, two_r])
        physical = np.array([lattice.compression_damping, lattice.shear_damping, lattice.delta_damping])
        return cls(
            offset=np.array([lattice.compression, 0.0, 0.0]),
            jacobian=jacobian,
            energy_scale=lattice.energy_scale,
            damping=physical * scales**2,
        )

    def reduced(self, qpos: np.ndarray) -> np.ndarray:
        """r = (eps, gamma, delta_bar) at qpos."""
        return self.offset + self.jacobian @ qpos

    def generalized_force(self, gradient: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(elastic, damping) generalized forces (N) for grad w = gradient at velocity qvel."""
        elastic = -self.energy_scale * (self.jacobian.T @ gradient)
        damping = -self.jacobian.T @ (self.damping * (self.jacobian @ qvel))
        return elastic, damping
