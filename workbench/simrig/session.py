"""One bond's run on the simulated platform: world, cameras, force channel and faults wired up.

The world and the cameras use the dataset's ``calib.json`` as the truth; the run's detection is
given a perturbed copy (`perturb_calibration`), never the world. Faults: a perturbed
calibration, sensor noise (the renderer's, the positioners' settling), an end stop short of a
soft limit, a gripper that does not close, a controller that goes silent, closings that slip
whatever the draw (`SimSettings.forced_slips`).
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

from grasp.params import GraspParams
from grasp.transfer import transfer_points
from recon.calibration.compare import compare_calibrations
from recon.calibration.dlt import fit_camera_matrix
from recon.camera import project
from recon.errors import InputError
from recon.io.calib import Calibration, StageAxis, read_calib
from recon.io.config import config_to_dict
from recon.io.dataset import read_dataset
from recon.io.truth import read_truth
from rig.emulate.serve import FaultInjector
from workbench.run import Motion, Run, RunOutcome, RunSettings, rig_grasp_params
from workbench.simrig.cameras import CameraTiming, SimulatedCamera, bond_look
from workbench.simrig.contact import ContactParams
from workbench.simrig.force import MechanicsParams, SimulatedForceSensor, analyse_pull
from workbench.simrig.platform import PlatformLayout, SimulatedPlatform, safe_z_reading
from workbench.simrig.world import GRIPPERS, geometry_from

logger = logging.getLogger("fiberbond.simrig")


@dataclass(frozen=True)
class CalibrationError:
    """How far the run's calibration is from the truth: the calibration done again, with noise.

    Every camera matrix is solved again as `calibrate` solves it (Eq. 1: normalised DLT and
    LM, `recon.calibration.dlt`) from ``positions`` grid positions of its gripper spread over
    the working volume (a Latin-hypercube-like uniform draw over the central 60 % of the field,
    100-1500 µm above the sample plane, as the calibration sequence spans it), with the grid
    origin's pixels off by N(0, ``dot_px``) per coordinate and the sensor readings by
    N(0, ``sensor_um``) per axis. The defaults give matrices 0.02-0.05 px RMS from the true
    ones on held-out points of the working volume, what the project's calibrate reaches on
    full-resolution sequences with the jaws in view (docs/benchmarks.md, issue 16: 0.015-0.047
    px, the axis within 0.05 µm); the figures of each draw are in the run log's ``start``
    record (``calibration_error``).
    """

    positions: int = 32
    """Grid positions per gripper (Section V: 32)."""
    dot_px: float = 0.05
    """1-sigma error of a detected grid origin, px per coordinate."""
    sensor_um: float = 0.05
    """1-sigma error of a position reading during calibration, µm per axis."""
    axis_um: float = 0.1
    """1-sigma error of the stage axis point in x and y, µm (a circle fit to six turns)."""
    axis_mrad: float = 0.05
    """1-sigma tilt error of the stage axis direction about x and about y, mrad."""
    tool_um: float = 1.0
    """1-sigma error of each tool-offset component, µm (grid origin to closed-jaw centre)."""


@dataclass(frozen=True)
class SensorNoise:
    """Errors of the SmarAct position sensors during a run, beyond the emulator's settling.

    Each manipulator axis's reading is off from the mechanics by a constant drawn per run,
    N(0, ``bias_um``): the reference mark's repeatability and the drift since the calibration.
    The emulator's closed loop ends within ±20 nm of its target (``ChannelSpec.settle``), the
    sensors' resolution-scale noise.
    """

    bias_um: float = 0.3
    """1-sigma of each manipulator axis's reading error, µm."""


@dataclass(frozen=True)
class SimSettings:
    """What the simulated platform and its faults look like."""

    seed: int = 0
    calibration_error: CalibrationError = field(default_factory=CalibrationError)
    sensor_noise: SensorNoise = field(default_factory=SensorNoise)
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
    forced_slips: int = 0
    """The first so many closings that hold the bond slip whatever the contact model's draw
    (the run still tells the slip from the force curve alone)."""
    faults: FaultInjector | None = None


