"""
Rules of the stimulator's parameters beyond one value's range.

- Every double (and double array) is finite: rclpy's range check lets NaN through (a NaN
  compares false with both ends), and a NaN electrode area would silence the current-density
  warning.
- The rise bounds have ceilings a clinician recognises: no ramp from zero to the device's
  maximum shorter than ``SHORTEST_RAMP_S`` (0.1 s, two pulses at 20 Hz: faster is a step, not a
  ramp). The defaults are far slower (0 -> 320 us in 0.16 s, 0 -> 110 mA in 0.22 s).
- The keep-alive and the update period fit the device's watchdog with a lost keep-alive: the
  device must hear a valid packet within its watchdog even when one keep-alive is lost on the
  line (two keep-alive intervals) and the node's output waits one update period.
- ``use_sim_time`` is read-only once the node is built: a /clock taken over at run time would
  drive the envelope's time.
"""

import math
from typing import Optional

from fes_common.contract import DEVICE_WATCHDOG_S, DeviceLimits
from fes_common.parameters import ParameterError
from fes_stimulator.rise_bound import RiseRates
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

SHORTEST_RAMP_S = 0.1
USE_SIM_TIME = 'use_sim_time'


def rise_caps(device: DeviceLimits) -> RiseRates:
    """Return the highest rise bounds allowed: the device's maximum in SHORTEST_RAMP_S."""
    return RiseRates(width_us_s=device.max_pulse_width_us / SHORTEST_RAMP_S,
                     current_ma_s=device.max_current_ma / SHORTEST_RAMP_S,
                     charge_nc_s=device.max_pulse_width_us * device.max_current_ma
                     / SHORTEST_RAMP_S)


def check_watchdog(protocol: str, keepalive_s: float, update_period_s: float,
                   watchdog_s: Optional[float] = None) -> None:
    """Raise ParameterError unless 2 keep-alives and one update period fit the watchdog."""
    watchdog_s = DEVICE_WATCHDOG_S[protocol] if watchdog_s is None else watchdog_s
    if watchdog_s is None:
        return
    needed = 2.0 * keepalive_s + update_period_s
    if not needed < watchdog_s:
        raise ParameterError('link.keepalive_s',
                             f'2 x link.keepalive_s ({keepalive_s}) + update_period_s '
                             f'({update_period_s}) = {needed:.3f} s is not below the '
                             f"{protocol} device's watchdog ({watchdog_s} s): one lost "
                             'keep-alive would reset the device')


def check_finite(node: Node) -> None:
    """Raise ParameterError naming the first double parameter that is NaN or infinite."""
    for name in sorted(node.list_parameters([], 0).names):
        value = node.get_parameter(name).value
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(name, f'is {value}: every value must be finite')
        if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
            for index, element in enumerate(value):
                if isinstance(element, float) and not math.isfinite(element):
                    raise ParameterError(name, f'element {index} is {element}: every value '
                                         'must be finite')


def freeze_use_sim_time(node: Node) -> None:
    """Make ``use_sim_time`` read-only at the value the node was started with."""
    value = bool(node.get_parameter(USE_SIM_TIME).value)
    node.undeclare_parameter(USE_SIM_TIME)
    node.declare_parameter(USE_SIM_TIME, value, ParameterDescriptor(
        description='lockstep on /clock (true) or live on the steady clock (false); fixed at '
        'start', read_only=True))
    if node.get_parameter(USE_SIM_TIME).type_ != Parameter.Type.BOOL:
        raise ParameterError(USE_SIM_TIME, 'must be a bool')
