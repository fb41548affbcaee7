"""The static review sheet: ``index.html`` with one sortable, filterable row per bond, and a
page per bond with its overlays, views, turntable, interactive 3D view and plan.

Plain HTML with a few lines of script, opened from disk: no server and no network.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from recon.io.atomic import write_bytes_atomically
from workbench.review.decisions import Decision

COLUMNS = (
    ("id", "bond"),
    ("verdict", "verdict"),
    ("decision", "review"),
    ("summed_distance_um", "summed distance (µm)"),
    ("beta_max_deg", "max β (deg)"),
    ("alpha_deg", "α (deg)"),
    ("width_a_um", "width A (µm)"),
    ("width_b_um", "width B (µm)"),
    ("threshold_dn", "T* (DN)"),
    ("fiber_error_um", "fibre error vs truth (µm)"),
    ("bond_point_error_um", "bond point error (µm)"),
    ("truth_graspable", "truly graspable"),
)

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; font-size: 14px; }
th, td { border-bottom: 1px solid #ddd; padding: 4px 8px; text-align: left; }
th { cursor: pointer; background: #f4f4f4; position: sticky; top: 0; }
th.sorted-asc::after { content: " ▲"; } th.sorted-desc::after { content: " ▼"; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
img.thumb { height: 96px; }
.graspable { color: #009e73; font-weight: 600; } .refused { color: #d55e00; }
.error { color: #d55e00; font-weight: 600; }
figure { display: inline-block; margin: 0 1em 1em 0; }
figure img { max-width: 560px; border: 1px solid #ccc; }
"""

_SCRIPT = """
const table = document.querySelector("table");
const rows = () => Array.from(table.tBodies[0].rows);
document.querySelectorAll("th").forEach((th, col) => th.addEventListener("click", () => {
  const asc = !th.classList.contains("sorted-asc");
  document.querySelectorAll("th").forEach(h => h.classList.remove("sorted-asc", "sorted-desc"));
  th.classList.add(asc ? "sorted-asc" : "sorted-desc");
  const key = r => r.cells[col].dataset.sort ?? r.cells[col].textContent;
  const sorted = rows().sort((a, b) => {
    const x = key(a), y = key(b), nx = parseFloat(x), ny = parseFloat(y);
    const cmp = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
    return asc ? cmp : -cmp;
  });
  sorted.forEach(r => table.tBodies[0].appendChild(r));
}));
document.getElementById("filter").addEventListener("input", e => {
  const words = e.target.value.toLowerCase().split(/\\s+/).filter(Boolean);
  rows().forEach(r => {
    const text = r.textContent.toLowerCase();
    r.hidden = !words.every(w => text.includes(w));
  });
  document.getElementById("shown").textContent = rows().filter(r => !r.hidden).length;
});
"""


