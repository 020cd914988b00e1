"""
``./fes session``: bad input refused before any node starts; ROS_DOMAIN_ID honoured.

A start that fails leaves nothing behind; Ctrl-C sits the patient down before it stops.
"""

import pathlib
import socket
import sys
import threading
from typing import List

from fes_bringup import graph, session
from fes_common import domains
from fes_msgs.msg import Phase
from fes_msgs.srv import RequestTransition
import pytest


class NoNodeMayStart:
    """Stands in for NodeProcess: records any attempt to start a node."""

    started: List[str] = []

    def __init__(self, package: str, executable: str, *args: object, **kwargs: object) -> None:
        NoNodeMayStart.started.append(executable)
        raise AssertionError(f'{executable} was started')


@pytest.fixture
def no_node_may_start(monkeypatch: pytest.MonkeyPatch) -> List[str]:
    NoNodeMayStart.started = []
    monkeypatch.setattr(session, 'NodeProcess', NoNodeMayStart)

    def no_lease() -> None:
        raise AssertionError('a domain was leased')
    monkeypatch.setattr(domains, 'DomainLease', no_lease)   # nor a domain be leased
    return NoNodeMayStart.started


@pytest.mark.parametrize('argv, message', [
    (['--patient', 'does_not_exist'], "no patient profile named 'does_not_exist'"),
    (['--patient', '/nowhere/patient.yaml'], '/nowhere/patient.yaml'),
])
def test_a_bad_patient_fails_before_any_node_starts(no_node_may_start: List[str],
                                                    tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture,
                                                    argv: List[str], message: str) -> None:
    assert session.main(argv + ['--bags-dir', str(tmp_path)]) == 1
    assert message in capsys.readouterr().err
    assert no_node_may_start == []
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize('bags_dir, message', [
    ('/proc/fes_bags', 'bags directory: /proc/fes_bags is not creatable in /proc'),
    ('{tmp}/a_file/bags', 'is not a directory'),
])
def test_a_bags_directory_that_cannot_be_written_fails_before_any_node_starts(
        no_node_may_start: List[str], tmp_path: pathlib.Path, capsys: pytest.CaptureFixture,
        bags_dir: str, message: str) -> None:
    (tmp_path / 'a_file').write_text('')
    assert session.main(['--bags-dir', bags_dir.format(tmp=tmp_path)]) == 1
    assert message in capsys.readouterr().err
    assert no_node_may_start == []
    assert [p.name for p in tmp_path.iterdir()] == ['a_file']


@pytest.mark.parametrize('argv, message', [
    (['--stand-s', '-5'], '--stand-s: -5 s: must be a finite duration above zero'),
    (['--stand-s', 'nan'], '--stand-s: nan s: must be a finite duration above zero'),
    (['--wall-timeout-s', '0'], '--wall-timeout-s: 0 s'),
    (['--seed', '-1'], '--seed: -1: must be zero or more'),
    (['--sit-down', 'onzof'], "invalid choice: 'onzof'"),
    (['--name', '../escape'], "--name '../escape': a file name"),
])
def test_bad_arguments_are_refused(no_node_may_start: List[str], capsys: pytest.CaptureFixture,
                                   argv: List[str], message: str) -> None:
    with pytest.raises(SystemExit) as exit_info:
        session.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert no_node_may_start == []


def test_a_bad_user_domain_is_refused_before_any_node(no_node_may_start: List[str],
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture) -> None:
    monkeypatch.setenv('ROS_DOMAIN_ID', '300')
    assert session.main([]) == 1
    assert 'ROS_DOMAIN_ID=300 is outside [0, 232]' in capsys.readouterr().err
    assert no_node_may_start == []


def test_a_live_view_port_in_use_is_refused_before_any_node(
        no_node_may_start: List[str], capsys: pytest.CaptureFixture) -> None:
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen()
        port = taken.getsockname()[1]
        assert session.main(['--live-view', '--live-view-port', str(port)]) == 1
    assert f'live view: 127.0.0.1:{port} is not free' in capsys.readouterr().err
    assert no_node_may_start == []


def test_a_port_left_in_time_wait_by_a_previous_session_is_free() -> None:
    with socket.socket() as server:
        server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        server.bind(('127.0.0.1', 0))
        server.listen()
        port = server.getsockname()[1]
        with socket.create_connection(('127.0.0.1', port)) as client:
            connection, _ = server.accept()
            connection.close()            # the server closes first: its side waits in TIME_WAIT
            assert client.recv(1) == b''
    session.check_port_free(port)


