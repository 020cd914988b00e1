"""Closed-loop latency benchmark of the real-time graph, its bare-rclpy baseline, CPU shares."""
