"""A one-line description of the machine, printed by every benchmark beside its figures."""

import os
import platform


def describe_machine() -> str:
    """CPU model, core count, memory and OS/Python versions of this machine."""
    cpu = platform.processor() or 'unknown CPU'
    try:
        with open('/proc/cpuinfo') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    cpu = line.split(':', 1)[1].strip()
                    break
    except OSError:
        pass
    memory = ''
    try:
        with open('/proc/meminfo') as meminfo:
            kib = int(meminfo.readline().split()[1])
            memory = f', {kib / 2**20:.0f} GiB RAM'
    except (OSError, ValueError, IndexError):
        pass
    return (f'{cpu}, {os.cpu_count()} cores{memory}, {platform.system()} {platform.release()}, '
            f'Python {platform.python_version()}')
