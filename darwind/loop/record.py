"""Telemetry packing: one cycle's facts written in place into the reused flat record (the slots
of darwind.telemetry.record, found once at import), then packed into the ring.

Every cycle runs this, so it allocates nothing of its own: values go into the one list, and
what is not there this cycle keeps a fixed value (zeros and NaN before a foot's first reading).
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

from darwind.telemetry.record import SLOTS, blank_values
from darwind.telemetry.ring import TelemetryRing
from darwind.ticker import Ticker

(_T, _CYCLE, _MODE, _WALKING, _STALE, _FSR, _LOAD, _COP, _GYRO_X, _ACCEL_X, _VOLTAGE, _EVENTS,
 _FAULTS, _LATENESS, _OVERRUNS, _CPU, _COMPASS, _TURN) = (SLOTS[name].start for name in (
    "t", "cycle", "mode", "walking", "stale", "fsr", "load", "cop", "gyro", "accel", "voltage",
    "events", "faults", "lateness_us", "overruns", "cpu_us", "compass", "turn"))
_FEET, _MARGIN = SLOTS["feet"].start, SLOTS["margin_us"].start
_MOTION, _MOTION_POSE = SLOTS["motion"].start, SLOTS["motion_pose"].start
_BUTTONS, _BUTTON_EVENT, _BUTTON_EVENTS, _LEDS = (SLOTS[name].start for name in (
    "buttons", "button_event", "button_events", "leds"))
_ENGINE, _LATERAL, _GAIT_CPU = (SLOTS[name].start for name in ("engine", "lateral", "gait_us"))
_PHASE, _TARGET, _MEASURED, _HEAD = (SLOTS[name] for name in ("phase", "target", "measured",
                                                              "head"))
_NO_CELLS = (0.0, 0.0, 0.0, 0.0)
NO_MOTION = (0, 0)   # telemetry's (motion, motion_pose) when none plays


class RecordWriter:
    """Writes the loop's telemetry records into `ring`, one a cycle."""

    __slots__ = ("ring", "dt", "values")

    def __init__(self, ring: TelemetryRing, dt: float) -> None:
        self.ring = ring
        self.dt = dt
        self.values = blank_values()

    def write(self, frame: Any, ticker: Ticker | None, mode: int, gait: Any, regulation: bool,
              targets: list[float], ids: tuple[int, ...], feet_read: bool, faults: int,
              events: int, engine: int, gait_cpu_s: float, head: Sequence[float],
              motion: tuple[int, int], buttons: Any, leds: Any, cpu0: float) -> None:
        """One record: `frame` (the sensor frame), `ticker` (None outside `Loop.run`: time,
        cycle and timing stay 0), the mode's code, the gait engine in use (walking, phases,
        its walk command) and whether phase regulation is on, the targets by the body's `ids`,
        the foot boards read or not, the fault and event bits, the engine's code and the CPU
        time of its step, the head target, (motion, pose), the buttons and LEDs; the cycle's
        CPU time is counted from `cpu0` (time.thread_time at its start)."""
        v = self.values
        if ticker is not None:
            v[_T] = ticker.deadline - ticker.start
            v[_CYCLE] = ticker.cycle
            v[_LATENESS] = ticker.lateness * 1e6
            v[_OVERRUNS] = ticker.overruns
        v[_MODE] = mode
        v[_WALKING] = 1 if gait.walking or not gait.stopped else 0
        v[_PHASE] = gait.phases
        v[_TARGET] = pad20(targets, ids)
        v[_MEASURED] = pad20(frame.measured, ids)
        v[_STALE] = frame.stale_mask
        for k, foot in enumerate(frame.feet):   # zeros and NaN before a foot's first reading
            cells, cop = _FSR + 4 * k, _COP + 2 * k
            if foot is None:
                v[cells:cells + 4] = _NO_CELLS
                v[_LOAD + k] = 0.0
                v[cop] = v[cop + 1] = math.nan
            else:
                v[cells:cells + 4] = foot.cells_n
                v[_LOAD + k] = foot.total_n
                x, y = foot.cop_x_mm, foot.cop_y_mm
                v[cop] = math.nan if x is None else x
                v[cop + 1] = math.nan if y is None else y
        imu = frame.cm730
        if imu is not None:
            v[_GYRO_X] = imu.gyro_x_dps
            v[_GYRO_X + 1] = imu.gyro_y_dps
            v[_GYRO_X + 2] = imu.gyro_z_dps
            v[_ACCEL_X] = imu.accel_x_g
            v[_ACCEL_X + 1] = imu.accel_y_g
            v[_ACCEL_X + 2] = imu.accel_z_g
            v[_VOLTAGE] = imu.battery_v
        v[_EVENTS] = events
        v[_FEET] = feet_read | (2 if regulation else 0)
        v[_FAULTS] = faults
        v[_COMPASS], v[_TURN], v[_LATERAL] = gait.walk_command()
        v[_ENGINE] = engine
        v[_GAIT_CPU] = gait_cpu_s * 1e6
        v[_HEAD] = head
        v[_MOTION], v[_MOTION_POSE] = motion
        v[_BUTTONS] = buttons.held
        v[_BUTTON_EVENT] = buttons.last
        v[_BUTTON_EVENTS] = buttons.count
        v[_LEDS] = leds.panel
        v[_LEDS + 1] = leds.head
        v[_LEDS + 2] = leds.eye
        v[_CPU] = (time.thread_time() - cpu0) * 1e6
        if ticker is not None:   # what is left of the period once the cycle's work is done
            v[_MARGIN] = (ticker.deadline + self.dt - time.monotonic()) * 1e6
        self.ring.push(v)


def pad20(values: list[float], ids: tuple[int, ...]) -> list[float]:
    """Joint values by the body's IDs as the record's 20 slots, NaN for a joint not there (the
    values themselves when the body has all 20)."""
    if len(ids) == 20:
        return values
    out = [math.nan] * 20
    for v, i in zip(values, ids):
        out[i - 1] = v
    return out
