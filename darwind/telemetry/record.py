"""The per-cycle telemetry record: one field list gives both the struct layout the loop packs
and the numpy dtype every reader uses, so the two cannot drift.

Layout (little-endian, packed, no padding). Joint arrays are in servo ID order 1..20; angles
are joint-space degrees (darwind.robot.joints); feet are ordered left, right.

    t              f8   seconds since the loop started (monotonic)
    cycle          u4   cycle number
    mode           u1   behaviour mode (see MODES)
    walking        u1   1 while the gait engine walks (including its start and stop)
    phase          f4[2]     the engine's phase per leg (L, R), radians in [-pi, pi)
    target         f4[20]    goal written this cycle
    measured       f4[20]    present position (last good value when stale)
    stale          u4        bit n-1 set: servo n did not answer this cycle
    fsr            f4[8]     foot cells in newtons, L1..L4, R1..R4
    load           f4[2]     total load per foot, N
    cop            f4[4]     centre of pressure per foot (Lx, Ly, Rx, Ry), mm; NaN unloaded
    gyro           f4[3]     deg/s, bias removed (x, y, z)
    accel          f4[3]     g (x, y, z)
    voltage        f4        battery, V
    events         u2        phase-regulation triggers this cycle (EVENT_BITS)
    faults         u4        active faults (FAULT_BITS)
    lateness_us    f4        wake-up time minus deadline
    overruns       u4        cycles so far that found their deadline already passed
    cpu_us         f4        CPU time of this cycle, excluding waiting on the wire
    compass        f4        commanded A_compass (deg)
    turn           f4        commanded A_turn (deg)
    head           f4[2]     head pan, tilt target (deg)
    feet           u1        bit 0: the foot boards are read; bit 1: phase regulation is on
    margin_us      f4        from the end of this cycle's work (the sync write sent, this record
                             made) to the next cycle's deadline: the period minus lateness, the
                             wait on the wire and the work; below 0 the next cycle starts late
    buttons        u1        the CM-730's buttons, debounced: bit 0 MODE, bit 1 START held
    button_event   u1        the latest button event, by code (darwind.behaviour.buttons.EVENTS:
                             0 none yet, 1 MODE, 2 START, 3 START held long); it stays until the
                             next one, so a subscriber at any rate sees it
    button_events  u4        button events so far (a subscriber sees one it missed)
    leds           u2[3]     what the CM-730's LEDs were set to: panel (address 25), head and
                             eye colours (26, 28; 15-bit, darwind.behaviour.leds)
    motion         u2        the motion playing: 1 + its place in motion.list's (name) order,
                             0 none
    motion_pose    u2        its pose (the ROBOTIS step), from 1; 0 none
    engine         u1        the gait engine that ran: its index in darwind.gait.ENGINES
                             (0 the CPG, 1 the ZMP walker)
    lateral        f4        commanded sideways speed (m/s; the CPG's is always 0)
    gait_us        f4        CPU time of this cycle's gait engine step (0 when none ran)

compass and turn are the walk command both engines take (darwind.gait): the CPG's A_compass
and A_turn; the ZMP walker's vx and vyaw in those degrees.
"""

from __future__ import annotations

import struct

import numpy as np

from darwind.cpg.core import MECHANISMS as CPG_MECHANISMS
from darwind.modes import MODE_NAMES

N_SERVOS = 20

FIELDS: tuple[tuple[str, str, int], ...] = (
    ("t", "f8", 1),
    ("cycle", "u4", 1),
    ("mode", "u1", 1),
    ("walking", "u1", 1),
    ("phase", "f4", 2),
    ("target", "f4", N_SERVOS),
    ("measured", "f4", N_SERVOS),
    ("stale", "u4", 1),
    ("fsr", "f4", 8),
    ("load", "f4", 2),
    ("cop", "f4", 4),
    ("gyro", "f4", 3),
    ("accel", "f4", 3),
    ("voltage", "f4", 1),
    ("events", "u2", 1),
    ("faults", "u4", 1),
    ("lateness_us", "f4", 1),
    ("overruns", "u4", 1),
    ("cpu_us", "f4", 1),
    ("compass", "f4", 1),
    ("turn", "f4", 1),
    ("head", "f4", 2),
    ("feet", "u1", 1),
    ("margin_us", "f4", 1),
    ("buttons", "u1", 1),
    ("button_event", "u1", 1),
    ("button_events", "u4", 1),
    ("leds", "u2", 3),
    ("motion", "u2", 1),
    ("motion_pose", "u2", 1),
    ("engine", "u1", 1),
    ("lateral", "f4", 1),
    ("gait_us", "f4", 1),
)

MODES = MODE_NAMES   # a mode's code is its place (darwind.modes)

# Phase-regulation events: bit = 2 * mechanism + leg (leg 0 = left, 1 = right), mechanisms as
# darwind.cpg.core names them: a_adv early touchdown, a_del late touchdown, b_adv early unload,
# b_del late unload.
MECHANISMS: tuple[str, ...] = tuple(CPG_MECHANISMS)
EVENT_BITS = {f"{m}_{leg}": 1 << (2 * i + j)
              for i, m in enumerate(MECHANISMS) for j, leg in enumerate("LR")}

FAULT_BITS = {
    "fall": 1 << 0,
    "stale_device": 1 << 1,
    "servo_error": 1 << 2,
    "port_lost": 1 << 3,
    "overrun": 1 << 4,
    "camera_lost": 1 << 5,
    "ball_lost": 1 << 6,
    "estop": 1 << 7,
    "low_voltage": 1 << 8,
    "battery_cutoff": 1 << 9,
}

_STRUCT_CODES = {"f8": "d", "f4": "f", "u4": "I", "u2": "H", "u1": "B"}

DTYPE = np.dtype([(name, "<" + kind) if count == 1 else (name, "<" + kind, (count,))
                  for name, kind, count in FIELDS])
STRUCT = struct.Struct("<" + "".join(f"{count}{_STRUCT_CODES[kind]}" for _, kind, count in FIELDS))
assert STRUCT.size == DTYPE.itemsize, "struct layout and numpy dtype disagree"

# Where each field starts in the flat tuple STRUCT packs, for builders and readers.
SLOTS: dict[str, slice] = {}
_k = 0
for _name, _kind, _count in FIELDS:
    SLOTS[_name] = slice(_k, _k + _count)
    _k += _count
N_VALUES = _k


def blank_values() -> list[float | int]:
    """A flat record (STRUCT order) of zeros, 0 for the integer fields and 0.0 for the others:
    the list the loop fills in place each cycle."""
    return [0.0 if kind.startswith("f") else 0 for _, kind, count in FIELDS for _ in range(count)]


def names_of(bits: int, table: dict[str, int]) -> list[str]:
    """Names of the bits set in `bits` according to `table` (EVENT_BITS or FAULT_BITS)."""
    return [name for name, bit in table.items() if bits & bit]
