"""`darwind run --sim`: which simulated robot it runs, and the physics robot's camera feeding
vision.

With the [sim] extra, `--sim` is the MuJoCo body with a ball in the scene and its head camera
served to the daemon's own vision process over a Unix socket (darwind.sim.camera); `--kinematic`
or ``--sim-options physics=off`` chooses the register-level robot; without MuJoCo `--sim` falls
back to that one with one warning naming the extra to install. The choice is tested on
darwind.daemon.sim_robot; the physics story on a real `darwind run --sim` subprocess: it stands
up, answers status, and in ball_follow the frames reach vision (the ball seen: the head looks
down at it and the walk follows, no camera_lost, no ball_lost). The daemon owns the robot behind
a dxlsim:// port: it builds it at the first open, hands it to every reopened port, and closes
it at exit, but never one a caller serves it.
"""

from __future__ import annotations

import logging
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest

from daemon_helpers import DT, MODE, fast, has_fault
from darwind import daemon, testing
from darwind.cli import build_parser
from darwind.config import load_config
from darwind.robot.calibration import load_calibration
from darwind.sim import physics, robot_for_url, serve


def _daemon(*argv: str) -> daemon.Daemon:
    """A Daemon for `darwind run ARGV --no-socket`, not running: its port to open by hand."""
    args = build_parser().parse_args(["run", *argv, "--no-socket"])
    return daemon.Daemon(args, load_config(), load_calibration())


def test_a_reopened_sim_port_finds_the_robot_the_daemon_built() -> None:
    for argv in (("--sim", "--kinematic"), ("--port", "dxlsim://?power=on")):
        run = _daemon(*argv)
        try:
            run.open()
            robot = run.port.robot
            robot.servos[3].set("led", 1)
            run.close_port()
            run.open()                    # as after the port vanished
            assert run.port.robot is robot and robot.servos[3].get("led") == 1, argv
        finally:
            run.close_port()
            run.close_sim()


