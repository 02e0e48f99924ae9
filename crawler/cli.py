"""Command line of the crawler package: `crawler <command>` (also `python -m crawler <command>`).

Commands:
    bench      speed of the lattice in the physics step (crawler.experiments.bench)
    stability  largest stable time step per MuJoCo integrator (crawler.experiments.stability)
    accuracy   time step and integrator against stride and energy error (crawler.experiments.accuracy)
    sweep      resumable parallel parameter sweep of a gait evaluator (crawler.experiments.sweep)
    report     the energy comparison report: FE assets + simulated gaits -> DIR/index.html, report.json (crawler.report.build)

Errors (docs/cli.md): bad input (a missing or malformed file, a bad range, an unknown parameter,
an unwritable output, a bad force-law file) prints one line to stderr, `crawler <command>: error:
...`, and exits with status 2; `--debug` shows the traceback instead. Ctrl-C exits with status
130 after a one-line note (a sweep keeps its finished rows and removes its lock).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from crawler.experiments.sweep import DEFAULT_EVALUATOR, SweepError
from fe_surrogate.numerics.paths import output_file, output_folder

PROG = "crawler"
USAGE_ERROR, INTERRUPTED = 2, 130  # exit statuses (130 = 128 + SIGINT, as shells report it)
#: What a user's bad input raises: ValueError (bad values, malformed files), OSError (missing or
#: unwritable files), SweepError (the table is held by another sweep, the cluster cannot go on).
USER_ERRORS = (ValueError, OSError, SweepError)
_LAW_HELP = ("force law: 'robot' (default, the shipped law), 'baseline', a force-law JSON path, "
             "or 'test' (the analytic TEST law)")


class Interrupted(KeyboardInterrupt):
    """Ctrl-C, with the one line to print about what was kept."""


class _Parser(argparse.ArgumentParser):
    """argparse with its usage errors on one line (exit status 2, as argparse's own)."""

    def error(self, message: str):
        self.exit(USAGE_ERROR, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _law(name: str):
    """"test": the analytic TEST law; else a shipped law's name ("robot", "baseline") or a force-law file."""
    from crawler.robot.law import LatticeLaw
    from crawler.robot.testing import AnalyticTestLaw

    return AnalyticTestLaw().lattice_law() if name == "test" else LatticeLaw.load(name)


def _check_law(name: object, flag: str = "--law", test: bool = True) -> None:
    """ValueError naming `flag` unless `name` is a loadable force law (read, not compiled) or, if
    `test`, "test"."""
    from fe_surrogate.law.force_law import ForceLaw

    if test and name == "test":
        return
    if not isinstance(name, str):
        raise ValueError(f"{flag} {name!r}: a law is 'robot', 'baseline'{', test' if test else ''} "
                         "or a force-law JSON file")
    try:
        ForceLaw.load(name)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{flag} {name}: {_first_line(exc)}") from exc


def _positive(kind: type):
    """argparse type: a finite number of `kind` > 0 (a zero step count or time step is a user error)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {kind.__name__}, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
        return value

    parse.__name__ = f"positive {kind.__name__}"
    return parse


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip() or type(exc).__name__
    return text.splitlines()[0]


def _bench(args: argparse.Namespace) -> int:
    from crawler.experiments.bench import run_bench, shipped_fe_record
    from crawler.robot.params import SceneParams
    from crawler.robot.scene import CrawlerScene

    _check_law(args.law)
    json_out = output_file(args.json, "--json")
    scene = CrawlerScene(SceneParams() if args.timestep is None else SceneParams(timestep=args.timestep), _law(args.law))
    result = run_bench(scene, nstep=args.steps, frame_skip=args.frame_skip, repeats=args.repeats,
                       sweep_points=args.sweep_points,
                       fe_record=shipped_fe_record() if args.fe_record is None else args.fe_record)
    print(result.table())
    if json_out:
        json_out.write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return 0


def _stability(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from crawler.robot.params import SceneParams
    from crawler.robot.scene import CrawlerScene
    from crawler.experiments.stability import StabilityOptions, stability_map, table

    _check_law(args.law)
    json_out = output_file(args.json, "--json")
    scene = CrawlerScene(SceneParams(gait=args.gait), _law(args.law))
    rows = stability_map(scene, StabilityOptions(duration=args.duration, rtol=args.rtol), tuple(args.integrators))
    print(table(rows, scene))
    if json_out:
        json_out.write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from crawler.experiments.sweep import (ResultsTable, accepted_parameters, check_parameters, resolve_evaluator,
                                           run_sweep, summary, to_stderr)
    from crawler.experiments.sweep_spec import read_json, spec_from_args

    base = read_json(args.spec) if args.spec else None
    try:
        spec = spec_from_args(base, args.grid, args.random, args.fixed, args.samples, args.seed, args.method)
    except ValueError as exc:
        if base is None or str(exc).startswith("--"):  # a flag's error names the flag
            raise
        raise ValueError(f"sweep spec {args.spec} (with the flags): {exc}") from exc
    metric, _, direction = (args.best or "").partition(":")
    if direction not in ("", "max", "min"):
        raise ValueError(f"--best {args.best!r}: expected METRIC, METRIC:max or METRIC:min")
    evaluator = resolve_evaluator(args.evaluator)
    check_parameters(spec, accepted_parameters(evaluator))
    if args.evaluator == DEFAULT_EVALUATOR:
        for law in {point["law"] for point in spec.points() if "law" in point}:
            _check_law(law, "law", test=False)
    out = output_file(args.out, "--out")
    workers = 1 if args.serial else args.workers
    try:
        rows = run_sweep(spec, evaluator, out, scheduler=args.scheduler, workers=workers,
                         retry_failed=args.retry_failed, allowed_failures=args.allowed_failures,
                         no_worker_timeout=args.no_worker_timeout,
                         progress=None if args.quiet else to_stderr)
    except KeyboardInterrupt:
        kept = len(ResultsTable.open(out).rows)
        raise Interrupted(f"interrupted; {kept} finished rows kept in {out}, rerun the same command to resume") from None
    print(summary(rows, metric or None, args.top, maximize=direction != "min"))
    return 1 if any(row["status"] != "ok" for row in rows) else 0


def _check_bench_record(path: str) -> None:
    """ValueError naming --bench unless `path` is a readable `crawler bench --json` record."""
    try:
        record = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"--bench {path}: cannot read a bench record ({_first_line(exc)})") from exc
    if not isinstance(record, dict) or "lattice_step_us" not in record:
        raise ValueError(f"--bench {path}: not a `crawler bench --json` record (no lattice_step_us)")


def _report(args: argparse.Namespace) -> int:
    from crawler.report.build import ReportOptions, build_report

    _check_law(args.law)
    if args.bench is not None:
        _check_bench_record(args.bench)
    out = output_folder(args.out, "--out")
    options = ReportOptions(n_cycles=args.cycles, render=not args.no_render, workers=args.workers, bench=args.bench)
    report = build_report(out, law=args.law, options=options)
    failed = report["failed_sections"]
    print(f"wrote {Path(args.out) / 'index.html'} and report.json ({report['wall_time_s']:.1f} s)")
    if failed:
        verdict = "kept (--allow-partial)" if args.allow_partial else "exit 1; --allow-partial accepts it"
        print(f"{PROG} report: {len(failed)} section(s) failed: {', '.join(failed)} (their errors are in the page and "
              f"report.json); {verdict}", file=sys.stderr)
        return 0 if args.allow_partial else 1
    return 0


def _accuracy(args: argparse.Namespace) -> int:
    from crawler.experiments.accuracy import AccuracyOptions, accuracy_table, shipped_cases, table
    from crawler.report.laws import law_object

    _check_law(args.law)
    _check_law(args.global_law, "--global-law")
    json_out = output_file(args.json, "--json")
    contact = {} if args.contact_time_constant is None else {"contact_time_constant": args.contact_time_constant}
    options = AccuracyOptions(timesteps=tuple(args.timesteps), integrators=tuple(args.integrators),
                              reference_timestep=args.reference_timestep, repeats=args.repeats, **contact)
    cases = [case for case in shipped_cases(law_object(args.law), law_object(args.global_law)) if case.name in args.gaits]
    result = accuracy_table(tuple(cases), options)
    print(table(result))
    if json_out:
        json_out.write_text(json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Crawler robot scenes in MuJoCo (docs/cli.md).")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    bench = commands.add_parser("bench", help="time bare mj_step, the compiled lattice and the Python reference path")
    bench.add_argument("--json", metavar="FILE", help="also save the numbers as JSON")
    bench.add_argument("--law", default="robot", help=_LAW_HELP)
    bench.add_argument("--steps", type=_positive(int), default=20_000, help="physics steps per timed run (default 20000)")
    bench.add_argument("--frame-skip", type=_positive(int), default=10, help="physics steps per mj_step call (default 10)")
    bench.add_argument("--repeats", type=_positive(int), default=5,
                       help="interleaved timed runs; medians reported (default 5)")
    bench.add_argument("--sweep-points", type=int, default=32, metavar="N",
                       help="points of the sweep benchmark (one gait cycle each), serial, on a LocalCluster and batched "
                            "(default 32; 0 skips it)")
    bench.add_argument("--fe-record", metavar="FILE", default=None,
                       help="a saved `python benchmarks/fe_in_the_loop.py --json FILE` record to report (default: the "
                            "shipped one, assets/fe/in_the_loop/fe_in_the_loop.json)")
    bench.add_argument("--timestep", type=_positive(float), default=None,
                       help="physics time step in s (default: the scene's, SceneParams.timestep)")
    bench.set_defaults(handler=_bench)
    stability = commands.add_parser("stability", help="largest stable time step per integrator, by bisection")
    stability.add_argument("--json", metavar="FILE", help="also save the rows as JSON")
    stability.add_argument("--law", default="robot", help=_LAW_HELP)
    stability.add_argument("--gait", choices=("local", "global"), default="local", help="scene gait (default local)")
    stability.add_argument("--integrators", nargs="+", default=["Euler", "RK4", "implicit", "implicitfast"],
                           choices=["Euler", "RK4", "implicit", "implicitfast"], help="integrators to map (default all)")
    stability.add_argument("--duration", type=_positive(float), default=2.0, help="simulated seconds per trial (default 2)")
    stability.add_argument("--rtol", type=_positive(float), default=0.02, help="relative bracket width (default 0.02)")
    stability.set_defaults(handler=_stability)
    accuracy = commands.add_parser("accuracy", help="time step and integrator against the error of a whole cycle of "
                                   "the shipped gaits")
    accuracy.add_argument("--json", metavar="FILE", help="also save the result as JSON")
    accuracy.add_argument("--law", default="robot", help="the local gait's " + _LAW_HELP)
    accuracy.add_argument("--global-law", default="baseline", help="the global gait's force law (default 'baseline')")
    accuracy.add_argument("--gaits", nargs="+", choices=["local", "global"], default=["local", "global"],
                          help="gaits to run (default local global)")
    accuracy.add_argument("--timesteps", nargs="+", type=_positive(float), default=[5e-4, 1e-3, 1.25e-3, 2e-3, 2.5e-3],
                          help="physics time steps in s, each dividing the 20 ms env step (default 5e-4 1e-3 1.25e-3 "
                               "2e-3 2.5e-3)")
    accuracy.add_argument("--integrators", nargs="+", default=["Euler", "implicitfast", "RK4"],
                          choices=["Euler", "implicitfast", "RK4"], help="integrators (default Euler implicitfast RK4)")
    accuracy.add_argument("--reference-timestep", type=_positive(float), default=6.25e-5,
                          help="the Euler reference's time step in s (default 6.25e-5; also run at half of it)")
    accuracy.add_argument("--repeats", type=_positive(int), default=3, help="timed replays of each run's physics, best "
                          "kept (default 3)")
    accuracy.add_argument("--contact-time-constant", type=_positive(float),
                          help="the pad contact's time constant c in s where the step allows it; a run at h uses "
                               "max(c, 2 h) (default: SceneParams', 4e-3)")
    accuracy.set_defaults(handler=_accuracy)
    sweep = commands.add_parser(
        "sweep", help="run a gait evaluator over a parameter grid or random design, resumably, in parallel",
        description="Points: the spec file's and the flags' grid x random design, with fixed values. "
                    "--grid NAME=V1,V2,... (listed values) or NAME=LO:HI:N (N values from LO to HI inclusive); "
                    "--random NAME=LO:HI (with --samples N, --seed S); --fixed NAME=VALUE. Values are read as "
                    "int, float, true/false, else string. A rerun with the same --out skips finished points. "
                    "Exit status 1 if a point failed. Give spec.json before the flags.")
    sweep.add_argument("spec", nargs="?", metavar="spec.json", help="sweep spec file (see crawler.experiments.sweep_spec)")
    sweep.add_argument("--grid", nargs="+", action="extend", default=[], metavar="NAME=VALUES",
                       help="grid parameter: NAME=V1,V2,... or NAME=LO:HI:N")
    sweep.add_argument("--random", nargs="+", action="extend", default=[], metavar="NAME=LO:HI",
                       help="range of a random-design parameter")
    sweep.add_argument("--fixed", nargs="+", action="extend", default=[], metavar="NAME=VALUE",
                       help="parameter with one value for every point")
    sweep.add_argument("--samples", type=_positive(int), help="number of random-design samples")
    sweep.add_argument("--seed", type=int, help="seed of the random design (default 0)")
    sweep.add_argument("--method", choices=("lhs", "uniform"), help="random design: Latin hypercube (default) or uniform")
    sweep.add_argument("--out", default="sweep.csv", help="results table, created or resumed (default sweep.csv)")
    sweep.add_argument("--evaluator", default=DEFAULT_EVALUATOR,
                       help=f"module:function taking a point dict, returning a dict of metrics (default {DEFAULT_EVALUATOR})")
    sweep.add_argument("--scheduler", metavar="ADDRESS", help="existing Dask scheduler, e.g. tcp://host:8786")
    sweep.add_argument("--workers", type=_positive(int), help="LocalCluster worker processes (default: one per core; 1: serial)")
    sweep.add_argument("--serial", action="store_true", help="run in this process without Dask (for debugging)")
    sweep.add_argument("--retry-failed", action="store_true", help="rerun points recorded as failed")
    sweep.add_argument("--allowed-failures", type=int, default=2,
                       help="embedded cluster: a point whose workers die is run at most this + 1 times (default 2)")
    sweep.add_argument("--no-worker-timeout", type=float, default=120.0,
                       help="stop when the Dask cluster has had no worker for this long, in s (default 120)")
    sweep.add_argument("--best", metavar="METRIC[:max|:min]", help="print the best rows by this metric (default max)")
    sweep.add_argument("--top", type=_positive(int), default=5, help="rows shown by --best (default 5)")
    sweep.add_argument("--quiet", action="store_true", help="no progress line per point")
    sweep.set_defaults(handler=_sweep)
    report = commands.add_parser("report", help="FE figures from the shipped assets and simulated gaits, as HTML + JSON")
    report.add_argument("--out", required=True, metavar="DIR", help="folder for index.html, report.json and the PNGs")
    report.add_argument("--law", default="robot", help=_LAW_HELP)
    report.add_argument("--allow-partial", action="store_true",
                        help="exit 0 even when simulated sections failed (they are listed at the end and in report.json)")
    report.add_argument("--cycles", type=_positive(int), default=3, help="gait cycles per simulated run (default 3)")
    report.add_argument("--workers", type=_positive(int), default=None, help="sweep worker processes (default: one per core)")
    report.add_argument("--no-render", action="store_true", help="skip the offscreen picture of the scene")
    report.add_argument("--bench", metavar="FILE", default=None,
                        help="a `crawler bench --json FILE` record for the run-time-against-error section")
    report.set_defaults(handler=_report)
    for command in commands.choices.values():  # --debug also after the command's name
        command.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; its exit status (0 ok, 1 a sweep point or check failed, 2 bad input, 130 Ctrl-C)."""
    args = _parser().parse_args(argv)
    where = f"{PROG} {args.command}"
    try:
        return args.handler(args)
    except KeyboardInterrupt as exc:
        if args.debug:
            raise
        print(f"{where}: {exc if isinstance(exc, Interrupted) else 'interrupted'}", file=sys.stderr)
        return INTERRUPTED
    except USER_ERRORS as exc:
        if args.debug:
            raise
        print(f"{where}: error: {' | '.join(str(exc).split(chr(10)))} (--debug for the traceback)", file=sys.stderr)
        return USAGE_ERROR
