"""Every fault but a fall has its defined answer: each against the simulated bus with the matching
injected fault, each checked in the telemetry record and the exit code: a silent device (kept
and marked stale up to N cycles, beyond N the walk stops), servo error bits (reported per servo,
the walk stops), the USB port vanishing (the loop stops, the port is reopened, the robot comes
back standing idle), SIGTERM/SIGINT while walking, and an unexpected exception in the loop.
"""

from __future__ import annotations

import contextlib
import logging
import signal
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import (CROUCH, DT, LEG_IDS, MODE, config_text, first, has_fault,
                            run_in_process, running, served_robot, stop_this_process, walking)

from darwind.config import load_config
from darwind.control.ctl import Client, ClientError
from darwind.control.jsonrpc import RpcError
from darwind.cpg import Cpg
from darwind.robot.calibration import load_calibration
from darwind.robot.convert import ServoMap
from darwind.robot.joints import CPG_TARGET_JOINTS, JOINTS
from darwind.testing import STOP_TIMEOUT, records_so_far, wait_for
from protocol.errors import StatusError

STALE_CYCLES = load_config().loop.stale_cycles
# The kinematic robot (`--sim` has a MuJoCo body when the [sim] extra is installed): these
# tests are about faults, and a physics robot may also fall over while it walks.
KINEMATIC = "physics=off"
SERVO = 9                    # r_hip_roll: the balancing primitive moves it all the time


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, length) of every run of True in `mask`."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(int(s), int(e - s)) for s, e in zip(starts, ends)]


def test_a_silent_servo_is_held_and_marked_stale_then_beyond_n_cycles_stops_the_walk(
        tmp_path: Path) -> None:
    # servo 9 leaves the bus three times while the robot walks: twice for 6 cycles, a quarter
    # of a step apart (so that one of the two finds its joint moving, whatever phase the walk
    # reached by then: how soon it started depends on the machine), then for 0.8 s
    vanish = f"{SERVO}@5.5-5.548,{SERVO}@5.74-5.788,{SERVO}@6.3-7.1"
    with running(tmp_path, sim_options=f"{KINEMATIC}&vanish={vanish}") as daemon:
        client = daemon.client()
        walking(client, daemon, seconds=1.0)
        records = daemon.wait_records(lambda r: bool(np.any(has_fault(r, "stale_device"))),
                                      30.0, "the stale_device fault")
        status = client.call("status")
        assert status["walking"] is False, status
        assert status["faults"]["stale_device"].endswith(f"device(s) {SERVO}"), status
        with pytest.raises(RpcError, match="stale_device"):
            client.call("walk.start", {})
        daemon.wait_records(lambda r: not r["walking"][-1], 30.0, "the walk to ramp down")
        client.close()
        assert daemon.stop() == 0, daemon.tail()
    records = daemon.final_records()
    bit = 1 << (SERVO - 1)
    stale = (records["stale"] & bit) != 0
    runs = _runs(stale)
    assert len(runs) == 3, runs
    *shorts, (long, n_long) = runs
    moved = 0.0
    for short, n_short in shorts:
        # up to N cycles: the last position is held, marked stale, and the walk goes on
        assert 3 <= n_short <= STALE_CYCLES, runs
        held = records["measured"][short - 1:short + n_short, SERVO - 1]
        assert np.all(held == held[0]), "the silent servo's position was not held"
        moved = max(moved, float(np.ptp(records["target"][short - 1:short + n_short,
                                                          SERVO - 1])))
        window = records[short:short + n_short + 5]
        assert np.all(window["walking"] == 1) and np.all(window["mode"] == MODE["walk"])
    assert moved > 0.1, "the test needs a moving joint to tell held from tracking"
    assert not np.any(has_fault(records[:long], "stale_device"))
    # beyond N: the fault rises on the (N+1)th silent cycle and the walk stops
    assert n_long > STALE_CYCLES + 50, runs
    raised = first(has_fault(records, "stale_device"), "the stale_device fault")
    assert raised == long + STALE_CYCLES, (raised, long)
    assert np.all(records["measured"][long:long + n_long, SERVO - 1]
                  == records["measured"][long - 1, SERVO - 1])
    stopped = raised + first(records["walking"][raised:] == 0, "the walk stopped")
    assert stopped < long + n_long + 10 / DT, "the walk went on"
    # it clears when the servo answers again; the walk does not restart by itself
    cleared = raised + first(~has_fault(records[raised:], "stale_device"), "the fault cleared")
    assert cleared == long + n_long
    assert not np.any(records["walking"][stopped:])
    # the other servos lost at most the cycle in which 9 stalled the chain behind it, each time
    others = records["stale"] & ~np.uint32(bit)
    assert np.count_nonzero(others) <= 3, np.flatnonzero(others)


def _stand_and_walk(client: Client, record: Path) -> None:
    """Wait until the in-process daemon stands, then walk until the record shows a second."""
    wait_for(lambda: client.call("status")["ready"], 60.0, "status to say ready")
    client.call("walk.start", {})
    wait_for(lambda: np.count_nonzero(records_so_far(record)["walking"]) * DT > 1.0, 30.0,
             "a second of walking in the record")


