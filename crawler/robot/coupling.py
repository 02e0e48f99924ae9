"""How the lattice couples to the scene's generalized coordinates.

The reduced coordinates are affine in the joint positions q (all joints are
slides, nq = nv):

    r = (eps, gamma, delta_bar) = r0 + A q
    eps       = eps0 + q_compress / H            (global gait only)
    gamma     = (q_glide_top - q_glide_bottom) / H
    delta_bar = q_delta / (2 r)

so the lattice's generalized force is exact and energy-consistent:

    f = -E A^T grad w(r)  -  A^T (c_bar(r) * (A qdot))

with E = mu L^2 depth (J) and c_bar_i = c_i s_i^2 (N s m) the physical viscous
damping c_i (N s/m) of u_a, u_s, delta scaled by their lengths s = (H, H, 2r).

Material damping (the elastomer's hysteretic loss, loss factor eta): on each coordinate
the equivalent viscous damping at its local natural frequency sqrt(|k_ii| / m_i),

    c_i(r) = eta sqrt(|k_ii(r)| m_i),   k_ii = E w_ii(r) / s_i^2,

so that a coordinate oscillating about any state has the damping ratio eta / 2 of the
loss model (m_i: the mass MuJoCo moves with the coordinate's joint; w_ii the law's
curvature along r_i, a forward difference of its gradient with step CURVATURE_STEP, the
same in the compiled callback). In r-space c_bar_i(r) = viscous_i + hysteretic_i
sqrt(|w_ii(r)|) with hysteretic_i = eta s_i sqrt(E m_i); a LatticeParams damping given as
a number is a constant viscous one instead (viscous_i = c_i s_i^2, hysteretic_i = 0).
Sign convention: f is the force the lattice exerts on the joints (N),
positive along each joint axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from crawler.robot.params import LatticeParams

LATTICE_JOINTS = ("compress", "glide_top", "glide_bottom", "delta")
CURVATURE_STEP = 1e-6  # forward-difference step of the law's gradient in r (dimensionless)
_COORDINATE_JOINTS = ("compress", "glide_top", "delta")  # the joint whose mass moves with each of u_a, u_s, delta


@dataclass(frozen=True, eq=False)
class LatticeCoupling:
    """The affine map q -> r and the lattice's generalized force.

    Attributes:
        offset: r0, the reduced coordinates at q = 0, shape (3,).
        jacobian: A = dr/dq, shape (3, nv), 1/m.
        energy_scale: E = mu L^2 depth (J).
        damping: the constant (viscous) part of c_bar, shape (3,), N s m.
        hysteretic: the coefficient of sqrt(|w_ii|) in c_bar, shape (3,), N s m.
    """

    offset: np.ndarray
    jacobian: np.ndarray
    energy_scale: float
    damping: np.ndarray
    hysteretic: np.ndarray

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
        given = (lattice.compression_damping, lattice.shear_damping, lattice.delta_damping)
        physical = np.array([0.0 if c is None else c for c in given])
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, full)
        dofs = [model.joint(j).dofadr[0] if j in names else None for j in _COORDINATE_JOINTS]
        mass = np.array([0.0 if d is None else full[d, d] for d in dofs])
        hysteretic = np.array([0.0 if c is not None else lattice.loss_factor * s * np.sqrt(lattice.energy_scale * m)
                               for c, s, m in zip(given, scales, mass)])
        return cls(
            offset=np.array([lattice.compression, 0.0, 0.0]),
            jacobian=jacobian,
            energy_scale=lattice.energy_scale,
            damping=physical * scales**2,
            hysteretic=hysteretic,
        )

    def reduced(self, qpos: np.ndarray) -> np.ndarray:
        """r = (eps, gamma, delta_bar) at qpos."""
        return self.offset + self.jacobian @ qpos

    def curvature(self, evaluate, r: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """w_ii(r), the law's curvature along each coordinate (forward difference of its gradient;
        evaluate: the law's numpy evaluate), as the compiled callback computes it."""
        out = np.zeros(3)
        for i in range(3):
            if self.hysteretic[i] != 0.0:
                x = np.array(r, dtype=float)
                x[i] += CURVATURE_STEP
                out[i] = (float(evaluate(x[0], x[1], x[2])[1 + i]) - gradient[i]) / CURVATURE_STEP
        return out

    def generalized_force(self, gradient: np.ndarray, qvel: np.ndarray, curvature: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """(elastic, damping) generalized forces (N) for grad w = gradient at velocity qvel; curvature: w_ii
        (`curvature`), needed when the damping is hysteretic."""
        elastic = -self.energy_scale * (self.jacobian.T @ gradient)
        rate = self.jacobian @ qvel
        c_bar = self.damping.copy()
        if np.any((self.hysteretic != 0.0) & (rate != 0.0)):
            if curvature is None:
                raise ValueError("generalized_force: the hysteretic damping of a moving lattice needs the law's curvature")
            c_bar += self.hysteretic * np.sqrt(np.abs(curvature))
        damping = -self.jacobian.T @ (c_bar * rate)
        return elastic, damping
