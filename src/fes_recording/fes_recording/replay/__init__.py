"""
Replay of recorded sessions through controllers, offline.

``open_loop``: the recorded sensor stream through any controller, and the differences from the
recorded commands; ``closed_loop``: the recorded requests re-enacted on the simulated patient;
``output_bag``: the MCAP a replay writes; ``cli``: the command line (``python -m
fes_recording.replay``).
"""
