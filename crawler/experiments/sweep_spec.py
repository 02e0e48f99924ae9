"""What a sweep runs: a parameter grid and/or a seeded random design, plus fixed parameters.

A `SweepSpec` expands into a list of points, each a flat dict
`{parameter name: value}` handed to the evaluator as it is. The points are

    grid points (cartesian product, last name fastest)  x  random samples,

each merged with the fixed parameters. Without a grid there is one grid point
(no names), without a random design one sample (no names), so a spec can be a
pure grid, a pure random design, or a grid of discrete choices (gait, law)
crossed with a random design over continuous ones.

Every point has a stable id (`point_id`), a hash of all its parameters, so a
rerun of the same spec finds the points it has already evaluated. Values are
str, bool, int or finite float; in the id an int and the float of the same
value are one number (`period_s=1` and `period_s=1.0` are the same point).

JSON form (`SweepSpec.from_json`), every key optional but at least one point:

    {"grid":   {"gait": ["local", "global"], "compression": [0.05, 0.06]},
     "random": {"n": 16, "seed": 0, "method": "lhs",
                "ranges": {"bellow_push_N": [0.1, 0.5], "period_s": [1, 4]}},
     "fixed":  {"n_cycles": 3}}

Command-line form (`parse_assignment`, used by `python -m crawler sweep`):

    --grid NAME=V1,V2,...   the listed values (a single value is allowed)
    --grid NAME=LO:HI:N     N evenly spaced values from LO to HI inclusive
    --random NAME=LO:HI     a range of the random design (with --samples, --seed)
    --fixed NAME=VALUE      one value for every point

A value is read as int, then float, then `true`/`false`, else kept as a string.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

#: Columns of the results table that no parameter or metric may be named.
RESERVED = ("id", "status", "error", "seconds")
#: Prefix of a metric's column when a parameter has the metric's name (crawler.experiments.sweep);
#: no parameter name starts with it.
METRIC_PREFIX = "result."
RANDOM_METHODS = ("lhs", "uniform")
Value = str | bool | int | float


def _check_name(name: object, where: str) -> str:
    if not isinstance(name, str) or not name or name != name.strip() or any(c in name for c in ',=:\n\r"'):
        raise ValueError(f"{where}: parameter name must be a non-empty string without , = : quotes or "
                         f"surrounding spaces, got {name!r}")
    if name in RESERVED:
        raise ValueError(f"{where}: parameter name {name!r} is reserved for the results table ({', '.join(RESERVED)})")
    if name.startswith(METRIC_PREFIX):
        raise ValueError(f"{where}: parameter name {name!r} may not start with {METRIC_PREFIX!r} (the metrics' namespace)")
    return name


def _check_value(value: object, where: str) -> Value:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (str, bool, int)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"{where}: parameter values must be finite, got {value!r}")
        return value
    raise ValueError(f"{where}: a parameter value must be a str, bool, int or float, got {type(value).__name__} {value!r}")


def _check_number(value: object, where: str) -> float:
    checked = _check_value(value, where)
    if isinstance(checked, (str, bool)):
        raise ValueError(f"{where}: must be a number, got {value!r}")
    return float(checked)


@dataclass(frozen=True)
class RandomDesign:
    """A seeded random design over continuous parameters.

    ranges: parameter name -> (lo, hi), lo < hi, in the parameter's own unit.
    n: number of samples (>= 1).
    seed: seed of `numpy.random.default_rng`; the same seed gives the same
        samples, hence the same point ids (numpy keeps its PCG64 streams
        stable across versions; no scipy version enters).
    method: "lhs" (Latin hypercube: every range is cut into n equal strata,
        each hit once at a uniform place, the strata paired at random across
        ranges) or "uniform" (independent uniform draws).
    """

    ranges: Mapping[str, tuple[float, float]]
    n: int
    seed: int = 0
    method: str = "lhs"

    def __post_init__(self) -> None:
        if not isinstance(self.ranges, Mapping) or not self.ranges:
            raise ValueError(f"RandomDesign.ranges must be a non-empty mapping name -> (lo, hi), got {self.ranges!r}")
        ranges = {}
        for name, bounds in self.ranges.items():
            where = f"RandomDesign range {name!r}"
            _check_name(name, where)
            if not isinstance(bounds, (list, tuple)) or len(bounds) != 2:
                raise ValueError(f"{where} must be a pair (lo, hi), got {bounds!r}")
            lo, hi = (_check_number(b, where) for b in bounds)
            if not lo < hi:
                raise ValueError(f"{where} needs lo < hi, got ({lo}, {hi})")
            ranges[name] = (lo, hi)
        object.__setattr__(self, "ranges", ranges)
        for name in ("n", "seed"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < (1 if name == "n" else 0):
                raise ValueError(f"RandomDesign.{name} must be an integer >= {1 if name == 'n' else 0}, got {value!r}")
        if self.method not in RANDOM_METHODS:
            raise ValueError(f"RandomDesign.method must be one of {RANDOM_METHODS}, got {self.method!r}")

    def samples(self) -> list[dict[str, float]]:
        """The n samples, each a dict name -> value inside its range."""
        rng = np.random.default_rng(self.seed)
        d = len(self.ranges)
        if self.method == "lhs":  # stratum k of each range gets one sample, strata shuffled per range
            strata = rng.permuted(np.tile(np.arange(self.n), (d, 1)), axis=1).T
            unit = (strata + rng.random((self.n, d))) / self.n
        else:
            unit = rng.random((self.n, d))
        lo = np.array([b[0] for b in self.ranges.values()])
        hi = np.array([b[1] for b in self.ranges.values()])
        values = lo + unit * (hi - lo)
        return [dict(zip(self.ranges, map(float, row))) for row in values]


@dataclass(frozen=True)
class SweepSpec:
    """The points of a sweep: grid x random design, each with the fixed parameters.

    grid: parameter name -> non-empty sequence of values (cartesian product).
    random: a `RandomDesign`, or None.
    fixed: parameter name -> one value, the same for every point.
    A name may appear in only one of the three. Values: str, bool, int, finite float.
    """

    grid: Mapping[str, tuple[Value, ...]] = field(default_factory=dict)
    random: RandomDesign | None = None
    fixed: Mapping[str, Value] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.grid, Mapping) or not isinstance(self.fixed, Mapping):
            raise ValueError("SweepSpec.grid and SweepSpec.fixed must be mappings name -> values / value")
        if self.random is not None and not isinstance(self.random, RandomDesign):
            raise ValueError(f"SweepSpec.random must be a RandomDesign or None, got {type(self.random).__name__}")
        grid = {}
        for name, values in self.grid.items():
            where = f"grid {name!r}"
            _check_name(name, where)
            if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
                raise ValueError(f"{where} must be a list of values, got {values!r}")
            values = tuple(_check_value(v, where) for v in values)
            if not values:
                raise ValueError(f"{where} has no values")
            if len({_canonical(v) for v in values}) != len(values):
                raise ValueError(f"{where} repeats a value: {list(values)}")
            grid[name] = values
        fixed = {name: _check_value(v, f"fixed {_check_name(name, 'fixed')!r}") for name, v in self.fixed.items()}
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "fixed", fixed)
        seen: dict[str, str] = {}
        for part, names in (("grid", grid), ("random", self.random.ranges if self.random else {}), ("fixed", fixed)):
            for name in names:
                if name in seen:
                    raise ValueError(f"parameter {name!r} is given in both {seen[name]} and {part}; give it once")
                seen[name] = part
        if not seen:
            raise ValueError("SweepSpec has no parameters: give a grid, a random design or fixed values")

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names in table order: grid, random, fixed."""
        return (*self.grid, *(self.random.ranges if self.random else ()), *self.fixed)

    def points(self) -> list[dict[str, Value]]:
        """All points of the sweep, in a deterministic order."""
        samples = self.random.samples() if self.random else [{}]
        grid = [dict(zip(self.grid, combo)) for combo in itertools.product(*self.grid.values())]
        return [{**g, **s, **self.fixed} for g in grid for s in samples]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form, read back by `from_dict`."""
        out: dict[str, Any] = {}
        if self.grid:
            out["grid"] = {k: list(v) for k, v in self.grid.items()}
        if self.random:
            r = self.random
            out["random"] = {"n": r.n, "seed": r.seed, "method": r.method,
                             "ranges": {k: list(v) for k, v in r.ranges.items()}}
        if self.fixed:
            out["fixed"] = dict(self.fixed)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        """A spec from its JSON form (see the module docstring)."""
        if not isinstance(data, Mapping):
            raise ValueError(f"a sweep spec must be a JSON object, got {type(data).__name__}")
        unknown = set(data) - {"grid", "random", "fixed"}
        if unknown:
            raise ValueError(f"unknown sweep spec keys {sorted(unknown)}; allowed: grid, random, fixed")
        random = data.get("random")
        if random is not None:
            if not isinstance(random, Mapping):
                raise ValueError(f"sweep spec 'random' must be an object, got {random!r}")
            unknown = set(random) - {"ranges", "n", "seed", "method"}
            if unknown:
                raise ValueError(f"unknown keys {sorted(unknown)} in sweep spec 'random'; allowed: ranges, n, seed, method")
            random = RandomDesign(**random)
        return cls(grid=data.get("grid", {}), random=random, fixed=data.get("fixed", {}))

    @classmethod
    def from_json(cls, path: str | Path) -> SweepSpec:
        """A spec from a JSON file."""
        return cls.from_dict(read_json(path))


def read_json(path: str | Path) -> Any:
    """The parsed content of a JSON spec file.

    Raises:
        ValueError: the file does not exist, cannot be read, or is not valid JSON (the message
            names the file and, for bad JSON, the line and column).
    """
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise ValueError(f"sweep spec {path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"sweep spec {path}: cannot read it ({exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"sweep spec {path} is not valid JSON: {exc}") from None


def _canonical(value: Value) -> Value:
    """The value as it enters a point id: numbers (not bools) as their float repr."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return repr(float(value))
    return value


