"""The phase supervisor of the sit-stand-sit task, and the session controller built on it."""
