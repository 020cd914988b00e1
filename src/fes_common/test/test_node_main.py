"""run_node: the main loop of every node, its stops and its refusal of unknown parameters."""

import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

from fes_common.node_main import EXIT_BAD_PARAMETERS, run_node
from fes_common.parameters import declare_float
from fes_common.processes import PARENT_PID_VARIABLE
import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import Empty


class PublishesAfterShutdown(Node):
    """A timer that shuts the context down and then publishes, as a Ctrl-C mid-callback does."""

    def __init__(self) -> None:
        super().__init__('publishes_after_shutdown')
        self.publisher = self.create_publisher(Empty, 'ticks', 10)
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        rclpy.shutdown()
        self.publisher.publish(Empty())   # raises: the context is no longer valid


class FailsInCallback(Node):
    """A timer whose callback raises while the context is still running."""

    def __init__(self) -> None:
        super().__init__('fails_in_callback')
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        raise ValueError('a real bug')


def test_a_publish_interrupted_by_shutdown_is_not_a_failure(ros_domain_id: int) -> None:
    run_node(PublishesAfterShutdown, args=[])
    assert not rclpy.ok()


def test_a_callback_error_while_running_still_propagates(ros_domain_id: int) -> None:
    with pytest.raises(ValueError, match='a real bug'):
        run_node(FailsInCallback, args=[])
    assert not rclpy.ok()


def test_a_bad_node_construction_propagates_and_shuts_down(ros_domain_id: int) -> None:
    def make_node() -> Node:
        raise ValueError('parameter gain_p: must be positive')

    with pytest.raises(ValueError, match='gain_p'):
        run_node(make_node, args=[])
    assert not rclpy.ok()


