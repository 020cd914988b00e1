"""
The stimulator's logic in one process: core, guardian logic, link, and an emulated device.

Not a test module (no test_ prefix): the tests load it by path (pytest runs in importlib mode,
where test directories are not on sys.path). The node's clock (``t``) and the wall clock of the
device I/O (``wall``) advance together unless a test moves one alone.
"""

from typing import List, Optional

from fes_common.contract import DEVICE_LIMITS
from fes_stimulator.device_emulator import make_device
from fes_stimulator.envelope import EnvelopeConfig, SafetyEnvelope
from fes_stimulator.guardian import Guardian, GuardianConfig, LocalPort
from fes_stimulator.link import LinkConfig, StimulatorLink
from fes_stimulator.stimulator_core import CommandFilter, FilterConfig, StimulatorCore
from fes_stimulator.transport import LoopbackTransport

PROTOCOLS = ['sciencemode1', 'sciencemode2']
ACTIVE = [0, 1, 2, 4, 5, 6]
WIDTH_LIMITS = [320.0, 250.0, 250.0, 0.0, 300.0, 200.0, 180.0, 0.0]
CURRENT_LIMITS = [110.0, 100.0, 90.0, 0.0, 120.0, 80.0, 60.0, 0.0]
STANDING = 2
DT = 1.0 / 128.0


class Rig:
    """A core and its guardian logic on a loopback to an emulated device, on simulated clocks."""

    def __init__(self, protocol: str, link_overrides: Optional[dict] = None,
                 guardian_overrides: Optional[dict] = None, lockstep: bool = False,
                 **envelope_overrides) -> None:
        self.protocol = protocol
        self.device = make_device(protocol)
        self.transport = LoopbackTransport(self.device)
        self.opens = 0
        self.vanished = False
        self.t = 0.0
        self.wall = 0.0
        self.sequence = 0
        self.node_stopped = False
        self.logs: List[str] = []
        self.link = StimulatorLink(LinkConfig(protocol, ACTIVE, **(link_overrides or {})),
                                   self._open)
        settings = {'max_pulse_width_us': WIDTH_LIMITS, 'max_current_ma': CURRENT_LIMITS,
                    'device': DEVICE_LIMITS[protocol], 'rise_pulse_width_us_s': 1e5,
                    'rise_current_ma_s': 1e5, 'rise_charge_nc_s': 1e8, 'command_timeout_s': 0.1,
                    'hold_s': 0.5,
                    'ramp_down_s': 1.0}
        settings.update(envelope_overrides)
        self.envelope = SafetyEnvelope(EnvelopeConfig(**settings))
        config = self.envelope.config
        self.guardian = Guardian(
            GuardianConfig(link=self.link.config, port='loopback',
                           command_timeout_s=config.command_timeout_s, hold_s=config.hold_s,
                           ramp_down_s=config.ramp_down_s,
                           min_pulse_width_us=DEVICE_LIMITS[protocol].min_pulse_width_us,
                           **(guardian_overrides or {})),
            self.link, lambda: self.node_stopped, self.logs.append)
        self.port = LocalPort(self.guardian, lambda: self.wall)
        self.core = StimulatorCore(self.envelope, self.port,
                                   CommandFilter(FilterConfig(), by_stamp=lockstep),
                                   20.0, [50.0] * 8, 2.0, lockstep=lockstep)

    def _open(self) -> LoopbackTransport:
        if self.vanished:
            raise OSError('No such file or directory')
        self.opens += 1
        self.transport.broken = None
        return self.transport

    def step(self, dt: float = DT, node: bool = True) -> None:
        """Advance both clocks by ``dt``: the guardian ticks, and the node's timer if ``node``."""
        self.t += dt
        self.wall += dt
        self.transport.t_s = self.wall
        self.port.tick(self.wall)
        if node:
            self.core.tick(self.t)

    def advance(self, seconds: float, width: Optional[List[float]] = None,
                current: Optional[List[float]] = None, node: bool = True,
                check=None) -> None:
        """Step every DT for ``seconds`` (commanding, if given); call ``check`` at each step."""
        end = self.t + seconds
        while self.t < end - 1e-12:
            self.step(node=node)
            if width is not None and node:
                self.command(width, current)
            if check is not None:
                check()

    def command(self, width: List[float], current: List[float]) -> str:
        self.sequence += 1
        return self.core.command(self.t, self.t, 'test', STANDING, self.sequence, width,
                                 current)

    def start(self) -> None:
        self.advance(1.0)
        assert self.core.io.connected, self.core.io
        ok, message = self.core.activate(self.t)
        assert ok, message
        self.core.set_phase(self.t, STANDING)
        self.advance(0.05)

    def delivered(self) -> List[float]:
        """Return what the emulated device delivers now (pulse widths)."""
        return self.device.delivering.pulse_width_us

    def check_claims(self) -> None:
        """
        Check that what stim/state reports as confirmed is never below the device's output.

        (Above it only for a device that stopped on its own and has not said so yet.)
        """
        io = self.core.io
        reported = self.core.delivered()[0]
        if self.core.output_confirmed():
            assert all(r >= d for r, d in zip(reported, self.delivered())), \
                (reported, self.delivered(), io)


def stimulating(protocol: str, width: float = 200.0, current: float = 50.0) -> Rig:
    """Return a rig that has been stimulating at ``width`` on every channel for 0.3 s."""
    rig = Rig(protocol)
    rig.start()
    rig.advance(0.3, [width] * 8, [current] * 8, check=rig.check_claims)
    return rig
