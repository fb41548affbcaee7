"""Dot-grid detection on rendered grids with known true projections."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from recon.calibration.grid import (
    GRIPPER_LAYOUTS,
    TARGET_LAYOUT,
    DetectorConfig,
    GridLayout,
    _behind,
    detect_grid,
)
from recon.camera import project
from workbench.synth.calibration_scene import DotPattern, ImageStyle, render_image
from workbench.synth.clutter import Body, Lighting, SceneClutter, draw_jaw, draw_lighting
from workbench.synth.rig import random_rig

SCALE = 0.5
STYLE = ImageStyle(blur_px=0.6)


@pytest.fixture(scope="module")
def rig():
    return random_rig(np.random.default_rng(3), scale=SCALE)


def _pattern(rig, layout, yaw_deg, shift_um=(0.0, 0.0), tilt_deg=3.0):
    """A grid centred near the working point (plus shift), turned by yaw and slightly tilted."""
    yaw, tilt = np.deg2rad(yaw_deg), np.deg2rad(tilt_deg)
    ax = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    ay = np.array([-np.sin(yaw) * np.cos(tilt), np.cos(yaw) * np.cos(tilt), np.sin(tilt)])
    centre = rig.to_frame("N", np.array([[shift_um[0], shift_um[1], 300.0]]))[0]
    extent = layout.pitch_um * np.array([layout.n_x - 1, layout.n_y - 1]) / 2
    return DotPattern(layout, centre - extent @ np.stack([ax, ay]), np.stack([ax, ay]))


def _render(rig, patterns, seed=0, camera="C1"):
    rng = np.random.default_rng(seed)
    return render_image(rig.image_size, rig.P(camera, "N"), patterns, rng, style=STYLE)


@pytest.mark.parametrize("frame", ["N", "S", "W"])
@pytest.mark.parametrize("yaw_deg", [0.0, 37.0, 90.0, 200.0, 301.0])
def test_origin_and_orientation_of_every_layout_at_any_turn(rig, frame, yaw_deg):
    layout = GRIPPER_LAYOUTS[frame]
    pattern = _pattern(rig, layout, yaw_deg)
    got = detect_grid(_render(rig, [pattern], seed=int(yaw_deg)), layout)
    assert got.found, got.detail
    P = rig.P("C1", "N")
    true_dots = project(P, pattern.dots_um)
    # Each detected index must be the dot rendered there: the orientation is right.
    want = {tuple(ij): m for ij, m in zip(layout.index, true_dots, strict=True)}
    assert {tuple(ij) for ij in got.index} == set(want)
    pairs = zip(got.index, got.dots_px, strict=True)
    err = np.array([np.linalg.norm(m - want[tuple(ij)]) for ij, m in pairs])
    assert err.max() < 0.15
    origin_err = np.linalg.norm(got.origin_px - project(P, pattern.origin_um[None])[0])
    assert origin_err < 0.05
    assert got.fit_rms_px < 0.1


def test_sub_pixel_accuracy_over_many_sub_pixel_shifts(rig):
    # Shifts of a fraction of a pixel: errors stay far below a pixel and show no bias.
    layout = GRIPPER_LAYOUTS["N"]
    pixel_um = 6000.0 / rig.image_size[0]
    errors = []
    for k in range(8):
        pattern = _pattern(rig, layout, 15.0, shift_um=(k * pixel_um / 8, k * pixel_um / 5))
        got = detect_grid(_render(rig, [pattern], seed=k), layout)
        errors.append(got.origin_px - project(rig.P("C1", "N"), pattern.origin_um[None])[0])
    errors = np.array(errors)
    assert np.abs(errors).max() < 0.05
    assert np.linalg.norm(errors.mean(axis=0)) < 0.02


def test_mirrored_image_still_gives_the_origin(rig):
    layout = GRIPPER_LAYOUTS["W"]
    pattern = _pattern(rig, layout, 60.0)
    image = _render(rig, [pattern])
    got = detect_grid(image, layout)
    mirrored = detect_grid(np.ascontiguousarray(image[:, ::-1]), layout)
    assert got.found and mirrored.found
    width = image.shape[1]
    np.testing.assert_allclose(
        mirrored.origin_px, [width - 1 - got.origin_px[0], got.origin_px[1]], atol=1e-6
    )


def test_target_layout_is_found(rig):
    pattern = _pattern(rig, TARGET_LAYOUT, 123.0, tilt_deg=0.0)
    got = detect_grid(_render(rig, [pattern]), TARGET_LAYOUT)
    assert got.found and len(got.index) == 48


def test_wrong_layout_is_rejected(rig):
    pattern = _pattern(rig, GRIPPER_LAYOUTS["S"], 10.0)
    got = detect_grid(_render(rig, [pattern]), GRIPPER_LAYOUTS["W"])
    assert got.reason == "layout"
    assert np.all(np.isnan(got.origin_px))


def test_empty_image_is_rejected(rig):
    got = detect_grid(_render(rig, []), GRIPPER_LAYOUTS["N"])
    assert got.reason == "no-dots" and not got.found


@pytest.mark.parametrize("yaw_deg", [0.0, 90.0, 135.0])
def test_grid_partly_out_of_view_is_rejected(rig, yaw_deg):
    # Slide the grid across the right border: found while inside, rejected once a dot is cut
    # by the border or lies beyond it.
    layout = GRIPPER_LAYOUTS["N"]
    pixel_um = 6000.0 / rig.image_size[0]
    radius_px = layout.origin_diameter_um / 2 / pixel_um
    edge = rig.image_size[0] - 1
    outcomes = set()
    for shift in np.linspace(2000.0, 3800.0, 13):
        pattern = _pattern(rig, layout, yaw_deg, shift_um=(shift, 0.0))
        got = detect_grid(_render(rig, [pattern]), layout)
        u = project(rig.P("C1", "N"), pattern.dots_um)[:, 0]
        if u.max() < edge - radius_px - 3:
            assert got.found, got.detail
            outcomes.add("found")
        elif u.max() > edge - radius_px + 1 and u.min() < edge - radius_px - 3:
            assert got.reason == "out-of-view", got.detail
            outcomes.add("out-of-view")
    assert outcomes == {"found", "out-of-view"}


def test_two_grids_are_ambiguous(rig):
    layout = GRIPPER_LAYOUTS["S"]
    a = _pattern(rig, layout, 0.0, shift_um=(-1500.0, 0.0))
    b = _pattern(rig, layout, 30.0, shift_um=(1500.0, 0.0))
    got = detect_grid(_render(rig, [a, b]), layout)
    assert got.reason == "ambiguous"


def test_grid_without_origin_mark_is_rejected(rig):
    layout = GRIPPER_LAYOUTS["N"]
    unmarked = GridLayout(layout.n_x, layout.n_y, origin_diameter_um=layout.dot_diameter_um)
    got = detect_grid(_render(rig, [_pattern(rig, unmarked, 45.0)]), layout)
    assert got.reason == "no-origin"


# Grids among jaws and clutter, on small crops: the camera matrix is shifted so the crop's
# top-left pixel is `corner`, and only the crop is rendered.
CROP = (420, 420)


def _crop(rig, pattern, camera="C1"):
    """Camera matrix of a CROP-sized window centred on the pattern."""
    P = rig.P(camera, "N")
    centre = project(P, pattern.dots_um).mean(axis=0)
    corner = np.rint(centre - np.array(CROP) / 2)
    T = np.array([[1.0, 0.0, -corner[0]], [0.0, 1.0, -corner[1]], [0.0, 0.0, 1.0]])
    return T @ P


def _half_jaw(layout, level_dn=70.0):
    """A jaw behind the grid's columns i < n_x / 2, reaching out of view beyond i = 0."""
    x_edge = layout.pitch_um * (layout.n_x - 1) / 2
    return Body(
        normals=np.array([[1.0, 0.0]]),
        offsets=np.array([x_edge]),
        level_dn=level_dn,
        edge=15.0,
        waves=np.array([[2 * np.pi / 600.0, 0.0, 0.3, 0.1]]),
    )


