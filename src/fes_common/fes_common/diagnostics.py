"""A /diagnostics array of one named status (diagnostic_msgs, no rclpy): every node's own."""

from typing import Mapping

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
# How often a node publishes its status (wall time), s: the aggregator's timeout is 5 s.
PERIOD_S = 1.0


def diagnostic_array(stamp: Time, name: str, level: bytes, message: str,
                     values: Mapping[str, object], hardware_id: str = '') -> DiagnosticArray:
    """Return a DiagnosticArray with one status: ``values`` as key/value strings, in order."""
    status = DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id)
    status.values = [KeyValue(key=key, value=str(value)) for key, value in values.items()]
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array
