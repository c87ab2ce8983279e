"""PhysicsBody: servo units in and out, standing on the FSRs, the IMU's axes, the head camera."""

from __future__ import annotations

import math
import time

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

mujoco = pytest.importorskip("mujoco")

import numpy as np  # noqa: E402
from physics_helpers import (CYCLE_S, P32, TORQUE_ON, accel_g, foot, hold)  # noqa: E402

from darwind.behaviour.fall import BACKWARD, FORWARD, NONE, FallDetector  # noqa: E402
from darwind.config import load_config  # noqa: E402
from darwind.robot.convert import ServoMap  # noqa: E402
from darwind.robot.joints import BY_NAME, JOINTS, LEFT, RIGHT  # noqa: E402
from darwind.sim.physics.body import (CW_BIT, PhysicsBody, SensorModel,  # noqa: E402
                                      standing_pose)
from darwind.sim.physics.model import Ball, Scene, ServoModel  # noqa: E402

pytestmark = pytest.mark.physics

WEIGHT_N = 2.925 * 9.81                                 # 28.7 N
EXACT = SensorModel(gyro_bias_sigma=0.0, gyro_noise=0.0, accel_bias_sigma=0.0, accel_noise=0.0,
                    fsr_noise_mn=0.0)


@pytest.fixture(scope="module")
def standing() -> PhysicsBody:
    """A robot that has stood for 5 s in the CPG's offset posture (Table 2 offsets)."""
    body = PhysicsBody(sensors=EXACT)
    hold(body, standing_pose(), 5.0)
    return body


def test_goal_counts_map_onto_joint_space_through_the_joint_table():
    """Counts c on servo n put joint n at direction_n * (c - 2048) * 360/4096 deg."""
    pose = {"r_knee": 30.0, "l_knee": 30.0, "r_hip_roll": 5.0, "l_hip_yaw": -10.0,
            "head_tilt": 20.0, "r_shoulder_pitch": -40.0}
    body = PhysicsBody(pose=pose)
    daemon = ServoMap(JOINTS, {})
    daemon.encode([pose.get(j.name, 0.0) for j in JOINTS])
    assert body.counts_for(pose) == daemon.goals
    for name, deg in pose.items():
        joint = BY_NAME[name]
        qpos = body.data.qpos[body.model.joint(name).qposadr[0]]
        assert math.degrees(qpos) == pytest.approx(deg, abs=3.0)       # held, under gravity
        counts = body.present_position()[joint.id - 1]
        assert daemon.angles([counts] * 20)[joint.id - 1] == pytest.approx(math.degrees(qpos),
                                                                          abs=0.1)


def test_stands_five_seconds_on_the_offset_posture(standing):
    x, y, z = standing.truth_torso_position()
    assert standing.truth_upright() > 0.98
    assert abs(x) < 0.05 and abs(y) < 0.01 and z > 0.3
    total = sum(sum(standing.fsr(side).cells) for side in (RIGHT, LEFT)) / 1000.0
    assert total == pytest.approx(WEIGHT_N, rel=0.10)
    for side in (RIGHT, LEFT):
        assert sum(standing.fsr(side).cells) / 1000.0 == pytest.approx(WEIGHT_N / 2, rel=0.15)
    assert max(abs(v) for v in standing.data.qvel) < 0.01              # at rest


def test_upright_accelerometer_reads_one_g_on_z(standing):
    ax, ay, az = accel_g(standing)
    roll, pitch = standing.truth_roll_pitch()
    assert az == pytest.approx(math.cos(pitch) * math.cos(roll), abs=0.02)
    assert az == pytest.approx(1.0, abs=0.03)
    assert ay == pytest.approx(-math.sin(pitch), abs=0.02)             # pitched forward: Y low
    assert abs(ax) < 0.02


def _held(body: PhysicsBody, roll: float, pitch: float, rate: tuple[float, float, float]) -> None:
    """Hold the torso still at (roll, pitch), spinning at `rate` (rad/s, torso frame): an oracle."""
    half_r, half_p = roll / 2, pitch / 2
    qr = np.array([math.cos(half_r), math.sin(half_r), 0, 0])
    qp = np.array([math.cos(half_p), 0, math.sin(half_p), 0])
    quat = np.zeros(4)
    mujoco.mju_mulQuat(quat, qp, qr)
    body.data.qpos[3:7] = quat
    body.data.qvel[:] = 0.0
    body.data.qvel[3:6] = rate
    body.data.qacc[:] = 0.0
    mujoco.mj_inverse(body.model, body.data)                           # sensors at zero accel


