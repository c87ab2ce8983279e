"""Properties of the parser (hypothesis): round trip, resync after noise, corruption never accepted.

What the properties can and cannot promise, with an 8-bit additive checksum:

- Every single-byte error inside a packet changes its sum, so it is caught. Two errors that
  cancel in the sum (+d on one byte, -d on another) pass any protocol 1.0 parser; the
  corruption property is therefore about one corrupted byte.
- A corrupted LEN moves the checksum onto another byte, which matches by chance 1 time in 256;
  only a parser that knows the LEN each ID must answer with (``expect``, what the bus asked for)
  rejects it always. The corruption property runs with that hint, as the bus does
  (test_packet.py shows the hint-less parser accepting a forged LEN).
- Bytes that themselves form a plausible header (FF FF, an asked-for ID, its LEN) can pass the
  checksum by the same 1-in-256 chance and then swallow what follows: no parser can tell them
  from a packet. Noise and payloads in the resynchronisation properties therefore form no FF FF
  pair of their own, nor with the byte before them: payloads hold no FF, noise holds no FF FF
  and does not start with FF (a lone FF, including one just before a header, is allowed), and
  the chain property corrupts a body byte into a non-FF value (a corrupted header byte is
  covered by the single-packet property).
"""

from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import Corrupt, Packet, PacketParser, encode_packet
from protocol.packet import BROADCAST_ID, MAX_ID, MAX_PARAMS

PROPERTY = settings(max_examples=300, deadline=None)

status_packets = st.lists(
    st.tuples(st.integers(0, MAX_ID), st.integers(0, 0x7F), st.binary(max_size=MAX_PARAMS)),
    min_size=1, max_size=8)


def chunked(data: bytes, cuts: list[int]) -> list[bytes]:
    """`data` split at the given cut points (sorted, deduplicated, clipped)."""
    points = sorted({c % (len(data) + 1) for c in cuts})
    edges = [0, *points, len(data)]
    return [data[a:b] for a, b in zip(edges, edges[1:])]


def parse_all(parser: PacketParser, chunks: list[bytes]) -> list:
    out = []
    for chunk in chunks:
        out += parser.feed(chunk)
    return out + parser.flush()


@PROPERTY
@given(status_packets, st.lists(st.integers(0, 10_000), max_size=30))
def test_round_trip_in_any_chunking(packets, cuts):
    stream = b"".join(encode_packet(i, e, p) for i, e, p in packets)
    got = parse_all(PacketParser(status=True), chunked(stream, cuts))
    assert got == [Packet(i, e, p) for i, e, p in packets]


@PROPERTY
@given(status_packets)
def test_round_trip_one_byte_at_a_time(packets):
    stream = b"".join(encode_packet(i, e, p) for i, e, p in packets)
    got = parse_all(PacketParser(status=True), [stream[k:k + 1] for k in range(len(stream))])
    assert got == [Packet(i, e, p) for i, e, p in packets]


@PROPERTY
@given(st.lists(st.tuples(st.integers(0, BROADCAST_ID), st.integers(0, 0xFF),
                          st.binary(max_size=40)), min_size=1, max_size=8),
       st.lists(st.integers(0, 10_000), max_size=10))
def test_instruction_round_trip(packets, cuts):
    stream = b"".join(encode_packet(i, c, p) for i, c, p in packets)
    got = parse_all(PacketParser(status=False), chunked(stream, cuts))
    assert got == [Packet(i, c, p) for i, c, p in packets]


def forms_no_header(data: bytes) -> bool:
    return b"\xff\xff" not in data and not data.startswith(b"\xff")


noise = st.binary(max_size=40).filter(forms_no_header)
clean_payload = st.binary(max_size=30).filter(lambda b: 0xFF not in b)


@PROPERTY
@given(st.lists(st.tuples(st.integers(0, MAX_ID), st.integers(0, 0x7F), clean_payload, noise),
                min_size=1, max_size=8),
       st.lists(st.integers(0, 10_000), max_size=20))
def test_noise_between_packets_never_loses_a_following_packet(items, cuts):
    stream = b"".join(n + encode_packet(i, e, p) for i, e, p, n in items)
    got = [x for x in parse_all(PacketParser(status=True), chunked(stream, cuts))
           if isinstance(x, Packet)]
    assert got == [Packet(i, e, p) for i, e, p, _ in items]


@PROPERTY
@given(st.integers(0, MAX_ID), st.integers(0, 0x7F), st.binary(max_size=MAX_PARAMS),
       st.data())
def test_a_corrupted_packet_is_never_accepted(device_id, error, payload, data):
    frame = encode_packet(device_id, error, payload)
    at = data.draw(st.integers(0, len(frame) - 1), label="corrupted byte")
    new = data.draw(st.integers(0, 0xFF).filter(lambda v: v != frame[at]), label="new value")
    bad = bytearray(frame)
    bad[at] = new
    parser = PacketParser(status=True, expect={device_id: len(payload) + 2})
    got = parse_all(parser, chunked(bytes(bad), data.draw(st.lists(st.integers(0, 600),
                                                                    max_size=5))))
    # Accepting the frame at offset 0 would re-encode to a prefix of the corrupted bytes.
    for item in got:
        if isinstance(item, Packet):
            assert not bytes(bad).startswith(encode_packet(item.id, item.code, item.params))


@PROPERTY
@given(st.lists(st.tuples(st.integers(0, 0x7F), clean_payload), min_size=2, max_size=8),
       st.data())
def test_one_corrupted_packet_in_a_chain_costs_only_itself(replies, data):
    ids = data.draw(st.lists(st.integers(0, MAX_ID), min_size=len(replies),
                             max_size=len(replies), unique=True), label="ids")
    frames = [encode_packet(i, e, p) for i, (e, p) in zip(ids, replies)]
    victim = data.draw(st.integers(0, len(frames) - 1), label="victim")
    at = data.draw(st.integers(2, len(frames[victim]) - 1), label="corrupted byte")
    old = frames[victim][at]
    new = data.draw(st.integers(0, 0xFE).filter(lambda v: v != old), label="new value")
    bad = bytearray(frames[victim])
    bad[at] = new
    stream = b"".join(bytes(bad) if k == victim else f for k, f in enumerate(frames))
    expect = {i: len(p) + 2 for i, (_, p) in zip(ids, replies)}
    got = parse_all(PacketParser(status=True, expect=expect),
                    chunked(stream, data.draw(st.lists(st.integers(0, 1000), max_size=10))))
    packets = [x for x in got if isinstance(x, Packet)]
    assert packets == [Packet(i, e, p) for k, (i, (e, p)) in enumerate(zip(ids, replies))
                       if k != victim]
    assert any(isinstance(x, Corrupt) and x.id in (ids[victim], new) for x in got)
