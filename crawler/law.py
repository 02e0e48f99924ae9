"""The reduced lattice force law as the robot layer uses it.

A force law is a dimensionless potential w(eps, gamma, delta_bar) = W/(mu L^2
depth) with eps = u_a/H (compression), gamma = u_s/H (shear of the top edge
relative to the bottom) and delta_bar = delta/(2r) (opening of the central
hole). The robot needs it twice: as a numpy `evaluate` for Python-side work
(rest states, the reference stepping path, reading the ledger) and as a numba
`kernel` called inside the physics step. Fitted laws come from
`fe_surrogate.force_law` (numpy only) and `fe_surrogate.force_law_kernel`;
nothing else of `fe_surrogate` is imported here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class LatticeLaw:
    """A force law in the two forms the robot layer calls.

    Attributes:
        name: label for reports.
        evaluate: numpy function (eps, gamma, delta_bar) -> (w, dw_deps,
            dw_dgamma, dw_ddelta_bar, outside), broadcasting over its inputs;
            `outside` is True where the law is evaluated outside its validity domain.
        kernel: numba-jitted function kernel(eps, gamma, delta_bar, out) -> int
            that writes out[0:4] = (w, dw_deps, dw_dgamma, dw_ddelta_bar) and
            returns 1 outside the validity domain, else 0.
    """

    name: str
    evaluate: Callable[..., tuple]
    kernel: Any

    @classmethod
    def from_force_law(cls, law: Any, name: str = "force law") -> LatticeLaw:
        """Wrap a loaded `fe_surrogate.force_law.ForceLaw` with its numba kernel."""
        from fe_surrogate.force_law_kernel import make_kernel

        return cls(name=name, evaluate=law.evaluate, kernel=make_kernel(law))

    @classmethod
    def load(cls, path: str | Path) -> LatticeLaw:
        """Load a fitted force law shipped in `assets/`."""
        from fe_surrogate.force_law import ForceLaw

        return cls.from_force_law(ForceLaw.load(path), name=Path(path).stem)


def _gradient(law: LatticeLaw, eps: float, x: np.ndarray) -> tuple[np.ndarray, bool]:
    """(dw/dgamma, dw/ddelta_bar) at (eps, gamma, delta_bar) = (eps, *x), and the outside flag."""
    _, _, w_g, w_d, outside = law.evaluate(eps, x[0], x[1])
    return np.array([float(w_g), float(w_d)]), bool(outside)


def rest_state(
    law: LatticeLaw,
    eps: float,
    start: tuple[float, float] = (0.0, 0.0),
    tol: float = 1e-12,
    max_iter: int = 60,
    fd_step: float = 1e-6,
) -> tuple[float, float]:
    """A stable equilibrium (gamma, delta_bar) of the unloaded lattice at compression eps.

    Newton's method on the gradient (dw/dgamma, dw/ddelta_bar) = 0 from `start`,
    with the Hessian from central differences of the law's gradient (step
    fd_step, dimensionless). Converged when the gradient norm is below tol.

    Raises:
        ValueError: no convergence, a saddle or maximum instead of a minimum, or
            a rest state outside the law's validity domain.
    """
    x = np.array(start, dtype=float)
    for _ in range(max_iter):
        g, outside = _gradient(law, eps, x)
        if not np.all(np.isfinite(g)):
            raise ValueError(f"force law {law.name!r} returned a non-finite gradient at eps={eps}, x={x}")
        hessian = np.empty((2, 2))
        for k in range(2):
            dx = np.zeros(2)
            dx[k] = fd_step
            hessian[:, k] = (_gradient(law, eps, x + dx)[0] - _gradient(law, eps, x - dx)[0]) / (2.0 * fd_step)
        hessian = 0.5 * (hessian + hessian.T)
        if np.linalg.norm(g) < tol:
            if np.any(np.linalg.eigvalsh(hessian) <= 0.0):
                raise ValueError(f"rest state search from {start} at eps={eps} ended on an unstable equilibrium {x}")
            if outside:
                raise ValueError(f"rest state {x} at eps={eps} lies outside the validity domain of {law.name!r}")
            return float(x[0]), float(x[1])
        x = x - np.linalg.solve(hessian, g)
    raise ValueError(f"rest state search from {start} at eps={eps} did not converge in {max_iter} Newton steps")
