"""
The ``controller`` node: the controller of the current phase, on each joint_states sample.

Thin wrapper around fes_control.controllers.switch.PhaseSwitch. It follows ``phase`` (latched,
from the supervisor) and ``stim/state`` (a stimulator fault or e-stop gives zero), runs the
active controller on every valid ``joint_states`` sample and publishes ``stim/command`` with
source, phase, sequence and header.stamp = the sample's stamp. In FAULT the fallbacks run
without the knee signals, so commands go out on a timer stamped with the node clock (the sensor
that failed may have stopped). Every parameter of config/controllers/controllers.yaml is
declared with its range; a bad value fails at start with its name.
"""

import math
import time
from typing import Dict, Mapping, Optional

from builtin_interfaces.msg import Time
from fes_common.node_main import run_node
from fes_common.parameters import declare_float, declare_string, declare_string_list
from fes_common.qos import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from fes_control.controllers.channels import DEFAULT_CHANNEL_MUSCLES
from fes_control.controllers.factory import GROUPS, load_config, SCALAR_SPECS
from fes_control.controllers.factory import SIT_DOWN_STRATEGIES, STANDING_STRATEGIES
from fes_control.controllers.params import all_keys, ParamSpec
from fes_control.controllers.phases import FAULT, NAMES, SITTING
from fes_control.controllers.switch import PhaseSwitch
from fes_msgs.msg import Phase, StimulationCommand, StimulatorState
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

# A controller that has not heard the latched phase by then says so (it commands zero).
PHASE_WAIT_WARNING_S = 5.0


def declare_specs(node: Node, specs: Mapping[str, ParamSpec]) -> Dict[str, object]:
    """Declare each spec as a ranged double parameter; return {name: value}."""
    return {name: declare_float(node, name, spec.default, spec.low, spec.high, spec.description,
                                read_only=True)
            for name, spec in specs.items()}


def declare_controller_parameters(node: Node) -> Dict[str, object]:
    """Declare every controller parameter and return the flat dotted mapping."""
    values: Dict[str, object] = {}
    for group, specs in GROUPS.items():
        values.update(declare_specs(node, all_keys(group, specs)))
    values.update(declare_specs(node, {spec.name: spec for spec in SCALAR_SPECS}))
    values['channel_muscles'] = declare_string_list(
        node, 'channel_muscles', DEFAULT_CHANNEL_MUSCLES,
        'muscle group per channel 1-8 (docs/contracts.md)', length=8, read_only=True)
    values['standing_strategy'] = declare_string(
        node, 'standing_strategy', 'pid', 'standing controller', STANDING_STRATEGIES,
        read_only=True)
    values['sit_down_strategy'] = declare_string(
        node, 'sit_down_strategy', 'onzoff', 'sitting-down controller', SIT_DOWN_STRATEGIES,
        read_only=True)
    return values


