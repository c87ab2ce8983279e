"""Which foot carries the robot's weight: a kinematic model driven by the leg joints' angles.

No dynamics (that is the physics-backed robot, darwind.sim.physics): the trunk stays level
sideways and pitches just enough to keep the soles flat on average: its forward lean is the mean
of the two soles' toe-up pitch relative to the pelvis (5 deg with the offsets -25/40/20). Per
leg, from its joint-space angles (darwind.cpg.conventions):

- sagittal: thigh and calf (93 mm each) swing from the hip pitch and knee (and the lean), giving
  the ankle's reach below the hip and its fore/aft offset;
- frontal: the leg leans outward by the mean of what the hip roll implies with a level trunk and
  what the ankle roll implies with a flat foot, (hip_roll - ankle_roll) / 2, which is just the hip
  roll when ankle_roll = -hip_roll (sole parallel, as the balancing primitive keeps it);
- the sole is 33.5 mm below the ankle; hips 74 mm apart (framework Kinematics.cpp; the
  Webots DARwIn-OP model agrees).

Weight (2.9 kg x 9.81) is shared by a lever rule: the centre of mass (upper body on the midline,
UPPER_BODY_COM_MM above the hips and leaning with the trunk, each leg's 0.63 kg half-way down
that leg) between the two soles' lateral positions sets each
foot's share, so rolling both legs moves the weight over one foot. A leg shorter than the other
(hip/knee flexion) loses contact linearly over CONTACT_SPAN_MM: lifted that far, it carries
nothing. Within a foot, the centre of pressure follows the centre of mass fore/aft; laterally it
moves under the centre of mass as the foot takes the whole weight; a sole tilted by EDGE_TILT_DEG
(roll: hip_roll + ankle_roll != 0; pitch: differing from the other sole's) stands on one edge.

The FSR board's four cells sit at the sole's corners (an estimate: +/-40 mm fore/aft,
+/-21 mm across, no published coordinates) and share the foot's force bilinearly so their centre of
pressure is the model's. Hip yaw is ignored (it turns the foot, it does not move weight).

The simulated FSR board itself (`board_reading`) is defined here once, for this kinematic model and
for the physics body (darwind.sim.physics.body) alike. Cell order and the X/Y directions on the real
boards are UNCONFIRMED (the e-Manual shows only a diagram); the simulator's choice: cells, on both
feet, in the foot's frame FSR1 front-left, FSR2 front-right, FSR3 rear-right, FSR4 rear-left
(CELL_CORNERS); FSR_X and FSR_Y grow as BOARD_AXES says, which is calibration/default.yaml's
cop_x_sign / cop_y_sign (NUbots' reading: right board X toward the toes and Y toward the right, left
board both the other way), so the daemon with its default calibration decodes the true side of the
load (tests/sim/test_sim_sensors.py checks the two agree). 127 = centre, computed from the cells as
the board would, 255 when no cell reads.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Mapping

from darwind.robot.joints import LEFT, RIGHT
from protocol.tables import fsr as fsr_table

THIGH_MM = 93.0
CALF_MM = 93.0
ANKLE_TO_SOLE_MM = 33.5
HIP_OFFSET_MM = 37.0          # each hip from the midline (74 mm apart)
UPPER_BODY_COM_MM = 122.2     # hips below the torso origin (WB-P), taken as the upper body's CoM
ROBOT_MASS_KG = 2.9
LEG_MASS_KG = 0.6301          # one leg: the Webots model's link masses summed
GRAVITY = 9.81
PAD_X_MM = 40.0
PAD_Y_MM = 21.0
CONTACT_SPAN_MM = 5.0         # choice: sole, FSR and servo compliance taken up over this lift
EDGE_TILT_DEG = 5.0           # choice: a sole tilted this far stands on one edge
MIN_CELL_MN = 493             # the smallest force a cell measures (EM-OP: 0.493 N)
CENTRE_BYTE = 127
MAX_BYTE = 254

# (fore/aft sign, lateral sign) of FSR1..FSR4 in the foot's frame (x toes, y left).
CELL_CORNERS: tuple[tuple[int, int], ...] = ((1, 1), (1, -1), (-1, -1), (-1, 1))
# Which way each board's FSR_X and FSR_Y grow, as (forward sign, left sign) of +X and +Y.
BOARD_AXES: dict[str, tuple[int, int]] = {RIGHT: (1, -1), LEFT: (-1, 1)}
_OUTWARD = {RIGHT: -1.0, LEFT: 1.0}  # the +y sense of "away from the midline"


@dataclass(frozen=True, slots=True)
class LegPose:
    """A sole's place relative to the pelvis centre (x forward, y left, mm) and its tilts."""

    side: str
    height: float      # hip line to sole, vertical
    x: float
    y: float
    roll_deg: float    # hip_roll + ankle_roll: > 0 lifts the sole's outer edge
    pitch_deg: float   # ankle_pitch - (hip_pitch + knee): > 0 lifts the toes


@dataclass(frozen=True, slots=True)
class FootLoad:
    """The force on one foot (N) and its centre of pressure in the foot's frame (mm)."""

    force: float
    cop_x: float
    cop_y: float


@dataclass(frozen=True, slots=True)
class FSRReading:
    """What a foot's FSR board shows: FSR1..FSR4 in mN and the centre-of-pressure bytes."""

    cells: tuple[int, int, int, int]
    x: int
    y: int