def test_the_user_s_domain_is_used_and_only_an_unset_one_leased(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    chosen = domains.session_domain({'ROS_DOMAIN_ID': '65'})
    assert isinstance(chosen, domains.UserDomain) and chosen.domain_id == 65
    env = domains.session_environment(chosen)
    assert env['ROS_DOMAIN_ID'] == '65'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'   # the user's choice stands
    leased = domains.session_domain({'ROS_DOMAIN_ID': ' '})
    try:
        assert isinstance(leased, domains.DomainLease)
        assert domains.FIRST_DOMAIN <= leased.domain_id <= domains.LAST_DOMAIN
        isolated = domains.session_environment(leased)
        assert isolated['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
        assert isolated['ROS_DOMAIN_ID'] == str(leased.domain_id)
    finally:
        leased.release()
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID='abc' is not an integer"):
        domains.session_domain({'ROS_DOMAIN_ID': 'abc'})


def test_ctrl_c_asks_for_the_sit_down_first_then_the_stop() -> None:
    ctrl_c = session.StopSignals()
    ctrl_c.check()                       # nothing pressed: nothing to do
    ctrl_c(2, None)
    with pytest.raises(session.SitDownRequested):
        ctrl_c.check()
    ctrl_c.check()                       # acted on once only
    ctrl_c(15, None)                     # SIGTERM counts as a press too
    with pytest.raises(session.StopRequested):
        ctrl_c.check()


class SeatedOperator:
    """An operator seated with a stand-up asked for; the supervisor answers SIT_DOWN as told."""

    def __init__(self, pending: object, answer_phase: int) -> None:
        self.phase = Phase.SITTING
        self.pending = pending
        self.answer_phase = answer_phase
        self.requests: List[int] = []
        self.waited: List[str] = []

    def request(self, kind: int, check: object, at_s: float = 0.0) -> object:
        self.requests.append(kind)
        self.phase = self.answer_phase
        return RequestTransition.Response(accepted=True, phase=self.answer_phase)

    def wait(self, what: str, condition: object, check: object) -> None:
        self.waited.append(what)
        self.phase = Phase.SITTING

    def wait_sim(self, seconds: float, check: object) -> None:
        self.waited.append(f'{seconds} s')


class NoNodes:
    """A graph whose nodes all run."""

    def check(self) -> None:
        pass


@pytest.mark.parametrize('answer_phase, waits', [(Phase.SITTING, []),
                                                 (Phase.BUCKLE1, ['sitting', '1.0 s'])])
def test_a_stop_before_a_scheduled_stand_up_cancels_it(answer_phase: int,
                                                       waits: List[str]) -> None:
    # Stopped while the STAND_UP waits for its sample: SIT_DOWN cancels it (SITTING), or, had it
    # just begun, sits the patient down (BUCKLE1), and the session finishes seated.
    operator, outcome = SeatedOperator(RequestTransition.Request.STAND_UP, answer_phase), \
        session.Outcome()
    session.sit_down_after_ctrl_c(operator, NoNodes(), outcome)
    assert operator.requests == [RequestTransition.Request.SIT_DOWN]
    assert operator.waited == waits and outcome.completed


def test_a_stop_while_seated_with_nothing_asked_asks_nothing() -> None:
    operator, outcome = SeatedOperator(None, Phase.SITTING), session.Outcome()
    session.sit_down_after_ctrl_c(operator, NoNodes(), outcome)
    assert operator.requests == [] and outcome.completed


class GonePipe:
    """A stdout whose reader has gone (``./fes session | tee`` after Ctrl-C killed tee)."""

    def write(self, text: str) -> int:
        raise BrokenPipeError(32, 'Broken pipe')

    def flush(self) -> None:
        raise BrokenPipeError(32, 'Broken pipe')


def test_a_gone_terminal_does_not_stop_the_sit_down(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, 'stdout', GonePipe())
    ctrl_c = session.StopSignals()
    ctrl_c(2, None)                      # prints its notice: must not raise
    session.say('  t = 1.00 s  phase STANDING')
    with pytest.raises(session.SitDownRequested):
        ctrl_c.check()


@pytest.mark.graph
def test_a_failed_start_leaves_no_recording_and_uses_the_user_s_domain(
        ros_domain_id: int, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture) -> None:
    # A node that dies at start, after the recorder opened its file: the run fails, names the
    # node and its log, and takes the junk recording away.
    def start_then_fail(graph: session.Graph) -> None:
        (tmp_path / 'bags' / 'failed_start.mcap').write_bytes(b'\x89MCAP0\r\n')
        raise session.SessionError('node plant exited with code 2; see plant.log')

    (tmp_path / 'bags').mkdir()
    monkeypatch.setattr(session.Graph, 'start', start_then_fail)
    status = session.main(['--name', 'failed_start', '--bags-dir', str(tmp_path / 'bags')])
    output = capsys.readouterr()
    assert status == 1
    assert 'node plant exited with code 2' in output.err
    assert list((tmp_path / 'bags').iterdir()) == []
    # ros_domain_id set ROS_DOMAIN_ID: the session used it rather than a domain of its own.
    assert f'ROS domain {ros_domain_id}, your ROS_DOMAIN_ID' in output.out


class FakeNode:
    """Stands in for NodeProcess: records each start; the emulator makes its port a bit later."""

    started: List[tuple] = []
    port: pathlib.Path = pathlib.Path()

    def __init__(self, package: str, executable: str, *args: object, **kwargs: object) -> None:
        FakeNode.started.append((executable, FakeNode.port.exists()))
        if executable == 'stimulator_emulator':
            threading.Timer(0.3, FakeNode.port.touch).start()
        self.process = self

    def poll(self) -> None:
        return None


def test_the_driver_starts_once_the_emulated_device_s_port_exists(
        monkeypatch: pytest.MonkeyPatch, tmp_path: pathlib.Path) -> None:
    FakeNode.started, FakeNode.port = [], tmp_path / 'stimulator_pty'
    monkeypatch.setattr(session, 'NodeProcess', FakeNode)
    options = graph.GraphOptions(stimulator_link=str(FakeNode.port))
    specs = graph.session_graph(options)
    session.Graph(specs, {}, tmp_path).start()
    order = [name for name, _ in FakeNode.started]
    assert order == [spec.executable for spec in specs]
    ports = dict(FakeNode.started)
    assert not ports['stimulator_emulator'] and ports['stimulator'], FakeNode.started
