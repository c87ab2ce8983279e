"""The foot pressure boards: finding them, and making a new board the left or right foot.

The boards are an option on the DARwIn-OP, and the ROBOTIS framework reads them only when they
answer a PING (docs/hardware.md, "Foot boards"). A board fresh from the factory answers as ID
100 at 57,600 baud, where darwind, at 1 Mbps and IDs 112 (left) and 111 (right), cannot hear
it. Start-up (darwind.startup) looks for the two boards and for one at ID 100 at 1 Mbps;
`darwind feet scan` also looks at 57,600 baud, and `darwind feet assign` sets one board's ID and
bit rate, checking each step:

- the board must answer and report the FSR model number, alone on its ID (two new boards both
  answer at 100: connect one at a time);
- the ID it is to take must be free;
- to talk at 57,600 baud the CM-730 itself is switched to it (it relays the bus at its own
  rate) and always switched back to 1 Mbps afterwards, then checked; if that fails the command
  says how to recover.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
import time
from dataclasses import dataclass
from typing import Iterator

from darwind.bus import Bus, BusError, DeviceCorrupt, open_port
from protocol import instructions
from protocol.tables import cm730, fsr

log = logging.getLogger(__name__)

FEET_SETTINGS = ("optional", "required", "off")
SIDES = {"left": fsr.LEFT_ID, "right": fsr.RIGHT_ID}
FACTORY_ID = fsr.FSR["id"].default_value         # 100
FACTORY_BAUD = fsr.FSR["baud_rate"].default_value  # register 34: 57,142 bit/s, "57,600"
ROBOT_BAUD = 1                                   # register 1: 1 Mbps
ROBOT_BPS = 1_000_000
FACTORY_BPS = 57_600                             # the name; the UART runs 2 M / 35
BAUD = fsr.FSR["baud_rate"].address
ID = fsr.FSR["id"].address
assert cm730.CM730["baud_rate"].address == BAUD
SWITCH_WAIT_S = 0.05      # after a bit-rate change, before the next transaction


def baud_register(bps: int) -> int:
    """The Baud Rate register value for a bit rate (57,600 -> 34, 1,000,000 -> 1)."""
    return FACTORY_BAUD if bps == FACTORY_BPS else round(2_000_000 / bps) - 1


class FeetError(RuntimeError):
    """A foot board could not be set up; the message says why and what to do."""


@dataclass(frozen=True, slots=True)
class Board:
    """A foot board that answered: its ID, the bit rate it answered at, and what it said."""

    id: int
    bps: int
    firmware: int

    def where(self) -> str:
        return f"ID {self.id} at {self.bps:,} baud"


def port_name(bus: Bus) -> str:
    """The name the bus's port was opened with (a path or a URL), for commands to quote."""
    return str(getattr(bus.port, "port", None) or getattr(bus.port, "name", "PORT"))


def assign_command(port: str, board: Board) -> str:
    """The `darwind feet assign` that makes `board` a foot (the side is the user's to say)."""
    rate = "" if board.bps == ROBOT_BPS else f" --baud {board.bps}"
    return f"darwind feet assign --port {port} --side left|right --id {board.id}{rate}"


def probe(bus: Bus, ids: tuple[int, ...], bps: int) -> tuple[list[Board], list[str]]:
    """PING each ID at the bus's present rate; the foot boards found, and problems (a device
    that is not a foot board, two answering at one ID)."""
    boards, problems = [], []
    for device_id in ids:
        try:
            bus.ping(device_id)
            data = bus.read(device_id, 0, 3).data
        except DeviceCorrupt:
            problems.append(f"more than one device answers at ID {device_id} ({bps:,} baud): "
                            "connect one foot board at a time")
            continue
        except BusError:
            continue
        model = data[0] | data[1] << 8
        if model != fsr.MODEL_NUMBER:
            problems.append(f"ID {device_id} at {bps:,} baud is model {model}, not a foot board")
            continue
        boards.append(Board(device_id, bps, data[2]))
    return boards, problems


@contextlib.contextmanager
def bus_rate(bus: Bus, bps: int) -> Iterator[None]:
    """Run the CM-730 and the host at `bps` inside the block, at 1 Mbps again after it. The
    CM-730 relays the servo bus at its own rate, so the whole bus changes rate; the servos
    (at 1 Mbps) hear nothing meanwhile."""
    if bps == ROBOT_BPS:
        yield
        return
    try:
        _switch(bus, baud_register(bps), bps)
        yield
    finally:
        _switch(bus, ROBOT_BAUD, ROBOT_BPS)


def _switch(bus: Bus, register: int, bps: int) -> None:
    """Write the CM-730's Baud Rate, follow with the host, and check the CM-730 answers."""
    was = bus.port.baudrate
    bus.send(instructions.write(cm730.ID, BAUD, bytes((register,))))   # the PING below checks
    time.sleep(SWITCH_WAIT_S)       # its status packet comes, at either rate, and is dropped
    bus.port.baudrate = bps
    time.sleep(SWITCH_WAIT_S)
    for _ in range(3):
        try:
            bus.ping(cm730.ID)
            return
        except BusError:
            time.sleep(SWITCH_WAIT_S)
    if bps == ROBOT_BPS:
        raise FeetError(
            f"the CM-730 did not answer at 1 Mbps after switching back from {was:,} baud. Run "
            "`darwind feet scan` again, or switch the robot off and on and set address 4 of "
            "ID 200 to 1 with ROBOTIS's dxl_monitor")
    raise FeetError(f"the CM-730 did not answer at {bps:,} baud after being switched to it "
                    "(a pseudo-terminal to `darwind sim-bus` cannot change its rate; the "
                    "in-process dxlsim:// port and the robot can)")


