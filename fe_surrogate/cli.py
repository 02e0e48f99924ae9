"""Command line of the FE layer: ``python -m fe_surrogate <command>``.

Commands
--------
landscape   the bifurcation landscape of a lattice (docs/physics.md)
cusp        locus of B1 against a symmetric-mode nudge, and its cusp
active      active nudging by a force pair in the central hole at fixed compression
energy      actuation energy: local (active nudging) against global (compression)
global      global switching at the robot's compressions (bonded): states, stride, work
design      the robot's nudged lattice (bonded): cusp, nudges, landscape checks, assets
fit         sample the reduced potential by FE, fit and ship the force law;
            --report DIR: the shipped laws against direct FE
bench       mesh-convergence and timing table of the critical strain B1
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path


def _add_model_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", type=int, default=None,
                   help="element order (2: 9-node, 3: 16-node); default from the mesh study")
    p.add_argument("--level", type=int, default=None,
                   help="mesh refinement level (MeshOptions.refinement); default from the mesh study")
    p.add_argument("--arc-factor", type=int, default=None,
                   help="elements along each quarter hole wall per level; default from the mesh study")


def _landscape(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.landscape import LandscapeOptions, run_landscape
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc=args.bc, order=args.order, level=args.level, arc_factor=args.arc_factor)
    result = run_landscape(spec, LandscapeOptions(), out=Path(args.out), log=print)
    print(f"wrote {args.out}/landscape.json, branches.npz and figures "
          f"({result['wall_time_s']:.1f} s)")
    return 0


def _cusp(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.cusp import CuspOptions, run_cusp
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc=args.bc, order=args.order, level=args.level, arc_factor=args.arc_factor)
    run_cusp(spec, CuspOptions(), out=Path(args.out), log=print)
    print(f"wrote {args.out}/cusp.json and cusp.png")
    return 0


def _active(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.active import ActiveOptions, run_active
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc=args.bc, order=args.order, level=args.level, arc_factor=args.arc_factor)
    run_active(spec, ActiveOptions(eps=args.eps), Path(args.out), log=print)
    print(f"wrote {args.out}/active.json and figures")
    return 0


def _energy(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.actuation_energy import EnergyOptions, run_energy
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc="sliding", order=args.order, level=args.level, arc_factor=args.arc_factor)
    run_energy(spec, EnergyOptions(), Path(args.out), log=print)
    print(f"wrote {args.out}/energy.json and energy.png")
    return 0


def _global(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.global_switching import FILENAME, GlobalSwitchingOptions, run_global_switching
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc="bonded", order=args.order, level=args.level, arc_factor=args.arc_factor)
    try:
        rest = args.rest_eps if args.rest_eps is not None else tuple(
            e for e in GlobalSwitchingOptions.rest_eps if args.eps_low < e < args.eps_high)
        options = GlobalSwitchingOptions(eps_low=args.eps_low, eps_high=args.eps_high, rest_eps=tuple(rest))
    except ValueError as exc:
        raise SystemExit(f"global: {exc}") from exc
    result = run_global_switching(spec, options, Path(args.out), log=print)
    print(f"wrote {args.out}/{FILENAME}")
    return 0 if result["checks"]["converged"] else 1


def _design(args: argparse.Namespace) -> int:
    from fe_surrogate.studies.design import DesignOptions, run_design
    from fe_surrogate.fem.model import ModelSpec

    spec = ModelSpec.default(bc=args.bc, order=args.order, level=args.level, arc_factor=args.arc_factor)
    record = run_design(spec, DesignOptions(cusp_from=args.cusp), Path(args.out), log=print,
                        figures=Path(args.figures))
    return 0 if record["passed"] else 1


def _fit(args: argparse.Namespace) -> int:
    designs = list(dict.fromkeys(d for name in args.design for d in (("baseline", "robot") if name == "all" else (name,))))
    if args.report is not None:
        from fe_surrogate.law.report import run_report

        result = run_report(designs, Path(args.report), log=print)
        return 0 if not result["failed"] and all(r["all_goals_met"] for r in result["designs"].values()) else 1
    from fe_surrogate.law.fit import parse_size
    from fe_surrogate.law.pipeline import PipelineOptions, run_fit

    if len(designs) > 1 and (args.work is not None or args.asset is not None):
        raise SystemExit("--work and --asset name one design's files: fit one design at a time with them")
    chosen = {}
    if args.candidate is not None:
        family, _, label = args.candidate.partition(":")
        try:
            chosen = {"candidate": (family, parse_size(label))}
        except ValueError as exc:
            raise SystemExit(f"--candidate must be FAMILY:SIZE (e.g. bspline3:12 or bspline3:10x16x12): {exc}") from exc
    for name in designs:
        try:
            options = PipelineOptions.for_design(name, **chosen)
        except ValueError as exc:
            raise SystemExit(f"--candidate: {exc}") from exc
        run_fit(name, out_dir=args.work, asset_path=args.asset, options=options, log=print)
    return 0


def _bench(args: argparse.Namespace) -> int:
    from fe_surrogate.bench import mesh_study, profile_landscape
    from fe_surrogate.fem.model import ModelSpec

    mesh_study(bc=args.bc, log=print, json_path=Path(args.json) if args.json else None,
               quick=args.quick)
    if not args.no_profile:
        print()
        profile_landscape(ModelSpec.default(bc=args.bc), log=print)
    return 0


# SuperLU's supernodal kernels call BLAS on small blocks, where OpenBLAS's
# threads only spin: on this 2-core machine the default mesh's fundamental path
# takes 19 s of CPU (26 s wall) with one BLAS thread against 47 s with the
# default threading (measured back to back). Set before numpy is imported by
# the command's modules; an explicit setting by the user wins.
BLAS_THREADS = "1"


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OPENBLAS_NUM_THREADS", BLAS_THREADS)
    parser = argparse.ArgumentParser(prog="python -m fe_surrogate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("landscape", help="trace the bifurcation landscape of the baseline lattice")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="sliding")
    p.add_argument("--out", required=True, help="output folder (created)")
    _add_model_arguments(p)
    p.set_defaults(run=_landscape)

    p = sub.add_parser("cusp", help="B1 locus against the symmetric-mode nudge amplitude; cusp.json")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="sliding")
    p.add_argument("--out", required=True, help="output folder (created)")
    _add_model_arguments(p)
    p.set_defaults(run=_cusp)

    p = sub.add_parser("active", help="F_n against delta from the symmetric state EP1 (active nudging)")
    p.add_argument("--eps", type=float, default=0.0814, help="fixed compression u_a/H")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="sliding")
    p.add_argument("--out", required=True, help="output folder (created)")
    _add_model_arguments(p)
    p.set_defaults(run=_active)

    p = sub.add_parser("energy", help="local against global actuation energy (sliding BCs, u_s/L = 0.2)")
    p.add_argument("--out", required=True, help="output folder (created)")
    _add_model_arguments(p)
    p.set_defaults(run=_energy)

    p = sub.add_parser("global", help="global switching of the baseline lattice (bonded, shear and hole free): "
                                      "fundamental state at eps_low, sheared at eps_high, work of F_a")
    p.add_argument("--eps-low", type=float, default=0.03, help="low compression u_a/H (below B1)")
    p.add_argument("--eps-high", type=float, default=0.0845, help="high compression u_a/H (past B1)")
    p.add_argument("--rest-eps", type=float, nargs="*", default=None,
                   help="strains of the sheared rest states recorded between B1 and eps_high (default: those of "
                        "0.05 0.06 0.08 between eps_low and eps_high)")
    p.add_argument("--out", required=True, help="output folder (created)")
    _add_model_arguments(p)
    p.set_defaults(run=_global)

    p = sub.add_parser("design", help="the robot's lattice: nudges, landscape checks, assets/robot_design.*")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="bonded")
    p.add_argument("--out", default="assets", help="folder of the design record (default assets)")
    p.add_argument("--figures", default="out/design", help="folder of the design's figures")
    p.add_argument("--cusp", default=None, help="reuse the cusp folder of an earlier run")
    _add_model_arguments(p)
    p.set_defaults(run=_design)

    p = sub.add_parser("fit", help="FE samples -> cross-validated fit -> assets/force_law_<design>.json; "
                                   "with --report: the shipped laws against direct FE")
    p.add_argument("--design", nargs="+", choices=("baseline", "robot", "all"), default=["baseline"],
                   help="design(s) to fit or report on ('all': baseline and robot)")
    p.add_argument("--report", default=None, metavar="DIR",
                   help="instead of fitting, compare the shipped laws assets/force_law_<design>.json with "
                        "direct FE on their meshes: DIR/fit_report.json, fit_report.md, <design>_paths.png")
    p.add_argument("--work", default=None,
                   help="resumable work folder for the samples (default out/force_law_<design>_work)")
    p.add_argument("--asset", default=None, help="law file to write (default assets/force_law_<design>.json)")
    p.add_argument("--candidate", default=None, metavar="FAMILY:SIZE",
                   help="fit this cross-validated candidate (e.g. bspline3:12, or bspline3:10x16x12 for knot "
                        "intervals per axis eps x gamma x delta_bar) instead of the one the held-out errors choose")
    p.set_defaults(run=_fit)

    p = sub.add_parser("bench", help="mesh table: elements, DOFs, eps_B1, sigma_B1, error, time")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="sliding")
    p.add_argument("--quick", action="store_true",
                   help="only the meshes up to 20k DOFs (reference then: the finest of those)")
    p.add_argument("--json", default=None, help="also save the table as JSON")
    p.add_argument("--no-profile", action="store_true",
                   help="skip the timing breakdown of a whole landscape on the default mesh")
    p.set_defaults(run=_bench)

    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
