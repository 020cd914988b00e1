"""config/controllers/*.yaml: loads through the parameter tables, with paper 002's values."""

import pathlib

from fes_control.controllers.factory import GROUPS, load_config, read_parameter_files
from fes_control.controllers.factory import SCALAR_SPECS
from fes_control.controllers.params import all_keys, ControllerConfigError
from fes_control.supervisor.state_machine import SUPERVISOR_SPECS
import pytest

CONFIG = pathlib.Path(__file__).resolve().parents[3] / 'config' / 'controllers'


def test_controllers_yaml_has_the_example_values_of_002() -> None:
    values = read_parameter_files([CONFIG / 'controllers.yaml'])
    cfg = load_config(values)
    for leg in ('left', 'right'):
        onzoff = cfg.groups['onzoff'][leg]
        # Fig. 7: Ox -10 and 100 deg, 120 deg/s, zone 70 deg/s; III.B: 320, 250, 250 us.
        assert (onzoff['ox_low_deg'], onzoff['ox_high_deg']) == (-10.0, 100.0)
        assert onzoff['max_velocity_deg_s'] == 120.0 and onzoff['zone_width_deg_s'] == 70.0
        assert onzoff['quadriceps_max_us'] == 320.0 and onzoff['hamstrings_max_us'] == 250.0
        assert onzoff['gluteal_us'] == 250.0
        onoff = cfg.groups['onoff'][leg]
        assert onoff['ox_deg'] == 100.0 and onoff['gradient_1_s'] == -2.0   # Fig. 4
        assert onoff['exit_knee_deg'] == 70.0                                # Fig. 4: C
        sit_down = cfg.groups['sit_down'][leg]
        assert (sit_down['unlock_knee_deg'], sit_down['seat_knee_deg']) == (10.0, 80.0)
        for muscle in ('quadriceps', 'hamstrings', 'gluteal'):
            assert cfg.groups['stimulation'][leg][f'{muscle}_current_ma'] == 110.0  # III.A
    assert cfg.sit_down_strategy == 'onzoff' and cfg.standing_strategy == 'pid'
    # Every key of the file is a known parameter (load_config refuses unknown per-leg keys).
    assert all(key.count('.') in (0, 2) for key in values)


def test_controllers_yaml_sets_every_parameter_explicitly() -> None:
    values = read_parameter_files([CONFIG / 'controllers.yaml'])
    for group, specs in GROUPS.items():
        missing = set(all_keys(group, specs)) - set(values)
        assert not missing, missing
    assert {spec.name for spec in SCALAR_SPECS} <= set(values)


def test_supervisor_yaml_declares_only_supervisor_parameters() -> None:
    values = read_parameter_files([CONFIG / 'supervisor.yaml'], 'supervisor')
    assert set(values) == {spec.name for spec in SUPERVISOR_SPECS}


def test_a_misspelt_key_in_a_file_fails_by_name(tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'bad.yaml'
    path.write_text('controller:\n  ros__parameters:\n    onzoff:\n      left:\n'
                    '        zone_with_deg_s: 50.0\n')
    with pytest.raises(ControllerConfigError) as error:
        load_config(read_parameter_files([path]))
    assert error.value.name == 'onzoff.left.zone_with_deg_s'


def test_a_bad_strategy_fails_by_name() -> None:
    with pytest.raises(ControllerConfigError) as error:
        load_config({'sit_down_strategy': 'onzof'})
    assert error.value.name == 'sit_down_strategy'


def test_every_controller_parameter_refuses_nan_and_infinity_by_name() -> None:
    keys = [key for group, specs in GROUPS.items() for key in all_keys(group, specs)]
    keys += [spec.name for spec in SCALAR_SPECS]
    for key in keys:
        for value in (float('nan'), float('inf'), float('-inf')):
            with pytest.raises(ControllerConfigError) as error:
                load_config({key: value})
            assert error.value.name == key and 'finite' in str(error.value)
