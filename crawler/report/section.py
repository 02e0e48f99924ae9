"""The report's building block, `Section` (numbers with units, their sources, figures and notes),
the relative errors and ratios it shows, the headline its first screen states (`Headline`,
`energy_headline`), and the HTML page of a list of sections (`write_html`)."""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
Log = Callable[[str], None]


@dataclass
class Section:
    """One part of the report: numbers (name -> (value, unit)), their sources, figures, notes."""

    key: str
    title: str
    numbers: dict[str, tuple[Any, str]] = field(default_factory=dict)
    sources: list[str] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)

    def put(self, name: str, value: Any, unit: str = "") -> None:
        self.numbers[name] = (plain(value), unit)

    def as_dict(self) -> dict:
        return {"title": self.title, "numbers": {k: v for k, (v, _) in self.numbers.items()},
                "units": {k: u for k, (_, u) in self.numbers.items() if u}, "sources": self.sources,
                "figures": self.figures, "notes": self.notes, "missing": self.missing, **self.data}


def plain(value: Any) -> Any:
    """JSON-ready: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def rel_err(value: float | None, reference: float | None) -> float | None:
    """(value - reference)/|reference|, None when either is missing or the reference is 0."""
    if value is None or reference is None or reference == 0 or not math.isfinite(value) or not math.isfinite(reference):
        return None
    return (value - reference) / abs(reference)


def rel_ratio(a: float | None, b: float | None) -> float | None:
    """a / b, None when either is missing or b is 0."""
    if a is None or b is None or b == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return None
    return a / b


def missing_section(key: str, title: str, why: str) -> Section:
    """A section that could not be made, saying why (a missing asset names the command that builds it)."""
    sec = Section(key, title)
    sec.missing.append(why)
    return sec


def _format(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.5g}"
    return html.escape(str(value))


def _section_html(sec: Section) -> str:
    parts = [f'<h2 id="{sec.key}">{html.escape(sec.title)}</h2>']
    parts += [f'<p class="missing">{html.escape(m)}</p>' for m in sec.missing]
    parts += [f'<p class="source">{html.escape(s)}</p>' for s in sec.sources]
    parts += [f'<img src="{html.escape(f)}" alt="{html.escape(f)}">' for f in sec.figures]
    if sec.numbers:
        rows = "".join(f"<tr><td>{html.escape(k)}</td><td>{_format(v)}</td><td>{html.escape(u)}</td></tr>"
                       for k, (v, u) in sec.numbers.items())
        parts.append(f"<table><tr><th>quantity</th><th>value</th><th>unit</th></tr>{rows}</table>")
    for table in sec.data.get("tables", []):
        parts.append(_table_html(table))
    parts += [f'<p class="note">{html.escape(n)}</p>' for n in sec.notes]
    return "\n".join(parts)


def _table_html(table: Mapping[str, Any]) -> str:
    """A table {"columns": [...], "rows": [[...], ...]} as HTML."""
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in table["columns"])
    rows = "".join("<tr>" + "".join(f"<td>{_format(v)}</td>" for v in row) + "</tr>" for row in table["rows"])
    return f"<table><tr>{head}</tr>{rows}</table>"

STYLE = ("body{font-family:sans-serif;max-width:1200px;margin:auto;padding:1em}img{max-width:100%;display:block;"
         "margin:.5em 0}table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:2px 8px;"
         "font-size:90%}.missing{color:#b00;font-weight:bold}.source{color:#555;font-family:monospace}"
         ".note{color:#444;font-style:italic}#headline{border:2px solid #1f5fbf;border-radius:6px;padding:.6em 1em;"
         "margin:.5em 0 1em}#headline .result{font-size:125%;margin:.2em 0 .5em}#headline .body{display:flex;"
         "gap:1.5em;align-items:flex-start;flex-wrap:wrap}#headline img{max-width:620px;flex:1 1 420px;margin:0}"
         "#headline .accuracy{flex:0 1 400px}#headline .accuracy p{margin:.2em 0;font-size:90%}"
         "#headline td,#headline th{white-space:nowrap}")


@dataclass(frozen=True)
class Headline:
    """What the report's first screen states: the result in one sentence, one figure (a file name
    in the report's folder, or None) and, beside it, its accuracy against FE (a table and notes)."""

    sentence: str
    figure: str | None = None
    accuracy: Mapping[str, Any] | None = None  # {"columns": [...], "rows": [[...], ...]}
    notes: tuple[str, ...] = ()