@pytest.mark.parametrize("pitch_deg, expected", [(90, FORWARD), (-90, BACKWARD), (10, NONE)])
def test_the_fall_detector_reads_the_simulated_accelerometer_right(pitch_deg, expected):
    body = PhysicsBody(sensors=EXACT)
    _held(body, 0.0, math.radians(pitch_deg), (0, 0, 0))
    detector = FallDetector(load_config().loop_config.fall)
    for _ in range(detector.thresholds.window):
        ax, ay, _ = accel_g(body)
        state = detector.update(ay, ax)
    assert state == expected


def test_accelerometer_x_points_to_the_right():
    body = PhysicsBody(sensors=EXACT)
    _held(body, math.radians(30), 0.0, (0, 0, 0))                      # left side up
    ax, ay, az = accel_g(body)
    assert ax == pytest.approx(-math.sin(math.radians(30)), abs=0.01)  # "up" leans to the left
    assert az == pytest.approx(math.cos(math.radians(30)), abs=0.01)


def test_gyro_y_is_the_pitch_rate_and_x_the_roll_rate():
    """Right-handed about the gyro's axes: Y to the robot's right, X backward (facts.GYRO_AXES)."""
    body = PhysicsBody(sensors=EXACT)
    scale = SensorModel().gyro_dps_per_count
    _held(body, 0.0, 0.0, (0.0, math.radians(90), 0.0))                # nose down at 90 deg/s
    c = body.imu_counts()
    assert (c.gyro_y - 512) * scale == pytest.approx(-90, abs=1.0)     # about the right axis: -
    assert abs(c.gyro_x - 512) <= 1 and abs(c.gyro_z - 512) <= 1
    _held(body, 0.0, 0.0, (math.radians(60), 0.0, 0.0))                # left side up at 60 deg/s
    c = body.imu_counts()
    assert (c.gyro_x - 512) * scale == pytest.approx(-60, abs=1.0)     # about the back axis: -
    _held(body, 0.0, 0.0, (0.0, 0.0, math.radians(45)))                # turning left
    assert (body.imu_counts().gyro_z - 512) * scale == pytest.approx(45, abs=1.0)


def test_gyro_scale_is_the_default_calibrations():
    from darwind.robot.calibration import load_calibration
    assert SensorModel().gyro_dps_per_count == load_calibration().imu.gyro_dps_per_count


def test_imu_bias_and_noise_are_seeded():
    def readings(seed: int) -> list:
        body = PhysicsBody(seed=seed)
        return [body.imu_counts() for _ in range(50)]

    first, again, other = readings(3), readings(3), readings(4)
    assert first == again
    assert first != other
    gyro_y = [c.gyro_y for c in first]
    assert 0.3 < float(np.std(gyro_y)) < 2.0          # the framework's calibration wants < 2.0


def test_torque_off_is_back_drivable():
    body = PhysicsBody()
    z0 = body.truth_torso_position()[2]
    hold(body, standing_pose(), 1.0, torque=[False] * 20)
    assert body.truth_torso_position()[2] < z0 - 0.05                  # the knees folded


def test_p_gain_scales_the_stiffness():
    """A standing knee sags under the same load by about half as much at twice the P gain."""
    knee = BY_NAME["r_knee"].id - 1
    sag = {}
    for p in (32, 64):
        body = PhysicsBody()
        pose = standing_pose()
        hold(body, pose, 1.5, p_gains=[p] * 20)
        sag[p] = abs(body.present_position()[knee] - body.counts_for(pose)[knee])
    assert sag[32] > 10
    assert sag[32] / sag[64] == pytest.approx(2.0, rel=0.2)


