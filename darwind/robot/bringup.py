"""Start-up: power the servo bus, find every device, check it, configure it, read where it is.

The order is the ROBOTIS framework's (CM-730 DXL power on, wait for the servos to boot, then
talk to them), with the checks it lacks: every configured device must answer PING and report
the model number and firmware darwind was written for, and a problem with any of them is named
in one error before anything moves. Registers are written only when they differ (EEPROM wears).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

from darwind.bus import Bus, BusError
from darwind.robot.body import BodyIO
from darwind.robot.joints import BY_ID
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


def expected_devices(body: BodyIO) -> dict[int, str]:
    """Device ID -> model name for everything the body's bulk read lists."""
    out = {i: "MX-28" for i in body.ids}
    out[cm730.ID] = "CM-730"
    if body.feet:
        out.update({fsr.LEFT_ID: "FSR", fsr.RIGHT_ID: "FSR"})
    return out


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
                "at 1 Mbps (a replaced servo ships as ID 1 at 57,600 baud)" for i in sorted(missing)]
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


def set_p_gain(bus: Bus, devices: dict[int, Device], ids: tuple[int, ...], p_gain: int) -> None:
    """P gain on servos `ids`, at the address each one's firmware uses."""
    for i in ids:
        reg = devices[i].table["p_gain"]
        bus.write(i, reg.address, reg.encode(p_gain))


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
             p_gain: int = 32) -> tuple[dict[int, Device], list[float]]:
    """The whole start-up short of moving: returns the devices and where the servos are."""
    retries, bus.retries = bus.retries, max(bus.retries, STARTUP_RETRIES)
    try:
        power_on(bus, boot_wait_s)
        devices = find_devices(bus, expected_devices(body), find_timeout_s)
        written = configure(bus, devices)
        old = sorted(i for i, d in devices.items() if d.model == "MX-28" and d.firmware < 30)
        if old:
            log.info("servos %s have firmware < 30: their P and D gains sit at swapped "
                     "addresses", old)
        set_p_gain(bus, devices, body.ids, p_gain)
        log.info("found %d devices; %d configuration registers written", len(devices), written)
        return devices, read_positions(body, bus)
    finally:
        bus.retries = retries