def test_servo_error_bits_are_reported_per_servo_and_stop_the_walk(tmp_path: Path) -> None:
    sock, record = str(tmp_path / "control.sock"), tmp_path / "telemetry.npy"
    config = tmp_path / "daemon.yaml"
    config.write_text(config_text({"loop": {"realtime_priority": 0}}))
    seen: dict[str, object] = {}

    def driver() -> None:
        client = wait_for(lambda: _connect(sock), 60.0, "the socket")
        _stand_and_walk(client, record)
        faults = robot.faults      # two servos start to report errors while walking
        faults.errors[7] = StatusError.OVERLOAD
        faults.errors[12] = StatusError.ANGLE_LIMIT
        seen["status"] = wait_for(lambda: (s := client.call("status"))["faults"].get(
            "servo_error") and not s["walking"] and s, 10.0, "the servo_error fault")
        with pytest.raises(RpcError, match="servo_error"):
            client.call("walk.start", {})
        del faults.errors[7], faults.errors[12]
        wait_for(lambda: "servo_error" not in client.call("status")["faults"], 10.0,
                 "the fault to clear")
        wait_for(lambda: not records_so_far(record)["walking"][-1], 30.0, "the walk to stop")
        client.close()
        stop_this_process()

    with served_robot() as (url, robot):
        code = run_in_process(["--port", url, "--socket", sock, "--record", str(record),
                               "--config", str(config)], driver)
    assert code == 0
    assert seen["status"]["faults"]["servo_error"] == "7: OVERLOAD, 12: ANGLE_LIMIT"
    records = np.load(record)
    raised = first(has_fault(records, "servo_error"), "the servo_error fault")
    assert records["walking"][raised] == 1 and records["mode"][raised] == MODE["walk"]
    assert not np.any(has_fault(records[:raised], "servo_error"))
    stopped = raised + first(records["walking"][raised:] == 0, "the walk stopped")
    assert not np.any(records["walking"][stopped:])


def _connect(path: str) -> Client | None:
    """A connection to the in-process daemon's socket, or None while it is not listening."""
    try:
        return Client(path, timeout=5.0).connect()
    except ClientError:
        return None


def test_the_port_vanishing_stops_the_loop_and_the_robot_returns_standing_idle(
        tmp_path: Path) -> None:
    unplug_at, back_at = 5.0, 6.5
    with running(tmp_path, port=f"dxlsim://unplug?unplug={unplug_at}-{back_at}") as daemon:
        client = daemon.client()
        walking(client, daemon, seconds=1.0)
        client.close()
        # while the port is gone the loop is down (socket calls would wait for it): watch the file
        daemon.wait_records(
            lambda r: np.any(np.diff(r["t"]) > 1.0) and r["mode"][-1] == MODE["idle"]
            and not has_fault(r[-1:], "port_lost")[0], 60.0, "the robot standing idle again")
        client = daemon.client()
        status = client.call("status")
        assert (status["mode"], status["walking"], status["ready"]) == ("idle", False, True)
        client.close()
        assert daemon.stop() == 0, daemon.tail()
    log = daemon.log_text()
    records = daemon.final_records()
    gap = int(np.argmax(np.diff(records["t"]))) + 1
    before, after = records[:gap], records[gap:]
    lost_s = after["t"][0] - before["t"][-1]
    assert back_at - unplug_at <= lost_s < back_at - unplug_at + 3.0, lost_s
    # the time base goes on: cycle numbers jump over the gap, no overruns for it
    assert np.all(np.diff(records["cycle"]) >= 1)
    np.testing.assert_allclose(records["t"], records["cycle"] * DT, atol=1e-6)
    assert after["overruns"][0] - before["overruns"][-1] <= 1
    assert before["walking"][-1] == 1 and before["mode"][-1] == MODE["walk"]
    assert "port lost" in log and "not back yet" in log and "port back" in log, log
    # back in a safe state: standing up from where the servos were, never walking
    assert after["mode"][0] == MODE["starting"] and has_fault(after[:1], "port_lost")[0]
    legs = [i - 1 for i in LEG_IDS]
    jump = np.abs(after["target"][0, legs] - after["measured"][0, legs]).max()
    assert jump < 1.0, f"the first target after the reconnect is {jump:.1f} deg from the servo"
    assert not np.any(after["walking"])
    standing = first(after["mode"] == MODE["idle"], "mode idle after the reconnect")
    assert standing * DT >= 2.0 - DT         # startup.move_s
    assert not np.any(has_fault(after[standing:], "port_lost"))
    for joint, angle in zip(CPG_TARGET_JOINTS, Cpg().offset_posture()):
        assert after["target"][standing, joint.id - 1] == pytest.approx(angle, abs=1e-3)


