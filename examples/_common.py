"""What every example shares: its output folder (--out, default out/examples/<example name>)."""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window: the examples run headless


def output_folder(example: str, description: str) -> tuple[Path, argparse.Namespace]:
    """Parse --out (and nothing else) and create the folder."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=Path("out/examples") / example, help="output folder")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args.out, args
