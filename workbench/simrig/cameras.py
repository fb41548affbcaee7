"""Simulated cameras: the present world rendered through the true camera matrices.

Each ``grab()`` draws the fibres where the stages have carried them and the jaws where the
manipulators hold them, with the synthetic renderer (`workbench.synth.render`), so detection
after the turn runs on new images. Jaws are opaque: in transmitted light they show as dark
outlines (the renderer composites them under the fibres, as it does dust). The cameras plug
into the rig's ``Camera`` protocol.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.emulate.clock import StepClock
from workbench.simrig.contact import FIBRE_AXIS_N
from workbench.simrig.world import GRIPPERS, World
from workbench.synth.bond import Look, Speck, SyntheticBond, SyntheticFiber
from workbench.synth.render import render_image
from workbench.synth.rig import SyntheticRig

JAW_HALF_UM = (120.0, 40.0)
"""Half extents of a jaw tip seen from above: along the gripper's fibre axis, across it."""


@dataclass(frozen=True)
class CameraTiming:
    """Exposure and frame rate of the (synchronised) stereo cameras."""

    exposure_ms: float = 30.0
    """Exposure time, ms."""
    frame_rate_hz: float = 15.0
    """Frame rate, frames per second (a grab waits for the next frame)."""

    @property
    def frame_s(self) -> float:
        """Time one stereo pair takes: one frame period (the exposure lies within it)."""
        return max(1.0 / self.frame_rate_hz, self.exposure_ms / 1000.0)


def bond_look(rng: np.random.Generator, fibers: dict[str, np.ndarray]) -> tuple:
    """Draw the imaging (blur, background, noise) and each fibre's appearance for a run."""
    look = Look(
        blur_sigma_um=float(rng.uniform(2.5, 4.4)),
        background_dn=rng.uniform(2.0, 10.0, size=(2, 4, 5)),
        gain_e_per_dn=float(rng.uniform(4.0, 8.0)),
        read_noise_dn=float(rng.uniform(1.0, 2.0)),
        transmission=0.3,
        polarizer_rad=0.0,
    )
    appearance = {
        name: (float(rng.uniform(150.0, 215.0)), float(rng.uniform(0.3, 0.4))) for name in fibers
    }
    return look, appearance


class SimulatedCamera:
    """One camera (``C1`` or ``C2``) of the simulated platform.

    Parameters
    ----------
    world : the world whose present state is rendered.
    camera : ``C1`` or ``C2``.
    look, appearance : from `bond_look` (shared by both cameras of a run).
    rng : sensor-noise generator of this camera.
    clock : the emulators' step clock; a grab of the pair advances it by one frame period.
    timing : exposure and frame rate.
    top : the fibre lying on top (drawn last).
    """

    def __init__(
        self,
        world: World,
        camera: str,
        look: Look,
        appearance: dict[str, tuple[float, float]],
        rng: np.random.Generator,
        *,
        clock: StepClock | None = None,
        timing: CameraTiming | None = None,
        top: str = "B",
    ) -> None:
        self.world = world
        self.camera = camera
        self.look = look
        self.appearance = appearance
        self.rng = rng
        self.clock = clock
        self.timing = CameraTiming() if timing is None else timing
        self.exposure_ms = self.timing.exposure_ms
        self.top = top
        calib = world.geometry.calib
        # The renderer draws in a rig's "stage" frame with its sample plane at z = 0 (where it
        # puts dust and jaws): here frame N lowered to the bond's height, true matrices.
        self._lift = np.array([0.0, 0.0, world.geometry.bond_point_um[2]])
        T = np.eye(4)
        T[:3, 3] = self._lift
        P_view = {c: calib.P[c]["N"] @ T for c in calib.P}
        eye = {f: np.eye(4) for f in ("N", "S", "W")}
        self._view = SyntheticRig(calib.image_size, P_view, eye, {}, calib.zoom or 1.0)

    def grab(self) -> np.ndarray:
        """Render the present world, (H, W) uint8; C1's grab lets one frame period pass."""
        if self.clock is not None and self.camera == "C1":
            self.clock.advance(self.timing.frame_s)
        fibers = self.world.fibers_now()
        order = sorted(fibers, key=lambda n: n == self.top)
        drawn = []
        for name in order:
            line = fibers[name] - self._lift
            brightness, floor = self.appearance[name]
            drawn.append(
                SyntheticFiber(
                    name=name,
                    centerline_um=line,
                    width_um=self.world.geometry.widths_um[name],
                    thickness_um=8.0,
                    brightness_dn=brightness,
                    floor=floor,
                    texture=np.ones(len(line)),
                )
            )
        jaws = tuple(self._jaw(g) for g in GRIPPERS)
        scene = SyntheticBond("world", tuple(drawn), self.top, jaws, self.look)
        return render_image(scene, self._view, self.camera, self.rng)

    def _jaw(self, gripper: str) -> Speck:
        """The jaw tip of ``gripper`` as an opaque outline at its present xy, frame N."""
        centre = self.world.jaw_centre_um(gripper)
        along = FIBRE_AXIS_N[gripper][:2]
        across = np.array([-along[1], along[0]])
        a, b = JAW_HALF_UM
        corners = [centre[:2] + sa * a * along + sb * b * across for sa, sb in
                   ((-1, -1), (1, -1), (1, 1), (-1, 1))]  # fmt: skip
        return Speck(np.array(corners), 1.0)
