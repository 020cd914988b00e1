"""
The board emulator node: the plant's raw frames written to a pseudo-terminal as a board would.

Subscribes ``plant/raw/<board>`` and writes every frame, encoded as the board's serial frame, to
a pseudo-terminal whose slave path it links at the ``link`` parameter. Faults for tests:
``fault.corrupt_every_n`` (flip a count byte, so the checksum fails), ``fault.drop_every_n``
(skip a frame: a sequence gap), ``fault.garbage_every_n`` (noise bytes between frames), and
``~/unplug`` (std_srvs/Trigger: the pty and link vanish for ``unplug_duration_s``, then come
back on a new pty).
"""

import os
from typing import List, Optional

from fes_common import parameters
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.qos import SENSOR_QOS
from fes_msgs.msg import AcquisitionFrame
from fes_sensors.boards import board, BOARD_NAMES
from fes_sensors.frame_codec import HEADER_LEN, MAX_CHANNELS
from fes_sensors.pty_board import PtyBoard
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

# Noise between frames: contains a false sync pair, so the parser's resynchronisation is tested.
GARBAGE = b'\x00\xa5\x5a\xff\x13'
FAULTS = ('fault.corrupt_every_n', 'fault.drop_every_n', 'fault.garbage_every_n')


class BoardEmulatorNode(Node):
    """One emulated acquisition board on a pseudo-terminal."""

    def __init__(self) -> None:
        super().__init__('board_emulator')
        name = parameters.declare_string(self, 'board', 'goniometer', 'board to emulate',
                                         choices=BOARD_NAMES, read_only=True)
        link = parameters.declare_string(
            self, 'link', f'/tmp/fes_{name}_board', 'symlink to the pty slave (the port)',
            read_only=True)
        reliable = parameters.declare_bool(
            self, 'sim.reliable', False, 'subscribe to plant/raw/<board> reliably (lockstep)',
            read_only=True)
        self.unplug_s = parameters.declare_float(
            self, 'unplug_duration_s', 1.0, 0.01, 60.0, 'how long ~/unplug removes the board, s')
        self.faults = {fault: parameters.declare_int(
            self, fault, 0, 0, 1000000, 'inject this fault into every n-th frame (0 = never)')
            for fault in FAULTS}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.board = PtyBoard(board(name), link)
        if os.path.lexists(link) and not os.path.islink(link):
            raise parameters.ParameterError('link', f'{link} exists and is not a symlink')
        path = self.board.plug()
        self.frames_in = 0
        self.frames_ignored = 0
        # One timer, armed by each unplug and cancelled by its replug: a timer destroyed from
        # a callback races the executor's wait set.
        self._replug_timer = self.create_timer(self.unplug_s, self._replug)
        self._replug_timer.cancel()
        qos = SENSOR_QOS
        if reliable:
            qos = QoSProfile(depth=SENSOR_QOS.depth, reliability=ReliabilityPolicy.RELIABLE)
        self.create_subscription(AcquisitionFrame, f'plant/raw/{name}', self._on_frame, qos)
        self.create_service(Trigger, '~/unplug', self._on_unplug)
        self.get_logger().info(f'{name} board on {path}, linked at {link}')

    def _on_set_parameters(self, params: List[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name in self.faults:
                self.faults[param.name] = int(param.value)
            elif param.name == 'unplug_duration_s':
                self.unplug_s = float(param.value)
        return SetParametersResult(successful=True)

    def _due(self, fault: str) -> bool:
        every = self.faults[fault]
        return every > 0 and self.frames_in % every == 0

    def _on_frame(self, msg: AcquisitionFrame) -> None:
        if msg.board != self.board.spec.name or not 1 <= len(msg.counts) <= MAX_CHANNELS:
            self.frames_ignored += 1
            self.get_logger().warning(
                f"ignoring frames of board '{msg.board}' with {len(msg.counts)} counts",
                once=True)
            return
        self.frames_in += 1
        if self._due('fault.drop_every_n'):
            return
        frame = bytearray(self.board.encode(msg.sequence, msg.counts))
        if self._due('fault.corrupt_every_n'):
            frame[HEADER_LEN] ^= 0x5A   # first count byte: only the checksum can tell
        if self._due('fault.garbage_every_n'):
            frame = bytearray(GARBAGE) + frame
        self.board.write(bytes(frame))

    def _on_unplug(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Trigger.Response:
        if not self.board.plugged:
            response.success = False
            response.message = 'already unplugged'
            return response
        self.board.unplug()
        self._replug_timer.timer_period_ns = int(self.unplug_s * 1e9)
        self._replug_timer.reset()
        response.success = True
        response.message = f'unplugged for {self.unplug_s} s'
        self.get_logger().warning(response.message)
        return response

    def _replug(self) -> None:
        self._replug_timer.cancel()
        path = self.board.plug()
        self.get_logger().info(f'plugged back on {path}')

    def destroy_node(self) -> None:
        """Remove the link and close the pty."""
        self.board.unplug()
        super().destroy_node()


def main(args: Optional[List[str]] = None) -> None:
    """Run the board emulator node."""
    run_node(BoardEmulatorNode, args)