def write_index(out: Path, rows: list[dict[str, Any]], decisions: dict[str, Decision]) -> Path:
    """Write ``out/index.html``, the review sheet of ``rows``; return its path."""
    head = "".join(f"<th>{html.escape(title)}</th>" for _, title in COLUMNS)
    body = "\n".join(_index_row(row, decisions.get(str(row["id"]))) for row in rows)
    graspable = sum(1 for r in rows if r.get("graspable"))
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Grasp review</title>
<style>{_STYLE}</style></head><body>
<h1>Grasp review</h1>
<p>{len(rows)} bonds, {graspable} graspable. Click a column to sort; type to filter
(e.g. <code>graspable</code>, <code>end-points</code>, <code>reject</code>).
Showing <span id="shown">{len(rows)}</span>.</p>
<p><input id="filter" type="search" placeholder="filter rows" size="40"></p>
<table><thead><tr><th>C1 overlay</th><th>top view</th>{head}</tr></thead>
<tbody>
{body}
</tbody></table>
<script>{_SCRIPT}</script>
</body></html>
"""
    return write_bytes_atomically(out / "index.html", page.encode("utf-8"))


def _index_row(row: dict[str, Any], decision: Decision | None) -> str:
    bond_id = html.escape(str(row["id"]))
    link = f"bonds/{bond_id}/index.html"
    c1 = f"bonds/{bond_id}/c1_thumb.png"
    top = f"bonds/{bond_id}/top.png" if "top" in row.get("views", []) else None
    cells = [
        _thumb(link, c1, f"C1 overlay of {bond_id}") if "error" not in row else "<td></td>",
        _thumb(link, top, f"top view of {bond_id}") if top else "<td></td>",
    ]
    for key, _ in COLUMNS:
        if key == "id":
            cells.append(f'<td><a href="{link}">{bond_id}</a></td>')
        elif key == "decision":
            text = "" if decision is None else f"{decision.decision} ({decision.reviewer})"
            if decision is not None and decision.reason:
                text += f": {decision.reason}"
            cells.append(f"<td>{html.escape(text)}</td>")
        elif key == "verdict":
            verdict = str(row.get("verdict"))
            kind = "graspable" if row.get("graspable") else "error" if "error" in row else "refused"
            title = html.escape(row.get("error", ""))
            cells.append(f'<td class="{kind}" title="{title}">{html.escape(verdict)}</td>')
        else:
            cells.append(_cell(row.get(key)))
    return "<tr>" + "".join(cells) + "</tr>"


def _thumb(link: str, src: str, alt: str) -> str:
    return f'<td><a href="{link}"><img class="thumb" src="{src}" alt="{alt}"></a></td>'


def _cell(value: Any) -> str:
    if value is None:
        return '<td data-sort="">–</td>'
    if isinstance(value, bool):
        return f"<td>{'yes' if value else 'no'}</td>"
    if isinstance(value, int):
        return f'<td class="num" data-sort="{value}">{value}</td>'
    if isinstance(value, float):
        return f'<td class="num" data-sort="{value}">{value:.1f}</td>'
    return f"<td>{html.escape(str(value))}</td>"


def write_bond_page(
    folder: Path, row: dict[str, Any], params: dict[str, Any], plan: dict[str, Any]
) -> Path:
    """Write ``folder/index.html``: one bond's overlays, views, turntable, 3D view and plan."""
    bond_id = html.escape(str(row["id"]))
    views = row.get("views", [])
    figures = [
        _figure("c1.png", "C1: binary outline, skeleton by fibre, correspondences, grasp points"),
        _figure("c2.png", "C2: the same, correspondences in the same colours"),
    ]
    captions = {
        "top": "top view (after the stage move: primary fibre along y)",
        "side": "side view (z exaggerated, see the axis)",
        "oblique": "oblique view",
        "turntable": "turntable",
    }
    for view, caption in captions.items():
        if view in views:
            figures.append(_figure(f"{view}.{'gif' if view == 'turntable' else 'png'}", caption))
    interactive = (
        '<h2>Interactive 3D view</h2><p><a href="scene.html">open full page</a></p>'
        '<iframe src="scene.html" width="1024" height="768" title="interactive 3D view"></iframe>'
        if "interactive" in views else ""
    )  # fmt: skip
    metrics = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(text_of(v))}</td></tr>"
        for k, v in row.items()
        if k != "views"
    )
    plan_rows = "".join(
        f"<tr><th>{html.escape(k)}</th><td>{html.escape(text_of(v))}</td></tr>"
        for k, v in plan.items()
    )
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Bond {bond_id}</title>
<style>{_STYLE}</style></head><body>
<p><a href="../../index.html">← all bonds</a></p>
<h1>Bond {bond_id}: {html.escape(str(row.get("verdict")))}</h1>
{"".join(figures)}
{interactive}
<h2>Plan</h2><table>{plan_rows or "<tr><td>no plan</td></tr>"}</table>
<h2>Figures</h2><table>{metrics}</table>
<h2>Parameters</h2><pre>{html.escape(json.dumps(params, indent=1))}</pre>
</body></html>
"""
    return write_bytes_atomically(folder / "index.html", page.encode("utf-8"))


def _figure(src: str, caption: str) -> str:
    return (
        f'<figure><a href="{src}"><img src="{src}" alt="{html.escape(caption)}"></a>'
        f"<figcaption>{html.escape(caption)}</figcaption></figure>"
    )


def text_of(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}"
    if isinstance(value, list):
        return "[" + ", ".join(text_of(v) for v in value) + "]"
    return "–" if value is None else str(value)
