"""The QoS profiles of the graph: sensor streams, commands, and latched state."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos import qos_profile_sensor_data

# Sensor streams: best effort, keep last 5 (a late sample is worth less than the next one).
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

# Commands (stim/command): reliable with a small depth; the stimulator drops stale ones itself.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# State a late joiner needs at once (phase, stimulator state, sensor health): latched.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
