"""Named whole-body postures in joint space (degrees, darwind.robot.joints conventions).

- ``init``: the ROBOTIS offset-tuner calibration pose (FW ``offset_tuner/cmd_process.cpp``
  InitPose; docs/robot.md, Joints), given there as raw goals before offsets; stand the robot in
  it to tune offsets, as with ROBOTIS's tool.
- ``crouch``: the safe state's posture: knees bent 80 deg with the soles flat
  (ankle_pitch = hip_pitch + knee) and the trunk upright, legs straight in the frontal plane,
  arms at the ROBOTIS Walking module's fixed walking angles (FW ``Walking.cpp``; docs/robot.md),
  head level. The thigh 30 deg and the calf 50 deg forward of vertical (93 mm each) put the hips
  46 mm lower than straight legs and 25 mm ahead of the ankles: the trunk's centre of mass sits
  behind the
  hip joints (the Webots masses; ROBOTIS's Walking leans the trunk 13 deg forward for the same
  reason), so hips right above the ankles (40 and 40 deg) left the robot's centre of mass only
  23 mm in front of the heels. On the physics robot that crouch survived a 0.5 N s push
  backward against 1.5 N s forward, and the robot tipped over backward when the daemon stood it
  up from it; this one survives 1.25 N s either way and stands up from it on the flat and on
  uphill slopes to 3 deg.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from darwind.robot.joints import BY_ID, BY_NAME, JOINTS, Joint
from protocol.tables.mx28 import CENTRE, DEG_PER_COUNT


def _from_servo_counts(raw: Mapping[int, int]) -> dict[str, float]:
    """Joint-space degrees of a pose given as ROBOTIS raw goals (without offsets) per ID."""
    return {BY_ID[i].name: (c - CENTRE) * DEG_PER_COUNT * BY_ID[i].direction
            for i, c in raw.items()}


# Offset-tuner InitPose, raw goals by ID (docs/robot.md, Joints).
_INIT_POSE_COUNTS = {1: 1480, 2: 2610, 3: 1747, 4: 2343, 5: 2147, 6: 1944, 7: 2047, 8: 2047,
                     9: 2047, 10: 2047, 11: 2013, 12: 2080, 13: 2047, 14: 2047, 15: 2063,
                     16: 2030, 17: 2047, 18: 2047, 19: 2047, 20: 2170}

# Walking's fixed arm angles in servo degrees, right / left (docs/robot.md), in joint space.
_WALKING_ARMS = {"shoulder_pitch": (-48.345, 41.313), "shoulder_roll": (-17.873, 17.580),
                 "elbow": (29.300, -29.593)}

_CROUCH_LEGS = {"hip_yaw": 0.0, "hip_roll": 0.0, "hip_pitch": -30.0, "knee": 80.0,
                "ankle_pitch": 50.0, "ankle_roll": 0.0}


def _crouch() -> dict[str, float]:
    pose: dict[str, float] = {"head_pan": 0.0, "head_tilt": 0.0}
    for prefix, side in (("r_", 0), ("l_", 1)):
        for name, angle in _CROUCH_LEGS.items():
            pose[prefix + name] = angle
        for name, angles in _WALKING_ARMS.items():
            joint = BY_NAME[prefix + name]
            pose[joint.name] = angles[side] * joint.direction
    return pose


POSTURES: Mapping[str, Mapping[str, float]] = MappingProxyType({
    "init": MappingProxyType(_from_servo_counts(_INIT_POSE_COUNTS)),
    "crouch": MappingProxyType(_crouch()),
})


def posture(name: str, joints: tuple[Joint, ...] = JOINTS) -> list[float]:
    """Posture `name` as a joint-space vector in the order of `joints` (ServoMap's order)."""
    try:
        pose = POSTURES[name]
    except KeyError:
        raise KeyError(f"no posture {name!r}; known: {', '.join(POSTURES)}") from None
    return [pose[j.name] for j in joints]
