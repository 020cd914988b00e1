"""Every fes_msgs type round-trips through CDR; the contract constants exist."""

import math

from fes_msgs.msg import Phase, SignalHealth, StimulationCommand, StimulatorState
from fes_msgs.srv import RequestTransition
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sample_messages import fill, message_types, sample, service_types


@pytest.mark.parametrize('name', sorted(message_types()))
def test_message_round_trips_through_cdr(name: str) -> None:
    original = sample(name, seed=3)
    assert original != message_types()[name](), 'the sample must differ from the default'
    decoded = deserialize_message(serialize_message(original), message_types()[name])
    assert decoded == original


@pytest.mark.parametrize('name', sorted(service_types()))
def test_service_request_and_response_round_trip(name: str) -> None:
    service = service_types()[name]
    for part in (service.Request, service.Response):
        original = fill(part(), seed=5)
        assert deserialize_message(serialize_message(original), part) == original


def test_round_trip_keeps_nan_and_extremes() -> None:
    command = StimulationCommand(sequence=2**32 - 1, phase=255, source='')
    command.pulse_width_us[0] = float('nan')
    command.pulse_width_us[7] = float('inf')
    command.current_ma[3] = -1.0
    decoded = deserialize_message(serialize_message(command), StimulationCommand)
    assert math.isnan(decoded.pulse_width_us[0])
    assert decoded.pulse_width_us[7] == float('inf')
    assert decoded.current_ma[3] == -1.0
    assert decoded.sequence == 2**32 - 1


def test_phase_contract_constants() -> None:
    names = ['SITTING', 'STANDING_UP', 'STANDING', 'BUCKLE1', 'BUCKLE2', 'SIT_DOWN', 'FAULT',
             'ESTOP']
    values = [getattr(Phase, name) for name in names]
    assert len(set(values)) == len(names), 'phase constants must be distinct'
    fields = Phase.get_fields_and_field_types()
    assert fields['header'] == 'std_msgs/Header'
    assert fields['phase'] == 'uint8'
    assert fields['reason'] == 'string'


def test_stimulation_command_contract_fields() -> None:
    fields = StimulationCommand.get_fields_and_field_types()
    expected = {'header': 'std_msgs/Header', 'source': 'string', 'phase': 'uint8',
                'sequence': 'uint32', 'pulse_width_us': 'float[8]', 'current_ma': 'float[8]'}
    assert list(fields)[:len(expected)] == list(expected)
    for field, type_name in expected.items():
        assert fields[field] == type_name
    assert StimulationCommand.NUM_CHANNELS == 8


def test_stimulator_state_and_health_constants() -> None:
    device_states = [StimulatorState.DEVICE_DISCONNECTED, StimulatorState.DEVICE_CONNECTING,
                     StimulatorState.DEVICE_READY, StimulatorState.DEVICE_STIMULATING,
                     StimulatorState.DEVICE_FAULT]
    envelope_states = [StimulatorState.ENVELOPE_DISARMED, StimulatorState.ENVELOPE_TRACKING,
                       StimulatorState.ENVELOPE_HOLDING, StimulatorState.ENVELOPE_RAMPING_DOWN,
                       StimulatorState.ENVELOPE_ESTOP, StimulatorState.ENVELOPE_FAULT]
    assert len(set(device_states)) == 5 and len(set(envelope_states)) == 6
    flags = [SignalHealth.FLAG_STALE, SignalHealth.FLAG_NAN, SignalHealth.FLAG_OUT_OF_RANGE,
             SignalHealth.FLAG_CORRUPTED, SignalHealth.FLAG_DISCONNECTED]
    for flag in flags:
        assert flag & (flag - 1) == 0, 'health flags must be single bits'
    combined = 0
    for flag in flags:
        combined |= flag
    assert bin(combined).count('1') == len(flags), 'health flags must be distinct bits'
    requests = [RequestTransition.Request.STAND_UP, RequestTransition.Request.SIT_DOWN,
                RequestTransition.Request.RESET]
    assert len(set(requests)) == 3
