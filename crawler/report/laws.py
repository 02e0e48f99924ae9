"""The force laws the report's simulated sections run, and the laws' own quasi-static cycles at robot scale.

`law_cycle` (the local switching cycle: forces, stride), `law_local_cycle` (the force-controlled local cycle at
a gait's bellow forces), `law_local_stroke_cycle` (the displacement-controlled one, crawler.robot.stroke_cycle),
`law_global_cycle` (the global switch between a gait's compressions) and `law_global_force_cycle` (the same under
a load ramp, crawler.robot.load_control) come from the law alone; they show the error of the fit (law against
FE) apart from that of the dynamics (simulated against the law).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crawler.report.fe import ASSETS
from crawler.robot.params import LatticeParams
from crawler.robot.force_cycle import force_controlled_cycle
from crawler.robot.global_switching import global_switching
from crawler.robot.load_control import cached_compression_path, load_cycle
from crawler.robot.stroke_cycle import displacement_controlled_cycle
from crawler.gaits.for_law import robot_tilt
from crawler.robot.testing import AnalyticTestLaw
from envs.laws import resolve_law
from envs.options import is_fitted_law, law_switching


TEST_LAW_NAME = "test"
LAW_ASSETS = {"robot": "force_law_robot.json", "baseline": "force_law_baseline.json"}


def law_object(law: Any) -> Any:
    """What the env, the sweep workers and the accuracy study take: "test" is the analytic TEST law."""
    return AnalyticTestLaw() if law == TEST_LAW_NAME else law


def law_label(law: Any) -> str:
    return "analytic TEST law (not fitted to FE)" if not isinstance(law, str | Path) else str(law)


def law_cycle(law: Any, lattice: LatticeParams) -> dict[str, float]:
    """The law's own local switching cycle at lattice.compression, at robot scale
    (crawler.robot.states.local_switching via the cached envs.options.law_switching).

    Keys: forward_N (> 0) and return_N (< 0), the bellow forces at which it switches (N, + opens
    the hole); shear_sign, the sign of gamma in its sheared rest state; stride_mm, its
    quasi-static stride (`LocalSwitching.stride_gamma` times H, mm).

    Raises:
        ValueError: the law has no local switching cycle at that compression.
    """
    switching = law_switching(resolve_law(law), lattice.compression)
    newtons = lattice.hole_force_scale
    return {"forward_N": switching.forward.force * newtons, "return_N": switching.back.force * newtons,
            "shear_sign": switching.shear_sign, "stride_mm": 1e3 * switching.stride_gamma * lattice.length}


def law_global_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, float] | None, str]:
    """The law's own quasi-static global switch between the global gait's compressions, at robot scale
    (crawler.robot.global_switching.global_switching with gait.compression_low, compression_high, shear_sign), and a
    note saying what it is.

    Returns ({"stride_mm": |gamma_high - gamma_low| H (mm), "work_J": (w_high - w_low) x
    LatticeParams.energy_scale (J), "eps_critical": the law's B1 or None}, note), or (None, note
    saying why) when the law has no such switch (ValueError of global_switching).
    """
    try:
        switch = global_switching(resolve_law(law), gait.compression_low, gait.compression_high, gait.shear_sign)
    except ValueError as error:
        return None, f"global gait: the law has no quasi-static global switch ({error}): its stride_law_mm is n/a"
    record = {"stride_mm": 1e3 * switch.stride_gamma * lattice.length, "work_J": switch.work * lattice.energy_scale,
              "eps_critical": switch.eps_critical}
    critical = "stays stable" if switch.eps_critical is None else f"loses stability at eps = {switch.eps_critical:.5g}"
    return record, (f"global gait, the law's own quasi-static switch (crawler.robot.global_switching.global_switching): natural "
                    f"path {critical}, stride {record['stride_mm']:.4g} mm, work w_high - w_low = "
                    f"{record['work_J']:.4g} J (the loading work where the path is reversible)")


def law_global_force_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, Any] | None, str]:
    """The law's own quasi-static global cycle under a load ramped between the loads at the gait's compressions
    (crawler.robot.load_control.load_cycle on the path of the law with the robot's shear bias), at robot scale.

    Returns ({"work_J": per_phase (J), "rules_J", "stride_mm", "snaps": [(eps_from, eps_to)], "eps_critical"},
    note), or (None, note saying why).
    """
    try:
        path, b1 = cached_compression_path(resolve_law(law), gait.compression_low, gait.compression_high,
                                           gait.shear_sign, robot_tilt(lattice))
    except ValueError as error:
        return None, f"global gait in force control: the law has no compression path ({error})"
    cycle = load_cycle(path, b1)
    joules = lattice.energy_scale
    snaps = [(s.eps_from, s.eps_to) for s in (*cycle.loading_snaps, *cycle.unloading_snaps)]
    record = {"work_J": cycle.rules["per_phase"] * joules, "rules_J": {k: v * joules for k, v in cycle.rules.items()},
              "stride_mm": 1e3 * abs(cycle.gamma_reached - path.gamma[0]) * lattice.length, "snaps": snaps,
              "eps_critical": b1, "reaches_end": cycle.reaches_end}
    where = ", ".join(f"{a:.4g} -> {b:.4g}" for a, b in snaps) or "none"
    return record, (f"global gait in force control, the law's own quasi-static load cycle (crawler.robot.load_control."
                    f"load_cycle, with the robot's shear bias): snaps at constant load (eps) {where}; stride "
                    f"{record['stride_mm']:.4g} mm, per_phase {record['work_J']:.4g} J, net (the snaps' dissipation) "
                    f"{record['rules_J']['net']:.3g} J")


def law_local_stroke_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, Any] | None, str]:
    """The law's own quasi-static local cycle with the hole opening prescribed between the displacement-controlled
    gait's strokes (crawler.robot.stroke_cycle.displacement_controlled_cycle at lattice.compression), at robot scale.

    Returns ({"work_J": per_phase (J), "rules_J", "stride_mm", "snaps"}, note), or (None, note saying why).
    """
    two_r, resolved = 2.0 * lattice.hole_radius, resolve_law(law)
    try:
        start = law_switching(resolved, lattice.compression).symmetric[0]
        cycle = displacement_controlled_cycle(resolved, lattice.compression, start, gait.stroke_closed / two_r,
                                              gait.stroke_open / two_r)
    except ValueError as error:
        return None, f"local gait (displacement control): the law has no quasi-static stroke cycle ({error})"
    joules = lattice.energy_scale
    record = {"work_J": cycle.rules["per_phase"] * joules, "rules_J": {k: v * joules for k, v in cycle.rules.items()},
              "stride_mm": 1e3 * cycle.stride_gamma * lattice.length, "snaps": list(cycle.snaps)}
    return record, (f"local gait (displacement control), energy_law_qs_per_cycle_J: the law's own quasi-static cycle "
                    f"with the hole opening moved between the strokes (crawler.robot.stroke_cycle), shear free: "
                    f"per_phase {record['work_J']:.4g} J, positive_per_step {record['rules_J']['positive_per_step']:.4g} J, "
                    f"net {record['rules_J']['net']:.3g} J, stride {record['stride_mm']:.4g} mm, "
                    f"{len(cycle.snaps)} shear snaps")


def law_local_cycle(law: Any, lattice: LatticeParams, gait: Any) -> tuple[dict[str, Any] | None, str]:
    """The law's own quasi-static local cycle at the local gait's bellow forces, at robot scale
    (crawler.robot.force_cycle.force_controlled_cycle at lattice.compression with the hole forces
    f = gait.push_force / hole_force_scale and -gait.pull_force / hole_force_scale, gait.shear_sign),
    and a note saying what it is.

    Returns ({"work_J": its positive bellow work (J), "work_net_J": its net bellow work (J; the energy
    its snaps dissipate), "legs": {leg: {"positive_J", "net_J", "snap_forces_N"}}}, note), or (None,
    note saying why) when the law has no such cycle at these forces (a ValueError of
    force_controlled_cycle, e.g. a force that does not switch).
    """
    newtons, joules = lattice.hole_force_scale, lattice.energy_scale
    try:
        cycle = force_controlled_cycle(resolve_law(law), lattice.compression, gait.push_force / newtons,
                                       -gait.pull_force / newtons, shear_sign=gait.shear_sign)
    except ValueError as error:
        return None, (f"local gait: the law has no quasi-static force-controlled cycle at the gait's forces ({error}): "
                      "its energy_law_qs_per_cycle_J is n/a")
    legs = {leg.name: {"positive_J": leg.work_positive * joules, "net_J": leg.work_net * joules,
                       "snap_forces_N": [snap.force * newtons for snap in leg.snaps]} for leg in cycle.legs}
    record = {"work_J": cycle.work_positive * joules, "work_net_J": cycle.work_net * joules, "legs": legs}
    parts = ", ".join(f"{name} {leg['positive_J']:.4g} / {leg['net_J']:.4g} J" for name, leg in legs.items())
    snaps = ", ".join(f"{f:.4g} N" for leg in legs.values() for f in leg["snap_forces_N"])
    return record, (f"local gait, energy_law_qs_per_cycle_J: the law's own quasi-static cycle at the gait's bellow forces "
                    f"(push {gait.push_force:.4g} N, pull {gait.pull_force:.4g} N; crawler.robot.force_cycle."
                    "force_controlled_cycle): the force moved infinitely slowly between 0 and them, the lattice following "
                    f"its stable equilibrium and snapping at constant force where that is lost (at {snaps}); positive / "
                    f"net bellow work per leg: {parts}; positive work {record['work_J']:.4g} J (what a pump that "
                    f"recovers nothing supplies), net {record['work_net_J']:.4g} J (energy_net_law_qs_per_cycle_J: what "
                    "the snaps dissipate)")


def global_gait_law(law: Any) -> tuple[Any, str]:
    """(the law the global gait runs, a note saying which): the shipped baseline law when present."""
    if (ASSETS / LAW_ASSETS["baseline"]).is_file():
        return "baseline", f"force law baseline (assets/{LAW_ASSETS['baseline']})"
    return law, (f"force law {law_label(law)}: assets/{LAW_ASSETS['baseline']} is missing, so compression "
                 "may not switch this law")


def local_gait_label(law: Any, gait: Any) -> str:
    """How the local gait was chosen (crawler.gaits.run.local_gait_for) and its bellow forces."""
    rule = "LocalGait.for_law" if is_fitted_law(law) else "default LocalGait (TEST law)"
    return f"{rule}: push {gait.push_force:.4g} N, pull {gait.pull_force:.4g} N"
