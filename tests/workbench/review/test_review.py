"""The review's renders, sheet and decisions on rendered bonds, opened and inspected."""

import html.parser
import json
import os
import shutil

import numpy as np
import pytest
from PIL import Image

from recon.camera import project
from recon.errors import FormatError
from recon.io.calib import read_calib
from recon.io.dataset import read_dataset
from tests.workbench.review.conftest import FRAMES, SIZE
from workbench.cli import main
from workbench.review import palette
from workbench.review.bond import gather_bond
from workbench.review.decisions import append_decision, latest_decisions, read_decisions
from workbench.review.overlay import CORRESPONDENCE_MARKS as MARKS
from workbench.review.overlay import draw_overlays, view_crop
from workbench.review.run import ReviewConfig, review_results
from workbench.review.scene import build_plotter, scene_geometry, set_view


@pytest.fixture(scope="module")
def graspable(results):
    dataset_dir, detect = results
    dataset = read_dataset(dataset_dir / "dataset.json")
    calib = read_calib(dataset.calib)
    bond = gather_bond(detect / "b0001.json", dataset.bond("b0001"), calib)
    assert bond.result.graspable, "the fixture's first bond must be graspable"
    return bond


def _display_px(plotter, points_um):
    """Project world points to (row, column) pixels of the plotter's last render."""
    renderer = plotter.renderer
    height = plotter.window_size[1]
    out = []
    for x, y, z in np.asarray(points_um).reshape(-1, 3):
        renderer.SetWorldPoint(x, y, z, 1.0)
        renderer.WorldToDisplay()
        u, v, _ = renderer.GetDisplayPoint()
        out.append((round(height - 1 - v), round(u)))
    return np.array(out)


NEUTRAL = (128, 128, 128)  # white background, grey jaws and rings, black text: no hue


def _hue_class(pixels, colours):
    """Per pixel, the index of the colour in ``colours`` nearest in chromaticity.

    Shading changes a tube's brightness, not its hue, so pixels are compared as r:g:b ratios.
    """
    pixels = np.asarray(pixels, float).reshape(-1, 3)
    chroma = pixels / np.maximum(pixels.sum(axis=1, keepdims=True), 1.0)
    refs = np.array([np.array(c, float) / sum(c) for c in colours])
    return np.argmin(np.linalg.norm(chroma[:, None, :] - refs[None], axis=2), axis=1)


def _hits(image, rows_cols, colour, others):
    """For each (row, column), whether a pixel of its 3x3 neighbourhood has ``colour``'s hue."""
    height, width = image.shape[:2]
    out = []
    for r, c in rows_cols:
        if 1 <= r < height - 1 and 1 <= c < width - 1:
            window = image[r - 1 : r + 2, c - 1 : c + 2]
            out.append(bool((_hue_class(window, [colour, *others]) == 0).any()))
    return out


def test_every_view_has_the_requested_size_and_the_gif_its_frames(reviewed):
    out, _ = reviewed
    folder = out / "bonds" / "b0001"
    for view in ("top", "side", "oblique"):
        with Image.open(folder / f"{view}.png") as image:
            assert image.size == SIZE
            classes = _hue_class(
                np.asarray(image.convert("RGB")), [palette.FIBER_A, palette.FIBER_B, NEUTRAL]
            )
            for fiber in (0, 1):  # both fibres are in every view
                assert (classes == fiber).sum() >= 20, (view, fiber)
    with Image.open(folder / "turntable.gif") as gif:
        assert gif.n_frames == FRAMES
    assert (folder / "scene.html").stat().st_size > 100_000  # vtk.js and the scene, inline


BIG = (800, 600)


def test_each_fibre_colour_lies_where_its_projected_centreline_is(graspable):
    geometry = scene_geometry(graspable)
    plotter = build_plotter(geometry, size=BIG)
    try:
        set_view(plotter, "top")
        image = np.asarray(plotter.screenshot(return_img=True))
        marks = np.array(list(geometry.points_um.values()))
        for name, colour, other in (
            ("A", palette.FIBER_A, palette.FIBER_B),
            ("B", palette.FIBER_B, palette.FIBER_A),
        ):
            fiber = geometry.fibers_um[name]
            # away from the crossing and the grasp sections, which are drawn over the fibre
            clear = np.linalg.norm(fiber - geometry.bond_point_um, axis=1) > 100
            clear &= np.min(np.linalg.norm(fiber[:, None] - marks[None], axis=2), axis=1) > 150
            hits = _hits(image, _display_px(plotter, fiber[clear][::5]), colour, [other, NEUTRAL])
            assert len(hits) >= 10
            assert np.mean(hits) >= 0.9, name
    finally:
        plotter.close()


