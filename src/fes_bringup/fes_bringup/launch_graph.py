"""
The launch files' side of the graph: their arguments, and the nodes of fes_bringup.graph.

Every launch file in fes_bringup/launch is three lines that call ``launch_description`` with the
subsystems it starts (and whether the hardware is the default). The nodes themselves come from
fes_bringup.graph, the description ``./fes session`` starts too, so a launch file cannot drift
from the session. ``launch`` and ``launch_ros`` are imported only inside ``launch_description``:
the rest of this module (argument parsing and validation) is plain Python.
"""

import dataclasses
import pathlib
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

from fes_bringup import graph
from fes_common.contract import PROTOCOLS, SENSOR_BOARDS
from fes_control.controllers.factory import SIT_DOWN_STRATEGIES, STANDING_STRATEGIES

BOOLEANS = ('true', 'false')
# The stimulator's port when the launch argument is left empty.
DEFAULT_SIMULATED_LINK = '/tmp/fes_stimulator'
DEFAULT_HARDWARE_PORT = '/dev/ttyUSB0'


@dataclasses.dataclass(frozen=True)
class LaunchArgument:
    """One launch argument: its name, default (a string, as launch has it) and meaning."""

    name: str
    default: str
    description: str
    choices: Optional[Tuple[str, ...]] = None


def _defaults() -> graph.GraphOptions:
    return graph.GraphOptions()


ARGUMENTS: Tuple[LaunchArgument, ...] = (
    LaunchArgument('hardware', 'false', 'true: the real stimulator and sensor boards on serial '
                   'ports; false: the simulated patient and the emulated stimulator', BOOLEANS),
    LaunchArgument('namespace', '', 'namespace of every node (topics are relative)'),
    LaunchArgument('patient', _defaults().patient,
                   'patient profile: a name in fes_plant_sim config/patients or a YAML path '
                   '(simulation)'),
    LaunchArgument('sit_down', _defaults().sit_down_strategy, 'sit-down controller',
                   SIT_DOWN_STRATEGIES),
    LaunchArgument('standing', _defaults().standing_strategy, 'standing controller',
                   STANDING_STRATEGIES),
    LaunchArgument('protocol', _defaults().protocol, 'stimulator protocol', PROTOCOLS),
    LaunchArgument('controller_params', '',
                   'controller parameter file (empty: the installed controllers.yaml)'),
    LaunchArgument('stimulator_port', '',
                   f'serial port of the stimulator (empty: {DEFAULT_HARDWARE_PORT} on hardware, '
                   f"the emulator's pseudo-terminal {DEFAULT_SIMULATED_LINK} in simulation)"),
) + tuple(
    LaunchArgument(f'{board}_port', '',
                   f"serial port of the {board} board (hardware; empty: its parameter file's)")
    for board in SENSOR_BOARDS
) + (
    LaunchArgument('autostart', 'false', 'hardware: the stimulator configures and arms itself '
                   'once its link is up (simulation: always)', BOOLEANS),
    LaunchArgument('lockstep', 'true', 'simulation: the plant owns /clock and every node runs '
                   'on it (false: wall time)', BOOLEANS),
    LaunchArgument('seed', '0', 'simulation: seed of the sensor noise'),
    LaunchArgument('record', 'true', 'record every topic to an MCAP file', BOOLEANS),
    LaunchArgument('bags_dir', 'bags', 'directory of the recordings'),
    LaunchArgument('session_name', '', 'name of the recording (empty: timestamped)'),
    LaunchArgument('max_bag_duration', '0', 'split the recording into files of this many '
                   'seconds, in a rosbag2 bag directory (0: one file)'),
    LaunchArgument('max_bag_size', '0', 'split the recording into files of this many bytes, '
                   'in a rosbag2 bag directory (0: one file)'),
    LaunchArgument('live_view', 'false', 'serve the graph to Foxglove over WebSocket on '
                   '127.0.0.1', BOOLEANS),
    LaunchArgument('live_view_port', str(graph.LIVE_VIEW_PORT), 'port of the live view'),
)
ARGUMENT_NAMES = tuple(argument.name for argument in ARGUMENTS)


class LaunchArgumentError(ValueError):
    """A launch argument with a value the graph cannot use; the message names it."""


def _flag(values: Mapping[str, str], name: str) -> bool:
    # Checked against BOOLEANS (its choices) already.
    return values[name] == 'true'


def _integer(values: Mapping[str, str], name: str, low: int, high: int) -> int:
    try:
        number = int(values[name])
    except ValueError:
        raise LaunchArgumentError(f"launch argument '{name}': '{values[name]}' is not an "
                                  'integer') from None
    if not low <= number <= high:
        raise LaunchArgumentError(f"launch argument '{name}': {number} is outside "
                                  f'[{low}, {high}]')
    return number


