"""Start-up against the simulated robot: a missing or wrong device is named in one error and
nothing moves; firmware 29's swapped gain address is used; registers a previous program left
(speed, torque limit, gains) are set by SYNC_WRITE and read back before anything moves; the move
to standing is slow (>= startup.move_s) and speed-limited from wherever the servos are.

The daemon runs in this process (its CLI `run`), on a named in-process simulated robot, so the
test can look at the robot's registers afterwards and pose it beforehand.
"""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import (DT, MODE, config_text, first, run_in_process, served_robot,
                            stop_this_process)

from darwind.config import ConfigError, load_config
from darwind.cpg import Cpg
from darwind.startup import RETURN_DELAY, Device, ServoSetup, servo_frames
from darwind.robot.calibration import load_calibration
from darwind.robot.convert import ServoMap
from darwind.robot.joints import ARM, BY_ID, CPG_TARGET_JOINTS, JOINTS
from darwind.sim import SimConfig, SimulatedRobot, config_from_options, serve
from darwind.testing import records_so_far, wait_for
from protocol.packet import BROADCAST_ID, Instruction, PacketParser
from protocol.tables.mx28 import MX28, mx28_table

EXIT_STARTUP = 3
SERVO = 9


def _start(tmp_path: Path, url: str, caplog: pytest.LogCaptureFixture,
           config: dict | None = None, duration_s: float = 3.0) -> int:
    """`darwind run --port URL --no-socket --duration …` in this process; its exit code (a
    start-up that should fail but does not ends after `duration_s` all the same)."""
    path = tmp_path / "daemon.yaml"
    path.write_text(config_text({"loop": {"realtime_priority": 0}, **(config or {})}))
    with caplog.at_level(logging.INFO):
        return run_in_process(["--port", url, "--no-socket", "--config", str(path),
                               "--duration", str(duration_s)])


def _errors(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]


def _untouched(robot: SimulatedRobot) -> None:
    """No torque anywhere, every goal where the servo is, return delays as the factory set them:
    the daemon neither moved nor configured anything."""
    for servo in robot.servos.values():
        assert servo.get("torque_enable") == 0
        assert servo.get("goal_position") == servo.get("present_position")
        assert servo.get("return_delay_time") == RETURN_DELAY.default


