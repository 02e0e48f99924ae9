"""JSON output of result records (numpy scalars and arrays become plain JSON)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np


def json_default(o):
    """`json.dumps` hook: numpy scalars -> Python scalars, arrays -> lists."""
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_json(path: Path, record) -> Path:
    """Write `record` as indented JSON to `path`."""
    Path(path).write_text(json.dumps(record, indent=1, default=json_default))
    return Path(path)
