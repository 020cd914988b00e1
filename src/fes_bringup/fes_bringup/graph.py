"""
The node graph of a session, as node executables with their parameters.

What the launch files say on a full ROS 2 install, as data: the launch files (fes_bringup/launch),
the session command, the soak test and the graph tests start the same graph from here. A
simulated session runs every node on the plant's /clock (lockstep) or on wall time (real time);
a hardware session drives the real stimulator and sensor boards on wall time.
"""

import dataclasses
import math
import os
import pathlib
import re
import tempfile
from typing import Dict, List, Optional, Sequence

from fes_common.config import config_path
from fes_common.contract import PROTOCOLS, SENSOR_BOARDS
from fes_control.controllers.factory import default_parameter_file, load_config
from fes_control.controllers.factory import read_parameter_files
from fes_control.controllers.factory import SIT_DOWN_STRATEGIES, STANDING_STRATEGIES
from fes_plant_sim.patient import load_named, ProfileError
from fes_recording.recording import MIN_SPLIT_SIZE_BYTES
import yaml

# The parts of a graph, each with a launch file of its own (fes_bringup/launch/<name>.launch.py).
PLANT = 'plant'              # the simulated patient and the emulated stimulator device
SENSORS = 'sensors'          # the four sensor nodes
CONTROL = 'control'          # supervisor and controller
STIMULATOR = 'stimulator'    # the stimulator driver
RECORDING = 'recording'      # the recorder
LIVE_VIEW = 'live_view'      # the Foxglove WebSocket server
SUBSYSTEMS = (PLANT, SENSORS, CONTROL, STIMULATOR, RECORDING, LIVE_VIEW)
# The port of the Foxglove live view (Foxglove's default), bound to 127.0.0.1 only.
LIVE_VIEW_PORT = 8765

# Ack timeout of the stimulator link to the emulated device, s (the device itself: 0.2 s).
EMULATOR_ACK_TIMEOUT_S = 1.0
# The plant's wall-time wait for a period's delivery in a lockstep session, s (its default).
LOCKSTEP_WAIT_S = 0.5
# The stimulator's clock-stall guard in a lockstep session, s: longer than the plant's wait, so
# that the plant waiting for the first deliveries as the graph comes up is not taken for a
# stopped /clock. A guard that fired then would put the envelope's time on a wall-clock offset
# for the rest of the session, whose last bits change where a rate-limited rise floors on the
# wire: the same command line would no longer repeat its session. Meanwhile the device I/O's
# silence bound (wall time) guards the device as always.
LOCKSTEP_CLOCK_STALL_S = 2.0 * LOCKSTEP_WAIT_S


@dataclasses.dataclass
class NodeSpec:
    """One node executable of the graph: what `ros2 run PACKAGE EXECUTABLE --ros-args ...` runs."""

    package: str
    executable: str
    params_files: List[pathlib.Path] = dataclasses.field(default_factory=list)
    params: Dict[str, object] = dataclasses.field(default_factory=dict)
    subsystem: str = ''
    namespace: str = ''

    def ros_args(self) -> List[str]:
        """Return the --ros-args part of the command line."""
        args: List[str] = ['-r', f'__ns:={self.namespace}'] if self.namespace else []
        for path in self.params_files:
            args += ['--params-file', str(path)]
        for name, value in self.params.items():
            args += ['-p', f'{name}:={format_value(value)}']
        return args


