"""
What every package of the FES stack shares.

``contract``: the constants of docs/contracts.md (no rclpy; algorithm code imports it). The rest
are rclpy helpers for the nodes: loopback-only discovery default, QoS profiles, parameter
declaration with ranges, the node main loop, node processes, and pytest fixtures.
"""