def _check_against_truth(got, layout, P, pattern, *, hidden=0, dot_px=0.3):
    """Every dot found at its index (up to `hidden` hidden ones), the origin within 0.1 px."""
    assert got.found, got.detail
    want = {tuple(ij): m for ij, m in zip(layout.index, project(P, pattern.dots_um), strict=True)}
    assert {tuple(ij) for ij in got.index} <= set(want)
    assert len(got.index) + len(got.missing) == len(want) and len(got.missing) <= hidden
    err = [
        np.linalg.norm(m - want[tuple(ij)]) for ij, m in zip(got.index, got.dots_px, strict=True)
    ]
    assert max(err) < dot_px
    assert np.linalg.norm(got.origin_px - project(P, pattern.origin_um[None])[0]) < 0.1


@pytest.mark.parametrize("yaw_deg", [20.0, 160.0, 250.0])
def test_grid_half_on_a_bright_jaw_is_found_with_its_origin_and_axes(rig, yaw_deg):
    layout = GRIPPER_LAYOUTS["S"]
    pattern = replace(_pattern(rig, layout, yaw_deg), jaw=_half_jaw(layout))
    P = _crop(rig, pattern)
    # Dim dots: on the jaw they stand only 60-80 DN above their surround.
    style = replace(STYLE, peak_dn=150.0, read_noise_dn=2.0)
    image = render_image(CROP, P, [pattern], np.random.default_rng(7), style=style)
    on_jaw = project(P, pattern.dots_um[:1])[0].astype(int)
    assert image[on_jaw[1] - 12, on_jaw[0]] > 50  # the origin really lies on the jaw
    _check_against_truth(detect_grid(image, layout), layout, P, pattern)


