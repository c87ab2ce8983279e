"""Bus.bulk_read: per-device results, one bad device costs only itself, bounded waiting."""

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from bus_fakeport import (CM730_ID as CM730, ENTRIES, FSR_LEFT, ROOMY, SERVOS, expected_data,
                          full_timeout, robot)

from darwind.bus import CORRUPT, NO_ANSWER, NO_ERROR, Bus, BulkRead
from protocol import PacketError, StatusError, encode_packet


def assert_others_intact(fake, result, but: int) -> None:
    for device_id, address, length in ENTRIES:
        if device_id != but:
            assert result[device_id] == expected_data(fake, device_id, address, length), device_id
            assert result.error(device_id) == NO_ERROR


def test_every_device_answers():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    result = bus.bulk_read(request)
    assert result.complete and result.answered == 23 and result.faults() == {}
    assert_others_intact(fake, result, but=-1)
    assert port.writes == [request.frame]
    assert [bus.stats[i].answers for i in request.ids] == [1] * 23


def test_replies_that_came_while_the_thread_slept_past_the_deadline_are_taken(monkeypatch):
    # a loop thread woken late on a busy CPU finds every reply waiting: none is lost for that
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)

    def oversleep(deadline: float) -> None:
        time.sleep(max(0.0, deadline - time.monotonic()) + 0.002)
    monkeypatch.setattr(bus, "_settle", oversleep)
    result = bus.bulk_read(request)
    assert result.complete and result.answered == 23
    assert_others_intact(fake, result, but=-1)


def test_result_is_preallocated_and_updated_in_place():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    first = bus.bulk_read(request)
    data_list = first.data
    fake.devices[3].memory[36:38] = b"\x34\x12"
    second = bus.bulk_read(request)
    assert second is first is request.result and second.data is data_list
    assert second[3] == b"\x34\x12"


@pytest.mark.parametrize("after_silent", ["delay", "answer"])
def test_a_silent_device_in_the_middle_loses_only_its_own_data(after_silent):
    fake, port = robot(after_silent=after_silent)
    fake.devices[7].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    t0 = time.monotonic()
    result = bus.bulk_read(request)
    elapsed = time.monotonic() - t0
    assert result[7] is NO_ANSWER and result.faults() == {7: NO_ANSWER}
    assert result.answered == 22 and not result.complete
    assert_others_intact(fake, result, but=7)
    # It waited for the full expected length plus the margin (and no longer: the perf test)
    assert elapsed >= full_timeout(bus, request) - 0.001
    assert bus.stats[7].timeouts == 1 and bus.stats[7].answers == 0
    assert bus.stats[8].answers == 1


def test_a_silent_device_that_stalls_the_chain_costs_the_others_one_cycle():
    # On the real bus (and in darwind.sim) the devices listed after a silent one never answer.
    fake, port = robot(after_silent="stall")
    fake.devices[7].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    first = bus.bulk_read(request)
    assert set(first.faults()) == set(request.ids[6:])          # 7 and everyone after it
    assert request.chain_ids() == request.ids[:6] + request.ids[7:] + (7,)
    assert bus.totals.demotions == 1
    for _ in range(3):     # at the end of the chain it costs one wait (timed: the perf test)
        result = bus.bulk_read(request)
        assert result.faults() == {7: NO_ANSWER}
        assert_others_intact(fake, result, but=7)
    assert bus.totals.demotions == 1        # already last: it stays there
    assert result.ids == request.ids and result[8] == expected_data(fake, 8, 36, 2)
    fake.devices[7].silent = False
    result = bus.bulk_read(request)          # back, heard at the end of the chain: fast path
    assert result.complete and result.ids == request.ids
    assert_others_intact(fake, result, but=-1)


