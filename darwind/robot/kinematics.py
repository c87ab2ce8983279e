"""Leg kinematics of the DARwIn-OP: the sole's pose from the six leg joints and back, analytically.

Frames (metres, degrees): the torso frame of darwind.robot.facts (x forward, y to the
robot's left, z up, origin on the centre line 5 mm in front of the hip axes); a foot's pose is
its sole point, the point ``ANKLE_TO_SOLE_M`` below the ankle along the foot's own -z (on the
sole's plane, under the ankle axes), and the foot's orientation as roll, pitch, yaw with
``R = Rz(yaw) Ry(pitch) Rx(roll)``: with all three 0 the sole is parallel to the torso's x-y
plane, pointing forward. Joint angles are in the joint space of darwind.robot.joints, in the
order of darwind.cpg.conventions.JOINTS (hip yaw, hip roll, hip pitch, knee, ankle pitch,
ankle roll), with its signs: pitch axes point left on both legs (hip pitch + thigh back, knee
+ bend), ankle pitch is counted the other way (+ toes up), the rolls are mirrored (+ abducts the
hip, + lifts the sole's outer edge) and hip yaw is not (+ toes to the left on both legs).

The chain, hip to sole, for side sign s (+1 left, -1 right): the hip yaw, roll and pitch axes
meet at the hip point (facts.HIP_POINT, mirrored on the right); the knee is THIGH_M below the hip
along the thigh, the ankle CALF_M below the knee, and the ankle pitch and roll axes meet there::

    R_foot = Rz(yaw) Rx(s roll_h) Ry(pitch_h + knee - pitch_a) Rx(s roll_a)
    ankle  = hip + Rz(yaw) Rx(s roll_h) Ry(pitch_h) ((0, 0, -THIGH) + Ry(knee) (0, 0, -CALF))
    sole   = ankle + R_foot (0, 0, -ANKLE_TO_SOLE)

Inverse kinematics is closed form (the structure of the ROBOTIS framework's
``Kinematics::ComputeIK``, derived here in this joint space): the hip-to-ankle distance gives the
knee (law of cosines, knee >= 0), the hip seen from the foot gives the ankle roll and pitch, and
what is left of the foot's orientation is the hip's Rz Rx Ry, whose three angles are read off.
A pose that the leg cannot reach (hip to ankle farther than THIGH + CALF, or a hip roll at
+-90 deg where the decomposition is singular) raises ``Unreachable`` with the distance it would
need; joint limits are a separate question, answered by ``limit_violations``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from math import atan2, cos, sin, sqrt
from typing import Sequence

from darwind.cpg.conventions import JOINTS, SIDES
from darwind.robot.joints import leg_joint
from darwind.robot import facts

THIGH_M = facts.THIGH_M
CALF_M = facts.CALF_M
ANKLE_TO_SOLE_M = facts.ANKLE_TO_SOLE_M
HIP_X_M, HIP_Y_M, HIP_Z_M = facts.HIP_POINT      # the left hip; the right is (x, -y, z)
REACH_M = THIGH_M + CALF_M                        # farthest the ankle can be from the hip
_ROUNDING_M = 1e-9                                # a pose this close to full reach is at it
_SINGULAR_COS = 1e-6                              # |cos(hip roll)| below this: no unique yaw

Matrix = tuple[tuple[float, float, float], tuple[float, float, float],
               tuple[float, float, float]]


class Unreachable(ValueError):
    """A foot pose the leg cannot reach; the message says how far and what the leg allows."""


@dataclass(frozen=True, slots=True)
class FootPose:
    """Where a sole is relative to the torso: sole point (m) and orientation (deg, Z-Y-X)."""

    x: float
    y: float
    z: float
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0


def side_sign(side: str) -> float:
    """+1 for the left leg, -1 for the right ("L"/"R", as darwind.cpg.conventions.SIDES)."""
    if side not in SIDES:
        raise KeyError(f"no leg side {side!r}; sides: {', '.join(SIDES)}")
    return 1.0 if side == "L" else -1.0


def hip_point(side: str) -> tuple[float, float, float]:
    """Where a leg's hip yaw, roll and pitch axes meet, in the torso frame (m)."""
    return HIP_X_M, side_sign(side) * HIP_Y_M, HIP_Z_M


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> Matrix:
    """Rz(yaw) Ry(pitch) Rx(roll), angles in radians."""
    cr, sr, cp, sp, cy, sy = cos(roll), sin(roll), cos(pitch), sin(pitch), cos(yaw), sin(yaw)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def _rpy_of(r: Matrix) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in radians of a rotation written Rz(yaw) Ry(pitch) Rx(roll)."""
    return (atan2(r[2][1], r[2][2]), atan2(-r[2][0], sqrt(r[2][1] ** 2 + r[2][2] ** 2)),
            atan2(r[1][0], r[0][0]))


def leg_fk(side: str, angles_deg: Sequence[float]) -> FootPose:
    """The sole's pose in the torso frame for the six joint angles of one leg (JOINTS order)."""
    s = side_sign(side)
    if len(angles_deg) != len(JOINTS):
        raise ValueError(f"a leg has {len(JOINTS)} joints ({', '.join(JOINTS)}), "
                         f"got {len(angles_deg)} angles")
    yaw, roll_h, pitch_h, knee, pitch_a, roll_a = (math.radians(a) for a in angles_deg)
    roll_h *= s
    roll_a *= s
    # hip: Rz(yaw) Rx(roll_h) Ry(pitch_h); the leg in the thigh frame: knee and ankle offsets
    cy, sy, cr, sr = cos(yaw), sin(yaw), cos(roll_h), sin(roll_h)
    zr = (( cy, -sy * cr, sy * sr),
          ( sy, cy * cr, -cy * sr),
          (0.0, sr, cr))
    cp, sp = cos(pitch_h), sin(pitch_h)
    hip = ((zr[0][0] * cp - zr[0][2] * sp, zr[0][1], zr[0][0] * sp + zr[0][2] * cp),
           (zr[1][0] * cp - zr[1][2] * sp, zr[1][1], zr[1][0] * sp + zr[1][2] * cp),
           (zr[2][0] * cp - zr[2][2] * sp, zr[2][1], zr[2][0] * sp + zr[2][2] * cp))
    # ankle relative to the hip, in the thigh frame: (0,0,-T) + Ry(knee) (0,0,-C)
    lx, lz = -CALF_M * sin(knee), -THIGH_M - CALF_M * cos(knee)
    hx, hy, hz = hip_point(side)
    ax = hx + hip[0][0] * lx + hip[0][2] * lz
    ay = hy + hip[1][0] * lx + hip[1][2] * lz
    az = hz + hip[2][0] * lx + hip[2][2] * lz
    # foot: zr Ry(pitch_h + knee - pitch_a) Rx(roll_a)
    p = pitch_h + knee - pitch_a
    cq, sq, ca, sa = cos(p), sin(p), cos(roll_a), sin(roll_a)
    ry_rx = ((cq, sq * sa, sq * ca), (0.0, ca, -sa), (-sq, cq * sa, cq * ca))
    foot = tuple(tuple(sum(zr[i][k] * ry_rx[k][j] for k in range(3)) for j in range(3))
                 for i in range(3))
    px = ax - foot[0][2] * ANKLE_TO_SOLE_M
    py = ay - foot[1][2] * ANKLE_TO_SOLE_M
    pz = az - foot[2][2] * ANKLE_TO_SOLE_M
    roll, pitch, yaw_f = _rpy_of(foot)  # type: ignore[arg-type]
    return FootPose(px, py, pz, math.degrees(roll), math.degrees(pitch), math.degrees(yaw_f))


