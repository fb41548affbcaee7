"""The detection stages' parameters, in a module light to import.

Every frozen config of detection lives here, beside the literal types of its fields: the
preprocessing, skeletons and branch sorting of each view (`PreprocessConfig`, run by
`recon.analyse`), the fibre pairing (`PairingConfig`, `recon.pairing`), the correspondences
(`CorrespondConfig`, `recon.correspond`), the 3D fibres (`ReconstructConfig`,
`recon.reconstruct`) and their bundle (`DetectConfig`, `recon.detect`). The stages' own modules
import SciPy, numba and OpenCV; this one only the standard library and `recon.io`, so a process
that only reads configs, checks which results are current and hands bonds to workers (the
parent of a ``detect --dataset`` pool run) imports none of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from recon.errors import FormatError, InputError
from recon.io.calib import FRAMES
from recon.io.config import config_from_mapping, config_to_dict, read_toml_table

Variant = Literal["paper", "ignore-small"]
"""Counting rule of the iterative threshold above T (`recon.preprocess`)."""
Thinning = Literal["zhang", "lee"]
"""Thinning method standing for the paper's [17] (`recon.skeleton.thin`)."""
GapRule = Literal["paper", "angle", "width"]
"""How far apart the branch points of one crossing may be (`recon.branches`)."""

Background = Literal["grid", "none"]
BACKGROUNDS: tuple[Background, ...] = ("grid", "none")


@dataclass(frozen=True)
class PreprocessConfig:
    """Parameters of preprocessing, skeletons and branch sorting (Table I where named so)."""

    T: int | Literal["auto"] = "auto"
    """Low global threshold (DN, above the background), Table I's 30; "auto": k_sigma noises."""
    background: Background = "grid"
    """Background taken off before thresholding: "grid" (`recon.background`) or "none"."""
    k_sigma: float = 5.0
    """With T = "auto": T is this many noise standard deviations above the background."""
    background_cell_um: float = 160.0
    """Grid cell of the background estimate (µm): a few fibre widths, below the light's scale."""
    defects_k_sigma: float = 6.0
    """Pixels this many noise levels from their 3x3 median are sensor defects (hot or dead
    pixels) and take the median, before anything else (`recon.defects`); 0: none (the paper)."""
    denoise_um: float = 2.5
    """Gaussian sigma (µm) of a smoothing before thresholding, below a fibre's width; 0: none."""
    D_px: int = 100
    """Maximum trash diameter (px, larger side of the bounding box), Table I."""
    W_um: float = 50.0
    """Maximum fibre width (µm), Table I: the furthest two branch points of one crossing."""
    variant: Variant = "paper"
    """Counting rule above T: "paper" (every object counts) or "ignore-small" (fragments < D)."""
    arm_um: float = 50.0
    """"ignore-small" only: a piece at least this large (µm) breaking off is a fibre arm."""
    margin_dn: int = 0
    """Use the level this many DN below the highest one-object threshold (not below T)."""
    level_fraction: float = 1.0
    """Use the level this share of the way from T to the highest one-object one (1: paper)."""
    method: Literal["fast", "literal"] = "fast"
    """Threshold implementation: one flooding pass, or one labelling per level (reference)."""
    hole_area_um2: float = 2500.0
    """Largest hole in the mask to fill (µm²); W² = 2500: smaller gaps cannot part two fibres."""
    smooth_sigma_um: float = 5.0
    """Gaussian sigma of the majority smoothing of the mask before thinning (µm)."""
    thinning: Thinning = "zhang"
    """Thinning method standing for the paper's [17]: "zhang" (Zhang-Suen) or "lee"."""
    spur_um: float = 40.0
    """Tips shorter than this (µm, about a fibre width) are spurs and are pruned."""
    direction_um: float = 50.0
    """Arc length along a branch at which its clockwise-sorting direction is measured (µm)."""
    gap_rule: GapRule = "width"
    """Branch points of one crossing at most as far apart as the overlap's geometry allows, from
    the measured widths and crossing angle ("width", `recon.branches`), W/sin(angle) at most
    2 W ("angle"), or W, the paper's literal rule ("paper")."""
    corner_fill_um: float = 5.0
    """"width" only: half-width (µm) below which the optics' blur (2.5-5 µm sigma), the
    denoising and the mask smoothing close the acute dark wedge between two arms."""

    def __post_init__(self) -> None:
        if self.T != "auto" and not (isinstance(self.T, int) and 1 <= self.T <= 255):
            raise InputError(None, f'expected "auto" or a level 1-255, got {self.T!r}', key="T")
        if self.background not in BACKGROUNDS:
            raise InputError(
                None, f"expected one of {BACKGROUNDS}, got {self.background!r}", key="background"
            )
        for key in ("k_sigma", "background_cell_um"):
            if not getattr(self, key) > 0:
                raise InputError(
                    None, f"expected a positive number, got {getattr(self, key)!r}", key=key
                )
        for key in ("defects_k_sigma", "denoise_um", "corner_fill_um"):
            if not getattr(self, key) >= 0:
                raise InputError(None, f"expected 0 or more, got {getattr(self, key)!r}", key=key)


