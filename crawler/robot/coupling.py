"""How the lattice couples to the scene's generalized coordinates.

The reduced coordinates are affine in the joint positions q (all joints are
slides, nq = nv):

    r = (eps, gamma, delta_bar) = r0 + A q
    eps       = eps0 + q_compress / H            (global gait only)
    gamma     = (q_glide_top - q_glide_bottom) / H
    delta_bar = q_delta / (2 r)

so the lattice's generalized force is exact and energy-consistent:

    f = -E A^T grad w(r)  -  A^T c_bar(r) (A qdot)

with E = mu L^2 depth (J) and c_bar (3 x 3, N s m) the lattice damping in r: a constant
viscous c_i (N s/m) on u_a, u_s or delta gives c_bar_ii = c_i s_i^2, scaled by the lengths
s = (H, H, 2r); the material damping below adds s_i C_ij(r) s_j.

Material damping (the elastomer's hysteretic loss, loss factor eta), on the coordinates x_i =
s_i r_i that have a joint (mass m_i, the mass MuJoCo moves with it): the damping matrix that
gives every mode of the lattice's linearization about the current state the loss model's
damping ratio eta / 2,

    C(r) = eta M^(1/2) |M^(-1/2) K(r) M^(-1/2)|^(1/2) M^(1/2),   K_ij = E w_ij(r) / (s_i s_j),

(|.|^(1/2): the square root of the eigenvalues' magnitudes, so it stays dissipative where the
lattice is unstable; for one coordinate c = eta sqrt(|k| m)). w_ij is the law's Hessian, by
forward differences of its gradient with step CURVATURE_STEP, the same in the compiled
callback (`hysteretic_damping`). A LatticeParams damping given as a number is a constant
viscous one on its coordinate instead (c_bar_i = c_i s_i^2; that coordinate then has no mass
in the hysteretic matrix).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from crawler.robot.params import LatticeParams

LATTICE_JOINTS = ("compress", "glide_top", "glide_bottom", "delta")
CURVATURE_STEP = 1e-6  # forward-difference step of the law's gradient in r (dimensionless)
_MASSLESS = 0.0  # modal_mass of a coordinate outside the hysteretic matrix
_COORDINATE_JOINTS = ("compress", "glide_top", "delta")  # the joint whose mass moves with each of u_a, u_s, delta


@dataclass(frozen=True, eq=False)
class LatticeCoupling:
    """The affine map q -> r and the lattice's generalized force.

    Attributes:
        offset: r0, the reduced coordinates at q = 0, shape (3,).
        jacobian: A = dr/dq, shape (3, nv), 1/m.
        energy_scale: E = mu L^2 depth (J).
        damping: the constant (viscous) part of c_bar, shape (3,), N s m.
        modal_mass: m_i of the hysteretic damping (kg), 0 for a coordinate without it, shape (3,).
        scales: s = (H, H, 2r) (m), shape (3,).
        loss_factor: eta of the hysteretic damping.
    """

    offset: np.ndarray
    jacobian: np.ndarray
    energy_scale: float
    damping: np.ndarray
    modal_mass: np.ndarray
    scales: np.ndarray
    loss_factor: float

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
        mass = np.array([_MASSLESS if d is None or c is not None else full[d, d] for d, c in zip(dofs, given)])
        return cls(
            offset=np.array([lattice.compression, 0.0, 0.0]),
            jacobian=jacobian,
            energy_scale=lattice.energy_scale,
            damping=physical * scales**2,
            modal_mass=mass,
            scales=scales,
            loss_factor=float(lattice.loss_factor),
        )

    def reduced(self, qpos: np.ndarray) -> np.ndarray:
        """r = (eps, gamma, delta_bar) at qpos."""
        return self.offset + self.jacobian @ qpos

    def hessian(self, evaluate, r: np.ndarray, gradient: np.ndarray) -> np.ndarray:
        """The law's Hessian w_ij(r) in the columns j of the hysteretic coordinates (others 0), by forward
        differences of its gradient (evaluate: the law's numpy evaluate), as the compiled callback does."""
        out = np.zeros((3, 3))
        for j in range(3):
            if self.modal_mass[j] > 0.0:
                x = np.array(r, dtype=float)
                x[j] += CURVATURE_STEP
                out[:, j] = (np.array(evaluate(x[0], x[1], x[2])[1:4], dtype=float) - gradient) / CURVATURE_STEP
        return out

    def generalized_force(self, gradient: np.ndarray, qvel: np.ndarray, hessian: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """(elastic, damping) generalized forces (N) for grad w = gradient at velocity qvel; hessian: w_ij
        (`hessian`), needed when a hysteretic coordinate moves."""
        elastic = -self.energy_scale * (self.jacobian.T @ gradient)
        rate = self.jacobian @ qvel
        c_bar = np.diag(self.damping)
        if np.any((self.modal_mass > 0.0) & (rate != 0.0)):
            if hessian is None:
                raise ValueError("generalized_force: the hysteretic damping of a moving lattice needs the law's Hessian")
            c_bar = c_bar + hysteretic_damping(hessian, self.modal_mass, self.scales, self.energy_scale, self.loss_factor)
        damping = -self.jacobian.T @ (c_bar @ rate)
        return elastic, damping


@numba.njit(cache=True)
def hysteretic_damping(hessian, mass, scales, energy_scale, loss_factor):
    """c_bar (3, 3), N s m: the module docstring's C(r) in r-space, s_i C_ij s_j, over the coordinates
    with mass > 0 (the rest 0); hessian: w_ij (only those columns are read)."""
    idx = np.flatnonzero(mass > 0.0)
    n = idx.size
    out = np.zeros((3, 3))
    if n == 0:
        return out
    a = np.empty((n, n))
    for p in range(n):
        for q in range(n):
            i, j = idx[p], idx[q]
            w = 0.5 * (hessian[i, j] + hessian[j, i])
            a[p, q] = energy_scale * w / (scales[i] * scales[j] * math.sqrt(mass[i] * mass[j]))
    lam, vec = np.linalg.eigh(a)
    root = (vec * np.sqrt(np.abs(lam))) @ vec.T
    for p in range(n):
        for q in range(n):
            i, j = idx[p], idx[q]
            out[i, j] = loss_factor * math.sqrt(mass[i] * mass[j]) * root[p, q] * scales[i] * scales[j]
    return out
