"""The gait each force law runs by default: `local_gait_for(law)` and `global_gait_for(law)`.

A fitted law gets a gait derived from the law itself (its switching forces or compressions, checked
to switch, and timing that makes it settle), marked `made_for` the law; a TEST fixture
(crawler.robot.testing) gets the gait classes' defaults, which are tuned to it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from crawler.gaits.definitions import GlobalGait, LocalGait
from crawler.robot.params import CompressionParams, LatticeParams
from crawler.robot.global_switching import global_switching
from crawler.robot.load_control import cached_compression_path, reachable_windows
from envs.laws import resolve_law
from envs.options import is_fitted_law, law_switching


#: LocalGait timing (s) of fitted laws: the fitted robot law's sheared state is only shallowly
#: stable (return switching force ~ -0.08 N against +1.1 N forward), so a bellow released before
#: the snap has settled lets the overshoot carry the lattice back (LocalGait's 0.5 s ramp / 1 s
#: hold, tuned to the TEST law, does so with force_law_robot_v2). These are the settling times of
#: crawler.gaits.definitions.switch_cycle, the accuracy study's cycle.
FITTED_LAW_TIMING = {"bellow_ramp": 1.0, "bellow_hold": 4.0, "pad_time": 0.5}
_LAW_DERIVED = ("push_force", "pull_force", "shear_sign")  # LocalGait.for_law's fields


def local_gait_for(law: Any, lattice: LatticeParams = LatticeParams(), **fields) -> LocalGait:
    """The local gait a force law runs by default: bellow forces and timing matched to the law.

    A fitted law (`envs.options.is_fitted_law`: a shipped name, a force-law file or a
    LatticeLaw): `FITTED_LAW_TIMING` and `LocalGait.for_law(law, lattice)`, i.e. push and pull
    1.1 and 2 times the law's forward and return switching forces at lattice.compression (N)
    and the law's shear sign; any of these given in `fields` wins (given all of push_force,
    pull_force and shear_sign, the law's switching cycle is not computed); made_for the law.
    bellow_control="displacement" in `fields` gives the displacement-controlled gait, whose strokes
    move the hole opening between the law's symmetric and sheared rest states. A TEST fixture
    (crawler.robot.testing, e.g. AnalyticTestLaw()): `LocalGait(**fields)`, whose 6 N defaults and
    timing are tuned to the analytic TEST law (in displacement control with the strokes between the
    law's rest states).

    Raises:
        ValueError: a fitted law with no switching cycle at lattice.compression when it is
            needed (the message of `crawler.robot.states.local_switching`), or invalid `fields`.
    """
    if not is_fitted_law(law):
        if fields.get("bellow_control") == "displacement" and "stroke_open" not in fields:
            switching = law_switching(resolve_law(law), lattice.compression)
            two_r = 2.0 * lattice.hole_radius
            fields = {"stroke_open": switching.sheared[1] * two_r, "stroke_closed": switching.symmetric[1] * two_r,
                      **fields}
        return LocalGait(**fields)
    fields = {**FITTED_LAW_TIMING, **fields}
    given = {name: fields.pop(name) for name in _LAW_DERIVED if name in fields}
    if len(given) == len(_LAW_DERIVED) and fields.get("bellow_control", "force") == "force":
        return LocalGait(**fields, **given, made_for=resolve_law(law).name)
    return dataclasses.replace(LocalGait.for_law(resolve_law(law), lattice, **fields), **given)


#: GlobalGait compressions and timing of fitted laws (global_gait_for): the shipped FE global switching's
#: compressions (crawler.report.fe: the baseline lattice from below its B1, eps = 0.039, to the FE energy
#: comparison's eps* = 0.0845) and ramps and holds that make the gait quasi-static: with a 1 s ramp and hold
#: the lattice still rings after buckling at the end of the hold (stride 4 % short of the law's, servo positive
#: work 18 % above its quasi-static loading work); with 4 s holds the stride is within 0.5 % of the law's.
FITTED_GLOBAL = {"compression_low": 0.03, "compression_high": 0.0845, "ramp_up": 4.0, "ramp_down": 4.0, "hold": 4.0}


#: GlobalGait hold (s) of fitted laws in force control: under a constant load the baseline law's lattice creeps
#: along its flat post-buckling plateau (the load rises by under 0.5 % from B1 to eps 0.06, as in FE) to rest,
#: with a time constant of about 4.4 s at its default force-controlled compression (eps 0.0485). Measured on the
#: law's own quasi-static load cycle (crawler.report.laws.law_global_force_cycle): the stride is 11.5 % short
#: with a 12 s hold, 0.8 % with 24 s, 0.01 % with 48 s; 36 s keeps it within about 0.1 %.
FITTED_GLOBAL_FORCE_HOLD = 36.0

MIN_GLOBAL_STRIDE_GAMMA = 0.01  # a law's quasi-static global stride (in H) below which global_gait_for refuses it


#: Force control: the load at compression_high must exceed every load on the law's path before it by this
#: fraction, or a load ramp does not hold the lattice there (crawler.robot.load_control).
LOAD_MARGIN = 1e-4


def robot_tilt(lattice: LatticeParams = LatticeParams(), drive: CompressionParams = CompressionParams()) -> float:
    """The robot's shear bias as a tilt of the law, b = F_b H / E (crawler.robot.scene.shear_biased). On the flat
    post-buckling plateau the tilt -b gamma shifts the load that holds a compression by b dgamma/deps (~5e-5 of
    mu L depth for the baseline law, ~1e-3 in eps at a given load), so a force-controlled servo's loads are read
    on the tilted law's path."""
    return drive.shear_bias_force * lattice.length / lattice.energy_scale


def servo_loads(law: Any, lattice: LatticeParams, low: float, high: float, shear_sign: int = 1) -> tuple[float, float]:
    """(load_low, load_high) (N): the robot's compressive loads sigma (E / H) at compressions low and high on the
    quasi-static path of the law with the default robot's shear bias (`robot_tilt`;
    crawler.robot.load_control.compression_path), checked to hold the lattice at `high`.

    Raises:
        ValueError: a load ramp does not reach `high` (the load there does not exceed every load before it by
            LOAD_MARGIN: the lattice stops short or snaps past it; the message names the reachable compressions).
    """
    resolved = resolve_law(law)
    path, _ = cached_compression_path(resolved, float(low), float(high), int(shear_sign), robot_tilt(lattice))
    before = float(path.sigma[:-1].max())
    if not path.sigma[-1] >= (1.0 + LOAD_MARGIN) * before:
        where = float(path.eps[int(path.sigma.argmax())])
        windows = ", ".join(f"[{a:.4g}, {b:.4g}]" for a, b in reachable_windows(path))
        raise ValueError(f"force law {resolved.name!r}: a compressive load ramped from eps = {low} cannot hold the lattice "
                         f"at eps = {high}: the load there (sigma = {path.sigma[-1]:.6g}) does not exceed the load "
                         f"{before:.6g} at eps = {where:.4g} before it, so the lattice stops short or snaps past it; "
                         f"load control reaches eps in {windows}")
    newtons = lattice.energy_scale / lattice.length  # N per unit sigma = dw/deps
    return float(path.sigma[0]) * newtons, float(path.sigma[-1]) * newtons


def load_reachable_compression(law: Any, target: float, low: float = FITTED_GLOBAL["compression_low"],
                               end: float = FITTED_GLOBAL["compression_high"],
                               shear_sign: int = 1) -> tuple[float, list[tuple[float, float]]]:
    """(the compression nearest `target` a load ramp from `low` can hold the law's lattice at, with the robot's
    shear bias `robot_tilt`; the reachable windows it was chosen from, crawler.robot.load_control.reachable_windows
    of the path up to `end`): in the window nearest `target`, the state
    whose load is midway between the window's end loads (the most margin both ways: against stopping short and
    against snapping on past the window's limit load); windows whose loads span less than 4 LOAD_MARGIN are
    skipped."""
    path, _ = cached_compression_path(resolve_law(law), float(low), float(end), int(shear_sign), robot_tilt())
    spans, windows = [], reachable_windows(path)
    for a, b in windows:
        inside = (path.eps >= a) & (path.eps <= b)
        lo, hi = float(path.sigma[inside].min()), float(path.sigma[inside].max())
        if a > low and hi - lo > 4.0 * LOAD_MARGIN * hi:  # room for LOAD_MARGIN both ways at the middle
            spans.append((a, b, inside, 0.5 * (lo + hi)))
    if not spans:
        raise ValueError(f"force law {resolve_law(law).name!r}: no compression in ({low}, {end}] a load ramp holds")
    a, b, inside, mid = min(spans, key=lambda w: 0.0 if w[0] <= target <= w[1] else min(abs(target - w[0]), abs(target - w[1])))
    return float(np.interp(mid, path.sigma[inside], path.eps[inside])), windows


def global_gait_for(law: Any, lattice: LatticeParams = LatticeParams(), shear_sign: int = 1, **fields) -> GlobalGait:
    """The global gait a force law runs by default.

    A fitted law (`envs.options.is_fitted_law`): `FITTED_GLOBAL` (any of them given in `fields` wins),
    made_for the law, after checking that the law switches between the two compressions
    (crawler.robot.global_switching.global_switching: its natural path loses stability (B1) between them, or
    shears smoothly to the side shear_sign), by at least MIN_GLOBAL_STRIDE_GAMMA, and that
    compression_low is below its B1. shear_sign: the
    side the robot's shear bias (CompressionParams.shear_bias_force, > 0 by default) buckles it to. A
    TEST fixture: `GlobalGait(**fields)` (defaults tuned to the pitchfork TEST law). The global switch
    does not depend on `lattice`'s compression (the gait starts at compression_low).

    servo_control="force" in `fields`: the loads load_low, load_high (N) the law's path has at the two
    compressions (`servo_loads`, also for a TEST fixture; either given in `fields` wins), `lattice` setting the
    force scale E / H. A fitted law's default compression_high is then the one nearest FITTED_GLOBAL's that a
    load ramp holds (`load_reachable_compression`), and its default hold FITTED_GLOBAL_FORCE_HOLD.

    Raises:
        ValueError: the law does not switch between the compressions or hardly shears (naming
            the law and why), a load ramp does not hold the lattice at compression_high (force
            control), or invalid `fields`.
    """
    if fields.get("servo_control") == "force" and not {"load_low", "load_high"} <= set(fields):
        fitted = is_fitted_law(law)
        low = fields.get("compression_low", FITTED_GLOBAL["compression_low"] if fitted else GlobalGait.compression_low)
        if "compression_high" not in fields and fitted:  # FITTED_GLOBAL's, or the nearest a load ramp holds
            fields["compression_high"], _ = load_reachable_compression(law, FITTED_GLOBAL["compression_high"], low,
                                                                       shear_sign=shear_sign)
        high = fields.get("compression_high", GlobalGait.compression_high)
        loads = dict(zip(("load_low", "load_high"), servo_loads(law, lattice, low, high, shear_sign)))
        fields = {**loads, **fields}
    if not is_fitted_law(law):
        return GlobalGait(shear_sign=shear_sign, **fields)
    force = {"hold": FITTED_GLOBAL_FORCE_HOLD} if fields.get("servo_control") == "force" else {}
    fields = {**FITTED_GLOBAL, **force, **fields}
    resolved = resolve_law(law)
    low, high = fields["compression_low"], fields["compression_high"]
    try:
        switch = global_switching(resolved, low, high, shear_sign)
    except ValueError as error:
        raise ValueError(f"force law {resolved.name!r} has no global switching between compressions {low} and "
                         f"{high} (a GlobalGait cannot crawl on it): {error}") from error
    if switch.stride_gamma < MIN_GLOBAL_STRIDE_GAMMA:
        raise ValueError(f"force law {resolved.name!r} hardly shears between compressions {low} and {high} (quasi-static "
                         f"stride gamma {switch.stride_gamma:.3g} H, B1 "
                         f"{'none' if switch.eps_critical is None else f'{switch.eps_critical:.4g}'}): a GlobalGait "
                         "does not crawl on it")
    if switch.eps_critical is not None and not low < switch.eps_critical < high:
        raise ValueError(f"force law {resolved.name!r}: B1 at eps = {switch.eps_critical:.5g} is not between "
                         f"compression_low {low} and compression_high {high}")
    return GlobalGait(shear_sign=shear_sign, made_for=resolved.name, **fields)
