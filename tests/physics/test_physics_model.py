"""The generated MJCF: mass, leg geometry, the joint table's names, limits and signs, sensors."""

from __future__ import annotations

import math

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

mujoco = pytest.importorskip("mujoco")

import numpy as np  # noqa: E402

from darwind.robot.joints import BY_NAME, JOINTS  # noqa: E402
from darwind.robot import facts as F  # noqa: E402
from darwind.sim.feet import CELL_CORNERS  # noqa: E402
from darwind.sim.physics.model import (ROBOT, WORLD, Ball, Scene, ServoModel,  # noqa: E402
                                       build_mjcf, fsr_site)

pytestmark = pytest.mark.physics


@pytest.fixture(scope="module")
def model() -> "mujoco.MjModel":
    return mujoco.MjModel.from_xml_string(build_mjcf())


def _pose(model, angles_deg: dict[str, float]):
    """MjData at `angles_deg` (joint space), the torso where the XML puts it, forward done."""
    data = mujoco.MjData(model)
    for name, deg in angles_deg.items():
        data.qpos[model.joint(name).qposadr[0]] = math.radians(deg)
    mujoco.mj_forward(model, data)
    return data


def _in_torso(model, data, point):
    torso = model.body("torso").id
    rot = data.xmat[torso].reshape(3, 3)
    return rot.T @ (np.asarray(point) - data.xpos[torso])


def _body_pos(model, data, name):
    return _in_torso(model, data, data.xpos[model.body(name).id])


def _body_axes(model, data, name):
    """Columns: the body's x, y, z axes in the torso frame."""
    torso = model.body("torso").id
    return data.xmat[torso].reshape(3, 3).T @ data.xmat[model.body(name).id].reshape(3, 3)


def test_total_mass_is_the_webots_sum(model):
    assert sum(model.body_mass) == pytest.approx(2.925, rel=0.005)
    assert F.TOTAL_MASS_KG == pytest.approx(2.925, rel=0.005)


def test_a_ball_adds_its_own_mass():
    with_ball = mujoco.MjModel.from_xml_string(build_mjcf(Scene(ball=Ball(mass=0.05))))
    assert sum(with_ball.body_mass) == pytest.approx(2.925 + 0.05, rel=0.005)


def test_leg_length_and_hip_spacing_at_zero_pose(model):
    data = _pose(model, {})
    for p in ("l_", "r_"):
        hip = _body_pos(model, data, f"{p}thigh")           # the hip pitch axis
        sole_geom = model.geom(f"{p}foot_0").id
        sole = _in_torso(model, data, data.geom_xpos[sole_geom])[2] - model.geom_size[sole_geom][2]
        assert hip[2] - sole == pytest.approx(0.2195, abs=1e-6)
        assert hip[2] == pytest.approx(-0.1222, abs=1e-6)
        assert hip[0] == pytest.approx(-0.005, abs=1e-6)
    spacing = _body_pos(model, data, "l_thigh")[1] - _body_pos(model, data, "r_thigh")[1]
    assert spacing == pytest.approx(0.074, abs=1e-6)


def test_joints_and_actuators_follow_the_joint_table(model):
    for joint in JOINTS:
        mj = model.joint(joint.name)
        assert tuple(mj.range) == pytest.approx((math.radians(joint.min_deg),
                                                 math.radians(joint.max_deg)), abs=1e-6)
    # actuator i drives servo ID i + 1
    assert [model.actuator(i).name for i in range(model.nu)] == [j.name for j in JOINTS]
    assert [model.joint(model.actuator_trnid[i][0]).name for i in range(model.nu)] == \
        [j.name for j in JOINTS]
    servo = ServoModel()
    assert model.actuator_gainprm[:, 0] == pytest.approx([servo.kp(32)] * 20)
    assert model.actuator_forcerange[:, 1] == pytest.approx([2.5] * 20)


def test_self_collision_is_off_and_the_floor_collides(model):
    floor = model.geom("floor").id
    for g in range(model.ngeom):
        if g == floor:
            continue
        a_type, a_aff = model.geom_contype[g], model.geom_conaffinity[g]
        assert a_type == ROBOT and a_aff == WORLD                   # robot geom
        assert (a_type & model.geom_conaffinity[floor]) or (model.geom_contype[floor] & a_aff)
        assert not (a_type & a_aff)                                 # never meets another robot geom


# --- joint signs by forward kinematics (darwind/cpg/conventions.py, darwind/robot/joints.py) ---

def _foot(model, pose, prefix):
    data = _pose(model, pose)
    return _body_pos(model, data, f"{prefix}foot"), _body_axes(model, data, f"{prefix}foot")


@pytest.mark.parametrize("prefix", ["l_", "r_"])
def test_knee_plus_bends_backwards_and_hip_pitch_minus_swings_forward(model, prefix):
    rest, _ = _foot(model, {}, prefix)
    bent, _ = _foot(model, {prefix + "knee": 30}, prefix)
    assert bent[0] < rest[0] - 0.02 and bent[2] > rest[2]           # foot back and up
    forward, _ = _foot(model, {prefix + "hip_pitch": -30}, prefix)
    assert forward[0] > rest[0] + 0.08                              # foot forward


@pytest.mark.parametrize("prefix, outward", [("l_", 1.0), ("r_", -1.0)])
def test_hip_roll_plus_abducts_each_leg(model, prefix, outward):
    rest, _ = _foot(model, {}, prefix)
    moved, _ = _foot(model, {prefix + "hip_roll": 15}, prefix)
    assert (moved[1] - rest[1]) * outward > 0.04


