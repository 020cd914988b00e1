"""The soak report's recording verdict: reliable topics exact, best-effort ones by share."""

import pathlib

from fes_bringup.soak import run_soak
from fes_bringup.soak.gaps import Gap
from fes_recording.bag_reader import read_channels
from fes_recording.bag_writer import BagWriter

QOS = {'history': 'keep_last', 'depth': 10, 'durability': 'volatile',
       'deadline_ns': 9223372036854775807, 'lifespan_ns': 9223372036854775807,
       'liveliness': 'automatic', 'liveliness_lease_duration_ns': 0,
       'avoid_ros_namespace_conventions': False}


def report(recorded: dict, published: dict, best_effort: set) -> run_soak.SoakReport:
    result = run_soak.SoakReport(60.0, 3, [], [], 100, {}, warmup_s=10.0)
    result.recorded, result.published, result.best_effort_topics = recorded, published, \
        best_effort
    return result


def test_best_effort_is_read_from_the_offered_qos_of_the_recorded_channel(
        tmp_path: pathlib.Path) -> None:
    path = tmp_path / 'qos.mcap'
    writer = BagWriter(str(path))
    writer.add_channel('/plant/raw/gyro', 'std_msgs/msg/String', 'string data\n',
                       [dict(QOS, reliability='best_effort')])
    writer.add_channel('/stim/command', 'std_msgs/msg/String', 'string data\n',
                       [dict(QOS, reliability='reliable')])
    writer.close()
    channels = read_channels(str(path))
    assert run_soak.best_effort(channels, 'plant/raw/gyro')
    assert not run_soak.best_effort(channels, 'stim/command (pid)')
    assert not run_soak.best_effort(channels, 'not/recorded')


def test_a_reliable_gap_fails_and_best_effort_drops_fail_only_below_the_share() -> None:
    fine = report({'plant/raw/gyro': 9995, 'stim/command (pid)': 500},
                  {'plant/raw/gyro': 10000, 'stim/command (pid)': 500}, {'plant/raw/gyro'})
    fine.best_effort_gaps = [Gap('plant/raw/gyro', 1.0, 1.01)]
    assert fine.ok and fine.best_effort_short == []
    short = report({'plant/raw/gyro': 9980}, {'plant/raw/gyro': 10000}, {'plant/raw/gyro'})
    assert not short.ok and short.best_effort_short == ['plant/raw/gyro']
    lost = report({'stim/command (pid)': 499}, {'stim/command (pid)': 500}, set())
    lost.gaps = [Gap('stim/command (pid)', 2.0, 2.02)]
    assert not lost.ok
    assert 'reliable topics: 1 unexcused' in lost.text()


def test_best_effort_messages_lost_inside_an_injected_window_do_not_count_against_the_share(
        ) -> None:
    # 1.5 % lost, all of it while a fault was injected (a restarted process loading the CPU).
    excused = report({'plant/raw/goniometer': 4189}, {'plant/raw/goniometer': 4251},
                     {'plant/raw/goniometer'})
    assert excused.best_effort_short == ['plant/raw/goniometer']
    excused.excused_missing = {'plant/raw/goniometer': 62}
    assert excused.recorded_share('plant/raw/goniometer') == 1.0
    assert excused.ok
    # The same loss with only part of it inside the window still fails.
    excused.excused_missing = {'plant/raw/goniometer': 20}
    assert excused.best_effort_short == ['plant/raw/goniometer'] and not excused.ok
