"""
The launch files start the graph ``./fes session`` starts, with their arguments.

``launch`` and ``launch_ros`` are not installable here, so a small stand-in of the part of their
API the launch files use records what they are given: each launch file in fes_bringup/launch is
run as ``ros2 launch`` would (generate_launch_description, then the OpaqueFunction with the
launch configurations), and the nodes it would start are compared with fes_bringup.graph.
"""

import pathlib
import runpy
import sys
import types
from typing import Dict, List, Tuple

from ament_index_python.packages import get_package_share_directory
from fes_bringup import graph, launch_graph, session
from fes_common.processes import node_executable
import pytest

LAUNCH_DIR = pathlib.Path(__file__).resolve().parents[1] / 'launch'
SUBSYSTEM_FILES = {'plant': graph.PLANT, 'sensors': graph.SENSORS, 'control': graph.CONTROL,
                   'stimulator': graph.STIMULATOR, 'recording': graph.RECORDING,
                   'live_view': graph.LIVE_VIEW}


class Recorded:
    """An action of the stand-in launch API: its positional and keyword arguments."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.args = args
        self.kwargs = kwargs


class LaunchContext:
    """What an OpaqueFunction is given: the launch configurations (argument values)."""

    def __init__(self, configurations: Dict[str, str]) -> None:
        self.launch_configurations = configurations


@pytest.fixture
def launch_api(monkeypatch: pytest.MonkeyPatch) -> None:
    """Put the stand-in ``launch`` and ``launch_ros`` modules in sys.modules."""
    launch = types.ModuleType('launch')
    launch.LaunchDescription = lambda entities: list(entities)
    actions = types.ModuleType('launch.actions')
    actions.DeclareLaunchArgument = type('DeclareLaunchArgument', (Recorded,), {})
    actions.OpaqueFunction = type('OpaqueFunction', (Recorded,), {})
    launch.actions = actions
    launch_ros = types.ModuleType('launch_ros')
    ros_actions = types.ModuleType('launch_ros.actions')
    ros_actions.Node = type('Node', (Recorded,), {})
    launch_ros.actions = ros_actions
    for name, module in (('launch', launch), ('launch.actions', actions),
                         ('launch_ros', launch_ros), ('launch_ros.actions', ros_actions)):
        monkeypatch.setitem(sys.modules, name, module)


def launch(file_name: str, **arguments: str) -> Tuple[Dict[str, str], List[Recorded]]:
    """Run a launch file with ``arguments``; return its argument defaults and its nodes."""
    description = runpy.run_path(str(LAUNCH_DIR / file_name))['generate_launch_description']()
    declared = [e for e in description if type(e).__name__ == 'DeclareLaunchArgument']
    functions = [e for e in description if type(e).__name__ == 'OpaqueFunction']
    defaults = {e.args[0]: e.kwargs['default_value'] for e in declared}
    unknown = set(arguments) - set(defaults)
    assert not unknown, f'{file_name} does not declare {unknown}'
    configurations = {**defaults, **arguments}
    nodes: List[Recorded] = []
    for function in functions:
        nodes += function.kwargs['function'](LaunchContext(configurations))
    return defaults, nodes


def as_launched(spec: graph.NodeSpec) -> Tuple[str, str, str, tuple]:
    """Return what launch_ros is given for a node of the graph (hashable)."""
    files = tuple(str(path) for path in spec.params_files)
    values = tuple(sorted(spec.params.items()))
    return spec.package, spec.executable, spec.namespace, files + ((values,) if values else ())


def launched(node: Recorded) -> Tuple[str, str, str, tuple]:
    """Return the same description of a node a launch file built."""
    parameters = []
    for item in node.kwargs['parameters']:
        parameters.append(tuple(sorted(item.items())) if isinstance(item, dict) else item)
    return (node.kwargs['package'], node.kwargs['executable'], node.kwargs['namespace'] or '',
            tuple(parameters))


def test_every_launch_file_is_installed() -> None:
    share = pathlib.Path(get_package_share_directory('fes_bringup')) / 'launch'
    sources = sorted(path.name for path in LAUNCH_DIR.glob('*.launch.py'))
    assert sources == sorted(['session_simulation.launch.py', 'session_hardware.launch.py'] +
                             [f'{name}.launch.py' for name in SUBSYSTEM_FILES])
    for name in sources:
        assert (share / name).is_file(), f'{name} is not installed (setup.py data_files)'


def test_the_simulated_session_launches_the_session_graph(launch_api: None) -> None:
    defaults, nodes = launch('session_simulation.launch.py')
    assert defaults['hardware'] == 'false'
    # The same nodes, in the same order, with the same parameters as ./fes session's graph.
    args = session.parse_args([])
    expected = graph.session_graph(session.graph_options(
        args, '', launch_graph.DEFAULT_SIMULATED_LINK))
    assert [launched(node) for node in nodes] == [as_launched(spec) for spec in expected]
    assert [node.kwargs['executable'] for node in nodes] == [
        'plant', 'stimulator_emulator', 'goniometer', 'insole', 'gyro', 'handle', 'supervisor',
        'controller', 'stimulator', 'recorder']
    for node in nodes:
        node_executable(node.kwargs['package'], node.kwargs['executable'])   # it exists


def test_launch_arguments_reach_the_nodes(launch_api: None) -> None:
    _, nodes = launch('session_simulation.launch.py', patient='p2_paper002_male',
                      sit_down='onoff', standing='kec', protocol='sciencemode1',
                      namespace='/bed2', stimulator_port='/tmp/fes_bed2', seed='7',
                      live_view='true', live_view_port='9100', lockstep='false')
    options = graph.GraphOptions(patient='p2_paper002_male', sit_down_strategy='onoff',
                                 standing_strategy='kec', protocol='sciencemode1',
                                 namespace='/bed2', stimulator_link='/tmp/fes_bed2', seed=7,
                                 live_view=True, live_view_port=9100, lockstep=False)
    expected = graph.session_graph(options)
    assert [launched(node) for node in nodes] == [as_launched(spec) for spec in expected]
    by_name = {node.kwargs['executable']: dict(node.kwargs['parameters'][-1]) for node in nodes}
    assert by_name['plant']['profile'] == 'p2_paper002_male'
    assert by_name['plant']['mode'] == 'realtime'
    assert by_name['stimulator']['protocol'] == 'sciencemode1'
    assert by_name['stimulator']['port'] == by_name['stimulator_emulator']['link']
    assert by_name['live_view']['port'] == 9100
    assert by_name['controller']['sit_down_strategy'] == 'onoff'
    assert {node.kwargs['namespace'] for node in nodes} == {'/bed2'}


def test_a_long_recording_splits_as_rosbag2_does(launch_api: None) -> None:
    _, nodes = launch('session_hardware.launch.py', max_bag_duration='600',
                      max_bag_size='2000000000')
    (recorder,) = [node for node in nodes if node.kwargs['executable'] == 'recorder']
    params = dict(recorder.kwargs['parameters'][-1])
    assert params['max_bag_duration'] == 600.0 and params['max_bag_size'] == 2_000_000_000
    _, nodes = launch('session_hardware.launch.py')
    (recorder,) = [node for node in nodes if node.kwargs['executable'] == 'recorder']
    assert 'max_bag_duration' not in dict(recorder.kwargs['parameters'][-1])   # one file


def test_the_subsystems_together_are_the_session(launch_api: None) -> None:
    _, whole = launch('session_simulation.launch.py', live_view='true')
    parts: List[Recorded] = []
    for name in SUBSYSTEM_FILES:
        parts += launch(f'{name}.launch.py', live_view='true')[1]
    assert sorted(map(launched, parts)) == sorted(map(launched, whole))


def test_the_hardware_session_drives_serial_ports(launch_api: None) -> None:
    defaults, nodes = launch('session_hardware.launch.py', goniometer_port='/dev/fes_gonio',
                             stimulator_port='/dev/fes_stim')
    assert defaults['hardware'] == 'true'
    names = [node.kwargs['executable'] for node in nodes]
    assert 'plant' not in names and 'stimulator_emulator' not in names
    by_name = {node.kwargs['executable']: dict(node.kwargs['parameters'][-1]) for node in nodes}
    assert by_name['stimulator']['port'] == '/dev/fes_stim'
    assert by_name['stimulator']['autostart'] is False   # armed by the lifecycle commands
    assert by_name['goniometer'] == {'source': 'serial', 'port': '/dev/fes_gonio'}
    assert by_name['insole'] == {'source': 'serial'}     # its parameter file's port
    assert all('use_sim_time' not in params for params in by_name.values())
    # The sensor, control and stimulator launch files with hardware:=true: the same nodes.
    parts: List[Recorded] = []
    for name in ('sensors', 'control', 'stimulator', 'recording'):
        parts += launch(f'{name}.launch.py', hardware='true', goniometer_port='/dev/fes_gonio',
                        stimulator_port='/dev/fes_stim')[1]
    assert sorted(map(launched, parts)) == sorted(map(launched, nodes))


@pytest.mark.parametrize('arguments, message', [
    ({'patient': 'does_not_exist'}, "no patient profile named 'does_not_exist'"),
    ({'sit_down': 'onzof'}, "'sit_down': 'onzof' is not one of"),
    ({'seed': '-1'}, "'seed': -1 is outside"),
    ({'lockstep': 'yes'}, "'lockstep': 'yes' is not one of"),
    ({'namespace': 'bed 2'}, "namespace: 'bed 2' is not an absolute ROS namespace"),
    ({'max_bag_duration': 'an hour'}, "'max_bag_duration': 'an hour' is not a number"),
    ({'max_bag_duration': '-60'}, 'max bag duration: -60.0 s is not a finite duration'),
    ({'max_bag_size': '100'}, 'max bag size: 100 bytes is below the smallest split size'),
])
def test_a_bad_argument_fails_before_any_node(launch_api: None, arguments: Dict[str, str],
                                              message: str) -> None:
    with pytest.raises(launch_graph.LaunchArgumentError, match=message):
        launch('session_simulation.launch.py', **arguments)


def test_the_plant_has_no_hardware_launch(launch_api: None) -> None:
    with pytest.raises(launch_graph.LaunchArgumentError, match='start no node'):
        launch('plant.launch.py', hardware='true')
