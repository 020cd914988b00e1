"""
Property: no delivery rises faster than the bounds or exceeds the limits, whatever happens.

Whatever the commands, phases, e-stops, re-arms and clock steps, the device's output never
rises faster than the bounds (pulse width, current, charge per pulse, from zero too) and never
exceeds the limits.

In-process: the core, the envelope, the device I/O logic (guardian, link, encoder) and the
emulated device, judged by what the emulated device delivers (it decodes the host's bytes with
its own parser). The clocks are those of a live session: the envelope's time is the wall time.
"""

import math
from typing import List

from fes_common.contract import DEVICE_LIMITS
from fes_common.testing import load_test_helper
from hypothesis import given, HealthCheck, settings
from hypothesis import strategies as st
import pytest

loopback_rig = load_test_helper(__file__, 'loopback_rig')

RISE_WIDTH_US_S = 2000.0
RISE_CURRENT_MA_S = 500.0
RISE_CHARGE_NC_S = 200000.0
STANDING = loopback_rig.STANDING
CURRENT_RESOLUTION_MA = {'sciencemode1': 2.0, 'sciencemode2': 1.0}

levels = st.one_of(st.floats(min_value=0.0, max_value=600.0),
                   st.sampled_from([0.0, 5.0, 10.0, 20.0, 110.0, 320.0, 500.0, 1e9, -1.0,
                                    math.nan, math.inf]))
channel_values = st.lists(levels, min_size=8, max_size=8)
steps = st.sampled_from([0.0, 1e-4, 0.002, 1.0 / 128.0, 0.01, 0.01, 0.05, 0.3])
operations = st.lists(st.one_of(
    st.tuples(st.just('command'), steps, channel_values, channel_values),
    st.tuples(st.just('hold'), steps, st.sampled_from([5, 20, 60, 200])),
    st.tuples(st.just('estop')),
    st.tuples(st.just('rearm')),
    st.tuples(st.just('phase'), st.sampled_from([STANDING, STANDING, 1, 4, 5])),
), min_size=1, max_size=40)


class RiseCheck:
    """Check every delivery against every earlier one: v_b - v_a <= rate (t_b - t_a) + slack."""

    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.lowest = math.inf      # min over earlier deliveries of v_a + slack_a - rate t_a

    def take(self, t_s: float, value: float, slack: float) -> None:
        assert value - self.rate * t_s <= self.lowest + 1e-6, \
            f'rose faster than {self.rate}/s: {value} at {t_s:.4f} s'
        self.lowest = min(self.lowest, value + slack - self.rate * t_s)


def run(protocol: str, ops: List[tuple]) -> None:
    rig = loopback_rig.Rig(protocol, rise_pulse_width_us_s=RISE_WIDTH_US_S,
                           rise_current_ma_s=RISE_CURRENT_MA_S,
                           rise_charge_nc_s=RISE_CHARGE_NC_S)
    rig.start()
    device = DEVICE_LIMITS[protocol]
    width_limit, current_limit = rig.envelope.config.limits()
    resolution = CURRENT_RESOLUTION_MA[protocol]
    # Turning on: at most the device's minimum width, and the current reached meanwhile.
    min_w = device.min_pulse_width_us
    turn_on_current = RISE_CURRENT_MA_S * min_w / RISE_WIDTH_US_S
    checks = [(RiseCheck(RISE_WIDTH_US_S), RiseCheck(RISE_CURRENT_MA_S),
               RiseCheck(RISE_CHARGE_NC_S)) for _ in range(8)]

    def judge() -> None:
        for delivery in rig.device.pop_deliveries():
            for c in range(8):
                w, i = delivery.pulse_width_us[c], delivery.current_ma[c]
                assert w <= width_limit[c] and i <= current_limit[c], (c, w, i)
                width_check, current_check, charge_check = checks[c]
                # Slack: the floor to whole units (and the device's current grid), and what a
                # channel that is off may turn on with.
                off = w == 0 or i == 0
                width_check.take(rig.wall, w, 1.0 + (min_w if off else 0.0))
                current_check.take(rig.wall, i, resolution + (turn_on_current if off else 0.0))
                charge_check.take(rig.wall, w * i,
                                  (min_w + 1.0) * (turn_on_current + resolution) if off
                                  else resolution * w + i + resolution)

    def step(dt: float) -> None:
        rig.step(dt if dt > 0 else 0.0)
        judge()

    judge()
    for op in ops:
        kind = op[0]
        if kind == 'command':
            _, dt, width, current = op
            step(dt)
            rig.command(width, current)
        elif kind == 'hold':
            _, dt, count = op
            for _ in range(count):
                step(dt or loopback_rig.DT)
        elif kind == 'estop':
            rig.core.emergency_stop(rig.t)
        elif kind == 'rearm':
            rig.core.rearm(rig.t)
        else:
            rig.core.set_phase(rig.t, op[1])
        judge()
    for _ in range(50):
        step(loopback_rig.DT)


@pytest.mark.parametrize('protocol', loopback_rig.PROTOCOLS)
@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(ops=operations)
def test_no_delivery_rises_faster_than_the_bounds(protocol: str, ops: List[tuple]) -> None:
    run(protocol, ops)


def test_the_check_catches_a_step_from_zero() -> None:
    # Not vacuous: a width step from zero at 5 mA is a violation of the width bound.
    check = RiseCheck(RISE_WIDTH_US_S)
    check.take(0.0, 0.0, 1.0)
    with pytest.raises(AssertionError):
        check.take(0.01, 320.0, 1.0)
