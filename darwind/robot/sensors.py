"""Sensor blocks of a BULK_READ reply converted once into SI-ish units and small records.

Input is the data bytes of one device's status packet, which the bus layer hands over as they
arrived: the CM-730's block from a start address of the caller's choosing (the loop reads
``protocol.tables.cm730.SENSOR_BLOCK_START`` on), each foot's FSR block from address 26 (FSR1)
through 35 (FSR_Y). Register addresses come from ``protocol.tables`` by name; each block is
unpacked with one precomputed ``struct`` call.

IMU (docs/robot.md, IMU): 10-bit words, 512 = zero. The gyro scale is disputed between sources
(+/-500 or +/-1600 deg/s), so it is a calibration value (``imu.gyro_dps_per_count``), as is the
at-rest bias. Axes are the CM-730's register axes, not remapped: the framework uses gyro Y as the
forward/back (pitch) rate, gyro X as the right/left (roll) rate, and accelerometer Y falling low
as "fallen forward"; the board's physical orientation is UNCONFIRMED.

FSR (docs/robot.md, Foot boards): four cells in mN, and the board's own centre of pressure as
two bytes 0..254, 255 when it sees no load. Which corner each cell sits at, and which way the
board's X and Y point, are UNCONFIRMED; nothing here depends on the corner of a
cell, and the axis directions are calibration signs (NUbots' reading as the default). The
centre of pressure is reported in the foot frame, millimetres, x towards the toes and y towards
the robot's left, origin at the centre of the cell rectangle. The board's 0..254 is taken to
span the cell rectangle, whose half-sizes below are an assumption too (cells at the corners of
the 105 x 66 mm sole of the Webots model).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from darwind.robot.calibration import FootCalibration, ImuCalibration
from protocol.tables import ControlTable
from protocol.tables.cm730 import BUTTON_MODE, BUTTON_START, CM730
from protocol.tables.cm730 import SENSOR_BLOCK_START as CM730_BLOCK_START
from protocol.tables.fsr import FSR, NO_LOAD, SENSOR_BLOCK_START as FSR_BLOCK_START

FSR_HALF_SPAN_X_MM = 40.0  # toe-heel half distance between cell centres (assumed)
FSR_HALF_SPAN_Y_MM = 21.0  # left-right half distance (assumed)
FSR_CENTRE = (NO_LOAD - 1) / 2  # 127: the board's middle value

_CM730_FIELDS = ("button", "gyro_z", "gyro_y", "gyro_x", "accel_x", "accel_y", "accel_z",
                 "present_voltage")
_FSR_FIELDS = ("fsr1", "fsr2", "fsr3", "fsr4", "fsr_x", "fsr_y")
_FORMATS = {1: "B", 2: "H"}


def block_struct(table: ControlTable, names: tuple[str, ...], start: int
                 ) -> tuple[struct.Struct, int]:
    """A struct that unpacks `names` (in address order) and its offset in a block at `start`."""
    regs = [table[n] for n in names]
    if [r.address for r in regs] != sorted(r.address for r in regs):
        raise ValueError(f"{table.name}: give {names} in address order")
    if regs[0].address < start:
        raise ValueError(f"{table.name} block from {start} misses {regs[0].name} at "
                         f"{regs[0].address}")
    fmt, cursor = "<", regs[0].address
    for r in regs:
        fmt += "x" * (r.address - cursor) + _FORMATS[r.size]
        cursor = r.address + r.size
    return struct.Struct(fmt), regs[0].address - start


def block_length(table: ControlTable, names: tuple[str, ...], start: int) -> int:
    """How many bytes from `start` a block must hold to include every one of `names`."""
    last = table[names[-1]]
    return last.address + last.size - start


@dataclass(frozen=True, slots=True)
class ImuCounts:
    """Raw IMU words as the CM-730 reports them (calibration input)."""

    gyro_x: int
    gyro_y: int
    gyro_z: int
    accel_x: int
    accel_y: int
    accel_z: int


@dataclass(slots=True)  # not frozen: a frozen __init__ costs 2 us a cycle here
class Cm730Reading:
    """One CM-730 sample: bias-free gyro in deg/s, accelerometer in g, battery, buttons."""

    gyro_x_dps: float
    gyro_y_dps: float
    gyro_z_dps: float
    accel_x_g: float
    accel_y_g: float
    accel_z_g: float
    battery_v: float
    button_mode: bool
    button_start: bool


class Cm730Decoder:
    """Decodes the CM-730's sensor block (button through voltage) with one IMU calibration."""

    __slots__ = ("length", "_struct", "_offset", "_gbx", "_gby", "_gbz", "_gs",
                 "_azx", "_azy", "_azz", "_asx", "_asy", "_asz", "_volt")

    def __init__(self, imu: ImuCalibration, start: int = CM730_BLOCK_START) -> None:
        self._struct, self._offset = block_struct(CM730, _CM730_FIELDS, start)
        self.length = block_length(CM730, _CM730_FIELDS, start)
        g = imu.gyro_bias_counts
        self._gbx, self._gby, self._gbz, self._gs = g.x, g.y, g.z, imu.gyro_dps_per_count
        z, k = imu.accel_zero_counts, imu.accel_gain
        self._azx, self._azy, self._azz = z.x, z.y, z.z
        self._asx = k.x * CM730["accel_x"].scale
        self._asy = k.y * CM730["accel_y"].scale
        self._asz = k.z * CM730["accel_z"].scale
        self._volt = CM730["present_voltage"].scale

    def counts(self, data: bytes | bytearray | memoryview) -> ImuCounts:
        """The raw IMU words of one block."""
        _, gz, gy, gx, ax, ay, az, _ = self._unpack(data)
        return ImuCounts(gx, gy, gz, ax, ay, az)

    def accel_g(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """Accelerometer counts (raw or averaged) in g, as `decode` converts them."""
        return (x - self._azx) * self._asx, (y - self._azy) * self._asy, (z - self._azz) * self._asz

    def decode(self, data: bytes | bytearray | memoryview) -> Cm730Reading:
        """One block into physical units."""
        button, gz, gy, gx, ax, ay, az, volt = self._unpack(data)
        gs = self._gs
        return Cm730Reading(
            (gx - self._gbx) * gs, (gy - self._gby) * gs, (gz - self._gbz) * gs,
            (ax - self._azx) * self._asx, (ay - self._azy) * self._asy,
            (az - self._azz) * self._asz,
            volt * self._volt, bool(button & BUTTON_MODE), bool(button & BUTTON_START))

    def _unpack(self, data: bytes | bytearray | memoryview) -> tuple[int, ...]:
        if len(data) < self.length:
            raise ValueError(f"CM-730 sensor block is {len(data)} bytes, needs {self.length}")
        return self._struct.unpack_from(data, self._offset)


@dataclass(slots=True)  # not frozen, for the same reason
class FootLoad:
    """One foot: per-cell and total load in newtons, centre of pressure in mm (None: no load)."""

    cells_n: tuple[float, float, float, float]  # FSR1..FSR4, zero removed, never negative
    total_n: float
    cop_x_mm: float | None  # + towards the toes
    cop_y_mm: float | None  # + towards the robot's left


class FootDecoder:
    """Decodes one FSR board's block (FSR1 at 26 .. FSR_Y at 35) with that foot's calibration."""

    __slots__ = ("length", "_struct", "_offset", "_zero", "_n", "_kx", "_ky")

    def __init__(self, foot: FootCalibration, start: int = FSR_BLOCK_START) -> None:
        self._struct, self._offset = block_struct(FSR, _FSR_FIELDS, start)
        self.length = block_length(FSR, _FSR_FIELDS, start)
        self._zero = foot.zero_n
        self._n = FSR["fsr1"].scale  # N per raw unit (mN)
        self._kx = foot.cop_x_sign * FSR_HALF_SPAN_X_MM / FSR_CENTRE
        self._ky = foot.cop_y_sign * FSR_HALF_SPAN_Y_MM / FSR_CENTRE

    def cells(self, data: bytes | bytearray | memoryview) -> tuple[int, int, int, int]:
        """The raw cell readings (mN) of one block, no zero removed (calibration input)."""
        c1, c2, c3, c4 = self._unpack(data)[:4]
        return c1, c2, c3, c4

    def decode(self, data: bytes | bytearray | memoryview) -> FootLoad:
        """One block into newtons and millimetres."""
        f1, f2, f3, f4, x, y = self._unpack(data)
        n, (z1, z2, z3, z4) = self._n, self._zero
        c1 = f1 * n - z1
        c2 = f2 * n - z2
        c3 = f3 * n - z3
        c4 = f4 * n - z4
        c1 = c1 if c1 > 0.0 else 0.0
        c2 = c2 if c2 > 0.0 else 0.0
        c3 = c3 if c3 > 0.0 else 0.0
        c4 = c4 if c4 > 0.0 else 0.0
        return FootLoad(
            (c1, c2, c3, c4), c1 + c2 + c3 + c4,
            None if x == NO_LOAD else (x - FSR_CENTRE) * self._kx,
            None if y == NO_LOAD else (y - FSR_CENTRE) * self._ky)

    def _unpack(self, data: bytes | bytearray | memoryview) -> tuple[int, ...]:
        if len(data) < self.length:
            raise ValueError(f"FSR sensor block is {len(data)} bytes, needs {self.length}")
        return self._struct.unpack_from(data, self._offset)