def _seconds(values: Mapping[str, str], name: str) -> float:
    try:
        number = float(values[name])
    except ValueError:
        raise LaunchArgumentError(f"launch argument '{name}': '{values[name]}' is not a "
                                  'number of seconds') from None
    return number


def options_from_arguments(given: Mapping[str, str]) -> graph.GraphOptions:
    """Return the graph options that launch argument values ask for (defaults filled in)."""
    unknown = sorted(set(given) - set(ARGUMENT_NAMES))
    if unknown:
        raise LaunchArgumentError(f'unknown launch arguments {unknown}; known: '
                                  f'{list(ARGUMENT_NAMES)}')
    values = {argument.name: argument.default for argument in ARGUMENTS}
    values.update(given)
    for argument in ARGUMENTS:
        if argument.choices and values[argument.name] not in argument.choices:
            raise LaunchArgumentError(f"launch argument '{argument.name}': "
                                      f"'{values[argument.name]}' is not one of "
                                      f'{list(argument.choices)}')
    hardware = _flag(values, 'hardware')
    port = values['stimulator_port'] or (DEFAULT_HARDWARE_PORT if hardware
                                         else DEFAULT_SIMULATED_LINK)
    options = graph.GraphOptions(
        hardware=hardware, patient=values['patient'], sit_down_strategy=values['sit_down'],
        standing_strategy=values['standing'], protocol=values['protocol'],
        lockstep=_flag(values, 'lockstep') and not hardware, stimulator_link=port,
        bags_dir=pathlib.Path(values['bags_dir']), session_name=values['session_name'],
        max_bag_duration_s=_seconds(values, 'max_bag_duration'),
        max_bag_size=_integer(values, 'max_bag_size', 0, 1 << 50),
        seed=_integer(values, 'seed', 0, 2 ** 31 - 1), record=_flag(values, 'record'),
        namespace=values['namespace'], live_view=_flag(values, 'live_view'),
        live_view_port=_integer(values, 'live_view_port', 1, 65535),
        sensor_ports={board: values[f'{board}_port'] for board in SENSOR_BOARDS
                      if values[f'{board}_port']},
        autostart=_flag(values, 'autostart'))
    if values['controller_params']:
        options.controller_params = [pathlib.Path(values['controller_params'])]
    return options


def graph_nodes(given: Mapping[str, str], subsystems: Sequence[str]) -> List[graph.NodeSpec]:
    """Return the nodes of ``subsystems`` of the graph that the launch arguments describe."""
    options = options_from_arguments(given)
    try:
        graph.validate(options)
    except graph.GraphError as error:
        raise LaunchArgumentError(str(error)) from None
    nodes = [node for node in graph.graph_nodes(options) if node.subsystem in subsystems]
    if not nodes:
        raise LaunchArgumentError(f'these launch arguments start no node of {list(subsystems)} '
                                  f"(hardware:={given.get('hardware', 'false')})")
    return nodes


def launch_parameters(node: graph.NodeSpec) -> List[object]:
    """Return a node's parameters as launch_ros takes them: its files, then its values."""
    files: List[object] = [str(path) for path in node.params_files]
    return files + ([dict(node.params)] if node.params else [])


def launch_description(subsystems: Sequence[str] = graph.SUBSYSTEMS,
                       defaults: Optional[Dict[str, str]] = None) -> object:
    """
    Return the LaunchDescription of ``subsystems``: the arguments, then the nodes they choose.

    ``defaults`` changes the default of some arguments (the hardware session: hardware true).
    The nodes are built once the arguments are known (an OpaqueFunction), from fes_bringup.graph.
    """
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch_ros.actions import Node

    defaults = defaults or {}
    unknown = sorted(set(defaults) - set(ARGUMENT_NAMES))
    if unknown:
        raise LaunchArgumentError(f'unknown launch arguments {unknown}')

    def nodes(context: object) -> List[object]:
        given = {name: context.launch_configurations[name] for name in ARGUMENT_NAMES
                 if name in context.launch_configurations}
        return [Node(package=node.package, executable=node.executable,
                     namespace=node.namespace or None, parameters=launch_parameters(node),
                     output='screen', emulate_tty=True)
                for node in graph_nodes(given, subsystems)]

    declared = [DeclareLaunchArgument(argument.name,
                                      default_value=defaults.get(argument.name, argument.default),
                                      description=argument.description,
                                      **({'choices': list(argument.choices)}
                                         if argument.choices else {}))
                for argument in ARGUMENTS]
    return LaunchDescription(declared + [OpaqueFunction(function=nodes)])
