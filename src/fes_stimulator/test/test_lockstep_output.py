"""
Lockstep: only a command's answer moves the output, and commands are judged by their stamps.

In lockstep (use_sim_time) the stimulator's timer, which runs on the steady wall clock, applies
the command timeout (hold, ramp-down) and the latches but not the rise toward a new target: the
rise over a period is applied at the period's command. So each command gives exactly one output
message, and what it says does not depend on when, in wall time, the timer ran. In real time the
timer moves the rise as before. No ROS here: the envelope, the command filter and the core on
the in-process guardian logic and emulated device.
"""

from fes_common.contract import DEVICE_LIMITS
from fes_common.testing import load_test_helper
from fes_stimulator.envelope import EnvelopeConfig, EnvelopeState, SafetyEnvelope
from fes_stimulator.stimulator_core import CommandFilter, FilterConfig

loopback_rig = load_test_helper(__file__, 'loopback_rig')
Rig = loopback_rig.Rig
STANDING = loopback_rig.STANDING
PERIOD_S = 0.01
RISE_US_S = 2000.0
TARGET = [300.0, 0.0, 0.0, 0.0, 300.0, 0.0, 0.0, 0.0]
CURRENT = [100.0, 0.0, 0.0, 0.0, 100.0, 0.0, 0.0, 0.0]


def envelope() -> SafetyEnvelope:
    config = EnvelopeConfig(max_pulse_width_us=[400.0] * 8, max_current_ma=[120.0] * 8,
                            device=DEVICE_LIMITS['sciencemode2'],
                            rise_pulse_width_us_s=RISE_US_S, rise_current_ma_s=1e5,
                            command_timeout_s=0.1, hold_s=0.5, ramp_down_s=1.0)
    env = SafetyEnvelope(config)
    env.rearm()
    return env


def at_commands(ticks_per_period: int, periods: int = 30) -> list:
    """Command TARGET every period, tick (no rise) in between; return the outputs at commands."""
    env = envelope()
    outputs = []
    for k in range(periods):
        t = k * PERIOD_S
        for i in range(ticks_per_period if k else 0):
            # The timer within the period before, the last time at this period's start (the
            # clock has reached it, the command not yet).
            env.output(t - PERIOD_S + PERIOD_S * (i + 1) / ticks_per_period, rise=False)
        env.command(t, TARGET, CURRENT)
        outputs.append(env.output(t)[0])
    return outputs


def test_the_output_at_each_command_does_not_depend_on_the_ticks_between() -> None:
    quiet = at_commands(0)
    assert at_commands(1) == quiet and at_commands(7) == quiet
    # The rise is applied at the commands: 2000 us/s over each 10 ms period, 20 us a command.
    widths = [w[0] for w in quiet]
    # (Floored to whole us on the way out: within 1 us of the bound, never above it.)
    bound = [min(300.0, RISE_US_S * PERIOD_S * k) for k in range(len(widths))]
    assert all(b - 1.0 <= w <= b for w, b in zip(widths, bound)), widths


def test_without_the_rise_the_timer_still_holds_then_ramps_down() -> None:
    # Both: 0.2 s of commands, then silence judged by outputs without the rise (lockstep's
    # timer) and with it (real time's): the same hold, then the same linear ramp.
    results = []
    for rise in (False, True):
        env = envelope()
        for k in range(20):
            env.command(k * PERIOD_S, TARGET, CURRENT)
            env.output(k * PERIOD_S)
        trace = [(env.output(0.19 + k * PERIOD_S, rise=rise)[0][0], env.state)
                 for k in range(200)]
        results.append(trace)
    assert results[0] == results[1]
    states = [state for _, state in results[0]]
    assert EnvelopeState.HOLDING in states and states[-1] == EnvelopeState.RAMPING_DOWN
    widths = [w for w, _ in results[0]]
    assert widths[0] == widths[40] and widths[-1] < widths[0] and widths[-1] == min(widths)


def test_no_rise_is_owed_for_time_spent_holding() -> None:
    env = envelope()
    for k in range(10):
        env.command(k * PERIOD_S, [100.0] * 8, [100.0] * 8)
        env.output(k * PERIOD_S)
    # Silence: the timer holds the output for 0.5 s.
    for k in range(10, 40):
        env.output(k * PERIOD_S, rise=False)
    assert env.state == EnvelopeState.HOLDING
    held = env.output(0.39, rise=False)[0][0]
    assert held == 100.0
    # The next command may rise by one period's worth from there, not by the whole silence's.
    env.command(0.40, [400.0] * 8, [100.0] * 8)
    assert env.output(0.40)[0][0] <= held + RISE_US_S * PERIOD_S + 1e-9


