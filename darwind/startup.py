"""Start-up: power the servo bus, find every device, check it, configure it, read where it is.

The order is the ROBOTIS framework's (CM-730 DXL power on, wait for the servos to boot, then
talk to them), with the checks it lacks: every configured device must answer PING and report
the model number and firmware darwind was written for, and a problem with any of them is named
in one error before anything moves. EEPROM registers are written only when they differ (EEPROM
wears). Every RAM register that decides how a servo moves is written and read back, so nothing
a previous program left behind (a slow Moving Speed, a low Torque Limit, soft gains) survives:
Moving Speed 0 (no limit, as the framework's MotionManager::SetEnable writes), Torque Limit, and
the D, I and P gains the framework walks with (docs/hardware.md, "Start-up registers").
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Mapping, Sequence

from darwind.bus import Bus, BusError
from darwind.feet import FACTORY_ID, ROBOT_BPS, assign_command, port_name, probe
from darwind.robot.body import BodyIO
from darwind.robot.joints import ARM, BY_ID
from protocol.instructions import sync_write
from protocol.tables import ControlTable, cm730, fsr
from protocol.tables.mx28 import MIN_FIRMWARE, MX28, mx28_table

log = logging.getLogger(__name__)

MODELS: dict[int, tuple[str, ControlTable]] = {
    MX28.model_number: ("MX-28", MX28),
    cm730.MODEL_NUMBER: ("CM-730", cm730.CM730),
    fsr.MODEL_NUMBER: ("FSR", fsr.FSR),
}
# Register facts shared by the three models (same address on each; checked at import).
RETURN_DELAY = MX28["return_delay_time"]
STATUS_RETURN_LEVEL = MX28["status_return_level"]
for _t in (cm730.CM730, fsr.FSR):
    assert _t["return_delay_time"].address == RETURN_DELAY.address
    assert _t["status_return_level"].address == STATUS_RETURN_LEVEL.address
# Start-up is not real time: a reply lost to a busy host or a servo still booting is asked for
# again (the loop's own transactions never retry) before a device is called missing or wrong.
STARTUP_RETRIES = 2
# The RAM blocks start-up writes by SYNC_WRITE: the three gains (26..28, D and P swapped below
# firmware 30, I at 27 on both) and Moving Speed with Torque Limit (32..35).
GAINS_AT, GAINS_LENGTH = 26, 3
MOTION_AT = MX28["moving_speed"].address
assert MX28["torque_limit"].address == MOTION_AT + 2
for _t in (mx28_table(29), MX28):
    assert {_t[g].address for g in ("d_gain", "i_gain", "p_gain")} == {26, 27, 28}


@dataclass(frozen=True, slots=True)
class ServoSetup:
    """What start-up writes to every servo: its gains by limb, Torque Limit and Moving Speed.

    The defaults are the ROBOTIS framework's: P 32, I 0, D 0 (JointData's defaults, which its
    Walking module uses for the legs), P 8 on the arms (Walking, so that a fall does not strip
    the arm gears), Torque Limit 1023 (the framework never writes it: a servo powers up with it
    equal to Max Torque, 1023 from the factory) and Moving Speed 0, no speed limit.
    """

    p_gain: int = 32           # legs and head
    arm_p_gain: int = 8
    i_gain: int = 0
    d_gain: int = 0
    torque_limit: int = 1023
    moving_speed: int = 0

    def gains(self, limb: str) -> tuple[int, int, int]:
        """(P, I, D) for a joint of `limb`."""
        return (self.arm_p_gain if limb == ARM else self.p_gain), self.i_gain, self.d_gain


class StartupError(RuntimeError):
    """The robot is not the robot darwind was configured for; every problem is listed."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("start-up failed, nothing was moved:\n  " + "\n  ".join(problems))


@dataclass(frozen=True, slots=True)
class Device:
    """One device found on the bus."""

    id: int
    model: str
    model_number: int
    firmware: int

    @property
    def table(self) -> ControlTable:
        """Its control table (for an MX-28, the one matching its firmware's gain addresses)."""
        if self.model == "MX-28":
            return mx28_table(max(self.firmware, MIN_FIRMWARE))
        return MODELS[self.model_number][1]


def expected_devices(body: BodyIO, feet: bool | None = None) -> dict[int, str]:
    """Device ID -> model name for everything the body's bulk read lists (the foot boards only
    if `feet`, by default if the body reads them)."""
    out = {i: "MX-28" for i in body.ids}
    out[cm730.ID] = "CM-730"
    if body.feet if feet is None else feet:
        out.update({fsr.LEFT_ID: "FSR", fsr.RIGHT_ID: "FSR"})
    return out


