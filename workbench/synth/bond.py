"""Synthetic fibre bonds in the stage frame: curly ribbons, draped crossings, dust, and truth.

All geometry is in µm in the stage frame of `workbench.synth.rig` (origin where the rotary axis
meets the sample plane, z up). Fibres are flat ribbons lying on the plane z = 0; the fibre on top
rises smoothly onto the one below near their contact. A centerline is the 3D mid-thickness
centre line, sampled about 2.5 µm apart end to end.

The bond point of the truth is the point midway between the centerlines of A and B at their
closest approach (in 3D); at a crossing that is over the crossing, halfway between the two
mid-thickness lines.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import KDTree

from grasp.plan import reference_graspable
from recon.camera import pixel_size_um, project
from recon.io.truth import FiberTruth, Truth
from recon.polyline import closest_approach
from workbench.synth.rig import SyntheticRig

CASES = ("legal", "t-junction", "separate", "triple", "border")
DEFAULT_MIX = {"legal": 0.7, "t-junction": 0.1, "separate": 0.1, "triple": 0.1}
SAMPLE_STEP_UM = 2.5
_MAX_TRIES = 400
END_GAP_UM = 10.0
"""Least dark gap between a legal bond's free end and the other fibre's edge, µm: over twice
the optical blur, so the end shows as an end."""


@dataclass(frozen=True)
class SynthConfig:
    """Ranges the synthetic bonds are drawn from."""

    length_min_um: float = 1000.0
    """Shortest fibre, µm."""
    length_max_um: float = 4000.0
    """Longest fibre, µm."""
    width_min_um: float = 20.0
    """Narrowest fibre, µm."""
    width_max_um: float = 40.0
    """Widest fibre, µm."""
    thickness_min_um: float = 4.0
    """Thinnest (collapsed) fibre, µm."""
    thickness_max_um: float = 12.0
    """Thickest fibre, µm."""
    curl_rms_per_mm: float = 0.8
    """Typical RMS curvature of a fibre's curl, 1/mm (drawn per fibre between 0.3x and 1.5x)."""
    curl_length_um: float = 250.0
    """Correlation length of the curvature along the fibre, µm."""
    kink_probability: float = 0.2
    """Chance that a fibre has one kink (a sharp 20-50 degree turn)."""
    min_crossing_deg: float = 35.0
    """Smallest angle between two crossing fibres, degrees (drawn uniformly up to 90)."""
    junction_min_deg: float | None = None
    """Smallest angle at which a T-junction's fibre or a triple's third fibre meets A, degrees
    (None: ``min_crossing_deg`` + 10); drawn uniformly up to 90."""
    min_arm_um: float = 100.0
    """Least reach of a free end beyond the other fibre's edge, µm."""
    fiber_gap_um: float = 50.0
    """Least clearance between fibres away from their contacts, µm."""
    separate_gap_um: float = 100.0
    """Least clearance between the two fibres of a 'separate' bond, µm."""
    drape_min_um: float = 40.0
    """Shortest run over which the top fibre rises onto the bottom one, µm."""
    drape_max_um: float = 100.0
    """Longest such run, µm."""
    field_margin_um: float = 150.0
    """Least distance between the bond and the image border, µm (except case 'border')."""
    dust_max_count: int = 30
    """Most dust specks per bond (at least 5)."""
    dust_max_um: float = 150.0
    """Largest dust speck diameter, µm (61 px at full resolution, below D = 100 px)."""
    dust_clearance_um: float = 60.0
    """Least distance between a dust speck and a fibre edge, µm."""
    # Imaging degradations (docs/benchmarks.md, "Imaging robustness"); the defaults are a
    # clean, evenly lit field.
    fiber_brightness: float = 1.0
    """Factor on every fibre's brightness: thin or weakly birefringent fibres, short exposure."""
    blur_min_um: float = 2.5
    """Least Gaussian optical blur (sigma on the sample plane), µm."""
    blur_max_um: float = 4.4
    """Most optical blur, µm: defocus, a sheet thicker than the depth of field."""
    read_noise_min_dn: float = 1.0
    """Least sensor read noise (standard deviation), DN."""
    read_noise_max_dn: float = 2.0
    """Most read noise, DN: a high gain, a cheaper or warmer sensor."""
    vignetting: float = 0.0
    """Share of the light lost at the image corners, falling off as r^2: the objective's edge."""
    corner_background_dn: float = 0.0
    """Background added at the corners, rising as r^2: crossed polarizers leak off-axis light."""
    gradient_dn: float = 0.0
    """Background ramp across the image width in a random direction, DN: one-sided lighting."""
    hot_pixel_fraction: float = 0.0
    """Share of pixels stuck bright (30-255 DN) in each image: sensor defects, no dark frame."""
    saturated_spots: int = 0
    """Clusters of 1-9 saturated pixels per image, half on fibres: glints, shiny debris."""

    def __post_init__(self) -> None:
        for low, high in (
            ("length_min_um", "length_max_um"),
            ("width_min_um", "width_max_um"),
            ("thickness_min_um", "thickness_max_um"),
            ("drape_min_um", "drape_max_um"),
        ):
            if not 0 < getattr(self, low) <= getattr(self, high):
                raise ValueError(f"SynthConfig: need 0 < {low} <= {high}")
        if not 0 < self.min_crossing_deg < 90:
            raise ValueError("SynthConfig: min_crossing_deg must be between 0 and 90")
        if self.junction_min_deg is not None and not 0 < self.junction_min_deg < 90:
            raise ValueError("SynthConfig: junction_min_deg must be between 0 and 90")
        if not 0 <= self.kink_probability <= 1:
            raise ValueError("SynthConfig: kink_probability must be between 0 and 1")
        if not 0 <= self.blur_min_um <= self.blur_max_um:
            raise ValueError("SynthConfig: need 0 <= blur_min_um <= blur_max_um")
        if not 0 <= self.read_noise_min_dn <= self.read_noise_max_dn:
            raise ValueError("SynthConfig: need 0 <= read_noise_min_dn <= read_noise_max_dn")
        if not 0 <= self.vignetting < 1:
            raise ValueError("SynthConfig: vignetting must be in [0, 1)")
        if not 0 <= self.hot_pixel_fraction <= 0.01:
            raise ValueError("SynthConfig: hot_pixel_fraction must be in [0, 0.01]")
        for key in ("fiber_brightness", "corner_background_dn", "gradient_dn", "saturated_spots"):
            if getattr(self, key) < 0:
                raise ValueError(f"SynthConfig: {key} must not be negative")


