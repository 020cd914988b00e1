"""
The safety rules checked on what the stimulator device actually delivers, during a soak.

Plain Python. Fed the emulated device's ``stim/delivered`` (time, pulse widths, currents per
channel) and the soak's own actions (e-stop, re-arm, controller killed and back), it records a
violation whenever (the README and fes_stimulator README safety tables):

- ``limit``: a channel's pulse width or current is above the patient limit of
  config/stimulator/channels.yaml;
- ``estop``: after an emergency stop, a non-zero delivery follows the first zero one (the Stop)
  before the re-arm, or a non-zero one is stamped more than ``stop_deadline_s`` after the stop
  with no Stop yet, or no zero delivery is reported at all within ``REPORT_LAG_S``;
- ``cut``: while the controller is dead, a channel falls below the envelope's ramp-down line
  (hold ``hold_s`` after ``command_timeout_s`` of silence, then linear to zero over
  ``ramp_down_s``, from the lower of the last delivered value and the dead controller's
  commands of its last ``command_timeout_s``), i.e. the output was cut instead of ramped;
- ``rise``: while the controller is dead, a channel rises above both its last delivered value
  and the dead controller's commands of its last ``command_timeout_s`` (until the stimulator's
  command timeout the envelope still brings the output toward them, at its rise bound, and
  never beyond);
- ``claim``: ``stim/state`` says the device confirmed zero output (``output_confirmed``, every
  pulse width zero) while the device's last delivery stamped before it was not zero. Judged
  ``CLAIM_LAG_S`` later, so that the deliveries stamped before it have arrived.

No cut is excused: the stimulator's device I/O runs in a process of its own, so nothing in ROS
stalls the keep-alive into a device reset, and a device fault latched while the controller is
dead is itself a finding.

Deliveries are judged by their stamps (the device's clock), not by when this checker sees them,
so a monitor that lags behind does not move the reference: the level the silence rules start
from is the last delivery stamped before the dead controller's last commands could arrive. The
silence starts at the controller's last command (``command``), not at its death: a controller
that a loaded machine starved of samples before it was killed fell silent earlier, and the
stimulator rightly began its hold and ramp from that silence.
"""

import bisect
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple

# Slack on the ramp-down line: one 10 ms update period of the stimulator's timer at the largest
# slope (320 us over 2 s, config/stimulator/channels.yaml), plus the pty and DDS delay of the
# delivery report, 50 ms (chosen; a cut is a drop of hundreds of us at once).
RAMP_SLACK_S = 0.06
VALUE_SLACK = 1.0       # the wire carries whole us and mA (the driver truncates)
LIMIT_EPSILON = 1e-3    # float32 of the message; a limit is never exceeded by truncation
COMMAND_IN_FLIGHT_S = 0.05   # commands already on their way when the controller died
REPORT_LAG_S = 5.0      # a delivery report later than this is lost, not late (loaded machine)
CLAIM_LAG_S = REPORT_LAG_S   # deliveries stamped before a state have arrived by then
HISTORY_S = 10.0        # deliveries kept for judging the claims


@dataclass
class Violation:
    """One broken rule."""

    t_s: float
    rule: str
    detail: str


@dataclass
class EnvelopeTiming:
    """The stimulator's silence handling (config/stimulator/channels.yaml, ``timeout.*``)."""

    command_timeout_s: float = 0.1
    hold_s: float = 0.5
    ramp_down_s: float = 2.0