def format_value(value: object) -> str:
    """Format a parameter value for `-p name:=value` (YAML syntax)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_value(item) for item in value) + ']'
    return repr(value)


@dataclasses.dataclass
class GraphOptions:
    """The choices a session makes about its graph."""

    hardware: bool = False
    patient: str = 'p1_paper002_female'
    sit_down_strategy: str = 'onzoff'
    standing_strategy: str = 'pid'
    protocol: str = 'sciencemode2'
    lockstep: bool = True
    stimulator_link: str = '/tmp/fes_session_stimulator'
    bags_dir: pathlib.Path = pathlib.Path('bags')
    session_name: str = ''
    # Split the recording into a rosbag2 bag directory of files this long (s of log time) or
    # this large (bytes), as ``ros2 bag record --max-bag-duration/--max-bag-size``; 0: one file.
    max_bag_duration_s: float = 0.0
    max_bag_size: int = 0
    seed: int = 0
    arm_share: Optional[float] = None
    controller_params: Sequence[pathlib.Path] = dataclasses.field(
        default_factory=lambda: [default_parameter_file()])
    record: bool = True
    namespace: str = ''
    live_view: bool = False
    live_view_port: int = LIVE_VIEW_PORT
    # Hardware session: each sensor board's serial port (a board left out keeps the port of its
    # parameter file), and whether the stimulator arms itself once its link is up (otherwise:
    # the lifecycle commands). The stimulator's port is ``stimulator_link``.
    sensor_ports: Dict[str, str] = dataclasses.field(default_factory=dict)
    autostart: bool = False


class GraphError(ValueError):
    """Graph options that no node could start with; the message names the option."""


# A ROS namespace: absolute, tokens of letters, digits and underscores, not starting with a digit.
NAMESPACE_PATTERN = re.compile(r'(/[A-Za-z_][A-Za-z0-9_]*)+')


def validate(options: GraphOptions) -> None:
    """
    Raise GraphError unless every node of the graph can start with ``options``.

    Checked before any node starts, so that a bad patient, strategy or file fails at once and
    leaves nothing behind. The nodes check their parameters again, in full, themselves.
    """
    if not options.hardware:
        try:
            load_named(options.patient)
        except ProfileError as error:
            raise GraphError(f'patient: {error}') from None
    for name, value, choices in (('sit_down', options.sit_down_strategy, SIT_DOWN_STRATEGIES),
                                 ('standing', options.standing_strategy, STANDING_STRATEGIES),
                                 ('protocol', options.protocol, PROTOCOLS)):
        if value not in choices:
            raise GraphError(f"{name}: '{value}' is not one of {list(choices)}")
    for path in options.controller_params:
        if not pathlib.Path(path).is_file():
            raise GraphError(f'controller parameters: no file {path}')
    try:
        load_config(read_parameter_files(options.controller_params))
    except (ValueError, yaml.YAMLError) as error:
        raise GraphError(f'controller parameters: {error}') from None
    if options.namespace and not NAMESPACE_PATTERN.fullmatch(options.namespace):
        raise GraphError(f"namespace: '{options.namespace}' is not an absolute ROS namespace "
                         "such as '/patient1'")
    if not 0 < options.live_view_port < 65536:
        raise GraphError(f'live view port: {options.live_view_port} is not a TCP port')
    if options.record:
        check_writable_directory(options.bags_dir)
        if not (math.isfinite(options.max_bag_duration_s) and options.max_bag_duration_s >= 0):
            raise GraphError(f'max bag duration: {options.max_bag_duration_s} s is not a '
                             'finite duration of at least 0 (0: no split)')
        if options.max_bag_size and options.max_bag_size < MIN_SPLIT_SIZE_BYTES:
            raise GraphError(f'max bag size: {options.max_bag_size} bytes is below the '
                             f'smallest split size ({MIN_SPLIT_SIZE_BYTES}); 0 means no split')


def check_writable_directory(path: pathlib.Path) -> None:
    """
    Raise GraphError unless ``path`` is, or can be made as, a directory this process writes in.

    Tried, not judged from permission bits (root passes those on /proc or a read-only mount):
    a scratch directory is made in ``path`` or in its nearest existing parent, and removed.
    """
    existing = path
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise GraphError(f'bags directory: {existing} is not a directory')
    try:
        os.rmdir(tempfile.mkdtemp(prefix='.fes_write_check_', dir=existing))
    except OSError as error:
        what = 'writable' if existing == path else f'creatable in {existing}'
        raise GraphError(f'bags directory: {path} is not {what} ({error.strerror})') from None


def graph_nodes(options: GraphOptions) -> List[NodeSpec]:
    """Return the nodes of the session that ``options`` describe (hardware or simulated)."""
    return hardware_graph(options) if options.hardware else session_graph(options)


def stimulator_channels_file() -> pathlib.Path:
    """Return the installed stimulator parameter file (channel map and patient limits)."""
    return config_path('fes_stimulator', 'stimulator', 'channels.yaml')


def session_graph(options: GraphOptions) -> List[NodeSpec]:
    """Return the nodes of a whole simulated session, in start order."""
    sim_time = {'use_sim_time': True} if options.lockstep else {}
    plant_params: Dict[str, object] = {
        'profile': options.patient, 'mode': 'lockstep' if options.lockstep else 'realtime',
        'initial_posture': 'seated', 'seed': options.seed}
    if options.lockstep:
        plant_params['lockstep.wait_timeout_s'] = LOCKSTEP_WAIT_S
    if options.arm_share is not None:
        plant_params['arm_share'] = options.arm_share
    nodes = [NodeSpec('fes_plant_sim', 'plant', params=plant_params, subsystem=PLANT)]
    nodes.append(NodeSpec(
        'fes_stimulator', 'stimulator_emulator',
        params_files=[config_path('fes_stimulator', 'stimulator', 'emulator.yaml')],
        params={**sim_time, 'protocol': options.protocol, 'link': options.stimulator_link},
        subsystem=PLANT))
    nodes += sensor_nodes({**sim_time, 'source': 'sim'}, {})
    nodes += control_nodes(options, sim_time)
    lockstep_clock = {'clock_stall_s': LOCKSTEP_CLOCK_STALL_S} if options.lockstep else {}
    nodes.append(stimulator_node(options, sim_time, options.stimulator_link, autostart=True,
                                 # The emulated device is a Python process sharing the
                                 # machine: it may answer later than a RehaStim's 100 ms.
                                 extra={'link.ack_timeout_s': EMULATOR_ACK_TIMEOUT_S,
                                        **lockstep_clock}))
    nodes += output_nodes(options, sim_time)
    return in_namespace(nodes, options.namespace)


def hardware_graph(options: GraphOptions) -> List[NodeSpec]:
    """Return the nodes of a session with the real stimulator and sensor boards, in start order."""
    nodes = sensor_nodes({'source': 'serial'}, options.sensor_ports)
    nodes += control_nodes(options, {})
    nodes.append(stimulator_node(options, {}, options.stimulator_link, options.autostart, {}))
    nodes += output_nodes(options, {})
    return in_namespace(nodes, options.namespace)


def sensor_nodes(common: Dict[str, object], ports: Dict[str, str]) -> List[NodeSpec]:
    """Return the sensor nodes, one per board, with ``common`` parameters and their ports."""
    return [NodeSpec('fes_sensors', board,
                     params_files=[config_path('fes_sensors', 'sensors', f'{board}.yaml')],
                     params={**common, **({'port': ports[board]} if ports.get(board) else {})},
                     subsystem=SENSORS)
            for board in SENSOR_BOARDS]


def control_nodes(options: GraphOptions, sim_time: Dict[str, object]) -> List[NodeSpec]:
    """Return the supervisor and the controller, with the session's strategies."""
    controllers = list(options.controller_params)
    strategies = {'sit_down_strategy': options.sit_down_strategy,
                  'standing_strategy': options.standing_strategy}
    return [NodeSpec('fes_control', 'supervisor',
                     params_files=controllers + [default_parameter_file('supervisor.yaml')],
                     params={**sim_time, **strategies}, subsystem=CONTROL),
            NodeSpec('fes_control', 'controller', params_files=controllers,
                     params={**sim_time, **strategies}, subsystem=CONTROL)]