@dataclass(frozen=True)
class SyntheticFiber:
    """One fibre: a flat ribbon of ``width_um`` whose mid-thickness line is ``centerline_um``."""

    name: str
    centerline_um: np.ndarray  # (N, 3) stage frame µm, about 2.5 µm apart
    width_um: float
    thickness_um: float
    brightness_dn: float  # I0, brightest grey level (fibre at 45 degrees to the polarizer)
    floor: float  # b: fraction of I0 left where the fibre is parallel to the polarizer
    texture: np.ndarray  # (N,) smooth brightness factor along the fibre, about 1


@dataclass(frozen=True)
class Speck:
    """A dust speck on the sample plane."""

    outline_um: np.ndarray  # (K, 2) stage-frame xy polygon on z = 0
    brightness_dn: float


@dataclass(frozen=True)
class Look:
    """How the platform images a bond: optics, illumination and sensor."""

    blur_sigma_um: float  # Gaussian optical blur on the sample plane
    background_dn: np.ndarray  # (2, 4, 5) coarse dark background per camera (C1, C2)
    gain_e_per_dn: float  # sensor gain, for shot noise
    read_noise_dn: float  # sensor read noise (standard deviation)
    transmission: float  # fraction of the light from below that passes through a fibre
    polarizer_rad: float  # polarizer axis in the stage plane at stage angle 0, from +x
    vignetting: float = 0.0  # share of the light lost at the image corners (r^2 fall-off)
    corner_background_dn: float = 0.0  # background added at the corners (r^2 rise)
    gradient_dn: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) DN per width, u v
    hot_pixel_fraction: float = 0.0  # share of pixels stuck bright in each image
    saturated_spots: int = 0  # saturated pixel clusters per image


