"""
The algorithm code imports without ROS.

Controllers, supervisor state machine, protocol codecs, safety envelope, filters, plant.

Each module is imported in a fresh interpreter in which rclpy and every ROS message package
refuse to import, so a module that pulls in rclpy, directly or through another module, fails
here. The same interpreter shows that a node module does fail under the block (the check can
fail).
"""

import subprocess
import sys
import textwrap

import pytest

ALGORITHMS = {
    'fes_common': ['contract', 'backoff', 'parameter_files'],
    'fes_control': [
        'controllers.bilateral', 'controllers.channels', 'controllers.factory',
        'controllers.onoff', 'controllers.onzoff', 'controllers.open_loop', 'controllers.params',
        'controllers.pd_gravity', 'controllers.phases', 'controllers.ramp',
        'controllers.sit_down', 'controllers.standing', 'controllers.switch',
        'supervisor.follower', 'supervisor.session_controller', 'supervisor.state_machine'],
    'fes_stimulator': ['command_authority', 'current_density', 'device_emulator', 'envelope',
                       'guardian', 'guardian_client', 'link', 'protocols', 'rise_bound',
                       'sciencemode1', 'sciencemode2', 'silence_bound', 'stimulator_core',
                       'transport'],
    'fes_sensors': ['boards', 'calibration', 'frame_codec', 'health', 'insole_cop', 'pipeline',
                    'trajectories', 'velocity_filter'],
    'fes_plant_sim': ['anthropometry', 'batch', 'body', 'chain', 'contact', 'kinematics000',
                      'muscle_curves', 'muscles', 'patient', 'plant', 'sensors',
                      'quiet_standing.closed_chain', 'quiet_standing.model',
                      'quiet_standing.nakamura', 'quiet_standing.table1'],
}
MODULES = [f'{package}.{module}' for package, modules in ALGORITHMS.items()
           for module in modules]

BLOCK = textwrap.dedent("""
    import importlib, importlib.abc, sys

    class NoRos(importlib.abc.MetaPathFinder):
        ROS = ('rclpy', 'rcl_interfaces', 'fes_msgs', 'builtin_interfaces', 'rosgraph_msgs',
               'lifecycle_msgs')

        def find_spec(self, name, path=None, target=None):
            top = name.split('.')[0]
            if top in self.ROS or top.endswith('_msgs') or top.endswith('_srvs'):
                raise ImportError(f'{name} imported by algorithm code')
            return None

    sys.meta_path.insert(0, NoRos())
    failed = []
    for name in sys.argv[1:]:
        try:
            importlib.import_module(name)
        except ImportError as error:
            failed.append(f'{name}: {error}')
    print('\\n'.join(failed))
""")


def imports_failing_without_ros(modules):
    result = subprocess.run([sys.executable, '-c', BLOCK, *modules], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return [line for line in result.stdout.splitlines() if line]


def test_every_algorithm_module_imports_without_rclpy() -> None:
    assert imports_failing_without_ros(MODULES) == []


@pytest.mark.parametrize('node_module', ['fes_control.controller_node',
                                         'fes_stimulator.stimulator_node'])
def test_a_node_module_does_not(node_module: str) -> None:
    failing = imports_failing_without_ros([node_module])
    assert len(failing) == 1 and 'imported by algorithm code' in failing[0], failing
