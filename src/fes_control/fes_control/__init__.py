"""Phase supervisor, sit-stand-sit controllers, MCAP recording and replay."""