@dataclass(frozen=True)
class SyntheticBond:
    """A synthetic bond: fibres from bottom to top, dust and imaging, in the stage frame."""

    case: str
    fibers: tuple[SyntheticFiber, ...]  # drawing order, bottom first
    top: str  # the upper of A and B
    specks: tuple[Speck, ...]
    look: Look
    alpha_rad: float = 0.0  # stage turn this geometry is at (counter-clockwise seen from above)

    def fiber(self, name: str) -> SyntheticFiber:
        """Return the fibre called ``name``."""
        for f in self.fibers:
            if f.name == name:
                return f
        raise KeyError(name)


def make_bond(
    rng: np.random.Generator,
    rig: SyntheticRig,
    case: str,
    *,
    config: SynthConfig | None = None,
) -> SyntheticBond:
    """Draw a bond of ``case`` that the rig sees whole (case 'border': off one image edge).

    Parameters
    ----------
    rng : the bond's own generator (all its randomness comes from it).
    rig : the platform; the bond is placed in view of both cameras with margin.
    case : one of `CASES`.
    config : the drawing ranges (default `SynthConfig()`).
    """
    if case not in CASES:
        raise ValueError(f"unknown case {case!r}; expected one of {CASES}")
    cfg = SynthConfig() if config is None else config
    px_um = pixel_size_um(rig.P_stage["C1"], np.zeros(3))
    for _ in range(_MAX_TRIES):
        lines = _CASE_BUILDERS[case](rng, cfg)
        if lines is None:
            continue
        placed = _place_in_view(rng, rig, lines, case, cfg, px_um)
        if placed is None:
            continue
        fibers = tuple(_finish_fiber(rng, f, cfg) for f in placed.fibers)
        specks = _dust(rng, rig, fibers, cfg, px_um)
        return SyntheticBond(
            case=case,
            fibers=fibers,
            top=placed.top,
            specks=specks,
            look=_look(rng, cfg),
        )
    raise RuntimeError(f"could not draw a {case!r} bond in {_MAX_TRIES} tries; check SynthConfig")


def rotate_bond(bond: SyntheticBond, alpha_rad: float) -> SyntheticBond:
    """Turn the bond with the rotary stage by ``alpha_rad`` about the stage z axis.

    Counter-clockwise seen from above; fibres and dust turn, the polarizer and cameras do not.
    """
    c, s = np.cos(alpha_rad), np.sin(alpha_rad)
    R = np.array([[c, -s], [s, c]])

    def turn(points: np.ndarray) -> np.ndarray:
        out = points.copy()
        out[:, :2] = points[:, :2] @ R.T
        return out

    return dataclasses.replace(
        bond,
        fibers=tuple(
            dataclasses.replace(f, centerline_um=turn(f.centerline_um)) for f in bond.fibers
        ),
        specks=tuple(dataclasses.replace(sp, outline_um=sp.outline_um @ R.T) for sp in bond.specks),
        alpha_rad=bond.alpha_rad + alpha_rad,
    )


def bond_truth(bond: SyntheticBond, rig: SyntheticRig, *, frame: str = "N") -> Truth:
    """Return the bond's ground truth in ``frame``.

    ``legal`` is true for case 'legal' while every fibre lies wholly inside both images.
    ``graspable`` is the reference grasp search (Table I) on the true centrelines in ``frame``
    for a legal bond, and None (not computed) for an illegal one, which never reaches the
    search.
    """
    a = bond.fiber("A").centerline_um
    b = bond.fiber("B").centerline_um
    bond_point = rig.to_frame(frame, closest_approach(a, b)[0][None])[0]
    in_view = all(outside_px(rig, _outline(f)) < 0 for f in bond.fibers)
    fibers = {
        f.name: FiberTruth(rig.to_frame(frame, f.centerline_um), float(f.width_um))
        for f in sorted(bond.fibers, key=lambda f: f.name)
    }
    legal = bond.case == "legal" and in_view
    graspable = None
    if legal:
        graspable = reference_graspable(
            fibers["A"].centerline_um, fibers["B"].centerline_um, bond_point
        )
    return Truth(
        frame=frame,
        fibers=fibers,
        top=bond.top,
        bond_point_um=bond_point,
        legal=legal,
        graspable=graspable,
        case=bond.case,
        extra={"alpha_rad": float(bond.alpha_rad)} if bond.alpha_rad else {},
    )