def point_id(point: Mapping[str, Value]) -> str:
    """Stable id of a point: 16 hex digits of the SHA-256 of its canonical JSON (names sorted)."""
    canonical = {name: _canonical(_check_value(v, f"point {name!r}")) for name, v in point.items()}
    text = json.dumps(canonical, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def parse_value(text: str) -> Value:
    """A command-line value: int, then float, then true/false, else the string itself."""
    for kind in (int, float):
        try:
            value = kind(text)
        except ValueError:
            continue
        if isinstance(value, float) and not math.isfinite(value):
            raise ValueError(f"parameter values must be finite, got {text!r}")
        return value
    return {"true": True, "false": False}.get(text.lower(), text)


def parse_assignment(text: str, kind: str) -> tuple[str, Any]:
    """Parse one command-line assignment `NAME=...` of kind "grid", "random" or "fixed".

    Returns (name, values) for grid (a list), (name, (lo, hi)) for random,
    (name, value) for fixed. See the module docstring for the syntax.
    """
    syntax = {"grid": "NAME=V1,V2,... or NAME=LO:HI:N", "random": "NAME=LO:HI", "fixed": "NAME=VALUE"}
    if kind not in syntax:
        raise ValueError(f"kind must be one of {tuple(syntax)}, got {kind!r}")
    name, sep, rhs = text.partition("=")
    name = name.strip()
    if not sep or not name or not rhs:
        raise ValueError(f"--{kind} {text!r}: expected {syntax[kind]}")
    _check_name(name, f"--{kind} {text!r}")
    if kind == "fixed":
        return name, parse_value(rhs)
    parts = rhs.split(":")
    if kind == "random":
        if len(parts) != 2:
            raise ValueError(f"--random {text!r}: expected {syntax['random']}")
        return name, tuple(_check_number(parse_value(p), f"--random {text!r}") for p in parts)
    if len(parts) == 1:
        return name, [parse_value(v) for v in rhs.split(",")]
    if len(parts) == 2:
        raise ValueError(f"--grid {text!r}: a range needs a count, NAME=LO:HI:N (e.g. {name}={rhs}:3), "
                         f"or list the values, NAME=V1,V2,...")
    if len(parts) != 3:
        raise ValueError(f"--grid {text!r}: expected {syntax['grid']}")
    lo, hi = (_check_number(parse_value(p), f"--grid {text!r}") for p in parts[:2])
    n = parse_value(parts[2])
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"--grid {text!r}: N must be an integer >= 1, got {parts[2]!r}")
    return name, [float(v) for v in np.linspace(lo, hi, n)]