def leg_ik(side: str, pose: FootPose) -> tuple[float, float, float, float, float, float]:
    """The six joint angles (deg, JOINTS order) that put this leg's sole at `pose`.

    Raises Unreachable when the ankle would be farther from the hip than the thigh and calf
    reach, when the pose is not finite, or when the hip roll would be +-90 deg. The answer has
    the knee bent forward (knee >= 0); joint limits are not checked here (limit_violations).
    """
    values = (pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw)
    if not all(math.isfinite(v) for v in values):
        raise Unreachable(f"{side} foot pose {pose} is not finite")
    r = _rpy_matrix(math.radians(pose.roll), math.radians(pose.pitch), math.radians(pose.yaw))
    return solve_leg(side, pose.x, pose.y, pose.z, r, pose)


Angles = tuple[float, float, float, float, float, float]


def solve_leg(side: str, x: float, y: float, z: float, r: Matrix, pose: object = None) -> Angles:
    """leg_ik for a sole point (m, torso frame) and the foot's rotation matrix r (rows), for
    callers that hold the rotation already; `pose` is what an error message names (default
    the point)."""
    return _solve(side, x, y, z, r, pose, False)[0]


def reach_leg(side: str, x: float, y: float, z: float, r: Matrix) -> tuple[Angles, bool]:
    """solve_leg, except that a sole beyond the leg's reach is not refused: the leg straightens
    towards it (the ankle on the hip-ankle line at full reach, the foot's orientation kept), and
    the second value says it did. What a walker sends when a planned foot is a little too far:
    the nearest posture, continuous with the ones before it. Still raises Unreachable for a
    pose not finite, folded back or at a 90 deg hip roll."""
    return _solve(side, x, y, z, r, None, True)


