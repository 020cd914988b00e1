"""The Foxglove live view on ws://127.0.0.1:live_view_port."""

from fes_bringup import graph
from fes_bringup.launch_graph import launch_description


def generate_launch_description():
    """Return the launch description; `ros2 launch ... -s` lists its arguments."""
    return launch_description([graph.LIVE_VIEW], defaults={'live_view': 'true'})
