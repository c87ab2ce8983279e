"""Every socket method against a running `darwind run --sim`, through darwinctl and as raw
JSON-RPC, each checked where it matters: in the telemetry record the daemon wrote.

A raw command is sent between two `status` calls in one batch (``Client.applied``), which brackets
the cycle it ran in; its effect must show in the record of the second status's cycle at the latest.
A darwinctl command is bracketed by status calls on a raw connection the same way, only wider.
"""

from __future__ import annotations

import io
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from daemon_helpers import MODE, applied, at_cycle, between, mode_of
from darwind import __version__
from darwind.control import ctl
from darwind.control.ctl import Client, ClientError
from darwind.control.jsonrpc import COMMAND_FAILED, RpcError
from darwind.control.methods import PROTOCOL_VERSION, WATCH_FIELDS
from darwind.robot.joints import BY_NAME
from darwind.robot.postures import POSTURES
from darwind.telemetry.record import FAULT_BITS, FIELDS
from darwind.testing import Daemon, wait_for

pytestmark = pytest.mark.e2e

LEG_PITCH = [BY_NAME[n].id - 1 for n in ("l_hip_pitch", "r_hip_pitch", "l_knee", "r_knee")]
HEAD = [BY_NAME["head_pan"].id - 1, BY_NAME["head_tilt"].id - 1]
MECHANISMS = ("a_adv", "a_del", "b_adv", "b_del")
CYCLE_S = 0.008


