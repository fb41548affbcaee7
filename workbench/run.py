"""A scripted rig run (Section V): detect, align, re-detect, grasp together, pull, and log it all.

The sequence is a plain list of steps over the driver layer (`rig.platform.Rig`) and two
cameras (`rig.camera.Camera`); the plan is read from the ``result.json`` the first detection
writes (``stage_move``, ``grasp.targets``), the stage turn is made (Eq. (9)'s, or with the rig
planning the turn aligning the file's grasp sections with their jaws, docs/runs.md), both
cameras are read again and the bond re-detected and re-planned, as the paper does. Every step
is written to an append-only, fsynced JSON-lines log (`recon.io.runlog`, docs/formats.md). On
any error, Ctrl-C or timeout all axes are stopped (``Rig.guard``) and the grippers are then
raised to the safe height when the controller still answers.

A slip, told from the force curve (a peak without a break), is met as an operator meets it:
the jaws open, the grippers rise to the safe height and withdraw to where they waited, both
cameras are read again, the bond is re-detected and re-planned, and the grippers grasp and pull
again, up to ``RunSettings.regrip_attempts`` times (0: the paper's protocol, one closing).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from grasp.align import (
    aligned_turn_rad,
    apply_stage_move,
    jaw_misalign_rad,
    least_squares_turn_rad,
)
from grasp.params import GraspParams
from grasp.plan import grasp_sections_rad, plan_grasp
from grasp.transfer import gripper_targets, stage_axis_um, transfer_points
from recon.detect import detect_bond
from recon.errors import InputError
from recon.io.calib import Calibration
from recon.io.config import config_to_dict
from recon.io.images import write_png
from recon.io.result import DetectResult, read_result, write_result
from recon.io.runlog import RunLogWriter, start_record
from recon.params import DetectConfig, PreprocessConfig, detect_params
from rig.camera import Camera
from rig.errors import RigError, TransportError
from rig.platform import AXES, Rig
from rig.safety import KeepOut, check_region, check_segment
from workbench.result import result_from_detection

logger = logging.getLogger("fiberbond.run")

Motion = Literal["safe", "axis-by-axis"]
OUTCOMES = ("broken", "slipped", "missed", "ungraspable", "error", "planned")
"""``planned``: a dry run whose every move passed its checks."""
PHASES = ("detect", "align", "redetect", "approach", "close", "pull", "regrip")
"""``regrip``: opening, rising, withdrawing, re-detecting and re-planning after a slip; a
re-grip's approach, close and pull add to those phases."""


RIG_STRAIGHTNESS_DEG = 3.0
"""The rig planning's `GraspParams.straightness_deg`: on the reconstructed fibres of 20 bonds
(seeds 7727, 7737) the middle quarter of a 200 µm section lies within 0.7 degrees of its chord
at 95 % of the fibres' points and beyond 3 degrees at 1.3 %, at kinks and sharp bends: 3 is
far above the reconstruction's noise and a third of the simulated gripper's tolerance."""


def rig_grasp_params(jaw_tolerance_deg: float, base: GraspParams | None = None) -> GraspParams:
    """The rig run's planning: ``base`` (Table I) with the least-squares turn, the gripper's
    tolerance and the alignment first.

    The paper's conditions still decide which grasps are admissible; of those whose sections
    the least-squares turn brings within ``jaw_tolerance_deg`` of their jaws (root mean square
    of the three angles), the run takes the best aligned, and among the plans aligned as well
    to within `GraspParams.align_resolution_deg` the smallest summed distance; no section may
    bend more than `RIG_STRAIGHTNESS_DEG` within itself (docs/runs.md).
    """
    return replace(
        base or GraspParams(), turn="least-squares", jaw_tolerance_deg=jaw_tolerance_deg,
        objective="alignment", straightness_deg=RIG_STRAIGHTNESS_DEG,
    )  # fmt: skip