def _swing_head(body: PhysicsBody, target_deg: float, seconds: float,
                torque_limits: list[int] | None = None) -> tuple[list[int], list[int]]:
    pose = dict(standing_pose(), head_pan=target_deg)
    goals = body.counts_for(pose)
    pan = BY_NAME["head_pan"].id - 1
    speeds, loads = [], []
    for _ in range(round(seconds / 0.001)):
        body.step(0.001, goals, P32, TORQUE_ON, torque_limits)
        speeds.append(body.present_speed()[pan])
        loads.append(body.present_load()[pan])
    return speeds, loads


def test_speed_is_limited_by_the_motor_and_reported_in_mx28_units():
    body = PhysicsBody()
    speeds, loads = _swing_head(body, 90.0, 0.6)
    no_load_units = 55.0 / 0.114                                       # 482: 55 rpm
    top = max(speeds)
    assert top & CW_BIT == 0                                           # counts rising
    assert 0.85 * no_load_units < top <= no_load_units
    assert loads[5] == 1023                                            # accelerating: full output
    assert speeds[-1] & 0x3FF < 5                                      # arrived and at rest
    speeds, _ = _swing_head(body, -90.0, 0.15)
    assert max(s & 0x3FF for s in speeds) > 0.85 * no_load_units
    assert all(s & CW_BIT for s in speeds if s & 0x3FF > 50)           # counts falling: CW


def test_torque_limit_scales_the_output():
    body = PhysicsBody()
    limits = [1023] * 20
    limits[BY_NAME["head_pan"].id - 1] = 512
    _, loads = _swing_head(body, 90.0, 0.05, limits)
    assert max(loads) == pytest.approx(512, abs=2)


def test_load_shows_which_way_a_loaded_joint_pushes(standing):
    """Standing knees are pushed to bend; each servo pushes back: the sign follows direction."""
    loads = standing.present_load()
    for name in ("r_knee", "l_knee"):
        joint = BY_NAME[name]
        value = loads[joint.id - 1]
        assert (value & 0x3FF) > 100                                   # a real load
        # the servo holds the knee against bending: negative joint-space torque
        pushes_counts_down = joint.direction > 0
        assert bool(value & CW_BIT) == pushes_counts_down


def test_fsr_centre_of_pressure_decodes_to_the_true_side():
    """Lean forward, then shift right: the daemon's decoder (default calibration) agrees."""
    body = PhysicsBody(sensors=EXACT)
    pose = standing_pose()
    hold(body, pose, 1.0)
    rest = {side: foot(body, side) for side in (RIGHT, LEFT)}
    lean = dict(pose, r_ankle_pitch=pose["r_ankle_pitch"] + 5,   # 8 tips it over the toes
                l_ankle_pitch=pose["l_ankle_pitch"] + 5)
    hold(body, lean, 1.5)
    for side in (RIGHT, LEFT):
        assert foot(body, side).cop_x_mm > rest[side].cop_x_mm + 15   # towards the toes
    hold(body, pose, 1.5)
    # the balancing primitive at phi_L = 0: left hip abducted, right adducted, soles flat
    shift = dict(pose)
    for name, delta in (("l_hip_roll", 8), ("l_ankle_roll", -8), ("r_hip_roll", -8),
                        ("r_ankle_roll", 8)):
        shift[name] += delta
    hold(body, shift, 1.5)
    right, left = foot(body, RIGHT), foot(body, LEFT)
    assert right.total_n > left.total_n + 3                            # weight over the right
    for side, now in ((RIGHT, right), (LEFT, left)):
        assert now.cop_y_mm < rest[side].cop_y_mm - 5                  # towards the right


def _ramp(body: PhysicsBody, start: dict[str, float], changes: dict[str, float],
          seconds: float) -> dict[str, float]:
    """Move from `start` by `changes` (deg per joint) in ten even steps over `seconds`."""
    pose = dict(start)
    for k in range(1, 11):
        pose = {name: start[name] + changes.get(name, 0.0) * k / 10 for name in start}
        hold(body, pose, seconds / 10)
    return pose


