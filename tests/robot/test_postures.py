"""Named postures: complete, inside every limit, and what they claim to be."""

import pytest

from darwind.robot.convert import ServoMap
from darwind.robot.joints import JOINTS
from darwind.robot.postures import POSTURES, posture

# offset_tuner's InitPose as raw goals by ID (docs/robot.md, Joints).
INIT_POSE_COUNTS = [1480, 2610, 1747, 2343, 2147, 1944, 2047, 2047, 2047, 2047, 2013, 2080, 2047,
                    2047, 2063, 2030, 2047, 2047, 2047, 2170]


@pytest.mark.parametrize("name", sorted(POSTURES))
def test_every_posture_sets_every_joint_inside_its_limits(name):
    pose = POSTURES[name]
    assert set(pose) == {j.name for j in JOINTS}
    for j in JOINTS:
        assert j.min_deg <= pose[j.name] <= j.max_deg, j.name


def test_init_is_exactly_the_offset_tuner_pose_on_the_wire():
    m = ServoMap(JOINTS, {})
    assert m.encode(posture("init")) == 0
    assert m.goals == INIT_POSE_COUNTS


def test_crouch_keeps_the_soles_flat_and_the_legs_symmetric():
    pose = POSTURES["crouch"]
    for side in "rl":
        assert pose[f"{side}_ankle_pitch"] == pose[f"{side}_hip_pitch"] + pose[f"{side}_knee"]
        assert pose[f"{side}_ankle_roll"] == -pose[f"{side}_hip_roll"]
        assert pose[f"{side}_knee"] >= 60
    for leg in ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"):
        assert pose["r_" + leg] == pose["l_" + leg]


def test_posture_vectors_follow_the_joint_order_asked_for():
    knees = tuple(j for j in JOINTS if j.name.endswith("knee"))
    assert posture("crouch", knees) == [80.0, 80.0]
    with pytest.raises(KeyError, match="no posture 'sit'; known: init, crouch"):
        posture("sit")
