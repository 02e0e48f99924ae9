"""Benchmarks of the FE layer (``python -m fe_surrogate bench``).

`mesh_study`: for each element order and refinement level, the fundamental
path of the baseline lattice up to just past B1, with eps_B1, sigma_B1, their
difference from the finest mesh of the study, and the wall time; then the
default mesh rule (the cheapest mesh whose eps_B1 is within 0.5 % of the
finest).  `profile_landscape`: where the time of a whole landscape goes
(assembly, factorization, eigen-solves, the rest), from cProfile.
"""
from __future__ import annotations

import cProfile
import json
import pstats
import time
from pathlib import Path
from typing import Callable

from fe_surrogate.studies.landscape import LandscapeOptions, Tracer, first_critical_point, run_landscape
from fe_surrogate.fem.lattice_problem import LatticeState
from fe_surrogate.fem.mesh import lattice_mesh
from fe_surrogate.fem.model import LatticeModel, ModelSpec

DEFAULT_MESH_TOLERANCE = 0.005  # relative eps_B1 difference from the finest mesh


# (order, level, arc_factor) of the mesh study: the uniform families of
# `MeshOptions.refinement` at orders 2 and 3, and the arc-refined family.
STUDY_MESHES = ((2, 1, 2), (2, 2, 2), (2, 3, 2), (2, 4, 2), (3, 1, 2), (3, 2, 2), (3, 3, 2), (3, 4, 2),
                (3, 2, 3), (3, 4, 3))
QUICK_MAX_DOFS = 20_000


def b1_on_mesh(spec: ModelSpec, eps_stop: float = 0.07) -> dict:
    """Trace the fundamental path to eps_stop and pinpoint B1; returns a table row."""
    t0 = time.perf_counter()
    model = LatticeModel(spec)
    tracer = Tracer(model, LandscapeOptions(eps_max=eps_stop, sheared_samples=(),
                                            symmetric_samples=(), homotopy_eps=eps_stop), lambda s: None)
    problem = model.problem("u_a", LatticeState({"u_a": 0.0}), symmetric=True)
    branch = tracer.trace("fundamental", problem, model.zero_state(), 0.0, tracer.base)
    b1 = first_critical_point(branch)
    r = problem.readouts(b1.x, b1.lam)
    return {"order": spec.mesh.order, "n_arc": spec.mesh.n_arc, "n_radial": spec.mesh.n_radial,
            "n_strip": spec.mesh.n_strip, "elements": int(model.mesh.n_elements),
            "dofs": int(model.mesh.n_dofs), "eps_B1": float(r["eps"]), "sigma_B1": float(r["sigma"]),
            "kind": b1.kind, "wall_s": time.perf_counter() - t0}


def mesh_study(bc: str = "sliding", log: Callable = print, json_path: Path | None = None,
               quick: bool = False) -> list[dict]:
    """Print the mesh table and the default-mesh rule; optionally save it as JSON."""
    rows = []
    for order, level, arc in STUDY_MESHES:
        spec = ModelSpec.default(bc=bc, order=order, level=level, arc_factor=arc)
        if quick and 2 * lattice_mesh(spec.geometry, spec.mesh).n_nodes > QUICK_MAX_DOFS:
            continue
        rows.append(b1_on_mesh(spec) | {"level": level, "arc_factor": arc})
        log(f"  order {order} level {level} arc {arc}: {rows[-1]['dofs']} DOFs, "
            f"eps_B1 = {rows[-1]['eps_B1']:.6f} ({rows[-1]['wall_s']:.1f} s)")
    finest = max(rows, key=lambda r: (r["dofs"], r["order"]))
    for r in rows:
        r["eps_rel_diff"] = r["eps_B1"] / finest["eps_B1"] - 1.0
        r["sigma_rel_diff"] = r["sigma_B1"] / finest["sigma_B1"] - 1.0
    ok = [r for r in rows if abs(r["eps_rel_diff"]) <= DEFAULT_MESH_TOLERANCE and r is not finest]
    choice = min(ok, key=lambda r: r["dofs"]) if ok else finest
    log(f"\nB1 of the baseline lattice ({bc} BCs) against the mesh; reference: the finest, "
        f"{finest['dofs']} DOFs")
    log(f"{'order':>5} {'level':>5} {'arc':>3} {'n_arc':>5} {'n_rad':>5} {'elements':>8} {'DOFs':>7} "
        f"{'eps_B1':>10} {'sigma_B1':>10} {'d eps':>9} {'d sigma':>9} {'time s':>7}")
    for r in rows:
        log(f"{r['order']:>5} {r['level']:>5} {r['arc_factor']:>3} {r['n_arc']:>5} {r['n_radial']:>5} "
            f"{r['elements']:>8} {r['dofs']:>7} {r['eps_B1']:>10.6f} {r['sigma_B1']:>10.6f} "
            f"{100 * r['eps_rel_diff']:>8.3f}% {100 * r['sigma_rel_diff']:>8.3f}% {r['wall_s']:>7.1f}")
    log(f"cheapest mesh within {100 * DEFAULT_MESH_TOLERANCE:g}% of the reference eps_B1: order "
        f"{choice['order']}, level {choice['level']}, arc_factor {choice['arc_factor']} "
        f"({choice['dofs']} DOFs)")
    if json_path is not None:
        json_path.write_text(json.dumps({"rows": rows, "choice": choice, "bc": bc}, indent=1))
    return rows


# (file suffix, function name) of the entry points whose cumulative time makes a category
_CATEGORIES = {
    "assembly": (("assembly.py", "linearize"), ("assembly.py", "internal_force"), ("assembly.py", "energy")),
    "factorization": (("linalg.py", "factorize"),),
    "eigen-solves": (("linalg.py", "lowest_eigenpairs"),),
    "triangular solves": (("~", "<method 'solve' of 'SuperLU' objects>"),),
}


def profile_landscape(spec: ModelSpec, log: Callable = print) -> dict:
    """Run the landscape in one process under cProfile; print and return the time per
    category (s), the CPU time per stage and that of the critical path of the 2-worker run."""
    profiler = cProfile.Profile()
    t0 = time.perf_counter()
    profiler.enable()
    result = run_landscape(spec, LandscapeOptions(), workers=1)
    profiler.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(profiler).stats
    split = {}
    for cat, keys in _CATEGORIES.items():
        split[cat] = sum(v[3] for (file, _, name), v in stats.items()
                         if any(file.endswith(f) and name == n for f, n in keys))
    # solves inside eigen-solves are counted there too; the rest is "other"
    split["other"] = max(total - sum(split.values()), 0.0)
    log(f"landscape ({spec.bc}, order {spec.mesh.order}, level {spec.mesh.n_radial}): {total:.1f} s")
    for cat, t in split.items():
        log(f"  {cat:>18}: {t:6.1f} s ({100 * t / total:4.1f}%)")
    cpu = result["cpu_time_s"]
    log("CPU time per stage (s; with 2 workers, fundamental + sheared run beside homotopy + symmetric):")
    for name, t in [("main process", cpu["main"]), *cpu["stages"].items(), *cpu["paths"].items()]:
        log(f"  {name:>24}: {t:6.1f}")
    log(f"  critical path (the idle wall time with 2 workers): {result['critical_path_cpu_s']:.1f} s")
    return {"total_s": total, **{f"{k}_s": v for k, v in split.items()},
            "stage_cpu_s": cpu["stages"], "critical_path_cpu_s": result["critical_path_cpu_s"]}
