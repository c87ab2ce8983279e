"""The CM-730's IMU and the FSR boards: gravity at rest, the weight on the feet and its shifts."""

from __future__ import annotations

import math
import statistics

import pytest
from sim_helpers import Wire, powered, robot

from darwind.sim.config import FALL_S
from darwind.sim.devices import GYRO_DPS_PER_COUNT
from darwind.robot.calibration import load_calibration
from darwind.robot.sensors import FootDecoder, FootLoad
from darwind.sim.feet import BOARD_AXES, GRAVITY, ROBOT_MASS_KG
from protocol import instructions as ins
from protocol.tables import cm730, fsr

WEIGHT_MN = ROBOT_MASS_KG * GRAVITY * 1000
ONE_G = 1.0 / cm730.ACCEL_G_PER_COUNT               # 128 counts


def _imu(wire: Wire) -> dict[str, int]:
    names = ("gyro_z", "gyro_y", "gyro_x", "accel_x", "accel_y", "accel_z")
    start = cm730.CM730["gyro_z"].address
    data = wire.one(ins.read(200, start, 12)).params
    return {n: int.from_bytes(data[2 * k:2 * k + 2], "little") for k, n in enumerate(names)}


def test_imu_reads_one_g_up_at_rest_with_noise() -> None:
    wire = powered()
    samples = [_imu(wire) for _ in range(200)]
    mean = {k: statistics.fmean(s[k] for s in samples) for k in samples[0]}
    assert mean["accel_z"] == pytest.approx(512 + ONE_G, abs=0.5)
    for axis in ("accel_x", "accel_y", "gyro_x", "gyro_y", "gyro_z"):
        assert mean[axis] == pytest.approx(512, abs=0.5)
    spread = statistics.pstdev(s["gyro_y"] for s in samples)
    assert 0.5 < spread < 2.0            # noisy, yet still passes the framework's gyro calibration


def test_imu_noise_follows_its_option_and_seed() -> None:
    quiet = Wire(robot(power="on", imu_noise="0"))
    assert {_imu(quiet)["accel_z"] for _ in range(20)} == {512 + round(ONE_G)}
    a, b = Wire(robot(power="on", seed="3")), Wire(robot(power="on", seed="3"))
    assert [_imu(a) for _ in range(10)] == [_imu(b) for _ in range(10)]


def test_buttons_show_in_the_register() -> None:
    wire = powered()
    wire.robot.cm730.buttons = 0b10
    assert wire.read(200, "button") == 0b10


def _feet(wire: Wire) -> dict[int, tuple[list[int], int, int]]:
    """FSR1..4 (mN), FSR_X, FSR_Y of both boards through one BULK_READ."""
    got = wire.tx(ins.bulk_read([(i, fsr.SENSOR_BLOCK_START, fsr.SENSOR_BLOCK_LENGTH)
                                 for i in (fsr.RIGHT_ID, fsr.LEFT_ID)]))
    out = {}
    for packet in got:
        d = packet.params
        cells = [int.from_bytes(d[k:k + 2], "little") for k in range(0, 8, 2)]
        out[packet.id] = (cells, d[8], d[9])
    return out


def _load(wire: Wire) -> tuple[float, float]:
    feet = _feet(wire)
    return sum(feet[fsr.RIGHT_ID][0]), sum(feet[fsr.LEFT_ID][0])


def _posed(angles: dict[str, float]) -> Wire:
    wire = powered()
    wire.torque_on()
    wire.pose(angles)
    wire.wait(1.0)
    return wire


def test_standing_straight_the_feet_share_the_weight_evenly() -> None:
    wire = powered()
    feet = _feet(wire)
    right, left = sum(feet[fsr.RIGHT_ID][0]), sum(feet[fsr.LEFT_ID][0])
    assert right + left == pytest.approx(WEIGHT_MN, rel=0.01)
    assert right == pytest.approx(left, rel=0.02)
    for cells, x, y in feet.values():
        assert all(c == pytest.approx(WEIGHT_MN / 8, rel=0.05) for c in cells)
        assert x == pytest.approx(127, abs=3) and y == pytest.approx(127, abs=3)


def _rolled(roll: float) -> Wire:
    """Left hip abducted, right adducted by `roll`, soles kept flat: the pelvis goes right."""
    return _posed({"L_hip_roll": roll, "L_ankle_roll": -roll,
                   "R_hip_roll": -roll, "R_ankle_roll": roll})