def test_jaw_touching_the_border_does_not_put_the_grid_out_of_view(rig):
    layout = GRIPPER_LAYOUTS["N"]
    pattern = replace(_pattern(rig, layout, 75.0), jaw=_half_jaw(layout, level_dn=80.0))
    P = _crop(rig, pattern)
    image = render_image(CROP, P, [pattern], np.random.default_rng(8), style=STYLE)
    # The jaw runs out of the crop: bright pixels on the border, a huge blob cut by it.
    assert (image[:, 0] > 40).any() or (image[0, :] > 40).any() or (image[-1, :] > 40).any()
    got = detect_grid(image, layout)
    _check_against_truth(got, layout, P, pattern)


def _stamp(image, centre_px, mask_fn, level_dn=200.0, blur_px=0.6):
    """Add a blurred bright shape (mask_fn of offsets from centre) to a uint8 image."""
    vv, uu = np.mgrid[0 : image.shape[0], 0 : image.shape[1]].astype(float)
    shape = mask_fn(uu - centre_px[0], vv - centre_px[1]).astype(np.float32) * level_dn
    out = image.astype(np.float32) + cv2.GaussianBlur(shape, (0, 0), blur_px)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def _origin_sized(layout, pixel_um):
    return layout.origin_diameter_um / 2 / pixel_um


