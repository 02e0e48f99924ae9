"""Figures of the crawler report (`python -m crawler report`).

Plotting only: every function takes plain arrays and dicts (already read from
the shipped FE data or computed by the simulation) and writes one PNG with
matplotlib's non-interactive Agg backend. Nothing here imports the FE layer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

STABLE_COLOUR = "#1f5fbf"
UNSTABLE_COLOUR = "#d9822b"
GAIT_COLOURS = {"local": "#1f5fbf", "global": "#c0392b"}
DPI = 110


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def _stability_runs(stable: np.ndarray):
    """Slices of equal stability, each extended by one point so the pieces join."""
    n, start = len(stable), 0
    for k in range(1, n + 1):
        if k == n or stable[k] != stable[start]:
            yield slice(start, min(k + 1, n)), bool(stable[start])
            start = k


def _stability_lines(ax, x, y, stable, label: str | None = None) -> None:
    """One curve drawn stable solid blue, unstable dashed orange; labelled at its end."""
    x, y, stable = np.asarray(x), np.asarray(y), np.asarray(stable, dtype=bool)
    for piece, st in _stability_runs(stable):
        ax.plot(x[piece], y[piece], color=STABLE_COLOUR if st else UNSTABLE_COLOUR, ls="-" if st else "--",
                lw=1.8 if st else 1.1)
    if label and len(x):
        ax.annotate(label, (x[-1], y[-1]), fontsize=7, alpha=0.8, xytext=(3, 0), textcoords="offset points")


def _mark(ax, points: Mapping[str, tuple[float, float]], colour: str = "k") -> None:
    for label, (x, y) in points.items():
        ax.plot(x, y, "o", color=colour, ms=4.5, zorder=5)
        ax.annotate(label, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)


def _stability_legend(ax, what: str = "") -> None:
    ax.plot([], [], color=STABLE_COLOUR, label=f"stable{what}")
    ax.plot([], [], color=UNSTABLE_COLOUR, ls="--", label=f"unstable{what}")
    ax.legend(fontsize=7, loc="best")


def landscape_figure(path: Path, branches: Mapping[str, Mapping[str, np.ndarray]],
                     points: Mapping[str, Mapping[str, float]], title: str) -> Path:
    """sigma and gamma against eps for every branch (columns eps, sigma, gamma, stable), points marked."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in ((axes[0], "sigma", r"$\sigma = F_a/(L\mu)$"), (axes[1], "gamma", r"$\gamma = u_s/H$")):
        for name, cols in branches.items():
            _stability_lines(ax, cols["eps"], cols[key], cols["stable"], name)
        _mark(ax, {k: (p["eps"], p[key]) for k, p in points.items()})
        ax.set_xlabel(r"$\varepsilon = u_a/H$")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    _stability_legend(axes[0])
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def nudging_figure(path: Path, locus: Mapping[str, Sequence[float]], cusp: Mapping[str, float],
                   design_eta: float, design_closure_pct: float, title: str) -> Path:
    """The B1 locus against the nudge amplitude (eta, and hole closure in % of 2r), cusp and design marked."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, x_cusp, x_design, label in (
            (axes[0], "eta", cusp["eta"], design_eta, r"nudge amplitude $\eta$ (mm, this mesh)"),
            (axes[1], "nudge_closure_pct", cusp["closure_pct"], design_closure_pct,
             "nudge: central hole closure (% of 2r, mesh-independent)")):
        ax.plot(locus[key], locus["eps"], color=STABLE_COLOUR, lw=1.8, label=r"$\varepsilon_{B1}$ (locus)")
        _mark(ax, {"cusp": (x_cusp, cusp["eps"])})
        ax.axvline(x_design, color="crimson", ls=":", lw=1.2, label="robot design")
        ax.set_xlabel(label)
        ax.set_ylabel(r"$\varepsilon$ at B1")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def active_figure(path: Path, pairs: Mapping[str, Mapping[str, Mapping[str, np.ndarray]]],
                  states: Mapping[str, Mapping[str, tuple[float, float]]], title: str) -> Path:
    """F_n against delta, one panel per force pair; force-control stability coloured, named states marked.

    pairs[pair][path] holds columns delta (mm), F_n (N/m) and stable; states[pair][name] = (delta, F_n).
    """
    fig, axes = plt.subplots(1, len(pairs), figsize=(5.5 * len(pairs), 4.2), squeeze=False)
    for ax, (pair, paths) in zip(axes[0], pairs.items(), strict=True):
        for name, cols in paths.items():
            _stability_lines(ax, cols["delta"], cols["F_n"], cols["stable"], name)
        _mark(ax, states[pair])
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.set_title(f"{pair} pair", fontsize=9)
        ax.set_xlabel(r"$\delta$ (mm)")
        ax.set_ylabel(r"$F_n$ (N/m)")
        ax.grid(alpha=0.3)
    _stability_legend(axes[0][0], " (force control)")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def bar_panels(path: Path, panels: Sequence[tuple[str, Mapping[str, float]]], title: str,
               colours: Sequence[str] | None = None) -> Path:
    """Side-by-side bar charts, one per (y label, {bar label: value}); each bar labelled with its value."""
    fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
    for ax, (ylabel, bars) in zip(axes[0], panels, strict=True):
        labels, values = list(bars), [float(v) for v in bars.values()]
        rects = ax.bar(labels, values, color=colours[: len(labels)] if colours else STABLE_COLOUR)
        ax.bar_label(rects, labels=[f"{v:.3g}" for v in values], fontsize=8)
        ax.set_ylabel(ylabel)
        ax.tick_params(axis="x", labelsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def grouped_bars(path: Path, panels: Sequence[tuple[str, Mapping[str, Mapping[str, float]]]], title: str) -> Path:
    """Grouped bar charts: per panel (y label, {group: {series: value}}), e.g. simulated against FE per gait.

    A non-finite value (a missing FE value, or the infinite cost of transport of a gait that did not
    advance) draws no bar and no label.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), squeeze=False)
    for ax, (ylabel, groups) in zip(axes[0], panels, strict=True):
        series = sorted({s for g in groups.values() for s in g})
        width = 0.8 / max(len(series), 1)
        x = np.arange(len(groups))
        for k, s in enumerate(series):
            values = [groups[g].get(s, np.nan) for g in groups]
            values = [v if np.isfinite(v) else np.nan for v in values]  # an inf height breaks ax.bar's transforms
            rects = ax.bar(x + (k - 0.5 * (len(series) - 1)) * width, values, width, label=s)
            ax.bar_label(rects, labels=["" if not np.isfinite(v) else f"{v:.3g}" for v in values], fontsize=7)
        ax.set_xticks(x, list(groups))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fixture_traces(path: Path, runs: Mapping[str, Mapping[str, np.ndarray]], title: str) -> Path:
    """x of the top and bottom fixtures (mm) against time, one panel per gait (columns t, x_top, x_bottom)."""
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 3.8), squeeze=False)
    for ax, (gait, cols) in zip(axes[0], runs.items(), strict=True):
        ax.plot(cols["t"], 1e3 * np.asarray(cols["x_top"]), color=GAIT_COLOURS.get(gait, "k"), label="top fixture")
        ax.plot(cols["t"], 1e3 * np.asarray(cols["x_bottom"]), color="0.4", ls="--", label="bottom fixture")
        ax.set_title(f"{gait} gait", fontsize=9)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("fixture x (mm)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def _colour_limits(z: np.ndarray) -> tuple[float | None, float | None]:
    """Colour range of a map: its finite values' range, widened to at least 2 % of their magnitude
    so that values equal to round-off do not show as a full colour ramp."""
    finite = z[np.isfinite(z)]
    if not finite.size:
        return None, None
    lo, hi, half = finite.min(), finite.max(), 0.01 * np.abs(finite).max()
    if hi - lo < 2.0 * half:
        return 0.5 * (lo + hi) - half, 0.5 * (lo + hi) + half
    return lo, hi


def sweep_maps(path: Path, x: np.ndarray, y: np.ndarray, maps: Sequence[tuple[str, np.ndarray]],
               best: tuple[float, float] | None, xlabel: str, ylabel: str, title: str) -> Path:
    """Colour maps of values Z[i_y, i_x] on the grid (x, y), the best point starred, failed points crossed.

    Constrained layout gives each colour bar the height of its map (tight_layout offset it); the
    colour bars show plain numbers (no offset text above them); the ticks are the grid values
    (at most 8 per axis); one legend below the maps instead of one over each."""
    fig, axes = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 4.2), squeeze=False, layout="constrained")
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    for ax, (label, z) in zip(axes[0], maps, strict=True):
        z = np.asarray(z, dtype=float)
        vmin, vmax = _colour_limits(z)
        mesh = ax.pcolormesh(x, y, np.ma.masked_invalid(z), shading="nearest", cmap="viridis", vmin=vmin, vmax=vmax)
        bar = fig.colorbar(mesh, ax=ax, label=label)
        bar.formatter = matplotlib.ticker.ScalarFormatter(useOffset=False)
        bar.update_ticks()
        bad = ~np.isfinite(z)
        if bad.any():
            yy, xx = np.meshgrid(y, x, indexing="ij")
            ax.plot(xx[bad], yy[bad], "x", color="crimson", ms=8, label="failed / no switch")
        if best is not None:
            ax.plot(*best, "*", color="white", mec="k", ms=16, label="best (lowest cost of transport)")
        ax.set_xticks(x[:: max(1, -(-len(x) // 8))])
        ax.set_yticks(y[:: max(1, -(-len(y) // 8))])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="outside lower center", ncols=len(handles), fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return Path(path)


def convergence_panels(path: Path, panels: Sequence[tuple[str, str, Mapping[str, tuple[Sequence[float], Sequence[float]]],
                                                    Mapping[str, float | None]]],
                       xlabel: str, title: str) -> Path:
    """Panels (title, y label, {series label: (x, y)}, {reference label: value}) in rows of two: each series
    against x (log scale) with markers, the k-th reference a dashed horizontal line in the k-th series' colour
    (None or non-finite: none). The y axis spans at least 2 % of the values' magnitude, so that differences
    at round-off level do not look like trends."""
    rows = -(-len(panels) // 2)
    fig, axes = plt.subplots(rows, 2, figsize=(11, 3.6 * rows), squeeze=False)
    for ax, (name, ylabel, series, references) in zip(axes.flat, panels):
        values = []
        for label, (x, y) in series.items():
            ax.plot(x, np.asarray(y, dtype=float), "o-", ms=4, label=label)
            values += list(np.asarray(y, dtype=float))
        for k, (label, value) in enumerate(references.items()):
            if value is not None and np.isfinite(value):
                ax.axhline(value, color=f"C{k}", ls="--", lw=1.1, label=label)
                values.append(value)
        finite = np.array([v for v in values if np.isfinite(v)])
        if finite.size:
            lo, hi, half = finite.min(), finite.max(), 0.01 * np.abs(finite).max()
            if hi - lo < 2.0 * half:
                ax.set_ylim(0.5 * (lo + hi) - half, 0.5 * (lo + hi) + half)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.set_xscale("log", base=2)
        ax.set_title(name, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7, loc="best")
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def cost_error_figure(path: Path, rows: Sequence[Mapping[str, float | str]], fe_costs: Mapping[str, float],
                      title: str) -> Path:
    """Wall time per gait cycle (s) against the relative stride error (rows: label, cost_s, error), both log;
    FE reference costs as vertical lines (the FE is the reference: no error of its own)."""
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    for row in rows:
        error = float(row["error"])
        if np.isfinite(error) and error > 0:
            ax.plot(float(row["cost_s"]), error, "o", ms=6)
            ax.annotate(str(row["label"]), (float(row["cost_s"]), error), fontsize=7, xytext=(4, 2),
                        textcoords="offset points")
    for k, (label, cost) in enumerate(fe_costs.items()):
        ax.axvline(cost, color="crimson", ls=":", lw=1.2)
        ax.annotate(f"FE: {label}", (cost, 0.9 - 0.12 * k), xycoords=("data", "axes fraction"), fontsize=7,
                    rotation=90, ha="right", va="top", color="crimson")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("wall time per gait cycle (s)")
    ax.set_ylabel("|relative stride error| against the small-step reference")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def image_panels(path: Path, images: Mapping[str, np.ndarray]) -> Path:
    """(h, w, 3) uint8 images side by side, each titled."""
    fig, axes = plt.subplots(1, len(images), figsize=(4.8 * len(images), 3.9), squeeze=False)
    for ax, (label, rgb) in zip(axes[0], images.items(), strict=True):
        ax.imshow(rgb)
        ax.set_title(label, fontsize=9)
        ax.axis("off")
    return _save(fig, path)
