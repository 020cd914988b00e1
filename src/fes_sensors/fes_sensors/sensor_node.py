"""
The code the four sensor nodes share: source, calibration, health, diagnostics, latency.

A subclass names its board, declares its own parameters and publishers, and turns one calibrated
sample into its messages (``publish_sample``); everything else lives here.
"""

import threading
import time
from typing import List, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from fes_common import diagnostics
from fes_common import parameters
from fes_common.nodes import Node
from fes_common.parameters import ParameterError
from fes_common.qos import LATCHED_QOS, SENSOR_QOS
from fes_msgs.msg import AcquisitionFrame, SensorHealth, SignalHealth
from fes_sensors.boards import board
from fes_sensors.calibration import Calibration
from fes_sensors.health import FLAG_CORRUPTED, HealthMonitor
from fes_sensors.latency_window import LatencyStats
from fes_sensors.pipeline import BoardPipeline, Sample
from fes_sensors.serial_link import Backoff, SerialReader
from rclpy.clock import Clock, ClockType
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time

SOURCES = ('sim', 'serial')
# At most one error line per this many seconds while the board port cannot be opened (chosen).
OPEN_ERROR_LOG_PERIOD_S = 5.0


class SensorNode(Node):
    """Base class of the goniometer, insole, gyro and handle nodes (one board each)."""

    def __init__(self, node_name: str, board_name: str, default_names: Sequence[str],
                 default_low: Sequence[float], default_high: Sequence[float]) -> None:
        super().__init__(node_name)
        self.spec = board(board_name)
        count = self.spec.channels
        self.source = parameters.declare_string(
            self, 'source', 'sim', 'where frames come from: the plant topic or a serial port',
            choices=SOURCES, read_only=True)
        self.port = parameters.declare_string(
            self, 'port', '/dev/ttyUSB0', 'serial device of the board (source: serial)',
            read_only=True)
        self.baudrate = parameters.declare_int(
            self, 'baudrate', 460800, 9600, 4000000, 'serial baud rate (source: serial)',
            read_only=True)
        backoff_initial = parameters.declare_float(
            self, 'reconnect.initial_s', 0.1, 0.01, 10.0,
            'first delay before reopening a vanished port, s (doubles per failure)',
            read_only=True)
        backoff_max = parameters.declare_float(
            self, 'reconnect.max_s', 2.0, 0.01, 60.0, 'longest delay between reopen attempts, s',
            read_only=True)
        sim_reliable = parameters.declare_bool(
            self, 'sim.reliable', False,
            'subscribe to plant/raw/<board> reliably, 1000 deep (lockstep), not best effort',
            read_only=True)
        self.channel_names = parameters.declare_string_list(
            self, 'channels.names', default_names, 'signal name of every board channel, in order',
            length=count, read_only=True)
        gains = parameters.declare_float_list(
            self, 'calibration.gain', [self.spec.gain] * count,
            'SI units per count, per channel', length=count, read_only=True)
        offsets = parameters.declare_float_list(
            self, 'calibration.offset', [self.spec.offset] * count,
            'SI offset added to gain * counts, per channel', length=count, read_only=True)
        signs = parameters.declare_float_list(
            self, 'calibration.sign', [1.0] * count, '+1 or -1 per channel', length=count,
            low=-1.0, high=1.0, read_only=True)
        low = parameters.declare_float_list(
            self, 'range.min', default_low, 'lowest plausible value per channel, SI',
            length=count, read_only=True)
        high = parameters.declare_float_list(
            self, 'range.max', default_high, 'highest plausible value per channel, SI',
            length=count, read_only=True)
        stale_s = parameters.declare_float(
            self, 'health.stale_timeout_s', 0.1, 0.005, 10.0,
            'a signal without a sample for longer is stale, s', read_only=True)
        window_s = parameters.declare_float(
            self, 'health.corruption_window_s', 1.0, 0.01, 60.0,
            'a corrupted or dropped frame keeps the corrupted flag this long, s', read_only=True)
        health_period = parameters.declare_float(
            self, 'health.period_s', 0.2, 0.01, 10.0,
            'period of health checks, sensors/health and /diagnostics, s', read_only=True)
        try:
            calibration = Calibration(gains, offsets, signs)
        except ValueError as error:
            text = str(error)
            name = ('calibration.sign' if 'sign' in text else
                    'calibration.offset' if 'offset' in text and 'gain' not in text else
                    'calibration.gain')
            raise ParameterError(name, text) from None
        try:
            monitor = HealthMonitor(self.channel_names, low, high, stale_s, window_s)
        except ValueError as error:
            raise ParameterError('range.min', str(error)) from None
        try:
            backoff = Backoff(backoff_initial, backoff_max)
        except ValueError as error:
            raise ParameterError('reconnect.initial_s', str(error)) from None
        self.pipeline = BoardPipeline(self.spec, calibration, monitor)
        self.latency = LatencyStats()
        self._lock = threading.Lock()
        self._last_flags: Optional[List[int]] = None

        self.health_pub = self.create_publisher(SensorHealth, 'sensors/health', LATCHED_QOS)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.declare_outputs()

        self._reader: Optional[SerialReader] = None
        self.raw_topic = f'plant/raw/{self.spec.name}'
        if self.source == 'sim':
            qos = SENSOR_QOS
            if sim_reliable:
                # Lockstep runs faster than real time in bursts: a deep queue (10 s at 100 Hz)
                # so that a node briefly behind loses nothing.
                qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
            self.create_subscription(AcquisitionFrame, self.raw_topic, self._on_frame, qos)
        else:
            monitor.connected = False   # until the port opens (not counted as a disconnect)
            self._reader = SerialReader(self.port, self.baudrate, self._on_serial_data,
                                        self._on_link, backoff, clock=time.perf_counter,
                                        on_open_error=self._on_open_error)
            self._reader.start()
        # Health runs on wall time: with use_sim_time a plant that died stops /clock, and a
        # timer on the node clock would never notice. Staleness itself is judged on the node
        # clock (a paused lockstep world has no stale sensors).
        self.create_timer(health_period, self._on_health_timer,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f'{self.spec.name} board via {self.port if self._reader else self.raw_topic}, '
            f'{count} channels')

    # --- what a subclass provides ---------------------------------------------------------

    def declare_outputs(self) -> None:
        """Declare the node's own parameters and publishers (called before any frame)."""
        raise NotImplementedError

    def publish_sample(self, sample: Sample, stamp: Time) -> None:
        """Publish the messages of one calibrated sample."""
        raise NotImplementedError

    # --- frames in ----------------------------------------------------------------------

    def now_s(self) -> float:
        """Return the node clock (sim time with use_sim_time) in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_frame(self, msg: AcquisitionFrame) -> None:
        received = time.perf_counter()
        with self._lock:
            now_s = self.now_s()
            if msg.board != self.spec.name:
                self.pipeline.health.record_corruption(now_s, corrupted=1)
            else:
                if not self.pipeline.health.connected:
                    self.pipeline.link_changed(True)
                sample = self.pipeline.process(msg.sequence, [float(c) for c in msg.counts],
                                               now_s)
                if sample is not None:
                    self.publish_sample(sample, Time.from_msg(msg.header.stamp))
                    self.latency.record(time.perf_counter() - received)
            self._check_health(now_s)

    def _on_serial_data(self, data: bytes, received: float) -> None:
        with self._lock:
            now = self.get_clock().now()
            now_s = now.nanoseconds * 1e-9
            for sample in self.pipeline.feed_bytes(data, now_s):
                self.publish_sample(sample, now)
                self.latency.record(time.perf_counter() - received)
            self._check_health(now_s)

    def _on_open_error(self, reason: str) -> None:
        self.get_logger().error(f'cannot open the board port: {reason}',
                                throttle_duration_sec=OPEN_ERROR_LOG_PERIOD_S)

    def _on_link(self, connected: bool, reason: str) -> None:
        with self._lock:
            self.pipeline.link_changed(connected)
            self._check_health(self.now_s())
        if connected:
            self.get_logger().info(reason)
        else:
            self.get_logger().warning(f'board link lost: {reason}')

    # --- health out ---------------------------------------------------------------------

    def _on_health_timer(self) -> None:
        with self._lock:
            if self._reader is None:
                # The plant stands in for the board: no publisher means nothing is connected.
                connected = self.count_publishers(self.raw_topic) > 0
                if connected != self.pipeline.health.connected:
                    self.pipeline.link_changed(connected)
            self._check_health(self.now_s(), force=True)

    def _check_health(self, now_s: float, force: bool = False) -> None:
        """Publish sensors/health when any flag changed (and always with ``force``)."""
        statuses = self.pipeline.health.status(now_s)
        flags = [status.flags for status in statuses]
        if not force and flags == self._last_flags:
            return
        self._last_flags = flags
        monitor = self.pipeline.health
        msg = SensorHealth()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.sensor = self.get_name()
        msg.healthy = not any(flags)
        for status in statuses:
            signal = SignalHealth()
            signal.name = status.name
            signal.flags = status.flags
            signal.age_s = status.age_s
            signal.last_value = status.last_value
            msg.signals.append(signal)
        msg.frames_received = monitor.frames_received % 2 ** 32
        msg.frames_corrupted = monitor.frames_corrupted % 2 ** 32
        msg.frames_dropped = monitor.frames_dropped % 2 ** 32
        msg.nonfinite_samples = monitor.nonfinite_samples % 2 ** 32
        msg.out_of_range_samples = monitor.out_of_range_samples % 2 ** 32
        msg.disconnects = monitor.disconnects % 2 ** 32
        self.health_pub.publish(msg)
        if force:
            self.diagnostics_pub.publish(self._diagnostics(msg))

    def _diagnostics(self, health: SensorHealth) -> DiagnosticArray:
        combined = 0
        for signal in health.signals:
            combined |= signal.flags
        if combined & ~FLAG_CORRUPTED:
            # Stale, NaN, out of range, disconnected: the signal cannot be used.
            level = diagnostics.ERROR
        elif combined:
            level = diagnostics.WARN
        else:
            level = diagnostics.OK
        bad = [f'{s.name}={s.flags}' for s in health.signals if s.flags]
        latency = self.latency.summary()
        values = {
            'frames_received': health.frames_received,
            'frames_corrupted': health.frames_corrupted,
            'frames_dropped': health.frames_dropped,
            'nonfinite_samples': health.nonfinite_samples,
            'out_of_range_samples': health.out_of_range_samples,
            'disconnects': health.disconnects,
            'latency_p50_s': latency['p50_s'],
            'latency_p99_s': latency['p99_s'],
            'latency_max_s': latency['max_s'],
            'latency_count': int(latency['count']),
            'callback_errors': self._reader.callback_errors if self._reader else 0,
            'last_error': self._reader.last_error if self._reader else '',
        }
        return diagnostics.diagnostic_array(
            health.header.stamp, f'{self.get_fully_qualified_name()}: {self.spec.name} board',
            level, 'ok' if not bad else 'flags: ' + ', '.join(bad), values,
            hardware_id=self.port if self._reader else self.raw_topic)

    def destroy_node(self) -> None:
        """Stop the serial thread before the node goes."""
        if self._reader is not None:
            self._reader.stop()
        super().destroy_node()