def test_a_missing_servo_is_named_in_one_error_exit_3_and_nothing_moves(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with served_robot(f"vanish={SERVO}") as (url, robot):
        assert _start(tmp_path, url, caplog) == EXIT_STARTUP
    (error,) = _errors(caplog)
    assert f"servo {SERVO} ({BY_ID[SERVO].name}) does not answer PING" in error
    assert len(error.splitlines()) == 2, error      # the heading and one problem
    _untouched(robot)


def test_an_mx28_with_firmware_26_is_named_in_one_error_exit_3_and_nothing_moves(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with served_robot(f"firmware={SERVO}:26") as (url, robot):
        assert _start(tmp_path, url, caplog) == EXIT_STARTUP
    (error,) = _errors(caplog)
    assert f"servo {SERVO} ({BY_ID[SERVO].name}) has firmware 26" in error
    assert "firmware >= 27" in error and len(error.splitlines()) == 2, error
    _untouched(robot)


def test_a_servo_with_firmware_29_starts_with_its_p_gain_at_address_26(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with served_robot(f"firmware={SERVO}:29") as (url, robot):
        code = _start(tmp_path, url, caplog, {"startup": {"p_gain": 40}}, duration_s=0.5)
    assert code == 0 and not _errors(caplog)
    old, new = robot.servos[SERVO], robot.servos[SERVO + 1]
    assert mx28_table(29)["p_gain"].address == 26 == MX28["d_gain"].address
    assert old.memory[26] == 40 and old.memory[28] == MX28["d_gain"].default
    assert new.memory[28] == 40 and new.memory[26] == MX28["d_gain"].default
    assert old.get("torque_enable") == 1


def _leg_stance() -> dict[int, float]:
    """Servo ID -> the CPG's standing angle (Table 2's offsets), for the leg joints."""
    return {j.id: a for j, a in zip(CPG_TARGET_JOINTS, Cpg().offset_posture())}


def _stand_up(tmp_path: Path, robot: SimulatedRobot, caplog: pytest.LogCaptureFixture,
              startup: dict) -> np.ndarray:
    """Run the daemon on `robot` until it stands idle, stop it; its records."""
    record = tmp_path / "telemetry.npy"

    def driver() -> None:
        wait_for(lambda: np.any(records_so_far(record)["mode"] == MODE["idle"]), 60.0,
                 "mode idle")
        stop_this_process()

    path = tmp_path / "daemon.yaml"
    path.write_text(config_text({"loop": {"realtime_priority": 0}, "startup": startup}))
    with caplog.at_level(logging.INFO), serve(robot) as url:
        code = run_in_process(["--port", url, "--no-socket", "--config", str(path),
                               "--record", str(record)], driver)
    assert code == 0 and not _errors(caplog)
    return np.load(record)


@pytest.mark.parametrize("case", ["far: the speed limit sets the time",
                                  "near: startup.move_s sets the time"])
def test_the_start_up_move_is_slow_and_speed_limited_from_wherever_the_servos_are(
        tmp_path: Path, caplog: pytest.LogCaptureFixture, case: str) -> None:
    far = case.startswith("far")
    startup = {"move_s": 2.0, "max_joint_speed_dps": 60.0} if far else {"move_s": 2.5}
    config = load_config().startup
    move_s = startup["move_s"]
    vmax = startup.get("max_joint_speed_dps", config.max_joint_speed_dps)
    robot = SimulatedRobot(SimConfig(), start=time.monotonic())
    rng = np.random.default_rng(11)
    stance = _leg_stance()
    pose = []
    for joint in JOINTS:
        home = stance.get(joint.id, 0.0)
        spread = 100.0 if far else 5.0
        low, high = max(joint.min_deg + 5, home - spread), min(joint.max_deg - 5, home + spread)
        pose.append(float(rng.uniform(low, high)))
    servos = ServoMap(JOINTS, load_calibration().joint_offsets)
    servos.encode(pose)
    for joint, count in zip(JOINTS, servos.goals):
        robot.servos[joint.id].position = float(count)   # where the joint is, switched off
    records = _stand_up(tmp_path, robot, caplog, startup)

    starting = records[records["mode"] == MODE["starting"]]
    measured0 = starting["measured"][0].astype(float)
    np.testing.assert_allclose(measured0, servos.angles(servos.goals), atol=0.1)
    target = records["target"].astype(float)
    # the move starts where the servos are (one cycle of the ease in: well under a degree)
    assert np.abs(target[0] - measured0).max() < 0.1
    standing = first(records["mode"] == MODE["idle"], "mode idle")
    end = target[standing]
    widest = np.abs(end - measured0).max()
    assert (math.pi / 2 * widest / vmax > move_s) == far     # which of the two limits rules
    took = standing * DT
    assert took >= move_s - DT, f"standing after {took:.2f} s"
    assert took >= widest / vmax, f"{widest:.0f} deg in {took:.2f} s"
    expected = max(move_s, math.pi / 2 * widest / vmax)
    assert took == pytest.approx(expected, abs=2 * DT)
    # no joint faster than max_joint_speed_dps: the targets cycle by cycle, exactly; the servos
    # over 80 ms between the times they were read (the cycle's wake-up: deadline + lateness).
    # When a read really happened is known only to the machine's scheduling, a few ms on a busy
    # machine, so the servos are held to half as much again: a servo sent straight to a far goal
    # would run at its own top speed, several times the limit
    speed = np.abs(np.diff(target[:standing + 1], axis=0)).max() / DT
    assert speed <= vmax * 1.001, f"a target moved at {speed:.1f} deg/s"
    span = 10
    measured = records["measured"][:standing + 20].astype(float)
    read_at = (records["t"] + records["lateness_us"] * 1e-6)[:standing + 20]
    servo_speed = (np.abs(measured[span:] - measured[:-span]).max(axis=1)
                   / (read_at[span:] - read_at[:-span])).max()
    assert servo_speed <= 1.5 * vmax, f"a servo moved at {servo_speed:.1f} deg/s"
    if far:
        assert speed > 0.95 * vmax, "the fastest joint should run at the limit"
    for sid, angle in stance.items():
        assert end[sid - 1] == pytest.approx(angle, abs=1e-3)


LEFT_BY_A_TUTORIAL = ("*:moving_speed=5,*:torque_limit=300,*:p_gain=4,*:d_gain=60,"
                      "*:i_gain=9")


def test_registers_a_previous_program_left_are_set_before_anything_moves_and_read_back(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A slow start-up tutorial left every servo at Moving Speed 5 (0.6 rpm), Torque Limit
    300, soft gains, and the power on: the daemon sets them (the framework's values) before
    torque comes on, and the start-up move then keeps up with its targets."""
    robot = SimulatedRobot(config_from_options(
        {"power": ["on"], "leftover": [LEFT_BY_A_TUTORIAL]}), start=time.monotonic())
    assert robot.servos[9].get("moving_speed") == 5
    records = _stand_up(tmp_path, robot, caplog, {"move_s": 2.0})
    for joint in JOINTS:
        servo = robot.servos[joint.id]
        assert servo.get("moving_speed") == 0 and servo.get("torque_limit") == 1023
        p = 8 if joint.limb == ARM else 32
        assert (servo.get("p_gain"), servo.get("i_gain"), servo.get("d_gain")) == (p, 0, 0)
    standing = first(records["mode"] == MODE["idle"], "mode idle")
    lag = np.abs(records["target"][standing].astype(float)
                 - records["measured"][standing + 5].astype(float)).max()
    assert lag < 2.0, f"a joint lagged {lag:.1f} deg behind its target"
    wrote = [r.getMessage() for r in caplog.records if "Torque Limit" in r.getMessage()]
    assert wrote and "Moving Speed 0" in wrote[0]


def test_start_up_writes_go_by_sync_write_to_the_servo_ids_never_by_broadcast() -> None:
    devices = {i: Device(i, "MX-28", MX28.model_number, 30 if i != 9 else 29)
               for i in range(1, 21)}
    gains, motion = servo_frames(devices, tuple(range(1, 21)), ServoSetup())
    parsed = [next(iter(PacketParser(status=False).feed(f))) for f in (gains, motion)]
    for packet, (address, length) in zip(parsed, ((26, 3), (32, 4))):
        assert packet.id == BROADCAST_ID and packet.code == Instruction.SYNC_WRITE
        assert packet.params[:2] == bytes((address, length))
        entries = packet.params[2:]
        ids = list(entries[::length + 1])
        assert ids == list(range(1, 21))          # the servos, and not the CM-730 (200)
    block = {entries_id: parsed[0].params[2 + k * 4 + 1:2 + k * 4 + 4]
             for k, entries_id in enumerate(range(1, 21))}
    assert block[1] == bytes((0, 0, 8))           # an arm: D I P = 0 0 8 at 26 27 28
    assert block[12] == bytes((0, 0, 32))         # a leg
    assert block[9] == bytes((32, 0, 0))          # firmware 29: P at 26, D at 28
    assert parsed[1].params[2:7] == bytes((1, 0, 0, 0xFF, 0x03))   # speed 0, limit 1023


def test_a_start_up_move_shorter_than_2_s_is_refused_naming_the_key(tmp_path: Path) -> None:
    path = tmp_path / "daemon.yaml"
    path.write_text("startup:\n  move_s: 1.5\n")
    with pytest.raises(ConfigError, match=r"startup\.move_s.*2"):
        load_config(path)