def _solve(side: str, x: float, y: float, z: float, r: Matrix, pose: object,
           stretch: bool) -> tuple[Angles, bool]:
    s = side_sign(side)
    if pose is None:
        pose = (x, y, z)
    # the ankle point, and the hip seen from the ankle in the foot frame: d = R^T (hip - ankle)
    ax = x + r[0][2] * ANKLE_TO_SOLE_M
    ay = y + r[1][2] * ANKLE_TO_SOLE_M
    az = z + r[2][2] * ANKLE_TO_SOLE_M
    hx, hy, hz = hip_point(side)
    vx, vy, vz = hx - ax, hy - ay, hz - az
    dx = r[0][0] * vx + r[1][0] * vy + r[2][0] * vz
    dy = r[0][1] * vx + r[1][1] * vy + r[2][1] * vz
    dz = r[0][2] * vx + r[1][2] * vy + r[2][2] * vz
    dist = sqrt(dx * dx + dy * dy + dz * dz)
    stretched = dist > REACH_M + _ROUNDING_M
    if stretched and stretch and dz > 0.0:
        scale = REACH_M / dist
        dx, dy, dz, dist = dx * scale, dy * scale, dz * scale, REACH_M
    elif stretched:
        raise Unreachable(
            f"{side} foot pose {pose}: the ankle would be {dist * 1000:.1f} mm from the hip, "
            f"beyond the leg's reach of {REACH_M * 1000:.1f} mm (thigh {THIGH_M * 1000:g} + "
            f"calf {CALF_M * 1000:g} mm); raise the foot or bring it closer to the hip")
    if dz <= 0.0:
        raise Unreachable(f"{side} foot pose {pose}: the hip would be below the ankle "
                          f"in the foot's frame; the leg cannot fold that way")
    c = (dist * dist - THIGH_M * THIGH_M - CALF_M * CALF_M) / (2.0 * THIGH_M * CALF_M)
    knee = math.acos(min(1.0, max(-1.0, c)))
    # ankle roll: the hip-ankle line's tilt in the foot's y-z plane
    roll_a = atan2(dy, dz)
    # ankle pitch: the line's angle in the foot's x-z plane minus the bent leg's own angle
    pitch_a = atan2(dx, sqrt(dy * dy + dz * dz)) - atan2(-THIGH_M * sin(knee),
                                                         THIGH_M * cos(knee) + CALF_M)
    # hip: Rz(yaw) Rx(roll_h) Ry(pitch_h) = R Rx(-roll_a) Ry(pitch_a - knee)
    q = pitch_a - knee
    cq, sq, ca, sa = cos(q), sin(q), cos(roll_a), sin(roll_a)
    # the entries of M that the angles need; Rx(-roll_a) Ry(q) has columns
    # (cq, -sa sq, -ca sq), (0, ca, -sa), (sq, sa cq, ca cq)
    m01 = r[0][1] * ca - r[0][2] * sa
    m11 = r[1][1] * ca - r[1][2] * sa
    m21 = r[2][1] * ca - r[2][2] * sa
    m20 = r[2][0] * cq - (r[2][1] * sa + r[2][2] * ca) * sq
    m22 = r[2][0] * sq + (r[2][1] * sa + r[2][2] * ca) * cq
    horizontal = sqrt(m01 * m01 + m11 * m11)
    if horizontal < _SINGULAR_COS:
        raise Unreachable(f"{side} foot pose {pose} needs a hip roll of 90 deg, where hip yaw "
                          f"and ankle roll cannot be told apart")
    roll_h = atan2(m21, horizontal)
    yaw = atan2(-m01, m11)
    pitch_h = atan2(-m20, m22)
    deg = math.degrees
    return (deg(yaw), deg(s * roll_h), deg(pitch_h), deg(knee), deg(pitch_a),
            deg(s * roll_a)), stretched