@pytest.mark.parametrize("prefix, outward", [("l_", 1.0), ("r_", -1.0)])
def test_ankle_roll_plus_lifts_the_outer_edge(model, prefix, outward):
    _, axes = _foot(model, {prefix + "ankle_roll": 15}, prefix)
    left_edge_height = axes[2, 1]                   # the foot's +y axis, its z component
    assert left_edge_height * outward == pytest.approx(math.sin(math.radians(15)), abs=1e-6)


@pytest.mark.parametrize("prefix", ["l_", "r_"])
def test_ankle_pitch_plus_lifts_the_toes(model, prefix):
    _, axes = _foot(model, {prefix + "ankle_pitch": 20}, prefix)
    assert axes[2, 0] == pytest.approx(math.sin(math.radians(20)), abs=1e-6)


@pytest.mark.parametrize("prefix", ["l_", "r_"])
def test_hip_yaw_plus_turns_the_toes_left_on_both_legs(model, prefix):
    _, axes = _foot(model, {prefix + "hip_yaw": 20}, prefix)
    assert axes[1, 0] == pytest.approx(math.sin(math.radians(20)), abs=1e-6)


@pytest.mark.parametrize("prefix", ["l_", "r_"])
def test_the_parallel_foot_rule_keeps_the_sole_level(model, prefix):
    """ankle_pitch = hip_pitch + knee and ankle_roll = -hip_roll: sole parallel to the pelvis."""
    pose = {prefix + "hip_pitch": -30, prefix + "knee": 50, prefix + "ankle_pitch": 20,
            prefix + "hip_roll": 8, prefix + "ankle_roll": -8}
    _, axes = _foot(model, pose, prefix)
    assert axes[:, 2] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)


def _forearm_tip(model, pose, prefix):
    data = _pose(model, pose)
    body = model.body(f"{prefix}forearm").id
    tip = data.xpos[body] + data.xmat[body].reshape(3, 3) @ np.array([0.0, 0.0, -0.12])
    return _in_torso(model, data, tip)


@pytest.mark.parametrize("prefix, outward", [("l_", 1.0), ("r_", -1.0)])
def test_arm_zero_and_signs(model, prefix, outward):
    data = _pose(model, {})
    upper = _body_axes(model, data, f"{prefix}upper_arm")[:, 2]     # points up the arm
    assert -upper == pytest.approx([0.0, outward * math.sqrt(0.5), -math.sqrt(0.5)], abs=1e-6)
    assert -_body_axes(model, data, f"{prefix}forearm")[:, 2] == pytest.approx([1, 0, 0], abs=1e-6)
    rest = _forearm_tip(model, {}, prefix)
    assert _forearm_tip(model, {prefix + "shoulder_pitch": 30}, prefix)[2] > rest[2] + 0.02
    assert (_forearm_tip(model, {prefix + "shoulder_roll": 20}, prefix)[1] - rest[1]) * outward > 0
    assert _forearm_tip(model, {prefix + "elbow": 30}, prefix)[2] > rest[2] + 0.02        # flexes


def test_head_pan_plus_looks_left_and_tilt_plus_looks_up(model):
    def gaze(pose):
        """The camera's viewing direction (its -z) in the torso frame."""
        data = _pose(model, pose)
        view = -data.cam_xmat[model.camera("head").id].reshape(3, 3)[:, 2]
        return data.xmat[model.body("torso").id].reshape(3, 3).T @ view

    level = gaze({})
    assert math.degrees(math.asin(-level[2])) == pytest.approx(F.CAMERA_DOWN_AT_ZERO_DEG)
    assert gaze({"head_pan": 30})[1] > 0.3
    assert gaze({"head_tilt": F.CAMERA_DOWN_AT_ZERO_DEG}) == pytest.approx([1, 0, 0], abs=1e-6)


def test_head_camera_matches_the_real_one(model):
    cam = model.camera("head")
    assert cam.fovy[0] == pytest.approx(46.0)
    assert F.CAMERA_SIZE == (320, 240)


def test_fsr_sites_cover_the_four_corners_of_each_sole(model):
    data = _pose(model, {})
    for side, prefix in (("left", "l_"), ("right", "r_")):
        sole = model.geom(f"{prefix}foot_0").id
        centre = data.geom_xpos[sole]
        for k, (fwd, left) in enumerate(CELL_CORNERS, start=1):
            site = model.site(fsr_site(side, k)).id
            offset = data.site_xpos[site] - centre
            assert offset[0] * fwd > 0.02 and offset[1] * left > 0.01
            corner = centre + model.geom_size[sole] * np.array([fwd, left, -1.0])
            inside = np.abs(corner - data.site_xpos[site]) <= model.site_size[site]
            assert inside.all()


def test_slope_tilts_the_floor_uphill_forward():
    model = mujoco.MjModel.from_xml_string(build_mjcf(Scene(slope_deg=5.0)))
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    normal = data.geom_xmat[model.geom("floor").id].reshape(3, 3)[:, 2]
    assert normal == pytest.approx([-math.sin(math.radians(5)), 0, math.cos(math.radians(5))])
    assert Scene(slope_deg=5.0).floor_height(1.0) == pytest.approx(math.tan(math.radians(5)))


def test_servo_model_numbers():
    servo = ServoModel()
    # BAM's MX firmware P term: duty 0.158 P error (rad), full duty (96.25 %) = stall torque
    assert servo.kp(32) == pytest.approx(2.5 / 0.9625 * 0.158 * 32)     # 13.1 N m/rad
    assert servo.kp(64) == pytest.approx(2 * servo.kp(32))
    assert 12.1 <= servo.kp(32) <= 13.8      # the supply's range, 11.1 to 12.6 V
    assert servo.back_emf_damping == pytest.approx(2.5 / (55 * 2 * math.pi / 60))
    assert BY_NAME["r_knee"].id == 13                     # the ID order the actuators follow
