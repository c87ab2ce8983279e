"""The body as the loop sees it: what one cycle reads and writes, in joint-space units.

`BodyIO` owns the per-cycle BULK_READ (present position of every servo in use, the CM-730's
sensor block, both FSR boards) and the per-cycle SYNC_WRITE of goal positions. `decode` turns a
bulk-read result into a `SensorFrame`: measured angles with offsets removed, IMU, battery,
buttons and foot loads. A device that did not answer keeps its last value, and its age in cycles
says how stale it is; the loop decides when stale means a fault.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from darwind.bus.bulk import BulkRead, BulkResult
from darwind.robot.calibration import Calibration
from darwind.robot.convert import ServoMap
from darwind.robot.joints import JOINTS, Joint
from darwind.robot.sensors import Cm730Decoder, Cm730Reading, FootDecoder, FootLoad
from protocol.instructions import SyncWriteEncoder
from protocol.tables import cm730, fsr
from protocol.tables.mx28 import MX28

POSITION = MX28["present_position"]
GOAL = MX28["goal_position"]
FOOT_IDS = (fsr.LEFT_ID, fsr.RIGHT_ID)   # feet are ordered left, right everywhere in darwind


@dataclass(slots=True)
class SensorFrame:
    """What the body reported, converted once; updated in place every cycle."""

    measured: list[float]              # joint-space deg per servo in use (BodyIO.joints order)
    cm730: Cm730Reading | None = None  # None until the CM-730 first answers
    feet: list[FootLoad | None] = field(default_factory=lambda: [None, None])  # L, R
    age: dict[int, int] = field(default_factory=dict)   # device ID -> cycles since last data
    errors: dict[int, int] = field(default_factory=dict)  # device ID -> error byte this cycle
    stale_mask: int = 0                # bit (id - 1) set: servo `id` gave no data this cycle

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
        self.feet = feet
        entries = [(j.id, POSITION.address, POSITION.size) for j in joints]
        entries.append((cm730.ID, cm730.SENSOR_BLOCK_START, cm730.SENSOR_BLOCK_LENGTH))
        if feet:
            entries += [(i, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH) for i in FOOT_IDS]
        self.request = BulkRead(entries)
        self.device_ids = self.request.ids
        self.sync = SyncWriteEncoder(GOAL.address, self.ids)
        self.calibrate(calibration)
        self.frame = SensorFrame(measured=[0.0] * len(joints),
                                 age=dict.fromkeys(self.device_ids, 0),
                                 errors=dict.fromkeys(self.device_ids, 0))
        self._counts = [0] * len(joints)
        self._servo_slots = tuple(range(len(joints)))

    def calibrate(self, calibration: Calibration) -> None:
        """(Re)apply a calibration: offsets, IMU and FSR conversions."""
        self.calibration = calibration
        self.servos = ServoMap(self.joints, calibration.joint_offsets)
        self.cm730 = Cm730Decoder(calibration.imu)
        self.foot_decoders = (FootDecoder(calibration.fsr.left), FootDecoder(calibration.fsr.right))

    def decode(self, result: BulkResult) -> SensorFrame:
        """Fold one bulk-read result into the frame; stale devices keep their last values."""
        frame = self.frame
        data = result.data
        errors = result.errors
        age = frame.age
        err = frame.errors
        counts = self._counts
        ids = self.device_ids
        stale = 0
        for k in self._servo_slots:
            d = data[k]
            device = ids[k]
            err[device] = int(errors[k])
            if d:
                counts[k] = d[0] | (d[1] << 8)
                age[device] = 0
            else:
                age[device] += 1
                stale |= 1 << (device - 1)
        frame.stale_mask = stale
        self.servos.decode(counts, frame.measured)  # a stale servo's count is its last one
        k = len(self.joints)
        d = data[k]
        err[cm730.ID] = int(errors[k])
        if d:
            frame.cm730 = self.cm730.decode(d)
            age[cm730.ID] = 0
        else:
            age[cm730.ID] += 1
        if self.feet:
            for foot in (0, 1):
                k += 1
                d = data[k]
                device = FOOT_IDS[foot]
                err[device] = int(errors[k])
                if d:
                    frame.feet[foot] = self.foot_decoders[foot].decode(d)
                    age[device] = 0
                else:
                    age[device] += 1
        return frame

    def encode(self, angles: list[float]) -> tuple[bytes, int]:
        """The SYNC_WRITE frame of goals for joint-space `angles`, and how many joints it held
        at their last goal because the angle was not finite."""
        held = self.servos.encode(angles)
        return self.sync.encode(self.servos.goals), held