def feet_report(bus: Bus, answered: set[int]) -> str:
    """What start-up says when the foot boards are not both there: which answered, a board at
    its factory ID 100 (at 1 Mbps), and the commands that find and set up new boards."""
    port = port_name(bus)
    names = {fsr.LEFT_ID: "left (112)", fsr.RIGHT_ID: "right (111)"}
    missing = [names[i] for i in names if i not in answered]
    heard = [names[i] for i in names if i in answered]
    text = ("foot boards: " + " and ".join(missing) + (" do" if len(missing) > 1 else " does")
            + " not answer at 1 Mbps" + (f" ({heard[0]} does)" if heard else ""))
    stray, problems = probe(bus, (FACTORY_ID,), ROBOT_BPS)
    for board in stray:
        text += (f"; a foot board answers at {board.where()}, its factory ID: with only it "
                 f"connected, {assign_command(port, board)} sets it up")
    text += "".join(f"; {p}" for p in problems)
    if not stray:
        text += (f"; new boards ship as ID 100 at 57,600 baud: `darwind feet scan --port {port}`"
                 " finds them")
    return text


def find_feet(bus: Bus, setting: str, timeout_s: float = 0.5) -> tuple[dict[int, Device], str]:
    """The foot boards for `setting` (darwind.feet.FEET_SETTINGS): both found, or none
    and the one line saying why (optional); StartupError naming the fix (required)."""
    if setting == "off":
        return {}, "foot boards: off in the daemon's configuration"
    feet = {fsr.LEFT_ID: "FSR", fsr.RIGHT_ID: "FSR"}
    try:
        return find_devices(bus, feet, timeout_s), ""
    except StartupError as exc:
        problems = exc.problems
    answered = {i for i in feet if not any(_label(i) in p for p in problems)}
    report = feet_report(bus, answered)
    if setting == "required":
        raise StartupError([report + " (feet: required; optional walks open loop without them)"])
    return {}, report + "; walking open loop, phase regulation off"


def _label(device_id: int) -> str:
    if device_id in BY_ID:
        return f"servo {device_id} ({BY_ID[device_id].name})"
    return {cm730.ID: "CM-730 (ID 200)", fsr.LEFT_ID: "left foot FSR (ID 112)",
            fsr.RIGHT_ID: "right foot FSR (ID 111)"}.get(device_id, f"device {device_id}")


def power_on(bus: Bus, boot_wait_s: float = 0.3) -> None:
    """Switch the CM-730's DXL power on (if off) and give the servos time to boot."""
    power = cm730.CM730["dxl_power"]
    try:
        state = bus.read(cm730.ID, power.address, 1).data[0]
    except BusError as exc:
        raise StartupError([f"{_label(cm730.ID)} does not answer ({exc}); check the USB cable, "
                            "the port name and that the robot is switched on"]) from exc
    if state != 1:
        bus.write(cm730.ID, power.address, b"\x01")
        log.info("DXL power switched on; waiting %.1f s for the servos to boot", boot_wait_s)
        time.sleep(boot_wait_s)


def find_devices(bus: Bus, expected: dict[int, str], timeout_s: float = 2.0) -> dict[int, Device]:
    """PING every expected device until all answer or `timeout_s` passes; read model and
    firmware; raise StartupError naming every device that is missing or not what it should be."""
    missing = set(expected)
    deadline = time.monotonic() + timeout_s
    while missing:
        for device_id in sorted(missing):
            try:
                bus.ping(device_id)
                missing.discard(device_id)
            except BusError:
                pass
        if not missing or time.monotonic() > deadline:
            break
        time.sleep(0.05)
    problems = [f"{_label(i)} does not answer PING; check its cable and that its ID is {i} "
                "at 1 Mbps (a replaced servo ships as ID 1 at 57,600 baud)"
                for i in sorted(missing)]
    found: dict[int, Device] = {}
    for device_id in sorted(set(expected) - missing):
        try:
            data = bus.read(device_id, 0, 3).data
        except BusError as exc:
            problems.append(f"{_label(device_id)} answers PING but not READ: {exc}")
            continue
        number, firmware = data[0] | (data[1] << 8), data[2]
        model = MODELS.get(number, (f"unknown model {number}", None))[0]
        if model != expected[device_id]:
            problems.append(f"{_label(device_id)} is a {model} (model number {number}), "
                            f"expected an {expected[device_id]}")
            continue
        if model == "MX-28" and firmware < MIN_FIRMWARE:
            problems.append(f"{_label(device_id)} has firmware {firmware}; darwind needs MX-28 "
                            f"firmware >= {MIN_FIRMWARE} (4096 steps); update it with ROBOTIS's "
                            "firmware installer")
            continue
        found[device_id] = Device(device_id, model, number, firmware)
    if problems:
        raise StartupError(problems)
    return found


def configure(bus: Bus, devices: dict[int, Device]) -> int:
    """Return delay 0 and status return level 2 on every device, writing only what differs;
    returns how many registers were written."""
    written = 0
    for device in devices.values():
        data = bus.read(device.id, RETURN_DELAY.address, 1).data
        if data[0] != 0:
            bus.write(device.id, RETURN_DELAY.address, b"\x00")
            written += 1
        level = bus.read(device.id, STATUS_RETURN_LEVEL.address, 1).data[0]
        if level != 2:
            bus.write(device.id, STATUS_RETURN_LEVEL.address, b"\x02")
            written += 1
        bus.set_status_return_level(device.id, 2)
    return written


