"""
Session recording to MCAP and replay, without rclpy.

The MCAP writing and reading, ros2msg schema text, QoS metadata, session metadata, topic
filters and the offline replay engine; the recorder and bag player nodes wrap these.
"""
