"""The DARwIn-OP's 20 joints: the one table of IDs, names, sides, directions and limits.

Joint space is what every controller in darwind speaks: degrees, 0 at the servo's centre count
(2048) once the calibration offset is applied. ``direction`` maps it to the servo:
goal counts rise with the joint-space angle when it is +1 and fall when it is -1
(``counts = 2048 + offset + direction * angle * 4096 / 360``; darwind.robot.convert does it).

Leg joint space is the CPG's (docs/cpg.md, "Joint space and phase"; the CPG states it in
darwind/cpg/conventions.py, whose joint names, side letters and target order are used here).
Joint by joint, and why each servo direction is what it is:

- ``hip_pitch``, ``knee``: right-handed about the robot's left-pointing lateral axis, the same
  on both legs: hip pitch < 0 swings the thigh forward, knee > 0 bends the knee. This is the
  ROBOTIS Walking IK frame, so the directions are Walking's ``dir`` (right +1, left -1: the left
  servos are mounted mirrored). Check: each knee's large mechanical range is on its + side and
  each hip's 100 deg range on its - (forward) side, on both legs.
- ``ankle_pitch``: counted in the opposite sense to hip and knee, so the sole stays parallel to
  the pelvis when ankle_pitch = hip_pitch + knee; ankle_pitch > 0 lifts the toes towards the
  shin (dorsiflexion, as in a crouch). Walking's IK counts the ankle in the same sense as the
  hip (its ankle = foot pitch - knee - hip) with ``dir`` right -1, left +1, so ours is the
  negation: right +1, left -1, the same as hip and knee on that side.
- ``hip_roll``, ``ankle_roll``: mirrored between the legs (equal values give a pose symmetric
  about the sagittal plane, which the balancing primitive and the symmetric roll offsets need):
  hip_roll > 0 swings the foot away from the midline (abduction); ankle_roll > 0 turns the
  sole in the same rotational sense (eversion), so ankle_roll = -hip_roll keeps the sole
  parallel, and offsets of -1.5 angle both legs inward. Walking's IK rolls are right-handed
  about the forward axis on both legs (hip roll > 0 moves the foot left; hip roll = -ankle
  roll for a flat foot) with ``dir`` hip -1/-1, ankle +1/+1. Abduction is IK -roll on the right
  leg and +roll on the left, hence right hip +1, left hip -1, right ankle -1, left ankle +1.
  Check: in these terms each hip's larger range (57-58 deg) is abduction and each ankle's
  larger range (58-60 deg) is inversion, on both legs.
- ``hip_yaw``: one sense for both legs, + turns the toes to the left (counter-clockwise seen
  from above), like head pan; that is Walking's IK yaw, ``dir`` -1 on both legs. Yaw is not
  mirrored because a turning primitive applied with each leg's own phase must rotate the two
  feet in opposite senses; the pelvis-rotation primitive mirrors itself with its "+/-".

NUbots' independent DARwIn-OP driver (NUB, ``Convert.cpp``) uses the same leg signs as
Walking for its right-handed common frame, which confirms the roll and yaw readings above.

Arms (no controller of ours drives them beyond postures): mirrored, right +1 and left -1, so
one value gives a symmetric pose; the value is the right arm's servo angle. The shoulder-roll
and elbow zero is not "straight arm" (WB-P: +/-45 deg and +/-90 deg; docs/robot.md, Joints).
Head: pan > 0 turns left, tilt > 0 looks up, both +1 (ROBOTIS Head.cpp writes the angle as is).

Limits are the servo-frame angles in degrees ((count - 2048) * 360/4096 with the offset applied)
within which a goal is safe, taken as the intersection of two sources, both tabled in
docs/robot.md (Joints, where the source keys FW and WB-M are defined): the CW/CCW angle limits
that the ROBOTIS framework's
``dxl_monitor``/``firmware_installer`` reset writes into each servo (FW
``Linux/project/dxl_monitor/cmd_process.cpp``), and the self-collision limits that Webots applies
when driving the real robot (WB-M ``transfer/src/Motor.cpp``), converted to degrees and rounded
inwards to 0.1 deg. Where the reset limit is "full" (IDs 1, 2, 19), the Webots limit alone holds.
"""

from __future__ import annotations

from dataclasses import dataclass

from darwind.cpg import conventions as cpg

RIGHT, LEFT, CENTRE = "right", "left", "centre"
ARM, LEG, HEAD = "arm", "leg", "head"


