"""The interactive review app: trame with PyVista's server-side rendering, in the browser.

It steps through the bonds of a rendered review folder: the 3D scene to rotate and zoom, both
overlays beside it, the plan's numbers, and buttons to accept, reject (with a reason) or flag
the bond, with a comment. Each decision is appended to ``reviews.csv`` as it is made
(`workbench.review.decisions`) and the sheet ``index.html`` is rewritten to show it; reopening
the app shows the earlier decisions. It binds to 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import base64
import logging
import os
from pathlib import Path
from typing import Any

from recon.errors import InputError
from recon.io.jsonfile import load_json
from workbench.review import sheet
from workbench.review.decisions import DECISIONS, append_decision, latest_decisions
from workbench.review.run import ReviewInputs

logger = logging.getLogger("fiberbond.review.app")


def load_rows(out: Path) -> list[dict[str, Any]]:
    """The sheet rows of a rendered review folder, in id order."""
    stamps = sorted((out / "bonds").glob("*/review.json"))
    if not stamps:
        raise InputError(out, "no rendered bonds here: run `review` without --serve first")
    return [load_json(p)["row"] for p in stamps]


def _data_url(path: Path) -> str:
    if not path.is_file():
        return ""
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def build_app(out: Path, inputs: ReviewInputs, *, reviewer: str | None, name: str = "review"):
    """Build the trame server of the review app (not started)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    import pyvista as pv
    from trame.app import get_server
    from trame.ui.vuetify3 import SinglePageLayout
    from trame.widgets import html
    from trame.widgets import vuetify3 as v3
    from trame_pyvista.ui import plotter_ui

    from recon.io.calib import read_calib
    from workbench.review.bond import gather_bond
    from workbench.review.scene import add_scene, scene_geometry, set_view

    rows = load_rows(out)
    by_id = {str(r["id"]): r for r in rows}
    ids = list(by_id)
    calib = read_calib(inputs.calib)
    reviews = out / "reviews.csv"

    server = get_server(name, client_type="vue3")
    if server is None:
        raise RuntimeError("trame returned no server")
    state, ctrl = server.state, server.controller
    plotter = pv.Plotter(off_screen=True, window_size=[900, 700])

    def decision_text(bond_id: str) -> str:
        d = latest_decisions(reviews).get(bond_id)
        if d is None:
            return "not reviewed yet"
        why = f": {d.reason}" if d.reason else ""
        note = f" ({d.comment})" if d.comment else ""
        return f"{d.decision} by {d.reviewer} at {d.time_utc}{why}{note}"

    def show(bond_id: str) -> None:
        row = by_id[bond_id]
        folder = out / "bonds" / bond_id
        state.verdict = str(row.get("verdict"))
        state.c1_src = _data_url(folder / "c1.png")
        state.c2_src = _data_url(folder / "c2.png")
        state.figures = [
            {"name": k, "value": sheet.text_of(v)} for k, v in row.items() if k != "views"
        ]
        state.last_decision = decision_text(bond_id)
        state.reason = ""
        state.comment = ""
        plotter.clear()
        if "error" not in row:
            bond = gather_bond(
                inputs.results_dir / f"{bond_id}.json", inputs.dataset.bond(bond_id), calib
            )
            add_scene(plotter, scene_geometry(bond))
            set_view(plotter, "oblique")
        ctrl.view_update()

    state.bond_ids = ids
    state.bond_id = ids[0]
    state.reviewer = reviewer or ""
    state.status = ""

    @state.change("bond_id")
    def _on_bond(bond_id, **_):
        if bond_id in by_id:
            show(bond_id)

    def step(delta: int) -> None:
        state.bond_id = ids[(ids.index(str(state.bond_id)) + delta) % len(ids)]

    def decide(decision: str) -> None:
        if decision not in DECISIONS:
            return
        if not str(state.reviewer).strip():
            state.status = "enter your name before deciding"
            return
        if decision == "reject" and not str(state.reason).strip():
            state.status = "a rejection needs a reason"
            return
        bond_id = str(state.bond_id)
        append_decision(
            reviews, reviewer=str(state.reviewer), bond_id=bond_id, decision=decision,
            reason=str(state.reason or ""), comment=str(state.comment or ""),
        )  # fmt: skip
        sheet.write_index(out, rows, latest_decisions(reviews))
        state.last_decision = decision_text(bond_id)
        state.status = f"saved: {decision} {state.bond_id}"

    ctrl.step = step
    ctrl.decide = decide

    with SinglePageLayout(server) as layout:
        layout.title.set_text("Grasp review")
        with layout.toolbar:
            v3.VSpacer()
            v3.VBtn("previous", click="trigger('step', [-1])", classes="mx-1", id="prev")
            v3.VSelect(
                v_model=("bond_id",), items=("bond_ids",), label="bond", density="compact",
                hide_details=True, style="max-width: 180px",
            )  # fmt: skip
            v3.VBtn("next", click="trigger('step', [1])", classes="mx-1", id="next")
            v3.VTextField(
                v_model=("reviewer",), label="reviewer", density="compact", hide_details=True,
                style="max-width: 200px", classes="mx-2", id="reviewer",
            )  # fmt: skip
        with layout.content:
            with v3.VContainer(fluid=True, classes="fill-height pa-2"), v3.VRow():
                with v3.VCol(cols=7), html.Div(style="height: 75vh", id="scene"):
                    view = plotter_ui(plotter, mode="server", add_menu=False, server=server)
                    ctrl.view_update = view.update
                with v3.VCol(cols=5):
                    html.H2("{{ bond_id }}: {{ verdict }}")
                    html.Div("review: {{ last_decision }}", id="last-decision")
                    v3.VTextField(v_model=("reason",), label="reason (reject, flag)",
                                  density="compact", id="reason")  # fmt: skip
                    v3.VTextField(v_model=("comment",), label="comment", density="compact",
                                  id="comment")  # fmt: skip
                    for decision, colour in zip(DECISIONS, ("green", "red", "orange"), strict=True):
                        v3.VBtn(decision, color=colour, classes="mr-2", id=decision,
                                click=f"trigger('decide', ['{decision}'])")  # fmt: skip
                    html.Div("{{ status }}", id="status", classes="my-2")
                    html.Img(src=("c1_src",), style="width: 49%")
                    html.Img(src=("c2_src",), style="width: 49%")
                    with html.Table(style="font-size: 13px"), html.Tr(v_for="f in figures"):
                        html.Td("{{ f.name }}")
                        html.Td("{{ f.value }}")
    server.trigger("step")(step)
    server.trigger("decide")(decide)
    show(ids[0])
    return server


def serve(out: Path, inputs: ReviewInputs, *, host: str, port: int, reviewer: str | None) -> int:
    """Serve the review app until interrupted; return the exit code."""
    server = build_app(out, inputs, reviewer=reviewer)
    logger.warning("review app on http://%s:%d/ (Ctrl-C to stop)", host, port)
    server.start(host=host, port=port, open_browser=False, show_connection_info=False)
    return 0