@dataclass(frozen=True)
class PairingConfig:
    """Limits for accepting the C1 <-> C2 fibre assignment."""

    pairing_max_ratio: float = 0.5
    """Largest allowed (cost of the chosen assignment) / (cost of the other one); 1 = a tie."""
    pairing_max_mean_um: float = 100.0
    """Largest mean nearest-neighbour distance on the sample plane (µm) of a plausible pairing."""


Matcher = Literal["epipolar", "curvature"]
Fallback = Literal["depth", "curvature"]
Centreline = Literal["profile", "skeleton"]


@dataclass(frozen=True)
class CorrespondConfig:
    """Parameters of the correspondence matchers (not in Table I; see `recon.correspond`)."""

    matcher: Matcher = "epipolar"
    """Which matcher pairs the points: "epipolar" (default, more accurate) or "curvature"."""
    centreline: Centreline = "profile"
    """Fibre centrelines matched: "profile" (sub-pixel, from the edges across each fibre in the
    grey image, `recon.centreline`) or "skeleton" (the skeleton pixels, the paper's)."""
    smooth_2d_px: float = 1.5
    """Gaussian sigma (px) smoothing each skeleton along its length before matching."""
    k_um: float = 30.0
    """Arm length k (µm) of the k-curvature, about one fibre width."""
    window_um: float = 80.0
    """Length (µm) of the Hanning window smoothing the k-curvature."""
    theta_deg: float = 4.0
    """An extreme of the curvature is kept if it differs by >= theta (deg) from the last kept."""
    epipolar_min_angle_deg: float = 10.0
    """An epipolar crossing counts only where fibre and epipolar line meet at >= this (deg)."""
    depth_sigma_um: float = 20.0
    """Gaussian sigma (µm along the fibre) of the weighted height fit of the "depth" fallback."""
    depth_min_support: float = 3.0
    """Least support of the height fit, in crossings at right angles, before interpolating."""
    depth_max_dev_um: float = 30.0
    """Crossings further than this (µm) from the fibre's sample-plane fit are outliers."""
    fallback: Fallback = "depth"
    """Where epipolar crossings are unreliable: "depth" (interpolate height) or "curvature"."""
    min_pairs: int = 20
    """Fewest pixel pairs a fibre needs; fewer gives reason "correspondence"."""


@dataclass(frozen=True)
class ReconstructConfig:
    """Smoothing and sampling of the triangulated fibres."""

    smooth_xy_um: float = 5.0
    """Gaussian sigma (µm along the fibre) of the local linear smoothing of x and y."""
    smooth_z_um: float = 20.0
    """Gaussian sigma (µm along the fibre) of the local linear smoothing of z."""
    spacing_um: float = 5.0
    """Largest distance (µm) between neighbouring points of an output fibre."""


@dataclass(frozen=True)
class DetectConfig:
    """The stereo stages' parameters; in TOML one flat ``[detect]`` table of all their keys."""

    frame: str = "N"
    """Manipulator frame whose camera matrices triangulate the fibres (N, S or W)."""
    pairing: PairingConfig = field(default_factory=PairingConfig)
    """Fibre pairing limits (`recon.pairing`)."""
    correspond: CorrespondConfig = field(default_factory=CorrespondConfig)
    """Correspondence matcher and its parameters (`recon.correspond`)."""
    reconstruct: ReconstructConfig = field(default_factory=ReconstructConfig)
    """Smoothing and sampling of the 3D fibres (`recon.reconstruct`)."""


_PARTS = {
    "pairing": PairingConfig,
    "correspond": CorrespondConfig,
    "reconstruct": ReconstructConfig,
}


def detect_config_from_mapping(
    values: Mapping[str, Any], *, source: Path | None, base: DetectConfig | None = None
) -> DetectConfig:
    """Build a `DetectConfig` from a flat mapping (a ``[detect]`` table or flags) over ``base``.

    Each key goes to the stage config that owns it; an unknown key is a `FormatError`.
    """
    base = base or DetectConfig()
    owners = {f.name: part for part, cls in _PARTS.items() for f in dataclasses.fields(cls)}
    split: dict[str, dict[str, Any]] = {part: {} for part in _PARTS}
    frame = base.frame
    for key, value in values.items():
        if key == "frame":
            if value not in FRAMES:
                raise FormatError(source, f"expected one of {FRAMES}, got {value!r}", key=key)
            frame = value
        elif key in owners:
            split[owners[key]][key] = value
        else:
            known = ", ".join(sorted(["frame", *owners]))
            raise FormatError(source, f"unknown key; [detect] knows: {known}", key=key)
    parts = {
        part: config_from_mapping(
            cls, {**config_to_dict(getattr(base, part)), **split[part]}, source=source
        )
        for part, cls in _PARTS.items()
    }
    return DetectConfig(frame=frame, **parts)


def load_detect_config(path: str | Path | None) -> DetectConfig:
    """Load the ``[detect]`` table of a TOML file (defaults when ``path`` is None or lacks it)."""
    if path is None:
        return DetectConfig()
    return detect_config_from_mapping(read_toml_table(path, "detect"), source=Path(path))


def detect_params(config: DetectConfig, preprocess: PreprocessConfig) -> dict[str, Any]:
    """The flat ``params`` of a result: preprocessing's (T, D_px, W_um, ...) and the stereo's."""
    params = config_to_dict(preprocess)
    for part in _PARTS:
        params.update(config_to_dict(getattr(config, part)))
    return params