@pytest.mark.parametrize("shape", ["square", "ellipse", "peanut"])
def test_blob_of_the_origin_size_that_is_not_round_is_not_the_origin(rig, shape):
    layout = GRIPPER_LAYOUTS["W"]
    unmarked = GridLayout(layout.n_x, layout.n_y, origin_diameter_um=layout.dot_diameter_um)
    pattern = _pattern(rig, unmarked, 40.0)
    P = _crop(rig, pattern)
    image = render_image(CROP, P, [pattern], np.random.default_rng(9), style=STYLE)
    r = _origin_sized(layout, 6000.0 / rig.image_size[0])
    # Shapes with the origin mark's area, stamped over the unmarked origin dot.
    masks = {
        "square": lambda du, dv: (np.abs(du) <= r * 0.886) & (np.abs(dv) <= r * 0.886),
        "ellipse": lambda du, dv: (du / (1.41 * r)) ** 2 + (dv / (0.71 * r)) ** 2 <= 1,
        "peanut": lambda du, dv: (
            (np.hypot(du - 0.6 * r, dv) <= 0.72 * r) | (np.hypot(du + 0.6 * r, dv) <= 0.72 * r)
        ),
    }
    origin = project(P, pattern.origin_um[None])[0]
    image = _stamp(image, origin, masks[shape])
    got = detect_grid(image, layout)
    # Not taken for the mark: set aside for its shape, and the origin node reported empty; the
    # grid is still read from its left-out dot (1, 0) and extent, the origin from the lattice.
    near = [b for b in got.ignored if np.hypot(*(np.array(b.centre_px) - origin)) < 3]
    assert [b.reason for b in near] == ["shape"]
    _check_against_truth(got, layout, P, pattern, hidden=1)
    assert [tuple(ij) for ij in got.missing] == [(0, 0)]
    # The same shape beside a marked grid, on a lattice node: ignored, the grid found.
    marked = _pattern(rig, layout, 40.0)
    image = render_image(CROP, P, [marked], np.random.default_rng(9), style=STYLE)
    beside = project(P, marked.origin_um[None] + marked.layout.pitch_um * -marked.axes[1])[0]
    got = detect_grid(_stamp(image, beside, masks[shape]), layout)
    _check_against_truth(got, layout, P, marked)
    assert any(b.reason == "shape" for b in got.ignored)


@pytest.mark.parametrize("seed", [11, 12, 13, 14])
def test_grid_among_clutter_and_uneven_light_is_found(rig, seed):
    rng = np.random.default_rng(seed)
    frame = "NSW"[seed % 3]
    layout = GRIPPER_LAYOUTS[frame]
    pattern = replace(
        _pattern(rig, layout, rng.uniform(0, 360), shift_um=rng.uniform(-800, 800, 2)),
        jaw=draw_jaw(layout, rng),
    )
    style = ImageStyle(blur_px=1.0, read_noise_dn=4.0, gradient_dn=20.0, vignetting=0.3)
    light = draw_lighting(rng, rig.image_size, background_dn=5.0, gradient_dn=20.0, vignetting=0.3)
    clutter = SceneClutter(jaws=True, other_grippers=1, holder_edge=True, dust=15)
    P = rig.P("C1", "N")
    image = render_image(
        rig.image_size, P, [pattern], rng, style=style, clutter=clutter, lighting=light
    )
    # Dust may hide a dot or a few, or pull one off the homography of the others: they are
    # reported missing (a fifth of the layout at most), never misplaced.
    _check_against_truth(detect_grid(image, layout), layout, P, pattern, hidden=3, dot_px=0.5)


def _jaw_corner_under_origin(level_dn, edge_um):
    """A jaw whose corner lies under the origin mark (x <= 0 and y <= 0 in the grid plane)."""
    return Body(
        normals=np.array([[1.0, 0.0], [0.0, 1.0]]),
        offsets=np.zeros(2),
        level_dn=level_dn,
        edge=edge_um,
        waves=np.zeros((0, 4)),
    )


@pytest.mark.parametrize(("frame", "yaw_deg", "edge_um"), [("N", 20.0, 15.0), ("S", 160.0, 40.0)])
def test_origin_mark_on_a_jaw_corner_is_left_out_of_the_fit(rig, frame, yaw_deg, edge_um):
    # The mark straddles the jaw's edge ramp: its centroid is pulled 0.3-0.8 px (measured),
    # which a plain least-squares homography carries into the origin by 0.2-0.5 px.
    layout = GRIPPER_LAYOUTS[frame]
    pattern = replace(_pattern(rig, layout, yaw_deg), jaw=_jaw_corner_under_origin(75.0, edge_um))
    P = _crop(rig, pattern)
    style = replace(STYLE, blur_px=1.5, read_noise_dn=3.0)
    image = render_image(CROP, P, [pattern], np.random.default_rng(int(yaw_deg)), style=style)
    true_origin = project(P, pattern.origin_um[None])[0]
    got = detect_grid(image, layout)
    _check_against_truth(got, layout, P, pattern, hidden=1)
    assert [tuple(ij) for ij in got.missing] == [(0, 0)]
    assert any(b.reason == "off-lattice" for b in got.ignored)
    assert np.linalg.norm(got.origin_px - true_origin) < 0.06
    # Without the outlier test the same image gives a biased origin (0.10-0.11 px measured
    # with the surround that follows the corner's edges; 0.2-0.5 px with a square opening).
    plain = detect_grid(image, layout, config=DetectorConfig(outlier_sigma=np.inf))
    assert np.linalg.norm(plain.origin_px - true_origin) > 0.08