def test_once_a_silent_devices_slot_has_passed_the_rest_of_the_chain_is_not_waited_for():
    # Device delays of 20 ms each make the whole chain's deadline about 0.5 s and the second
    # slot's about 45 ms: a busy machine that wakes the reader tens of ms late still shows it.
    fake, port = robot(after_silent="stall")
    fake.devices[2].silent = True
    bus = Bus(port, latency=0.002, return_delay=0.02)
    request = BulkRead(ENTRIES, demote_silent=False)
    whole = full_timeout(bus, request)
    assert whole > 0.45
    result = bus.bulk_read(request)
    assert set(result.faults()) == set(request.ids[1:])
    assert result[1] == expected_data(fake, 1, 36, 2)
    assert result.waited < whole / 2           # the chain was given up at 2's slot


def test_a_reply_that_came_in_part_does_not_end_the_wait_for_the_devices_after_it():
    fake, port = robot(after_silent="stall")
    fake.devices[2].corrupt = True             # its packet arrives, damaged
    bus = Bus(port, latency=ROOMY)
    result = bus.bulk_read(BulkRead(ENTRIES))
    assert result.faults() == {2: CORRUPT}
    assert_others_intact(fake, result, but=2)


def test_two_silent_devices_take_turns_so_a_returning_one_is_heard():
    fake, port = robot(after_silent="stall")
    fake.devices[3].silent = fake.devices[9].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    for _ in range(3):
        bus.bulk_read(request)
    assert set(request.chain_ids()[-2:]) == {3, 9}
    fake.devices[9].silent = False
    faults = [bus.bulk_read(request).faults() for _ in range(3)]
    assert faults[-1] == {3: NO_ANSWER}


def test_the_lead_is_first_on_the_wire_and_the_result_keeps_the_entry_order():
    request = BulkRead(ENTRIES, lead=CM730)
    assert request.chain_ids() == (CM730,) + tuple(i for i in request.ids if i != CM730)
    assert request.ids == tuple(i for i, _, _ in ENTRIES)
    assert request.frame[7] == CM730          # FF FF FE LEN 92 00 | len id addr: the first ID
    fake, port = robot(after_silent="stall")
    result = Bus(port, latency=ROOMY).bulk_read(request)
    assert result.complete
    assert_others_intact(fake, result, but=-1)


def test_a_silent_servo_is_demoted_behind_the_others_but_never_ahead_of_the_lead():
    fake, port = robot(after_silent="stall")
    fake.devices[1].silent = True          # right behind the CM-730 in the chain
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES, lead=CM730)
    first = bus.bulk_read(request)
    assert first[CM730] and set(first.faults()) == set(request.ids) - {CM730}
    assert request.chain_ids()[0] == CM730 and request.chain_ids()[-1] == 1
    for _ in range(3):
        result = bus.bulk_read(request)
        assert result.faults() == {1: NO_ANSWER} and result[CM730]
    assert request.chain_ids()[0] == CM730


def test_a_silent_lead_moves_nobody():
    fake, port = robot(after_silent="stall")
    fake.devices[CM730].silent = True
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES, lead=CM730)
    before = request.chain_ids()
    for _ in range(2):
        assert len(bus.bulk_read(request).faults()) == len(ENTRIES)
    assert request.chain_ids() == before and bus.totals.demotions == 0


def test_a_lead_that_is_not_an_entry_is_refused():
    with pytest.raises(ValueError, match="lead device 99"):
        BulkRead(ENTRIES, lead=99)


def test_demotion_can_be_turned_off():
    fake, port = robot(after_silent="stall")
    fake.devices[7].silent = True
    request = BulkRead(ENTRIES, demote_silent=False)
    bus = Bus(port, latency=ROOMY)
    for _ in range(2):
        assert len(bus.bulk_read(request).faults()) == 17
    assert request.chain_ids() == request.ids and bus.totals.demotions == 0


def test_the_wait_for_a_silent_device_grows_with_its_missing_bytes_not_a_constant():
    fake, port = robot()
    fake.devices[FSR_LEFT].silent = True   # last in the chain: nobody after it to stall
    bus = Bus(port, latency=0.002)
    small = BulkRead(ENTRIES)
    large = BulkRead(ENTRIES[:-1] + [(FSR_LEFT, 0, 200)])   # 190 more bytes owed by FSR_LEFT
    assert full_timeout(bus, large) - full_timeout(bus, small) == pytest.approx(190e-5)
    for request in (small, large):      # at least its own deadline (no longer: the perf test)
        t0 = time.monotonic()
        assert bus.bulk_read(request).faults() == {FSR_LEFT: NO_ANSWER}
        assert time.monotonic() - t0 >= full_timeout(bus, request) - 0.001