def gains_frame(devices: Mapping[int, Device], ids: Sequence[int], p_gains: Sequence[int],
                setup: ServoSetup) -> bytes:
    """One SYNC_WRITE of the gains at 26..28 to servos `ids` by ID: P from `p_gains` (one per
    ID), I and D the setup's, each servo's in the order its firmware keeps them. A servo not
    in `devices` (a loop built without start-up) is taken to have firmware 30 or later."""
    blocks = []
    for i, p in zip(ids, p_gains):
        device = devices.get(i)
        table = device.table if device is not None else MX28
        block = bytearray(GAINS_LENGTH)
        for name, value in (("p_gain", p), ("i_gain", setup.i_gain), ("d_gain", setup.d_gain)):
            block[table[name].address - GAINS_AT] = value
        blocks.append((i, bytes(block)))
    return sync_write(GAINS_AT, blocks)


def servo_frames(devices: dict[int, Device], ids: tuple[int, ...], setup: ServoSetup
                 ) -> tuple[bytes, bytes]:
    """The two SYNC_WRITEs of start-up, to servos `ids` by ID (never a broadcast: address 24
    and up are the CM-730's DXL power, LEDs and more): the gains at 26..28 (gains_frame), and
    Moving Speed with Torque Limit at 32..35."""
    gains = gains_frame(devices, ids, [setup.gains(BY_ID[i].limb)[0] for i in ids], setup)
    motion = [(i, setup.moving_speed.to_bytes(2, "little")
               + setup.torque_limit.to_bytes(2, "little")) for i in ids]
    return gains, sync_write(MOTION_AT, motion)


def set_servos(bus: Bus, devices: dict[int, Device], ids: tuple[int, ...],
               setup: ServoSetup) -> None:
    """Write `setup` to servos `ids` and read each one back; StartupError naming every servo
    whose registers do not hold what was written."""
    for frame in servo_frames(devices, ids, setup):
        bus.send(frame)
    problems = []
    for i in ids:
        table = devices[i].table
        data = bus.read(i, GAINS_AT, MOTION_AT + 4 - GAINS_AT).data
        want = dict(zip(("p_gain", "i_gain", "d_gain"), setup.gains(BY_ID[i].limb)),
                    moving_speed=setup.moving_speed, torque_limit=setup.torque_limit)
        for name, value in want.items():
            reg = table[name]
            got = int.from_bytes(data[reg.address - GAINS_AT:reg.address - GAINS_AT + reg.size],
                                 "little")
            if got != value:
                problems.append(f"{_label(i)} holds {name} {got} after start-up wrote {value}")
    if problems:
        raise StartupError(problems)


def read_positions(body: BodyIO, bus: Bus, attempts: int = 5) -> list[float]:
    """Present joint-space angles of every servo, from bulk reads until each has answered."""
    seen: set[int] = set()
    for _ in range(attempts):
        frame = body.decode(bus.bulk_read(body.request))
        seen |= {i for i in body.ids if frame.age[i] == 0}
        if len(seen) == len(body.ids):
            return list(frame.measured)
    silent = [_label(i) for i in body.ids if i not in seen]
    raise StartupError([f"{name} answers PING but not the bulk read of its position"
                        for name in silent])


def bring_up(bus: Bus, body: BodyIO, *, boot_wait_s: float = 0.3, find_timeout_s: float = 2.0,
             p_gain: int = 32, servos: ServoSetup | None = None, feet: str = "optional"
             ) -> tuple[dict[int, Device], list[float]]:
    """The whole start-up short of moving: returns the devices and where the servos are.

    `servos` is what every servo is set to (default: the framework's, with `p_gain` on the
    legs and head). `feet` (optional, required, off) decides what the foot boards' absence
    means; without them the body stops reading them (`body.feet` False, `body.feet_note` why).
    """
    setup = servos if servos is not None else ServoSetup(p_gain=p_gain)
    retries, bus.retries = bus.retries, max(bus.retries, STARTUP_RETRIES)
    try:
        power_on(bus, boot_wait_s)
        devices = find_devices(bus, expected_devices(body, feet=False), find_timeout_s)
        boards, note = find_feet(bus, feet if body.feet else "off")
        devices.update(boards)
        if body.feet and not boards:
            body.set_feet(False)
            log.warning("%s", note)
        body.feet_note = note
        written = configure(bus, devices)
        old = sorted(i for i, d in devices.items() if d.model == "MX-28" and d.firmware < 30)
        if old:
            log.info("servos %s have firmware < 30: their P and D gains sit at swapped "
                     "addresses", old)
        set_servos(bus, devices, body.ids, setup)
        log.info("found %d devices; %d configuration registers written; servos set to P %d "
                 "(arms %d), I %d, D %d, Torque Limit %d, Moving Speed %d", len(devices),
                 written, setup.p_gain, setup.arm_p_gain, setup.i_gain, setup.d_gain,
                 setup.torque_limit, setup.moving_speed)
        return devices, read_positions(body, bus)
    finally:
        bus.retries = retries
