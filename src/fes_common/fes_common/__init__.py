"""
Shared rclpy helpers of the FES stack.

Loopback-only discovery default, QoS profiles, parameter declaration with ranges, the node main
loop, and pytest fixtures for rclpy tests. Algorithm code never imports this package.
"""