def perturb_calibration(
    calib: Calibration, rng: np.random.Generator, error: CalibrationError
) -> Calibration:
    """A calibration of the same rig solved again with realistic noise (`CalibrationError`)."""
    if calib.stage is None:
        raise ValueError("a simulated calibration error needs the calibration's stage axis")
    stage = calib.stage
    a, d = stage.point_um, stage.direction
    e1 = np.array([1.0, 0.0, 0.0]) - d[0] * d
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    half = 0.3 * np.asarray(calib.image_size, float) * calib.pixel_size_um("C1")
    P: dict[str, dict[str, np.ndarray]] = {c: {} for c in calib.P}
    for frame in calib.frames:
        x, y = rng.uniform(-1.0, 1.0, (2, error.positions))
        h = rng.uniform(100.0, 1500.0, error.positions)
        centres = a + np.outer(x * half[0], e1) + np.outer(y * half[1], e2) + np.outer(h, d)
        readings = transfer_points(calib, centres, stage.frame, frame)
        noisy = readings + rng.normal(0.0, error.sensor_um, readings.shape)
        for camera in calib.P:
            pixels = project(calib.P[camera][frame], readings)
            pixels = pixels + rng.normal(0.0, error.dot_px, pixels.shape)
            P[camera][frame] = fit_camera_matrix(noisy, pixels).P
    tools = {f: v + rng.normal(0.0, error.tool_um, 3) for f, v in calib.tool_offsets_um.items()}
    tilt = rng.normal(0.0, error.axis_mrad / 1000.0, 2)
    direction = d + tilt[0] * e1 + tilt[1] * e2
    point = a + rng.normal(0.0, error.axis_um, 2) @ np.vstack([e1, e2])
    moved = StageAxis(stage.frame, point, direction / np.linalg.norm(direction))
    return dataclasses.replace(calib, P=P, tool_offsets_um=tools, stage=moved)


def calibration_error_figures(run_calib: Calibration, calib: Calibration) -> dict[str, Any]:
    """How far the run's calibration is from the truth, on held-out working-volume points."""
    comparison = compare_calibrations(run_calib, calib)
    tools = {f: float(np.linalg.norm(run_calib.tool_offset_um(f) - calib.tool_offset_um(f)))
             for f in calib.frames}  # fmt: skip
    return {
        "matrix_rms_px": {
            f.frame: {c: round(v, 4) for c, v in f.reprojection_rms_px.items()}
            for f in comparison.frames
        },
        "triangulation_rms_um": {
            f.frame: round(f.triangulation_rms_um, 3) for f in comparison.frames
        },
        "axis_point_error_um": comparison.axis_point_error_um,
        "axis_angle_error_deg": comparison.axis_angle_error_deg,
        "tool_offset_error_um": tools,
    }


def bond_seed(seed: int, bond_id: str, truth_json: bytes) -> np.random.SeedSequence:
    """The seed sequence of one bond's run: its id and its ``truth.json`` bytes with ``seed``.

    The same whatever other bonds run; two bonds of one id in different sets (every set
    numbers its bonds b0001, ...) draw their own calibration error, sensors and slips, so a
    fresh set is a fresh experiment and not the earlier sets' draws again.
    """
    digest = hashlib.sha256(bond_id.encode() + b"\0" + truth_json).digest()
    return np.random.SeedSequence([seed, int.from_bytes(digest[:8], "little")])


