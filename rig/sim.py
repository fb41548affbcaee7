"""The simulated platform: MCS and Navitar emulators on in-process ptys, driven by a real ``Rig``.

Everything below the serial link is emulated, everything above it is the production driver,
so a run rehearsed here sends exactly the bytes it would send to the hardware.
"""

from __future__ import annotations

from pathlib import Path

from rig.config import RigConfig, load_rig_config
from rig.emulate.clock import RealClock, StepClock
from rig.emulate.mcs import McsEmulator, platform_channels
from rig.emulate.navitar import NavitarEmulator
from rig.emulate.serve import EmulatorServer, FaultInjector
from rig.platform import Rig
from rig.transport import TrafficLog

SIMULATED_CONFIG = Path(__file__).parent / "configs" / "simulated.toml"


class SimulatedRig:
    """Emulators on ptys and a ``Rig`` wired to them; a context manager.

    Parameters
    ----------
    config
        Rig config (its ports are replaced); the simulated platform's config when None.
    clock
        The emulators' clock; real time scaled by 4 when None (motion 4x faster than life).
    traffic
        Where the exchanges are recorded.
    faults
        Optional fault injection on the MCS replies.
    """

    def __init__(
        self,
        config: RigConfig | None = None,
        *,
        clock: RealClock | StepClock | None = None,
        traffic: TrafficLog | None = None,
        faults: FaultInjector | None = None,
    ) -> None:
        self.config = load_rig_config(SIMULATED_CONFIG) if config is None else config
        self.clock = RealClock(scale=4.0) if clock is None else clock
        self.mcs_emulator = McsEmulator(platform_channels(), self.clock)
        self.navitar_emulator = NavitarEmulator(self.clock)
        self.mcs_server = EmulatorServer.on_pty(self.mcs_emulator, faults=faults)
        self.navitar_server = EmulatorServer.on_pty(self.navitar_emulator)
        try:
            self.rig = Rig.open(
                self.config,
                traffic=traffic,
                mcs_port=self.mcs_server.url,
                navitar_port=self.navitar_server.url,
            )
        except BaseException:
            self.mcs_server.stop()
            self.navitar_server.stop()
            raise

    def close(self) -> None:
        """Close the rig's links and stop the emulators."""
        self.rig.close()
        self.mcs_server.stop()
        self.navitar_server.stop()

    def __enter__(self) -> SimulatedRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