def spec_from_args(base: Mapping[str, Any] | None = None, grid: list[str] = (), random: list[str] = (),
                   fixed: list[str] = (), samples: int | None = None, seed: int | None = None,
                   method: str | None = None) -> SweepSpec:
    """A spec from a JSON form `base` (or none) plus command-line assignments (see the module docstring).

    The assignments add parameters to the base; a name given twice is an error. samples, seed and
    method set (or override) the random design's n, seed and method; a random range needs a sample count.
    """
    base = {} if base is None else base
    if not isinstance(base, Mapping):
        raise ValueError(f"a sweep spec must be a JSON object, got {type(base).__name__}")
    data = dict(base)
    for key in ("grid", "random", "fixed"):
        if not isinstance(data.get(key) or {}, Mapping):
            raise ValueError(f"sweep spec {key!r} must be an object, got {data[key]!r}")
        if data.get(key):
            data[key] = dict(data[key])
    parts = {"grid": data.setdefault("grid", {}), "fixed": data.setdefault("fixed", {})}
    design = data.get("random") or {}
    parts["random"] = design["ranges"] = dict(design.get("ranges", {}))
    for kind, assignments in (("grid", grid), ("random", random), ("fixed", fixed)):
        for text in assignments:
            name, values = parse_assignment(text, kind)
            if name in parts[kind]:
                raise ValueError(f"--{kind} {text!r}: parameter {name!r} is already given")
            parts[kind][name] = values
    for key, value in (("n", samples), ("seed", seed), ("method", method)):
        if value is not None:
            design[key] = value
    if design["ranges"]:
        if "n" not in design:
            raise ValueError("a random design needs a sample count: give --samples N (or 'n' in the spec file)")
        data["random"] = design
    elif set(design) - {"ranges"}:
        raise ValueError("--samples, --seed and --method need random ranges (--random NAME=LO:HI)")
    else:
        data.pop("random", None)
    return SweepSpec.from_dict(data)