def outside_px(rig: SyntheticRig, points_um: np.ndarray, *, in_both: bool = False) -> float:
    """How far the farthest stage point falls outside an image, px (negative: inside).

    The larger of the two cameras' figures, or with ``in_both`` the smaller (how far the
    points reach outside both images).
    """
    width, height = rig.image_size
    per_camera = []
    for P in rig.P_stage.values():
        m = project(P, points_um)
        beyond = np.maximum.reduce(
            [-m[:, 0], m[:, 0] - (width - 1), -m[:, 1], m[:, 1] - (height - 1)]
        )
        per_camera.append(float(beyond.max()))
    return min(per_camera) if in_both else max(per_camera)


# --- fibre shapes ---------------------------------------------------------------------------


@dataclass(frozen=True)
class _Line:
    """A fibre during construction: xy polyline (stage frame) and its physical sizes."""

    name: str
    xy: np.ndarray  # (N, 2) µm
    width_um: float
    thickness_um: float


@dataclass(frozen=True)
class _Layout:
    fibers: tuple[_Line3D, ...]
    top: str


@dataclass(frozen=True)
class _Line3D:
    name: str
    xyz: np.ndarray  # (N, 3) µm
    width_um: float
    thickness_um: float


def _curly(rng: np.random.Generator, cfg: SynthConfig, name: str) -> _Line:
    """A curly ribbon from the origin heading +x: a low-pass random walk of the heading."""
    length = rng.uniform(cfg.length_min_um, cfg.length_max_um)
    width = rng.uniform(cfg.width_min_um, cfg.width_max_um)
    n = int(np.ceil(length / SAMPLE_STEP_UM)) + 1
    ds = length / (n - 1)
    s = np.arange(n) * ds
    kappa = gaussian_filter1d(rng.standard_normal(n), cfg.curl_length_um / ds, mode="reflect")
    kappa *= cfg.curl_rms_per_mm * rng.uniform(0.3, 1.5) / 1000.0 / max(kappa.std(), 1e-12)
    kappa += rng.normal(0.0, 0.3) / 1000.0
    # The tightest bend keeps the ribbon's inner edge from folding over itself.
    kappa_max = 1.0 / (width / 2 + 10.0)
    if rng.random() < cfg.kink_probability:
        turn = np.deg2rad(rng.uniform(20.0, 50.0)) * rng.choice([-1.0, 1.0])
        sigma = abs(turn) / (np.sqrt(2 * np.pi) * kappa_max * 0.9)
        at = rng.uniform(0.1, 0.9) * length
        kappa += turn * np.exp(-0.5 * ((s - at) / sigma) ** 2) / (np.sqrt(2 * np.pi) * sigma)
    kappa = np.clip(kappa, -kappa_max, kappa_max)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    steps = np.c_[np.cos(heading), np.sin(heading)] * ds
    xy = np.vstack([[0.0, 0.0], np.cumsum(0.5 * (steps[1:] + steps[:-1]), axis=0)])
    thickness = rng.uniform(cfg.thickness_min_um, cfg.thickness_max_um)
    return _Line(name, xy, width, thickness)


def _heading(xy: np.ndarray, i: int) -> float:
    j0, j1 = max(i - 2, 0), min(i + 2, len(xy) - 1)
    d = xy[j1] - xy[j0]
    return float(np.arctan2(d[1], d[0]))


def _pose(line: _Line, i: int, at: np.ndarray, heading: float) -> _Line:
    """Move ``line`` rigidly so that its point ``i`` is at ``at`` with tangent ``heading``."""
    turn = heading - _heading(line.xy, i)
    c, s = np.cos(turn), np.sin(turn)
    xy = (line.xy - line.xy[i]) @ np.array([[c, -s], [s, c]]).T + at
    return dataclasses.replace(line, xy=xy)