def test_a_corrupt_device_is_corrupt_alone_and_costs_no_extra_wait():
    fake, port = robot()
    fake.devices[9].corrupt = True
    bus = Bus(port, latency=1.0)    # a long margin, so an early return is unmistakable
    request = BulkRead(ENTRIES)
    result = bus.bulk_read(request)
    assert result[9] is CORRUPT and result.faults() == {9: CORRUPT}
    assert_others_intact(fake, result, but=9)
    # every expected byte arrived, so it returned at once instead of waiting out the margin
    assert result.waited < full_timeout(bus, request) - 0.5
    assert bus.stats[9].corrupt == 1 and bus.stats[9].timeouts == 0


def test_error_bits_surface_per_device_and_are_counted_by_bit():
    fake, port = robot()
    fake.devices[7].error = StatusError.OVERLOAD | StatusError.OVERHEATING
    fake.devices[12].error = StatusError.INPUT_VOLTAGE
    bus = Bus(port, latency=ROOMY)
    request = BulkRead(ENTRIES)
    for _ in range(3):
        result = bus.bulk_read(request)
    assert result.complete
    assert result.error(7) == StatusError.OVERLOAD | StatusError.OVERHEATING
    assert result.error(12) == StatusError.INPUT_VOLTAGE
    assert isinstance(result.error(7), StatusError)
    assert all(result.error(i) == NO_ERROR for i in request.ids if i not in (7, 12))
    assert result[7] == expected_data(fake, 7, 36, 2)     # data still delivered with the bits
    s7 = bus.stats[7]
    assert s7.error_bits["OVERLOAD"] == 3 and s7.error_bits["OVERHEATING"] == 3
    assert s7.error_bits["INPUT_VOLTAGE"] == 0 and s7.last_error == result.error(7)
    assert bus.stats[12].error_bits["INPUT_VOLTAGE"] == 3
    assert sum(bus.stats[3].error_bits.values()) == 0


def rewrite(port, edit):
    """Make the port's replies pass through `edit(list of (t, bytes)) -> list of (t, bytes)`."""
    original = port.respond
    port.respond = lambda frame: edit(original(frame))


def test_noise_between_replies_costs_nothing():
    fake, port = robot()
    rewrite(port, lambda chunks: [(t, b"\x00\x13" + raw) for t, raw in chunks])
    result = Bus(port, latency=ROOMY).bulk_read(BulkRead(ENTRIES))
    assert result.complete
    assert_others_intact(fake, result, but=-1)


def test_a_corrupted_len_is_corrupt_alone():
    fake, port = robot()
    index = [e[0] for e in ENTRIES].index(5)

    def bad_len(chunks):
        t, raw = chunks[index]
        chunks[index] = (t, raw[:3] + bytes((raw[3] + 7,)) + raw[4:])
        return chunks

    rewrite(port, bad_len)
    result = Bus(port, latency=ROOMY).bulk_read(BulkRead(ENTRIES))
    assert result.faults() == {5: CORRUPT}
    assert_others_intact(fake, result, but=5)


def test_a_corrupted_id_byte_is_blamed_on_its_place_in_the_chain():
    fake, port = robot()
    index = [e[0] for e in ENTRIES].index(6)

    def bad_id(chunks):
        t, raw = chunks[index]
        chunks[index] = (t, raw[:2] + b"\x63" + raw[3:])   # ID 99: nobody asked it
        return chunks

    rewrite(port, bad_id)
    result = Bus(port, latency=ROOMY).bulk_read(BulkRead(ENTRIES))
    assert result.faults() == {6: CORRUPT}
    assert_others_intact(fake, result, but=6)


