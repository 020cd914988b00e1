"""The soak test of the whole real-time graph under injected faults, and its checks."""