def run_simulated(
    dataset: Path,
    bond_id: str,
    out: Path,
    *,
    motion: Motion = "safe",
    fuse_depth: bool = True,
    dry_run: bool = False,
    sim: SimSettings | None = None,
    grasp: GraspParams | None = None,
    timeout_s: float | None = None,
    regrip_attempts: int = 1,
) -> tuple[RunOutcome, dict[str, Any]]:
    """Run the sequence on one bond of ``dataset`` on the simulated platform.

    ``grasp`` is the run's planning; None gives the rig profile (`rig_grasp_params`) with the
    simulated gripper's tolerance (`ContactParams.jaw_tolerance_deg`); ``regrip_attempts``:
    `RunSettings.regrip_attempts` (0: the paper's protocol). Returns the run's outcome and the
    simulator's own account (truth outcome and grips of the last closing, the bond's breaking
    force before the run, ``closings``: each closing's truth outcome and grips) for
    validation; the run itself sees none of it.
    """
    sim = SimSettings() if sim is None else sim
    grasp = rig_grasp_params(sim.contact.jaw_tolerance_deg()) if grasp is None else grasp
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
    rngs = [
        np.random.default_rng(s)
        for s in bond_seed(sim.seed, bond_id, Path(entry.truth).read_bytes()).spawn(7)
    ]
    run_calib = perturb_calibration(calib, rngs[0], sim.calibration_error)
    with SimulatedPlatform(
        geometry, layout=sim.layout, faults=sim.faults, end_stop=sim.end_stop,
        seed=int(rngs[1].integers(2**31)),
    ) as platform:  # fmt: skip
        platform.rig.initialise()
        platform.world.set_origin()
        platform.world.jammed.update(sim.jammed)
        platform.world.sensor_error_um.update(
            {g: rngs[6].normal(0.0, sim.sensor_noise.bias_um, 3) for g in GRIPPERS}
        )
        look, appearance = bond_look(rngs[2], geometry.fibers_um)
        cameras = tuple(
            SimulatedCamera(platform.world, c, look, appearance, rngs[3 + i],
                            clock=platform.clock, timing=sim.cameras, top=truth.top)
            for i, c in enumerate(("C1", "C2"))
        )  # fmt: skip
        force = SimulatedForceSensor(platform.world, platform.clock, rngs[5],
                                     contact=sim.contact, mechanics=sim.mechanics,
                                     forced_slips=sim.forced_slips)  # fmt: skip
        safe = {
            g: safe_z_reading(geometry, sim.layout, g, platform.world.sensor_um(g)[:2])
            for g in GRIPPERS
        }
        settings = RunSettings(
            motion=motion, fuse_depth=fuse_depth, safe_z_um=safe, timeout_s=timeout_s,
            regrip_attempts=regrip_attempts,
        )  # fmt: skip
        if sim.silent_after is not None:
            platform.server.mute_after = sim.silent_after
        config = {
            "dataset": str(ds.source),
            "bond": bond_id,
            "motion": motion,
            "fuse_depth": fuse_depth,
            "dry_run": dry_run,
            "regrip_attempts": regrip_attempts,
            "rig": "simulated",
            "sim": config_to_dict(sim) | {"faults": None},
            "grasp": config_to_dict(grasp),
            "calibration_error": calibration_error_figures(run_calib, calib),
            "rig_config": dataclasses.asdict(platform.config),
        }
        run = Run(
            platform.rig, (cameras[0], cameras[1]), run_calib, out,
            clock=platform.clock, force=force,
            analyse=lambda t, x, f: dataclasses.asdict(analyse_pull(x, f, t)),
            settings=settings, grasp=grasp, config=config, versions=versions(),
        )  # fmt: skip
        outcome = run.execute(dry_run=dry_run)
        closings = [*force.closings, force.closing_account()] if force.grips else force.closings
        account = {
            "truth_outcome": force.truth_outcome,
            "f_break_mN": None if force.bond is None else force.bond.f_break_initial_mN,
            "f_break_last_mN": None if force.bond is None else force.bond.f_break_mN,
            "grips": None if force.grips is None else _grips(force.grips),
            "closings": [
                {"truth_outcome": c["truth_outcome"], "f_slip_mN": c["f_slip_mN"],
                 "grips": None if c["grips"] is None else _grips(c["grips"])}
                for c in closings
            ],
            "moves_sent": sum(c.startswith((":MPA", ":MAA", ":MGOA"))
                              for c in platform.emulator.commands),
        }  # fmt: skip
    return outcome, account


def _grips(grips: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {g: dataclasses.asdict(grip) for g, grip in grips.items()}


def versions() -> dict[str, str]:
    """Versions of Python and the packages a run depends on."""
    out = {"python": _platform.python_version()}
    for name in ("numpy", "scipy", "opencv-python-headless", "pyserial", "scikit-image"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out
