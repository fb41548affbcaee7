"""The synth stage: write a dataset of synthetic bonds with their true calibration and truth.

Randomness: from ``seed``, the rig draws from ``SeedSequence(seed, spawn_key=(0,))`` and bond
``k`` (0-based) from ``SeedSequence(seed, spawn_key=(1, k))``, split into a generator for its
case and geometry and one for the sensor noise; so bond k is the same whatever ``n`` is, and
the same seed writes the same bytes.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from recon.io.calib import write_calib
from recon.io.config import config_to_dict
from recon.io.dataset import BondEntry, Dataset, write_dataset
from recon.io.images import write_png
from recon.io.jsonfile import write_json
from recon.io.sweep import Sweep, write_sweep
from recon.io.truth import write_truth
from workbench.synth.bond import (
    CASES,
    DEFAULT_MIX,
    SynthConfig,
    SyntheticBond,
    bond_truth,
    make_bond,
)
from workbench.synth.render import render_pair
from workbench.synth.rig import SyntheticRig, random_rig

log = logging.getLogger("fiberbond.synth")


def synth_rig(seed: int, *, scale: float = 1.0) -> SyntheticRig:
    """The rig of the dataset made with ``seed`` at ``scale``."""
    return random_rig(
        np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0,))), scale=scale
    )


def bond_generators(seed: int, k: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The (geometry, noise) generators of bond ``k`` (0-based) of the dataset of ``seed``."""
    geometry, noise = np.random.SeedSequence(seed, spawn_key=(1, k)).spawn(2)
    return np.random.default_rng(geometry), np.random.default_rng(noise)


def choose_case(rng: np.random.Generator, k: int, cases: Sequence[str] | None) -> str:
    """Case of bond ``k``: drawn from `DEFAULT_MIX` when ``cases`` is None, else cycled."""
    if not cases:
        names = list(DEFAULT_MIX)
        return str(rng.choice(names, p=[DEFAULT_MIX[c] for c in names]))
    return cases[k % len(cases)]


def parse_cases(values: Sequence[str] | None) -> tuple[str, ...] | None:
    """Split ``--cases`` values on commas and spaces and check each is one of `CASES`."""
    if not values:
        return None
    names = tuple(part for v in values for part in v.replace(",", " ").split())
    unknown = [n for n in names if n not in CASES]
    if unknown:
        raise ValueError(f"unknown case(s) {', '.join(unknown)}; expected some of {CASES}")
    return names or None


def synth_dataset(
    out: str | Path,
    *,
    n: int,
    seed: int,
    scale: float = 1.0,
    cases: Sequence[str] | None = None,
    config: SynthConfig | None = None,
    name: str | None = None,
    sweep: int = 0,
) -> Path:
    """Write ``n`` synthetic bonds under ``out``; return the path of ``dataset.json``.

    Writes ``out/calib.json`` (the rig's true calibration), ``out/<id>/c1.png``, ``c2.png`` and
    ``truth.json`` per bond (ids ``b0001``...), ``out/synth.json`` (the settings) and last
    ``out/dataset.json``, marked ``"synthetic": true``.

    Parameters
    ----------
    out : folder to write into (created if needed).
    n : number of bonds.
    seed : master seed.
    scale : image size factor (1.0: 2452x2056 px) at the same field of view.
    cases : cases to cycle through (see `CASES`); None for the default mix.
    config : drawing ranges (default `SynthConfig()`).
    name : the dataset's name (default: the folder's name).
    sweep : with K > 0, also each bond turned about the stage axis to K angles over a full
        turn, both cameras at each, into ``out/<id>/sweep/`` with its ``sweep.json``.
    """
    out = Path(out)
    cfg = SynthConfig() if config is None else config
    if n < 1:
        raise ValueError(f"n must be at least 1, got {n}")
    chosen = parse_cases(cases)
    rig = synth_rig(seed, scale=scale)
    calib_path = write_calib(out / "calib.json", rig.calibration())
    entries = []
    for k in range(n):
        bond_id = f"b{k + 1:04d}"
        geometry_rng, noise_rng = bond_generators(seed, k)
        case = choose_case(geometry_rng, k, chosen)
        bond = make_bond(geometry_rng, rig, case, config=cfg)
        c1, c2 = render_pair(bond, rig, noise_rng)
        folder = out / bond_id
        images = {"C1": write_png(folder / "c1.png", c1), "C2": write_png(folder / "c2.png", c2)}
        truth = write_truth(folder / "truth.json", bond_truth(bond, rig))
        sweep_path = None
        if sweep > 0:  # after the pair, so the pair's images do not depend on the sweep
            sweep_path = synth_sweep(folder, bond, rig, noise_rng, angles=sweep, calib=calib_path)
        entries.append(BondEntry(id=bond_id, images=images, truth=truth, sweep=sweep_path))
        log.info("%s: %s", bond_id, case)
    write_json(
        out / "synth.json",
        {
            "seed": seed,
            "n": n,
            "scale": scale,
            "cases": list(chosen) if chosen else None,
            "sweep": sweep,
            "config": config_to_dict(cfg),
        },
    )
    # The marker lets the pipeline render a calibration sequence from the true cameras: only a
    # synthetic dataset's calib.json is the truth a sequence may be rendered from.
    dataset = Dataset(
        name=name or out.resolve().name,
        calib=calib_path,
        bonds=tuple(entries),
        extra={"synthetic": True},
    )
    return write_dataset(out / "dataset.json", dataset)


def synth_sweep(
    folder: Path,
    bond: SyntheticBond,
    rig: SyntheticRig,
    rng: np.random.Generator,
    *,
    angles: int,
    calib: Path,
) -> Path:
    """Render ``bond`` turned to ``angles`` stage angles over a full turn; write ``sweep.json``.

    Angle 0 is the pose of the bond's stereo pair (a fresh capture of it), as FORMATS.md asks.
    """
    turns = 2 * np.pi * np.arange(angles) / angles
    images: dict[str, list[Path]] = {"C1": [], "C2": []}
    for k, angle in enumerate(turns):
        c1, c2 = render_pair(bond, rig, rng, alpha_rad=float(angle))
        images["C1"].append(write_png(folder / "sweep" / f"c1_{k:02d}.png", c1))
        images["C2"].append(write_png(folder / "sweep" / f"c2_{k:02d}.png", c2))
    sweep = Sweep(
        calib=calib,
        angles_rad=turns,
        images={cam: tuple(paths) for cam, paths in images.items()},
        truth=folder / "truth.json",
    )
    return write_sweep(folder / "sweep.json", sweep)
