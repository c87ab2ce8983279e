"""protocol.instructions: every builder against the e-manual's bytes, and every argument check."""

import pytest

from protocol import PacketError
from protocol.instructions import (SyncWriteEncoder, action, bulk_read, ping, read, reg_write,
                                   reset, sync_write, write)
from protocol.packet import BROADCAST_ID, MAX_PARAMS


def test_builders_produce_the_emanual_frames():
    assert ping(1) == bytes.fromhex("ffff010201fb")
    assert read(1, 0x2B, 1) == bytes.fromhex("ffff0104022b01cc")          # read temperature
    assert write(BROADCAST_ID, 3, b"\x01") == bytes.fromhex("fffffe04030301f6")  # set ID 1
    assert sync_write(0x1E, [(0, bytes.fromhex("10005001")), (1, bytes.fromhex("20026003")),
                             (2, bytes.fromhex("30007001")), (3, bytes.fromhex("20028003"))]) \
        == bytes.fromhex("fffffe18831e04" "0010005001" "0120026003" "0230007001" "0320028003" "12")
    assert bulk_read([(1, 0x1E, 2), (2, 0x24, 2)]) == bytes.fromhex("fffffe0992000201" "1e02"
                                                                      "02241d")


def test_reg_write_action_and_reset_codes():
    assert reg_write(1, 30, b"\x00\x02")[4] == 0x04
    assert action() == bytes.fromhex("fffffe0205fa")
    assert reset(1)[4] == 0x06


@pytest.mark.parametrize("build", [ping, lambda i: read(i, 0, 1), reset],
                         ids=["ping", "read", "reset"])
@pytest.mark.parametrize("bad", [254, 255, -1, 300])
def test_unicast_ids_out_of_range_raise(build, bad):
    with pytest.raises(PacketError, match=f"{bad} is out of range"):
        build(bad)


@pytest.mark.parametrize("bad", [255, -1, 300])
def test_write_ids_out_of_range_raise_but_broadcast_is_allowed(bad):
    with pytest.raises(PacketError, match=f"{bad} is out of range"):
        write(bad, 0, b"\x00")
    assert write(BROADCAST_ID, 0, b"\x00")[2] == BROADCAST_ID


def test_reset_is_never_broadcast():
    with pytest.raises(PacketError, match="254 is out of range"):
        reset(BROADCAST_ID)


def test_write_checks_data_and_span():
    with pytest.raises(PacketError, match="at least one data byte"):
        write(1, 30, b"")
    with pytest.raises(PacketError, match="runs past the control table"):
        write(1, 250, bytes(10))
    with pytest.raises(PacketError, match="address 256 is out of range"):
        write(1, 256, b"\x00")


def test_a_write_too_long_for_one_packet_raises():
    # 253 data bytes + the address byte exceed the 253 parameters one packet can carry
    with pytest.raises(PacketError, match="packet too long"):
        write(1, 0, bytes(MAX_PARAMS))


def test_read_length_checks():
    with pytest.raises(PacketError, match="length 0 must be at least 1"):
        read(1, 0, 0)
    with pytest.raises(PacketError, match="runs past"):
        read(1, 200, 100)


def test_empty_sync_write_raises():
    with pytest.raises(PacketError, match="empty sync write"):
        sync_write(30, [])


def test_sync_write_duplicate_ids_and_ragged_data_raise():
    with pytest.raises(PacketError, match="device ID 3 appears twice in one sync write"):
        sync_write(30, [(3, b"\x00\x08"), (4, b"\x00\x08"), (3, b"\x00\x08")])
    with pytest.raises(PacketError, match="data for ID 4 is 1 bytes; every entry must be 2"):
        sync_write(30, [(3, b"\x00\x08"), (4, b"\x00")])
    with pytest.raises(PacketError, match="out of range"):
        sync_write(30, [(BROADCAST_ID, b"\x00\x08")])


def test_sync_write_too_long_raises():
    # 64 servos x 4 bytes = 320 parameter bytes: more than one packet carries
    with pytest.raises(PacketError, match="packet too long"):
        sync_write(30, [(i, bytes(4)) for i in range(64)])


def test_bulk_read_checks():
    with pytest.raises(PacketError, match="empty bulk read"):
        bulk_read([])
    with pytest.raises(PacketError, match="device ID 7 appears twice in one bulk read"):
        bulk_read([(7, 36, 2), (8, 36, 2), (7, 30, 2)])
    with pytest.raises(PacketError, match="out of range"):
        bulk_read([(BROADCAST_ID, 36, 2)])


def test_sync_write_encoder_matches_sync_write_and_reuses_its_template():
    ids = [1, 2, 3, 7, 200]
    encoder = SyncWriteEncoder(26, ids, words=3)
    values = list(range(1000, 1015))
    expected = sync_write(26, [(i, b"".join(v.to_bytes(2, "little")
                                            for v in values[3 * k:3 * k + 3]))
                               for k, i in enumerate(ids)])
    assert encoder.encode(values) == expected
    assert encoder.encode([0] * 15) == sync_write(26, [(i, bytes(6)) for i in ids])
    assert encoder.encode(values) == expected   # nothing of the previous call leaks


@pytest.mark.parametrize("values, match", [([2048] * 19 + [65536], "0 <= number <= 65535"),
                                           ([2048] * 19 + [-1], "0 <= number <= 65535"),
                                           ([2048] * 19, "give 20 ints")])
def test_sync_write_encoder_refuses_values_it_would_wrap(values, match):
    encoder = SyncWriteEncoder(30, range(1, 21))
    with pytest.raises(PacketError, match=match):
        encoder.encode(values)


def test_sync_write_encoder_rejects_duplicate_and_empty_id_lists():
    with pytest.raises(PacketError, match="appears twice"):
        SyncWriteEncoder(30, [1, 1])
    with pytest.raises(PacketError, match="empty sync write"):
        SyncWriteEncoder(30, [])
