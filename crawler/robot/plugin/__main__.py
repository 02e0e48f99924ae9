"""Write a crawler scene that carries its lattice for the crawler.lattice plugin, e.g. for MuJoCo's viewer.

    python -m crawler.robot.plugin DIR [--law robot] [--gait local|global]

builds the plugin (so a missing compiler is reported here), writes DIR/scene.xml and the robot
file it includes, and prints the viewer command. The viewer finds the plugin through the
`mujoco.plugins` entry point this package installs (docs/plugin.md).
"""

from __future__ import annotations

import argparse
import sys

from crawler.robot.law import LatticeLaw
from crawler.robot.params import SceneParams
from crawler.robot.plugin.build import PluginBuildError, load
from crawler.robot.plugin.model import write_scene
from crawler.robot.scene import CrawlerScene


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m crawler.robot.plugin", description=__doc__.splitlines()[0])
    parser.add_argument("directory", help="where to write scene.xml and the robot file")
    parser.add_argument("--law", default="robot", help="a shipped law's name or a force-law JSON file (default: robot)")
    parser.add_argument("--gait", choices=("local", "global"), default="local")
    args = parser.parse_args(argv)
    try:
        load()
    except PluginBuildError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    scene = CrawlerScene(SceneParams(gait=args.gait), LatticeLaw.load(args.law))
    path = write_scene(scene, args.directory)
    print(f"wrote {path}\nview it with the lattice: python -m mujoco.viewer --mjcf={path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
