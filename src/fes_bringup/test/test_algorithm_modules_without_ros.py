"""
The algorithm code imports without ROS, and its types check.

Controllers, supervisor state machine, protocol codecs, safety envelope, filters, plant.

Each module is imported in a fresh interpreter in which rclpy and every ROS message package
refuse to import, so a module that pulls in rclpy, directly or through another module, fails
here. The same interpreter shows that a node module does fail under the block (the check can
fail). The same modules are type-checked with mypy (the checker ament_mypy runs on a full
install), with the repository's mypy.ini; a module with a known type error shows that the
check reports one.
"""

import pathlib
import subprocess
import sys
import textwrap

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]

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


def module_file(module: str) -> pathlib.Path:
    package, _, rest = module.partition('.')
    base = ROOT / 'src' / package / package / rest.replace('.', '/')
    return base / '__init__.py' if base.is_dir() else base.with_suffix('.py')


def type_errors(files, cache_dir: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, '-m', 'mypy', '--config-file', str(ROOT / 'mypy.ini'),
         '--cache-dir', str(cache_dir), *map(str, files)],
        cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_the_algorithm_modules_type_check(tmp_path: pathlib.Path) -> None:
    files = [module_file(module) for module in MODULES]
    assert all(path.is_file() for path in files)
    result = type_errors(files, tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'no issues found in {len(files)} source files' in result.stdout


def test_the_type_check_reports_a_wrong_type(tmp_path: pathlib.Path) -> None:
    wrong = tmp_path / 'wrong.py'
    wrong.write_text('from fes_common.contract import NUM_CHANNELS\n\n\n'
                     'def channels() -> str:\n    return NUM_CHANNELS\n')
    result = type_errors([wrong], tmp_path / 'cache')
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'Incompatible return value type (got "int", expected "str")' in result.stdout
