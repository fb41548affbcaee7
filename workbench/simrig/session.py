"""One bond's run on the simulated platform: world, cameras, force channel and faults wired up.

The world and the cameras use the dataset's ``calib.json`` as the truth; the run's detection is
given a perturbed copy (`perturb_calibration`), never the world. Faults: a perturbed
calibration, sensor noise (the renderer's, the positioners' settling), an end stop short of a
soft limit, a gripper that does not close, a controller that goes silent.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import logging
import platform as _platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from recon.errors import InputError
from recon.io.calib import Calibration, StageAxis, read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import read_dataset
from recon.io.truth import read_truth
from rig.emulate.serve import FaultInjector
from workbench.run import Motion, Run, RunOutcome, RunSettings
from workbench.simrig.cameras import CameraTiming, SimulatedCamera, bond_look
from workbench.simrig.contact import ContactParams
from workbench.simrig.force import MechanicsParams, SimulatedForceSensor, analyse_pull
from workbench.simrig.platform import PlatformLayout, SimulatedPlatform, safe_z_reading
from workbench.simrig.world import GRIPPERS, geometry_from

logger = logging.getLogger("fiberbond.simrig")


@dataclass(frozen=True)
class CalibrationError:
    """How far the run's calibration is from the truth (one draw per bond)."""

    camera_px: float = 0.2
    """Standard deviation of a pixel shift of each camera matrix, px."""
    tool_um: float = 2.0
    """Standard deviation of each tool-offset component, µm."""
    axis_um: float = 3.0
    """Standard deviation of the stage axis point's x and y, µm."""


@dataclass(frozen=True)
class SimSettings:
    """What the simulated platform and its faults look like."""

    seed: int = 0
    calibration_error: CalibrationError = field(default_factory=CalibrationError)
    layout: PlatformLayout = field(default_factory=PlatformLayout)
    contact: ContactParams = field(default_factory=ContactParams)
    mechanics: MechanicsParams = field(default_factory=MechanicsParams)
    cameras: CameraTiming = field(default_factory=CameraTiming)
    end_stop: tuple[int, float] | None = None
    """(channel, offset µm): that channel's lower end stop so far above its working reading."""
    jammed: tuple[str, ...] = ()
    """Grippers that do not close."""
    silent_after: int | None = None
    """The controller falls silent after this many commands of the run (None: never)."""
    faults: FaultInjector | None = None


def perturb_calibration(calib: Calibration, rng: np.random.Generator, error: CalibrationError):
    """A copy of ``calib`` with realistic errors: camera shifts, tool offsets, axis point."""
    P = {}
    for camera, frames in calib.P.items():
        du, dv = rng.normal(0.0, error.camera_px, 2)
        H = np.array([[1.0, 0.0, du], [0.0, 1.0, dv], [0.0, 0.0, 1.0]])
        P[camera] = {f: H @ m for f, m in frames.items()}
    tools = {f: v + rng.normal(0.0, error.tool_um, 3) for f, v in calib.tool_offsets_um.items()}
    stage = calib.stage
    if stage is not None:
        shift = np.r_[rng.normal(0.0, error.axis_um, 2), 0.0]
        stage = StageAxis(stage.frame, stage.point_um + shift, stage.direction)
    return dataclasses.replace(calib, P=P, tool_offsets_um=tools, stage=stage)


def bond_seed(seed: int, bond_id: str) -> np.random.SeedSequence:
    """The seed sequence of one bond's run (the same whatever other bonds run)."""
    digest = int.from_bytes(hashlib.sha256(bond_id.encode()).digest()[:8], "little")
    return np.random.SeedSequence([seed, digest])


def run_simulated(
    dataset: Path,
    bond_id: str,
    out: Path,
    *,
    motion: Motion = "safe",
    dry_run: bool = False,
    sim: SimSettings | None = None,
    timeout_s: float | None = None,
) -> tuple[RunOutcome, dict[str, Any]]:
    """Run the sequence on one bond of ``dataset`` on the simulated platform.

    Returns the run's outcome and the simulator's own account (truth outcome, grips, the drawn
    breaking force) for validation; the run itself sees none of it.
    """
    sim = SimSettings() if sim is None else sim
    ds = read_dataset(dataset / "dataset.json" if dataset.is_dir() else dataset)
    entries = {b.id: b for b in ds.bonds}
    if bond_id not in entries:
        raise InputError(ds.source, f"no bond {bond_id!r} in the dataset", key="bonds")
    entry = entries[bond_id]
    if entry.truth is None:
        raise InputError(
            ds.source, f"bond {bond_id} has no truth.json: the simulated world needs it",
            key="bonds",
        )  # fmt: skip
    calib = read_calib(ds.calib)
    truth = read_truth(entry.truth)
    geometry = geometry_from(calib, truth)
    rngs = [np.random.default_rng(s) for s in bond_seed(sim.seed, bond_id).spawn(6)]
    run_calib = perturb_calibration(calib, rngs[0], sim.calibration_error)
    with SimulatedPlatform(
        geometry, layout=sim.layout, faults=sim.faults, end_stop=sim.end_stop,
        seed=int(rngs[1].integers(2**31)),
    ) as platform:  # fmt: skip
        platform.rig.initialise()
        platform.world.set_origin()
        platform.world.jammed.update(sim.jammed)
        look, appearance = bond_look(rngs[2], geometry.fibers_um)
        cameras = tuple(
            SimulatedCamera(platform.world, c, look, appearance, rngs[3 + i],
                            clock=platform.clock, timing=sim.cameras, top=truth.top)
            for i, c in enumerate(("C1", "C2"))
        )  # fmt: skip
        force = SimulatedForceSensor(platform.world, platform.clock, rngs[5],
                                     contact=sim.contact, mechanics=sim.mechanics)  # fmt: skip
        safe = {
            g: safe_z_reading(geometry, sim.layout, g, platform.world.sensor_um(g)[:2])
            for g in GRIPPERS
        }
        settings = RunSettings(motion=motion, safe_z_um=safe, timeout_s=timeout_s)
        if sim.silent_after is not None:
            platform.server.mute_after = sim.silent_after
        config = {
            "dataset": str(ds.source),
            "bond": bond_id,
            "motion": motion,
            "dry_run": dry_run,
            "rig": "simulated",
            "sim": config_to_dict(sim) | {"faults": None},
            "rig_config": dataclasses.asdict(platform.config),
        }
        run = Run(
            platform.rig, (cameras[0], cameras[1]), run_calib, out,
            clock=platform.clock, force=force,
            analyse=lambda t, x, f: dataclasses.asdict(analyse_pull(x, f, t)),
            settings=settings, config=config, versions=versions(),
        )  # fmt: skip
        outcome = run.execute(dry_run=dry_run)
        account = {
            "truth_outcome": force.truth_outcome,
            "f_break_mN": None if force.mechanics is None else force.mechanics.f_break_mN,
            "grips": None if force.grips is None else {
                g: dataclasses.asdict(grip) for g, grip in force.grips.items()
            },
            "moves_sent": sum(c.startswith((":MPA", ":MAA", ":MGOA"))
                              for c in platform.emulator.commands),
        }  # fmt: skip
    return outcome, account


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    out = {"python": _platform.python_version()}
    for name in ("numpy", "scipy", "opencv-python-headless", "pyserial", "scikit-image"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
