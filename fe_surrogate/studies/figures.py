"""Figures of the FE layer: bifurcation diagrams and deformed lattices.

Plotting only: every function takes plain arrays (or a `Mesh` and nodal
displacements, mm) and writes a PNG.  Uses matplotlib's non-interactive Agg
backend.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

STABLE_COLOUR = "#1f5fbf"
UNSTABLE_COLOUR = "#d9822b"


def _segments(stable: np.ndarray) -> Iterable[tuple[slice, bool]]:
    """Runs of equal stability, each extended by one point so lines join."""
    n = len(stable)
    start = 0
    for k in range(1, n + 1):
        if k == n or stable[k] != stable[start]:
            yield slice(start, min(k + 1, n)), bool(stable[start])
            start = k


def plot_branches(ax, branches: Mapping[str, Mapping[str, np.ndarray]], xkey: str,
                  ykey: str) -> None:
    """Draw each branch's (xkey, ykey) curve: stable solid blue, unstable dashed orange."""
    for name, br in branches.items():
        x, y, stable = (np.asarray(br[k]) for k in (xkey, ykey, "stable"))
        for sl, st in _segments(stable):
            ax.plot(x[sl], y[sl], color=STABLE_COLOUR if st else UNSTABLE_COLOUR,
                    ls="-" if st else "--", lw=1.8 if st else 1.2)
        if len(x):
            ax.annotate(name, (x[-1], y[-1]), fontsize=7, alpha=0.8,
                        xytext=(3, 0), textcoords="offset points")


def bifurcation_diagram(path: Path, branches: Mapping[str, Mapping[str, np.ndarray]],
                        points: Mapping[str, Mapping[str, float]], title: str) -> Path:
    """sigma-eps and gamma-eps panels with the named critical points marked.

    `branches[name]` holds columns "eps", "sigma", "gamma", "stable";
    `points[label]` holds "eps", "sigma", "gamma".
    """
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, ykey, ylabel in ((axes[0], "sigma", r"$\sigma = F_a/(L\mu)$"),
                             (axes[1], "gamma", r"$\gamma = u_s/H$")):
        plot_branches(ax, branches, "eps", ykey)
        for label, p in points.items():
            ax.plot(p["eps"], p[ykey], "ko", ms=5, zorder=5)
            ax.annotate(label, (p["eps"], p[ykey]), xytext=(4, 4),
                        textcoords="offset points", fontsize=8)
        ax.set_xlabel(r"$\varepsilon = u_a/H$")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].plot([], [], color=STABLE_COLOUR, label="stable")
    axes[0].plot([], [], color=UNSTABLE_COLOUR, ls="--", label="unstable")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def save_figure(fig, path: Path, title: str) -> Path:
    """Title, lay out, write (130 dpi) and close a figure; returns its path."""
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return Path(path)


def element_outlines(mesh, u: np.ndarray | None = None) -> np.ndarray:
    """Polygons (E, 4 p, 2) through each element's boundary nodes, counter-clockwise."""
    p = mesh.order
    n1 = p + 1
    ring = (list(range(p))                                        # bottom row
            + [i * n1 + p for i in range(p)]                    # right column
            + [p * n1 + (p - i) for i in range(p)]              # top row
            + [(p - i) * n1 for i in range(p)])                 # left column
    x = mesh.nodes if u is None else mesh.nodes + np.asarray(u).reshape(-1, 2)
    return x[mesh.elements[:, ring]]


def deformed_shapes(path: Path, mesh, states: Mapping[str, np.ndarray], title: str) -> Path:
    """One panel per labelled nodal displacement field (mm), drawn undistorted."""
    n = max(len(states), 1)
    fig, axes = plt.subplots(1, n, figsize=(3.6 * n, 3.8), squeeze=False)
    for ax, (label, u) in zip(axes[0], states.items()):
        polys = element_outlines(mesh, u)
        ax.add_collection(PolyCollection(polys, facecolor="#9ecae1", edgecolor="#3b6e99",
                                         linewidths=0.2))
        ax.autoscale_view()
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path
