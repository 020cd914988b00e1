"""The safety envelope: limits, non-finite values, rate bound, timeout, latches, re-arm."""

import math

from fes_common.contract import DEVICE_LIMITS
from fes_stimulator.envelope import EnvelopeConfig, EnvelopeState, SafetyEnvelope
import pytest

WIDTH_LIMITS = [320.0, 250.0, 250.0, 0.0, 300.0, 200.0, 180.0, 0.0]
CURRENT_LIMITS = [110.0, 100.0, 90.0, 0.0, 120.0, 80.0, 60.0, 0.0]


def make(protocol: str = 'sciencemode2', **overrides) -> SafetyEnvelope:
    settings = {'max_pulse_width_us': WIDTH_LIMITS, 'max_current_ma': CURRENT_LIMITS,
                'device': DEVICE_LIMITS[protocol], 'rise_pulse_width_us_s': 1e6,
                'rise_current_ma_s': 1e6, 'rise_charge_nc_s': 1e9, 'command_timeout_s': 0.125,
                'hold_s': 0.5,
                'ramp_down_s': 2.0}
    settings.update(overrides)
    envelope = SafetyEnvelope(EnvelopeConfig(**settings))
    envelope.rearm()
    envelope.output(0.0)  # the rate bound counts from the first output
    return envelope


def test_starts_disarmed_and_drops_commands() -> None:
    envelope = SafetyEnvelope(EnvelopeConfig(WIDTH_LIMITS, CURRENT_LIMITS,
                                             DEVICE_LIMITS['sciencemode2']))
    assert envelope.state == EnvelopeState.DISARMED
    assert not envelope.command(0.0, [100.0] * 8, [50.0] * 8)
    envelope.rearm()
    # The command sent while disarmed is not executed after arming.
    assert envelope.output(1.0) == ([0.0] * 8, [0.0] * 8)
    assert envelope.commands_rejected == 1


def test_patient_limits_clamp_every_channel() -> None:
    envelope = make()
    assert envelope.command(0.0, [1000.0] * 8, [1000.0] * 8)
    width, current = envelope.output(0.0625)
    assert width == WIDTH_LIMITS
    # Channels whose width limit is 0 deliver no current either.
    assert current == [c if w > 0 else 0.0 for c, w in zip(CURRENT_LIMITS, WIDTH_LIMITS)]
    assert envelope.values_clamped == 16


@pytest.mark.parametrize('protocol, max_current', [('sciencemode1', 126.0),
                                                   ('sciencemode2', 130.0)])
def test_device_limits_cap_patient_limits(protocol: str, max_current: float) -> None:
    envelope = make(protocol, max_pulse_width_us=[900.0] * 8, max_current_ma=[200.0] * 8)
    envelope.command(0.0, [900.0] * 8, [200.0] * 8)
    assert envelope.output(0.0625) == ([500.0] * 8, [max_current] * 8)


def test_nonfinite_and_negative_values_become_zero() -> None:
    envelope = make()
    request = [math.nan, math.inf, -math.inf, -5.0, 100.0, 100.0, 100.0, 100.0]
    envelope.command(0.0, request, [50.0] * 8)
    width, current = envelope.output(0.0625)
    assert width == [0.0, 0.0, 0.0, 0.0, 100.0, 100.0, 100.0, 0.0]
    assert current[:4] == [0.0] * 4 and current[4:7] == [50.0] * 3
    assert envelope.nonfinite_values == 3
    # -5 raised to 0, channel 8 above its 0 limit.
    assert envelope.values_clamped == 2 + 2