def _arm_index(rng: np.random.Generator, line: _Line, reach_um: float) -> int | None:
    """A random index leaving at least ``reach_um`` of fibre on both sides, or None.

    Drawn from Beta(2, 2) over the allowed stretch: mostly central, sometimes near an end.
    """
    n = len(line.xy)
    ds = _step(line.xy)
    lo = int(np.ceil(reach_um / ds))
    if n - 1 - lo <= lo:
        return None
    return lo + round(float(rng.beta(2.0, 2.0)) * (n - 1 - 2 * lo))


def _step(xy: np.ndarray) -> float:
    return float(np.linalg.norm(xy[1] - xy[0]))


def _contact_runs(a: _Line, b: _Line, clearance_um: float) -> int:
    """Number of separate stretches of ``a`` that come within ``clearance_um`` of ``b``."""
    near = KDTree(b.xy).query(a.xy)[0] < clearance_um
    return int(np.count_nonzero(np.diff(near.astype(np.int8)) == 1) + near[0])


def _crossings(a: _Line, b: _Line, clearance_um: float) -> int:
    """How often the centreline of ``a`` passes from one side of ``b``'s to the other.

    Counted on the points of ``a`` within ``clearance_um`` of ``b`` (the side of a point is
    that of the cross product with ``b``'s tangent at its nearest point), so two fibres that
    cross, run side by side and cross back count two even when they never part further.
    """
    distance, j = KDTree(b.xy).query(a.xy)
    tangent = np.gradient(b.xy, axis=0)[j]
    offset = a.xy - b.xy[j]
    side = np.sign(tangent[:, 0] * offset[:, 1] - tangent[:, 1] * offset[:, 0])
    near = distance < clearance_um
    flips = (side[1:] != side[:-1]) & (side[1:] != 0) & near[1:] & near[:-1]
    return int(np.count_nonzero(flips))


def _ends_clear(a: _Line, b: _Line, gap_um: float) -> bool:
    """True when both ends of ``a`` lie at least ``gap_um`` outside the edge of ``b``.

    A fibre curling back along the other one can bring its free end under it although its
    arm is long enough by arc length; then the image shows three ends and the bond is no
    legal crossing (the paper's four end points).
    """
    distance = KDTree(b.xy).query(a.xy[[0, -1]])[0]
    return bool(np.all(distance >= (a.width_um + b.width_um) / 2 + gap_um))


def _self_contact(line: _Line, gap_um: float) -> bool:
    """True where a fibre comes back within one width plus ``gap_um`` of itself."""
    r = line.width_um + gap_um
    pairs = KDTree(line.xy).query_pairs(r, output_type="ndarray")
    if len(pairs) == 0:
        return False
    return bool(np.any(np.abs(pairs[:, 0] - pairs[:, 1]) * _step(line.xy) > 2.2 * r))


def _apart(lines: list[_Line], cfg: SynthConfig) -> bool:
    return not any(_self_contact(line, cfg.fiber_gap_um) for line in lines)


def _crossing_pair(rng: np.random.Generator, cfg: SynthConfig) -> tuple[_Line, _Line, float] | None:
    """A and B crossing once at the origin at a random angle; None if this draw fails."""
    a, b = _curly(rng, cfg, "A"), _curly(rng, cfg, "B")
    phi = np.deg2rad(rng.uniform(cfg.min_crossing_deg, 180.0 - cfg.min_crossing_deg))
    ia = _arm_index(rng, a, cfg.min_arm_um + b.width_um / (2 * np.sin(phi)))
    ib = _arm_index(rng, b, cfg.min_arm_um + a.width_um / (2 * np.sin(phi)))
    if ia is None or ib is None:
        return None
    heading = rng.uniform(0, 2 * np.pi)
    a = _pose(a, ia, np.zeros(2), heading)
    b = _pose(b, ib, np.zeros(2), heading + phi)
    clearance = (a.width_um + b.width_um) / 2 + cfg.fiber_gap_um
    if _contact_runs(a, b, clearance) != 1 or _contact_runs(b, a, clearance) != 1:
        return None
    # One crossing and four visible free ends: at shallow angles curled fibres can otherwise
    # cross twice within one contact, or tuck an end under the other fibre.
    if _crossings(a, b, clearance) != 1 or _crossings(b, a, clearance) != 1:
        return None
    if not (_ends_clear(a, b, END_GAP_UM) and _ends_clear(b, a, END_GAP_UM)):
        return None
    if not _apart([a, b], cfg):
        return None
    return a, b, phi