def test_rolling_both_legs_moves_the_weight_over_one_foot() -> None:
    shares = []
    for roll in (0.0, 4.0, 8.0):
        right, left = _load(_rolled(roll))
        assert right + left == pytest.approx(WEIGHT_MN, rel=0.01)
        shares.append(right / WEIGHT_MN)
    assert shares[0] == pytest.approx(0.5, abs=0.01)
    assert shares[1] > shares[0] + 0.1 and shares[2] > shares[1] + 0.1
    right, left = _load(_rolled(-8.0))               # and the mirror image
    assert left / WEIGHT_MN == pytest.approx(shares[2], abs=0.01)


_CALIBRATION = load_calibration()   # calibration/default.yaml, as the daemon reads it
_DECODERS = {fsr.RIGHT_ID: FootDecoder(_CALIBRATION.fsr.right),
             fsr.LEFT_ID: FootDecoder(_CALIBRATION.fsr.left)}


def _decoded(feet: dict[int, tuple[list[int], int, int]], board: int) -> FootLoad:
    """A board's registers as the daemon decodes them with the default calibration (mm, x toes,
    y robot's left)."""
    cells, x, y = feet[board]
    return _DECODERS[board].decode(b"".join(c.to_bytes(2, "little") for c in cells)
                                   + bytes((x, y)))


def test_the_simulated_boards_axes_are_the_default_calibrations() -> None:
    for side, foot in (("right", _CALIBRATION.fsr.right), ("left", _CALIBRATION.fsr.left)):
        assert BOARD_AXES[side] == (foot.cop_x_sign, foot.cop_y_sign)


def test_rolling_far_enough_unloads_the_other_foot_completely() -> None:
    feet = _feet(_rolled(16.0))
    assert feet[fsr.LEFT_ID] == ([0, 0, 0, 0], fsr.NO_LOAD, fsr.NO_LOAD)
    assert sum(feet[fsr.RIGHT_ID][0]) == pytest.approx(WEIGHT_MN, rel=0.01)
    # the centre of mass has passed the sole's centre: it presses outward (the right foot's right)
    assert _decoded(feet, fsr.RIGHT_ID).cop_y_mm < 0


def test_a_lone_ankle_roll_tilts_its_sole_onto_an_edge() -> None:
    feet = _feet(_posed({"R_ankle_roll": 6}))       # lifts the right sole's outer edge
    assert _decoded(feet, fsr.RIGHT_ID).cop_y_mm > 15.0   # inner (left) edge carries it


def test_a_leg_shortened_by_hip_and_knee_flexion_lifts_its_foot() -> None:
    crouch = {f"{s}_{j}": v for s in "LR" for j, v in
              (("hip_pitch", -25), ("knee", 40), ("ankle_pitch", 15))}
    both = _posed(crouch)
    right, left = _load(both)
    assert right == pytest.approx(left, rel=0.02)
    lifted = _posed(crouch | {"L_hip_pitch": -40, "L_knee": 70, "L_ankle_pitch": 30})
    feet = _feet(lifted)
    assert feet[fsr.LEFT_ID] == ([0, 0, 0, 0], fsr.NO_LOAD, fsr.NO_LOAD)
    assert sum(feet[fsr.RIGHT_ID][0]) == pytest.approx(WEIGHT_MN, rel=0.01)


def test_soles_pitched_apart_stand_on_heel_and_toes() -> None:
    feet = _feet(_posed({"L_ankle_pitch": 12}))      # left toes up relative to the right sole
    assert _decoded(feet, fsr.LEFT_ID).cop_x_mm < -10.0      # the left foot on its heel
    assert _decoded(feet, fsr.RIGHT_ID).cop_x_mm > 25.0      # the right on its toes


def _gait(phase_left: float) -> dict[str, float]:
    """Table 2-like balancing and flexion for both legs (phi_R = phi_L + pi), in degrees."""
    out = {}
    for side, phase in (("L", phase_left), ("R", phase_left + math.pi)):
        wrapped = (phase + math.pi) % (2 * math.pi) - math.pi
        bell = math.exp(-wrapped ** 2 / (2 * (math.pi / 6) ** 2))
        roll = -1 + 10 * math.cos(phase)
        out |= {f"{side}_hip_roll": roll, f"{side}_ankle_roll": -roll,
                f"{side}_hip_pitch": -30 - 20 * bell, f"{side}_knee": 40 + 40 * bell,
                f"{side}_ankle_pitch": 10 + 20 * bell}
    return out


