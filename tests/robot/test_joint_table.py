"""The joint table: identity, limits, and the sign conventions its docstring claims."""

import pytest

from darwind.cpg import conventions as cpg
from darwind.robot import joints
from darwind.robot.joints import BY_ID, BY_NAME, CPG_TARGET_JOINTS, JOINTS, joint, leg_joint

# ROBOTIS Walking.cpp `dir` (docs/robot.md, Joints, "Walking dir"): IK angle -> servo counts.
WALKING_DIR = {"r_hip_yaw": -1, "r_hip_roll": -1, "r_hip_pitch": 1, "r_knee": 1,
               "r_ankle_pitch": -1, "r_ankle_roll": 1, "l_hip_yaw": -1, "l_hip_roll": -1,
               "l_hip_pitch": -1, "l_knee": -1, "l_ankle_pitch": 1, "l_ankle_roll": 1}
# How our joint space relates to Walking's IK frame (joints.py docstring): same sense for yaw,
# hip pitch and knee; ankle pitch negated; roll = abduction, which is -IK roll on the right leg.
OUR_SENSE_VS_IK = {"hip_yaw": (1, 1), "hip_pitch": (1, 1), "knee": (1, 1),
                   "ankle_pitch": (-1, -1), "hip_roll": (-1, 1), "ankle_roll": (-1, 1)}


def test_twenty_joints_by_id_with_unique_names():
    assert [j.id for j in JOINTS] == list(range(1, 21))
    assert len(BY_NAME) == 20
    assert BY_ID[13].name == "r_knee" and BY_NAME["head_tilt"].id == 20


def test_odd_ids_are_right_even_ids_left_head_in_the_centre():
    for j in JOINTS:
        if j.id <= 18:
            assert j.side == (joints.RIGHT if j.id % 2 else joints.LEFT), j.name
            assert j.name.startswith("r_" if j.id % 2 else "l_"), j.name
        else:
            assert (j.side, j.limb) == (joints.CENTRE, joints.HEAD)
    assert {j.limb for j in JOINTS if 7 <= j.id <= 18} == {joints.LEG}
    assert {j.limb for j in JOINTS if j.id <= 6} == {joints.ARM}


def test_directions_are_signs_and_limits_contain_the_servo_centre():
    for j in JOINTS:
        assert j.direction in (1, -1), j.name
        assert j.servo_min_deg < 0 < j.servo_max_deg, j.name
        assert j.min_deg < 0 < j.max_deg, j.name
        assert -180 <= j.servo_min_deg and j.servo_max_deg < 180, j.name


def test_leg_directions_follow_robotis_walking_through_our_conventions():
    for name, walking in WALKING_DIR.items():
        right, left = OUR_SENSE_VS_IK[name[2:]]
        sense = right if name.startswith("r_") else left
        assert BY_NAME[name].direction == walking * sense, name


@pytest.mark.parametrize("leg", ["hip_roll", "hip_pitch", "knee", "ankle_pitch", "ankle_roll"])
def test_mirrored_leg_joints_have_mirrored_limits_in_joint_space(leg):
    r, left = BY_NAME["r_" + leg], BY_NAME["l_" + leg]
    assert r.min_deg == pytest.approx(left.min_deg, abs=6)
    assert r.max_deg == pytest.approx(left.max_deg, abs=6)


def test_hip_yaw_is_one_sense_for_both_legs():
    r, left = BY_NAME["r_hip_yaw"], BY_NAME["l_hip_yaw"]
    assert r.direction == left.direction
    # one leg's toes-in is the other's toes-out
    assert r.min_deg == pytest.approx(-left.max_deg, abs=6)


def test_physical_ranges_sit_on_the_sides_the_conventions_say():
    for side in "rl":
        knee = BY_NAME[f"{side}_knee"]
        assert knee.max_deg > 120 and knee.min_deg > -2            # + bends
        hip = BY_NAME[f"{side}_hip_pitch"]
        assert hip.min_deg < -90 and hip.max_deg < 30              # - is the thigh forward
        roll = BY_NAME[f"{side}_hip_roll"]
        assert roll.max_deg > -roll.min_deg                        # abduction > adduction
        ankle = BY_NAME[f"{side}_ankle_roll"]
        assert -ankle.min_deg > ankle.max_deg                      # inversion > eversion
        dorsi = BY_NAME[f"{side}_ankle_pitch"]
        assert dorsi.max_deg > 40 and dorsi.min_deg < -40          # the crouch needs + 40


def test_cpg_targets_map_to_the_servo_of_the_same_leg_joint():
    assert len(CPG_TARGET_JOINTS) == len(cpg.TARGET_NAMES) == 12
    for target, servo in zip(cpg.TARGET_NAMES, CPG_TARGET_JOINTS):
        side, name = target.split("_", 1)
        assert servo.name == f"{side.lower()}_{name}"
        assert servo.side == (joints.LEFT if side == "L" else joints.RIGHT)
        assert servo.limb == joints.LEG
    assert CPG_TARGET_JOINTS[cpg.target_index("R", "knee")].id == 13


def test_lookups_name_what_exists():
    assert leg_joint("L", "ankle_roll").id == 18
    assert leg_joint(joints.RIGHT, "knee") is leg_joint("R", "knee")
    assert joint(19).name == "head_pan" and joint("r_elbow").id == 5
    with pytest.raises(KeyError, match="sides: R, L, right, left"):
        leg_joint("centre", "knee")
    with pytest.raises(KeyError, match="leg joints: hip_yaw"):
        leg_joint("R", "elbow")
    with pytest.raises(KeyError, match="IDs 1..20"):
        joint(21)