def test_a_robot_in_its_safe_state_stays_in_it_when_the_port_comes_back(tmp_path: Path) -> None:
    # it falls while standing, then the port goes: back, it must not stand up by itself
    url = "dxlsim://fallen?fall=forward@3.5&unplug=5-6"
    with running(tmp_path, "--duration", "9", port=url, ready=False) as daemon:
        code = daemon.wait_exit(60.0)
    assert code == 0, daemon.tail()
    assert "the robot stays in its safe state" in daemon.log_text(), daemon.tail()
    records = daemon.final_records()
    fell = first(records["mode"] == MODE["safe"], "mode safe")
    gap = int(np.argmax(np.diff(records["t"]))) + 1
    assert records["t"][gap] - records["t"][gap - 1] >= 1.0 and fell < gap
    after = records[gap:]
    assert np.all(after["mode"] == MODE["safe"]) and not np.any(after["walking"])
    assert np.all(has_fault(after, "fall"))
    assert has_fault(after[:1], "port_lost")[0] and not has_fault(after[-1:], "port_lost")[0]
    np.testing.assert_allclose(after["target"][-1], CROUCH, atol=1e-3)


def test_sigterm_or_sigint_while_walking_stops_the_walk_crouches_and_exits_0(
        tmp_path: Path) -> None:
    signals = (signal.SIGTERM, signal.SIGINT)
    with contextlib.ExitStack() as stack:       # one daemon per signal, side by side
        daemons = [stack.enter_context(running(tmp_path / s.name, sim_options=KINEMATIC,
                                               ready=False))
                   for s in signals]
        clients = [d.client() for d in daemons]
        for daemon, client in zip(daemons, clients):
            daemon.wait_ready(client)
            client.call("walk.start", {})
        for daemon, client, signum in zip(daemons, clients, signals):
            daemon.wait_records(lambda r: np.count_nonzero(r["walking"]) * DT > 1.5, 30.0,
                                "1.5 s of walking")
            client.close()
            daemon.proc.send_signal(signum)
        codes = [d.wait_exit(STOP_TIMEOUT) for d in daemons]
    for daemon, code, signum in zip(daemons, codes, signals):
        assert code == 0, f"{signum.name}: exit {code}\n{daemon.tail()}"
        records = daemon.final_records()
        walked = np.flatnonzero(records["mode"] == MODE["walk"])
        safe = first(records["mode"] == MODE["safe"], "mode safe")
        assert len(walked) and walked[-1] == safe - 1, f"{signum.name}: not walk, then safe"
        # the walk ramps down to standing first, then the crouch: never crouching while walking
        assert records["walking"][safe - 1] == 0 and not np.any(records["walking"][safe:])
        assert np.count_nonzero(records["walking"]) * DT > 1.5
        np.testing.assert_allclose(records["target"][-1], CROUCH, atol=1e-3)
        np.testing.assert_allclose(records["measured"][-1], CROUCH, atol=0.5)


@pytest.mark.parametrize("safe_state", ["crouch", "torque_off"])
def test_an_unexpected_exception_in_the_loop_leaves_the_robot_safe_logs_it_and_exits_1(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture,
        safe_state: str) -> None:
    sock, record = str(tmp_path / "control.sock"), tmp_path / "telemetry.npy"
    config = tmp_path / "daemon.yaml"
    config.write_text(config_text({"loop": {"realtime_priority": 0},
                                   "safety": {"safe_state": safe_state}}))
    step = Cpg.step
    calls = {"walking": 0}

    def failing_step(self: Cpg, dt: float, load_left: float, load_right: float):
        if self.walking:
            calls["walking"] += 1
            if calls["walking"] > 100:
                raise RuntimeError("injected: the CPG's step failed")
        return step(self, dt, load_left, load_right)

    monkeypatch.setattr(Cpg, "step", failing_step)

    def driver() -> None:
        client = wait_for(lambda: _connect(sock), 60.0, "the socket")
        wait_for(lambda: client.call("status")["ready"], 60.0, "status to say ready")
        client.call("walk.start", {})
        client.close()

    with caplog.at_level(logging.ERROR):
        with served_robot() as (url, robot):
            code = run_in_process(["--port", url, "--socket", sock, "--record", str(record),
                                   "--config", str(config)], driver)
    assert code == 1
    failures = [r for r in caplog.records if r.exc_info]
    assert len(failures) == 1 and "injected: the CPG's step failed" in str(failures[0].exc_info[1])
    assert "safe state" in failures[0].getMessage()
    records = np.load(record)
    assert records["mode"][-1] == MODE["walk"] and records["walking"][-1] == 1
    servos = [robot.servos[j.id] for j in JOINTS]
    if safe_state == "torque_off":
        assert [s.get("torque_enable") for s in servos] == [0] * len(servos)
        return
    crouch = ServoMap(JOINTS, load_calibration().joint_offsets)
    crouch.encode(list(CROUCH))
    assert [s.get("goal_position") for s in servos] == list(crouch.goals), \
        "the last goals written were not the crouch"
    assert [s.get("torque_enable") for s in servos] == [1] * len(servos)
