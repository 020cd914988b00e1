"""
The node graph of a simulated closed-loop session, as node executables with their parameters.

What a launch file would say on a full ROS 2 install, as data: the session command, the soak test
and the graph tests start the same graph from here. Every node runs on the plant's /clock
(lockstep) or on wall time (real time).
"""

import dataclasses
import pathlib
from typing import Dict, List, Optional, Sequence

from fes_common.config import config_path
from fes_common.contract import SENSOR_BOARDS
from fes_control.controllers.factory import default_parameter_file
# Ack timeout of the stimulator link to the emulated device, s (the device itself: 0.2 s).
EMULATOR_ACK_TIMEOUT_S = 1.0


@dataclasses.dataclass
class NodeSpec:
    """One node executable of the graph: what `ros2 run PACKAGE EXECUTABLE --ros-args ...` runs."""

    package: str
    executable: str
    params_files: List[pathlib.Path] = dataclasses.field(default_factory=list)
    params: Dict[str, object] = dataclasses.field(default_factory=dict)

    def ros_args(self) -> List[str]:
        """Return the --ros-args part of the command line."""
        args: List[str] = []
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

    patient: str = 'p1_paper002_female'
    sit_down_strategy: str = 'onzoff'
    standing_strategy: str = 'pid'
    protocol: str = 'sciencemode2'
    lockstep: bool = True
    stimulator_link: str = '/tmp/fes_session_stimulator'
    bags_dir: pathlib.Path = pathlib.Path('bags')
    session_name: str = ''
    seed: int = 0
    arm_share: Optional[float] = None
    controller_params: Sequence[pathlib.Path] = dataclasses.field(
        default_factory=lambda: [default_parameter_file()])
    record: bool = True


def stimulator_channels_file() -> pathlib.Path:
    """Return the installed stimulator parameter file (channel map and patient limits)."""
    return config_path('fes_stimulator', 'stimulator', 'channels.yaml')


def session_graph(options: GraphOptions) -> List[NodeSpec]:
    """Return the nodes of a whole simulated session, in start order."""
    sim_time = {'use_sim_time': True} if options.lockstep else {}
    plant_params: Dict[str, object] = {
        'profile': options.patient, 'mode': 'lockstep' if options.lockstep else 'realtime',
        'initial_posture': 'seated', 'seed': options.seed}
    if options.arm_share is not None:
        plant_params['arm_share'] = options.arm_share
    nodes = [NodeSpec('fes_plant_sim', 'plant', params=plant_params)]
    nodes.append(NodeSpec(
        'fes_stimulator', 'stimulator_emulator',
        params_files=[config_path('fes_stimulator', 'stimulator', 'emulator.yaml')],
        params={**sim_time, 'protocol': options.protocol, 'link': options.stimulator_link}))
    for board in SENSOR_BOARDS:
        nodes.append(NodeSpec('fes_sensors', board,
                              params_files=[config_path('fes_sensors', 'sensors',
                                                        f'{board}.yaml')],
                              params={**sim_time, 'source': 'sim'}))
    controllers = list(options.controller_params)
    strategies = {'sit_down_strategy': options.sit_down_strategy,
                  'standing_strategy': options.standing_strategy}
    nodes.append(NodeSpec('fes_control', 'supervisor',
                          params_files=controllers + [default_parameter_file('supervisor.yaml')],
                          params={**sim_time, **strategies}))
    nodes.append(NodeSpec('fes_control', 'controller', params_files=controllers,
                          params={**sim_time, **strategies}))
    nodes.append(NodeSpec('fes_stimulator', 'stimulator',
                          params_files=[stimulator_channels_file()],
                          params={**sim_time, 'protocol': options.protocol,
                                  'port': options.stimulator_link, 'autostart': True,
                                  # The emulated device is a Python process sharing the
                                  # machine: it may answer later than a RehaStim's 100 ms.
                                  'link.ack_timeout_s': EMULATOR_ACK_TIMEOUT_S}))
    if options.record:
        nodes.append(NodeSpec('fes_recording', 'recorder',
                              params={**sim_time, 'output_dir': str(options.bags_dir),
                                      'session_name': options.session_name}))
    return nodes