def test_a_time_that_is_not_a_number_never_allows_a_rise() -> None:
    env = envelope()
    env.command(0.0, TARGET, CURRENT)
    assert env.output(float('nan'))[0] == [0.0] * 8
    assert env.output(float('nan'), rise=False)[0] == [0.0] * 8


def rising(lockstep: bool) -> Rig:
    rig = Rig('sciencemode2', lockstep=lockstep, rise_pulse_width_us_s=RISE_US_S)
    rig.start()
    return rig


def record(rig: Rig) -> list:
    """Return the list of every message the rig's core sends its device I/O from now on."""
    sent = []
    send = rig.port.send

    def recorded(message: dict) -> bool:
        sent.append(dict(message))
        return send(message)

    rig.port.send = recorded
    return sent


def test_lockstep_ticks_between_commands_send_nothing_while_rising() -> None:
    rig = rising(lockstep=True)
    rig.command([0.0] * 8, [0.0] * 8)
    sent = record(rig)
    for _ in range(10):
        # The timer runs several times a period (its steady clock against a slower sim time).
        for _ in range(4):
            rig.step(PERIOD_S / 4)
        rig.command(TARGET, CURRENT)
    outputs = [m for m in sent if m['op'] == 'output']
    # Exactly one output message per command, each the answer to its command, rising by at
    # most the bound over the period (2000 us/s: 20 us).
    assert len(outputs) == 10 and all(m['answer'] for m in outputs), outputs
    widths = [m['w'][0] for m in outputs]
    assert all(20 * k - 1 <= w <= 20 * k for k, w in enumerate(widths, start=1)), widths
    assert rig.delivered()[0] == widths[-1]


def test_real_time_ticks_still_move_the_rise() -> None:
    rig = rising(lockstep=False)
    rig.command(TARGET, CURRENT)
    answered = rig.core.last_answer[0][0]
    sent = record(rig)
    for _ in range(4):
        rig.step(PERIOD_S / 4)
    outputs = [m for m in sent if m['op'] == 'output']
    assert outputs and not any(m['answer'] for m in outputs)
    assert outputs[-1]['w'][0] > answered


def test_lockstep_silence_still_holds_then_ramps_down_on_the_timer() -> None:
    rig = rising(lockstep=True)
    rig.advance(0.3, TARGET, CURRENT)
    level = rig.delivered()[0]
    assert level > 0
    rig.advance(0.5)          # silence: timeout, then the hold
    assert rig.core.envelope.state == EnvelopeState.HOLDING and rig.delivered()[0] == level
    rig.advance(0.6)          # then the ramp, written by the timer
    assert rig.core.envelope.state == EnvelopeState.RAMPING_DOWN
    assert 0 < rig.delivered()[0] < level
    rig.advance(1.0)
    assert rig.delivered()[0] == 0.0


def test_lockstep_commands_are_judged_by_the_phase_in_force_at_their_stamp() -> None:
    STANDING_UP, STANDING_ = 1, 2
    for order in ('transition first', 'command first'):
        command_filter = CommandFilter(FilterConfig(), by_stamp=True)
        command_filter.heard(STANDING_UP, 5.0)
        # The transition is decided on the sample stamped 7.83: that sample's command still
        # names STANDING_UP, and passes whichever of the two the node took first.
        if order == 'transition first':
            command_filter.heard(STANDING_, 7.83)
        assert command_filter.check(7.83, 7.83, 'ramp', STANDING_UP, 10) == '', order
        if order == 'command first':
            command_filter.heard(STANDING_, 7.83)
        # The next sample runs in STANDING; one naming STANDING_UP now is refused.
        assert command_filter.check(7.84, 7.84, 'pid', STANDING_, 0) == ''
        assert command_filter.check(7.85, 7.85, 'ramp', STANDING_UP, 11).startswith('phase 1')
        # At the transition's own stamp the new phase passes too (one decided between samples).
        assert command_filter.check(7.85, 7.83, 'other', STANDING_, 0) == ''
    # In real time: the current phase only, as it arrived.
    real_time = CommandFilter(FilterConfig())
    real_time.heard(STANDING_UP, 5.0)
    real_time.heard(STANDING_, 7.83)
    assert real_time.check(7.83, 7.83, 'ramp', STANDING_UP, 10).startswith('phase 1 is not')


def test_lockstep_estop_still_latches_on_arrival() -> None:
    rig = rising(lockstep=True)
    rig.advance(0.2, TARGET, CURRENT)
    assert rig.delivered()[0] > 0
    rig.core.set_phase(rig.t, 7, stamp_s=rig.t + 5.0)   # ESTOP, whatever its stamp
    assert rig.core.envelope.state == EnvelopeState.ESTOP
    assert rig.command(TARGET, CURRENT) != ''
    rig.advance(0.2)
    assert rig.delivered()[0] == 0.0
