"""Goniometer, insole, gyroscope and handle-force nodes with health checks."""
