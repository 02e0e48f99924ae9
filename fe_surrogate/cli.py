"""Command line of the FE layer: ``python -m fe_surrogate <command>``.

Commands
--------
landscape   the bifurcation landscape of a lattice
cusp        locus of B1 against a symmetric-mode nudge, and its cusp
active      active nudging by a force pair in the central hole at fixed compression
energy      actuation energy: local (active nudging) against global (compression)
global      global switching at the robot's compressions (bonded): states, stride, work
design      the robot's nudged lattice (bonded): cusp, nudges, landscape checks, assets
fit         sample the reduced potential by FE, fit and ship the force law;
            --report DIR: the shipped laws against direct FE
modes       vibration modes at the gaits' stance states: masses, damping, modes.json
bench       mesh-convergence and timing table of the critical strain B1

Each command imports its modules inside its function: the command line itself
loads in ~0.1 s, all the FE modules behind it in 5 to 30 s (scipy, matplotlib,
the FE stack; measured 0.10 s against 31 s on a loaded 2-core machine), and
numpy loads only after `main` has pinned the BLAS threads (`BLAS_THREADS`).
"""
from __future__ import annotations

import argparse
import os
import sys
import traceback
from contextlib import contextmanager

from fe_surrogate.numerics.paths import OutputPathError, output_file, output_folder


class UsageError(Exception):
    """A user error: printed as one line on stderr, exit code 2, before any expensive work."""


class _Parser(argparse.ArgumentParser):
    """argparse with its errors as one line on stderr (exit code 2), like every other user error."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


#: Largest mesh level and arc factor the command line accepts: the mesh study's finest mesh is
#: level 4 (33.8k DOFs at order 3); level 12 is already ~300k DOFs and hours per landscape.
MAX_MESH_LEVEL = 12


def _mesh_count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 1 <= value <= MAX_MESH_LEVEL:
        raise argparse.ArgumentTypeError(f"must lie in 1..{MAX_MESH_LEVEL}, got {value}")
    return value


def _add_model_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--order", type=int, choices=(2, 3), default=None,
                   help="element order (2: 9-node, 3: 16-node); default from the mesh study")
    p.add_argument("--level", type=_mesh_count, default=None,
                   help=f"mesh refinement level 1..{MAX_MESH_LEVEL} (MeshOptions.refinement); default from the "
                        "mesh study")
    p.add_argument("--arc-factor", type=_mesh_count, default=None,
                   help="elements along each quarter hole wall per level (arc factor x level even); default from "
                        "the mesh study")


@contextmanager
def _user_input(what: str):
    """ValueErrors raised while checking `what` (options built from the arguments) are user errors."""
    try:
        yield
    except ValueError as exc:
        raise UsageError(f"{what}: {exc}") from exc


def _spec(args: argparse.Namespace, bc: str):
    """The FE model's options from the arguments, checked before any work."""
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.fem.model import ModelSpec

    with _user_input("mesh"):
        return ModelSpec.default(bc=bc, order=args.order, level=args.level, arc_factor=args.arc_factor)


