"""Command line of the crawler package: `python -m crawler <command>`.

Commands:
    bench      speed of the lattice in the physics step (crawler.bench)
    stability  largest stable time step per MuJoCo integrator (crawler.stability)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _law(path: str | None):
    from crawler.law import LatticeLaw
    from crawler.testing import AnalyticTestLaw

    return AnalyticTestLaw().lattice_law() if path is None else LatticeLaw.load(path)


def _bench(args: argparse.Namespace) -> int:
    from crawler.bench import run_bench
    from crawler.params import SceneParams
    from crawler.scene import CrawlerScene

    scene = CrawlerScene(SceneParams(timestep=args.timestep), _law(args.law))
    result = run_bench(scene, nstep=args.steps, frame_skip=args.frame_skip, repeats=args.repeats)
    print(result.table())
    if args.json:
        Path(args.json).write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return 0


def _stability(args: argparse.Namespace) -> int:
    from dataclasses import asdict

    from crawler.params import SceneParams
    from crawler.scene import CrawlerScene
    from crawler.stability import StabilityOptions, stability_map, table

    scene = CrawlerScene(SceneParams(gait=args.gait), _law(args.law))
    rows = stability_map(scene, StabilityOptions(duration=args.duration, rtol=args.rtol), tuple(args.integrators))
    print(table(rows, scene))
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(r) for r in rows], indent=2) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m crawler", description="Crawler robot scenes in MuJoCo.")
    commands = parser.add_subparsers(dest="command", required=True)
    bench = commands.add_parser("bench", help="time bare mj_step, the compiled lattice and the Python reference path")
    bench.add_argument("--json", metavar="FILE", help="also save the numbers as JSON")
    bench.add_argument("--law", metavar="PATH", help="fitted force law (default: the analytic TEST law)")
    bench.add_argument("--steps", type=int, default=20_000, help="physics steps per timed run (default 20000)")
    bench.add_argument("--frame-skip", type=int, default=10, help="physics steps per mj_step call (default 10)")
    bench.add_argument("--repeats", type=int, default=3, help="timed runs, best kept (default 3)")
    bench.add_argument("--timestep", type=float, default=1e-3, help="physics time step in s (default 1e-3)")
    bench.set_defaults(handler=_bench)
    stability = commands.add_parser("stability", help="largest stable time step per integrator, by bisection")
    stability.add_argument("--json", metavar="FILE", help="also save the rows as JSON")
    stability.add_argument("--law", metavar="PATH", help="fitted force law (default: the analytic TEST law)")
    stability.add_argument("--gait", choices=("local", "global"), default="local", help="scene gait (default local)")
    stability.add_argument("--integrators", nargs="+", default=["Euler", "RK4", "implicit", "implicitfast"],
                           choices=["Euler", "RK4", "implicit", "implicitfast"], help="integrators to map (default all)")
    stability.add_argument("--duration", type=float, default=2.0, help="simulated seconds per trial (default 2)")
    stability.add_argument("--rtol", type=float, default=0.02, help="relative bracket width (default 0.02)")
    stability.set_defaults(handler=_stability)
    args = parser.parse_args(argv)
    return args.handler(args)