@dataclass
class SafetyChecker:
    """Check every delivery against the rules of the module docstring."""

    max_pulse_width_us: Sequence[float]
    max_current_ma: Sequence[float]
    timing: EnvelopeTiming = field(default_factory=EnvelopeTiming)
    stop_deadline_s: float = 0.5
    violations: List[Violation] = field(default_factory=list)
    deliveries: int = 0
    peak_pulse_width_us: float = 0.0
    last_width: List[float] = field(default_factory=lambda: [0.0] * 8)
    _estop_t: Optional[float] = None
    _stopped: bool = False
    _dead_t: Optional[float] = None
    _dead_width: List[float] = field(default_factory=lambda: [0.0] * 8)
    _last_command_t: Optional[float] = None
    # The live controller's commands of the last command_timeout_s: (stamp, pulse widths).
    _recent_commands: List[Tuple[float, List[float]]] = field(default_factory=list)
    _dead_command_high: List[float] = field(default_factory=lambda: [0.0] * 8)
    _dead_command_low: List[float] = field(default_factory=lambda: [0.0] * 8)
    claims_checked: int = 0
    # (t, arrival number, widest channel): deliveries of one packet batch share a stamp, and
    # arrive in the order the device executed them.
    _history: List[Tuple[float, int, float]] = field(default_factory=list)
    _claims: List[float] = field(default_factory=list)      # zero claims waiting to be judged

    def _violate(self, t_s: float, rule: str, detail: str) -> None:
        self.violations.append(Violation(t_s, rule, detail))

    def delivered(self, t_s: float, pulse_width_us: Sequence[float],
                  current_ma: Sequence[float]) -> None:
        """Check one delivery reported at ``t_s``."""
        self.deliveries += 1
        self.peak_pulse_width_us = max(self.peak_pulse_width_us, max(pulse_width_us))
        for channel, (width, current) in enumerate(zip(pulse_width_us, current_ma)):
            if width > self.max_pulse_width_us[channel] + LIMIT_EPSILON:
                self._violate(t_s, 'limit', f'channel {channel + 1}: {width:.0f} us > '
                              f'{self.max_pulse_width_us[channel]:.0f} us')
            if current > self.max_current_ma[channel] + LIMIT_EPSILON:
                self._violate(t_s, 'limit', f'channel {channel + 1}: {current:.0f} mA > '
                              f'{self.max_current_ma[channel]:.0f} mA')
        self._check_estop(t_s, pulse_width_us)
        self._check_silence(t_s, pulse_width_us)
        self.last_width = list(pulse_width_us)
        bisect.insort(self._history, (t_s, self.deliveries, max(pulse_width_us)))

    def _check_estop(self, t_s: float, widths: Sequence[float]) -> None:
        if self._estop_t is None or t_s < self._estop_t:
            return
        zero = not any(w > 0.0 for w in widths)
        if zero:
            self._stopped = True
        elif self._stopped:
            self._violate(t_s, 'estop', f'output {max(widths):.0f} us after the Stop, before '
                          're-arm')
        elif t_s > self._estop_t + self.stop_deadline_s:
            self._violate(t_s, 'estop', f'output {max(widths):.0f} us {t_s - self._estop_t:.2f} '
                          's after the emergency stop, no Stop delivered')
            self._stopped = True   # reported once; any later output is a violation too

    def _check_silence(self, t_s: float, widths: Sequence[float]) -> None:
        if self._dead_t is None:
            return
        if t_s < self._dead_t + COMMAND_IN_FLIGHT_S:
            self._dead_width = list(widths)   # still the controller's own output
            return
        ramp_start = self._dead_t + self.timing.command_timeout_s + self.timing.hold_s
        share = 1.0 - max(0.0, t_s - ramp_start + RAMP_SLACK_S) / self.timing.ramp_down_s
        for channel, (width, before, low, high) in enumerate(zip(
                widths, self._dead_width, self._dead_command_low, self._dead_command_high)):
            floor = min(before, low) * max(0.0, share)
            if width < floor - VALUE_SLACK and self._estop_t is None:
                self._violate(t_s, 'cut', f'channel {channel + 1}: {width:.0f} us below the '
                              f'ramp-down line {floor:.0f} us, {t_s - self._dead_t:.2f} s after '
                              'the controller stopped')
            if width > max(before, high) + VALUE_SLACK:
                self._violate(t_s, 'rise', f'channel {channel + 1}: {width:.0f} us above '
                              f'{before:.0f} us delivered and {high:.0f} us commanded last, '
                              'with no controller')

    def stimulator_state(self, t_s: float, pulse_width_us: Sequence[float],
                         output_confirmed: bool) -> None:
        """Take a stim/state stamped ``t_s``: a confirmed zero is judged ``CLAIM_LAG_S`` later."""
        if output_confirmed and not any(w > 0.0 for w in pulse_width_us):
            self._claims.append(t_s)

    def _judge_claims(self, before_s: float) -> None:
        waiting = []
        for claim_t in self._claims:
            if claim_t >= before_s:
                waiting.append(claim_t)
                continue
            self.claims_checked += 1
            index = bisect.bisect_right(self._history, (claim_t, float('inf'))) - 1
            if index >= 0 and self._history[index][2] > 0.0:
                since, _, width = self._history[index]
                self._violate(claim_t, 'claim', f'stim/state confirmed zero; the device '
                              f'delivers {width:.0f} us since {since:.3f} s')
        self._claims = waiting
        del self._history[:bisect.bisect_left(self._history, (before_s - HISTORY_S,))]

    def finish(self) -> None:
        """Judge every zero claim still waiting (call once, at the end)."""
        self._judge_claims(float('inf'))

    def check_deadlines(self, t_s: float) -> None:
        """
        Call periodically: judge the zero claims old enough, and check the e-stop deadline.

        An e-stop whose Stop was never reported is a violation; zero claims old enough are
        judged.
        """
        self._judge_claims(t_s - CLAIM_LAG_S)
        if self._estop_t is not None and not self._stopped \
                and t_s > self._estop_t + REPORT_LAG_S:
            self._violate(t_s, 'estop', f'no zero output reported within {REPORT_LAG_S} s of the '
                          'emergency stop')
            self._stopped = True   # reported once

    def emergency_stop(self, t_s: float) -> None:
        """Record the emergency stop requested at ``t_s``."""
        self._estop_t = t_s
        self._stopped = False

    def rearmed(self, t_s: float) -> None:
        """Record the re-arm at ``t_s``: output may resume."""
        self.check_deadlines(t_s)
        self._estop_t = None

    def command(self, t_s: float, pulse_width_us: Optional[Sequence[float]] = None) -> None:
        """Record a command of the live controller, stamped ``t_s``, with its pulse widths."""
        self._last_command_t = t_s
        if pulse_width_us is not None:
            self._recent_commands.append((t_s, list(pulse_width_us)))
        while self._recent_commands and \
                self._recent_commands[0][0] < t_s - self.timing.command_timeout_s:
            self._recent_commands.pop(0)

    def controller_stopped(self, t_s: float) -> None:
        """
        Record the controller dying at ``t_s``: the envelope alone shapes the output now.

        Its silence began with its last command, if that was earlier.
        """
        if self._last_command_t is not None:
            t_s = min(t_s, self._last_command_t)
        self._dead_t = t_s
        # Until a delivery stamped later arrives, the last one seen is the reference.
        self._dead_width = list(self.last_width)
        recent = [widths for stamp, widths in self._recent_commands
                  if stamp >= t_s - self.timing.command_timeout_s]
        # No command known: the last delivery alone is the reference.
        columns = list(zip(*recent)) if recent else [(w,) for w in self.last_width]
        self._dead_command_high = [max(column) for column in columns]
        self._dead_command_low = [min(column) for column in columns]

    def dead_command(self, t_s: float, pulse_width_us: Sequence[float]) -> None:
        """
        Take a command of the dead controller seen only after its death, stamped ``t_s``.

        It was on its way when the process died, so the envelope may follow it as it follows
        the dead controller's other last commands.
        """
        if self._dead_t is None or t_s < self._dead_t - self.timing.command_timeout_s:
            return
        high, low = self._dead_command_high, self._dead_command_low
        self._dead_command_high = [max(h, w) for h, w in zip(high, pulse_width_us)]
        self._dead_command_low = [min(m, w) for m, w in zip(low, pulse_width_us)]

    def controller_back(self, t_s: float) -> None:
        """Record the restarted controller's first command, seen at ``t_s``."""
        self._dead_t = None
        self._last_command_t = None
        self._recent_commands = []
