"""`darwind vision detect` and `darwind calibrate ball`, through their argparse entries."""

from __future__ import annotations

import argparse
import json
import sys

import cv2
import pytest
import yaml

from darwind.calibrate import cli as calibrate
from darwind.robot.calibration import load_calibration
from darwind.vision import cli
from darwind.vision.spec import SyntheticBall, SyntheticScene, hsv_colour
from vision_helpers import render


def run(argv: list[str]) -> int:
    """Parse argv the way darwind.cli does (register + func) and run it."""
    parser = argparse.ArgumentParser(prog="darwind")
    commands = parser.add_subparsers(dest="command")
    cli.register(commands)
    calibrate.register(commands)
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture
def frames(tmp_path):
    """A PNG with a red ball at (90, 70), a JPEG with a green ball at (230, 150), a PNG without."""
    red = render(SyntheticScene(balls=(SyntheticBall(90.0, 70.0, 15.0),), seed=1)).image
    green_ball = SyntheticBall(230.0, 150.0, 15.0, hsv_colour(120, 80, 70))
    green = render(SyntheticScene(balls=(green_ball,), seed=2)).image
    empty = render(SyntheticScene(balls=(), seed=3)).image
    paths = {"red": tmp_path / "red.png", "green": tmp_path / "green.jpg",
             "empty": tmp_path / "empty.png"}
    for key, image in (("red", red), ("green", green), ("empty", empty)):
        assert cv2.imwrite(str(paths[key]), image)
    return paths


def test_detect_json(frames, capsys) -> None:
    assert run(["vision", "detect", str(frames["red"]), str(frames["empty"]), "--json"]) == 0
    lines = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [line["file"] for line in lines] == [str(frames["red"]), str(frames["empty"])]
    ball = lines[0]["ball"]
    assert ball["centre_px"] == pytest.approx([90.0, 70.0], abs=1.0)
    assert ball["radius_px"] == pytest.approx(15.0, abs=1.5)
    assert ball["angle_x_deg"] > 0 and ball["angle_y_deg"] > 0  # left of and above the centre
    assert 0.8 < ball["confidence"] <= 1.0
    assert lines[1]["ball"] is None and lines[1]["width"] == 320