@dataclass(frozen=True, slots=True)
class Joint:
    """One servo: who it is, where it sits and how joint-space degrees map onto its counts."""

    id: int
    name: str
    side: str             # RIGHT, LEFT or CENTRE
    limb: str             # ARM, LEG or HEAD
    direction: int        # +1: counts rise with the joint-space angle; -1: they fall
    servo_min_deg: float  # safe range in the servo's own frame (see the module docstring)
    servo_max_deg: float

    @property
    def min_deg(self) -> float:
        """Lower safe limit in joint space."""
        return min(self.direction * self.servo_min_deg, self.direction * self.servo_max_deg)

    @property
    def max_deg(self) -> float:
        """Upper safe limit in joint space."""
        return max(self.direction * self.servo_min_deg, self.direction * self.servo_max_deg)


# The table. Change a sign or a limit here and nowhere else.
#      ID  name                side    limb  dir  servo min  servo max (deg)
JOINTS: tuple[Joint, ...] = (
    Joint(1, "r_shoulder_pitch", RIGHT, ARM, +1, -163.2, 179.9),   # reset: full
    Joint(2, "l_shoulder_pitch", LEFT, ARM, -1, -180.0, 92.0),     # reset: full
    Joint(3, "r_shoulder_roll", RIGHT, ARM, +1, -38.9, 131.8),
    Joint(4, "l_shoulder_roll", LEFT, ARM, -1, -128.7, 44.0),
    Joint(5, "r_elbow", RIGHT, ARM, +1, -94.7, 66.4),
    Joint(6, "l_elbow", LEFT, ARM, -1, -67.6, 93.2),
    Joint(7, "r_hip_yaw", RIGHT, LEG, -1, -123.0, 37.9),           # + = toes left, both legs
    Joint(8, "l_hip_yaw", LEFT, LEG, -1, -39.3, 123.0),
    Joint(9, "r_hip_roll", RIGHT, LEG, +1, -45.0, 58.0),           # + = abduction
    Joint(10, "l_hip_roll", LEFT, LEG, -1, -56.9, 45.0),
    Joint(11, "r_hip_pitch", RIGHT, LEG, +1, -100.0, 25.6),        # - = thigh forward
    Joint(12, "l_hip_pitch", LEFT, LEG, -1, -28.4, 96.4),
    Joint(13, "r_knee", RIGHT, LEG, +1, -0.8, 128.7),              # + = bend
    Joint(14, "l_knee", LEFT, LEG, -1, -129.8, 1.6),
    Joint(15, "r_ankle_pitch", RIGHT, LEG, +1, -71.1, 79.0),       # + = toes up
    Joint(16, "l_ankle_pitch", LEFT, LEG, -1, -79.6, 70.0),
    Joint(17, "r_ankle_roll", RIGHT, LEG, -1, -39.1, 59.7),        # + = eversion
    Joint(18, "l_ankle_roll", LEFT, LEG, +1, -58.2, 34.0),
    Joint(19, "head_pan", CENTRE, HEAD, +1, -110.5, 96.8),         # + = left; reset: full
    Joint(20, "head_tilt", CENTRE, HEAD, +1, -20.4, 53.7),         # + = up
)

BY_ID: dict[int, Joint] = {j.id: j for j in JOINTS}
SERVO_IDS: tuple[int, ...] = tuple(j.id for j in JOINTS)   # 1..20, in ID order
BY_NAME: dict[str, Joint] = {j.name: j for j in JOINTS}

# The CPG's leg joints (hip to foot, the ROBOTIS Walking IK order) and its side letters come
# from darwind.cpg.conventions; a side may also be given as this table's RIGHT or LEFT.
LEG_JOINTS: tuple[str, ...] = cpg.JOINTS
_SIDE_PREFIX = {"R": "r_", "L": "l_", RIGHT: "r_", LEFT: "l_"}


def leg_joint(side: str, name: str) -> Joint:
    """The servo carrying leg joint `name` ("hip_pitch", ...) on `side` ("L"/"R" or LEFT/RIGHT)."""
    if side not in _SIDE_PREFIX or name not in LEG_JOINTS:
        raise KeyError(f"no leg joint {name!r} on side {side!r}; leg joints: "
                       f"{', '.join(LEG_JOINTS)}; sides: {', '.join(_SIDE_PREFIX)}")
    return BY_NAME[_SIDE_PREFIX[side] + name]


# The servo of each entry of the CPG's StepOutput.targets, in that order.
CPG_TARGET_JOINTS: tuple[Joint, ...] = tuple(leg_joint(side, name) for side in cpg.SIDES
                                             for name in cpg.JOINTS)


def joint(key: int | str) -> Joint:
    """A joint by ID (1..20) or name, with an error that lists what exists."""
    found = BY_ID.get(key) if isinstance(key, int) else BY_NAME.get(key)
    if found is None:
        raise KeyError(f"no joint {key!r}; IDs 1..20, names: {', '.join(BY_NAME)}")
    return found
