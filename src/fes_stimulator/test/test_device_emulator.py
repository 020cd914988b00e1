"""The emulated devices behave as docs/protocols.md describes the RehaStim 1 and 2."""

from fes_stimulator import sciencemode1 as sm1
from fes_stimulator import sciencemode2 as sm2
from fes_stimulator.device_emulator import ScienceMode1Device, ScienceMode2Device


def packets(data: bytes) -> list:
    return sm2.PacketParser().feed(data)


def linked_device() -> ScienceMode2Device:
    device = ScienceMode2Device(0.0)
    device.poll(0.0)
    device.receive(sm2.encode_init_ack(0), 0.01)
    return device


def ack(data: bytes) -> tuple:
    (packet,) = packets(data)
    return packet.number, packet.command, sm2.to_signed(packet.data[0])


def test_sm2_sends_init_every_500_ms_until_init_ack() -> None:
    device = ScienceMode2Device(0.0)
    inits = [t for t in (0.0, 0.2, 0.49, 0.5, 0.7, 1.0) if packets(device.poll(t))]
    assert inits == [0.0, 0.5, 1.0]
    (init,) = packets(device.poll(1.5))
    assert (init.command, init.data) == (sm2.INIT, bytes([1]))
    device.receive(sm2.encode_init_ack(0), 1.6)
    assert device.poll(2.1) == b'' and device.poll(2.6) == b''


def test_sm2_watchdog_resets_after_1200_ms_without_a_valid_packet() -> None:
    device = linked_device()
    device.receive(sm2.encode_init_channel_list_mode(1, 0, 0x03, 0, 13, 38), 0.1)
    device.receive(sm2.encode_start_channel_list_mode(2, [(0, 300, 40), (0, 240, 15)]), 0.2)
    device.pop_deliveries()
    device.receive(sm2.encode_watchdog(3), 1.0)
    assert device.poll(2.19) == b''           # 1.19 s after the last valid packet: still fine
    reset = packets(device.poll(2.21))        # past 1200 ms: stop, start mode, Init again
    assert [p.command for p in reset] == [sm2.INIT]
    assert device.mode == sm2.MODE_START and device.watchdog_resets == 1
    assert device.pop_deliveries()[-1].pulse_width_us == [0.0] * 8


def test_sm2_corrupt_packets_do_not_feed_the_watchdog() -> None:
    device = linked_device()
    bad = bytearray(sm2.encode_watchdog(1))
    bad[-2] ^= 0x01
    device.receive(bytes(bad), 1.0)
    assert packets(device.poll(1.25))[0].command == sm2.INIT


def test_sm2_modes_and_wrong_mode_answers() -> None:
    device = linked_device()
    pulses = [(0, 300, 40), (0, 240, 15)]
    assert ack(device.receive(sm2.encode_start_channel_list_mode(1, pulses), 0.1)) == \
        (1, sm2.START_CHANNEL_LIST_MODE_ACK, sm2.RESULT_WRONG_MODE)
    assert ack(device.receive(sm2.encode_stop_channel_list_mode(2), 0.1)) == \
        (2, sm2.STOP_CHANNEL_LIST_MODE_ACK, sm2.RESULT_WRONG_MODE)
    assert ack(device.receive(sm2.encode_init_channel_list_mode(3, 0, 0x03, 0, 13, 38), 0.1)) \
        == (3, sm2.INIT_CHANNEL_LIST_MODE_ACK, sm2.RESULT_OK)
    assert ack(device.receive(sm2.encode_init_channel_list_mode(4, 0, 0x03, 0, 13, 38), 0.1)) \
        == (4, sm2.INIT_CHANNEL_LIST_MODE_ACK, sm2.RESULT_WRONG_MODE)
    assert ack(device.receive(sm2.encode_start_channel_list_mode(5, pulses), 0.1)) == \
        (5, sm2.START_CHANNEL_LIST_MODE_ACK, sm2.RESULT_OK)
    (mode,) = packets(device.receive(sm2.encode_get_stimulation_mode(6), 0.1))
    assert (mode.number, mode.command, mode.data) == (6, sm2.GET_STIMULATION_MODE_ACK,
                                                      bytes([0, sm2.MODE_STARTED]))
    assert ack(device.receive(sm2.encode_single_pulse(7, 0, 100, 10), 0.1))[2] == \
        sm2.RESULT_WRONG_MODE
    assert ack(device.receive(sm2.encode_stop_channel_list_mode(8), 0.1))[2] == sm2.RESULT_OK
    assert device.mode == sm2.MODE_START
    assert ack(device.receive(sm2.encode_single_pulse(9, 0, 100, 10), 0.1))[2] == sm2.RESULT_OK