def _junction_angle(rng: np.random.Generator, cfg: SynthConfig) -> float:
    """Heading of a T-junction's or a third fibre against A, rad (acute part >= the least)."""
    least = cfg.min_crossing_deg + 10 if cfg.junction_min_deg is None else cfg.junction_min_deg
    return float(np.deg2rad(rng.uniform(least, 180.0 - least)))


def _build_legal(rng: np.random.Generator, cfg: SynthConfig) -> _Layout | None:
    pair = _crossing_pair(rng, cfg)
    if pair is None:
        return None
    a, b, _ = pair
    order = [a, b] if rng.random() < 0.5 else [b, a]
    return _Layout(_drape(rng, order, cfg), top=order[-1].name)


def _build_t_junction(rng: np.random.Generator, cfg: SynthConfig) -> _Layout | None:
    """B ends lying on A: three free ends."""
    a, b = _curly(rng, cfg, "A"), _curly(rng, cfg, "B")
    phi = _junction_angle(rng, cfg)
    ia = _arm_index(rng, a, cfg.min_arm_um + b.width_um / (2 * np.sin(phi)))
    if ia is None:
        return None
    heading = rng.uniform(0, 2 * np.pi)
    a = _pose(a, ia, np.zeros(2), heading)
    normal = np.array([-np.sin(heading), np.cos(heading)])
    b = _pose(b, 0, normal * rng.uniform(-0.15, 0.25) * a.width_um, heading + phi)
    clearance = (a.width_um + b.width_um) / 2 + cfg.fiber_gap_um
    if _contact_runs(a, b, clearance) != 1 or _contact_runs(b, a, clearance) != 1:
        return None
    if not _apart([a, b], cfg):
        return None
    return _Layout(_drape(rng, [a, b], cfg), top="B")


