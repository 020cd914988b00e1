"""Stale Fast DDS files in /dev/shm are removed; files a process holds are kept."""

import pathlib
import uuid

from fes_common import fastdds_shm


def test_only_files_no_process_holds_are_removed(monkeypatch, tmp_path: pathlib.Path) -> None:
    monkeypatch.setattr(fastdds_shm, 'SHM', tmp_path)
    tag = uuid.uuid4().hex[:8]
    stale = tmp_path / f'fastrtps_port{tag}'
    held = tmp_path / f'fastrtps_{tag}'
    other = tmp_path / f'not_fastdds_{tag}'
    for path in (stale, held, other):
        path.write_bytes(b'x')
    with open(held, 'rb'):   # this process holds it open
        assert fastdds_shm.remove_stale_files() == 1
    assert not stale.exists() and held.exists() and other.exists()
