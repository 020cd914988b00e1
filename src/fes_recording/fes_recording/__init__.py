"""
Recording of sessions to MCAP, and their replay.

The MCAP writing and reading (rosbag2's ``ros2`` profile), ros2msg schema text, QoS and session
metadata, topic filters, recovery of a cut recording, and the offline replay of a session
through any controller (``replay``); the recorder and bag player nodes wrap these.
"""
