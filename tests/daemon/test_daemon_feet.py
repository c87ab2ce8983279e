"""The foot boards are optional, as on a stock robot (daemon.yaml `feet`): without them the
daemon says so in one log line, walks open loop with phase regulation off, and `status` and
telemetry say so; a board still at its factory ID 100 is named with the command that sets it
up; `feet: required` refuses to start without them; `darwind feet` finds a new board at ID 100
and 57,600 baud and makes it a foot."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import DT, config_text, run_in_process, served_robot, stop_this_process

from darwind.cli import main as darwind_main
from darwind.control.ctl import Client
from darwind.control.jsonrpc import RpcError
from darwind.testing import records_so_far, wait_for
from protocol.tables import fsr

EXIT_STARTUP = 3


def _config(tmp_path: Path, feet: str) -> Path:
    path = tmp_path / "daemon.yaml"
    path.write_text(config_text({"loop": {"realtime_priority": 0}}) + f"feet: {feet}\n")
    return path


def _feet_lines(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.getMessage().startswith("foot boards")]


def _walk_without_feet(tmp_path: Path, url: str, caplog: pytest.LogCaptureFixture
                       ) -> tuple[int, dict, str, np.ndarray]:
    """Run the daemon on `url` (feet: optional), walk 2 s, try to switch regulation on; the
    exit code, status while walking, the refusal's message and the telemetry."""
    sock, record = tmp_path / "control.sock", tmp_path / "telemetry.npy"
    seen: dict = {}

    def driver() -> None:
        wait_for(sock.exists, 60.0, "the command socket")
        client = Client(str(sock))
        client.connect()
        wait_for(lambda: client.call("status", {})["ready"], 60.0, "ready")
        client.call("walk.start", {})
        wait_for(lambda: np.count_nonzero(records_so_far(record)["walking"]) * DT >= 2.0, 60.0,
                 "2 s of walking in the record")
        seen["status"] = client.call("status", {})
        try:
            client.call("regulation.set", {"enabled": True})
        except RpcError as exc:
            seen["refused"] = str(exc)
        client.close()
        stop_this_process()

    with caplog.at_level(logging.INFO):
        code = run_in_process(["--port", url, "--config", str(_config(tmp_path, "optional")),
                               "--socket", str(sock), "--record", str(record)], driver)
    return code, seen["status"], seen.get("refused", ""), np.load(record)


def test_a_robot_without_foot_boards_walks_open_loop_and_says_so(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    code, status, refused, records = _walk_without_feet(
        tmp_path, "dxlsim://?feet=none", caplog)
    assert code == 0
    (line,) = _feet_lines(caplog)                      # one log line
    assert "left (112) and right (111) do not answer" in line
    assert "open loop, phase regulation off" in line and "darwind feet scan" in line
    assert status["feet"] == {"read": False, "regulation": False, "note": line}
    assert status["walking"] and status["mode"] == "walk" and not status["faults"]
    assert "phase regulation needs the foot boards" in refused
    walking = records[records["walking"] == 1]
    assert len(walking) * DT > 1.5
    assert np.all(records["feet"] == 0) and np.all(records["events"] == 0)
    assert np.ptp(walking["phase"][:, 0]) > 3.0        # the oscillators ran: it walked


def test_a_board_left_at_its_factory_id_100_is_named_with_the_command_that_sets_it_up(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    url = "dxlsim://?fsr_id=left:100"
    code, status, _, records = _walk_without_feet(tmp_path, url, caplog)
    assert code == 0
    (line,) = _feet_lines(caplog)
    assert "left (112) does not answer at 1 Mbps (right (111) does)" in line
    assert "a foot board answers at ID 100 at 1,000,000 baud" in line
    assert f"darwind feet assign --port {url} --side left|right --id 100" in line
    assert not status["feet"]["read"] and np.all(records["feet"] == 0)


def test_feet_required_refuses_to_start_without_them(
        tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO), served_robot("feet=right") as (url, robot):
        code = run_in_process(["--port", url, "--no-socket", "--config",
                               str(_config(tmp_path, "required")), "--duration", "3"])
    assert code == EXIT_STARTUP
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert "foot boards: left (112) does not answer" in errors[0]
    assert "feet: required" in errors[0]
    assert all(s.get("torque_enable") == 0 for s in robot.servos.values())


def test_feet_off_reads_no_board_and_asks_for_none(tmp_path: Path,
                                                   caplog: pytest.LogCaptureFixture) -> None:
    record = tmp_path / "telemetry.npy"
    with caplog.at_level(logging.INFO), served_robot() as (url, robot):
        code = run_in_process(["--port", url, "--no-socket", "--config",
                               str(_config(tmp_path, "off")), "--record", str(record),
                               "--duration", "1.5"])
    assert code == 0 and not [r for r in caplog.records if r.levelno >= logging.WARNING
                              and "foot" in r.getMessage()]
    records = np.load(record)
    assert len(records) > 10 and np.all(records["feet"] == 0)
    assert np.all(records["load"] == 0.0)          # nothing read from the boards
    assert robot.fsr                               # though they are fitted


def test_feet_scan_finds_a_new_board_at_57600_and_assign_makes_it_the_left_foot(
        capsys: pytest.CaptureFixture) -> None:
    with served_robot("feet=left&fsr_id=left:100&fsr_baud=left:57600") as (url, robot):
        assert darwind_main(["feet", "scan", "--port", url]) == 0
        out = capsys.readouterr().out
        assert "a foot board at ID 100 at 57,600 baud" in out
        assert f"darwind feet assign --port {url} --side left|right --id 100 --baud 57600" in out
        assert darwind_main(["feet", "assign", "--port", url, "--side", "left"]) == 0
        assert "left foot board: ID 112 at 1,000,000 baud" in capsys.readouterr().out
        board = robot.fsr["left"]
        assert board.id == fsr.LEFT_ID and board.get("baud_rate") == 1
        assert robot.cm730.get("baud_rate") == 1             # the CM-730 is back at 1 Mbps
        assert darwind_main(["feet", "scan", "--port", url]) == 0
        assert "left foot board: ID 112 at 1,000,000 baud" in capsys.readouterr().out
        # the right ID is free, but there is no board at ID 100 any more: nothing changes
        assert darwind_main(["feet", "assign", "--port", url, "--side", "right"]) == 1
        assert "no foot board answers at ID 100" in capsys.readouterr().err


def test_assign_refuses_an_id_that_is_taken(capsys: pytest.CaptureFixture) -> None:
    with served_robot("fsr_id=right:100") as (url, robot):
        assert darwind_main(["feet", "assign", "--port", url, "--side", "left",
                             "--baud", "1000000"]) == 1
        assert "ID 112 (left foot) already answers" in capsys.readouterr().err
        assert robot.fsr["right"].id == 100