def _dark_speck(image, centre_px, radius_px):
    """An opaque speck of dust on the holder in front of the grid: a blurred dark disc."""
    vv, uu = np.mgrid[0 : image.shape[0], 0 : image.shape[1]].astype(float)
    disc = (np.hypot(uu - centre_px[0], vv - centre_px[1]) <= radius_px).astype(np.float32)
    gain = 1.0 - cv2.GaussianBlur(disc, (0, 0), 1.0)
    return np.clip(np.rint(image * gain), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("frame", ["N", "S", "W"])
def test_dust_on_the_origin_mark_still_gives_the_grid(rig, frame):
    # A speck over half the mark leaves a crescent of no dot's size or shape; the left-out dot
    # beside the empty origin node and the grid's extent still place the layout.
    layout = GRIPPER_LAYOUTS[frame]
    pattern = _pattern(rig, layout, 130.0)
    P = _crop(rig, pattern)
    image = render_image(CROP, P, [pattern], np.random.default_rng(5), style=STYLE)
    origin = project(P, pattern.origin_um[None])[0]
    radius_px = _origin_sized(layout, 6000.0 / rig.image_size[0])
    image = _dark_speck(image, origin + np.array([0.5, 0.3]) * radius_px, radius_px)
    got = detect_grid(image, layout)
    _check_against_truth(got, layout, P, pattern, hidden=1)
    assert [tuple(ij) for ij in got.missing] == [(0, 0)]


def test_origin_hidden_with_the_dot_that_tells_a_mirror_apart_is_rejected(rig):
    # On the 3-wide N grid the mirror image keeps (1, 0) left out; only the dot (2, 0), which
    # the mirror would put on the origin node, tells the two apart. Both hidden: no reading.
    layout = GRIPPER_LAYOUTS["N"]
    pattern = _pattern(rig, layout, 130.0)
    P = _crop(rig, pattern)
    image = render_image(CROP, P, [pattern], np.random.default_rng(5), style=STYLE)
    radius_px = _origin_sized(layout, 6000.0 / rig.image_size[0])
    dots = project(P, pattern.dots_um)
    for k in (0, [tuple(ij) for ij in layout.index].index((2, 0))):
        image = _dark_speck(image, dots[k], 1.3 * radius_px)
    got = detect_grid(image, layout)
    assert got.reason == "no-origin", got.detail
    # One more dot of the same grid hidden elsewhere instead keeps the reading unique.
    image = render_image(CROP, P, [pattern], np.random.default_rng(5), style=STYLE)
    for k in (0, [tuple(ij) for ij in layout.index].index((1, 3))):
        image = _dark_speck(image, dots[k], 1.3 * radius_px)
    _check_against_truth(detect_grid(image, layout), layout, P, pattern, hidden=2)


def test_many_hidden_dots_are_accepted_while_the_rest_determine_the_grid(rig):
    layout = TARGET_LAYOUT
    pattern = _pattern(rig, layout, 33.0, tilt_deg=0.0)
    image = _render(rig, [pattern])
    P = rig.P("C1", "N")
    dots = project(P, pattern.dots_um)
    radius_px = 1.3 * _origin_sized(GRIPPER_LAYOUTS["N"], 6000.0 / rig.image_size[0])
    index = [tuple(ij) for ij in layout.index]
    # Five scattered dots hidden (beyond max_missing_dots = 2).
    scattered = image
    for ij in [(3, 1), (5, 2), (2, 4), (6, 5), (4, 6)]:
        scattered = _dark_speck(scattered, dots[index.index(ij)], radius_px)
    _check_against_truth(detect_grid(scattered, layout), layout, P, pattern, hidden=5)
    # The whole last row hidden: the mark and the left-out dot still fix the reading, 41 dots
    # the fit; found, its origin as exact.
    row = image
    for i in range(7):
        row = _dark_speck(row, dots[index.index((i, 6))], radius_px)
    _check_against_truth(detect_grid(row, layout), layout, P, pattern, hidden=7)
    # The mark hidden as well: only the seen dots' extent could place the lattice, and they
    # no longer span it (the grid might as well reach one row further): rejected.
    assert detect_grid(_dark_speck(row, dots[0], radius_px), layout).reason == "no-origin"


def test_a_grid_needs_eight_dots_beyond_two_hidden(rig):
    # The S grid with its mark and 7 of its other 18 dots seen (a chain along its first two
    # rows): the reading is fixed by the mark, 8 dots give the homography as many residual
    # degrees of freedom as parameters; found. One dot fewer: rejected.
    layout = GRIPPER_LAYOUTS["S"]
    pattern = _pattern(rig, layout, 70.0)
    P = _crop(rig, pattern)
    image = render_image(CROP, P, [pattern], np.random.default_rng(6), style=STYLE)
    dots = project(P, pattern.dots_um)
    radius_px = 1.3 * _origin_sized(GRIPPER_LAYOUTS["S"], 6000.0 / rig.image_size[0])
    keep = {(0, 0), (0, 1), (1, 1), (2, 1), (2, 0), (3, 0), (4, 0), (4, 1)}
    for k, ij in enumerate(layout.index):
        if tuple(ij) not in keep:
            image = _dark_speck(image, dots[k], radius_px)
    got = detect_grid(image, layout)
    _check_against_truth(got, layout, P, pattern, hidden=11)
    assert {tuple(ij) for ij in got.index} == keep
    fewer = _dark_speck(image, dots[[tuple(ij) for ij in layout.index].index((4, 1))], radius_px)
    got = detect_grid(fewer, layout)
    assert got.reason == "layout", got.detail


def _glint_strip(y_um, half_width_um=8.0, level_dn=60.0):
    """A thin bright line behind the grid along its x axis at y_um (a jaw's rim, a glint)."""
    return Body(
        normals=np.array([[0.0, 1.0], [0.0, -1.0]]),
        offsets=np.array([y_um + half_width_um, -(y_um - half_width_um)]),
        level_dn=level_dn,
        edge=half_width_um,
        waves=np.zeros((0, 4)),
    )


@pytest.mark.parametrize(("frame", "row", "offset_um"), [("S", 2, 0.0), ("W", 4, 14.0)])
def test_row_of_dots_on_a_glint_line_is_found_with_true_centres(rig, frame, row, offset_um):
    # A thin bright line behind a row of dots, through their centres or near their edge: a
    # square surround removes it with the dots, so the row fused with it into one long blob
    # and the grid was rejected (the harsh_7303/7304 bench failures).
    layout = GRIPPER_LAYOUTS[frame]
    y_um = row * layout.pitch_um + offset_um
    pattern = replace(_pattern(rig, layout, 25.0), jaw=_glint_strip(y_um))
    P = _crop(rig, pattern)
    style = replace(STYLE, blur_px=1.0, read_noise_dn=2.0)
    image = render_image(CROP, P, [pattern], np.random.default_rng(4), style=style)
    index = [tuple(ij) for ij in layout.index]
    dots = project(P, pattern.dots_um)
    between = (dots[index.index((2, row))] + dots[index.index((3, row))]) / 2
    between += project(P, (pattern.origin_um + offset_um * pattern.axes[1])[None])[0]
    between -= project(P, pattern.origin_um[None])[0]
    u, v = np.rint(between).astype(int)
    assert image[v - 1 : v + 2, u - 1 : u + 2].mean() > 20  # the line is there, over threshold
    got = detect_grid(image, layout)
    _check_against_truth(got, layout, P, pattern, dot_px=0.15)


def test_surround_follows_a_glint_line_and_keeps_the_square_opening_elsewhere(rig):
    # The S grid on 20 DN of stray light with 3 DN of read noise and a glint line through its
    # row j = 2. Behind the row's dots the surround is the line's level, as between them;
    # away from the line it is the square opening itself, pixel for pixel: the maximum over
    # directions of segment minima rides 0.4 sigma above it on the noise there, which
    # shifted harsh sequences' grid origins (taken everywhere, it left 3 % of the pixels
    # equal).
    layout = GRIPPER_LAYOUTS["S"]
    y_um = 2 * layout.pitch_um
    pattern = replace(_pattern(rig, layout, 25.0), jaw=_glint_strip(y_um))
    P = _crop(rig, pattern)
    style = replace(STYLE, blur_px=1.0, read_noise_dn=3.0)
    image = render_image(
        CROP, P, [pattern], np.random.default_rng(4), style=style, lighting=Lighting(20.0)
    ).astype(np.float32)
    median = cv2.medianBlur(np.clip(np.rint(image), 0, 255).astype(np.uint8), 5)
    side = 41
    square = cv2.getStructuringElement(cv2.MORPH_RECT, (side, side))
    opened = cv2.morphologyEx(median, cv2.MORPH_OPEN, square).astype(np.float32)
    behind = _behind(image, median, opened, side)
    # Each pixel's place on the grid's plane (µm from the origin along the grid's axes).
    plane = (
        P @ np.c_[np.r_[pattern.axes[0], 0], np.r_[pattern.axes[1], 0], np.r_[pattern.origin_um, 1]]
    )
    v, u = np.mgrid[0 : CROP[1], 0 : CROP[0]]
    q = np.c_[u.ravel(), v.ravel(), np.ones(u.size)] @ np.linalg.inv(plane).T
    x_um, y = (q[:, :2] / q[:, 2:]).T.reshape(2, *u.shape)
    off = np.abs(y - y_um) > 30
    assert np.mean(behind[off] == opened[off]) > 0.999
    dots = project(P, pattern.dots_um)
    near = np.min(np.hypot(u[..., None] - dots[:, 0], v[..., None] - dots[:, 1]), axis=-1)
    on_row = (np.abs(y - y_um) < 3) & (x_um > 0) & (x_um < (layout.n_x - 1) * layout.pitch_um)
    line = np.median(median[on_row & (near > 20)] - opened[on_row & (near > 20)])
    assert line > 15  # the line stands clear of the opening
    assert np.median(behind[on_row & (near < 3)] - opened[on_row & (near < 3)]) > 0.6 * line


@pytest.mark.parametrize("hide_origin", [False, True])
def test_origin_standard_error_matches_the_scatter_of_refits(hide_origin):
    # Dots of the S layout under a perspective homography, 0.1 px of noise per axis: the
    # predicted standard error of the origin matches the spread of the fitted origins over
    # 400 noise draws, and grows when the origin's own dot is left out (extrapolated).
    from recon.calibration.grid import _homography, _origin_sigma

    layout = GRIPPER_LAYOUTS["S"]
    H = np.array([[0.38, -0.07, 900.0], [0.05, 0.41, 700.0], [2e-5, -1e-5, 1.0]])
    index = layout.index[1:] if hide_origin else layout.index
    q = np.c_[index * layout.pitch_um, np.ones(len(index))] @ H.T
    true = q[:, :2] / q[:, 2:]
    rng = np.random.default_rng(4)
    origins, predicted = [], []
    for _ in range(400):
        found = true + rng.normal(0, 0.1, true.shape)
        Hf = _homography(index * layout.pitch_um, found)
        assert Hf is not None
        origin = Hf @ np.array([0.0, 0.0, 1.0])
        origins.append(origin[:2] / origin[2])
        predicted.append(_origin_sigma(Hf, index, found, layout.pitch_um, 0.01))
    spread = np.sqrt(np.mean(np.var(np.array(origins), axis=0)))
    assert np.mean(predicted) == pytest.approx(spread, rel=0.15)
    assert (0.05 if hide_origin else 0.03) < spread < (0.12 if hide_origin else 0.07)
