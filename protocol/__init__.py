"""Dynamixel protocol 1.0, pure: packet encoding, an incremental parser and control tables.

No I/O, no threads, no numpy: everything here is a function of bytes, so the daemon, the
simulated robot, the replay tools and the tests share one definition of the wire.
"""

from protocol.errors import PacketError, StatusError
from protocol.packet import (
    BROADCAST_ID,
    MAX_ID,
    MAX_PARAMS,
    Corrupt,
    Instruction,
    Packet,
    PacketParser,
    checksum,
    encode_packet,
)

__all__ = [
    "BROADCAST_ID", "MAX_ID", "MAX_PARAMS", "Corrupt", "Instruction", "Packet", "PacketError",
    "PacketParser", "StatusError", "checksum", "encode_packet",
]