def limit_violations(side: str, angles_deg: Sequence[float]) -> list[str]:
    """For each of a leg's angles outside its joint's safe range, a line saying which and by how
    much (empty when all six are within darwind.robot.joints' limits)."""
    found = []
    for name, angle in zip(JOINTS, angles_deg):
        joint = leg_joint(side, name)
        if not joint.min_deg <= angle <= joint.max_deg:
            found.append(f"{joint.name} {angle:.2f} deg outside {joint.min_deg:g} ... "
                         f"{joint.max_deg:g}")
    return found


def leg_static_torques(side: str, angles_deg: Sequence[float], point: Sequence[float],
                       force: Sequence[float]) -> tuple[float, float, float, float, float, float]:
    """The torque (N m, joint space: + in each joint's + sense) that a force (N) applied to the
    foot at `point` (m), both in the torso frame, exerts about each of the leg's six joints:
    the leg's Jacobian transposed times the force, tau_j = F . (a_j x (point - o_j)), with a_j
    and o_j joint j's axis and a point on it. Under it a compliant servo gives way by tau / K;
    a walker that knows its load can aim that much the other way."""
    s = side_sign(side)
    rad = math.radians
    yaw, roll_h, pitch_h = rad(angles_deg[0]), s * rad(angles_deg[1]), rad(angles_deg[2])
    knee, pitch_a = rad(angles_deg[3]), rad(angles_deg[4])
    cy, sy, cr, sr = cos(yaw), sin(yaw), cos(roll_h), sin(roll_h)
    cp, sp = cos(pitch_h), sin(pitch_h)
    hx, hy, hz = hip_point(side)
    # hip pitch axis (also the knee's, and minus the ankle pitch's): Rz Rx (0, 1, 0)
    ay = (-sy * cr, cy * cr, sr)
    # the thigh's -z in the torso frame: Rz Rx Ry(pitch_h) (0, 0, -1)
    down = (-(cy * sp + sy * sr * cp), -(sy * sp - cy * sr * cp), -cr * cp)
    kx, ky, kz = hx + THIGH_M * down[0], hy + THIGH_M * down[1], hz + THIGH_M * down[2]
    q = pitch_h + knee
    cq, sq = cos(q), sin(q)
    shin = (-(cy * sq + sy * sr * cq), -(sy * sq - cy * sr * cq), -cr * cq)
    ax_, ay_, az_ = kx + CALF_M * shin[0], ky + CALF_M * shin[1], kz + CALF_M * shin[2]
    f = pitch_h + knee - pitch_a
    cf, sf = cos(f), sin(f)
    # Rz Rx Ry(f) (s, 0, 0): the ankle roll axis
    zr0, zr2 = (cy, sy, 0.0), (sy * sr, -cy * sr, cr)      # columns 0 and 2 of Rz Rx
    roll_axis = (s * (zr0[0] * cf - zr2[0] * sf), s * (zr0[1] * cf - zr2[1] * sf),
                 s * (zr0[2] * cf - zr2[2] * sf))
    # tau_j = F . (a_j x (p - o_j)) = a_j . ((p - o_j) x F): one moment per joint point
    px, py, pz = point
    fx, fy, fz = force

    def moment(ox: float, oy: float, oz: float) -> tuple[float, float, float]:
        rx, ry, rz = px - ox, py - oy, pz - oz
        return ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx

    hip, knee_m, ankle = moment(hx, hy, hz), moment(kx, ky, kz), moment(ax_, ay_, az_)
    return (hip[2],                                                      # yaw axis: z
            s * (cy * hip[0] + sy * hip[1]),                             # roll: Rz (s, 0, 0)
            ay[0] * hip[0] + ay[1] * hip[1] + ay[2] * hip[2],           # hip pitch
            ay[0] * knee_m[0] + ay[1] * knee_m[1] + ay[2] * knee_m[2],  # knee
            -(ay[0] * ankle[0] + ay[1] * ankle[1] + ay[2] * ankle[2]),  # ankle pitch: -ay
            roll_axis[0] * ankle[0] + roll_axis[1] * ankle[1] + roll_axis[2] * ankle[2])
