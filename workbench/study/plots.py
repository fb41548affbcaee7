"""The study's plots, one PNG each: morphology histograms, outcomes, angle vs free length.

Colours are the Okabe-Ito palette (safe for the common colour-vision deficiencies), and
graspable and not graspable differ by marker as well as by colour.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from recon.io.atomic import replace_atomically
from recon.reasons import ILLEGAL_REASONS, UNGRASPABLE_REASONS
from workbench.study.summary import outcome

OKABE_ITO = {
    "orange": "#E69F00",
    "sky": "#56B4E9",
    "green": "#009E73",
    "yellow": "#F0E442",
    "blue": "#0072B2",
    "vermillion": "#D55E00",
    "purple": "#CC79A7",
    "black": "#000000",
}
_DPI = 110
# (file stem, title, x label, the columns drawn, their legend labels)
HISTOGRAMS = (
    ("length", "Fibre length", "length along the 3D centreline (µm)",
     ("fiber_a_length_um", "fiber_b_length_um"), ("fibre A", "fibre B")),
    ("width", "Fibre width", "mean width (µm)",
     ("fiber_a_width_um", "fiber_b_width_um"), ("fibre A", "fibre B")),
    ("crossing_angle", "Crossing angle", "acute crossing angle in the xy plane (°)",
     ("crossing_angle_deg",), ("bonds",)),
    ("bond_height", "Bond height", "upper minus lower centreline z at the bond (µm)",
     ("bond_height_um",), ("bonds",)),
    ("curl", "Fibre curl", "curl: contour length / end-to-end distance − 1",
     ("fiber_a_curl", "fiber_b_curl"), ("fibre A", "fibre B")),
)  # fmt: skip


def write_plots(rows: Sequence[dict[str, Any]], out_dir: str | Path) -> list[Path]:
    """Write every plot of the study into ``out_dir/plots/`` and return their paths in order."""
    folder = Path(out_dir) / "plots"
    paths = [
        _save(_histogram(rows, title, xlabel, columns, labels), folder / f"{stem}.png")
        for stem, title, xlabel, columns, labels in HISTOGRAMS
    ]
    paths.append(_save(_outcomes(rows), folder / "outcomes.png"))
    paths.append(_save(_angle_vs_free_length(rows), folder / "angle_vs_free_length.png"))
    return paths


def _values(rows: Sequence[dict[str, Any]], column: str) -> np.ndarray:
    return np.array([r[column] for r in rows if r.get(column) is not None], dtype=float)


def _figure() -> tuple[Figure, Any]:
    fig = Figure(figsize=(6.4, 4.0), dpi=_DPI, layout="constrained")
    return fig, fig.add_subplot()


def _empty(ax: Any, what: str) -> None:
    ax.text(0.5, 0.5, f"no {what}", ha="center", va="center", transform=ax.transAxes)


def _histogram(
    rows: Sequence[dict[str, Any]],
    title: str,
    xlabel: str,
    columns: Sequence[str],
    labels: Sequence[str],
) -> Figure:
    fig, ax = _figure()
    data = [_values(rows, c) for c in columns]
    pooled = np.concatenate(data)
    ax.set_title(f"{title} (legal bonds: {max(len(d) for d in data)})")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("fibres" if len(columns) > 1 else "bonds")
    if pooled.size == 0:
        _empty(ax, "legal bonds")
        return fig
    lo, hi = float(pooled.min()), float(pooled.max())
    bins = np.linspace(lo, hi if hi > lo else lo + 1.0, min(30, max(5, pooled.size // 3)) + 1)
    colours = (OKABE_ITO["blue"], OKABE_ITO["orange"])
    ax.hist(
        data,
        bins=bins,
        stacked=True,
        color=colours[: len(data)],
        label=list(labels),
        edgecolor="white",
        linewidth=0.5,
    )
    if len(columns) > 1:
        ax.legend(framealpha=0.95)
    ax.yaxis.get_major_locator().set_params(integer=True)
    return fig


def _outcomes(rows: Sequence[dict[str, Any]]) -> Figure:
    fig, ax = _figure()
    counts: dict[str, int] = {}
    for row in rows:
        counts[outcome(row)] = counts.get(outcome(row), 0) + 1
    kinds = {
        **dict.fromkeys(UNGRASPABLE_REASONS, ("legal, not graspable", OKABE_ITO["orange"])),
        **dict.fromkeys(ILLEGAL_REASONS, ("illegal", OKABE_ITO["sky"])),
        "graspable": ("graspable", OKABE_ITO["green"]),
        "unplanned": ("legal, not planned", OKABE_ITO["yellow"]),
        "error": ("failed (error)", OKABE_ITO["vermillion"]),
    }
    order = sorted(counts, key=lambda k: (list(kinds).index(k) if k in kinds else 99, k))
    legal = sum(bool(r.get("legal")) for r in rows)
    graspable = counts.get("graspable", 0)
    shown = f"{graspable / legal:.0%}" if legal else "n/a"
    ax.set_title(f"Outcome of {len(rows)} bonds; yield (graspable / legal) {shown}")
    ax.set_xlabel("bonds")
    if not order:
        _empty(ax, "bonds")
        return fig
    y = np.arange(len(order))
    colours = [kinds.get(k, ("other", OKABE_ITO["black"]))[1] for k in order]
    ax.barh(y, [counts[k] for k in order], color=colours)
    ax.set_yticks(y, order)
    ax.invert_yaxis()
    ax.xaxis.get_major_locator().set_params(integer=True)
    groups = dict.fromkeys(kinds[k] for k in order if k in kinds)
    ax.legend(handles=[Patch(color=c, label=n) for n, c in groups], framealpha=0.95)
    return fig


def _angle_vs_free_length(rows: Sequence[dict[str, Any]]) -> Figure:
    fig, ax = _figure()
    arms = ("free_length_a1_um", "free_length_a2_um", "free_length_b1_um", "free_length_b2_um")
    legal = [r for r in rows if r.get("crossing_angle_deg") is not None]
    ax.set_title("Crossing angle against the shortest free arm")
    ax.set_xlabel("shortest of the four free lengths from the bond point (µm)")
    ax.set_ylabel("crossing angle (°)")
    if not legal:
        _empty(ax, "legal bonds")
        return fig
    styles = (
        (True, "graspable", OKABE_ITO["blue"], "o"),
        (False, "not graspable", OKABE_ITO["orange"], "^"),
        (None, "not planned", OKABE_ITO["black"], "x"),
    )
    for value, label, colour, marker in styles:
        group = [r for r in legal if r.get("graspable") is value]
        if group:
            x = [min(r[a] for a in arms) for r in group]
            y = [r["crossing_angle_deg"] for r in group]
            ax.scatter(x, y, c=colour, marker=marker, label=f"{label} ({len(group)})", s=28)
    ax.set_ylim(0, 90)
    ax.legend(framealpha=0.95)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    return replace_atomically(path, lambda tmp: fig.savefig(tmp, format="png"))


def write_sweep_plot(
    records: Sequence[dict[str, Any]], varied: Sequence[str], folder: str | Path
) -> Path:
    """Yield against error rate of every sweep combination, Pareto front and Table I marked."""
    fig = Figure(figsize=(7.0, 4.8), dpi=_DPI, layout="constrained")
    ax = fig.add_subplot()
    rated = [r for r in records if r["error_rate"] is not None and r["yield"] is not None]
    ax.scatter(
        [r["error_rate"] for r in rated],
        [r["yield"] for r in rated],
        s=30,
        c=OKABE_ITO["sky"],
        label=f"combinations ({len(rated)})",
    )
    front = sorted((r for r in rated if r["pareto"]), key=lambda r: r["error_rate"])
    if front:
        ax.plot(
            [r["error_rate"] for r in front],
            [r["yield"] for r in front],
            "-o",
            c=OKABE_ITO["blue"],
            label="Pareto front",
            ms=6,
        )
        for r in front:
            text = ", ".join(f"{n}={r[n]:g}" for n in varied)
            ax.annotate(
                text,
                (r["error_rate"], r["yield"]),
                fontsize=7,
                xytext=(4, 4),
                textcoords="offset points",
            )
    table_i = [r for r in rated if r["table_i"]]
    if table_i:
        ax.scatter(
            [table_i[0]["error_rate"]],
            [table_i[0]["yield"]],
            marker="*",
            s=260,
            c=OKABE_ITO["vermillion"],
            edgecolors="black",
            zorder=3,
            label="Table I",
        )
    ax.set_xlabel("error rate (plans invalid on the true fibres / plans made)")
    ax.set_ylabel("yield (graspable / legal bonds)")
    ax.set_title("Grasp parameter sweep: yield against error rate")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlim(left=-0.02)
    ax.legend(framealpha=0.95, loc="lower right")
    return _save(fig, Path(folder) / "yield_vs_error_rate.png")