def _mm(value: Any) -> str:
    return "n/a" if value is None else f"{value:.1f} mm"


def _mj(value: Any) -> str:
    return "n/a" if value is None else f"{1e3 * value:.3g} mJ"


def _percent(value: Any) -> str:
    return "n/a" if value is None else f"{100 * value:+.1f} %"


def energy_headline(report: Mapping[str, Any], figure: str | None = "sim_energy.png") -> Headline:
    """The headline of an energy comparison report (the report.json record of crawler.report.build):
    the like-for-like local/global energy ratio in one sentence (equal stride, drive work, quasi-static,
    per phase; with a displacement- and a pressure-driven bellow), the energy figure, and beside it each
    gait's quasi-static energy and stride against FE in the same control mode."""
    gaits = report.get("gaits") or {}
    ratio = report.get("energy_ratio_local_to_global")
    if ratio is None or not gaits:
        missing = "; ".join(report.get("missing") or []) or "a simulated gait failed (see its section)"
        return Headline(f"No energy comparison in this run: {missing}.")
    force = report.get("energy_ratio_local_to_global_force_control")
    stride = (gaits.get("local") or {}).get("quasi_static_stride_mm")
    sentence = (f"At equal stride ({_mm(stride)} per cycle), quasi-static, the local gait needs {_x(ratio)} the "
                f"global gait's drive energy with a displacement-controlled bellow (FE {_x(report.get('fe_energy_ratio_local_to_global'))}) "
                f"and {_x(force)} with a pressure-driven one (FE "
                f"{_x(report.get('fe_energy_ratio_local_to_global_force_control'))}).")
    rows = [[name, g.get("control"), _mm(g.get("quasi_static_stride_mm")), _percent(g.get("stride_rel_err_vs_fe")),
             _mj(g.get("quasi_static_limit_J")), _percent(g.get("energy_rel_err_vs_fe")), _mj(g.get("fe_same_mode_J")),
             _mj(g.get("energy_law_qs_per_cycle_J"))]
            for name, g in gaits.items()]
    accuracy = {"columns": ["gait", "control", "stride", "vs FE", "energy per cycle", "vs FE", "FE", "law alone"],
                "rows": rows}
    notes = ("Accuracy against finite elements in the same control mode: stride against the FE rest states, "
             "energy against the FE quasi-static drive work (per_phase: positive work summed per gait phase); "
             "'law alone': the force law's own quasi-static cycle in that mode, without MuJoCo (the fit's error "
             "apart from the dynamics').",
             f"Force law {report.get('law')}; the definitions are in the section 'Headline'.")
    return Headline(sentence, figure, accuracy, notes)


def _x(value: Any) -> str:
    return "n/a" if value is None else f"{value:.3g}x"


def _headline_html(headline: Headline) -> str:
    parts = [f'<p class="result">{html.escape(headline.sentence)}</p>', '<div class="body">']
    if headline.figure:
        parts.append(f'<img src="{html.escape(headline.figure)}" alt="energy per cycle of both gaits">')
    if headline.accuracy or headline.notes:
        parts.append('<div class="accuracy">')
        if headline.accuracy:
            parts.append(_table_html(headline.accuracy))
        parts += [f"<p>{html.escape(n)}</p>" for n in headline.notes]
        parts.append("</div>")
    parts.append("</div>")
    return f'<section id="headline">{"".join(parts)}</section>'


def write_html(path: Path, report: Mapping[str, Any], sections: list[Section], headline: Headline | None = None) -> Path:
    """The report page: the title, the headline (the result first), the command, the contents, the sections."""
    toc = "".join(f'<li><a href="#{s.key}">{html.escape(s.title)}</a></li>' for s in sections)
    head = (f"<p>Command: <code>{html.escape(report['command'])}</code>; force law: "
            f"{html.escape(str(report['law']))}; wall time {report['wall_time_s']:.1f} s.</p>")
    top = _headline_html(headline) if headline is not None else ""
    body = "\n".join(_section_html(s) for s in sections)
    path.write_text(f"<!DOCTYPE html>\n<html><head><meta charset='utf-8'><title>Crawler report</title>"
                    f"<style>{STYLE}</style></head><body><h1>Crawler: local against global switching</h1>"
                    f"{top}{head}<ul>{toc}</ul>\n{body}\n</body></html>\n")
    return path
