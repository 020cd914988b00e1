"""
The stimulator node's handle on its guardian process (``fes_stimulator.guardian``).

Plain Python (threads, a socket pair, a child process; no rclpy). ``GuardianProcess`` starts the
guardian in a session of its own (so a Ctrl-C or Ctrl-Z meant for the node does not reach it),
sends it the node's messages, keeps its latest status, and sends the node's heartbeat from a
thread of its own, so a blocked executor does not look like a stopped node. If the guardian dies
the node sees its end of the socket close; ``restart_if_dead`` starts a new one with back-off,
whose first act is a Stop.
"""

import json
import os
import pathlib
import select
import socket
import subprocess
import sys
import threading
import time
from typing import Callable, cast, Dict, Optional

from fes_common.backoff import Backoff
from fes_stimulator.guardian import (EXIT_STOP_UNCONFIRMED, GuardianConfig, IoStatus,
                                     process_stopped)

HEARTBEAT_S = 0.05
READ_WAIT_S = 0.5
# The guardian reports every 50 ms. Silent for SILENCE_S, while this process could read: if the
# kernel says it is stopped (SIGSTOP), it is killed so that its successor can stop the device.
# A guardian that is only starved of CPU on a loaded machine is left alone: killing it would cut
# the output (seen in a soak at load 35). One silent for HUNG_S is hung, and killed. Before its
# first report it is starting (a Python start-up on a loaded machine can take seconds).
SILENCE_S = 1.0
HUNG_S = 5.0
START_UP_S = 20.0
SEND_TIMEOUT_S = HUNG_S     # a guardian that takes no message for this long is hung too


def _child_environment() -> Dict[str, str]:
    """Return os.environ with this package (and fes_common) importable by a plain python."""
    import fes_common
    import fes_stimulator
    paths = [str(pathlib.Path(cast(str, module.__file__)).resolve().parents[1])
             for module in (fes_stimulator, fes_common)]
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(paths + [p for p in [env.get('PYTHONPATH')] if p])
    return env