def test_a_lifted_foot_reads_no_load():
    """Stand on the left leg (pelvis slowly shifted over it, then the right foot lifted)."""
    body = PhysicsBody(sensors=EXACT)
    shift = 17.0   # statically; ~12 deg leaves the centre of mass at the left sole's inner edge
    pose = _ramp(body, standing_pose(), {"r_hip_roll": shift, "r_ankle_roll": -shift,
                                         "l_hip_roll": -shift, "l_ankle_roll": shift}, 1.5)
    pose = _ramp(body, pose, {"r_hip_pitch": -25, "r_knee": 50, "r_ankle_pitch": 25}, 1.0)
    hold(body, pose, 1.0)
    reading = body.fsr(RIGHT)
    assert reading.cells == (0, 0, 0, 0) and (reading.x, reading.y) == (255, 255)
    assert sum(body.fsr(LEFT).cells) / 1000.0 == pytest.approx(WEIGHT_N, rel=0.1)
    assert body.truth_upright() > 0.95


def test_deterministic_for_a_seed():
    def run(seed: int) -> tuple:
        body = PhysicsBody(seed=seed)
        hold(body, standing_pose(), 0.5)
        return (body.present_position(), body.present_speed(), body.imu_counts(),
                body.fsr(RIGHT), body.data.qpos.tobytes())

    assert run(7) == run(7)


def test_step_refuses_a_partial_timestep():
    body = PhysicsBody()
    with pytest.raises(ValueError, match="whole number"):
        body.step(0.0085, body.counts_for(standing_pose()), P32, TORQUE_ON)


@pytest.mark.perf
def test_head_camera_renders_a_frame_within_30_ms():
    body = PhysicsBody(Scene(ball=Ball(position=(0.45, 0.12))))
    try:
        body.render_head()                            # the first builds the renderer
        start = time.perf_counter()
        for _ in range(10):
            body.render_head()
        per_frame = (time.perf_counter() - start) / 10
        print(f"head camera 320x240: {per_frame * 1000:.1f} ms/frame")
        assert per_frame < 0.030
    finally:
        body.close()


def test_head_camera_renders_upside_down_and_the_ball_where_it_is():
    cv2 = pytest.importorskip("cv2")
    from darwind.vision.detect import detect_ball
    body = PhysicsBody(Scene(ball=Ball(position=(0.45, 0.12))))
    try:
        frame = body.render_head()
        assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
        upright = cv2.flip(frame, -1)                 # what CameraSource(flip=True) delivers
        seen = detect_ball(upright)
        assert seen is not None
        assert seen.angle_x_deg > 5                   # ball left of the centre line: + x
        assert detect_ball(frame).angle_x_deg < -5    # the raw frame has it mirrored
        assert body.render_view(320, 240).shape == (240, 320, 3)
    finally:
        body.close()


def test_servo_model_is_what_the_body_applies():
    servo = ServoModel(stiffness_at_p32=14.0, damping=0.1)
    body = PhysicsBody(servo=servo)
    body.step(CYCLE_S, body.counts_for(standing_pose()), [16] * 20, [True] * 19 + [False])
    assert body.model.actuator_gainprm[0, 0] == pytest.approx(7.0)
    assert body.model.actuator_gainprm[19, 0] == 0.0
    dof = body.model.joint("head_tilt").dofadr[0]
    assert body.model.dof_damping[dof] == pytest.approx(0.1)           # no back-EMF: torque off
    dof = body.model.joint("r_knee").dofadr[0]
    assert body.model.dof_damping[dof] == pytest.approx(0.1 + servo.back_emf_damping)


@pytest.mark.parametrize("slope_deg", [3.0, -3.0])
def test_stands_square_to_a_gentle_slope(standing, slope_deg):
    body = PhysicsBody(Scene(slope_deg=slope_deg), sensors=EXACT)
    hold(body, standing_pose(), 2.0)
    _, pitch = body.truth_roll_pitch()
    _, flat = standing.truth_roll_pitch()
    assert body.truth_upright() > 0.95
    # square to the floor, so uphill it leans back by the slope, and a little more: the servos
    # give under the larger moment of a centre of mass that moved back over the heels
    assert 1.0 <= math.degrees(flat - pitch) / slope_deg <= 2.0
    total = sum(sum(body.fsr(side).cells) for side in (RIGHT, LEFT)) / 1000.0
    assert total == pytest.approx(WEIGHT_N, rel=0.10)