def test_grasp_markers_appear_at_their_projected_points(graspable):
    geometry = scene_geometry(graspable)
    plotter = build_plotter(geometry, size=BIG)
    try:
        set_view(plotter, "top")
        image = np.asarray(plotter.screenshot(return_img=True))
        for gripper in "NSW":
            colour = palette.PRIMARY if gripper != "W" else palette.SECONDARY
            others = [palette.FIBER_A, palette.FIBER_B, NEUTRAL]
            assert _hits(image, _display_px(plotter, geometry.points_um[gripper]), colour, others)[
                0
            ]
    finally:
        plotter.close()


def test_the_scene_shows_the_plan_after_the_stage_move(graspable):
    geometry = scene_geometry(graspable)
    after = graspable.result.grasp["after_turn"]
    assert geometry.aligned
    np.testing.assert_allclose(geometry.points_um["N"], after["primary"][0], atol=1e-6)
    np.testing.assert_allclose(geometry.points_um["S"], after["primary"][1], atol=1e-6)
    np.testing.assert_allclose(geometry.points_um["W"], after["secondary"], atol=1e-6)
    # aligned: the primaries on a line parallel to y, the secondary on its -x (west) side
    n, s, w = (geometry.points_um[g] for g in "NSW")
    assert abs(n[0] - s[0]) < 0.5  # µm; the calibrated axis is not exactly vertical
    assert n[1] > s[1] and w[0] < n[0]


def test_overlays_draw_each_fibre_and_the_grasp_sections_in_their_colours(graspable):
    c1, c2 = draw_overlays(graspable, max_px=600)
    det = graspable.detection
    view = det.views[0]
    crop = view_crop(graspable, 0, max_px=600)
    # marks drawn over the skeleton: correspondence rings, grasp sections, the bond point
    P1 = graspable.calib.P["C1"]["N"]
    grasp = graspable.result.grasp
    covered = np.concatenate(
        [
            crop.to_overlay(c.m1_px[np.rint(np.linspace(0, len(c.m1_px) - 1, MARKS)).astype(int)])
            for c in det.correspondences
        ]
        + [crop.to_overlay(project(P1, graspable.result.bond_point_um))]
    )
    sections_px = graspable.grasp_params.l_grasp_um / graspable.calib.pixel_size_um() * crop.scale
    for fiber, colour in zip(view.bond.fibers_px, (palette.FIBER_A, palette.FIBER_B), strict=True):
        uv = crop.to_overlay(fiber[::3])
        clear = np.min(np.linalg.norm(uv[:, None] - covered[None], axis=2), axis=1) > 8
        for centres, radius in (
            ([view.bond.crossing_px], 25),  # where the other fibre's skeleton crosses
            (project(P1, np.vstack([grasp["primary"], grasp["secondary"]])), 0.6 * sections_px),
            (view.bond.end_points_px, 10),  # the end-point rings
        ):
            near = np.linalg.norm(uv[:, None] - crop.to_overlay(np.array(centres))[None], axis=2)
            clear &= near.min(axis=1) > radius
        drawn = [
            (np.abs(c1[v - 1 : v + 2, u - 1 : u + 2].astype(int) - colour).max(axis=2) <= 40).any()
            for u, v in uv[clear]
        ]
        assert len(drawn) >= 5
        assert np.mean(drawn) >= 0.9
    primary = np.array(palette.PRIMARY)
    assert (np.abs(c1.astype(int) - primary).max(axis=2) <= 10).sum() > 50  # sections drawn
    assert (np.abs(c2.astype(int) - primary).max(axis=2) <= 10).sum() > 50