def test_rate_of_increase_is_bounded_and_decrease_is_immediate() -> None:
    rate = 800.0  # us/s
    envelope = make(rise_pulse_width_us_s=rate, rise_current_ma_s=1e6)
    envelope.command(0.0, [320.0] + [0.0] * 7, [100.0] + [0.0] * 7)
    dt = 1.0 / 64.0  # exact in binary floating point
    previous = 0.0
    for step in range(1, 40):
        t = step * dt
        envelope.command(t, [320.0] + [0.0] * 7, [100.0] + [0.0] * 7)
        width = envelope.output(t)[0][0]
        assert width == min(320.0, math.floor(rate * t))
        assert width - previous <= math.ceil(rate * dt)  # whole microseconds on the wire
        previous = width
    envelope.command(1.0, [10.0] + [0.0] * 7, [100.0] + [0.0] * 7)
    assert envelope.output(1.0)[0][0] == 10.0


def test_long_gap_between_outputs_does_not_allow_a_jump() -> None:
    envelope = make(rise_pulse_width_us_s=100.0, max_rise_step_s=0.1, command_timeout_s=5.0)
    envelope.output(0.0)
    envelope.command(0.0, [320.0] * 8, [100.0] * 8)
    # 3 s without an output call: the step is still bounded by 100 us/s x 0.1 s.
    assert envelope.output(3.0)[0][0] == 10.0


def test_sciencemode1_minimum_pulse_width() -> None:
    envelope = make('sciencemode1')
    envelope.command(0.0, [9.5] + [10.0] * 7, [50.0] * 8)
    width, current = envelope.output(0.0625)
    assert width[0] == 0.0 and current[0] == 0.0
    assert width[1] == 10.0 and current[1] == 50.0


def test_timeout_holds_then_ramps_down_linearly() -> None:
    envelope = make(command_timeout_s=0.125, hold_s=0.5, ramp_down_s=2.0)
    envelope.command(0.0, [300.0] * 8, [100.0] * 8)
    full_width, full_current = envelope.output(0.0625)
    assert full_width[0] == 300.0
    # Holding: from 0.125 s to 0.625 s after the last command the output is unchanged.
    for t in (0.25, 0.5, 0.625):
        assert envelope.output(t) == (full_width, full_current)
        assert envelope.state in (EnvelopeState.HOLDING, EnvelopeState.RAMPING_DOWN)
    assert envelope.output(0.5)[0] == full_width
    # Ramp from 0.625 s over 2 s: at 1.625 s half of every channel's held width.
    width, current = envelope.output(1.625)
    assert envelope.state == EnvelopeState.RAMPING_DOWN
    assert width == [math.floor(w / 2) for w in full_width]
    assert current == full_current  # pulse width carries the ramp, current held
    width, current = envelope.output(2.625)
    assert width == [0.0] * 8 and current == [0.0] * 8


def test_new_command_during_ramp_resumes_without_a_jump() -> None:
    envelope = make(rise_pulse_width_us_s=64.0, command_timeout_s=0.125, hold_s=0.0,
                    ramp_down_s=1.0)
    envelope.command(0.0, [300.0] * 8, [100.0] * 8)
    envelope.output(0.0)
    for step in range(1, 257):  # rise at 64 us/s for 4 s: reaches 256 us
        envelope.command(step / 64.0, [300.0] * 8, [100.0] * 8)
        envelope.output(step / 64.0)
    assert envelope.output(4.0)[0][0] == 256.0
    ramped = envelope.output(4.625)[0][0]  # 0.5 s into the 1 s ramp
    assert ramped == 128.0
    envelope.command(4.625, [300.0] * 8, [100.0] * 8)
    assert envelope.state == EnvelopeState.TRACKING
    assert envelope.output(4.625 + 1 / 64.0)[0][0] == ramped + 1.0


def test_emergency_stop_latches_until_rearm() -> None:
    envelope = make()
    envelope.command(0.0, [300.0] * 8, [100.0] * 8)
    assert envelope.output(0.0625)[0][0] == 300.0
    envelope.emergency_stop('test')
    assert envelope.output(0.0625) == ([0.0] * 8, [0.0] * 8)
    assert not envelope.command(0.07, [300.0] * 8, [100.0] * 8)
    assert envelope.output(0.08) == ([0.0] * 8, [0.0] * 8)
    envelope.fault('a fault during the e-stop')
    assert envelope.state == EnvelopeState.ESTOP
    envelope.rearm()
    assert envelope.state == EnvelopeState.TRACKING
    # Nothing from before the re-arm is executed: zero until a new command.
    assert envelope.output(0.1) == ([0.0] * 8, [0.0] * 8)
    envelope.command(0.1, [300.0] * 8, [100.0] * 8)
    assert envelope.output(0.11)[0][0] == 300.0


