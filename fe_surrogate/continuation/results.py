"""Typed results of continuation: `SpecialPoint` and `Branch` (column arrays).

A branch is saved as ``<path>.npz`` (all arrays) plus ``<path>.json`` (a small
human-readable summary: stop reason, special points, ranges).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

__all__ = ["Branch", "SpecialPoint"]

_SP_SCALARS = ("kind", "index", "lam", "s", "n_negative_before", "n_negative_after", "precision",
               "multiplicity", "converged", "test_value", "pinpointed")


@dataclass(frozen=True)
class SpecialPoint:
    """A located point of interest on a branch.

    kind: "fold" (limit point in lam), "bp" (bifurcation point) or "target".
    index: for "target", the branch index of the point itself; for "fold"/"bp",
        the index of the first branch point after it (it lies between
        ``index - 1`` and ``index``).
    lam, x, s: location (s: arclength along the branch, weighted norm).
    tangent: unit tangent (weighted norm) of the branch there, shape (n + 1,), z = (x, lam).
    null_vector: unit (Euclidean) eigenvector of dR/dx for the eigenvalue through
        zero ("bp"), the x-part of the tangent ("fold"), None ("target").
    n_negative_before/after: negative eigenvalues of dR/dx at the bracket ends (-1: unknown).
    bracket_lam, bracket_s: values at the bracket ends, in traversal order.
    precision: width in s of the final pinpointing bracket (0 for targets).
    multiplicity: number of eigenvalues crossing zero there.
    converged: pinpointing met its tolerance.
    test_value: the test function at the point (eigenvalue for "bp", tangent
        lam-component for "fold", 0 for "target"; nan for a "bp" not pinpointed).
    pinpointed: False for a point only detected (``ContinuationOptions.pinpoint``):
        it is then recorded at the end of its bracket (index: that point),
        with precision the bracket width, converged False and, for a "bp",
        no null vector.
    """

    kind: str
    index: int
    lam: float
    x: np.ndarray = field(repr=False)
    s: float
    tangent: np.ndarray = field(repr=False)
    null_vector: np.ndarray | None = field(repr=False, default=None)
    n_negative_before: int = -1
    n_negative_after: int = -1
    bracket_lam: tuple[float, float] = (np.nan, np.nan)
    bracket_s: tuple[float, float] = (np.nan, np.nan)
    precision: float = 0.0
    multiplicity: int = 1
    converged: bool = True
    test_value: float = 0.0
    pinpointed: bool = True

    def __post_init__(self):
        if self.kind not in ("fold", "bp", "target"):
            raise ValueError(f"unknown special point kind {self.kind!r}")

    def summary(self) -> dict:
        d = {k: getattr(self, k) for k in _SP_SCALARS}
        d.update(bracket_lam=list(self.bracket_lam), bracket_s=list(self.bracket_s))
        return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}


@dataclass(frozen=True)
class Branch:
    """A traced branch as column arrays (one row per converged point).

    lam (m,); x (m, n); s (m,) arclength from the first point; n_negative (m,)
    negative eigenvalues of dR/dx (-1: unknown); step_size (m,) arclength step
    that produced the point (0 for the first); newton_iterations (m,);
    monitor: name -> (m,) columns from ``problem.monitor``; special_points;
    stop_reason: why tracing ended.
    """

    lam: np.ndarray
    x: np.ndarray
    s: np.ndarray
    n_negative: np.ndarray
    step_size: np.ndarray
    newton_iterations: np.ndarray
    monitor: dict[str, np.ndarray]
    special_points: list[SpecialPoint]
    stop_reason: str

    def __len__(self) -> int:
        return self.lam.size

    @property
    def stable(self) -> np.ndarray:
        """n_negative == 0 (False where unknown)."""
        return self.n_negative == 0

    def points(self, kind: str) -> list[SpecialPoint]:
        return [p for p in self.special_points if p.kind == kind]

    def reversed(self) -> Branch:
        """The same branch traversed backwards (s from the old end, brackets flipped)."""
        m = len(self)
        shift = lambda a: np.concatenate([a[:1] * 0, a[:0:-1]])  # step data belongs to the step's end
        sps = []
        for p in self.special_points:
            index = m - 1 - p.index if p.kind == "target" else m - p.index
            sps.append(replace(p, index=index, s=self.s[-1] - p.s, tangent=-p.tangent,
                               n_negative_before=p.n_negative_after, n_negative_after=p.n_negative_before,
                               bracket_lam=p.bracket_lam[::-1],
                               bracket_s=tuple(self.s[-1] - v for v in p.bracket_s[::-1])))
        sps.sort(key=lambda p: p.s)
        return Branch(self.lam[::-1].copy(), self.x[::-1].copy(), self.s[-1] - self.s[::-1],
                      self.n_negative[::-1].copy(), shift(self.step_size), shift(self.newton_iterations),
                      {k: v[::-1].copy() for k, v in self.monitor.items()}, sps, self.stop_reason)

    def save(self, path) -> None:
        """Write ``path.npz`` and ``path.json`` (path without suffix, or with .npz)."""
        base = Path(path).with_suffix("")
        arrays = dict(lam=self.lam, x=self.x, s=self.s, n_negative=self.n_negative,
                      step_size=self.step_size, newton_iterations=self.newton_iterations)
        arrays.update({f"monitor_{k}": v for k, v in self.monitor.items()})
        for i, p in enumerate(self.special_points):
            arrays[f"sp{i}_x"] = p.x
            arrays[f"sp{i}_tangent"] = p.tangent
            if p.null_vector is not None:
                arrays[f"sp{i}_null_vector"] = p.null_vector
        np.savez(base.with_suffix(".npz"), **arrays)
        summary = dict(n_points=len(self), n_unknowns=int(self.x.shape[1]), stop_reason=self.stop_reason,
                       lam_range=[float(self.lam.min()), float(self.lam.max())],
                       monitor=sorted(self.monitor), special_points=[p.summary() for p in self.special_points])
        base.with_suffix(".json").write_text(json.dumps(summary, indent=1))

    @classmethod
    def load(cls, path) -> Branch:
        base = Path(path).with_suffix("")
        summary = json.loads(base.with_suffix(".json").read_text())
        with np.load(base.with_suffix(".npz")) as data:
            arrays = {k: data[k] for k in data.files}
        sps = []
        for i, d in enumerate(summary["special_points"]):
            d = dict(d, bracket_lam=tuple(d["bracket_lam"]), bracket_s=tuple(d["bracket_s"]))
            sps.append(SpecialPoint(x=arrays[f"sp{i}_x"], tangent=arrays[f"sp{i}_tangent"],
                                    null_vector=arrays.get(f"sp{i}_null_vector"), **d))
        return cls(arrays["lam"], arrays["x"], arrays["s"], arrays["n_negative"], arrays["step_size"],
                   arrays["newton_iterations"], {k: arrays[f"monitor_{k}"] for k in summary["monitor"]},
                   sps, summary["stop_reason"])
