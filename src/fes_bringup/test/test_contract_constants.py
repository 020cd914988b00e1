"""
The contract constants have one home, fes_common/contract.py, and agree with the messages.

The grep half reads every module of src/ (tests excluded: they may spell out expected values)
and fails where a constant of the contract is written out again: the channel count, the channel
map, the joint names, the phase names, the protocol names, a device limit.
"""

import pathlib
import re

from fes_common import contract
from fes_msgs.msg import Phase
import pytest

SRC = pathlib.Path(__file__).resolve().parents[2]
HOME = SRC / 'fes_common' / 'fes_common' / 'contract.py'
# A pattern for each constant written out, and what it is.
COPIES = {
    r'\bNUM_CHANNELS\s*=\s*8\b': 'the channel count',
    r"'quadriceps_left',\s*'hamstrings_left',\s*'gluteal_left'": 'the channel map',
    r"'hip_left',\s*'knee_left',\s*'ankle_left'": 'the joint names',
    r"'SITTING',\s*'STANDING_UP',\s*'STANDING'": 'the phase names',
    r"'pelvis',\s*'thigh_left',\s*'shank_left'": 'the gyroscope segments',
    r"'sciencemode1',\s*'sciencemode2'": 'the protocol names',
    r'\b(MAX|max)_CURRENT_MA\s*=\s*1[23][0-9]': 'a device current limit',
    r'\b(MAX|max)_PULSE_WIDTH_US\s*=\s*500\b': 'a device pulse-width limit',
    r'\bPHASE_ESTOP\s*=\s*7\b|\bESTOP\s*=\s*7\b': 'a phase value',
}


def modules():
    for path in sorted(SRC.rglob('*.py')):
        if 'test' in path.relative_to(SRC).parts or path == HOME:
            continue
        yield path


@pytest.mark.parametrize('pattern', sorted(COPIES))
def test_no_contract_constant_is_written_out_twice(pattern: str) -> None:
    found = [f'{path.relative_to(SRC)}:{text.count(chr(10), 0, match.start()) + 1}'
             for path in modules() for text in [path.read_text()]
             for match in re.finditer(pattern, text)]
    assert not found, f'{COPIES[pattern]} written out outside fes_common/contract.py: {found}'


def test_the_pattern_finds_a_copy() -> None:
    # The check itself: the home module does contain what the patterns look for.
    text = HOME.read_text()
    for pattern in (r'\bNUM_CHANNELS\s*=\s*8\b', r"'quadriceps_left',\s*'hamstrings_left',"):
        assert re.search(pattern, text)


def test_phase_values_are_the_message_constants() -> None:
    for value, name in enumerate(contract.PHASE_NAMES):
        assert getattr(Phase, name) == value == getattr(contract, name)


def test_device_limits_are_those_of_the_protocol_description() -> None:
    # docs/protocols.md: RehaStim 1 0 or 10..500 us, 126 mA (2 mA steps); RehaStim 2 0..500 us,
    # 130 mA.
    sm1 = contract.DEVICE_LIMITS['sciencemode1']
    sm2 = contract.DEVICE_LIMITS['sciencemode2']
    assert (sm1.max_pulse_width_us, sm1.min_pulse_width_us, sm1.max_current_ma) == (500, 10, 126)
    assert (sm2.max_pulse_width_us, sm2.min_pulse_width_us, sm2.max_current_ma) == (500, 0, 130)
