"""The QoS profiles of the graph: sensor streams, commands, and latched state."""

from fes_common.contract import PHASE_LIVELINESS_LEASE_S
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile
from rclpy.qos import qos_profile_sensor_data, ReliabilityPolicy

# Sensor streams: best effort, keep last 5 (a late sample is worth less than the next one).
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

# Commands (stim/command): reliable with a small depth; the stimulator drops stale ones itself.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# The stim/command writers: the same with a second of history at 100 Hz. A reliable writer
# with a short history drops what a lagging reader has not acknowledged yet: a recorder stalled
# for 1.5 s at start-up lost 12 commands of the stand-up from the recording. Readers keep
# COMMAND_QOS (a stalled stimulator takes the newest few, not a second of stale commands).
COMMAND_PUBLISHER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# What a device delivered (stim/delivered): reliable with a deep history. A reliable writer
# with a short history drops what a lagging reader has not acknowledged yet, and a lost zero
# report reads as output that never stopped (the soak's monitor lost 4 to 12 in 4,000 so).
DELIVERY_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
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

# The supervisor's `phase`: latched, and alive only while the supervisor asserts it (DDS
# MANUAL_BY_TOPIC, fes_common.contract.PHASE_LIVELINESS_LEASE_S). The supervisor offers it; a
# subscriber that must notice a dead supervisor requests it (and then matches no publisher that
# does not offer it); one that need not (recorder, operator) may keep LATCHED_QOS.
PHASE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
    liveliness=LivelinessPolicy.MANUAL_BY_TOPIC,
    liveliness_lease_duration=Duration(seconds=PHASE_LIVELINESS_LEASE_S),
)

# `phase/per_sample`: the supervisor's phase after each joint_states sample, every one of them
# (reliable, deep enough for a subscriber some samples behind).
PER_SAMPLE_PHASE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
