"""The four sensor nodes (hardware:=true: on their serial boards; else on the plant's frames)."""

from fes_bringup import graph
from fes_bringup.launch_graph import launch_description


def generate_launch_description():
    """Return the launch description; `ros2 launch ... -s` lists its arguments."""
    return launch_description([graph.SENSORS])
