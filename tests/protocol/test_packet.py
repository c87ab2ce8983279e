"""protocol.packet: framing, checksum and the incremental parser, on hand-checked bytes.

The byte strings are the ROBOTIS e-Manual's protocol 1.0 examples (its Dynamixel Protocol 1.0
page; docs/robot.md), so an encoder and parser that agree with each other but not with the
wire would fail here.
"""

import pytest

from protocol import (Corrupt, Packet, PacketError, PacketParser, StatusError, checksum,
                      encode_packet)
from protocol.packet import BROADCAST_ID, MAX_PARAMS

TEMPERATURE_REPLY = bytes.fromhex("ffff01030020db")   # ID 1, no error, data 0x20 (32 degC)


def test_checksum_is_inverted_low_byte_of_the_sum():
    assert checksum(bytes((1, 3, 0, 0x20))) == 0xDB
    assert checksum(bytes((0xFE, 0xFF, 0xFF))) == (~(0xFE + 0xFF + 0xFF)) & 0xFF


def test_encode_matches_the_emanual_status_example():
    assert encode_packet(1, 0, b"\x20") == TEMPERATURE_REPLY


@pytest.mark.parametrize("bad_id", [-1, 0xFF, 256])
def test_encode_rejects_ids_protocol_1_cannot_carry(bad_id):
    with pytest.raises(PacketError, match=f"device ID {bad_id} is out of range"):
        encode_packet(bad_id, 0x01)


def test_encode_rejects_a_packet_too_long_for_its_length_byte():
    assert len(encode_packet(1, 0x03, bytes(MAX_PARAMS))) == MAX_PARAMS + 6
    with pytest.raises(PacketError, match="packet too long: 254 parameter bytes"):
        encode_packet(1, 0x03, bytes(MAX_PARAMS + 1))


def test_encode_rejects_a_code_that_is_not_a_byte():
    with pytest.raises(PacketError, match="does not fit in one byte"):
        encode_packet(1, 0x100)


def test_parser_returns_the_packet_and_its_error_bits():
    packet, = PacketParser().feed(bytes.fromhex("ffff070224d2"))
    assert packet == Packet(7, 0x24, b"")
    assert StatusError(packet.error) == StatusError.OVERLOAD | StatusError.OVERHEATING
    assert StatusError(packet.error).describe() == "OVERHEATING|OVERLOAD"


def test_parser_skips_leading_garbage_and_counts_it():
    parser = PacketParser()
    assert parser.feed(b"\x00\x13\xfe" + TEMPERATURE_REPLY) == [Packet(1, 0, b"\x20")]
    assert parser.garbage == 3


def test_parser_holds_a_partial_packet_until_the_rest_arrives():
    parser = PacketParser()
    assert parser.feed(TEMPERATURE_REPLY[:5]) == []
    assert parser.pending == 5
    assert parser.feed(TEMPERATURE_REPLY[5:]) == [Packet(1, 0, b"\x20")]
    assert parser.pending == 0


def test_parser_keeps_a_trailing_ff_that_may_start_a_header():
    parser = PacketParser()
    assert parser.feed(b"\x00\xff") == []
    assert parser.feed(TEMPERATURE_REPLY[1:]) == [Packet(1, 0, b"\x20")]


def test_parser_finds_the_header_in_a_run_of_ff():
    assert PacketParser().feed(b"\xff\xff\xff" + TEMPERATURE_REPLY[2:]) == [Packet(1, 0, b"\x20")]


def test_bad_checksum_is_reported_and_the_next_packet_still_parses():
    bad = bytearray(TEMPERATURE_REPLY)
    bad[5] ^= 0x01
    items = PacketParser().feed(bytes(bad) + encode_packet(2, 0, b"\x21"))
    assert [type(i) for i in items] == [Corrupt, Packet]
    assert items[0].id == 1 and items[0].reason == "checksum"
    assert items[1] == Packet(2, 0, b"\x21")


def test_status_parser_rejects_error_bit_7_and_ids_above_253():
    parser = PacketParser(status=True)
    items = parser.feed(encode_packet(1, 0x80) + encode_packet(BROADCAST_ID, 0))
    assert all(isinstance(i, Corrupt) for i in items) and len(items) == 2


def test_instruction_parser_accepts_broadcast():
    frame = encode_packet(BROADCAST_ID, 0x05)
    assert PacketParser(status=False).feed(frame) == [Packet(BROADCAST_ID, 0x05, b"")]


def test_flush_reports_a_truncated_packet_and_rescans_what_follows_it():
    # A LEN of 0x20 claims more than arrives; a whole packet hides inside the claimed span.
    parser = PacketParser()
    assert parser.feed(b"\xff\xff\x03\x20\x00" + TEMPERATURE_REPLY) == []
    items = parser.flush()
    assert isinstance(items[0], Corrupt) and items[0].reason == "truncated"
    assert items[-1] == Packet(1, 0, b"\x20")
    assert parser.pending == 0


def test_expect_rejects_a_length_nobody_asked_for_at_once():
    # With the LEN each ID must answer with, a bad LEN is caught without waiting for its bytes.
    parser = PacketParser(expect={3: 4})
    items = parser.feed(b"\xff\xff\x03\x20\x00" + TEMPERATURE_REPLY)
    assert isinstance(items[0], Corrupt) and items[0].reason == "implausible header"
    assert items[-1] == Packet(1, 0, b"\x20")


def test_a_corrupted_len_can_pass_the_checksum_and_only_expect_catches_it():
    """Why the bus always parses with `expect`: the checksum cannot protect the LEN byte.

    A LEN made one smaller moves the checksum onto the last data byte; when that byte happens
    to equal the checksum of the shorter packet (1 in 256 for random data), the shorter packet
    is valid. Here it is built to be: without `expect` a wrong 3-byte reply is accepted.
    """
    device, error, head = 1, 0, bytes((0x10, 0x20, 0x30))
    forged_checksum = checksum(bytes((device, 5, error)) + head)
    honest = encode_packet(device, error, head + bytes((forged_checksum,)))  # LEN 6
    corrupted = bytearray(honest)
    corrupted[3] = 5
    parser = PacketParser()
    blind = parser.feed(bytes(corrupted)) + parser.flush()
    assert Packet(device, error, head) in blind
    informed = PacketParser(expect={device: 6})
    items = informed.feed(bytes(corrupted)) + informed.flush()
    assert not any(isinstance(i, Packet) for i in items)


def test_reset_drops_a_buffered_partial_packet():
    parser = PacketParser()
    parser.feed(TEMPERATURE_REPLY[:4])
    parser.reset()
    assert parser.pending == 0
    assert parser.feed(TEMPERATURE_REPLY) == [Packet(1, 0, b"\x20")]


def test_without_expect_a_len_too_long_costs_only_its_own_packet():
    # The corrupted LEN (9 instead of 4) claims the next packet's bytes; when its checksum
    # fails the parser steps one byte past the bad header, not past the claimed span.
    victim = bytearray(encode_packet(1, 0, b"\x10\x20"))
    victim[3] = 9
    stream = bytes(victim) + encode_packet(2, 0, b"\x21") + encode_packet(3, 0, b"\x22")
    parser = PacketParser()
    items = parser.feed(stream) + parser.flush()
    assert [i for i in items if isinstance(i, Packet)] == [Packet(2, 0, b"\x21"),
                                                           Packet(3, 0, b"\x22")]
    assert items[0] == Corrupt(1, stream[:13], "checksum")