class SignalledMidCallback(Node):
    """A timer callback that receives SIGINT part-way through its work, as Ctrl-C may land."""

    completed = False   # set by the callback once its work is done

    def __init__(self) -> None:
        super().__init__('signalled_mid_callback')
        self.timer = self.create_timer(0.01, self.on_timer)

    def on_timer(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        total = 0
        for value in range(100000):   # Python runs signal handlers between these bytecodes
            total += value
        SignalledMidCallback.completed = total > 0


def test_ctrl_c_lets_the_callback_in_progress_finish(ros_domain_id: int) -> None:
    pytest_handler = signal.getsignal(signal.SIGINT)
    SignalledMidCallback.completed = False
    run_node(SignalledMidCallback, args=[])
    assert SignalledMidCallback.completed   # no KeyboardInterrupt half-way through
    assert not rclpy.ok()
    assert signal.getsignal(signal.SIGINT) is pytest_handler


class DeclaresALimit(Node):
    """A node with one safety limit and a nested parameter, as the stimulator has."""

    def __init__(self) -> None:
        super().__init__('declares_a_limit')
        declare_float(self, 'max_pulse_width_us', 300.0, 0.0, 500.0, 'limit')
        declare_float(self, 'standing.left.kp_us_per_deg', 1.0, 0.0, 100.0, 'gain')
        self.create_timer(0.01, rclpy.shutdown)   # a node that starts stops at once


@pytest.mark.parametrize('overrides, named, nearest', [
    (['-p', 'max_pulse_widht_us:=250.0'], 'max_pulse_widht_us', 'max_pulse_width_us'),
    (['-p', 'standing.left.kp_us_per_degg:=2.0'], 'standing.left.kp_us_per_degg',
     'standing.left.kp_us_per_deg'),
])
def test_a_misspelt_parameter_is_refused_by_name(ros_domain_id: int,
                                                 capfd: pytest.CaptureFixture,
                                                 overrides: list, named: str,
                                                 nearest: str) -> None:
    with pytest.raises(SystemExit) as exit_info:
        run_node(DeclaresALimit, args=['--ros-args'] + overrides)
    assert exit_info.value.code == EXIT_BAD_PARAMETERS
    error = capfd.readouterr().err
    assert f"does not declare '{named}' (did you mean '{nearest}'?)" in error
    assert 'Traceback' not in error
    assert not rclpy.ok()


def test_a_misspelt_parameter_in_a_params_file_is_refused(ros_domain_id: int,
                                                          capfd: pytest.CaptureFixture,
                                                          tmp_path: pathlib.Path) -> None:
    params = tmp_path / 'limits.yaml'
    params.write_text('declares_a_limit:\n  ros__parameters:\n    max_pulse_width_us: 250.0\n'
                      '    standing:\n      left:\n        kp_us_per_degg: 2.0\n')
    with pytest.raises(SystemExit):
        run_node(DeclaresALimit, args=['--ros-args', '--params-file', str(params)])
    assert "'standing.left.kp_us_per_degg'" in capfd.readouterr().err


def test_declared_overrides_and_other_nodes_sections_are_accepted(
        ros_domain_id: int, tmp_path: pathlib.Path) -> None:
    params = tmp_path / 'limits.yaml'
    params.write_text('declares_a_limit:\n  ros__parameters:\n    max_pulse_width_us: 250.0\n'
                      'another_node:\n  ros__parameters:\n    max_pulse_widht_us: 1.0\n')
    run_node(DeclaresALimit, args=['--ros-args', '--params-file', str(params),
                                   '-p', 'use_sim_time:=false'])   # declared by rclpy itself
    assert not rclpy.ok()


# A node that logs and publishes while it is destroyed, as the stimulator's last Stop and the
# recorder's end of file do; stopped with SIGINT as `ros2 run` and the session stop nodes.
STOPPED_BY_SIGNAL = """
import sys
from fes_common.node_main import run_node
from rclpy.node import Node
from std_msgs.msg import Empty


class LastWords(Node):
    def __init__(self):
        super().__init__('last_words')
        self.publisher = self.create_publisher(Empty, 'ticks', 10)
        self.create_timer(0.01, lambda: self.publisher.publish(Empty()))
        self.get_logger().info('started')

    def destroy_node(self):
        self.get_logger().info('stopping')
        self.publisher.publish(Empty())
        super().destroy_node()


run_node(LastWords)
print('returned', flush=True)
"""


def start_probe(env: dict) -> subprocess.Popen:
    probe = subprocess.Popen([sys.executable, '-c', STOPPED_BY_SIGNAL], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    assert 'started' in probe.stdout.readline()
    return probe


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_stopped_node_shuts_down_without_error_lines(ros_env: dict, signum: int) -> None:
    probe = start_probe(ros_env)
    probe.send_signal(signum)
    output, _ = probe.communicate(timeout=20)
    assert probe.returncode == 0, output
    assert 'stopping' in output and 'returned' in output
    for line in ('Failed to publish', 'RCLError', 'Traceback', 'context is invalid'):
        assert line not in output, output


def test_a_node_stops_when_the_process_that_started_it_dies(ros_env: dict) -> None:
    # The node's parent is a shell that is killed; the node must not outlive it.
    script = (f'{sys.executable} -c "$PROBE" > "$OUT" 2>&1 & echo $! ; '
              'while ! grep -q started "$OUT"; do sleep 0.05; done; kill -KILL $$')
    with tempfile.NamedTemporaryFile('r') as out:
        env = {**ros_env, 'PROBE': STOPPED_BY_SIGNAL, 'OUT': out.name}
        shell = subprocess.Popen(['bash', '-c', f'export {PARENT_PID_VARIABLE}=$$; {script}'],
                                 env=env, stdout=subprocess.PIPE, text=True)
        node_pid = int(shell.stdout.readline())
        shell.wait(timeout=20)
        deadline = time.monotonic() + 10.0
        while pathlib.Path(f'/proc/{node_pid}').exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not pathlib.Path(f'/proc/{node_pid}').exists(), 'the node outlived its parent'
        output = out.read()
    assert 'stopping' in output, output   # stopped the normal way (SIGTERM), not killed