@pytest.mark.physics
def test_the_daemon_closes_the_robot_it_built_and_never_one_a_caller_serves(
        tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    own = tmp_path / "own.sock"              # a robot's head camera: its socket, while it lives
    run = _daemon("--port", f"dxlsim://?power=on&camera_socket={own}")
    run.open()
    run.close_port()
    assert own.exists()
    run.close_sim()
    assert not own.exists(), "the daemon left its robot's camera serving"
    theirs = tmp_path / "served.sock"
    robot = robot_for_url(f"dxlsim://?camera_socket={theirs}", start=time.monotonic())
    try:
        with serve(robot) as url:
            run = _daemon("--port", url)
            run.open()
            assert run.port.robot is robot
            run.close_port()
            run.close_sim()
        assert theirs.exists(), "the daemon closed a robot that was not its own"
    finally:
        robot.close()
    assert not theirs.exists()


def test_without_mujoco_sim_falls_back_to_the_kinematic_robot_and_says_why(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture, tmp_path: Path) -> None:
    monkeypatch.setattr(physics, "available", lambda: False)
    with caplog.at_level(logging.INFO, logger="darwind"):
        choice = daemon.sim_robot("?seed=3", "auto", str(tmp_path))
    assert choice == daemon.SimChoice("dxlsim://?seed=3", False, "")
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "MuJoCo" in warnings[0] and physics.INSTALL_HINT in warnings[0]
    with pytest.raises(ValueError, match=re.escape(physics.INSTALL_HINT)):
        daemon.sim_robot("", "physics")
    with pytest.raises(ValueError, match=re.escape(physics.INSTALL_HINT)):
        daemon.sim_robot("?ball=1,0", "auto")       # the options ask for the body


def test_kinematic_is_chosen_by_flag_or_option_and_refuses_physics_options(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr(physics, "available", lambda: True)
    with caplog.at_level(logging.INFO, logger="darwind"):
        assert daemon.sim_robot("", "kinematic", "/run/x") == daemon.SimChoice(
            "dxlsim://", False, "")
        assert not daemon.sim_robot("?physics=off&seed=1", "auto", "/run/x").physics
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING]
    with pytest.raises(ValueError, match="--kinematic"):
        daemon.sim_robot("?slope=3", "kinematic")


def test_the_physics_robot_gets_a_ball_and_a_camera_socket_unless_the_options_set_them(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(physics, "available", lambda: True)
    choice = daemon.sim_robot("?seed=2", "auto", "/run/x")
    assert choice.physics and choice.camera_socket == "/run/x/camera.sock"
    assert choice.url == ("dxlsim://?physics=on&ball={},{}&camera_socket=/run/x/camera.sock"
                          "&seed=2".format(*daemon.DEFAULT_BALL))
    mine = daemon.sim_robot("?ball=1,0&camera_socket=/tmp/c.sock", "physics", "/run/x")
    assert mine.url == "dxlsim://?physics=on&ball=1,0&camera_socket=/tmp/c.sock"
    assert mine.camera_socket == "/tmp/c.sock"
    assert daemon.sim_robot("", "physics", None).camera_socket == ""   # --camera was given


@pytest.mark.physics
def test_run_sim_stands_on_the_physics_body_and_its_camera_feeds_vision(tmp_path: Path) -> None:
    pytest.importorskip("mujoco")
    with testing.daemon(tmp_path, "--sim", config=fast()) as proc:
        client = proc.client()
        status = client.call("status")
        assert status["mode"] == "idle" and status["torque"], status
        log = proc.log_text()
        assert "simulated robot: MuJoCo physics body, head camera on" in log, proc.tail()
        camera = re.search(r"head camera on (\S+)", log).group(1)
        assert f"vision: camera sim:{camera}" in log
        # this model falls walking with phase regulation on (README); the story here is vision's
        client.call("regulation.set", {"enabled": False})
        client.call("mode.set", {"mode": "ball_follow"})
        start = client.call("status")["cycles"]

        def following(r: np.ndarray) -> bool:
            window = r[r["cycle"] >= start]
            seen = window[(window["mode"] == MODE["ball_follow"]) & (window["compass"] > 0.5)]
            return len(seen) * DT > 1.0 and float(window["head"][:, 1].min()) < -5.0

        records = proc.wait_records(following, 60.0, "the head looking down at the ball and "
                                    "the walk following it")
        window = records[records["cycle"] >= start]
        # from the first cycle it follows the ball (vision has seen it) the camera stays: a first
        # frame that a busy machine renders late may raise camera_lost before that, and clear it
        followed = int(np.flatnonzero((window["mode"] == MODE["ball_follow"])
                                      & (window["compass"] > 0.5))[0])
        assert not np.any(has_fault(window[followed:], "camera_lost")), proc.tail()
        assert not np.any(has_fault(window[followed:], "ball_lost"))
        status = client.call("status")
        assert "camera_lost" not in status["faults"] and "ball_lost" not in status["faults"]
        client.close()
        assert proc.stop() == 0, proc.tail()
    assert not os.path.exists(os.path.dirname(camera)), "the camera socket outlived the daemon"
    assert "Traceback" not in proc.log_text()


def test_the_loop_gets_start_ups_devices_so_a_motions_gains_go_to_each_firmwares_addresses(
        ) -> None:
    # an MX-28 before firmware 30 keeps P at 26 where later ones keep D: a motion's gains
    # written by the later layout would set that servo's D to the motion's P
    run = _daemon("--port", "dxlsim://?power=on&firmware=3:29")
    try:
        loop = run.start_robot(run.open())
        assert loop.devices[3].firmware == 29 and loop.devices[4].firmware >= 30
        assert loop.devices[3].table["p_gain"].address == 26
        assert loop.devices[4].table["p_gain"].address == 28
    finally:
        run.close_port()
        run.close_sim()
