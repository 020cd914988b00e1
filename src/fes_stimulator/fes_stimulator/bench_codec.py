"""
Benchmark: throughput of the ScienceMode codecs, the device emulator and the safety envelope.

``./fes bench stim_codec [--seconds 1.0]`` times, for each protocol, encoding a 6-channel update,
parsing it back from a byte stream, one emulated-device round trip, and one envelope
command+output; prints operations per second and microseconds per operation, and the machine.
"""

import argparse
import time
from typing import Callable

from fes_common.contract import DEVICE_LIMITS
from fes_common.host import describe_machine
from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2
from fes_stimulator.device_emulator import ScienceMode1Device, ScienceMode2Device
from fes_stimulator.envelope import EnvelopeConfig, SafetyEnvelope

PULSES = [(0, 300, 40), (0, 240, 15), (0, 250, 60), (0, 320, 110), (0, 200, 30), (0, 10, 2)]
REPEAT = 1000   # operations per timed batch


def rate(operation: Callable[[], object], seconds: float) -> float:
    """Return operations per second of ``operation`` over about ``seconds``."""
    count = 0
    start = time.perf_counter()
    while True:
        for _ in range(REPEAT):
            operation()
        count += REPEAT
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return count / elapsed


def main() -> None:
    """Time every operation and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=1.0, help='time per operation')
    args = parser.parse_args()

    sm1_update = sm1.encode_update(PULSES)
    sm1_parser = sm1.CommandParser()
    sm1_parser.update_channels = len(PULSES)
    sm1_device = ScienceMode1Device()
    sm1_device.receive(sm1.encode_init(0, 0x77, 0, 7, 98), 0.0)
    sm2_update = sm2.encode_start_channel_list_mode(3, PULSES)
    sm2_parser = sm2.PacketParser()
    sm2_device = ScienceMode2Device()
    sm2_device.receive(sm2.encode_init_ack(0), 0.0)
    sm2_device.receive(sm2.encode_init_channel_list_mode(1, 0, 0x77, 0, 13, 98), 0.0)
    envelope = SafetyEnvelope(EnvelopeConfig([320.0] * 8, [110.0] * 8,
                                             DEVICE_LIMITS['sciencemode2']))
    envelope.rearm()
    clock = [0.0]

    def envelope_step() -> None:
        clock[0] += 0.01
        envelope.command(clock[0], [float('nan'), 400.0, 100.0, -1.0, 50.0, 60.0, 70.0, 80.0],
                         [100.0] * 8)
        envelope.output(clock[0])

    def sm1_round_trip() -> None:
        sm1_device.receive(sm1_update, 0.0)
        sm1_device.pop_deliveries()

    def sm2_round_trip() -> None:
        sm2_device.receive(sm2_update, 0.0)
        sm2_device.pop_deliveries()

    operations = [
        ('sciencemode1 encode Update (6 channels)', lambda: sm1.encode_update(PULSES)),
        ('sciencemode1 parse Update', lambda: sm1_parser.feed(sm1_update)),
        ('sciencemode1 device Update + ack', sm1_round_trip),
        ('sciencemode2 encode StartChannelListMode', lambda: sm2.encode_start_channel_list_mode(
            3, PULSES)),
        ('sciencemode2 parse StartChannelListMode', lambda: sm2_parser.feed(sm2_update)),
        ('sciencemode2 device Start + ack', sm2_round_trip),
        ('envelope command + output (8 channels)', envelope_step),
    ]
    print(f'machine: {describe_machine()}')
    for name, operation in operations:
        per_second = rate(operation, args.seconds)
        print(f'{name:44s} {per_second:12,.0f} /s {1e6 / per_second:8.2f} us')


if __name__ == '__main__':
    main()
