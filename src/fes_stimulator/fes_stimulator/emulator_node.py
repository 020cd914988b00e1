"""
The ``stimulator_emulator`` node: a RehaStim on a pseudo-terminal, for tests and simulation.

It opens a pty, points a symlink (parameter ``link``) at its slave side so the stimulator's
``port`` can name it, answers as the device (``device_emulator``), and publishes
``stim/delivered`` for every packet it executes, stamped with its node clock, and its counters
(watchdog resets, commands received, bad, dropped, corrupted, refused) on ``/diagnostics``. A
reader thread serves the pty (low latency without a busy timer). Faults on demand, at run time:
on the device's replies the parameters ``fault.drop_acks``, ``fault.ack_delay_s``,
``fault.corrupt_replies``; on the host's commands ``fault.drop_commands``,
``fault.corrupt_commands`` and ``fault.refuse_commands`` (setting one to N hits the next N
commands of kind ``fault.command_kind``); and the services ``~/electrode_error``,
``~/emergency_switch`` (StimulationError) and ``~/disconnect`` (close the pty and remove the
link for ``fault.disconnect_s``, then come back as a freshly powered-up device).
"""

import os
import select
import threading
import time
from typing import List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common import parameters as p
from fes_common.contract import PROTOCOLS, SCIENCEMODE2
from fes_common.node_main import run_node
from fes_common.nodes import Node
from fes_common.qos import DELIVERY_QOS
from fes_msgs.msg import StimulationPulses
from fes_stimulator import sciencemode2
from fes_stimulator.device_emulator import COMMAND_KINDS, Delivery, make_device
from fes_stimulator.pty_device import DeviceTerminal
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

READ_SIZE = 4096
SELECT_TIMEOUT_S = 0.005   # device's own timing (Init every 500 ms, watchdog) at 5 ms steps
COUNTERS = ('watchdog_resets', 'commands_received', 'bad_commands', 'commands_dropped',
            'commands_corrupted', 'commands_refused', 'replies_dropped')
HOST_FAULTS = ('drop_commands', 'corrupt_commands', 'refuse_commands')