@dataclass(frozen=True)
class RunConfig:
    """``[run]`` of a run's TOML config (``run --config``, ``validate --config``): the planning.

    Flags given on the command line override the file's keys (docs/runs.md).
    """

    planning: Literal["rig", "paper"] = "rig"
    """``rig``: `rig_grasp_params`; ``paper``: Eq. (9)'s turn and Table I alone."""
    jaw_tolerance_deg: float | None = None
    """The gripper's tolerance, degrees (the root mean square angle of the three sections to
    their jaws after the least-squares turn); absent: the simulated gripper's, from its
    contact model (`workbench.simrig.contact.ContactParams.jaw_tolerance_deg`). On hardware,
    the gripper's measured tolerance (docs/runs.md)."""
    align_resolution_deg: float = 1.0
    """`GraspParams.align_resolution_deg` of the rig planning."""
    regrip_attempts: int = 1
    """Grasps more after a slip told from the force curve (`RunSettings.regrip_attempts`),
    0 to 5; 0: the paper's protocol."""

    def __post_init__(self) -> None:
        if not 0 <= self.regrip_attempts <= 5:
            raise InputError(
                None, f"expected an integer 0 to 5, got {self.regrip_attempts!r}",
                key="regrip_attempts",
            )  # fmt: skip
        if self.planning not in ("rig", "paper"):
            raise InputError(
                None, f"expected 'rig' or 'paper', got {self.planning!r}", key="planning"
            )
        for key in ("jaw_tolerance_deg", "align_resolution_deg"):
            value = getattr(self, key)
            if value is not None and not 0.0 <= value <= 90.0:
                raise InputError(None, f"expected 0 to 90 degrees, got {value!r}", key=key)
        if self.planning == "paper" and self.jaw_tolerance_deg is not None:
            raise InputError(
                None, "the paper's planning has no jaw tolerance: set planning = 'rig'",
                key="jaw_tolerance_deg",
            )  # fmt: skip

    def grasp_params(
        self, default_tolerance_deg: float, base: GraspParams | None = None
    ) -> GraspParams:
        """The planning's `GraspParams`: ``base`` (Table I, or a file's ``[grasp]``) for the
        paper's; with the rig's, the tolerance given or ``default_tolerance_deg``."""
        base = base or GraspParams()
        if self.planning == "paper":
            return base
        tolerance = self.jaw_tolerance_deg
        if tolerance is None:
            tolerance = default_tolerance_deg
        return replace(
            rig_grasp_params(tolerance, base), align_resolution_deg=self.align_resolution_deg
        )


def stage_turn_rad(turn: str, alpha_rad: float, section_rad: np.ndarray) -> float:
    """The turn a run makes for ``GraspParams.turn``, in [-π, π).

    ``eq9``: Eq. (9)'s ``alpha_rad``; ``aligned``, ``least-squares``: corrected by
    `grasp.align.aligned_turn_rad`, `grasp.align.least_squares_turn_rad`. A turn and the same
    turn less a whole one reach the same pose, and the correction can take α past ±π, where a
    rotary stage's travel ends (±3.3 rad in the simulation): the turn is taken within [-π, π).

    Parameters
    ----------
    section_rad : (3,) xy directions in frame N of N's, S's and W's grasp sections.
    """
    made = alpha_rad
    if turn == "aligned":
        made = aligned_turn_rad(alpha_rad, section_rad)
    elif turn == "least-squares":
        made = least_squares_turn_rad(alpha_rad, section_rad)
    return float(np.mod(made + np.pi, 2 * np.pi) - np.pi)


@dataclass(frozen=True)
class _StageMove:
    """The stage move a run makes: result.json's ``stage_move``, its turn perhaps aligned."""

    xy_shift_um: np.ndarray  # (2,) frame N's x, y
    turn_rad: float  # the turn made
    eq9_rad: float  # the plan's Eq. (9) turn (``stage_move.alpha_rad``)
    sections_rad: np.ndarray | None  # (3,) N's, S's, W's grasp sections in frame N, before it


class ApproachError(RuntimeError):
    """The planned approach fails a soft-limit or keep-out check; no gripper was moved."""


class Clock(Protocol):
    """The run's time: the emulators' step clock, or real time on hardware."""

    def now(self) -> float: ...

    def advance(self, seconds: float) -> None: ...


class ForceSensor(Protocol):
    """The west gripper's force channel, read as a buffer of (time s, force mN) samples."""

    def read(self) -> list[tuple[float, float]]: ...


