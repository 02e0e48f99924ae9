"""Options of the continuation engine (frozen, checked; override with `dataclasses.replace`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from fe_surrogate.numerics.newton import NewtonOptions

__all__ = ["ContinuationOptions", "PINPOINT_POLICIES"]

PINPOINT_POLICIES = ("all", "stability", "none")


def _corrector_defaults() -> NewtonOptions:
    return NewtonOptions(atol=1e-10, rtol=0.0, xtol=1e-9, max_iter=12, max_backtracks=4)


@dataclass(frozen=True)
class ContinuationOptions:
    """Pseudo-arclength continuation settings.

    Arclength is measured in the weighted norm ``|dz|^2 = sum_i w_i dx_i^2 +
    theta * dlam^2`` (w: the problem's ``inner_weights``, default 1), in
    units of that norm; lam is the problem's parameter (its own units).

    ds: initial step (> 0 or < 0); its sign chooses the initial direction of lam.
    ds_min, ds_max: bounds on |ds|; a step that fails at |ds| < ds_min ends the branch.
    max_steps: maximum number of accepted continuation steps.
    theta: weight of lam in the arclength norm (> 0).
    lam_min, lam_max: the branch ends exactly on these values of lam.
    targets: values of lam to land on exactly (recorded as special points "target").
    detect: detect, pinpoint and classify folds and bifurcation points.
    stop_at_fold: end the branch at the first step that reverses the direction
        in which lam moves (a fold in lam, stop reason "fold"; the point past
        the fold ends the branch). For sweeps whose states past a fold belong
        to another sheet.
    pinpoint: which detected points are pinpointed: "all"; "stability",
        only those where the number of negative eigenvalues changes to or
        from 0 (the branch loses or gains stability; points of unknown
        inertia are pinpointed too); "none". The others are recorded
        unpinpointed, at the end of the step that brackets them
        (`SpecialPoint.pinpointed` False, precision = the step).
    pinpoint_tol: pinpointing stops when the arclength bracket is narrower than
        pinpoint_tol times the step that contained the point.
    pinpoint_max_iter: maximum Illinois iterations per point.
    max_step_angle_deg: a step whose tangent or secant turns by more than this
        angle from the previous tangent is rejected and cut back (catches
        branch jumping); 180 disables the check.
    grow, shrink: step-size factors after a fast corrector / a rejected step.
    fast_iterations: a corrector converging with at most this many fresh
        factorizations (Newton iterations; with ``chord``, refactorizations)
        grows ds.
    newton: options of the corrector (on the augmented variable z = (x, lam)).
    chord: correct with the chord (modified Newton) iteration first, reusing
        the factorization at the previous point (residual evaluations and
        solves only); full Newton takes over where it contracts too slowly.
        Off (default): full Newton only. It halves the factorizations on the
        FE landscape but, measured on the default mesh, not the run time yet.
    chord_max_iter: chord iterations before full Newton takes over.
    chord_contraction: full Newton takes over when a chord iteration reduces
        the residual norm by less than this factor (in (0, 1)).
    chord_broyden: Broyden (secant) updates of the chord matrix during the
        chord iterations (see `fe_surrogate.numerics.newton.chord`).
    chord_refactorizations: where the chord iteration contracts too slowly,
        refactorize at its best iterate and restart it, at most this many
        times, before full Newton takes over.
    """

    ds: float = 0.01
    ds_min: float = 1e-8
    ds_max: float = 0.1
    max_steps: int = 1000
    theta: float = 1.0
    lam_min: float = -math.inf
    lam_max: float = math.inf
    targets: tuple[float, ...] = ()
    detect: bool = True
    stop_at_fold: bool = False
    pinpoint: str = "all"
    pinpoint_tol: float = 1e-10
    pinpoint_max_iter: int = 60
    max_step_angle_deg: float = 30.0
    grow: float = 1.5
    shrink: float = 0.5
    fast_iterations: int = 3
    newton: NewtonOptions = field(default_factory=_corrector_defaults)
    chord: bool = False
    chord_max_iter: int = 10
    chord_contraction: float = 0.5
    chord_broyden: bool = True
    chord_refactorizations: int = 2

    def __post_init__(self):
        if not (math.isfinite(self.ds) and self.ds != 0):
            raise ValueError(f"ds must be finite and nonzero, got {self.ds}")
        if not 0 < self.ds_min <= abs(self.ds) <= self.ds_max < math.inf:
            raise ValueError(f"need 0 < ds_min <= |ds| <= ds_max < inf, got {self.ds_min}, {self.ds}, {self.ds_max}")
        if not (isinstance(self.max_steps, int) and self.max_steps >= 1):
            raise ValueError(f"max_steps must be an int >= 1, got {self.max_steps}")
        if not (math.isfinite(self.theta) and self.theta > 0):
            raise ValueError(f"theta must be finite and > 0, got {self.theta}")
        if not self.lam_min < self.lam_max:
            raise ValueError(f"need lam_min < lam_max, got {self.lam_min}, {self.lam_max}")
        object.__setattr__(self, "targets", tuple(float(t) for t in self.targets))
        if not all(math.isfinite(t) for t in self.targets):
            raise ValueError(f"targets must be finite, got {self.targets}")
        if self.pinpoint not in PINPOINT_POLICIES:
            raise ValueError(f"pinpoint must be one of {PINPOINT_POLICIES}, got {self.pinpoint!r}")
        if not 0 < self.pinpoint_tol < 1:
            raise ValueError(f"pinpoint_tol must be in (0, 1), got {self.pinpoint_tol}")
        if not (isinstance(self.pinpoint_max_iter, int) and self.pinpoint_max_iter >= 1):
            raise ValueError(f"pinpoint_max_iter must be an int >= 1, got {self.pinpoint_max_iter}")
        if not 0 < self.max_step_angle_deg <= 180:
            raise ValueError(f"max_step_angle_deg must be in (0, 180], got {self.max_step_angle_deg}")
        if not (self.grow >= 1 and 0 < self.shrink < 1):
            raise ValueError(f"need grow >= 1 and 0 < shrink < 1, got {self.grow}, {self.shrink}")
        if not (isinstance(self.fast_iterations, int) and self.fast_iterations >= 1):
            raise ValueError(f"fast_iterations must be an int >= 1, got {self.fast_iterations}")
        if not (isinstance(self.chord_max_iter, int) and self.chord_max_iter >= 1):
            raise ValueError(f"chord_max_iter must be an int >= 1, got {self.chord_max_iter}")
        if not 0 < self.chord_contraction < 1:
            raise ValueError(f"chord_contraction must be in (0, 1), got {self.chord_contraction}")
        if not (isinstance(self.chord_refactorizations, int) and self.chord_refactorizations >= 0):
            raise ValueError(f"chord_refactorizations must be an int >= 0, got {self.chord_refactorizations}")
        if not isinstance(self.newton, NewtonOptions):
            raise ValueError(f"newton must be a NewtonOptions, got {type(self.newton).__name__}")