class _Links(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.targets = []

    def handle_starttag(self, tag, attrs):
        self.targets += [v for k, v in attrs if k in ("href", "src")]


def test_the_sheet_has_a_row_per_bond_and_every_link_resolves(reviewed, results):
    out, index = reviewed
    text = index.read_text(encoding="utf-8")
    assert text.count("<tr>") == 1 + 2  # header and two bonds
    assert "graspable" in text and "end-points" in text
    links = _Links()
    links.feed(text)
    for target in links.targets:
        assert (out / target).is_file(), target
    page = (out / "bonds" / "b0001" / "index.html").read_text(encoding="utf-8")
    links = _Links()
    links.feed(page)
    assert "scene.html" in links.targets and "turntable.gif" in links.targets
    for target in links.targets:
        assert (out / "bonds" / "b0001" / target).resolve().is_file(), target


def test_a_second_review_renders_only_what_changed(reviewed, results, tmp_path):
    out = tmp_path / "review"
    shutil.copytree(reviewed[0], out)
    _, detect = results
    stamps = {p: p.stat().st_mtime_ns for p in (out / "bonds").glob("*/top.png")}
    config = ReviewConfig(width_px=SIZE[0], gif_frames=FRAMES, overlay_px=600)
    review_results(detect, out, config=config, workers=1)
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    # a changed result is rendered again
    changed = tmp_path / "detect"
    changed.mkdir()
    for path in detect.iterdir():
        (changed / path.name).write_bytes(path.read_bytes())
    doc = json.loads((changed / "b0001.json").read_text())
    doc["params"]["d_a_um"] = 450.0
    (changed / "b0001.json").write_text(json.dumps(doc))
    os.utime(out / "bonds" / "b0001" / "top.png", ns=(0, 0))
    review_results(changed, out, config=config, workers=1, dataset=results[0])
    assert (out / "bonds" / "b0001" / "top.png").stat().st_mtime_ns > 0


def test_decisions_are_appended_and_the_last_one_counts(tmp_path):
    path = tmp_path / "reviews.csv"
    append_decision(path, reviewer="ana", bond_id="b1", decision="flag", reason="dim end")
    append_decision(path, reviewer="ana", bond_id="b1", decision="reject", reason="bond grasped")
    append_decision(path, reviewer="bo", bond_id="b2", decision="accept", comment="fine")
    assert [d.decision for d in read_decisions(path)] == ["flag", "reject", "accept"]
    latest = latest_decisions(path)
    assert latest["b1"].decision == "reject" and latest["b1"].reason == "bond grasped"
    assert latest["b2"].reviewer == "bo"
    with pytest.raises(ValueError):
        append_decision(path, reviewer="ana", bond_id="b1", decision="maybe")
    path.write_text(path.read_text() + "2026-01-01,ana,b3,maybe,,\n")
    with pytest.raises(FormatError, match="line 5"):
        read_decisions(path)


def test_a_folder_without_results_is_one_clear_error(tmp_path, capsys):
    code = main(["review", str(tmp_path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    assert "no detection results here" in err[0] and str(tmp_path) in err[0]


def test_an_unreadable_image_is_a_row_with_its_error(results, tmp_path):
    dataset_dir, detect = results
    broken = tmp_path / "ds"
    broken.mkdir()
    for path in dataset_dir.rglob("*"):
        target = broken / path.relative_to(dataset_dir)
        if path.is_dir():
            target.mkdir(exist_ok=True)
        else:
            target.write_bytes(path.read_bytes())
    (broken / "b0002" / "c1.png").write_bytes(b"not a png")
    config = ReviewConfig(width_px=SIZE[0], gif_frames=0, overlay_px=300, interactive=False)
    index = review_results(detect, tmp_path / "out", config=config, workers=1, dataset=broken)
    text = index.read_text(encoding="utf-8")
    assert "error" in text and "c1.png" in text
    assert (tmp_path / "out" / "bonds" / "b0001" / "top.png").is_file()


def test_a_study_folder_is_reviewed_with_its_dataset_named(results, tmp_path, capsys):
    dataset, detect = results
    study = tmp_path / "study"
    (study / "results").mkdir(parents=True)
    for path in detect.glob("b*.json"):
        (study / "results" / path.name).write_bytes(path.read_bytes())
    (study / "summary.json").write_text('{"format": "fiberbond-study-summary/1"}')
    out = tmp_path / "out"
    code = main(["review", str(study), "--out", str(out), "--gif-frames", "0", "--no-interactive"])
    err = capsys.readouterr().err
    assert code == 1 and "--dataset" in err
    code = main(["review", str(study), "--out", str(out), "--dataset", str(dataset),
                 "--gif-frames", "0", "--no-interactive", "--width-px", "200"])  # fmt: skip
    assert code == 0 and "review sheet:" in capsys.readouterr().out
    assert (out / "bonds" / "b0001" / "top.png").is_file()