def sole_pitch(angles: Mapping[str, float]) -> float:
    """The sole's toe-up pitch relative to the pelvis, degrees."""
    return angles["ankle_pitch"] - (angles["hip_pitch"] + angles["knee"])


def leg_pose(side: str, angles: Mapping[str, float], lean_deg: float = 0.0) -> LegPose:
    """The sole's place for one leg's joint-space angles (degrees), the trunk leaning forward."""
    thigh = math.radians(-angles["hip_pitch"] - lean_deg)   # from vertical, forward positive
    calf = thigh - math.radians(angles["knee"])
    reach = THIGH_MM * math.cos(thigh) + CALF_MM * math.cos(calf)
    forward = THIGH_MM * math.sin(thigh) + CALF_MM * math.sin(calf)
    tilt = math.radians((angles["hip_roll"] - angles["ankle_roll"]) / 2.0)
    outward = _OUTWARD[side]
    return LegPose(
        side=side,
        height=reach * math.cos(tilt) + ANKLE_TO_SOLE_MM,
        x=forward,
        y=outward * (HIP_OFFSET_MM + reach * math.sin(tilt)),
        roll_deg=angles["hip_roll"] + angles["ankle_roll"],
        pitch_deg=sole_pitch(angles) - lean_deg,
    )


def _clamp(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def foot_loads(right: Mapping[str, float], left: Mapping[str, float],
               weight: float = ROBOT_MASS_KG * GRAVITY) -> dict[str, FootLoad]:
    """Each foot's force and centre of pressure for the two legs' joint-space angles."""
    lean = (sole_pitch(right) + sole_pitch(left)) / 2.0
    right_pose, left_pose = leg_pose(RIGHT, right, lean), leg_pose(LEFT, left, lean)
    body = ROBOT_MASS_KG - 2 * LEG_MASS_KG
    legs = (right_pose, left_pose)
    com_y = sum(LEG_MASS_KG * (_OUTWARD[p.side] * HIP_OFFSET_MM + p.y) / 2 for p in legs)
    com_y /= ROBOT_MASS_KG
    com_x = (body * UPPER_BODY_COM_MM * math.sin(math.radians(lean))
             + sum(LEG_MASS_KG * p.x / 2 for p in legs)) / ROBOT_MASS_KG
    top = max(p.height for p in legs)
    contact = [_clamp(1.0 - (top - p.height) / CONTACT_SPAN_MM, 0.0, 1.0) for p in legs]
    span = left_pose.y - right_pose.y
    lever_left = _clamp((com_y - right_pose.y) / span, 0.0, 1.0) if span > 1e-6 else 0.5
    raw = [(1.0 - lever_left) * contact[0], lever_left * contact[1]]
    if sum(raw) < 1e-9:          # the centre of mass is over a lifted foot: it would fall
        raw = contact
    total = sum(raw)
    loads: dict[str, FootLoad] = {}
    for pose, r in zip(legs, raw):
        share = r / total
        alone = max(0.0, 2.0 * share - 1.0)   # 0 in even double support, 1 in single support
        edge_y = -_OUTWARD[pose.side] * PAD_Y_MM * _clamp(pose.roll_deg / EDGE_TILT_DEG, -1, 1)
        edge_x = -PAD_X_MM * _clamp(pose.pitch_deg / EDGE_TILT_DEG, -1.0, 1.0)
        loads[pose.side] = FootLoad(
            force=weight * share,
            cop_x=_clamp(com_x - pose.x + edge_x, -PAD_X_MM, PAD_X_MM),
            cop_y=_clamp((com_y - pose.y) * alone + edge_y, -PAD_Y_MM, PAD_Y_MM),
        )
    return loads


def board_reading(side: str, cells: tuple[int, int, int, int]) -> FSRReading:
    """The board's registers for its four cells (mN): the centre of pressure as the board computes
    it, 127 + 127 * (F_plus - F_minus) / F along each of its axes (BOARD_AXES), 255 unloaded."""
    total = sum(cells)
    if not total:
        return FSRReading(cells, fsr_table.NO_LOAD, fsr_table.NO_LOAD)
    x_fwd, y_left = BOARD_AXES[side]
    plus_x = sum(c for c, (fwd, _) in zip(cells, CELL_CORNERS) if fwd == x_fwd)
    plus_y = sum(c for c, (_, left) in zip(cells, CELL_CORNERS) if left == y_left)

    def byte(plus: int) -> int:
        return round(_clamp(CENTRE_BYTE + CENTRE_BYTE * (2 * plus - total) / total, 0, MAX_BYTE))

    return FSRReading(cells, byte(plus_x), byte(plus_y))


def fsr_reading(side: str, load: FootLoad, noise_mn: float, rng: random.Random) -> FSRReading:
    """The board's registers for a foot load: cells with noise, and the centre of pressure."""
    fx = load.cop_x / PAD_X_MM
    fy = load.cop_y / PAD_Y_MM
    limit = fsr_table.FSR["fsr1"].limit
    cells = []
    for sx, sy in CELL_CORNERS:
        mn = load.force * 1000.0 * (1 + sx * fx) * (1 + sy * fy) / 4.0 + rng.gauss(0.0, noise_mn)
        cells.append(0 if mn < MIN_CELL_MN else min(round(mn), limit))
    return board_reading(side, (cells[0], cells[1], cells[2], cells[3]))