class GuardianProcess:
    """Start, talk to, watch and restart the guardian process of a stimulator node."""

    def __init__(self, config: GuardianConfig, backoff_initial_s: float = 0.25,
                 backoff_max_s: float = 4.0, log: Callable[[str], None] = print) -> None:
        self.config = config
        self._log = log
        self._backoff = Backoff(backoff_initial_s, backoff_max_s)
        self._next_start_s = 0.0
        self._send_lock = threading.Lock()
        self._status = IoStatus()
        self._sock: Optional[socket.socket] = None
        self.process: Optional[subprocess.Popen] = None
        self._alive = False
        self._closing = False
        self.starts = 0
        self.deaths = 0             # guardians that died (not asked to exit): each one a FAULT
        self.last_death = ''
        self.exit_code: Optional[int] = None

    def start(self) -> None:
        """Start a guardian process and the threads that read it and send the heartbeat."""
        ours, theirs = socket.socketpair()
        command = [sys.executable, '-m', 'fes_stimulator.guardian', '--fd', str(theirs.fileno()),
                   '--node-pid', str(os.getpid()), '--config', self.config.to_json()]
        try:
            self.process = subprocess.Popen(command, pass_fds=(theirs.fileno(),),
                                            start_new_session=True, env=_child_environment())
        finally:
            theirs.close()
        ours.settimeout(SEND_TIMEOUT_S)
        self._sock = ours
        self._status = IoStatus()
        self._alive = True
        self.exit_code = None
        self.starts += 1
        threading.Thread(target=self._read, args=(ours,), daemon=True,
                         name='guardian reader').start()
        threading.Thread(target=self._beat, args=(ours,), daemon=True,
                         name='guardian heartbeat').start()

    # --- talking to it --------------------------------------------------------------------------

    def send(self, message: Dict) -> bool:
        """Send one message; False (and the guardian counted as dead) if it cannot take it."""
        sock = self._sock
        if sock is None or not self._alive:
            return False
        line = (json.dumps(message) + '\n').encode()
        try:
            with self._send_lock:
                sock.sendall(line)
        except OSError as error:
            self._died(sock, f'could not send to it: {error}')
            return False
        return True

    def status(self) -> IoStatus:
        """Return the guardian's latest report (a disconnected link before the first)."""
        return self._status

    def alive(self) -> bool:
        """Whether the guardian process is running and connected."""
        return self._alive

    def _read(self, sock: socket.socket) -> None:
        buffer = bytearray()
        heard = time.monotonic()
        reported = False
        while True:
            try:
                readable = select.select([sock], [], [], READ_WAIT_S)[0]
                # Nothing for READ_WAIT_S of waiting. (After a stall of this process, a Fast
                # DDS publish holding the interpreter lock, its reports are waiting: readable.)
                if not readable:
                    self._judge_silence(sock, time.monotonic() - heard, reported)
                    continue
                data = sock.recv(65536)
            except (OSError, ValueError):      # closed here (ValueError: a closed socket's fd)
                data = b''
            heard = time.monotonic()
            if not data:
                self._died(sock, 'its connection closed')
                return
            buffer += data
            *lines, rest = buffer.split(b'\n')
            buffer = bytearray(rest)
            reported = reported or bool(lines)
            if lines:
                try:
                    self._status = IoStatus(**json.loads(lines[-1]))
                except (TypeError, ValueError) as error:
                    self._log(f'unreadable guardian status ignored: {error}')

    def _judge_silence(self, sock: socket.socket, silence_s: float, reported: bool) -> None:
        """Kill a guardian that is stopped (after SILENCE_S) or hung (after HUNG_S)."""
        process = self.process
        if not self._alive or sock is not self._sock or process is None:
            return
        if not reported:
            why = 'never reported' if silence_s > START_UP_S else ''
        elif silence_s > HUNG_S:
            why = f'sent nothing for {silence_s:.1f} s (hung)'
        elif silence_s > SILENCE_S and process_stopped(process.pid):
            why = f'sent nothing for {silence_s:.1f} s and is stopped'
        else:
            why = ''
        if why:
            self._log(f'the device I/O process {why}: killed, to be restarted')
            process.kill()

    def _beat(self, sock: socket.socket) -> None:
        while self._alive and self._sock is sock:
            if not self.send({'op': 'hb'}):
                return
            time.sleep(HEARTBEAT_S)

    def _died(self, sock: socket.socket, why: str) -> None:
        if sock is not self._sock or not self._alive:
            return
        self._alive = False
        process = self.process
        if process is not None:
            try:
                self.exit_code = process.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                process.kill()
                self.exit_code = process.wait()
        if not self._closing:
            self.deaths += 1
            self.last_death = f'{why}, exit code {self.exit_code}'
            self._log(f'the device I/O process died ({self.last_death})')

    # --- lifetime -------------------------------------------------------------------------------

    def restart_if_dead(self, now_s: float) -> bool:
        """Start a new guardian if this one died and the back-off allows; True if started."""
        if self._alive or self._closing or now_s < self._next_start_s:
            return False
        self._next_start_s = now_s + self._backoff.next_delay()
        self.start()
        return True

    def reset_backoff(self) -> None:
        """Let the next restart come without delay again (the link came up)."""
        self._backoff.reset()

    def close(self, timeout_s: Optional[float] = None) -> None:
        """
        Ask the guardian to Stop and exit; wait for it (then terminate, then kill).

        It writes Stop until the device confirms it, for up to ``linger_s``: the default
        ``timeout_s`` leaves it that long and 1 s more.
        """
        self._closing = True
        process, sock = self.process, self._sock
        if process is None:
            return
        self.send({'op': 'close'})
        if timeout_s is None:
            timeout_s = self.config.linger_s + 1.0
        for wait_s, action in ((timeout_s, process.terminate), (1.0, process.kill)):
            try:
                process.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                action()
        self.exit_code = process.wait()
        if self.exit_code == EXIT_STOP_UNCONFIRMED:
            self._log('the device did not confirm the Stop: it may still stimulate (a RehaStim 1 '
                      'has no watchdog): switch it off')
        self._alive = False
        if sock is not None:
            sock.close()
        self._sock = None
        self.process = None
