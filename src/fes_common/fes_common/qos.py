"""The QoS profiles of the graph: sensor streams, commands, and latched state."""

from fes_common.contract import PHASE_LIVELINESS_LEASE_S
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile
from rclpy.qos import qos_profile_sensor_data, ReliabilityPolicy


def reliable(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Return a reliable keep-last profile of ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


def deep_history(qos: QoSProfile, depth: int = 1000) -> QoSProfile:
    """Return ``qos``'s reliability and durability with keep-last ``depth`` (no drops)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=qos.reliability,
                      durability=qos.durability)


# Sensor streams: best effort, keep last 5 (a late sample is worth less than the next one).
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

# Commands (stim/command): reliable with a small depth; the stimulator drops stale ones itself.
COMMAND_QOS = reliable(5)

# The stim/command writers: the same with a second of history at 100 Hz. A reliable writer
# with a short history drops what a lagging reader has not acknowledged yet: a recorder stalled
# for 1.5 s at start-up lost 12 commands of the stand-up from the recording. Readers keep
# COMMAND_QOS (a stalled stimulator takes the newest few, not a second of stale commands).
COMMAND_PUBLISHER_QOS = reliable(100)

# What a device delivered (stim/delivered): reliable with a deep history. A reliable writer
# with a short history drops what a lagging reader has not acknowledged yet, and a lost zero
# report reads as output that never stopped (the soak's monitor lost 4 to 12 in 4,000 so).
DELIVERY_QOS = reliable(1000)

# State a late joiner needs at once (phase, stimulator state, sensor health): latched.
LATCHED_QOS = reliable(1, DurabilityPolicy.TRANSIENT_LOCAL)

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
PER_SAMPLE_PHASE_QOS = reliable(100)