def test_sm2_delivery_of_a_running_channel_list() -> None:
    device = linked_device()
    # channels 1 and 6, channel 6 at low frequency (factor 3), t1 = 50 ms (code 98)
    device.receive(sm2.encode_init_channel_list_mode(1, 3, 0x21, 0x20, 13, 98), 0.1)
    device.receive(sm2.encode_start_channel_list_mode(2, [(1, 300, 40), (0, 200, 30)]), 0.1)
    (delivery,) = device.pop_deliveries()
    assert delivery.pulse_width_us == [300.0, 0, 0, 0, 0, 200.0, 0, 0]
    assert delivery.current_ma == [40.0, 0, 0, 0, 0, 30.0, 0, 0]
    assert delivery.pulses_per_period == [2, 0, 0, 0, 0, 1, 0, 0]
    assert delivery.frequency_hz == [20.0, 0, 0, 0, 0, 5.0, 0, 0]


def test_sm2_parameter_errors() -> None:
    device = linked_device()
    assert ack(device.receive(sm2.encode_packet(1, sm2.INIT_CHANNEL_LIST_MODE,
                                                bytes([0, 3, 0, 12, 0, 38, 0])), 0.1))[2] == \
        sm2.RESULT_PARAMETER_ERROR   # t2 below the firmware's 8 ms
    device.receive(sm2.encode_init_channel_list_mode(2, 0, 0x03, 0, 13, 38), 0.1)
    assert ack(device.receive(sm2.encode_packet(3, sm2.START_CHANNEL_LIST_MODE,
                                                bytes([0, 1, 0x2C, 40])), 0.1))[2] == \
        sm2.RESULT_PARAMETER_ERROR   # one channel's data for two active channels
    assert ack(device.receive(sm2.encode_packet(4, sm2.START_CHANNEL_LIST_MODE,
                                                bytes([0, 1, 0xF5, 40, 0, 0, 10, 10])), 0.1))[2] \
        == sm2.RESULT_PARAMETER_ERROR   # 501 us
    # Triplets need 3 x t2 = 24 ms within t1 = 20 ms.
    assert ack(device.receive(sm2.encode_start_channel_list_mode(5, [(2, 100, 10), (0, 100, 10)]),
                              0.1))[2] == sm2.RESULT_PARAMETER_ERROR
    assert device.pop_deliveries() == []


def test_sm2_crc_error_is_answered_with_transfer_error() -> None:
    device = linked_device()
    bad = bytearray(sm2.encode_init_channel_list_mode(7, 0, 0x03, 0, 13, 38))
    bad[-2] ^= 0x01
    assert ack(device.receive(bytes(bad), 0.1)) == (7, sm2.INIT_CHANNEL_LIST_MODE_ACK,
                                                    sm2.RESULT_TRANSFER_ERROR)
    assert device.mode == sm2.MODE_START


def test_sm2_unknown_command() -> None:
    device = linked_device()
    (answer,) = packets(device.receive(sm2.encode_packet(9, 77), 0.1))
    assert (answer.number, answer.command, answer.data) == (9, sm2.UNKNOWN_COMMAND, bytes([77]))


def test_sm2_stimulation_error_stops_and_needs_full_restart() -> None:
    device = linked_device()
    device.receive(sm2.encode_init_channel_list_mode(1, 0, 0x03, 0, 13, 38), 0.1)
    device.receive(sm2.encode_start_channel_list_mode(2, [(0, 300, 40), (0, 240, 15)]), 0.1)
    (error,) = packets(device.stimulation_error(sm2.ERROR_ELECTRODE, 0.2))
    assert error.command == sm2.STIMULATION_ERROR and sm2.to_signed(error.data[0]) == -2
    assert device.pop_deliveries()[-1].current_ma == [0.0] * 8
    assert ack(device.receive(sm2.encode_start_channel_list_mode(3, [(0, 1, 1), (0, 1, 1)]),
                              0.3))[2] == sm2.RESULT_WRONG_MODE