def test_detect_text_and_calibration(frames, tmp_path, capsys) -> None:
    assert run(["vision", "detect", str(frames["green"])]) == 0
    assert "no ball" in capsys.readouterr().out  # the default window is red
    calib = tmp_path / "calib.yaml"
    calib.write_text("ball: {hue_deg: 120, hue_tolerance_deg: 15, min_saturation_pct: 40}\n")
    assert run(["vision", "detect", str(frames["green"]), "--calibration", str(calib)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{frames['green']}: ball at (230.") and "confidence" in out


def test_detect_bad_files_name_the_file(frames, tmp_path, capsys) -> None:
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    missing = tmp_path / "missing.png"
    assert run(["vision", "detect", str(junk), str(frames["red"]), str(missing)]) == 1
    captured = capsys.readouterr()
    assert f"{junk}: cannot read it as an image" in captured.err
    assert f"{missing}: no such file" in captured.err
    assert "ball at" in captured.out  # the good file in between is still reported


def test_detect_bad_calibration(frames, tmp_path, capsys) -> None:
    calib = tmp_path / "calib.yaml"
    calib.write_text("ball: {hue_deg: 720}\n")
    assert run(["vision", "detect", str(frames["red"]), "--calibration", str(calib)]) == 1
    err = capsys.readouterr().err
    assert f"{calib}:1: ball.hue_deg: 720 is out of range 0.0 .. 360.0 deg" in err


def test_missing_opencv_names_the_extra(frames, monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "cv2", None)  # import cv2 now raises ImportError
    assert run(["vision", "detect", str(frames["red"])]) == 1
    assert "pip install 'darwind[vision]'" in capsys.readouterr().err
    assert run(["calibrate", "ball", "--from", str(frames["red"]), "-o", "x.yaml"]) == 1
    assert "python3-opencv" in capsys.readouterr().err


def test_calibrate_ball_from_a_file_keeps_other_keys(frames, tmp_path, capsys) -> None:
    out = tmp_path / "robot.yaml"
    out.write_text("imu:\n  gyro_bias_counts: {x: 511.0, y: 512.5, z: 513.0}\n"
                   "ball:\n  min_area_pct: 0.2\n")
    assert run(["calibrate", "ball", "--from", str(frames["green"]), "--pixel", "230,152",
                "-o", str(out)]) == 0
    report = capsys.readouterr().out
    assert "detected in 1/1 frame(s)" in report and f"wrote ball: to {out}" in report
    data = yaml.safe_load(out.read_text())
    assert data["imu"] == {"gyro_bias_counts": {"x": 511.0, "y": 512.5, "z": 513.0}}
    assert abs(data["ball"]["hue_deg"] - 120.0) < 4.0
    assert data["ball"]["min_area_pct"] == 0.2  # not learnt: kept from the file
    assert set(data["ball"]) == {"hue_deg", "hue_tolerance_deg", "min_saturation_pct",
                                 "min_value_pct", "min_area_pct", "max_area_pct"}
    assert run(["vision", "detect", str(frames["green"]), "--calibration", str(out), "--json"]) == 0
    centre = json.loads(capsys.readouterr().out)["ball"]["centre_px"]
    assert centre == pytest.approx([230, 150], abs=1.0)


def test_calibrate_ball_from_synthetic_frames_by_region(tmp_path, capsys) -> None:
    out = tmp_path / "new.yaml"
    assert run(["calibrate", "ball", "--from", "synthetic:x=100,y=100,r=25,hue=225,sat=80",
                "--region", "90,90,20,20", "--frames", "4", "-o", str(out)]) == 0
    assert "from 4 frame(s)" in capsys.readouterr().out
    assert abs(load_calibration(out).ball.hue_deg - 225.0) < 4.0
    assert list(yaml.safe_load(out.read_text())) == ["ball"]  # a per-robot file: only what differs


@pytest.mark.parametrize("argv, message", [
    (["--from", "/nonexistent/frames/*.png"], "no file matches"),
    (["--from", "synthetic:r=0"], "r=0.0 must be > 0"),
    (["--from", "synthetic:sat=0", "--pixel", "160,120"], "grey or dark"),
    (["--from", "none"], "no frames"),
    (["--from", "synthetic", "--frames", "0"], "--frames 0"),
])
def test_calibrate_ball_errors(tmp_path, capsys, argv: list[str], message: str) -> None:
    out = tmp_path / "c.yaml"
    assert run(["calibrate", "ball", *argv, "-o", str(out)]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_pixel_and_region_syntax_is_checked(capsys) -> None:
    with pytest.raises(SystemExit):
        run(["calibrate", "ball", "--from", "x.png", "--pixel", "12", "-o", "c.yaml"])
    assert "expected X,Y" in capsys.readouterr().err


def test_calibrate_ball_refuses_a_broken_calibration_file(frames, tmp_path, capsys) -> None:
    out = tmp_path / "robot.yaml"
    out.write_text("camera:\n  gain: 300\n")
    assert run(["calibrate", "ball", "--from", str(frames["red"]), "-o", str(out)]) == 1
    assert f"{out}:2: camera.gain: 300 is out of range" in capsys.readouterr().err
    assert out.read_text() == "camera:\n  gain: 300\n"


def test_ball_calibration_has_one_command() -> None:
    parser = argparse.ArgumentParser(prog="darwind")
    cli.register(parser.add_subparsers(dest="command"))
    with pytest.raises(SystemExit):
        parser.parse_args(["vision", "calibrate-ball", "--from", "x.png", "-o", "c.yaml"])
