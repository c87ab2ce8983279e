"""Ball thresholds: ColorFinder units to OpenCV's, validation, and the calibration file."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
import yaml

from darwind.vision.calibration import (BallThresholds, CalibrationError, load_vision_calibration,
                                        write_ball_thresholds)
from darwind.vision.detect import _hsv_bounds


def colorfinder_accepts(h_deg: np.ndarray, s_pct: np.ndarray, v_pct: np.ndarray,
                        t: BallThresholds) -> np.ndarray:
    """The ROBOTIS ColorFinder rule, written out: strict comparisons, hue wrapping at 360."""
    lo, hi = t.hue_deg - t.hue_tolerance_deg, t.hue_deg + t.hue_tolerance_deg
    hue_ok = np.zeros(h_deg.shape, bool)
    for shift in (-360.0, 0.0, 360.0):
        hue_ok |= (lo < h_deg + shift) & (h_deg + shift < hi)
    return hue_ok & (s_pct > t.min_saturation_pct) & (v_pct > t.min_value_pct)


def test_default_thresholds_are_the_colorfinder_code_defaults() -> None:
    t = BallThresholds()
    assert (t.hue_deg, t.hue_tolerance_deg, t.min_saturation_pct, t.min_value_pct,
            t.min_area_pct, t.max_area_pct) == (356.0, 15.0, 50.0, 10.0, 0.07, 30.0)
    assert t.hue_ranges() == [(171, 179), (0, 5)]  # 342..358° and 0..10°: wraps round 0
    assert (t.min_saturation_code(), t.min_value_code()) == (128, 26)  # > 127.5 and > 25.5
    assert t.area_limits(76800) == pytest.approx((53.76, 23040.0))


@pytest.mark.parametrize("t", [
    BallThresholds(),
    BallThresholds(hue_deg=120.0, hue_tolerance_deg=15.0, min_saturation_pct=45.0, min_value_pct=0.0),
    BallThresholds(hue_deg=0.0, hue_tolerance_deg=15.0),
    BallThresholds(hue_deg=225.0, hue_tolerance_deg=7.0, min_saturation_pct=60.0, min_value_pct=15.0),
    BallThresholds(hue_deg=179.0, hue_tolerance_deg=1.5),
])
def test_opencv_bounds_accept_exactly_what_colorfinder_accepts(t: BallThresholds) -> None:
    h, s, v = np.meshgrid(np.arange(180), np.arange(0, 256, 3), np.arange(0, 256, 5), indexing="ij")
    hsv = np.stack([h, s, v], axis=-1).reshape(-1, 1, 3).astype(np.uint8)
    mask = np.zeros(hsv.shape[:2], np.uint8)
    for lower, upper in _hsv_bounds(t):
        mask |= cv2.inRange(hsv, lower, upper)
    codes = hsv.reshape(-1, 3).astype(np.float64)
    expected = colorfinder_accepts(2.0 * codes[:, 0], codes[:, 1] * 100.0 / 255.0,
                                   codes[:, 2] * 100.0 / 255.0, t)
    assert expected.any() and not expected.all()
    assert np.array_equal(mask.reshape(-1) > 0, expected)


@pytest.mark.parametrize("kwargs, message", [
    ({"hue_deg": 360.0}, r"hue_deg: 360.0 is outside \[0, 360\)"),
    ({"hue_tolerance_deg": 0.0}, r"hue_tolerance_deg: 0.0 is outside \(0, 180\]"),
    ({"min_saturation_pct": -1.0}, "min_saturation_pct"),
    ({"min_area_pct": 5.0, "max_area_pct": 4.0}, r"max_area_pct: 4.0 is outside \(5, 100\]"),
    ({"min_value_pct": float("nan")}, "min_value_pct"),
])
def test_invalid_thresholds_name_key_value_and_range(kwargs: dict, message: str) -> None:
    with pytest.raises(CalibrationError, match=message):
        BallThresholds(**kwargs)


def test_from_mapping_fills_defaults_and_rejects_typos_and_text() -> None:
    assert BallThresholds.from_mapping({"hue_deg": 60}) == BallThresholds(hue_deg=60.0)
    with pytest.raises(CalibrationError, match="ball.hue: unknown key"):
        BallThresholds.from_mapping({"hue": 60})
    with pytest.raises(CalibrationError, match="ball.min_value_pct: expected a number"):
        BallThresholds.from_mapping({"min_value_pct": "ten"})
    with pytest.raises(CalibrationError, match=r"ball.hue_deg: 400.0 is outside"):
        BallThresholds.from_mapping({"hue_deg": 400})


def test_write_keeps_other_keys_and_mode_and_reads_back(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("joints:\n  offsets: {head_pan: 3}\nball:\n  hue_deg: 10\ncamera:\n  gain: 200\n")
    os.chmod(path, 0o640)
    t = BallThresholds(hue_deg=118.5, hue_tolerance_deg=12.0, min_saturation_pct=40.0,
                       min_value_pct=20.0, min_area_pct=0.1, max_area_pct=12.0)
    write_ball_thresholds(path, t)
    data = yaml.safe_load(path.read_text())
    assert data["joints"] == {"offsets": {"head_pan": 3}}
    assert data["camera"] == {"gain": 200}
    assert data["ball"] == {"hue_deg": 118.5, "hue_tolerance_deg": 12.0, "min_saturation_pct": 40.0,
                            "min_value_pct": 20.0, "min_area_pct": 0.1, "max_area_pct": 12.0}
    assert list(data) == ["joints", "ball", "camera"]
    assert os.stat(path).st_mode & 0o777 == 0o640
    loaded = load_vision_calibration(path)
    assert loaded.ball == t and loaded.camera_controls == {"gain": 200.0}
    assert [p.name for p in tmp_path.iterdir()] == ["robot.yaml"]  # no temporary file left


def test_write_creates_a_new_file(tmp_path) -> None:
    path = tmp_path / "new.yaml"
    write_ball_thresholds(path, BallThresholds())
    assert load_vision_calibration(path).ball == BallThresholds()


def test_load_without_vision_sections_gives_defaults(tmp_path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("imu: {gyro_bias: [0, 0, 0]}\n")
    loaded = load_vision_calibration(path)
    assert loaded.ball == BallThresholds() and loaded.camera_controls is None


@pytest.mark.parametrize("text, message", [
    ("- a\n- b\n", "expected a mapping at the top level"),
    ("ball: [1, 2]\n", "ball: expected a mapping"),
    ("camera: {shutter: 3}\n", "camera.shutter: unknown camera control"),
    ("ball: {hue_deg: 10\n", "not valid YAML"),
])
def test_load_errors_name_the_file_and_key(tmp_path, text: str, message: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CalibrationError, match=message) as info:
        load_vision_calibration(path)
    assert "bad.yaml" in str(info.value)
