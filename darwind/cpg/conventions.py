"""Every sign and order convention of the CPG, in one place.

Joint order of ``StepOutput.targets`` (and of ``Cpg.offset_posture()``): the left leg's six
joints, then the right leg's, each leg in the ROBOTIS Walking IK order::

    0 L_hip_yaw   1 L_hip_roll   2 L_hip_pitch   3 L_knee   4 L_ankle_pitch   5 L_ankle_roll
    6 R_hip_yaw   7 R_hip_roll   8 R_hip_pitch   9 R_knee  10 R_ankle_pitch  11 R_ankle_roll

index = 6 * side + joint, with side L = 0, R = 1 and the joint indices of ``JOINTS``.

Joint space (degrees; 0 is the straight, upright leg with the foot flat under the hip). The
axes are the robot's: x forward, y to its left, z up. This is docs/cpg.md's joint space and the one
``darwind.robot.joints`` maps onto the servos:

- ``hip_yaw``: + turns the toes to the robot's left (counter-clockwise seen from above), the same
  sense on both legs (not mirrored), like head pan.
- ``hip_roll``: + swings the foot away from the midline (abduction), mirrored: + moves the left
  foot to the left and the right foot to the right. Equal values on both legs give a pose that is
  symmetric about the sagittal plane; a negative offset angles both legs inward.
- ``hip_pitch``: + swings the thigh backward, - forward (right-handed about +y), both legs.
- ``knee``: + bends the knee (right-handed about +y), both legs; 0 is straight.
- ``ankle_pitch``: counted in the *opposite* sense to hip and knee (as the ROBOTIS Walking module
  does): + lifts the toes towards the shin (dorsiflexion), both legs. The sole's pitch relative
  to the pelvis is hip_pitch + knee - ankle_pitch, so the sole stays parallel to the pelvis when
  ankle_pitch = hip_pitch + knee. With the paper's offsets (-25, 40, 20) that leaves the trunk
  leaning 5 deg forward over flat feet.
- ``ankle_roll``: mirrored like hip roll, in the same rotational sense as hip roll on that leg: +
  lifts the sole's outer edge (eversion). The sole's roll relative to the pelvis is
  hip_roll + ankle_roll, so it stays parallel when ankle_roll = -hip_roll.

The parallel-foot rule the primitives use (``parallel_feet: true`` in primitives.yaml) follows:
ankle_pitch takes +(hip_pitch + knee) of a primitive and ankle_roll takes -hip_roll.

Phase (radians, wrapped to [-pi, pi)): each leg's oscillator runs forward at omega; the leg
swings while its phase is in [-pi/2, pi/2] (lift-off at -pi/2, mid-swing at 0, touchdown at
pi/2) and stands otherwise (mid-stance at +-pi). The coupling holds the right leg half a cycle
from the left (phi_R = phi_L + pi).

What the primitives mean in these terms (the default set, darwind/cpg/primitives.yaml):

- balancing: at phi_L = 0 (left mid-swing) the left hip is abducted and the right adducted, so
  the pelvis sits over the right, standing, foot; the swing foot is unloaded.
- compass: the thigh swings forward during swing (hip pitch goes from +A to -A); a negative
  A_compass reverses it and walks backwards.
- turning: + A_turn turns the robot left. During stance the hip yaw goes from +A to -A, so the
  planted foot turns clockwise relative to the pelvis and the pelvis, with the body, turns
  counter-clockwise. (The paper's Eq. 12 read with this yaw sense would turn right; the weight in
  primitives.yaml is -1 for that reason. Confirm it in simulation.)
- pelvis rotation: mirrored between the legs (right weight negated) so that the stance-side hip
  moves forward while the other leg swings, the sign that walks (docs/cpg.md, "Design
  findings"); the swing foot keeps pointing straight ahead while the pelvis twists.
"""

from __future__ import annotations

import math

JOINTS: tuple[str, ...] = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll")
SIDES: tuple[str, ...] = ("L", "R")
N_JOINTS = len(JOINTS)
TARGET_NAMES: tuple[str, ...] = tuple(f"{side}_{joint}" for side in SIDES for joint in JOINTS)

TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi


def target_index(side: str, joint: str) -> int:
    """Index of one leg joint in ``StepOutput.targets``, so callers never hard-code the order."""
    return N_JOINTS * SIDES.index(side) + JOINTS.index(joint)


def wrap_phase(phase: float) -> float:
    """Wrap a phase to [-pi, pi), the range every phase of the CPG lives in."""
    return (phase + math.pi) % TWO_PI - math.pi
