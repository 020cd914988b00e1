"""Start node executables as child processes, the way `ros2 run` would, and stop them."""

import pathlib
import signal
import subprocess
from typing import Dict, List, Optional


def node_executable(package: str, executable: str) -> str:
    """Path of a node executable as ``ros2 run`` finds it: <prefix>/lib/<package>/<executable>."""
    from ament_index_python.packages import get_package_prefix
    path = pathlib.Path(get_package_prefix(package)) / 'lib' / package / executable
    if not path.exists():
        raise FileNotFoundError(f'{path} does not exist: is the workspace built?')
    return str(path)


class NodeProcess:
    """A node executable started as a child process; always stop it (use as a context manager)."""

    def __init__(self, package: str, executable: str, env: Dict[str, str],
                 ros_args: Optional[List[str]] = None, log_path: Optional[str] = None) -> None:
        command = [node_executable(package, executable)]
        if ros_args:
            command += ['--ros-args'] + list(ros_args)
        self.command = command
        self._log = open(log_path, 'w') if log_path else subprocess.DEVNULL
        self.process = subprocess.Popen(command, env=env, stdout=self._log,
                                        stderr=subprocess.STDOUT)

    def __enter__(self) -> 'NodeProcess':
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.stop()

    def stop(self, timeout_s: float = 5.0) -> Optional[int]:
        """SIGINT, then SIGKILL after ``timeout_s``; return the exit code."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        return self.process.returncode
