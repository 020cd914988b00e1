"""The insole node: per-foot vertical force and centre of pressure on ``insoles``."""

from typing import List, Optional

from fes_common import parameters
from fes_common.node_main import run_node
from fes_common.qos import SENSOR_QOS
from fes_msgs.msg import FootForce, Insoles
from fes_sensors.insole_cop import centre_of_pressure
from fes_sensors.pipeline import Sample
from fes_sensors.sensor_node import SensorNode
from rclpy.time import Time

CELL_NAMES = ('left_heel', 'left_first_metatarsal', 'left_fifth_metatarsal',
              'right_heel', 'right_first_metatarsal', 'right_fifth_metatarsal')
# Cell positions in the foot frame, m (docs/contracts.md): heel, first and fifth metatarsal
# heads of the left foot, y mirrored for the right.
CELL_X_M = (0.02, 0.17, 0.16, 0.02, 0.17, 0.16)
CELL_Y_M = (0.0, 0.03, -0.03, 0.0, -0.03, 0.03)
# Plausible cell forces, N: the 12-bit full scale is 1000 N; a saturated cell (4095 counts,
# 1000 N) is out of range since its true load is unknown; small negative values are noise.
RANGE_MIN = (-1.0,) * 6
RANGE_MAX = (999.7,) * 6
CELLS_PER_FOOT = 3


class InsoleNode(SensorNode):
    """Insole pressure sensors under both feet (paper 002), three cells per foot."""

    def __init__(self) -> None:
        super().__init__('insole', 'insole', CELL_NAMES, RANGE_MIN, RANGE_MAX)

    def declare_outputs(self) -> None:
        """Declare the frame id, cell positions and load threshold; the insoles publisher."""
        self.frame_id = parameters.declare_string(
            self, 'frame_id', 'foot', 'header.frame_id of insoles (the foot frame family)',
            read_only=True)
        count = self.spec.channels
        self.cell_x = parameters.declare_float_list(
            self, 'cells.x_m', CELL_X_M, 'cell x (forward from the heel) in the foot frame, m',
            length=count, read_only=True)
        self.cell_y = parameters.declare_float_list(
            self, 'cells.y_m', CELL_Y_M, 'cell y (to the left) in the foot frame, m',
            length=count, read_only=True)
        # A choice: below 20 N (about 3 % of a 69 kg patient's weight, paper 002) the foot is
        # taken as unloaded and its centre of pressure as undefined.
        self.min_load_n = parameters.declare_float(
            self, 'min_load_n', 20.0, 0.0, 1000.0,
            'below this total force a foot has no centre of pressure (NaN), N', read_only=True)
        self.insoles_pub = self.create_publisher(Insoles, 'insoles', SENSOR_QOS)

    def _foot(self, side: str, sample: Sample, first: int) -> FootForce:
        cells = slice(first, first + CELLS_PER_FOOT)
        load = centre_of_pressure(sample.values[cells], self.cell_x[cells], self.cell_y[cells],
                                  self.min_load_n)
        foot = FootForce()
        foot.side = side
        foot.force_n = load.force_n
        foot.cop_x_m = load.cop_x_m
        foot.cop_y_m = load.cop_y_m
        foot.cell_forces_n = [float(v) for v in sample.values[cells]]
        return foot

    def publish_sample(self, sample: Sample, stamp: Time) -> None:
        """Publish both feet's force and centre of pressure."""
        msg = Insoles()
        msg.header.stamp = stamp.to_msg()
        msg.header.frame_id = self.frame_id
        msg.left = self._foot('left', sample, 0)
        msg.right = self._foot('right', sample, CELLS_PER_FOOT)
        self.insoles_pub.publish(msg)


def main(args: Optional[List[str]] = None) -> None:
    """Run the insole node."""
    run_node(InsoleNode, args)