def test_sm2_fault_injection() -> None:
    device = linked_device()
    device.faults.drop_acks = True
    assert device.receive(sm2.encode_get_stimulation_mode(1), 0.1) == b''
    device.faults.drop_acks = False
    device.faults.ack_delay_s = 0.3
    assert device.receive(sm2.encode_get_stimulation_mode(2), 0.1) == b''
    assert device.poll(0.3) == b''
    assert packets(device.poll(0.41))[0].number == 2
    device.faults.ack_delay_s = 0.0
    device.faults.corrupt_replies = True
    parser = sm2.PacketParser()
    parser.feed(device.receive(sm2.encode_get_stimulation_mode(3), 0.5))
    assert parser.crc_errors == 1


def test_sm1_acks_and_delivery() -> None:
    device = ScienceMode1Device()
    # Before Init an Update has no channels: its Ident byte is refused, its data is garbage.
    assert device.receive(sm1.encode_update([(0, 100, 10)]), 0.0) == b'\x40'
    assert device.parser.garbage_bytes == 3
    assert device.receive(sm1.encode_stop(), 0.0) == b'\x81'
    assert device.receive(sm1.encode_init(1, 0x13, 0x10, 7, 98), 0.0) == b'\x01'
    reply = device.receive(sm1.encode_update([(0, 300, 40), (1, 200, 30), (0, 250, 20)]), 0.0)
    assert reply == b'\x41'
    stop, delivery = device.pop_deliveries()
    assert stop.pulse_width_us == [0.0] * 8
    assert delivery.pulse_width_us == [300.0, 200.0, 0, 0, 250.0, 0, 0, 0]
    assert delivery.pulses_per_period == [1, 2, 0, 0, 1, 0, 0, 0]
    assert delivery.frequency_hz == [20.0, 20.0, 0, 0, 10.0, 0, 0, 0]  # ch5 low frequency, N=1
    assert device.receive(sm1.encode_single_pulse(2, 200, 120), 0.0) == b'\xc1'


def test_sm1_update_before_init_is_refused() -> None:
    device = ScienceMode1Device()
    # An Update's length is set by Init; before it, the Ident alone is answered with an error.
    assert device.receive(bytes([0x80 | (sm1.IDENT_UPDATE << 5)]), 0.0) == b'\x40'


def test_sm1_checksum_and_parameter_errors() -> None:
    device = ScienceMode1Device()
    device.receive(sm1.encode_init(0, 0x01, 0, 7, 98), 0.0)
    bad = bytearray(sm1.encode_update([(0, 300, 40)]))
    bad[3] ^= 0x01
    assert device.receive(bytes(bad), 0.0) == b'\x40'
    # Triplet: 3 x t2 (5 ms) + 1.5 ms = 16.5 ms fits t1 = 50 ms; with t2 = 1.5 ms it needs
    # t1 >= 6 ms, and Main_Time 8 gives 5 ms.
    device.receive(sm1.encode_init(0, 0x01, 0, 7, 98), 0.0)
    assert device.receive(sm1.encode_update([(2, 300, 40)]), 0.0) == b'\x41'
    assert device.receive(sm1.encode_init(0, 0x01, 0, 0, 8), 0.0) == b'\x01'
    assert device.receive(sm1.encode_update([(2, 300, 40)]), 0.0) == b'\x40'


def test_sm1_stimulation_error_refuses_updates_until_init() -> None:
    device = ScienceMode1Device()
    device.receive(sm1.encode_init(0, 0x01, 0, 7, 98), 0.0)
    device.receive(sm1.encode_update([(0, 300, 40)]), 0.0)
    device.stimulation_error(-2, 0.1)
    assert device.pop_deliveries()[-1].pulse_width_us == [0.0] * 8
    assert device.receive(sm1.encode_update([(0, 300, 40)]), 0.2) == b'\x40'
    device.receive(sm1.encode_init(0, 0x01, 0, 7, 98), 0.3)
    assert device.receive(sm1.encode_update([(0, 300, 40)]), 0.4) == b'\x41'


def test_sm1_corrupt_replies_are_detectable() -> None:
    device = ScienceMode1Device()
    device.faults.corrupt_replies = True
    parser = sm1.ReplyParser()
    assert parser.feed(device.receive(sm1.encode_stop(), 0.0)) == []
    assert parser.corrupt_bytes == 1


def test_sm1_init_and_update_in_one_write() -> None:
    # The Update's length comes from the Init just before it in the same chunk of bytes.
    device = ScienceMode1Device()
    data = sm1.encode_init(0, 0x03, 0, 7, 98) + sm1.encode_update([(0, 300, 40), (0, 200, 30)])
    assert device.receive(data, 0.0) == b'\x01\x41'
    assert device.pop_deliveries()[-1].pulse_width_us == [300.0, 200.0, 0, 0, 0, 0, 0, 0]
