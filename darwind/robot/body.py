"""The body as the loop sees it: what one cycle reads and writes, in joint-space units.

`BodyIO` owns the per-cycle BULK_READ (present position of every servo in use, the CM-730's
sensor block, both FSR boards) and the per-cycle SYNC_WRITE of goal positions. `decode` turns a
bulk-read result into a `SensorFrame`: measured angles with offsets removed, IMU, battery,
buttons and foot loads. A device that did not answer keeps its last value, and its age in cycles
says how stale it is; the loop decides when stale means a fault.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

from darwind.bus.bulk import BulkRead, BulkResult
from darwind.robot.calibration import Calibration
from darwind.robot.convert import ServoMap
from darwind.robot.joints import JOINTS, Joint
from darwind.robot.sensors import Cm730Decoder, Cm730Reading, FootDecoder, FootLoad
from protocol.instructions import SyncWriteEncoder, sync_write
from protocol.tables import cm730, fsr
from protocol.tables.mx28 import MX28

POSITION = MX28["present_position"]
GOAL = MX28["goal_position"]
TORQUE = MX28["torque_enable"]
FOOT_IDS = (fsr.LEFT_ID, fsr.RIGHT_ID)   # feet are ordered left, right everywhere in darwind


def torque_frame(ids: Sequence[int], on: bool) -> bytes:
    """One SYNC_WRITE of Torque Enable to these servos (no reply comes back).

    By ID, never by broadcast: the CM-730's register at the same address (24) is its DXL power
    switch, so a broadcast "torque off" cuts the servos' power and they come back from "torque
    on" limp, with the daemon believing they hold.
    """
    return sync_write(TORQUE.address, [(i, bytes([on])) for i in ids])


@dataclass(slots=True)
class SensorFrame:
    """What the body reported, converted once; updated in place every cycle."""

    measured: list[float]              # joint-space deg per servo in use (BodyIO.joints order)
    cm730: Cm730Reading | None = None  # None until the CM-730 first answers
    feet: list[FootLoad | None] = field(default_factory=lambda: [None, None])  # L, R
    age: dict[int, int] = field(default_factory=dict)   # device ID -> cycles since last data
    errors: dict[int, int] = field(default_factory=dict)  # device ID -> error byte this cycle
    stale_mask: int = 0                # bit (id - 1) set: servo `id` gave no data this cycle
    oldest: int = 0                    # the largest of `age`: 0 when every device answered
    error_bits: int = 0                # every error byte of this cycle OR-ed: 0 when none

    def load(self, foot: int) -> float:
        """Total load on a foot (0 = left, 1 = right) in newtons; 0 before any reading."""
        f = self.feet[foot]
        return f.total_n if f is not None else 0.0


class BodyIO:
    """The cycle's bulk read and sync write for a set of servos, with calibration applied."""

    def __init__(self, calibration: Calibration, joints: tuple[Joint, ...] = JOINTS,
                 feet: bool = True) -> None:
        self.joints = joints
        self.ids = tuple(j.id for j in joints)
        self.sync = SyncWriteEncoder(GOAL.address, self.ids)
        self._torque_frames = (torque_frame(self.ids, False), torque_frame(self.ids, True))
        self.calibrate(calibration)
        n = len(joints)
        self._counts = [0] * n
        self._positions = struct.Struct(f"<{n}H")         # every servo's 2 bytes, joined
        self._cm730_slot = n            # in the result: the servos, the CM-730, the feet
        self.set_feet(feet)

    def set_feet(self, feet: bool) -> None:
        """Read both foot boards every cycle, or neither (they are optional on the robot, and
        start-up may find them absent). Before the loop runs: the frame starts afresh."""
        self.feet = feet
        self.feet_note = ""    # why the feet are not read, when start-up found them absent
        entries = [(j.id, POSITION.address, POSITION.size) for j in self.joints]
        entries.append((cm730.ID, cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH))
        if feet:
            entries += [(i, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH) for i in FOOT_IDS]
        # The CM-730 leads the chain on the wire (its firmware answers at once only there) and
        # is never moved by the bus's fault isolation; the result keeps this entry order.
        self.request = BulkRead(entries, lead=cm730.ID)
        self.device_ids = self.request.ids
        self.frame = SensorFrame(measured=[0.0] * len(self.joints),
                                 age=dict.fromkeys(self.device_ids, 0),
                                 errors=dict.fromkeys(self.device_ids, 0))
        self._fresh = dict.fromkeys(self.device_ids, 0)   # a clean read's ages and error bytes

    def torque_frame(self, on: bool) -> bytes:
        """The SYNC_WRITE that switches every servo's torque on or off (no reply comes back)."""
        return self._torque_frames[on]

    def calibrate(self, calibration: Calibration) -> None:
        """(Re)apply a calibration: offsets, IMU and FSR conversions."""
        self.calibration = calibration
        self.servos = ServoMap(self.joints, calibration.joint_offsets)
        self.cm730 = Cm730Decoder(calibration.imu)
        self.foot_decoders = (FootDecoder(calibration.fsr.left), FootDecoder(calibration.fsr.right))

    def decode(self, result: BulkResult) -> SensorFrame:
        """Fold one bulk-read result into the frame; stale devices keep their last values."""
        if result.answered == len(result.ids) and not result.worst:
            self._fold_clean(result)
        else:
            self._fold(result)
        frame = self.frame
        self.servos.decode(self._counts, frame.measured)  # a stale servo's count is its last one
        data = result.data
        k = self._cm730_slot
        cm730 = data[k]
        if cm730:
            frame.cm730 = self.cm730.decode(cm730)
        if self.feet:
            for foot, decoder in enumerate(self.foot_decoders):
                d = data[k + 1 + foot]
                if d:
                    frame.feet[foot] = decoder.decode(d)
        return frame

    def _fold_clean(self, result: BulkResult) -> None:
        """Ages, error bytes and servo counts of a read in which every device answered cleanly:
        a few C-level calls instead of a Python step per device."""
        frame = self.frame
        frame.age.update(self._fresh)
        frame.errors.update(self._fresh)
        frame.stale_mask = frame.oldest = frame.error_bits = 0
        # a clean read: every servo's entry is bytes
        self._counts[:] = self._positions.unpack(
            b"".join(result.data[:len(self._counts)]))  # type: ignore[arg-type]

    def _fold(self, result: BulkResult) -> None:
        """Ages, error bytes and servo counts of any read, device by device: one that gave no
        data ages by a cycle and keeps its last count."""
        frame = self.frame
        data = result.data
        errors = result.errors
        age = frame.age
        err = frame.errors
        counts = self._counts
        servos = len(counts)
        stale = oldest = bits = 0
        for k, device in enumerate(self.device_ids):
            code = err[device] = int(errors[k])
            bits |= code
            d = data[k]
            if d:
                age[device] = 0
                if k < servos:
                    counts[k] = d[0] | (d[1] << 8)
            else:
                a = age[device] = age[device] + 1
                oldest = max(oldest, a)
                if k < servos:
                    stale |= 1 << (device - 1)
        frame.stale_mask = stale
        frame.oldest = oldest
        frame.error_bits = bits

    def encode(self, angles: list[float]) -> tuple[bytes, int]:
        """The SYNC_WRITE frame of goals for joint-space `angles`, and how many joints it held
        at their last goal because the angle was not finite."""
        held = self.servos.encode(angles)
        return self.sync.encode(self.servos.goals), held
