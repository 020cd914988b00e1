"""Every node the stack runs is built on fes_common.nodes (no default event handlers)."""

import importlib
import inspect
import pathlib
import re
from typing import List

from fes_common.nodes import WithoutDefaultEventHandlers
import rclpy.node

SRC = pathlib.Path(__file__).resolve().parents[2]
ENTRY_POINT = re.compile(r"'\w+ = ([\w.]+):main'")
# Run by ./fes session in its own process beside the graph's nodes.
OTHER_NODE_MODULES = ['fes_bringup.session']


def node_modules() -> List[str]:
    modules = []
    for setup in sorted(SRC.glob('*/setup.py')):
        modules += ENTRY_POINT.findall(setup.read_text())
    return modules + OTHER_NODE_MODULES


def test_the_executables_are_found() -> None:
    modules = node_modules()
    assert 'fes_stimulator.stimulator_node' in modules and 'fes_plant_sim.plant_node' in modules


def test_every_node_class_of_an_executable_leaves_out_the_default_event_handlers() -> None:
    checked, wrong = [], []
    for name in node_modules():
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if cls.__module__ == name and issubclass(cls, rclpy.node.Node):
                checked.append(cls)
                if not issubclass(cls, WithoutDefaultEventHandlers):
                    wrong.append(f'{name}.{cls.__name__}')
    assert len(checked) >= 10, checked
    assert wrong == []
