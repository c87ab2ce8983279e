"""Errors of the bus layer: each says which device, what was asked and what to check.

The daemon reacts by class: `DeviceTimeout` and `DeviceCorrupt` cost one transaction (the next one
works), `DeviceRefused` is an instruction the device would not carry out (fix the request),
`PortGone` means the USB port vanished and the loop must stop and reopen it, and any other
`BusError` is a transaction that failed for a reason the port reported.
"""

from __future__ import annotations

import errno

import serial

from protocol.errors import StatusError

# errno values meaning the device node is gone (USB unplug, CM-730 reset), not one bad call.
GONE_ERRNOS = frozenset({errno.ENODEV, errno.EIO, errno.ENXIO, errno.EBADF, errno.ENOENT,
                         errno.EPIPE, errno.ESHUTDOWN})
_DISCONNECT_TEXT = "returned no data"  # pyserial's words when a vanished tty polls readable


class BusError(Exception):
    """A bus transaction failed."""


class DeviceTimeout(BusError):
    """A device did not answer (completely) before the computed deadline."""

    def __init__(self, device_id: int, what: str, waited: float, expected: int, got: int,
                 baudrate: int) -> None:
        self.device_id = device_id
        self.what = what
        self.waited = waited
        self.expected = expected
        self.got = got
        super().__init__(
            f"device {device_id} did not answer {what}: waited {waited * 1e3:.2f} ms for "
            f"{expected} reply bytes, got {got}. Check that it is powered (CM-730 DXL power on "
            f"for the servos), that its ID really is {device_id} (a reset servo comes back as 1, "
            f"a new FSR board as 100) and that it runs at {baudrate} baud "
            f"(factory default 57600)")


class DeviceCorrupt(BusError):
    """A device answered, but no valid status packet from it could be read."""

    def __init__(self, device_id: int, what: str, raw: bytes, reason: str) -> None:
        self.device_id = device_id
        self.what = what
        self.raw = raw
        self.reason = reason
        super().__init__(
            f"device {device_id} answered {what} with a corrupt packet ({reason}): "
            f"{raw.hex(' ') or 'no bytes'}. Check the cable and connectors; two devices sharing "
            f"ID {device_id} also look like this")


class DeviceRefused(BusError):
    """A device answered with error bits and no data: it refused the instruction."""

    def __init__(self, device_id: int, what: str, error: StatusError) -> None:
        self.device_id = device_id
        self.what = what
        self.error = error
        super().__init__(f"device {device_id} refused {what}: {error.describe()} "
                         "(RANGE: an address, length or value out of range for this device; "
                         "INSTRUCTION: an instruction it does not know)")


class PortGone(BusError):
    """The serial port itself failed (USB unplugged, device node removed): reopen it."""


def classify_port_error(exc: BaseException, what: str) -> BusError:
    """Map an exception raised by the port to PortGone (device vanished) or BusError."""
    if isinstance(exc, serial.PortNotOpenError):
        return PortGone(f"{what}: the serial port is not open")
    cause: BaseException | None = exc
    while cause is not None:
        if isinstance(cause, OSError) and cause.errno in GONE_ERRNOS:
            return PortGone(f"{what}: the serial port vanished ({cause}); reopen it")
        cause = cause.__cause__ or cause.__context__
    text = str(exc)
    if _DISCONNECT_TEXT in text:
        return PortGone(f"{what}: the serial port vanished ({text}); reopen it")
    return BusError(f"{what}: the serial port failed: {type(exc).__name__}: {text}")