def stamp_seconds(stamp: Time) -> float:
    """Return a builtin_interfaces/Time as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


class ControllerNode(Node):
    """Publish the stimulation command of the current phase's controller."""

    def __init__(self) -> None:
        super().__init__('controller')
        self.switch = PhaseSwitch(load_config(declare_controller_parameters(self)))
        period = declare_float(self, 'fallback_period_s', 0.02, 0.005, 0.5,
                               'period of the FAULT fallback commands, s (the stimulator times '
                               'out commands older than its own timeout)', read_only=True)
        self.phase = SITTING
        self.previous_phase = SITTING
        self.started_s = time.monotonic()
        self.phase_received = False
        self.stimulator_blocked = False
        self.sequences: Dict[str, int] = {}
        self.rejected_samples = 0
        self.publisher = self.create_publisher(StimulationCommand, 'stim/command', COMMAND_QOS)
        self.create_subscription(Phase, 'phase', self.on_phase, LATCHED_QOS)
        self.create_subscription(StimulatorState, 'stim/state', self.on_stimulator_state,
                                 LATCHED_QOS)
        self.create_subscription(JointState, 'joint_states', self.on_joint_states, SENSOR_QOS)
        self.create_timer(period, self.on_timer)
        self.get_logger().info(
            f'standing: {self.switch.standing.name}, sitting down: {self.switch.sit_down.name}')

    def _select(self) -> None:
        if self.switch.set_phase(self.phase, self.previous_phase, self.stimulator_blocked):
            self.get_logger().info(
                f'phase {NAMES.get(self.phase, self.phase)}: source {self.switch.active.name}')

    def on_phase(self, msg: Phase) -> None:
        """Switch to the controller of the new phase (bumpless)."""
        if msg.phase not in NAMES:
            self.get_logger().error(f'unknown phase {msg.phase} ignored')
            return
        self.phase, self.previous_phase = msg.phase, msg.previous_phase
        self.phase_received = True
        self._select()

    def on_stimulator_state(self, msg: StimulatorState) -> None:
        """Track whether the stimulator is faulted or e-stopped (then the output is zero)."""
        blocked = msg.device_state == StimulatorState.DEVICE_FAULT or msg.envelope_state in (
            StimulatorState.ENVELOPE_FAULT, StimulatorState.ENVELOPE_ESTOP)
        if blocked != self.stimulator_blocked:
            self.stimulator_blocked = blocked
            self._select()

    def on_joint_states(self, msg: JointState) -> None:
        """Run the active controller on one sample, unless it is the timer-driven fallback."""
        if self.phase == FAULT:
            return
        positions = dict(zip(msg.name, msg.position))
        velocities = dict(zip(msg.name, msg.velocity))
        problem = self._sample_problem(positions, velocities)
        if problem is not None:
            self.rejected_samples += 1
            self.get_logger().warning(f'sample rejected ({problem}); '
                                      f'{self.rejected_samples} so far',
                                      throttle_duration_sec=1.0)
            return
        pulse_width, current = self.switch.step(stamp_seconds(msg.header.stamp), positions,
                                                velocities)
        self.publish(msg.header.stamp, pulse_width, current)

    def _sample_problem(self, positions: Mapping[str, float],
                        velocities: Mapping[str, float]) -> Optional[str]:
        if not self.switch.needs_knee:
            return None
        for name in ('knee_left', 'knee_right'):
            if name not in positions or name not in velocities:
                return f'{name} missing'
            if not (math.isfinite(positions[name]) and math.isfinite(velocities[name])):
                return f'{name} not finite'
        return None

    def on_timer(self) -> None:
        """In FAULT, publish the open-loop fallback (hold or ramp-down) on the node clock."""
        waited_s = time.monotonic() - self.started_s
        if not self.phase_received and waited_s > PHASE_WAIT_WARNING_S:
            # The latched phase reaches a new subscriber within a second or two (discovery).
            self.get_logger().warning(f'no phase from the supervisor after {waited_s:.0f} s: '
                                      'commanding as SITTING (zero)', throttle_duration_sec=5.0)
        if self.phase != FAULT:
            return
        now = self.get_clock().now()
        nan = {'knee_left': math.nan, 'knee_right': math.nan}
        pulse_width, current = self.switch.step(now.nanoseconds * 1e-9, nan, nan)
        self.publish(now.to_msg(), pulse_width, current)

    def publish(self, stamp: Time, pulse_width: np.ndarray, current: np.ndarray) -> None:
        """Publish one command from the active source."""
        source = self.switch.active.name
        sequence = self.sequences.get(source, 0)
        self.sequences[source] = (sequence + 1) % (1 << 32)
        msg = StimulationCommand()
        msg.header.stamp = stamp
        msg.source = source
        msg.phase = self.phase
        msg.sequence = sequence
        msg.pulse_width_us = [float(v) for v in pulse_width]
        msg.current_ma = [float(v) for v in current]
        self.publisher.publish(msg)


def main(args: Optional[list] = None) -> None:
    """Run the controller node."""
    run_node(ControllerNode, args)


if __name__ == '__main__':
    main()