def test_a_walking_pattern_unloads_each_foot_in_its_swing_phase() -> None:
    wire = powered()
    wire.send(ins.write(0xFE, 5, b"\x00"))          # return delay 0, as the daemon sets it
    wire.torque_on()
    omega = 5.236                                   # rad/s, Table 2
    dt = 0.008
    start = wire.now
    records = []
    while wire.now - start < 3 * 2 * math.pi / omega:
        phase = omega * (wire.now - start)
        wire.pose(_gait(phase))
        right, left = _load(wire)
        records.append(((phase + math.pi) % (2 * math.pi) - math.pi, right, left))
        wire.wait(dt - (wire.now - start) % dt)
    settled = records[len(records) // 3:]           # after the first cycle
    # cells below 0.493 N read 0, so a lightly loaded foot loses a little
    assert all(ri + le == pytest.approx(WEIGHT_MN, rel=0.05) for _, ri, le in settled)

    def near(phase: float, target: float) -> bool:  # the servos lag the goals by ~0.15 rad
        return abs((phase - target - 0.15 + math.pi) % (2 * math.pi) - math.pi) < 0.3

    left_swing = [(ri, le) for p, ri, le in settled if near(p, 0.0)]        # phi_L = 0
    right_swing = [(ri, le) for p, ri, le in settled if near(p, math.pi)]   # phi_R = 0
    assert len(left_swing) > 10 and len(right_swing) > 10
    assert max(le for _, le in left_swing) < 0.02 * WEIGHT_MN
    assert min(ri for ri, _ in left_swing) > 0.98 * WEIGHT_MN
    assert max(ri for ri, _ in right_swing) < 0.02 * WEIGHT_MN
    assert min(le for _, le in right_swing) > 0.98 * WEIGHT_MN
    # the left foot is loaded and unloaded once per cycle: two cycles, four changes
    lefts = [le > WEIGHT_MN / 2 for _, _, le in settled]
    assert sum(a != b for a, b in zip(lefts, lefts[1:])) == 4


@pytest.mark.parametrize("direction, axis, sign, gyro", [
    ("forward", "accel_y", -1, "gyro_y"), ("backward", "accel_y", +1, "gyro_y"),
    ("sideways", "accel_x", -1, "gyro_x")])
def test_a_fall_turns_gravity_to_lying_and_the_gyro_reads_the_rotation(
        direction: str, axis: str, sign: int, gyro: str) -> None:
    wire = Wire(robot(power="on", imu_noise="0", fall=f"{direction}@1.0"))
    upright = _imu(wire)
    assert (upright[axis], upright["accel_z"]) == (512, 512 + ONE_G)
    wire.now = 1.0 + FALL_S / 2                    # half-way in time, a quarter of the angle
    midway = _imu(wire)
    tilt = math.pi / 8
    assert midway[axis] == pytest.approx(512 + sign * ONE_G * math.sin(tilt), abs=1)
    assert midway["accel_z"] == pytest.approx(512 + ONE_G * math.cos(tilt), abs=1)
    rate_dps = math.degrees(math.pi * 0.5 / FALL_S)
    assert abs(midway[gyro] - 512) == pytest.approx(rate_dps / GYRO_DPS_PER_COUNT, abs=1)
    wire.now = 1.0 + FALL_S + 0.1                  # lying still
    lying = _imu(wire)
    assert lying[axis] == 512 + sign * ONE_G and lying["accel_z"] == 512
    assert lying["gyro_x"] == lying["gyro_y"] == lying["gyro_z"] == 512
    other = "accel_x" if axis == "accel_y" else "accel_y"
    assert lying[other] == 512


def test_the_fall_saturates_the_gyro_just_before_impact() -> None:
    wire = Wire(robot(power="on", imu_noise="0", fall="forward@0.5"))
    wire.now = 0.5 + FALL_S * 0.99
    assert _imu(wire)["gyro_y"] == cm730.CM730["gyro_y"].limit
