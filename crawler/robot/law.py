"""The reduced lattice force law as the robot layer uses it.

A force law is a dimensionless potential w(eps, gamma, delta_bar) = W/(mu L^2
depth) with eps = u_a/H (compression), gamma = u_s/H (shear of the top edge
relative to the bottom) and delta_bar = delta/(2r) (opening of the central
hole). The robot needs it twice: as a numpy `evaluate` for Python-side work
(rest states, the reference stepping path, reading the ledger) and as a numba
`kernel` called inside the physics step, and its exact `hessian` for the equilibrium solver
(`fe_surrogate.law.equilibrium`). Fitted laws come from
`fe_surrogate.law.force_law` (numpy only) and `fe_surrogate.law.kernel`;
nothing else of `fe_surrogate` is imported here.

The states of a law at a fixed compression (rest states, switching points)
are in `crawler.robot.states`.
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
        hessian: numpy function (eps, gamma, delta_bar) -> second derivatives of w, shape
            broadcast(inputs) + (3, 3), axes (eps, gamma, delta_bar); exact (no finite differences).
    """

    name: str
    evaluate: Callable[..., tuple]
    kernel: Any
    hessian: Callable[..., Any]

    def __post_init__(self) -> None:
        for field in ("evaluate", "hessian"):
            if not callable(getattr(self, field)):
                raise ValueError(f"LatticeLaw.{field} must be callable, got {getattr(self, field)!r}")

    @classmethod
    def from_force_law(cls, law: Any, name: str = "force law") -> LatticeLaw:
        """Wrap a loaded `fe_surrogate.law.force_law.ForceLaw` with its numba kernel and exact Hessian
        (at one state from the kernel's fused pass, the same numbers a thousand times faster than
        the numpy one: the equilibrium solves of rest states call it point by point)."""
        from fe_surrogate.law.kernel import make_kernel

        kernel = make_kernel(law)
        return cls(name=name, evaluate=law.evaluate, kernel=kernel, hessian=_pointwise_hessian(law.hessian, kernel))

    @classmethod
    def load(cls, path: str | Path) -> LatticeLaw:
        """Load a fitted force law shipped in `assets/`."""
        from fe_surrogate.law.force_law import ForceLaw

        return cls.from_force_law(ForceLaw.load(path), name=Path(path).stem)


def _pointwise_hessian(hessian: Callable[..., Any], kernel: Any) -> Callable[..., Any]:
    """`hessian` (numpy, broadcasting), with a single finite state evaluated by the compiled kernel."""
    from fe_surrogate.law.kernel import HESSIAN_ENTRIES, JET_SIZE  # the kernel's jet layout (lazy, as make_kernel)

    def evaluate(eps, gamma, delta_bar):
        if np.ndim(eps) or np.ndim(gamma) or np.ndim(delta_bar):
            return hessian(eps, gamma, delta_bar)
        state = (float(eps), float(gamma), float(delta_bar))
        if not all(np.isfinite(state)):
            return hessian(eps, gamma, delta_bar)  # its error names the non-finite coordinate
        jet = np.empty(JET_SIZE)
        kernel(*state, jet)
        out = np.empty((3, 3))
        for n, (i, j) in enumerate(HESSIAN_ENTRIES):
            out[i, j] = out[j, i] = jet[4 + n]
        return out

    return evaluate
