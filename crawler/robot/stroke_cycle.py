"""The local gait's quasi-static cycle with the bellow in displacement control (a prescribed plate stroke), from
the law alone (no MuJoCo): `displacement_controlled_cycle`.

At compression eps the hole opening delta_bar is moved slowly from delta_closed to delta_open (stroke 1) and back
(stroke 2), the shear free (F_s = dw/dgamma = 0): at each opening the lattice sits in the energy minimum over gamma
reached from the previous one, and the bellow's force is f = dw/ddelta_bar (dimensionless, + opens the hole). Where
that minimum vanishes (a fold in gamma) the shear snaps at fixed opening: the bellow does no work there and the
energy drop is dissipated. Works (dimensionless, as w; J after x LatticeParams.energy_scale): each stroke's net
work int f ddelta_bar, and the bellow's positive work int max(f ddelta_bar, 0). Rules as crawler.gaits.accounting:
positive_per_step = the positive work of both strokes, per_phase = the positive parts of the strokes' net works,
net = their sum (0 for a path retraced without snaps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from crawler.robot.law import LatticeLaw

STEPS = 400  # opening steps per stroke (trapezoid; 2000 changes per_phase by < 1e-5 relative on the robot law)
_NEWTON = 60


@dataclass(frozen=True)
class StrokeCycle:
    """The quasi-static displacement-controlled local cycle (`displacement_controlled_cycle`; dimensionless).

    Attributes:
        strokes: ("open", "close") -> {"net", "positive"} works of the bellow.
        gamma: (stroke 1 start, stroke 1 end, stroke 2 end) shears.
        snaps: openings delta_bar where the shear snapped (either stroke).
    """

    strokes: dict[str, dict[str, float]]
    gamma: tuple[float, float, float]
    snaps: tuple[float, ...]

    @property
    def rules(self) -> dict[str, float]:
        nets = [s["net"] for s in self.strokes.values()]
        return {"positive_per_step": float(sum(s["positive"] for s in self.strokes.values())),
                "per_phase": float(sum(max(n, 0.0) for n in nets)), "net": float(sum(nets))}

    @property
    def stride_gamma(self) -> float:
        """|gamma at the open end - gamma at the start| (in H)."""
        return abs(self.gamma[1] - self.gamma[0])


def _shear_minimum(law: LatticeLaw, eps: float, gamma: float, dbar: float,
                   tol: float = 1e-13) -> tuple[float, bool, float]:
    """(the energy minimum over gamma reached downhill from `gamma` at (eps, dbar), whether it left the start's
    well, the bellow force dw/ddelta_bar there); the law is evaluated once at each state visited."""
    moved = False
    gradient = law.evaluate(eps, gamma, dbar)
    for _ in range(_NEWTON):
        w_gamma = float(gradient[2])
        curvature = float(np.asarray(law.hessian(eps, gamma, dbar))[1, 1])
        if abs(w_gamma) < tol and curvature > 0.0:
            return gamma, moved, float(gradient[3])
        if curvature > 0.0:
            gamma -= float(np.clip(w_gamma / curvature, -1e-2, 1e-2))
            gradient = law.evaluate(eps, gamma, dbar)
        else:  # no well here: walk downhill until the slope changes sign
            moved = True
            step = -math.copysign(1e-3, w_gamma)
            while float((gradient := law.evaluate(eps, gamma + step, dbar))[2]) * w_gamma > 0.0:
                gamma += step
                if abs(gamma) > 1.0:
                    raise ValueError(f"no energy minimum over gamma at eps={eps}, delta_bar={dbar}")
            gamma += step  # where `gradient` was evaluated
    raise ValueError(f"the shear did not settle at eps={eps}, delta_bar={dbar} (gamma {gamma})")


def _stroke(law: LatticeLaw, eps: float, gamma: float, d0: float, d1: float, steps: int) -> tuple[dict, float, list]:
    """One stroke from opening d0 to d1: ({"net", "positive"}, the end shear, the snap openings)."""
    openings = np.linspace(d0, d1, steps + 1)
    forces, snaps = [], []
    for dbar in openings:
        new, left, force = _shear_minimum(law, eps, gamma, float(dbar))
        if left or abs(new - gamma) > 0.02:
            snaps.append(float(dbar))
        gamma = new
        forces.append(force)
    f, dd = np.array(forces), np.diff(openings)
    power = 0.5 * (f[1:] + f[:-1]) * dd  # trapezoid per step; f dd > 0: the bellow works on the lattice
    # split each step at a sign change of f, so the positive part is exact for piecewise-linear f
    a, b = f[:-1], f[1:]
    cross = a * b < 0.0
    positive = np.where(cross, 0.5 * np.where(a * dd > 0, a, b) ** 2 / np.abs(b - a) * np.abs(dd), np.maximum(power, 0.0))
    return {"net": float(power.sum()), "positive": float(positive.sum())}, gamma, snaps


def displacement_controlled_cycle(law: LatticeLaw, eps: float, gamma_start: float, delta_closed: float,
                                  delta_open: float, steps: int = STEPS) -> StrokeCycle:
    """The law's quasi-static cycle with the hole opening prescribed (module docstring), from the rest shear
    gamma_start at delta_closed, to delta_open and back.

    Raises:
        ValueError: delta_open <= delta_closed, a non-finite input, or no shear minimum on the way.
    """
    values = (eps, gamma_start, delta_closed, delta_open)
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values) or not delta_open > delta_closed:
        raise ValueError(f"need finite eps, gamma_start and delta_closed < delta_open, got {values!r}")
    gamma0, _, _ = _shear_minimum(law, eps, float(gamma_start), float(delta_closed))
    opened, gamma1, snaps_1 = _stroke(law, eps, gamma0, float(delta_closed), float(delta_open), steps)
    closed, gamma2, snaps_2 = _stroke(law, eps, gamma1, float(delta_open), float(delta_closed), steps)
    return StrokeCycle({"open": opened, "close": closed}, (gamma0, gamma1, gamma2), tuple(snaps_1 + snaps_2))