def stimulator_node(options: GraphOptions, sim_time: Dict[str, object], port: str,
                    autostart: bool, extra: Dict[str, object]) -> NodeSpec:
    """Return the stimulator driver on ``port`` with the installed channel map and limits."""
    return NodeSpec('fes_stimulator', 'stimulator', params_files=[stimulator_channels_file()],
                    params={**sim_time, 'protocol': options.protocol, 'port': port,
                            'autostart': autostart, **extra},
                    subsystem=STIMULATOR)


def output_nodes(options: GraphOptions, sim_time: Dict[str, object]) -> List[NodeSpec]:
    """Return the recorder and the live view, as the options ask."""
    nodes = []
    if options.record:
        split = {key: value for key, value in (
            ('max_bag_duration', float(options.max_bag_duration_s)),
            ('max_bag_size', int(options.max_bag_size))) if value}
        nodes.append(NodeSpec('fes_recording', 'recorder',
                              params={**sim_time, 'output_dir': str(options.bags_dir),
                                      'session_name': options.session_name, **split},
                              subsystem=RECORDING))
    if options.live_view:
        # In simulation the model moves with the plant's true pose; on hardware, as measured.
        pose = 'joint_states' if options.hardware else 'plant/truth/body_pose'
        nodes.append(NodeSpec('fes_bringup', 'live_view',
                              params={**sim_time, 'port': options.live_view_port,
                                      'profile': options.patient, 'pose_topic': pose},
                              subsystem=LIVE_VIEW))
    return nodes


def in_namespace(nodes: List[NodeSpec], namespace: str) -> List[NodeSpec]:
    """Return ``nodes`` placed under ``namespace`` ('' for the root)."""
    for node in nodes:
        node.namespace = namespace
    return nodes