def test_a_stray_packet_is_counted_and_ignored():
    fake, port = robot()
    rewrite(port, lambda chunks: [(0.0, encode_packet(99, 0, b"\x01"))] + chunks)
    bus = Bus(port, latency=ROOMY)
    result = bus.bulk_read(BulkRead(ENTRIES))
    assert result.complete and bus.totals.stray == 1


def test_stale_input_is_discarded_before_the_request():
    fake, port = robot()
    port.inject(encode_packet(3, 0, b"\x99\x99") + b"\xff\xff\x07")   # a late earlier reply
    result = Bus(port, latency=ROOMY).bulk_read(BulkRead(ENTRIES))
    assert result.complete and result[3] == expected_data(fake, 3, 36, 2)


def test_replies_in_small_chunks_use_the_general_path_and_still_complete():
    fake, port = robot()

    def split(chunks):
        out = []
        for t, raw in chunks:
            out += [(t + k * 1e-6, raw[k:k + 3]) for k in range(0, len(raw), 3)]
        return out

    rewrite(port, split)
    port.realtime = False
    result = Bus(port, latency=ROOMY).bulk_read(BulkRead(ENTRIES))
    assert result.complete
    assert_others_intact(fake, result, but=-1)


def test_everyone_silent_is_all_no_answer_within_the_deadline():
    fake, port = robot()
    for d in fake.devices.values():
        d.silent = True
    bus = Bus(port)
    request = BulkRead(ENTRIES)
    result = bus.bulk_read(request)
    assert set(result.faults().values()) == {NO_ANSWER} and result.answered == 0
    assert result.waited >= full_timeout(bus, request) - 0.001
    assert len(port.reads) <= 2  # one blocking read to the deadline, not a polling loop


def test_two_requests_keep_their_own_results_and_shared_counters():
    fake, port = robot()
    bus = Bus(port, latency=ROOMY)
    legs = BulkRead([(i, 36, 2) for i in range(7, 19)])
    everything = BulkRead(ENTRIES)
    bus.bulk_read(legs)
    bus.bulk_read(everything)
    assert legs.result.ids == tuple(range(7, 19)) and everything.result.complete
    assert bus.stats[7].answers == 2 and bus.stats[1].answers == 1


def test_bulk_read_request_checks_its_entries():
    with pytest.raises(PacketError, match="empty bulk read"):
        BulkRead([])
    with pytest.raises(PacketError, match="appears twice"):
        BulkRead([(1, 36, 2), (1, 38, 2)])
    request = BulkRead(ENTRIES)
    assert request.reply_length == sum(n + 6 for _, _, n in ENTRIES) == 219
    assert request.expect[200] == 23 and request.length_of(111) == 10
    assert len(request.frame) == 7 + 3 * len(ENTRIES)
    assert request.ids[:20] == SERVOS


@settings(max_examples=60, deadline=None)
@given(st.sets(st.sampled_from([e[0] for e in ENTRIES]), max_size=4),
       st.sets(st.sampled_from([e[0] for e in ENTRIES]), max_size=4),
       st.dictionaries(st.sampled_from([e[0] for e in ENTRIES]), st.integers(1, 0x7F),
                       max_size=3))
def test_any_silent_or_corrupt_devices_cost_only_their_own_data(silent, corrupt, errors):
    fake, port = robot(after_silent="answer", realtime=False)
    for device_id in silent:
        fake.devices[device_id].silent = True
    for device_id in corrupt - silent:
        fake.devices[device_id].corrupt = True
    for device_id, bits in errors.items():
        fake.devices[device_id].error = bits
    # a generous latency: the deadlines are wall-clock, and a busy machine may not run this
    # thread for a few ms; what is tested is which devices cost what, not the timing
    bus = Bus(port, latency=0.02)
    result = bus.bulk_read(BulkRead(ENTRIES))
    assert result.faults() == {**{i: CORRUPT for i in corrupt - silent},
                               **{i: NO_ANSWER for i in silent}}
    for device_id, address, length in ENTRIES:
        if device_id not in silent | corrupt:
            assert result[device_id] == expected_data(fake, device_id, address, length)
            assert result.error(device_id) == errors.get(device_id, 0)
