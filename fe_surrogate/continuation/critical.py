"""Loci of critical points in a second parameter: extended systems for the engine.

A two-parameter problem R(x, lam, eta) = 0 is given by the protocol::

    class TwoParameterProblem(Protocol):
        def linearize(self, x, lam, eta) -> (R, J, R_lam)   # J = dR/dx, R_lam = dR/dlam
    optional members:
        mirror(x) -> S x            # a Z2 symmetry: a signed permutation of the unknowns
                                    # (needed for pitchfork loci)
        inner_weights: ndarray (n,) # diagonal metric of x, as in the one-parameter protocol
        monitor(x, lam, eta) -> dict[str, float]
        stop(x, lam, eta) -> str | None

J must be symmetric: R is the gradient in x of a potential E(x, lam, eta).
Then every directional derivative the extended systems need comes from
linearizations alone, by central differences (third derivatives of E are
symmetric in all their slots)::

    d/dx (J phi)   = D_x J[phi]        ~ (J(x + h phi) - J(x - h phi)) / 2h
    d/dlam (J phi) = D_x R_lam[phi]    ~ (R_lam(x + h phi) - R_lam(x - h phi)) / 2h
    dR/deta, d/deta (J phi)            ~ central differences of R and J phi in eta

The step h moves x by at most ``fd_step * max(|x|_inf, x_scale)`` (fd_step ~
eps_mach^(1/3): truncation and roundoff both ~1e-11 relative) and the eta step
is ``eta_fd_step * max(|eta|, eta_scale)``. The eta differences compare two
problems (for a lattice: two geometries), whose roundoff does not cancel, so
their best step is larger: on the FE lattice (eta_scale = the eta that moves
nodes by 1 mm) the eta column is accurate to 1e-9 relative at 3e-4, against
3e-8 at 6e-6 (tests/test_cusp.py checks both columns against differences of
the residual).

The extended systems are `ContinuationProblem`s with eta as their parameter
and y = (coordinates of x, coordinates of phi, lam) as their state, so the
engine traces their loci and its fold detection finds the turning points of a
locus in eta (a cusp, where two critical points meet):

* `pitchfork_system` (Werner & Spence, SIAM J. Numer. Anal. 21, 1984): x in
  the symmetric subspace Fix(S), phi in the antisymmetric one,
  ``R(x, lam, eta) = 0, J phi = 0, l . phi = 1``. Regular at a simple
  symmetry-breaking pitchfork (where the plain fold system is singular),
  provided R is S-equivariant for every eta.
* `fold_system` (Moore & Spence, SIAM J. Numer. Anal. 17, 1980): the same
  equations with x and phi unrestricted; regular at a quadratic fold.

Both are started from a pinpointed `SpecialPoint` of the one-parameter engine
(its x, lam and null vector) at a given eta. The extended Jacobian is not
symmetric (no inertia); its `monitor` records lam and the problem's monitor.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from fe_surrogate.continuation.arclength import continuation
from fe_surrogate.continuation.options import ContinuationOptions
from fe_surrogate.continuation.results import Branch, SpecialPoint
from fe_surrogate.numerics.linalg import is_symmetric

__all__ = ["CriticalOptions", "CriticalPointSystem", "FixedParameter", "critical_locus", "fold_system",
           "mirror_bases", "pitchfork_system"]


@dataclass(frozen=True)
class CriticalOptions:
    """Finite differences and metric of the extended systems.

    fd_step: relative step of the central differences in x (~ eps_mach^(1/3)).
    eta_fd_step: relative step of the central differences in eta.
    x_scale: floor of |x|_inf in the x-step (units of x).
    eta_scale: floor of |eta| in the eta-step (units of eta); set it to the
        eta that changes the problem by O(1) (e.g. moves nodes by ~1 mm).
    null_weight: factor on the problem's weights for the null-vector part of
        the arclength metric.
    lam_weight: weight of lam in the arclength metric (eta's is the
        continuation's theta).
    antisymmetry_min: a bp's null vector must have at least this fraction of
        its norm in the antisymmetric subspace to start a pitchfork locus.
    """

    fd_step: float = 6e-6
    eta_fd_step: float = 3e-4
    x_scale: float = 1.0
    eta_scale: float = 1.0
    null_weight: float = 1.0
    lam_weight: float = 1.0
    antisymmetry_min: float = 0.99

    def __post_init__(self):
        for name in ("fd_step", "eta_fd_step", "x_scale", "eta_scale", "null_weight", "lam_weight"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"CriticalOptions.{name} must be finite and > 0, got {value}")
        for name in ("fd_step", "eta_fd_step"):
            if not getattr(self, name) < 1e-2:
                raise ValueError(f"CriticalOptions.{name} must be < 1e-2, got {getattr(self, name)}")
        if not 0 < self.antisymmetry_min <= 1:
            raise ValueError(f"CriticalOptions.antisymmetry_min must be in (0, 1], got {self.antisymmetry_min}")


def mirror_bases(mirror: Callable[[np.ndarray], np.ndarray], n: int) -> tuple[sp.csr_matrix, sp.csr_matrix]:
    """Orthonormal sparse bases (B_s, B_a) of the subspaces S x = x and S x = -x.

    ``mirror`` must be a signed permutation, (S x)_i = s_i x_{p(i)}, and an
    involution (S^2 = I); otherwise ValueError. B_s^T B_s = I, B_a^T B_a = I
    and [B_s, B_a] is orthogonal.
    """
    probe = np.arange(1.0, n + 1.0)
    image = np.asarray(mirror(probe), dtype=float)
    if image.shape != (n,):
        raise ValueError(f"mirror returned shape {image.shape} for a vector of size {n}")
    perm = np.rint(np.abs(image)).astype(np.int64) - 1
    sign = np.sign(image)
    if (not np.array_equal(np.sort(perm), np.arange(n)) or not np.allclose(np.abs(image), perm + 1, atol=1e-9)
            or np.any(sign == 0)):
        raise ValueError("mirror must be a signed permutation of the unknowns")
    v = np.random.default_rng(0).standard_normal(n)
    if not np.allclose(mirror(v), sign * v[perm], rtol=0, atol=1e-12 * np.abs(v).max()):
        raise ValueError("mirror is not linear (not a signed permutation)")
    if not (np.array_equal(perm[perm], np.arange(n)) and np.all(sign * sign[perm] == 1)):
        raise ValueError("mirror is not an involution (S^2 != I)")
    i = np.arange(n)
    fixed = perm == i
    pair = i < perm
    r2 = 1.0 / math.sqrt(2.0)
    # columns: fixed symmetric e_i; fixed antisymmetric e_i; pairs (s_i e_i +- e_j)/sqrt(2)
    sym_fixed, anti_fixed, first = i[fixed & (sign > 0)], i[fixed & (sign < 0)], i[pair]
    second = perm[first]

    def basis(fixed_rows, pair_sign):
        k, m = fixed_rows.size, first.size
        rows = np.concatenate([fixed_rows, first, second])
        cols = np.concatenate([np.arange(k), k + np.arange(m), k + np.arange(m)])
        vals = np.concatenate([np.ones(k), r2 * sign[first], np.full(m, pair_sign * r2)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, k + m))

    return basis(sym_fixed, 1.0), basis(anti_fixed, -1.0)


class FixedParameter:
    """The one-parameter problem R(., ., eta) at fixed eta (for the plain engine).

    symmetric: project updates onto Fix(S) (needs ``problem.mirror``).
    """

    is_symmetric = True

    def __init__(self, problem, eta: float, *, symmetric: bool = False):
        self.problem, self.eta, self.symmetric = problem, float(eta), symmetric
        if symmetric and not hasattr(problem, "mirror"):
            raise ValueError("symmetric=True needs a problem with mirror(x)")
        if hasattr(problem, "inner_weights"):
            self.inner_weights = problem.inner_weights

    def residual(self, x, lam):
        return self.linearize(x, lam)[0]

    def linearize(self, x, lam):
        return self.problem.linearize(x, lam, self.eta)

    def project(self, dx):
        return 0.5 * (dx + self.problem.mirror(dx)) if self.symmetric else dx

    def monitor(self, x, lam):
        return self.problem.monitor(x, lam, self.eta) if hasattr(self.problem, "monitor") else {}

    def stop(self, x, lam):
        return self.problem.stop(x, lam, self.eta) if hasattr(self.problem, "stop") else None


class CriticalPointSystem:
    """Extended system G(y, eta) = (B_x^T R, B_phi^T J phi, l . phi - 1) with
    x = B_x a, phi = B_phi b, y = (a, b, lam); a `ContinuationProblem` in eta.

    Build it with `pitchfork_system` or `fold_system`. ``kind`` is "pitchfork"
    or "fold"; ``l`` is the normalisation vector in b-coordinates.
    """

    is_symmetric = False

    def __init__(self, problem, kind: str, basis_x: sp.csr_matrix, basis_phi: sp.csr_matrix, l: np.ndarray,
                 options: CriticalOptions = CriticalOptions()):
        self.problem, self.kind, self.options = problem, kind, options
        self.B_x, self.B_phi = sp.csr_matrix(basis_x), sp.csr_matrix(basis_phi)
        self.B_xT, self.B_phiT = self.B_x.T.tocsr(), self.B_phi.T.tocsr()
        self.l = np.asarray(l, dtype=float)
        self.n_x, self.n_phi = self.B_x.shape[1], self.B_phi.shape[1]
        n = self.B_x.shape[0]
        w = np.asarray(getattr(problem, "inner_weights", np.ones(n)), dtype=float)
        self.inner_weights = np.concatenate([
            self.B_x.multiply(self.B_x).T @ w, options.null_weight * (self.B_phi.multiply(self.B_phi).T @ w),
            [options.lam_weight]])

    # --- coordinates ------------------------------------------------------------
    def pack(self, x: np.ndarray, phi: np.ndarray, lam: float) -> np.ndarray:
        """y from (x, phi, lam); x and phi are projected onto their subspaces."""
        return np.concatenate([self.B_xT @ x, self.B_phiT @ phi, [float(lam)]])

    def unpack(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """(x, phi, lam) of y."""
        return self.B_x @ y[:self.n_x], self.B_phi @ y[self.n_x:-1], float(y[-1])

    # --- protocol ---------------------------------------------------------------
    def residual(self, y, eta):
        x, phi, lam = self.unpack(y)
        R, J, _ = self._base(x, lam, eta)
        return self._equations(y, R, J @ phi)

    def linearize(self, y, eta):
        x, phi, lam = self.unpack(y)
        R, J, R_lam = self._base(x, lam, eta)
        G = self._equations(y, R, J @ phi)
        DJ, Jphi_lam = self._phi_derivatives(x, phi, lam, eta)
        R_eta, Jphi_eta = self._eta_derivatives(x, phi, lam, eta)
        jac = sp.bmat([[self.B_xT @ J @ self.B_x, None, (self.B_xT @ R_lam)[:, None]],
                       [self.B_phiT @ DJ @ self.B_x, self.B_phiT @ J @ self.B_phi,
                        (self.B_phiT @ Jphi_lam)[:, None]],
                       [None, self.l[None, :], None]], format="csc")
        G_eta = np.concatenate([self.B_xT @ R_eta, self.B_phiT @ Jphi_eta, [0.0]])
        return G, jac, G_eta

    def monitor(self, y, eta) -> dict[str, float]:
        x, _, lam = self.unpack(y)
        extra = self.problem.monitor(x, lam, eta) if hasattr(self.problem, "monitor") else {}
        return {"lam": lam, **extra}

    def stop(self, y, eta):
        if not hasattr(self.problem, "stop"):
            return None
        x, _, lam = self.unpack(y)
        return self.problem.stop(x, lam, eta)

    def _equations(self, y, R, Jphi):
        return np.concatenate([self.B_xT @ R, self.B_phiT @ Jphi, [self.l @ y[self.n_x:-1] - 1.0]])

    # --- derivatives -------------------------------------------------------------
    def _base(self, x, lam, eta):
        R, J, R_lam = self.problem.linearize(x, lam, eta)
        return np.asarray(R, dtype=float), sp.csr_matrix(J), np.asarray(R_lam, dtype=float)

    def _phi_derivatives(self, x, phi, lam, eta):
        """D_x J[phi] (matrix) and D_x R_lam[phi] by central differences along phi."""
        h = self.options.fd_step * max(np.abs(x).max(initial=0.0), self.options.x_scale) / np.abs(phi).max()
        _, J_p, Rl_p = self._base(x + h * phi, lam, eta)
        _, J_m, Rl_m = self._base(x - h * phi, lam, eta)
        return (J_p - J_m) / (2 * h), (Rl_p - Rl_m) / (2 * h)

    def _eta_derivatives(self, x, phi, lam, eta):
        """dR/deta and d(J phi)/deta by central differences in eta."""
        k = self.options.eta_fd_step * max(abs(eta), self.options.eta_scale)
        R_p, J_p, _ = self._base(x, lam, eta + k)
        R_m, J_m, _ = self._base(x, lam, eta - k)
        return (R_p - R_m) / (2 * k), (J_p @ phi - J_m @ phi) / (2 * k)


def _check_potential(problem, x, lam, eta) -> None:
    _, J, _ = problem.linearize(x, lam, eta)
    if not is_symmetric(J, rtol=1e-8):
        raise ValueError("critical-point systems need a symmetric J = dR/dx (R the gradient of a potential)")


def _start_point(point: SpecialPoint, kind: str) -> tuple[np.ndarray, np.ndarray]:
    expected = "bp" if kind == "pitchfork" else "fold"
    if point.kind != expected or point.null_vector is None:
        raise ValueError(f"a {kind} locus starts from a {expected!r} point with a null vector, got {point.kind!r}")
    if point.multiplicity != 1:
        raise ValueError(f"need a simple critical point, this one has multiplicity {point.multiplicity}")
    return np.asarray(point.x, dtype=float), np.asarray(point.null_vector, dtype=float)


def pitchfork_system(problem, point: SpecialPoint, eta: float, options: CriticalOptions = CriticalOptions()
                     ) -> tuple[CriticalPointSystem, np.ndarray]:
    """Werner-Spence system of a symmetry-breaking pitchfork and its start y0.

    point: a pinpointed "bp" of R(., ., eta) with an antisymmetric null vector;
    its x is projected onto Fix(S), phi onto the antisymmetric subspace and
    normalised, l = phi_0 (so l . phi = 1 at the start). ValueError if the
    problem has no mirror, J is not symmetric or the mode is not antisymmetric.
    """
    if not hasattr(problem, "mirror"):
        raise ValueError("a pitchfork locus needs problem.mirror(x) (the Z2 symmetry)")
    x, phi = _start_point(point, "pitchfork")
    B_s, B_a = mirror_bases(problem.mirror, x.size)
    b = B_a.T @ phi
    fraction = np.linalg.norm(b) / np.linalg.norm(phi)
    if fraction < options.antisymmetry_min:
        raise ValueError(f"the critical mode is not antisymmetric (antisymmetric fraction {fraction:.3f} < "
                         f"{options.antisymmetry_min}): not a symmetry-breaking pitchfork")
    _check_potential(problem, x, point.lam, eta)
    b = b / np.linalg.norm(b)
    system = CriticalPointSystem(problem, "pitchfork", B_s, B_a, b, options)
    return system, system.pack(x, B_a @ b, point.lam)


def fold_system(problem, point: SpecialPoint, eta: float, options: CriticalOptions = CriticalOptions()
                ) -> tuple[CriticalPointSystem, np.ndarray]:
    """Moore-Spence system of a fold (limit point in lam) and its start y0.

    point: a pinpointed "fold" of R(., ., eta); l = phi_0 / |phi_0|.
    """
    x, phi = _start_point(point, "fold")
    _check_potential(problem, x, point.lam, eta)
    phi = phi / np.linalg.norm(phi)
    eye = sp.identity(x.size, format="csr")
    system = CriticalPointSystem(problem, "fold", eye, eye, phi, options)
    return system, system.pack(x, phi, point.lam)


def critical_locus(system: CriticalPointSystem, y0: np.ndarray, eta0: float,
                   options: ContinuationOptions = ContinuationOptions(), *,
                   callback: Callable[[dict], None] | None = None) -> Branch:
    """Trace the locus of the critical point through (y0, eta0) in eta.

    Branch.lam is eta; monitor["lam"] the critical point's lam; folds of the
    branch (special points of kind "fold") are turning points of the locus
    in eta, e.g. a cusp. Rows of Branch.x are y: use ``system.unpack``.
    """
    return continuation(system, y0, eta0, options, callback=callback)
