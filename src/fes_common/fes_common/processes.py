"""Start node executables as child processes, the way `ros2 run` would, and stop them."""

import os
import pathlib
import signal
import subprocess
from typing import Dict, Iterable, List, Optional

# Set in a node's environment: the process that started it. fes_common.node_main then asks the
# kernel for SIGTERM should that process die first, so no node outlives its session or test.
PARENT_PID_VARIABLE = 'FES_PARENT_PID'


def node_executable(package: str, executable: str) -> str:
    """Path of a node executable as ``ros2 run`` finds it: <prefix>/lib/<package>/<executable>."""
    from ament_index_python.packages import get_package_prefix
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist: is the workspace built?')
    return str(path)


class NodeProcess:
    """
    A node executable started as a child process; always stop it (use as a context manager).

    The child runs in a process group of its own: Ctrl-C in a terminal signals the whole
    foreground group, and the parent decides how its nodes stop (a session sits the patient down
    first), so they must not get it directly.
    """

    def __init__(self, package: str, executable: str, env: Dict[str, str],
                 ros_args: Optional[List[str]] = None, log_path: Optional[str] = None) -> None:
        command = [node_executable(package, executable)]
        if ros_args:
            command += ['--ros-args'] + list(ros_args)
        self.command = command
        self._log = open(log_path, 'w') if log_path else subprocess.DEVNULL
        env = {**env, PARENT_PID_VARIABLE: str(os.getpid())}
        self.process = subprocess.Popen(command, env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT, process_group=0)
        self._stop_requested = False

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def request_stop(self) -> None:
        """
        Send SIGTERM once; ``stop`` then waits for the exit.

        A running node stops on it as on Ctrl-C (fes_common.node_main); one still importing
        ends quietly, where SIGINT would print a KeyboardInterrupt traceback into its log.
        """
        if self.process.poll() is None and not self._stop_requested:
            self._stop_requested = True
            self.process.send_signal(signal.SIGTERM)

    def stop(self, timeout_s: float = 5.0) -> Optional[int]:
        """SIGTERM, then SIGKILL after ``timeout_s``; return the exit code."""
        self.request_stop()
        try:
            self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        return self.process.returncode


def stop_all(processes: Iterable[NodeProcess], timeout_s: float = 5.0) -> List[Optional[int]]:
    """
    Stop several node processes at once and return their exit codes.

    SIGTERM goes to all of them first, so their shutdowns (about 0.3 s each, mostly DDS) overlap
    instead of adding up; each then gets ``timeout_s`` before SIGKILL.
    """
    processes = list(processes)
    for process in processes:
        process.request_stop()
    return [process.stop(timeout_s) for process in processes]
