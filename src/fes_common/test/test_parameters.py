"""Parameters declared through fes_common fail at start, naming the parameter; YAML reading."""

import pathlib
from typing import List

from fes_common import parameters
from fes_common.parameter_files import load_yaml
import pytest
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter
import yaml


def make_node(context: Context, overrides: List[Parameter]) -> Node:
    return Node('parameter_test', context=context, parameter_overrides=overrides)


def test_float_in_range_is_returned(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [Parameter('gain', value=2.5)])
    try:
        assert parameters.declare_float(node, 'gain', 1.0, 0.0, 10.0, 'a gain') == 2.5
        assert parameters.declare_float(node, 'other', 1.0, 0.0, 10.0, 'default') == 1.0
    finally:
        node.destroy_node()


def test_float_out_of_range_names_the_parameter(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [Parameter('max_pulse_width_us', value=900.0)])
    try:
        with pytest.raises(InvalidParameterValueException, match='max_pulse_width_us'):
            parameters.declare_float(node, 'max_pulse_width_us', 300.0, 0.0, 500.0, 'limit')
    finally:
        node.destroy_node()


def test_int_out_of_range_names_the_parameter(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [Parameter('channel', value=9)])
    try:
        with pytest.raises(InvalidParameterValueException, match='channel'):
            parameters.declare_int(node, 'channel', 1, 1, 8, 'channel number')
    finally:
        node.destroy_node()


def test_string_choice_is_enforced(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [Parameter('protocol', value='sciencemode3')])
    try:
        with pytest.raises(parameters.ParameterError, match="parameter 'protocol'"):
            parameters.declare_string(node, 'protocol', 'sciencemode2', 'wire protocol',
                                      choices=['sciencemode1', 'sciencemode2'])
    finally:
        node.destroy_node()


def test_float_list_length_and_range(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [Parameter('limits', value=[1.0, 2.0, 3.0]),
                                     Parameter('bounded', value=[1.0, 50.0])])
    try:
        with pytest.raises(parameters.ParameterError, match="'limits': expected 8 values, got 3"):
            parameters.declare_float_list(node, 'limits', [0.0] * 8, 'per channel', length=8)
        with pytest.raises(parameters.ParameterError, match="'bounded': element 1"):
            parameters.declare_float_list(node, 'bounded', [0.0, 0.0], 'x', low=0.0, high=10.0)
        assert parameters.declare_float_list(node, 'empty', [], 'may be empty') == []
    finally:
        node.destroy_node()


def test_string_list_default_and_length(rclpy_context: Context) -> None:
    node = make_node(rclpy_context, [])
    try:
        names = parameters.declare_string_list(node, 'joints', ['knee_left', 'knee_right'], 'x')
        assert names == ['knee_left', 'knee_right']
        with pytest.raises(parameters.ParameterError, match="'muscles': expected 8"):
            parameters.declare_string_list(node, 'muscles', ['a'], 'x', length=8)
    finally:
        node.destroy_node()


def test_an_unknown_name_like_no_declared_one_still_names_the_nearest() -> None:
    error = parameters.UnknownParameterError('/stimulator', ['bogus'],
                                             ['max_pulse_width_us', 'port', 'protocol'])
    assert "'bogus' (no declared name is like it; the nearest is 'port')" in str(error)
    close = parameters.UnknownParameterError('/stimulator', ['protocl'], ['port', 'protocol'])
    assert "'protocl' (did you mean 'protocol'?)" in str(close)


def test_load_yaml_reads_every_config_file_as_safe_load_does() -> None:
    files = sorted(pathlib.Path(__file__).resolve().parents[3].glob('config/**/*.yaml'))
    assert len(files) > 10, files
    for path in files:
        text = path.read_text()
        assert load_yaml(text) == yaml.safe_load(text), path
    assert load_yaml('a: .inf\nb: 1e3\nc: 0x10\nd: yes\n') == yaml.safe_load(
        'a: .inf\nb: 1e3\nc: 0x10\nd: yes\n')
