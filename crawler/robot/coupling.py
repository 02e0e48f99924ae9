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
lattice is unstable; for one coordinate c = eta sqrt(|k| m)). w_ij is the law's exact Hessian
(`LatticeLaw.hessian`; in the compiled callback the kernel's, from the same pass as the
gradient), and one compiled function builds the matrix for both paths
(`hysteretic_damping_into`: a cyclic Jacobi eigensolver on the 3 x 3 matrix, no allocation). A
LatticeParams damping given as a number is a constant viscous one on its coordinate instead
(c_bar_i = c_i s_i^2; that coordinate then has no mass in the hysteretic matrix).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numba
import numpy as np

from crawler.robot.params import LatticeParams
from fe_surrogate.law.kernel import HESSIAN_ENTRIES, pin_module, stack_pointer

LATTICE_JOINTS = ("compress", "glide_top", "glide_bottom", "delta")
_JACOBI_SWEEPS = 32  # cyclic Jacobi sweeps at most (a 3 x 3 converges in about 5)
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

    def generalized_force(self, gradient: np.ndarray, qvel: np.ndarray, hessian: np.ndarray | None = None
                          ) -> tuple[np.ndarray, np.ndarray]:
        """(elastic, damping) generalized forces (N) for grad w = gradient at velocity qvel; hessian: w_ij,
        (3, 3) (`LatticeLaw.hessian` at the state), needed when a hysteretic coordinate moves."""
        elastic = -self.energy_scale * (self.jacobian.T @ gradient)
        rate = self.jacobian @ qvel
        c_bar = np.diag(self.damping)
        if np.any((self.modal_mass > 0.0) & (rate != 0.0)):
            if hessian is None:
                raise ValueError("generalized_force: the hysteretic damping of a moving lattice needs the law's Hessian")
            entries = np.array([hessian[i, j] for i, j in HESSIAN_ENTRIES], dtype=float)
            hysteretic = np.zeros((3, 3))
            hysteretic_damping_into(entries, self.modal_mass, self.scales, self.energy_scale, self.loss_factor,
                                    hysteretic)
            c_bar = c_bar + hysteretic
        damping = -self.jacobian.T @ (c_bar @ rate)
        return elastic, damping


@numba.njit(cache=True, inline="always")
def _rotate(a, v, p, q):
    """One Jacobi rotation zeroing a[p, q] of the symmetric a (3, 3), in place; v collects the rotations."""
    apq = a[p, q]
    if apq == 0.0:
        return
    theta = (a[q, q] - a[p, p]) / (2.0 * apq)
    if abs(theta) > 1e150:  # theta^2 would overflow: t ~ 1 / (2 theta)
        t = 0.5 / theta
    else:
        t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
    c = 1.0 / math.sqrt(t * t + 1.0)
    s = t * c
    for k in range(3):
        akp, akq = a[k, p], a[k, q]
        a[k, p], a[k, q] = c * akp - s * akq, s * akp + c * akq
    for k in range(3):
        apk, aqk = a[p, k], a[q, k]
        a[p, k], a[q, k] = c * apk - s * aqk, s * apk + c * aqk
    for k in range(3):
        vkp, vkq = v[k, p], v[k, q]
        v[k, p], v[k, q] = c * vkp - s * vkq, s * vkp + c * vkq


@numba.njit(cache=True)
def hysteretic_damping_into(hessian, mass, scales, energy_scale, loss_factor, out):
    """out (3, 3) = c_bar (N s m), the module docstring's C(r) in r-space, s_i C_ij s_j, over the
    coordinates with mass > 0 (the rest 0). hessian: the 6 entries of w_ij in `HESSIAN_ENTRIES` order
    (a kernel's out[4:10]). Allocates nothing: |A|^(1/2) of the 3 x 3 A by cyclic Jacobi rotations."""
    a = numba.carray(stack_pointer(9), (3, 3), np.float64)
    v = numba.carray(stack_pointer(9), (3, 3), np.float64)
    weight = numba.carray(stack_pointer(3), (3,), np.float64)  # sqrt(m_i) s_i (kg^1/2 m), 0 outside the matrix
    for i in range(3):
        weight[i] = math.sqrt(mass[i]) * scales[i] if mass[i] > 0.0 else 0.0
    for n in range(6):
        i, j = HESSIAN_ENTRIES[n]
        value = 0.0
        if weight[i] > 0.0 and weight[j] > 0.0:  # A_ij = E w_ij / (s_i s_j sqrt(m_i m_j))
            value = energy_scale * hessian[n] / (weight[i] * weight[j])
        a[i, j] = a[j, i] = value
    for i in range(3):
        for j in range(3):
            v[i, j] = 1.0 if i == j else 0.0
    for _ in range(_JACOBI_SWEEPS):
        off = a[0, 1] * a[0, 1] + a[0, 2] * a[0, 2] + a[1, 2] * a[1, 2]
        if off <= 1e-32 * (a[0, 0] * a[0, 0] + a[1, 1] * a[1, 1] + a[2, 2] * a[2, 2]):
            break
        _rotate(a, v, 0, 1)
        _rotate(a, v, 0, 2)
        _rotate(a, v, 1, 2)
    for k in range(3):  # a is now diag(L), v the eigenvectors: |A|^(1/2) = V |L|^(1/2) V^T
        a[k, k] = math.sqrt(abs(a[k, k]))
    for i in range(3):  # C_ij s_i s_j = eta sqrt(m_i m_j) s_i s_j (|A|^(1/2))_ij
        for j in range(3):
            root = v[i, 0] * a[0, 0] * v[j, 0] + v[i, 1] * a[1, 1] * v[j, 1] + v[i, 2] * a[2, 2] * v[j, 2]
            out[i, j] = loss_factor * weight[i] * weight[j] * root


pin_module(globals())  # stable identities for the on-disk cache of closures over these
