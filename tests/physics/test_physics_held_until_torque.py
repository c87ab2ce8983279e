"""The physics robot stands where it was put until the host switches torque on: start-up's own
configuration traffic (SYNC_WRITEs of gains, bulk reads) comes before torque, takes as long as the
host needs, and must not let the limp robot collapse before the daemon holds it."""

from __future__ import annotations

import pytest

from darwind.robot.joints import JOINTS
from protocol import instructions as ins
from protocol.tables.mx28 import MX28

pytestmark = pytest.mark.physics

SERVO_IDS = [j.id for j in JOINTS]


def _robot():  # noqa: ANN202 (the simulator needs the [sim] extra to import)
    pytest.importorskip("mujoco")
    from darwind.sim.build import build_robot
    from darwind.sim.config import SimConfig
    return build_robot(SimConfig(physics=True, power=True))


def _gains() -> bytes:
    p = MX28["p_gain"]
    return ins.sync_write(p.address, [(i, bytes([32])) for i in SERVO_IDS])


def _positions() -> bytes:
    reg = MX28["present_position"]
    return ins.bulk_read([(i, reg.address, reg.size) for i in SERVO_IDS])


def _goals_where_they_are(robot) -> bytes:
    reg = MX28["goal_position"]
    here = {i: robot.servos[i].get("present_position") for i in SERVO_IDS}
    return ins.sync_write(reg.address, [(i, here[i].to_bytes(2, "little")) for i in SERVO_IDS])


def _torque_on() -> bytes:
    reg = MX28["torque_enable"]
    return ins.sync_write(reg.address, [(i, b"\x01") for i in SERVO_IDS])


def test_a_slow_start_up_finds_the_robot_upright_when_torque_comes_on() -> None:
    robot = _robot()
    truth = robot.body.body
    upright = truth.truth_upright()
    robot.handle(_gains(), 0.1)          # configuration: broadcast SYNC_WRITE, torque still off
    for k in range(40):                  # two seconds of start-up reads with the servos limp
        robot.handle(_positions(), 0.2 + 0.05 * k)
    held_for = truth.time
    assert held_for > 1.5, "time stood still while the robot was held (the camera would freeze)"
    assert truth.truth_upright() == pytest.approx(upright, abs=1e-4), \
        "the limp robot moved while held"
    robot.handle(_goals_where_they_are(robot), 2.49)   # as the daemon does before torque
    robot.handle(_torque_on(), 2.5)
    for k in range(1, 11):               # a fifth of a second of reads, the servos holding
        robot.handle(_positions(), 2.5 + 0.02 * k)
    assert truth.time == pytest.approx(2.7 - 0.1, abs=0.01), "the body did not follow the bus clock"
    assert truth.truth_upright() > 0.99, "the robot fell as soon as it was held"
