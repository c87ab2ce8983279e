"""The loop's fault bookkeeping: which faults are up (telemetry's bits) and why (status's text).

A fault is logged when it comes up or its reason changes, and when it clears; raising it again
with the same reason says nothing (supervision re-raises some every cycle).
"""

from __future__ import annotations

import logging

from darwind.telemetry.record import FAULT_BITS

log = logging.getLogger("darwind.loop")   # the loop's log lines keep the loop's name

STALE_DEVICE = FAULT_BITS["stale_device"]
SERVO_ERROR = FAULT_BITS["servo_error"]
FALL = FAULT_BITS["fall"]
ESTOP = FAULT_BITS["estop"]
LOW_VOLTAGE = FAULT_BITS["low_voltage"]
BATTERY_CUTOFF = FAULT_BITS["battery_cutoff"]
CAMERA_LOST = FAULT_BITS["camera_lost"]
# What stops a walk (and refuses walk.start and motion.play) while it is up.
WALK_BLOCKERS = FALL | STALE_DEVICE | SERVO_ERROR | ESTOP | BATTERY_CUTOFF
# What refuses a get-up: the robot cannot be trusted to move.
GETUP_BLOCKERS = STALE_DEVICE | SERVO_ERROR
# What the eyes show as a fault: all but those with a state of their own (safe, cut-off).
EYE_FAULTS = sum(FAULT_BITS.values()) & ~(ESTOP | BATTERY_CUTOFF)


class Faults:
    """The active faults: `bits` (FAULT_BITS, as telemetry packs them) and `text`, each active
    fault's reason by name, in the order they came up (as status shows them)."""

    __slots__ = ("bits", "text")

    def __init__(self) -> None:
        self.bits = 0
        self.text: dict[str, str] = {}

    def raise_(self, name: str, text: str) -> None:
        """Fault `name` is up, for the reason `text` (logged if new or changed)."""
        bit = FAULT_BITS[name]
        if not self.bits & bit or self.text.get(name) != text:
            log.warning("fault %s: %s", name, text)
        self.bits |= bit
        self.text[name] = text

    def clear(self, name: str) -> None:
        """Fault `name` is over (logged if it was up)."""
        bit = FAULT_BITS[name]
        if self.bits & bit:
            self.bits &= ~bit
            log.info("fault %s cleared", name)
            self.text.pop(name, None)

    def describe(self) -> str:
        """Every active fault with its reason, for a log line or a refusal."""
        return "; ".join(f"{name}: {text}" for name, text in self.text.items())