def scan(bus: Bus) -> tuple[list[Board], list[str]]:
    """Every foot board at 1 Mbps and at 57,600 baud, at IDs 112, 111 and 100."""
    ids = (fsr.LEFT_ID, fsr.RIGHT_ID, FACTORY_ID)
    boards, problems = probe(bus, ids, ROBOT_BPS)
    with bus_rate(bus, FACTORY_BPS):
        slow, more = probe(bus, ids, FACTORY_BPS)
    return boards + slow, problems + more


def assign(bus: Bus, side: str, board_id: int, bps: int) -> Board:
    """Make the board at `board_id` / `bps` the foot on `side` (ID 112 or 111, 1 Mbps)."""
    target = SIDES[side]
    taken, _ = probe(bus, (target,), ROBOT_BPS)
    if taken and not (board_id == target and bps == ROBOT_BPS):
        raise FeetError(f"ID {target} ({side} foot) already answers at 1 Mbps: nothing changed")
    with bus_rate(bus, bps):
        found, problems = probe(bus, (board_id,), bps)
        if problems:
            raise FeetError(problems[0] + "; nothing changed")
        if not found:
            raise FeetError(f"no foot board answers at ID {board_id}, {bps:,} baud: nothing "
                            "changed (`darwind feet scan` lists where boards answer)")
        # Sent without waiting for the status packet: it comes from the new ID, or at the new
        # rate; the PING and the probe below check what the board became.
        if board_id != target:
            bus.send(instructions.write(board_id, ID, bytes((target,))))
            time.sleep(SWITCH_WAIT_S)
            bus.ping(target)
        if bps != ROBOT_BPS:
            bus.send(instructions.write(target, BAUD, bytes((ROBOT_BAUD,))))
            time.sleep(SWITCH_WAIT_S)
    boards, _ = probe(bus, (target,), ROBOT_BPS)
    if not boards:
        raise FeetError(f"the board was written but does not answer as ID {target} at 1 Mbps; "
                        "`darwind feet scan` shows where it is now")
    return boards[0]


# ---- the command line ------------------------------------------------------------------------

def _open(args: argparse.Namespace) -> Bus:
    bus = Bus(open_port(args.port), retries=2)
    bus.write(cm730.ID, cm730.CM730["dxl_power"].address, b"\x01")   # the boards need power
    time.sleep(0.3)
    return bus


def _scan(args: argparse.Namespace) -> int:
    bus = _open(args)
    try:
        boards, problems = scan(bus)
    finally:
        bus.port.close()
    named = {fsr.LEFT_ID: "left foot", fsr.RIGHT_ID: "right foot"}
    for board in boards:
        if board.bps == ROBOT_BPS and board.id in named:
            print(f"{named[board.id]} board: {board.where()}, firmware {board.firmware}: ready")
        else:
            print(f"a foot board at {board.where()}: not where darwind reads it; with only "
                  f"that board connected, run: {assign_command(args.port, board)}")
    for problem in problems:
        print(problem)
    if not boards and not problems:
        print("no foot board answers at IDs 112, 111 or 100, at 1 Mbps or 57,600 baud; the "
              "daemon walks open loop without them (feet: optional)")
    return 0


def _assign(args: argparse.Namespace) -> int:
    bus = _open(args)
    try:
        board = assign(bus, args.side, args.id, args.baud)
    except (FeetError, BusError) as exc:
        print(f"darwind feet assign: {exc}", file=sys.stderr)
        return 1
    finally:
        bus.port.close()
    print(f"{args.side} foot board: {board.where()}, firmware {board.firmware}: ready")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("feet", help="find the foot pressure boards, or set a new board's ID and "
                       "bit rate", description=__doc__.split("\n\n")[0])
    actions = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    s = actions.add_parser("scan", help="where foot boards answer: IDs 112, 111, 100 at 1 Mbps "
                           "and at 57,600 baud (briefly switches the CM-730 to 57,600)")
    s.add_argument("--port", required=True, help="the CM-730's port (/dev/cm730, dxlsim://...)")
    s.set_defaults(func=_scan)
    a = actions.add_parser("assign", help="make one board the left (ID 112) or right (ID 111) "
                           "foot at 1 Mbps; connect only that board")
    a.add_argument("--port", required=True, help="the CM-730's port")
    a.add_argument("--side", required=True, choices=tuple(SIDES))
    a.add_argument("--id", type=int, default=FACTORY_ID, help="the board's ID now (default 100, "
                   "its factory ID)")
    a.add_argument("--baud", type=int, default=FACTORY_BPS, choices=(FACTORY_BPS, ROBOT_BPS),
                   help="its bit rate now (default 57600, its factory rate)")
    a.set_defaults(func=_assign)
