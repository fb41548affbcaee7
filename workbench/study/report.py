"""The study's ``report.html``: summary, plots and the table's head in one self-contained page.

The plots are embedded as base64 PNG and the style is inline, so the page opens from disk in
any browser with no server and no network.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from recon.io.atomic import write_bytes_atomically
from workbench.study.table import COLUMNS

HEAD_ROWS = 20
HEAD_COLUMNS = (
    "id", "legal", "graspable", "reason", "fiber_a_length_um", "fiber_b_length_um",
    "fiber_a_width_um", "fiber_b_width_um", "crossing_angle_deg", "bond_height_um",
    "summed_distance_um", "alpha_deg", "T_star", "total_s",
)  # fmt: skip
_UNITS = {c.name: c.unit for c in COLUMNS}
_DEFINITIONS = {c.name: c.definition for c in COLUMNS}
_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
td.text { max-width: 34em; }
th { background: #f0f0f0; } td.text, th.text { text-align: left; }
.cards { display: flex; gap: 1em; flex-wrap: wrap; }
.card { border: 1px solid #ccc; border-radius: 6px; padding: 0.6em 1em; min-width: 7em; }
.card b { display: block; font-size: 1.5em; }
.plots { display: grid; grid-template-columns: repeat(auto-fill, minmax(30em, 1fr)); gap: 1em; }
.plots img { width: 100%; border: 1px solid #eee; }
.scroll { overflow-x: auto; } .muted { color: #666; }
"""


def render_report(
    summary: dict[str, Any],
    rows: Sequence[dict[str, Any]],
    plots: Sequence[Path],
    *,
    title: str,
    notes: Sequence[str] = (),
) -> str:
    """Return the report's HTML: summary cards, outcomes, distributions, plots, table head."""
    esc = html.escape
    yield_text = "n/a" if summary["yield"] is None else f"{summary['yield']:.1%}"
    cards = [
        ("bonds", summary["bonds"]),
        ("legal", summary["legal"]),
        ("graspable", summary["graspable"]),
        ("yield (graspable / legal)", yield_text),
        ("failed", summary["failed"]),
    ]
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{_STYLE}</style></head><body>",
        f"<h1>{esc(title)}</h1>",
        *(f'<p class="muted">{esc(n)}</p>' for n in notes),
        '<div class="cards">',
        *(f'<div class="card">{esc(k)}<b>{esc(str(v))}</b></div>' for k, v in cards),
        "</div>",
        "<h2>Outcomes</h2>",
        _table(["outcome", "bonds"], [[k, v] for k, v in summary["outcomes"].items()]),
        "<h2>Distributions</h2>",
        '<p class="muted">Over the bonds where a column has a value (legal bonds for the '
        "morphology, graspable ones for the plan); std with one degree of freedom.</p>",
        '<div class="scroll">',
        _table(
            ["column", "unit", "n", "mean", "std", "min", "q25", "median", "q75", "max", "what"],
            [
                [name, s["unit"], s["n"]]
                + [s[k] for k in ("mean", "std", "min", "q25", "median", "q75", "max")]
                + [_DEFINITIONS[name]]
                for name, s in summary["columns"].items()
                if s["n"]
            ],
        ),
        "</div>",
        "<h2>Plots</h2>",
        '<div class="plots">',
        *(_image(p) for p in plots),
        "</div>",
        f"<h2>First {min(HEAD_ROWS, len(rows))} of {len(rows)} bonds</h2>",
        '<p class="muted">The whole table, with every column, is bonds.parquet / bonds.csv '
        "beside this page (schema in docs/formats.md).</p>",
        '<div class="scroll">',
        _table(
            [f"{c} ({_UNITS[c]})" if _UNITS[c] else c for c in HEAD_COLUMNS],
            [[r.get(c) for c in HEAD_COLUMNS] for r in rows[:HEAD_ROWS]],
        ),
        "</div>",
    ]
    failed = [r for r in rows if r.get("error")]
    if failed:
        parts += [
            "<h2>Failed bonds</h2>",
            _table(["id", "error"], [[r["id"], r["error"]] for r in failed]),
        ]
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, page: str) -> Path:
    """Write the report page atomically."""
    return write_bytes_atomically(path, page.encode("utf-8"))


def _cell(value: Any) -> str:
    if value is None:
        return '<td class="muted">–</td>'
    if isinstance(value, float):
        return f"<td>{value:.4g}</td>"
    if isinstance(value, bool | int):
        return f"<td>{value}</td>"
    return f'<td class="text">{html.escape(str(value))}</td>'


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _image(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    alt = html.escape(path.stem.replace("_", " "))
    return f'<figure><img alt="{alt}" src="data:image/png;base64,{data}"></figure>'