def test_fault_latches_until_rearm() -> None:
    envelope = make()
    envelope.command(0.0, [300.0] * 8, [100.0] * 8)
    envelope.fault('StimulationError')
    assert envelope.state == EnvelopeState.FAULT and envelope.reason == 'StimulationError'
    assert envelope.output(0.1) == ([0.0] * 8, [0.0] * 8)
    assert not envelope.command(0.2, [300.0] * 8, [100.0] * 8)
    envelope.rearm()
    assert envelope.command(0.3, [300.0] * 8, [100.0] * 8)


def test_malformed_commands_are_rejected_and_counted() -> None:
    envelope = make()
    assert not envelope.command(0.0, [100.0] * 7, [50.0] * 8)
    assert not envelope.command(0.0, [100.0] * 8, [50.0] * 9)
    assert not envelope.command(math.nan, [100.0] * 8, [50.0] * 8)
    assert envelope.command(1.0, [100.0] * 8, [50.0] * 8)
    assert not envelope.command(0.5, [200.0] * 8, [50.0] * 8)  # before the last one
    assert envelope.commands_rejected == 4
    assert envelope.output(1.0625)[0][0] == 100.0


@pytest.mark.parametrize('overrides, message', [
    ({'max_pulse_width_us': [1.0] * 7}, 'expected 8'),
    ({'max_current_ma': [math.nan] * 8}, 'finite'),
    ({'ramp_down_s': 0.0}, 'ramp_down_s'),
    ({'hold_s': -1.0}, 'hold_s'),
])
def test_bad_configuration_fails_at_construction(overrides: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make(**overrides)


@pytest.mark.parametrize('first, then', [
    # Width far ahead while there is no current, then the current comes.
    (([320.0] * 8, [0.0] * 8), ([320.0] * 8, [5.0] * 8)),
    # Current far ahead while there is no pulse width, then the width comes.
    (([0.0] * 8, [110.0] * 8), ([20.0] * 8, [110.0] * 8)),
])
def test_a_channel_off_on_the_wire_turns_on_with_a_small_pulse(first, then) -> None:
    envelope = make(rise_pulse_width_us_s=2000.0, rise_current_ma_s=500.0,
                    rise_charge_nc_s=200000.0)
    t = 0.0
    for _ in range(100):            # 1 s of the first command: nothing on the wire
        t += 0.01
        envelope.command(t, *first)
        assert envelope.output(t) == ([0.0] * 8, [0.0] * 8)
    t += 0.01
    envelope.command(t, *then)
    width, current = envelope.output(t)
    # One 10 ms step from zero: at most 20 us and 5 mA, whatever was asked for before.
    assert max(width) <= 20.0 and max(current) <= 5.0
    assert max(width) > 0.0         # and it does turn on


def test_charge_per_pulse_rises_at_its_own_bound() -> None:
    envelope = make(rise_pulse_width_us_s=1e6, rise_current_ma_s=1e6, rise_charge_nc_s=10000.0)
    t = 0.0
    charges = []
    for _ in range(50):
        t += 0.01
        envelope.command(t, [300.0] * 8, [100.0] * 8)
        width, current = envelope.output(t)
        charges.append(width[0] * current[0])
    steps = [b - a for a, b in zip(charges, charges[1:])]
    assert max(steps) <= 10000.0 * 0.01 + 300.0 + 100.0   # plus the floor to whole units
    # 0.5 s at 10 uC/s: the charge got there, no faster (width and current alone would have).
    assert 4000.0 <= charges[-1] <= 10000.0 * 0.5