def _build_separate(rng: np.random.Generator, cfg: SynthConfig) -> _Layout | None:
    """Two fibres that do not touch, at least `separate_gap_um` apart."""
    a, b = _curly(rng, cfg, "A"), _curly(rng, cfg, "B")
    a = _pose(a, len(a.xy) // 2, np.zeros(2), rng.uniform(0, 2 * np.pi))
    offset = rng.uniform(200.0, 1500.0) * np.array(
        [np.cos(t := rng.uniform(0, 2 * np.pi)), np.sin(t)]
    )
    b = _pose(b, len(b.xy) // 2, offset, rng.uniform(0, 2 * np.pi))
    gap = KDTree(b.xy).query(a.xy)[0].min() - (a.width_um + b.width_um) / 2
    if gap < cfg.separate_gap_um or not _apart([a, b], cfg):
        return None
    return _Layout(_drape(rng, [a, b], cfg), top="B")


def _build_triple(rng: np.random.Generator, cfg: SynthConfig) -> _Layout | None:
    """A and B crossing, and C crossing A away from that crossing (and maybe B too)."""
    pair = _crossing_pair(rng, cfg)
    if pair is None:
        return None
    a, b, _ = pair
    c = _curly(rng, cfg, "C")
    ds = _step(a.xy)
    crossing = int(np.argmin(np.linalg.norm(a.xy, axis=1)))
    away = int(np.ceil(rng.uniform(250.0, 700.0) / ds)) * rng.choice([-1, 1])
    ja = crossing + away
    if not (0 < ja < len(a.xy) - 1):
        return None
    phi = _junction_angle(rng, cfg)
    ic = _arm_index(rng, c, cfg.min_arm_um + a.width_um / (2 * np.sin(phi)))
    if ic is None:
        return None
    c = _pose(c, ic, a.xy[ja], _heading(a.xy, ja) + phi)
    clearance = (a.width_um + c.width_um) / 2 + cfg.fiber_gap_um
    if _contact_runs(c, a, clearance) != 1 or _contact_runs(a, c, clearance) != 1:
        return None
    clearance_b = (b.width_um + c.width_um) / 2 + cfg.fiber_gap_um
    if _contact_runs(c, b, clearance_b) > 1 or np.linalg.norm(c.xy, axis=1).min() < 150.0:
        return None
    if not _apart([c], cfg):
        return None
    order = [a, b] if rng.random() < 0.5 else [b, a]
    top = order[-1].name
    order = [*order, c] if rng.random() < 0.5 else [c, *order]
    return _Layout(_drape(rng, order, cfg), top=top)


_CASE_BUILDERS = {
    "legal": _build_legal,
    "t-junction": _build_t_junction,
    "separate": _build_separate,
    "triple": _build_triple,
    "border": _build_legal,
}


def _drape(rng: np.random.Generator, order: list[_Line], cfg: SynthConfig) -> tuple[_Line3D, ...]:
    """Lay the fibres on z = 0 bottom first, each rising smoothly onto the ones below it.

    Over a lower fibre the upper one rests on its top surface; within ``ramp`` of that fibre's
    edge it comes down along a smoothstep to the plane (or to another fibre below).
    """
    ramp = rng.uniform(cfg.drape_min_um, cfg.drape_max_um)
    done: list[tuple[_Line3D, KDTree, np.ndarray]] = []
    out = []
    for line in order:
        base = np.zeros(len(line.xy))
        for lower, tree, surface in done:
            d, j = tree.query(line.xy)
            x = np.clip((lower.width_um / 2 + ramp - d) / ramp, 0.0, 1.0)
            base = np.maximum(base, surface[j] * x * x * (3 - 2 * x))
        z = base + line.thickness_um / 2
        fiber = _Line3D(line.name, np.c_[line.xy, z], line.width_um, line.thickness_um)
        done.append((fiber, KDTree(line.xy), z + line.thickness_um / 2))
        out.append(fiber)
    return tuple(out)


def _outline(fiber: SyntheticFiber | _Line3D) -> np.ndarray:
    """Both edges of the ribbon, (2N, 3) stage µm."""
    xyz = fiber.centerline_um if isinstance(fiber, SyntheticFiber) else fiber.xyz
    t = np.gradient(xyz[:, :2], axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    n = np.c_[-t[:, 1], t[:, 0], np.zeros(len(t))] * fiber.width_um / 2
    return np.vstack([xyz + n, xyz - n])


def _place_in_view(
    rng: np.random.Generator,
    rig: SyntheticRig,
    layout: _Layout,
    case: str,
    cfg: SynthConfig,
    px_um: float,
) -> _Layout | None:
    """Centre the bond on the stage axis (so it stays in view when turned), check the view.

    Case 'border' is then pushed along one of its fibres until that fibre's end lies 100-500
    µm beyond the edge of both images, with the crossing still well inside.
    """
    every = np.vstack([f.xyz for f in layout.fibers])
    shift = -(every[:, :2].min(0) + every[:, :2].max(0)) / 2 + rng.normal(0, 80.0, 2)
    if case == "border":
        # Before the shift the crossing of A and B is at the origin.
        a = layout.fibers[0]
        reach = a.xyz[0 if rng.random() < 0.5 else -1, :2]
        direction = reach / np.linalg.norm(reach)
        end = reach + shift
        target_px = rng.uniform(100.0, 500.0) / px_um
        lo, hi = -3000.0, 6000.0
        for _ in range(40):
            mid = (lo + hi) / 2
            if outside_px(rig, np.r_[end + mid * direction, 0.0][None], in_both=True) < target_px:
                lo = mid
            else:
                hi = mid
        shift = shift + lo * direction
    moved = tuple(dataclasses.replace(f, xyz=f.xyz + np.r_[shift, 0.0]) for f in layout.fibers)
    margin_px = cfg.field_margin_um / px_um
    if case == "border":
        crossing = np.r_[shift, 0.0][None]
        if outside_px(rig, crossing) > -3 * margin_px:
            return None
    elif any(outside_px(rig, _outline(f)) > -margin_px for f in moved):
        return None
    return _Layout(moved, layout.top)


def _finish_fiber(rng: np.random.Generator, line: _Line3D, cfg: SynthConfig) -> SyntheticFiber:
    """Give a placed fibre its brightness under crossed polarizers and its texture."""
    floor = rng.uniform(0.25, 0.4)
    brightness = max(rng.uniform(130.0, 215.0), 55.0 / floor) * cfg.fiber_brightness
    n = len(line.xyz)
    wobble = gaussian_filter1d(rng.standard_normal(n), 40.0 / SAMPLE_STEP_UM, mode="reflect")
    texture = 1.0 + 0.06 * wobble / max(wobble.std(), 1e-12)
    return SyntheticFiber(
        name=line.name,
        centerline_um=line.xyz,
        width_um=line.width_um,
        thickness_um=line.thickness_um,
        brightness_dn=brightness,
        floor=floor,
        texture=texture,
    )


def _dust(
    rng: np.random.Generator,
    rig: SyntheticRig,
    fibers: tuple[SyntheticFiber, ...],
    cfg: SynthConfig,
    px_um: float,
) -> tuple[Speck, ...]:
    """Irregular dust specks in view, none within `dust_clearance_um` of a fibre edge."""
    xy = np.vstack([f.centerline_um[:, :2] for f in fibers])
    half = np.concatenate([np.full(len(f.centerline_um), f.width_um / 2) for f in fibers])
    tree = KDTree(xy)
    width, height = rig.image_size
    span = np.array([width, height]) * px_um / 2
    count = int(rng.integers(5, max(cfg.dust_max_count, 5) + 1))
    specks: list[Speck] = []
    for _ in range(20 * count):
        if len(specks) == count:
            break
        size = np.exp(rng.uniform(np.log(8.0), np.log(cfg.dust_max_um)))
        centre = rng.uniform(-span, span)
        k = 14
        angles = np.sort(rng.uniform(0, 2 * np.pi, k))
        radii = size / 2 * rng.uniform(0.55, 1.0, k)
        stretch = np.array([1.0, rng.uniform(0.45, 1.0)])
        turn = rng.uniform(0, np.pi)
        c, s = np.cos(turn), np.sin(turn)
        shape = np.c_[np.cos(angles), np.sin(angles)] * radii[:, None] * stretch
        outline = shape @ np.array([[c, -s], [s, c]]).T + centre
        d, j = tree.query(outline)
        if np.any(d - half[j] < cfg.dust_clearance_um):
            continue
        if outside_px(rig, np.c_[outline, np.zeros(k)]) > -10.0:
            continue
        bright = rng.uniform(35.0, 200.0) if rng.random() < 0.5 else rng.uniform(6.0, 25.0)
        specks.append(Speck(outline, float(bright)))
    return tuple(specks)


def _look(rng: np.random.Generator, cfg: SynthConfig) -> Look:
    look = Look(
        blur_sigma_um=rng.uniform(cfg.blur_min_um, cfg.blur_max_um),
        background_dn=rng.uniform(2.0, 10.0, size=(2, 4, 5)),
        gain_e_per_dn=rng.uniform(4.0, 8.0),
        read_noise_dn=rng.uniform(cfg.read_noise_min_dn, cfg.read_noise_max_dn),
        transmission=0.3,
        polarizer_rad=0.0,
        vignetting=cfg.vignetting,
        corner_background_dn=cfg.corner_background_dn,
        hot_pixel_fraction=cfg.hot_pixel_fraction,
        saturated_spots=cfg.saturated_spots,
    )
    if cfg.gradient_dn == 0:
        return look  # no draw, so a clean bond is the same as before the option existed
    heading = rng.uniform(0, 2 * np.pi)
    return dataclasses.replace(
        look, gradient_dn=cfg.gradient_dn * np.array([np.cos(heading), np.sin(heading)])
    )
