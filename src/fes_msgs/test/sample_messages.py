"""
Deterministic, non-default values for every field of every fes_msgs type.

Shared by the serialization test and the two-process DDS test (whose publisher is a child process
importing this file), so both sides build the very same messages.
"""

import importlib
from typing import Any, Dict, List, Type

import fes_msgs.msg
import fes_msgs.srv

MESSAGE_NAMES: List[str] = [
    'AcquisitionFrame', 'FootForce', 'Insoles', 'Phase', 'SensorHealth', 'SignalHealth',
    'StimulationCommand', 'StimulationPulses', 'StimulatorState',
]
SERVICE_NAMES: List[str] = ['RequestTransition']

_INTEGER_LIMITS = {
    'uint8': 255, 'int8': 127, 'uint16': 65535, 'int16': 32767, 'uint32': 2**32 - 1,
    'int32': 2**31 - 1, 'uint64': 2**64 - 1, 'int64': 2**63 - 1, 'octet': 255,
}


def message_types() -> Dict[str, Type[Any]]:
    """Map each fes_msgs message name to its class."""
    return {name: getattr(fes_msgs.msg, name) for name in MESSAGE_NAMES}


def _resolve(type_name: str) -> Type[Any]:
    package, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _scalar(base: str, seed: int) -> Any:
    if base == 'boolean':
        return seed % 2 == 1
    if base in ('float', 'double'):
        return 0.25 * seed + 1.5  # exactly representable in float32
    if base == 'string':
        return f'value-{seed}'
    if base in _INTEGER_LIMITS:
        return (seed * 37 + 3) % (_INTEGER_LIMITS[base] + 1)
    return fill(_resolve(base)(), seed)


def fill(message: Any, seed: int = 1) -> Any:
    """Set every field of ``message`` (recursively) to a value derived from ``seed``."""
    for index, (field, type_name) in enumerate(message.get_fields_and_field_types().items()):
        field_seed = seed * 11 + index
        if type_name.startswith('sequence<'):
            base = type_name[len('sequence<'):-1].split(',')[0]
            value = [_scalar(base, field_seed + k) for k in range(3)]
        elif type_name.endswith(']'):
            base, size = type_name[:-1].split('[')
            value = [_scalar(base, field_seed + k) for k in range(int(size))]
        else:
            value = _scalar(type_name, field_seed)
        setattr(message, field, value)
    return message


def sample(name: str, seed: int = 1) -> Any:
    """Return a filled instance of the fes_msgs message ``name``."""
    return fill(message_types()[name](), seed)


def service_types() -> Dict[str, Type[Any]]:
    """Map each fes_msgs service name to its class."""
    return {name: getattr(fes_msgs.srv, name) for name in SERVICE_NAMES}
