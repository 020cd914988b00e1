"""The channel map of docs/contracts.md and the per-leg currents."""

from fes_control.controllers.channels import ChannelMap, zero_levels
from fes_control.controllers.params import ControllerConfigError
import pytest


def test_default_map_is_the_contract_table() -> None:
    levels = zero_levels()
    levels.update({('quadriceps', 'left'): 1.0, ('hamstrings', 'left'): 2.0,
                   ('gluteal', 'left'): 3.0, ('quadriceps', 'right'): 5.0,
                   ('hamstrings', 'right'): 6.0, ('gluteal', 'right'): 7.0})
    pulse_width, current = ChannelMap().to_arrays(levels)
    assert list(pulse_width) == [1.0, 2.0, 3.0, 0.0, 5.0, 6.0, 7.0, 0.0]
    assert list(current) == [110.0, 110.0, 110.0, 0.0, 110.0, 110.0, 110.0, 0.0]


def test_custom_map_currents_and_no_current_without_pulses() -> None:
    channel_map = ChannelMap(
        ['none', 'gluteal_right', 'none', 'none', 'quadriceps_left', 'none', 'none', 'none'],
        {'stimulation.left.quadriceps_current_ma': 80.0})
    levels = zero_levels()
    levels[('quadriceps', 'left')] = 200.0
    levels[('hamstrings', 'left')] = 100.0  # not mapped: dropped
    pulse_width, current = channel_map.to_arrays(levels)
    assert list(pulse_width) == [0.0, 0.0, 0.0, 0.0, 200.0, 0.0, 0.0, 0.0]
    assert list(current) == [0.0, 0.0, 0.0, 0.0, 80.0, 0.0, 0.0, 0.0]
    assert channel_map.to_levels(pulse_width)[('quadriceps', 'left')] == 200.0


@pytest.mark.parametrize('muscles, currents, name', [
    (['none'] * 7, {}, 'channel_muscles'),
    (['quadriceps_middle'] + ['none'] * 7, {}, 'channel_muscles'),
    (['quadriceps_left', 'quadriceps_left'] + ['none'] * 6, {}, 'channel_muscles'),
    (['none'] * 8, {'stimulation.right.gluteal_current_ma': 200.0},
     'stimulation.right.gluteal_current_ma'),
])
def test_bad_maps_fail_by_name(muscles: list, currents: dict, name: str) -> None:
    with pytest.raises(ControllerConfigError) as error:
        ChannelMap(muscles, currents)
    assert error.value.name == name
