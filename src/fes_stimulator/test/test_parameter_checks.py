"""The stimulator's parameter rules: finite values, rise caps, the watchdog, use_sim_time fixed."""

import math

from fes_common.contract import DEVICE_LIMITS, SCIENCEMODE1, SCIENCEMODE2
from fes_common.parameters import ParameterError
from fes_stimulator.parameter_checks import check_watchdog, rise_caps, SHORTEST_RAMP_S
import pytest
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter

VALID = {'protocol': SCIENCEMODE2, 'max_pulse_width_us': [300.0] * 8,
         'max_current_ma': [100.0] * 8}


def make_node(context, **overrides):
    from fes_stimulator.stimulator_node import StimulatorNode
    values = {**VALID, **overrides}
    return StimulatorNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in values.items()])


def test_rise_caps_are_the_device_maximum_in_the_shortest_ramp() -> None:
    caps = rise_caps(DEVICE_LIMITS[SCIENCEMODE2])
    assert caps.width_us_s == pytest.approx(500.0 / SHORTEST_RAMP_S)
    assert caps.current_ma_s == pytest.approx(130.0 / SHORTEST_RAMP_S)
    assert caps.charge_nc_s == pytest.approx(500.0 * 130.0 / SHORTEST_RAMP_S)


def test_keepalive_and_update_period_fit_the_watchdog_with_a_lost_keepalive() -> None:
    check_watchdog(SCIENCEMODE2, 0.3, 0.01)
    check_watchdog(SCIENCEMODE1, 1.0, 0.5)        # the RehaStim 1 has no watchdog
    with pytest.raises(ParameterError, match='link.keepalive_s'):
        check_watchdog(SCIENCEMODE2, 0.5, 0.2)    # 1.2 s: one lost keep-alive resets it


@pytest.mark.parametrize('name, value', [
    ('electrode_area_cm2', [math.nan] + [50.0] * 7),
    ('max_pulse_width_us', [math.nan] * 8),
    ('timeout.hold_s', math.nan),
    ('timeout.ramp_down_s', math.inf),
    ('envelope.max_rise_pulse_width_us_s', 100000.0),   # no bound
    ('envelope.max_rise_charge_nc_s', math.nan),
    ('link.keepalive_s', 0.6),                           # with update_period_s 0.01: 1.21 s
])
def test_a_bad_value_fails_at_start_with_its_name(rclpy_context, name: str, value) -> None:
    with pytest.raises((ParameterError, InvalidParameterValueException)) as error:
        make_node(rclpy_context, **{name: value}).destroy_node()
    assert name in str(error.value)


def test_use_sim_time_is_read_only_at_its_start_value(rclpy_context) -> None:
    node = make_node(rclpy_context, use_sim_time=False)
    try:
        result = node.set_parameters([Parameter('use_sim_time', value=True)])[0]
        assert not result.successful and 'read-only' in result.reason
        assert not node.get_clock().ros_time_is_active
        assert node.get_parameter('use_sim_time').value is False
    finally:
        node.destroy_node()