class EmulatorNode(Node):
    """An emulated RehaStim on a pty, publishing what it delivers."""

    def __init__(self) -> None:
        super().__init__('stimulator_emulator')
        self.protocol = p.declare_string(self, 'protocol', SCIENCEMODE2,
                                         'protocol the emulated device speaks', PROTOCOLS, True)
        self.link = p.declare_string(self, 'link', '/tmp/fes_stim_emulator',
                                     'symlink created to the pty slave (the stimulator port)',
                                     read_only=True)
        self._drop = p.declare_bool(self, 'fault.drop_acks', False, 'answer nothing')
        self._delay = p.declare_float(self, 'fault.ack_delay_s', 0.0, 0.0, 10.0,
                                      'answer this late, s')
        self._corrupt = p.declare_bool(self, 'fault.corrupt_replies', False,
                                       'flip a bit in every reply')
        self._disconnect_s = p.declare_float(self, 'fault.disconnect_s', 1.0, 0.0, 60.0,
                                             'how long ~/disconnect keeps the port away, s')
        self._command_kind = p.declare_string(
            self, 'fault.command_kind', 'any', 'kind of host command the host-side faults hit',
            COMMAND_KINDS)
        self._host_faults = {name: p.declare_int(
            self, f'fault.{name}', 0, 0, 1000000,
            f'set to N: the next N host commands of fault.command_kind are {verb}')
            for name, verb in zip(HOST_FAULTS, ('lost on the line', 'corrupted on the line',
                                                'refused (answered negatively)'))}
        self._lock = threading.Lock()
        self._publisher = self.create_publisher(StimulationPulses, 'stim/delivered', DELIVERY_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._pty: Optional[DeviceTerminal] = None
        self._reconnect_at = 0.0
        self._totals = dict.fromkeys(COUNTERS, 0)   # of the devices before this power-up
        self.device = None
        self._power_up()
        self.add_on_set_parameters_callback(self._on_parameters)
        self.create_timer(0.5, self._publish_diagnostics)
        self.create_service(Trigger, '~/electrode_error', self._on_electrode_error)
        self.create_service(Trigger, '~/emergency_switch', self._on_emergency_switch)
        self.create_service(Trigger, '~/disconnect', self._on_disconnect)
        self._running = True
        self._outbox: List[tuple] = []
        self._outbox_ready = threading.Condition()
        self._publisher_thread = threading.Thread(target=self._publish_deliveries, daemon=True)
        self._publisher_thread.start()
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()
        self.get_logger().info(f'{self.protocol} device on {self.link}')

    def _power_up(self) -> None:
        if self.device is not None:
            for name in COUNTERS:
                self._totals[name] += getattr(self.device, name)
        self.device = make_device(self.protocol, time.monotonic())
        self._apply_faults()
        self._pty = DeviceTerminal(self.link)

    def _apply_faults(self) -> None:
        faults = self.device.faults
        faults.drop_acks = self._drop
        faults.ack_delay_s = self._delay
        faults.corrupt_replies = self._corrupt
        faults.command_kind = self._command_kind

    def counters(self) -> dict:
        """Return the device's counters since the node started (over every power-up)."""
        return {name: total + getattr(self.device, name)
                for name, total in self._totals.items()}

    def _on_parameters(self, params: List[Parameter]) -> SetParametersResult:
        with self._lock:
            for param in params:
                if param.name == 'fault.drop_acks':
                    self._drop = bool(param.value)
                elif param.name == 'fault.ack_delay_s':
                    self._delay = float(param.value)
                elif param.name == 'fault.corrupt_replies':
                    self._corrupt = bool(param.value)
                elif param.name == 'fault.disconnect_s':
                    self._disconnect_s = float(param.value)
                elif param.name == 'fault.command_kind':
                    if param.value not in COMMAND_KINDS:
                        return SetParametersResult(
                            successful=False,
                            reason=f'fault.command_kind must be one of {list(COMMAND_KINDS)}')
                    self._command_kind = str(param.value)
                elif param.name[len('fault.'):] in HOST_FAULTS:
                    # Arms the next N commands of the kind (the device counts them down).
                    setattr(self.device.faults, param.name[len('fault.'):], int(param.value))
            self._apply_faults()
        return SetParametersResult(successful=True)

    def _publish_diagnostics(self) -> None:
        with self._lock:
            values = self.counters()
            faults = self.device.faults
            values.update({f'armed_{name}': getattr(faults, name) for name in HOST_FAULTS})
        self._diag_pub.publish(diagnostics.diagnostic_array(
            self.get_clock().now().to_msg(), 'stimulator_emulator', diagnostics.OK,
            f'{self.protocol} device on {self.link}', values, hardware_id=self.link))

    # --- the device's serial line -------------------------------------------------------------

    def _serve(self) -> None:
        while self._running:
            pty = self._pty
            if pty is None:
                with self._lock:
                    if time.monotonic() >= self._reconnect_at and self._running:
                        self._power_up()
                        self.get_logger().info(f'device back on {self.link}')
                if self._pty is None:
                    time.sleep(SELECT_TIMEOUT_S)
                continue
            try:
                ready, _, _ = select.select([pty.master], [], [], SELECT_TIMEOUT_S)
            except (OSError, ValueError, TypeError):   # closed meanwhile (master None)
                continue
            with self._lock:
                if self._pty is not pty:
                    continue
                resets = self.device.watchdog_resets
                now = time.monotonic()
                out = b''
                data = b''
                if ready:
                    try:
                        data = os.read(pty.master, READ_SIZE)
                    except (BlockingIOError, OSError):
                        data = b''
                # The time the device has the packets, before its answer is written: the host
                # may report a confirmed output as soon as it reads that answer, and cannot have
                # written them later than this.
                stamp = self.get_clock().now().to_msg()
                if data:
                    out += self.device.receive(data, now)
                out += self.device.poll(now)
                if out:
                    pty.write(out)
                self._queue(stamp, self.device.pop_deliveries())
                if self.device.watchdog_resets != resets:
                    self.get_logger().warning('watchdog reset: no valid packet for 1.2 s, '
                                              'stimulation stopped')

    def _queue(self, stamp: Time, deliveries: List[Delivery]) -> None:
        """Hand the deliveries, stamped, to the publishing thread."""
        if not deliveries:
            return
        with self._outbox_ready:
            self._outbox += [(stamp, delivery) for delivery in deliveries]
            self._outbox_ready.notify()

    def _publish_deliveries(self) -> None:
        """
        Publish what the device delivered, in a thread of its own.

        A publish can block (Fast DDS, a subscriber killed); the device's answers must not wait
        for it, as a real device's never would.
        """
        while True:
            with self._outbox_ready:
                while not self._outbox and self._running:
                    self._outbox_ready.wait(0.1)
                if not self._outbox and not self._running:
                    return
                batch, self._outbox = self._outbox, []
            for stamp, delivery in batch:
                msg = StimulationPulses()
                msg.header.stamp = stamp
                msg.pulse_width_us = delivery.pulse_width_us
                msg.current_ma = delivery.current_ma
                msg.pulses_per_period = delivery.pulses_per_period
                msg.frequency_hz = delivery.frequency_hz
                self._publisher.publish(msg)

    # --- fault injection services -------------------------------------------------------------

    def _stimulation_error(self, code: int, response: Trigger.Response,
                           what: str) -> Trigger.Response:
        with self._lock:
            if self._pty is None:
                response.success, response.message = False, 'disconnected'
                return response
            stamp = self.get_clock().now().to_msg()
            self._pty.write(self.device.stimulation_error(code, time.monotonic()))
            self._queue(stamp, self.device.pop_deliveries())
        response.success, response.message = True, f'StimulationError: {what}'
        self.get_logger().warning(response.message)
        return response

    def _on_electrode_error(self, request: Trigger.Request,
                            response: Trigger.Response) -> Trigger.Response:
        return self._stimulation_error(sciencemode2.ERROR_ELECTRODE, response, 'electrode')

    def _on_emergency_switch(self, request: Trigger.Request,
                             response: Trigger.Response) -> Trigger.Response:
        return self._stimulation_error(sciencemode2.ERROR_EMERGENCY_SWITCH, response,
                                       'emergency switch')

    def _on_disconnect(self, request: Trigger.Request,
                       response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            if self._pty is not None:
                self._pty.close()
                self._pty = None
                self._queue(self.get_clock().now().to_msg(), [Delivery.off()])
            self._reconnect_at = time.monotonic() + self._disconnect_s
        response.success = True
        response.message = f'disconnected for {self._disconnect_s} s'
        self.get_logger().warning(response.message)
        return response

    def destroy_node(self) -> None:
        """Stop the reader thread and remove the pty and its link."""
        self._running = False
        self._thread.join(timeout=2.0)
        self._publisher_thread.join(timeout=2.0)
        with self._lock:
            if self._pty is not None:
                self._pty.close()
                self._pty = None
        super().destroy_node()


def main(args: Optional[list] = None) -> None:
    """Run the emulator node."""
    run_node(EmulatorNode, args)


if __name__ == '__main__':
    main()
