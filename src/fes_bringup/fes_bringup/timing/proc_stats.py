"""
CPU time and resident memory of a process, from /proc (Linux), plain Python.

/proc/<pid>/stat fields 14 and 15 (utime, stime) are in clock ticks (proc(5)); VmRSS in
/proc/<pid>/status is in kB.
"""

import os
from typing import Optional

CLOCK_TICKS_PER_S = os.sysconf('SC_CLK_TCK')


def parse_cpu_ticks(stat_line: str) -> int:
    """Return utime + stime (ticks) from a /proc/<pid>/stat line (the name may hold spaces)."""
    # The command name is in parentheses and may contain spaces or ')': split after the last ')'.
    fields = stat_line[stat_line.rindex(')') + 2:].split()
    # fields[0] is field 3 (state), so utime (14) and stime (15) are fields[11] and fields[12].
    return int(fields[11]) + int(fields[12])


def cpu_seconds(pid: int) -> Optional[float]:
    """Return the CPU time (user + system) used so far by ``pid``, or None if it is gone."""
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return parse_cpu_ticks(stat.read()) / CLOCK_TICKS_PER_S
    except (OSError, ValueError, IndexError):
        return None


def parse_rss_kib(status_text: str) -> Optional[int]:
    """Return VmRSS in KiB from the text of /proc/<pid>/status, or None if absent."""
    for line in status_text.splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    return None


def rss_bytes(pid: int) -> Optional[int]:
    """Return the resident set size of ``pid`` in bytes, or None if it is gone."""
    try:
        with open(f'/proc/{pid}/status') as status:
            kib = parse_rss_kib(status.read())
    except OSError:
        return None
    return None if kib is None else kib * 1024