def darwinctl(daemon: Daemon, *argv: str) -> tuple[int, str, str]:
    """darwinctl in this process (its main(), as the entry point calls it)."""
    out, err = io.StringIO(), io.StringIO()
    code = ctl.main(["--socket", daemon.socket, *argv], out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def darwinctl_process(daemon: Daemon, *argv: str) -> subprocess.CompletedProcess[str]:
    """darwinctl as a separate program, exactly as a person types it."""
    return subprocess.run([sys.executable, "-m", "darwind.control.ctl", "--socket",
                           daemon.socket, *argv], capture_output=True, text=True, timeout=30)


def ctl_applied(daemon: Daemon, rpc: Client, *argv: str) -> tuple[int, str, int]:
    """A darwinctl command between two raw status calls: (cycle before, its output, cycle after)."""
    before = rpc.call("status")["cycles"]
    code, out, err = darwinctl(daemon, *argv)
    assert code == 0, (argv, out, err)
    return before, out, rpc.call("status")["cycles"]


def unwrapped_phases(records: np.ndarray) -> np.ndarray:
    return np.unwrap(records["phase"].astype(float), axis=0)


def test_status_hello_and_darwinctl_status(daemon: Daemon, rpc: Client) -> None:
    hello = {"daemon": "darwind", "version": __version__, "protocol": PROTOCOL_VERSION}
    with Client(daemon.socket).connect(greeting=False) as raw:
        assert raw.receive() == {"jsonrpc": "2.0", "method": "hello", "params": hello}
    assert rpc.hello == hello
    status = rpc.call("status")
    assert status["mode"] == "idle" and status["ready"] and status["torque"]
    assert status["faults"] == {} and status["cycles"] > 0
    shown = darwinctl_process(daemon, "status")
    assert shown.returncode == 0, shown.stderr
    lines = shown.stdout.splitlines()
    assert lines[0] == f"darwind {__version__} (protocol {PROTOCOL_VERSION}) at {daemon.socket}"
    assert any(line.split() == ["mode", "idle"] for line in lines), shown.stdout
    code, out, _ = darwinctl(daemon, "status", "--json")
    assert code == 0 and set(json.loads(out)) == set(status)


def test_walk_start_set_stop_move_the_legs_from_the_next_cycle(daemon: Daemon,
                                                               rpc: Client) -> None:
    daemon.records_through(rpc.call("status")["cycles"] + 25)     # 25 cycles standing first
    c0, result, c1 = applied(rpc, "walk.start")
    assert result == {"walking": True, "mode": "walk"}
    records = daemon.records_through(c1 + 125)
    idle = between(records, c0 - 25, c0 - 1)
    assert len(idle) and set(idle["mode"]) == {MODE["idle"]} and not idle["walking"].any()
    assert np.ptp(idle["phase"], axis=0).max() == 0.0          # phases frozen while standing
    first = at_cycle(records, c1)
    assert mode_of(first) == "walk" and first["walking"] == 1
    walking = between(records, c1, c1 + 125)
    advance = np.diff(unwrapped_phases(walking), axis=0)
    assert (advance >= -1e-6).all() and advance.sum(axis=0).min() > 2.0   # rad in 1 s
    assert np.ptp(walking["target"][:, LEG_PITCH], axis=0).min() > 2.0   # deg: legs swing
    assert np.ptp(walking["measured"][:, LEG_PITCH], axis=0).min() > 1.0  # and servos follow

    # walk.set through darwinctl, as the README spells it; then raw, two at once
    c0, out, c1 = ctl_applied(daemon, rpc, "walk", "--compass", "8")
    assert dict(line.split() for line in out.splitlines()) == {
        "compass": "8", "turn": "0", "lateral": "0", "omega": "5.236"}
    records = daemon.records_through(c1)
    assert at_cycle(records, c1)["compass"] == 8.0
    c0, result, c1 = applied(rpc, "walk.set", {"compass": 5, "turn": -3})
    assert result == {"compass": 5.0, "turn": -3.0, "lateral": 0.0, "omega": 5.236}
    records = daemon.records_through(c1)
    assert at_cycle(records, c0 - 1)["compass"] == 8.0
    assert (at_cycle(records, c1)["compass"], at_cycle(records, c1)["turn"]) == (5.0, -3.0)
    code, out, err = darwinctl(daemon, "walk", "--set", "A_hip=12", "--json")
    assert code == 0 and json.loads(out)["A_hip"] == 12.0, err

    # walk.stop: the amplitudes ramp down, then the phases freeze
    c0, out, c1 = ctl_applied(daemon, rpc, "walk", "stop")
    assert out.split() == ["walking", "no"]
    wait_for(lambda: rpc.call("status")["stopped"], 30.0, "the walk to ramp down")
    end = rpc.call("status")["cycles"] + 20
    records = daemon.records_through(end)
    assert at_cycle(records, end)["walking"] == 0 and mode_of(at_cycle(records, end)) == "walk"
    assert np.ptp(between(records, end - 20, end)["phase"], axis=0).max() == 0.0
    assert rpc.call("walk.stop") == {"walking": False}
    rpc.call("walk.set", {"turn": 0})


def test_gait_preset_loads_the_paper_table(daemon: Daemon, rpc: Client) -> None:
    rpc.call("walk.set", {"compass": 3})
    c0, result, c1 = applied(rpc, "gait.preset", {"name": "table1"})
    assert result == {"preset": "table1", "compass": 8.0, "turn": 0.0, "lateral": 0.0,
                      "omega": 4.9}
    records = daemon.records_through(c1)
    assert at_cycle(records, c0 - 1)["compass"] == 3.0 and at_cycle(records, c1)["compass"] == 8.0
    assert rpc.call("status")["preset"] == "table1"
    code, out, _ = darwinctl(daemon, "preset", "table2")
    assert code == 0 and ["preset", "table2"] in [line.split() for line in out.splitlines()]
    status = rpc.call("status")
    assert status["preset"] == "table2" and status["command"]["compass"] == 9.0


@pytest.mark.parametrize("mode", ["walk", "ball_follow", "head_manual", "idle"])
def test_mode_set_each_mode(daemon: Daemon, rpc: Client, mode: str) -> None:
    c0, result, c1 = applied(rpc, "mode.set", {"mode": mode})
    assert result == {"mode": mode}
    assert mode_of(at_cycle(daemon.records_through(c1), c1)) == mode
    other = "walk" if mode == "idle" else "idle"
    c0, out, c1 = ctl_applied(daemon, rpc, "mode", other)
    assert out.split() == ["mode", other]
    assert mode_of(at_cycle(daemon.records_through(c1), c1)) == other


def test_head_set_points_the_head_and_ball_following_refuses_it(daemon: Daemon,
                                                                rpc: Client) -> None:
    rpc.call("mode.set", {"mode": "head_manual"})
    c0, result, c1 = applied(rpc, "head.set", {"pan": 20, "tilt": -10})
    assert result == {"pan": 20.0, "tilt": -10.0}
    records = daemon.records_through(c1 + 1)
    assert list(at_cycle(records, c1)["head"]) == [20.0, -10.0]
    assert list(at_cycle(records, c1 + 1)["target"][HEAD]) == [20.0, -10.0]
    c0, out, c1 = ctl_applied(daemon, rpc, "head", "--pan", "-15", "--tilt", "5")
    assert dict(line.split() for line in out.splitlines()) == {"pan": "-15", "tilt": "5"}
    assert list(at_cycle(daemon.records_through(c1), c1)["head"]) == [-15.0, 5.0]
    rpc.call("mode.set", {"mode": "ball_follow"})
    with pytest.raises(RpcError) as refused:
        rpc.call("head.set", {"pan": 0})
    assert refused.value.code == COMMAND_FAILED and "ball following drives the head" in \
        refused.value.message
    code, _, err = darwinctl(daemon, "head", "--pan", "0")
    assert code == ctl.EXIT_ERROR and "ball following drives the head" in err


def test_torque_off_goes_limp_in_the_safe_state_and_on_holds(daemon: Daemon,
                                                             rpc: Client) -> None:
    c0, out, c1 = ctl_applied(daemon, rpc, "torque", "off")
    assert dict(line.split() for line in out.splitlines()) == {"torque": "no", "mode": "safe"}
    assert mode_of(at_cycle(daemon.records_through(c1), c1)) == "safe"
    status = rpc.call("status")
    assert not status["torque"] and status["mode"] == "safe"
    with pytest.raises(RpcError, match="cannot walk in mode 'safe'"):
        rpc.call("walk.start")
    c0, result, c1 = applied(rpc, "torque.set", {"enabled": True})
    assert result == {"torque": True, "mode": "safe"}
    assert rpc.call("status")["torque"]


def test_posture_crouch_then_stance(daemon: Daemon, rpc: Client) -> None:
    now = rpc.call("status")["cycles"]
    standing = at_cycle(daemon.records_through(now), now)["target"].copy()
    c0, result, c1 = applied(rpc, "posture.set", {"name": "crouch"})
    assert result == {"posture": "crouch"}
    crouch = np.array([POSTURES["crouch"][name] for name in sorted(
        POSTURES["crouch"], key=lambda n: BY_NAME[n].id)])
    done = c1 + round(1.5 / CYCLE_S) + 2
    records = daemon.records_through(done)
    assert np.abs(at_cycle(records, c1)["target"] - standing).max() > 0.0   # moving already
    assert np.allclose(at_cycle(records, done)["target"], crouch, atol=1e-3)
    c0, out, c1 = ctl_applied(daemon, rpc, "posture", "stance")
    assert out.split() == ["posture", "stance"]
    done = c1 + round(1.5 / CYCLE_S) + 2
    assert np.allclose(at_cycle(daemon.records_through(done), done)["target"], standing,
                       atol=1e-3)


def _mechanisms(result: dict[str, object]) -> dict[str, object]:
    return {m: result[m] for m in MECHANISMS}


def test_regulation_set_per_mechanism_and_its_parameters(daemon: Daemon,
                                                         rpc: Client) -> None:
    result = rpc.call("regulation.set", {"enabled": False, "mechanism": "b_del"})
    assert _mechanisms(result) == {"a_adv": True, "a_del": True, "b_adv": True, "b_del": False}
    code, out, _ = darwinctl(daemon, "regulation", "on", "--mechanism", "b_del", "--json")
    assert code == 0 and all(_mechanisms(json.loads(out)).values())
    result = rpc.call("regulation.set", {"enabled": True, "tau_adv": 300, "tau_del": 40})
    assert (result["tau_adv"], result["tau_del"]) == (300.0, 40.0)
    code, out, _ = darwinctl(daemon, "regulation", "on", "--set", "tau_adv=250", "--json")
    assert code == 0 and json.loads(out)["tau_adv"] == 250.0
    # all off, then one on: only that one
    code, out, _ = darwinctl(daemon, "regulation", "off", "--json")
    assert code == 0 and not any(_mechanisms(json.loads(out)).values())
    result = rpc.call("regulation.set", {"enabled": True, "mechanism": "a_adv"})
    assert _mechanisms(result) == {"a_adv": True, "a_del": False, "b_adv": False, "b_del": False}
    # while walking with regulation off no event fires; switched on, the feet trigger it
    rpc.call("regulation.set", {"enabled": False})
    c0, _, c1 = applied(rpc, "walk.start")
    quiet = between(daemon.records_through(c1 + 250), c1, c1 + 250)
    assert not quiet["events"].any()
    c0, result, c1 = applied(rpc, "regulation.set", {"enabled": True})
    assert all(_mechanisms(result).values())
    events = between(daemon.records_through(c1 + 375), c1, c1 + 375)["events"]
    assert events.any(), "no phase-regulation event in 3 s of walking"


def test_calibration_reload_applies_a_valid_file_and_names_the_key_of_a_bad_one(
        daemon: Daemon, rpc: Client, calibration_file) -> None:
    calibration_file.write_text("imu:\n  gyro_bias_counts: {x: 522.0, y: 512.0, z: 512.0}\n")
    c0, result, c1 = applied(rpc, "calibration.reload")
    assert result == {"file": str(calibration_file)}
    records = daemon.records_through(c1 + 100)
    before = between(records, c0 - 100, c0 - 1)["gyro"][:, 0].mean()
    after = between(records, c1, c1 + 100)["gyro"][:, 0].mean()
    assert after - before == pytest.approx(-10 * 0.9765625, abs=1.5)   # 10 counts more bias
    calibration_file.write_text("imu:\n  gyro_bias_count: {x: 512.0, y: 512.0, z: 512.0}\n")
    with pytest.raises(RpcError) as bad:
        rpc.call("calibration.reload")
    assert bad.value.code == COMMAND_FAILED
    assert f"{calibration_file}:2: imu.gyro_bias_count: unknown key" in bad.value.message
    assert "did you mean 'gyro_bias_counts'" in bad.value.message
    assert bad.value.data["problems"][0]["key"] == "imu.gyro_bias_count"
    code, _, err = darwinctl(daemon, "calibration", "reload")
    assert code == ctl.EXIT_ERROR and "imu.gyro_bias_count: unknown key" in err
    # refused: the calibration in force is still the valid one
    now = rpc.call("status")["cycles"]
    kept = between(daemon.records_through(now), now - 50, now)["gyro"][:, 0].mean()
    assert kept == pytest.approx(after, abs=1.5)


def _notifications(client: Client, subscription: int, count: int
                   ) -> list[tuple[float, dict[str, object]]]:
    """The next `count` telemetry notifications of `subscription`, with their arrival times."""
    notes = []
    for message in client.notifications():
        assert message["method"] == "telemetry", message
        assert message["params"]["subscription"] == subscription, message
        notes.append((time.monotonic(), message["params"]["record"]))
        if len(notes) == count:
            return notes
    raise AssertionError("the notifications ended")


def test_telemetry_subscribe_at_the_asked_rate_and_unsubscribe(daemon: Daemon) -> None:
    with daemon.client() as rpc:
        sub = rpc.call("telemetry.subscribe", {"fields": ["cycle", "mode", "phase"], "rate": 20})
        assert sub == {"subscription": sub["subscription"], "fields": ["cycle", "mode", "phase"],
                       "rate": 20.0}
        notes = _notifications(rpc, sub["subscription"], 40)       # 2 s at 20 Hz
        assert all(set(record) == {"cycle", "mode", "phase"} for _, record in notes)
        cycles = np.diff([record["cycle"] for _, record in notes])
        assert np.median(cycles) == pytest.approx(6.25, abs=1.5)   # 125 Hz / 20 Hz
        assert notes[-1][1]["mode"] == "idle"
        everything = rpc.call("telemetry.subscribe", {"rate": 50})
        assert everything["fields"] == [name for name, _, _ in FIELDS]
        response = rpc.request("telemetry.unsubscribe", {})
        assert sorted(response["result"]["unsubscribed"]) == sorted(
            [sub["subscription"], everything["subscription"]])
        rpc.set_timeout(0.5)       # nothing more comes: half a second of silence stands for it
        with pytest.raises(ClientError, match="no answer from darwind within 0.5 s"):
            rpc.receive()
    code, out, _ = darwinctl(daemon, "watch", "--count", "3", "--rate", "10")
    lines = out.splitlines()
    assert code == 0 and len(lines) == 3
    assert all(line.startswith("mode idle (cpg) | phase L ") and " | late " in line
               for line in lines)
    code, out, _ = darwinctl(daemon, "watch", "--count", "2", "--json")
    assert code == 0 and [set(json.loads(line)) for line in out.splitlines()] == \
        [set(WATCH_FIELDS)] * 2
    code, out, _ = darwinctl(daemon, "call", "telemetry.unsubscribe", "--json")
    assert code == 0 and json.loads(out) == {"unsubscribed": []}


@pytest.mark.perf
def test_telemetry_arrives_at_the_asked_rate_in_wall_time(daemon: Daemon) -> None:
    with daemon.client() as rpc:
        sub = rpc.call("telemetry.subscribe", {"fields": ["cycle"], "rate": 20})
        notes = _notifications(rpc, sub["subscription"], 40)
    gaps = np.diff([t for t, _ in notes])
    assert np.median(gaps) == pytest.approx(0.05, abs=0.01), gaps


@pytest.mark.perf
def test_a_batched_command_is_applied_within_two_cycles(daemon: Daemon, rpc: Client) -> None:
    # 10 batches of 3 requests: within the socket's burst of 50 requests, so none is refused
    spans = [c1 - c0 for c0, _, c1 in (applied(rpc, "walk.set", {"turn": 0}) for _ in range(10))]
    assert max(spans) <= 2, spans


def test_estop_is_the_safe_state_at_the_next_cycle(daemon: Daemon, rpc: Client) -> None:
    rpc.call("walk.start")
    c0, result, c1 = applied(rpc, "estop")
    assert result == {"mode": "safe", "safe_state": "crouch"}
    records = daemon.records_through(c1 + 100)
    assert mode_of(at_cycle(records, c0 - 1)) == "walk"
    safe = at_cycle(records, c1)
    assert mode_of(safe) == "safe" and safe["faults"] & FAULT_BITS["estop"]
    assert safe["walking"] == 0
    assert set(between(records, c1, c1 + 100)["mode"]) == {MODE["safe"]}
    assert rpc.call("status")["faults"] == {"estop": "emergency stop requested"}
    with pytest.raises(RpcError) as refused:
        rpc.call("walk.start")
    assert refused.value.message == ("walk.start: cannot walk in mode 'safe': set mode idle "
                                     "first to stand up")
    shown = darwinctl_process(daemon, "estop")
    assert shown.returncode == 0 and "safe_state  crouch" in shown.stdout, shown.stderr
    # leaving the safe state: stand up, then the mode asked for
    result = rpc.call("mode.set", {"mode": "walk"})
    assert result == {"mode": "starting", "then": "walk"}
    wait_for(lambda: rpc.call("status")["mode"] == "walk", 30.0, "standing up again")
    assert rpc.call("status")["faults"] == {}
