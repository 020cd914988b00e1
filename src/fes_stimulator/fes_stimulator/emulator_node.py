"""
The ``stimulator_emulator`` node: a RehaStim on a pseudo-terminal, for tests and simulation.

It opens a pty, points a symlink (parameter ``link``) at its slave side so the stimulator's
``port`` can name it, answers as the device (``device_emulator``), and publishes
``stim/delivered`` for every packet it executes, stamped with its node clock. A reader thread
serves the pty (low latency without a busy timer). Faults on demand: parameters
``fault.drop_acks``, ``fault.ack_delay_s``, ``fault.corrupt_replies`` (changeable at run time)
and the services ``~/electrode_error``, ``~/emergency_switch`` (StimulationError) and
``~/disconnect`` (close the pty and remove the link for ``fault.disconnect_s``, then come back as
a freshly powered-up device).
"""

import os
import select
import threading
import time
import tty
from typing import List, Optional

from fes_common import parameters as p
from fes_common.node_main import run_node
from fes_common.qos import COMMAND_QOS
from fes_msgs.msg import StimulationPulses
from fes_stimulator import sciencemode2
from fes_stimulator.device_emulator import Delivery, make_device
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

PROTOCOLS = ('sciencemode1', 'sciencemode2')
READ_SIZE = 4096
SELECT_TIMEOUT_S = 0.005   # device's own timing (Init every 500 ms, watchdog) at 5 ms steps


class PseudoTerminal:
    """A raw pty pair with a symlink to its slave side."""

    def __init__(self, link: str) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        tty.setraw(self.master)
        os.set_blocking(self.master, False)
        self.link = link
        temporary = f'{link}.{os.getpid()}.tmp'
        if os.path.lexists(temporary):
            os.remove(temporary)
        os.symlink(os.ttyname(self.slave), temporary)
        os.replace(temporary, link)

    def write(self, data: bytes) -> None:
        """Write all bytes to the host side."""
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.master, view):]
            except BlockingIOError:
                select.select([], [self.master], [], 0.01)

    def close(self) -> None:
        """Close both sides and remove the link."""
        if os.path.islink(self.link) and os.readlink(self.link) == os.ttyname(self.slave):
            os.remove(self.link)
        os.close(self.master)
        os.close(self.slave)


class EmulatorNode(Node):
    """An emulated RehaStim on a pty, publishing what it delivers."""

    def __init__(self) -> None:
        super().__init__('stimulator_emulator')
        self.protocol = p.declare_string(self, 'protocol', 'sciencemode2',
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
        self._lock = threading.Lock()
        self._publisher = self.create_publisher(StimulationPulses, 'stim/delivered', COMMAND_QOS)
        self._pty: Optional[PseudoTerminal] = None
        self._reconnect_at = 0.0
        self._power_up()
        self.add_on_set_parameters_callback(self._on_parameters)
        self.create_service(Trigger, '~/electrode_error', self._on_electrode_error)
        self.create_service(Trigger, '~/emergency_switch', self._on_emergency_switch)
        self.create_service(Trigger, '~/disconnect', self._on_disconnect)
        self._running = True
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._thread.start()
        self.get_logger().info(f'{self.protocol} device on {self.link}')

    def _power_up(self) -> None:
        self.device = make_device(self.protocol, time.monotonic())
        self._apply_faults()
        self._pty = PseudoTerminal(self.link)

    def _apply_faults(self) -> None:
        self.device.faults.drop_acks = self._drop
        self.device.faults.ack_delay_s = self._delay
        self.device.faults.corrupt_replies = self._corrupt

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
            self._apply_faults()
        return SetParametersResult(successful=True)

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
            except (OSError, ValueError):
                continue
            with self._lock:
                if self._pty is not pty:
                    continue
                now = time.monotonic()
                out = b''
                if ready:
                    try:
                        data = os.read(pty.master, READ_SIZE)
                    except (BlockingIOError, OSError):
                        data = b''
                    if data:
                        out += self.device.receive(data, now)
                out += self.device.poll(now)
                if out:
                    pty.write(out)
                self._publish(self.device.pop_deliveries())

    def _publish(self, deliveries: List[Delivery]) -> None:
        for delivery in deliveries:
            msg = StimulationPulses()
            msg.header.stamp = self.get_clock().now().to_msg()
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
            self._pty.write(self.device.stimulation_error(code, time.monotonic()))
            self._publish(self.device.pop_deliveries())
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
                self._publish([Delivery.off()])
            self._reconnect_at = time.monotonic() + self._disconnect_s
        response.success = True
        response.message = f'disconnected for {self._disconnect_s} s'
        self.get_logger().warning(response.message)
        return response

    def destroy_node(self) -> None:
        """Stop the reader thread and remove the pty and its link."""
        self._running = False
        self._thread.join(timeout=2.0)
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