@dataclass(frozen=True)
class RunSettings:
    """How a run moves and pulls."""

    motion: Motion = "safe"
    """``safe``: up to the safe height, x and y together, then down; ``axis-by-axis``: ΔX, ΔY,
    ΔZ one after another as in the paper."""
    pull_um: float = 1000.0
    """How far the west gripper pulls, µm."""
    align_tol_deg: float = 2.0
    """Largest turn the re-detection may still ask for; beyond it the first plan's targets."""
    fuse_depth: bool = True
    """Give each re-detected grasp point the mean height of both stereo views of it: the
    re-detection's and the first detection's carried through the stage move (`fused_heights`).
    False: the re-detection's height alone, as the paper."""
    fuse_max_xy_um: float = 10.0
    """Largest xy distance from a re-detected point to the first detection's carried fibres
    for the two heights to be taken as one point's, µm."""
    safe_z_um: dict[str, float] = field(default_factory=dict)
    """Per gripper the sensor z of the safe height (jaws clear of the sample)."""
    timeout_s: float | None = None
    """Real seconds the whole run may take before it is stopped (None: no limit)."""
    regrip_attempts: int = 1
    """After a pull whose curve shows a slip (a peak of at least ``min_peak_mN`` and no
    break) the run opens the jaws, rises, withdraws the grippers, re-detects, re-plans and
    grasps again, at most this many times; 0: the paper's protocol (one closing). A miss (no
    force: a gripper held nothing, or a second fibre was pinched) is not retried: the plan or
    the calibration is at fault, or the bond damaged, and a second closing would not mend it."""
    min_peak_mN: float = 0.3
    """Least peak force of a pull that held the bond (below it: missed)."""


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended."""

    outcome: str  # one of OUTCOMES
    phases_s: dict[str, float]  # simulated (or real) seconds per phase
    test_s: float | None  # from the first image to the end of the pull
    pull: dict[str, Any] | None  # the pull analysis (peak, energy, stiffness), if pulled
    detail: str = ""
    attempts: tuple[dict[str, Any], ...] = ()
    """Per closing: ``attempt`` (1, 2, ...), ``outcome`` (from its curve), ``peak_mN``."""

    @property
    def first_outcome(self) -> str:
        """The outcome of the first closing (the paper's protocol), or the run's if none."""
        return self.attempts[0]["outcome"] if self.attempts else self.outcome


class _LogTraffic:
    """Copies the transport's traffic lines into the run log, one record per step."""

    def __init__(self, rig: Rig) -> None:
        self.lines = rig.mcs.transport.traffic.lines
        self.sent = len(self.lines)

    def flush(self, log: RunLogWriter, t_s: float) -> None:
        new = self.lines[self.sent :]
        self.sent += len(new)
        if new:
            log.write("traffic", t_s, lines=list(new))


class Run:
    """One run of the sequence on one bond; ``execute()`` does it and returns its outcome.

    Parameters
    ----------
    rig : an initialised rig (references found).
    cameras : C1 and C2.
    calib : the calibration the run's detection uses (a perturbed one in a simulation).
    out : the run's folder: ``log.jsonl``, images and detection results are written there.
    clock : simulated or real time.
    force : the west gripper's force channel.
    analyse : turns the pull's (t, x, F) samples into the pull analysis (a dict with
        ``broken``, ``peak_mN``, ``energy_nJ``, ``stiffness_mN_um``).
    """

    def __init__(
        self,
        rig: Rig,
        cameras: tuple[Camera, Camera],
        calib: Calibration,
        out: Path,
        *,
        clock: Clock,
        force: ForceSensor,
        analyse: Callable[[np.ndarray, np.ndarray, np.ndarray], dict[str, Any]],
        settings: RunSettings,
        detect: DetectConfig | None = None,
        preprocess: PreprocessConfig | None = None,
        grasp: GraspParams | None = None,
        config: dict[str, Any] | None = None,
        versions: dict[str, str] | None = None,
    ) -> None:
        self.rig = rig
        self.cameras = cameras
        self.calib = calib
        self.out = Path(out)
        self.clock = clock
        self.force = force
        self.analyse = analyse
        self.settings = settings
        self.detect_config = DetectConfig() if detect is None else detect
        self.preprocess = PreprocessConfig() if preprocess is None else preprocess
        self.grasp_params = GraspParams() if grasp is None else grasp
        self.log = RunLogWriter(self.out / "log.jsonl")
        self.log.write("start", 0.0, **start_record(config or {}, versions or {}))
        self._t0 = clock.now()
        self._traffic = _LogTraffic(rig)
        self._phase_s: dict[str, float] = {}
        self._images = 0
        self._deadline = (
            None if settings.timeout_s is None else time.monotonic() + settings.timeout_s
        )
        self._stage0: tuple[np.ndarray, float] | None = None
        self._waiting: dict[str, np.ndarray] = {}  # each gripper's position before the run moved it
        self._attempts: list[dict[str, Any]] = []

    # --- the sequence -------------------------------------------------------------------------

    def execute(self, *, dry_run: bool = False) -> RunOutcome:
        """Run the sequence (or only plan and check it); log everything; return the outcome."""
        step = "start"
        try:
            self._stage0 = (self._stage_xy(), self.rig.rotary.position())
            self._waiting = {n: m.position_um() for n, m in self.rig.manipulators.items()}
            step = "detect"
            with self._phase("detect"):
                first_image_t = self._t()
                result = self._capture_and_detect("detect_1")
            if not result.graspable:
                return self._finish("ungraspable", None, None, detail=str(result.reason))
            plan = read_result(self.out / "detect_1.json")
            move = self._stage_move(plan)
            if dry_run:
                return self._dry_run(plan, move)
            step = "align"
            with self._phase("align"):
                self._align(move)
            step = "redetect"
            with self._phase("redetect"):
                again = self._capture_and_detect("detect_2")
                targets = self._decide_targets(plan, move, again)
            attempt = 1
            while True:
                step = "approach"
                with self._phase("approach"):
                    self._approach_all(targets)
                step = "close"
                with self._phase("close"):
                    self._close()
                step = "pull"
                with self._phase("pull"):
                    analysis = self._pull()
                outcome = "broken" if analysis["broken"] else (
                    "slipped" if analysis["peak_mN"] >= self.settings.min_peak_mN else "missed"
                )  # fmt: skip
                self._attempts.append(
                    {"attempt": attempt, "outcome": outcome, "peak_mN": analysis["peak_mN"]}
                )
                if outcome != "slipped" or attempt > self.settings.regrip_attempts:
                    break
                attempt += 1
                step = "regrip"
                with self._phase("regrip"):
                    targets = self._regrip(attempt, plan, move, targets, analysis)
            test_s = self._t() - first_image_t
            step = "raise"
            self._raise_grippers(open_first=True)
            return self._finish(outcome, test_s, analysis)
        except BaseException as exc:
            self._on_error(step, exc)
            if isinstance(exc, KeyboardInterrupt):
                raise
            return self._finish("error", None, None, detail=f"{type(exc).__name__}: {exc}")
        finally:
            self.log.close()

    def _capture_and_detect(self, name: str) -> DetectResult:
        images = []
        for camera, cam in zip(("C1", "C2"), self.cameras, strict=True):
            frame = cam.grab()
            self._images += 1
            path = write_png(self.out / f"{name}_{camera.lower()}.png", frame)
            self.log.write("image", self._t(), camera=camera, path=path.name,
                           exposure_ms=cam.exposure_ms)  # fmt: skip
            images.append(frame)
        self._check_time()
        # CPU seconds of the process, not wall time: on a host shared with other work the wall
        # clock counts their share too, the CPU time only this computation's (on an idle host
        # the two agree for this single-threaded code; extra threads only add to CPU time).
        start = time.process_time()
        detection = detect_bond(
            images[0], images[1], self.calib, self.detect_config, self.preprocess
        )
        plan = None
        if detection.fibers is not None:
            plan = plan_grasp(detection.fibers, self.grasp_params, self.calib)
        compute_s = time.process_time() - start
        # The computation is part of the test's time: it passes on the simulated clock too.
        self.clock.advance(compute_s)
        params = {**detect_params(self.detect_config, self.preprocess),
                  **config_to_dict(self.grasp_params)}  # fmt: skip
        result = result_from_detection(detection, params, plan, 0.0)
        write_result(self.out / f"{name}.json", result)
        self.log.write(
            "detection", self._t(), name=name, result=f"{name}.json", compute_s=compute_s,
            legal=result.legal, graspable=result.graspable, reason=result.reason,
            alpha_rad=result.alpha_rad, stage_move=result.stage_move,
            primary_fiber=None if result.grasp is None else result.grasp["primary_fiber"],
            targets=None if result.grasp is None else result.grasp["targets"],
        )  # fmt: skip
        return result

    def _stage_move(self, plan: DetectResult) -> _StageMove:
        """The stage move the run makes for a plan: ``stage_move``, or with its aligned turn."""
        move = plan.stage_move or {"xy_shift_um": [0.0, 0.0], "alpha_rad": plan.alpha_rad or 0.0}
        shift = np.asarray(move["xy_shift_um"], float)
        alpha = float(move["alpha_rad"])
        if plan.grasp is None or plan.fibers_um is None:
            return _StageMove(shift, alpha, alpha, None)
        sections = grasp_sections_rad(
            plan.fibers_um, plan.grasp["primary_fiber"], np.asarray(plan.grasp["primary"]),
            np.asarray(plan.grasp["secondary"]), self.grasp_params.l_grasp_um, self.calib,
            plan.frame,
        )  # fmt: skip
        return _StageMove(shift, stage_turn_rad(self.grasp_params.turn, alpha, sections), alpha,
                          sections)  # fmt: skip

    def _align(self, move: _StageMove) -> None:
        dx, dy = (float(v) for v in move.xy_shift_um)
        misalign = None if move.sections_rad is None else np.rad2deg(
            jaw_misalign_rad(move.sections_rad, move.turn_rad)
        )  # fmt: skip
        self._decision("stage_move", xy_shift_um=[dx, dy], alpha_rad=move.turn_rad,
                       eq9_alpha_rad=move.eq9_rad, turn=self.grasp_params.turn,
                       jaw_misalign_deg=misalign)  # fmt: skip
        if dx or dy:
            x, y = self._stage_xy()
            self.rig.move_xy(x + dx, y + dy)
        self.rig.turn_stage_by(move.turn_rad)
        self._traffic.flush(self.log, self._t())

    def _predicted_targets(self, plan: DetectResult, move: _StageMove) -> dict[str, np.ndarray]:
        """The first plan's targets after the stage move the run makes (result.json's for
        Eq. (9)'s turn, else its points carried through the move)."""
        grasp = plan.grasp or {}
        if move.turn_rad == move.eq9_rad:
            return {k: np.asarray(v) for k, v in grasp["targets"].items()}
        point, direction = stage_axis_um(self.calib, "N")
        points = _to_n(self.calib, plan.frame, np.vstack([grasp["primary"], grasp["secondary"]]))
        after = apply_stage_move(points, move.xy_shift_um, move.turn_rad, point, direction)
        return gripper_targets(self.calib, "N", after[:2], after[2])

    def _decide_targets(
        self,
        plan: DetectResult,
        move: _StageMove,
        again: DetectResult,
        fallback: tuple[str, dict[str, np.ndarray]] | None = None,
        name: str = "detect_2",
    ) -> dict[str, np.ndarray]:
        """The targets from the re-detection ``again`` when it is aligned, else ``fallback``
        (its source and targets; None: the first plan's, carried through the stage move)."""
        if fallback is None:
            fallback = ("detect_1", self._predicted_targets(plan, move))
        source, previous = fallback
        if not again.graspable or again.grasp is None:
            self._decision("targets", source=source, why="re-detection found no grasp")
            return previous
        # The turn the run would still make on the re-detection's plan (Eq. (9)'s or aligned).
        further = float(np.degrees(self._stage_move(again).turn_rad))
        if abs(further) > self.settings.align_tol_deg:
            why = f"re-detection asks for a further turn of {further:.1f} deg"
            self._decision("targets", source=source, why=why)
            return previous
        grasp = again.grasp
        # Aligned: the re-detected points are where the jaws go, without a further turn.
        points = _to_n(self.calib, again.frame,
                       np.vstack([grasp["primary"], grasp["secondary"]]))  # fmt: skip
        depth: dict[str, Any] = {"fused": False}
        if self.settings.fuse_depth and plan.fibers_um is not None and plan.stage_move:
            point, direction = stage_axis_um(self.calib, "N")
            carried = [
                apply_stage_move(_to_n(self.calib, plan.frame, f), move.xy_shift_um,
                                 move.turn_rad, point, direction)
                for f in plan.fibers_um.values()
            ]  # fmt: skip
            z_first = fused_heights(points, carried, max_xy_um=self.settings.fuse_max_xy_um)
            fused = ~np.isnan(z_first)
            depth = {"fused": fused.tolist(), "z_detect_2_um": points[:, 2].copy(),
                     "z_detect_1_um": np.where(fused, z_first, points[:, 2])}  # fmt: skip
            points[fused, 2] = (points[fused, 2] + z_first[fused]) / 2
        targets = gripper_targets(self.calib, "N", points[:2], points[2])
        self._decision("targets", source=name, targets=targets, depth=depth)
        return targets

    def _approach_all(self, targets: dict[str, np.ndarray]) -> None:
        # The whole approach is checked before the first gripper moves: a plan whose last move
        # would be refused must not leave two grippers down at the bond.
        moves, problems = self._check_moves(targets)
        if problems:
            self._decision("approach_check", moves=moves, problems=problems)
            raise ApproachError("; ".join(problems))
        for name in ("N", "S", "W"):
            self._approach(name, targets[name])

    def _regrip(
        self,
        attempt: int,
        plan: DetectResult,
        move: _StageMove,
        previous: dict[str, np.ndarray],
        analysis: dict[str, Any],
    ) -> dict[str, np.ndarray]:
        """After a slip: open, rise, withdraw, re-detect and re-plan; the next targets.

        The grippers withdraw to where they waited before the run (the first detection's view,
        jaws out of the field), so the new images show the bond as the first ones did. The
        re-detection's plan gives the targets as after the turn (aligned within
        ``align_tol_deg``, heights fused with the first detection's); else the previous
        closing's targets are taken again. The stage is not moved.
        """
        self.log.write(
            "attempt", self._t(), attempt=attempt, of=1 + self.settings.regrip_attempts,
            why=f"slipped: peak {analysis['peak_mN']:.3f} mN and no break in the curve",
            previous_peak_mN=analysis["peak_mN"],
        )  # fmt: skip
        self.rig.open_grippers(["N", "S", "W"])
        # The force channel is read with the jaws open: the load is off before the next pull
        # (its baseline is fitted again from that pull's own first samples).
        self.force.read()
        self._raise_grippers(open_first=False)
        for name in ("W", "S", "N"):  # the reverse of the approach
            self._approach(name, self._waiting[name])
        name = f"detect_{attempt + 1}"
        again = self._capture_and_detect(name)
        return self._decide_targets(
            plan, move, again, (f"attempt {attempt - 1}", previous), name=name
        )

    def _approach(self, name: str, target: np.ndarray) -> None:
        self._check_time()
        if self.settings.motion == "axis-by-axis":
            self.rig.move_manipulator(name, [float(v) for v in target], order="xyz")
        else:
            m = self.rig.manipulators[name]
            z_safe = self.settings.safe_z_um.get(name, float(m.position_um()[2]))
            if m.position_um()[2] < z_safe:
                self.rig.move_axis(name, "z", z_safe)
            self.rig.move_axes_together(name, {"x": float(target[0]), "y": float(target[1])})
            self.rig.move_axis(name, "z", float(target[2]))
        self._traffic.flush(self.log, self._t())
        self.log.write("moved", self._t(), gripper=name, target_um=target)

    def _close(self) -> None:
        shift, turn = self._sample_pose()
        for name in ("N", "S", "W"):
            sensor = self.rig.manipulators[name].position_um()
            self.log.write("grip", self._t(), gripper=name, sensor_um=sensor,
                           sample_shift_um=shift, sample_turn_rad=turn)  # fmt: skip
        self.rig.close_grippers(["N", "S", "W"])
        self._traffic.flush(self.log, self._t())

    def _pull(self) -> dict[str, Any]:
        self.log.write("pull", self._t(), resumable=False, pull_um=self.settings.pull_um)
        samples: list[tuple[float, float]] = list(self.force.read())
        m = self.rig.manipulators["W"]
        k, sign = _axis_towards(m.common_from_sensor[:, :3], np.array([-1.0, 0.0, 0.0]))
        axis = m.axes[k]
        x0 = axis.position()
        positions: list[tuple[float, float]] = [(self._t(), 0.0)]

        def sample() -> None:
            positions.append((self._t(), abs(axis.position() - x0)))
            samples.extend(self.force.read())

        self.rig.move_axis("W", AXES[k], x0 + sign * self.settings.pull_um, on_poll=sample)
        sample()
        t_pos, x_pos = np.array(positions).T
        t_f, f = np.array(samples).T
        t_f = t_f - self._t0  # the sensor stamps on the clock; the log counts from the start
        x_f = np.interp(t_f, t_pos, x_pos)
        self._traffic.flush(self.log, self._t())
        self.log.write("force", self._t(), axis=f"W.{AXES[k]}",
                       samples=np.c_[t_f, x_f, f].round(6))  # fmt: skip
        analysis = self.analyse(t_f, x_f, f)
        self.log.write("pull_analysis", self._t(), **analysis)
        return analysis

    def _dry_run(self, plan: DetectResult, move: _StageMove) -> RunOutcome:
        """Check every planned move against the soft limits and keep-out boxes; move nothing."""
        moves, problems = self._check_moves(self._predicted_targets(plan, move))
        stage_move = {"xy_shift_um": move.xy_shift_um, "alpha_rad": move.turn_rad}
        self._decision("dry_run", stage_move=stage_move, moves=moves, problems=problems)
        self._traffic.flush(self.log, self._t())
        outcome = "error" if problems else "planned"
        return self._finish(outcome, None, None, detail="; ".join(problems))

    def _check_moves(
        self, targets: dict[str, np.ndarray]
    ) -> tuple[list[dict[str, Any]], list[str]]:
        """Every segment of the approach from the present positions, and what fails its checks."""
        positions = {n: m.position_um() for n, m in self.rig.manipulators.items()}
        problems = []
        moves = []
        for name in ("N", "S", "W"):
            m = self.rig.manipulators[name]
            for segment in _segments(self.settings, name, positions[name], targets[name]):
                start, end, axes = segment
                moves.append({"gripper": name, "from_um": start, "to_um": end, "axes": axes})
                for k, axis in enumerate(m.axes):
                    lo, hi = axis.limits
                    if not lo <= end[k] <= hi:
                        problems.append(f"{axis.name}: {end[k]:.1f} µm outside [{lo}, {hi}]")
                others = [KeepOut(o, self.rig.manipulators[o].to_common(positions[o]),
                                  self.rig.manipulators[o].keep_out_half_um)
                          for o in positions if o != name]  # fmt: skip
                mover = KeepOut(name, m.to_common(start), m.keep_out_half_um)
                try:
                    if len(axes) == 1:
                        check_segment(mover, m.to_common(end), others)
                    else:
                        corners = [m.to_common(np.where([b == "1" for b in f"{i:03b}"], end, start))
                                   for i in range(8)]  # fmt: skip
                        check_region(mover, np.array(corners), others)
                except RigError as exc:
                    problems.append(str(exc))
                positions[name] = end
        return moves, problems

    # --- helpers ------------------------------------------------------------------------------

    def _t(self) -> float:
        return self.clock.now() - self._t0

    @contextmanager
    def _phase(self, name: str) -> Iterator[None]:
        start = self._t()
        self.log.write("step", start, step=name, done=False)
        yield
        seconds = self._t() - start
        self._phase_s[name] = self._phase_s.get(name, 0.0) + seconds  # a re-grip's add up
        self._traffic.flush(self.log, self._t())
        self.log.write("step", self._t(), step=name, done=True, seconds=seconds)

    def _decision(self, what: str, **fields: Any) -> None:
        self.log.write("decision", self._t(), what=what, **fields)

    def _stage_xy(self) -> np.ndarray:
        return np.array([self.rig.xy[0].position(), self.rig.xy[1].position()])

    def _sample_pose(self) -> tuple[np.ndarray, float]:
        """xy shift (frame N's x, y) and turn since the first stereo pair, from the readings."""
        assert self._stage0 is not None
        xy0, a0 = self._stage0
        return self._stage_xy() - xy0, self.rig.rotary.position() - a0

    def _check_time(self) -> None:
        if self._deadline is not None and time.monotonic() > self._deadline:
            raise TimeoutError(f"the run took longer than {self.settings.timeout_s} s")

    def _on_error(self, step: str, exc: BaseException) -> None:
        logger.error("run stopped in step %s: %s", step, exc)
        failed = self.rig.stop_all()
        self._traffic.flush(self.log, self._t())
        self.log.write("error", self._t(), step=step, error=type(exc).__name__,
                       message=str(exc), not_stopped=failed)  # fmt: skip
        if isinstance(exc, TransportError) or failed:
            self.log.write("decision", self._t(), what="raise",
                           done=False, why="the controller does not answer")  # fmt: skip
            return
        try:
            self._raise_grippers(open_first=False)
        except (RigError, OSError) as again:
            self.log.write("decision", self._t(), what="raise", done=False, why=str(again))

    def _raise_grippers(self, *, open_first: bool) -> None:
        if open_first:
            self.rig.open_grippers(["N", "S", "W"])
        for name, z_safe in self.settings.safe_z_um.items():
            if self.rig.manipulators[name].position_um()[2] < z_safe:
                self.rig.move_axis(name, "z", z_safe)
        self._traffic.flush(self.log, self._t())
        self.log.write("decision", self._t(), what="raise", done=True)

    def _finish(self, outcome: str, test_s: float | None, pull: dict[str, Any] | None,
                *, detail: str = "") -> RunOutcome:  # fmt: skip
        self.log.write("end", self._t(), outcome=outcome, phases_s=self._phase_s,
                       test_s=test_s, detail=detail, attempts=self._attempts)  # fmt: skip
        return RunOutcome(outcome, dict(self._phase_s), test_s, pull, detail, tuple(self._attempts))


def fused_heights(
    points_um: np.ndarray, fibres_um: list[np.ndarray], *, max_xy_um: float
) -> np.ndarray:
    """The height of each point on the nearest of other views' fibres, in xy; NaN if none near.

    The fibres are another stereo reconstruction of the same bond carried into the points'
    pose; each point's height there is interpolated along the fibre segment nearest to it in
    xy (a grasp point lies at least d_a from the other fibre, so the nearest is its own).

    Parameters
    ----------
    points_um : (K, 3) points, frame N.
    fibres_um : (M_i, 3) polylines in the same frame and pose.
    max_xy_um : points farther than this in xy from every fibre get NaN.

    Returns
    -------
    (K,) µm heights.
    """
    out = np.full(len(points_um), np.nan)
    for i, p in enumerate(np.asarray(points_um, float)):
        best = max_xy_um
        for line in fibres_um:
            a, b = line[:-1], line[1:]
            ab = (b - a)[:, :2]
            t = np.einsum("ij,ij->i", p[:2] - a[:, :2], ab) / np.maximum((ab * ab).sum(1), 1e-12)
            t = np.clip(t, 0.0, 1.0)
            q = a + t[:, None] * (b - a)
            d = np.linalg.norm(q[:, :2] - p[:2], axis=1)
            k = int(np.argmin(d))
            if d[k] <= best:
                best, out[i] = float(d[k]), float(q[k, 2])
    return out


def _to_n(calib: Calibration, frame: str, points_um: np.ndarray) -> np.ndarray:
    points = np.asarray(points_um, float).reshape(-1, 3)
    return points.copy() if frame == "N" else transfer_points(calib, points, frame, "N")


def _axis_towards(R: np.ndarray, direction: np.ndarray) -> tuple[int, float]:
    """The sensor axis (index, sign) of a manipulator most nearly along a common-frame direction."""
    along = R.T @ direction
    k = int(np.argmax(np.abs(along)))
    return k, float(np.sign(along[k]))


def _segments(settings: RunSettings, name: str, start: np.ndarray, target: np.ndarray):
    """The planned moves of one gripper: (start, end, axes moved) per segment."""
    out = []
    p = np.asarray(start, float).copy()
    if settings.motion == "axis-by-axis":
        for k in range(3):
            q = p.copy()
            q[k] = target[k]
            out.append((p, q, AXES[k]))
            p = q
        return out
    z_safe = settings.safe_z_um.get(name, float(p[2]))
    if p[2] < z_safe:
        q = p.copy()
        q[2] = z_safe
        out.append((p, q, "z"))
        p = q
    q = p.copy()
    q[:2] = target[:2]
    out.append((p, q, "xy"))
    p = q
    q = p.copy()
    q[2] = target[2]
    out.append((p, q, "z"))
    return out