def _landscape(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.landscape import LandscapeOptions, run_landscape

    out, spec = output_folder(args.out), _spec(args, args.bc)
    result = run_landscape(spec, LandscapeOptions(), out=out, log=print)
    print(f"wrote {args.out}/landscape.json, branches.npz and figures "
          f"({result['wall_time_s']:.1f} s)")
    return 0


def _cusp(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.cusp import CuspOptions, run_cusp

    out, spec = output_folder(args.out), _spec(args, args.bc)
    run_cusp(spec, CuspOptions(), out=out, log=print)
    print(f"wrote {args.out}/cusp.json and cusp.png")
    return 0


def _active(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.active import ActiveOptions, run_active

    out, spec = output_folder(args.out), _spec(args, args.bc)
    with _user_input("--eps"):
        options = ActiveOptions(eps=args.eps)
    run_active(spec, options, out, log=print)
    print(f"wrote {args.out}/active.json and figures")
    return 0


def _energy(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.actuation_energy import EnergyOptions, run_energy

    out, spec = output_folder(args.out), _spec(args, "sliding")
    run_energy(spec, EnergyOptions(), out, log=print)
    print(f"wrote {args.out}/energy.json and energy.png")
    return 0


def _global(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.global_switching import FILENAME, GlobalSwitchingOptions, run_global_switching

    out, spec = output_folder(args.out), _spec(args, "bonded")
    with _user_input("global"):
        rest = args.rest_eps if args.rest_eps is not None else tuple(
            e for e in GlobalSwitchingOptions.rest_eps if args.eps_low < e < args.eps_high)
        options = GlobalSwitchingOptions(eps_low=args.eps_low, eps_high=args.eps_high, rest_eps=tuple(rest))
    result = run_global_switching(spec, options, out, log=print)
    print(f"wrote {args.out}/{FILENAME}")
    return 0 if result["checks"]["converged"] else 1


def _design(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.studies.design import DesignOptions, run_design

    out, figures, spec = output_folder(args.out), output_folder(args.figures, "--figures"), _spec(args, args.bc)
    with _user_input("--cusp"):
        options = DesignOptions(cusp_from=args.cusp)
    record = run_design(spec, options, out, log=print, figures=figures)
    return 0 if record["passed"] else 1


def _fit(args: argparse.Namespace) -> int:
    designs = list(dict.fromkeys(d for name in args.design for d in (("baseline", "robot") if name == "all" else (name,))))
    if args.report is not None:
        # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
        from fe_surrogate.law.report import run_report

        result = run_report(designs, output_folder(args.report, "--report"), log=print)
        return 0 if not result["failed"] and all(r["all_goals_met"] for r in result["designs"].values()) else 1
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.law.fit import parse_size
    from fe_surrogate.law.pipeline import PipelineOptions, run_fit

    if len(designs) > 1 and (args.work is not None or args.asset is not None):
        raise UsageError("--work and --asset name one design's files: fit one design at a time with them")
    work, asset = output_folder(args.work, "--work"), output_file(args.asset, "--asset")
    chosen = {}
    if args.candidate is not None:
        family, _, label = args.candidate.partition(":")
        try:
            chosen = {"candidate": (family, parse_size(label))}
        except ValueError as exc:
            raise UsageError(f"--candidate must be FAMILY:SIZE (e.g. bspline3:12 or bspline3:10x16x12): {exc}") from exc
    if args.rest_weight is not None:
        chosen["rest_weight"] = args.rest_weight
    if args.rest_step is not None:
        chosen["rest_eps_step"] = args.rest_step
    for name in designs:
        try:
            options = PipelineOptions.for_design(name, **chosen)
        except ValueError as exc:
            raise UsageError(f"fit: {exc}") from exc
        run_fit(name, out_dir=work, asset_path=asset, options=options, log=print)
    return 0


def _modes(args: argparse.Namespace) -> int:
    from fe_surrogate.dynamics.study import FIGURE, FILENAME, ModesOptions, run_modes

    try:
        options = ModesOptions(top_mass_local=args.top_mass_local, top_mass_global=args.top_mass_global,
                               scale=args.scale, depth=args.depth)
    except ValueError as exc:
        raise UsageError(f"modes: {exc}") from exc
    result = run_modes(options, output_folder(args.out),  designs=tuple(args.design), log=print)
    print(f"wrote {args.out}/{FILENAME} and {FIGURE} ({result['wall_time_s']:.0f} s)")
    return 0


def _bench(args: argparse.Namespace) -> int:
    # lazy: this command's FE modules only, after main() pins the BLAS threads (module docstring)
    from fe_surrogate.bench import mesh_study, profile_landscape
    from fe_surrogate.fem.model import ModelSpec

    mesh_study(bc=args.bc, log=print, json_path=output_file(args.json, "--json"),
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
    parser = _Parser(prog="python -m fe_surrogate", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help="show the traceback of a user error")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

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
    p.add_argument("--rest-weight", type=float, default=None,
                   help="weight of each FE sample on the rest curves in the fit, a grid sample's being 1 "
                        "(default: the design's, 1000 for the robot, 3000 for the baseline)")
    p.add_argument("--rest-step", type=float, default=None,
                   help="strain step of the rest-curve samples (default 0.005; 0: none)")
    p.set_defaults(run=_fit)

    p = sub.add_parser("modes", help="vibration modes of the lattice at the gaits' stance states, with the "
                                     "robot's rigid masses; reduced masses and damping; modes.json, modes.png")
    p.add_argument("--design", nargs="+", choices=("robot", "baseline"), default=["robot", "baseline"])
    p.add_argument("--top-mass-local", type=float, default=0.32,
                   help="rigid mass moving with the top fixture along x in the local gait, the robot design's "
                        "stances (kg; default: the robot's fixture 0.2 + carriage 0.1 + pad 0.02)")
    p.add_argument("--top-mass-global", type=float, default=0.52,
                   help="the same in the global gait, the baseline's stances (kg; default: plus the compression "
                        "servo's slide 0.2)")
    p.add_argument("--scale", type=float, default=2.5, help="in-plane scale of the robot's lattice")
    p.add_argument("--depth", type=float, default=0.1, help="depth of the robot's lattice (m)")
    p.add_argument("--out", required=True, help="output folder (created)")
    p.set_defaults(run=_modes)

    p = sub.add_parser("bench", help="mesh table: elements, DOFs, eps_B1, sigma_B1, error, time")
    p.add_argument("--bc", choices=("sliding", "bonded"), default="sliding")
    p.add_argument("--quick", action="store_true",
                   help="only the meshes up to 20k DOFs (reference then: the finest of those)")
    p.add_argument("--json", default=None, help="also save the table as JSON")
    p.add_argument("--no-profile", action="store_true",
                   help="skip the timing breakdown of a whole landscape on the default mesh")
    p.set_defaults(run=_bench)

    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (UsageError, OutputPathError) as exc:
        if args.debug:
            traceback.print_exc()
        print(f"{parser.prog} {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
