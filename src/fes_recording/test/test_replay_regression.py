"""
Regression fixtures: every sample session in bags/ replays to its recorded commands exactly.

Each bags/sample_*.mcap is replayed offline through the controller and parameters recorded with
it (the ``controller`` metadata, else the recorded parameters of the controller node). A failure
means the controllers now compute something else from the same recorded inputs: if that change
is intended, record the fixtures again (the synthetic session with a stimulator fault: ``python
src/fes_recording/test/test_record_sample_session.py``; the main job's: ``./fes session --name
sample_main_job_onzoff``). ``sample_synthetic_sit_stand_sit.mcap`` was written by an earlier
version of that script (system time, no fault) and by the recorder of that time (one chunk for
every topic together): it stays as it is, so that old recordings are shown to replay too.
"""

import pathlib

from fes_recording import bag_reader
from fes_recording.replay import cli as replay
from fes_recording.replay import open_loop
import pytest

BAGS = sorted((pathlib.Path(__file__).resolve().parents[3] / 'bags').glob('sample_*.mcap'))
MAX_FIXTURE_BYTES = 5 * 1024 * 1024      # committed sample sessions stay under 5 MB each


@pytest.mark.parametrize('bag', BAGS, ids=[b.name for b in BAGS])
def test_fixture_replays_exactly(bag: pathlib.Path, tmp_path: pathlib.Path) -> None:
    assert bag.stat().st_size < MAX_FIXTURE_BYTES
    assert bag_reader.is_complete(str(bag)), f'{bag} was not finished (recover it first)'
    outcome = replay.run_replay(str(bag), output=str(tmp_path / 'replayed.mcap'))
    assert outcome.comparison.matched > 0, f'{bag} has no command answering a sample'
    assert outcome.comparison.identical, (
        f'{bag} ({outcome.factory}):\n' + open_loop.format_comparison(outcome.comparison))
