"""
Remove Fast DDS shared-memory files that no running process holds.

A process killed with SIGKILL (the crash tests and the soak kill nodes on purpose) leaves its
Fast DDS segments, ports and locks in /dev/shm. A later participant that opens a stale port can
block its publishers for about a second per health check (eProsima/Fast-DDS issues 5053, 5469,
6535), which stalls lockstep graphs. This does what ``fastdds shm clean`` does (that tool is not
on PyPI): a file is removed only if no process has it open or mapped. The test fixtures
call it before each graph.
"""

import os
import pathlib
from typing import Set

SHM = pathlib.Path('/dev/shm')
PREFIXES = ('fastrtps_', 'sem.fastrtps_')


def files_in_use() -> Set[str]:
    """Return the paths under SHM that any process has open or mapped."""
    prefix = f'{SHM}/'
    used: Set[str] = set()
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            with open(f'/proc/{pid}/maps') as maps:
                used.update(line.split(None, 5)[5].strip() for line in maps
                            if prefix in line and len(line.split(None, 5)) == 6)
            for fd in os.listdir(f'/proc/{pid}/fd'):
                try:
                    target = os.readlink(f'/proc/{pid}/fd/{fd}')
                except OSError:
                    continue
                if target.startswith(prefix):
                    used.add(target)
        except (OSError, IndexError):
            continue   # the process ended, or is not ours to read
    return used


def remove_stale_files() -> int:
    """Remove the Fast DDS files of /dev/shm no process holds; return how many."""
    if not SHM.is_dir():
        return 0
    used = files_in_use()
    removed = 0
    for path in SHM.iterdir():
        if path.name.startswith(PREFIXES) and str(path) not in used:
            try:
                path.unlink()
                removed += 1
            except OSError:
                pass   # removed meanwhile, or not ours
    return removed
