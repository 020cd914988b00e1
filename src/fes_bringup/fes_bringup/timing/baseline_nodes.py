"""
The baseline: three bare rclpy relay processes with the closed loop's hops and message types.

``python -m fes_bringup.timing.baseline_nodes in|mid|out LINK``. ``in`` reads fixed-size
goniometer frames from the pty at LINK and publishes one sensor_msgs/JointState (six joints) per
frame; ``mid`` answers each with one fes_msgs/StimulationCommand; ``out`` writes one packet per
command to the pty at LINK. No decoding, validation, controller or envelope: what is left is
rclpy, DDS and the serial hops, so the loop's latency over this is the project's overhead. The
frame's sequence counter rides in the messages so that the benchmark pairs samples and packets.
"""

import os
import struct
import sys
import threading
from typing import List, Optional

from fes_common.contract import JOINT_NAMES
from fes_common.node_main import run_node
from fes_common.qos import COMMAND_PUBLISHER_QOS, COMMAND_QOS, SENSOR_QOS
from fes_msgs.msg import StimulationCommand
from rclpy.node import Node
from sensor_msgs.msg import JointState

FRAME_BYTES = 22          # a goniometer frame (fes_sensors README, serial frame)
SEQUENCE = struct.Struct('<I')
SEQUENCE_OFFSET = 3       # after the sync pair and the board id
PACKET_BYTES = 23         # a ScienceMode2 StartChannelListMode for six active channels
JOINTS = list(JOINT_NAMES)
TOPIC_SAMPLES = 'baseline/joint_states'
TOPIC_COMMANDS = 'baseline/stim/command'


def encode_packet(sequence: int) -> bytes:
    """Return the ``out`` relay's packet: the sequence, padded to PACKET_BYTES."""
    return SEQUENCE.pack(sequence).ljust(PACKET_BYTES, b'\0')


def decode_packet(data: bytes) -> int:
    """Return the sequence of an ``out`` packet."""
    return SEQUENCE.unpack_from(data)[0]


class RelayIn(Node):
    """Read frames from a pty in a thread and publish a JointState for each."""

    def __init__(self, link: str) -> None:
        super().__init__('baseline_in')
        self.publisher = self.create_publisher(JointState, TOPIC_SAMPLES, SENSOR_QOS)
        self.fd = os.open(link, os.O_RDONLY | os.O_NOCTTY)
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        buffer = b''
        while True:
            try:
                buffer += os.read(self.fd, 4096)
            except OSError:
                return
            while len(buffer) >= FRAME_BYTES:
                frame, buffer = buffer[:FRAME_BYTES], buffer[FRAME_BYTES:]
                msg = JointState()
                msg.header.stamp = self.get_clock().now().to_msg()
                msg.name = JOINTS
                msg.position = [float(SEQUENCE.unpack_from(frame, SEQUENCE_OFFSET)[0])] + [0.0] * 5
                msg.velocity = [0.0] * 6
                self.publisher.publish(msg)


class RelayMid(Node):
    """Answer each JointState with a StimulationCommand."""

    def __init__(self) -> None:
        super().__init__('baseline_mid')
        self.publisher = self.create_publisher(StimulationCommand, TOPIC_COMMANDS,
                                               COMMAND_PUBLISHER_QOS)
        self.sequence = 0
        self.create_subscription(JointState, TOPIC_SAMPLES, self.on_sample, SENSOR_QOS)

    def on_sample(self, msg: JointState) -> None:
        """Publish one command carrying the sample's sequence."""
        command = StimulationCommand()
        command.header.stamp = msg.header.stamp
        command.source = 'baseline'
        command.sequence = self.sequence
        self.sequence += 1
        command.pulse_width_us = [msg.position[0]] + [0.0] * 7
        command.current_ma = [0.0] * 8
        self.publisher.publish(command)


class RelayOut(Node):
    """Write one packet per StimulationCommand to a pty."""

    def __init__(self, link: str) -> None:
        super().__init__('baseline_out')
        self.fd = os.open(link, os.O_WRONLY | os.O_NOCTTY)
        self.create_subscription(StimulationCommand, TOPIC_COMMANDS, self.on_command,
                                 COMMAND_QOS)

    def on_command(self, msg: StimulationCommand) -> None:
        """Write the packet at once."""
        os.write(self.fd, encode_packet(int(msg.pulse_width_us[0])))


def main(argv: Optional[List[str]] = None) -> None:
    """Run one relay: ``in LINK``, ``mid`` or ``out LINK``."""
    argv = sys.argv[1:] if argv is None else argv
    role = argv[0]
    if role == 'in':
        run_node(lambda: RelayIn(argv[1]))
    elif role == 'mid':
        run_node(RelayMid)
    elif role == 'out':
        run_node(lambda: RelayOut(argv[1]))
    else:
        raise SystemExit(f'unknown role {role!r}: use in, mid or out')


if __name__ == '__main__':
    main()
