"""Vision's side of the one calibration schema: thresholds in ColorFinder and OpenCV units,
thresholds to and from the calibration file, and the camera section as OpenCV controls."""

from __future__ import annotations

import dataclasses
import logging

import cv2
import numpy as np
import pytest
import yaml

from darwind.robot.calibration import (CalibrationError, CameraSettings, load_calibration,
                                       write_overrides)
from darwind.vision.calibration import BallThresholds, opencv_controls
from darwind.vision.detect import _codes, _hsv_mask
from darwind.vision.sources import apply_controls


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


def test_built_in_defaults_are_the_stock_calibration() -> None:
    assert BallThresholds.from_settings(load_calibration().ball) == BallThresholds()


@pytest.mark.parametrize("t", [
    BallThresholds(),
    BallThresholds(hue_deg=120.0, hue_tolerance_deg=15.0, min_saturation_pct=45.0,
                   min_value_pct=0.0),
    BallThresholds(hue_deg=0.0, hue_tolerance_deg=15.0),
    BallThresholds(hue_deg=360.0, hue_tolerance_deg=15.0),  # the schema allows 360, the same as 0
    BallThresholds(hue_deg=225.0, hue_tolerance_deg=7.0, min_saturation_pct=60.0,
                   min_value_pct=15.0),
    BallThresholds(hue_deg=179.0, hue_tolerance_deg=1.5),
])
def test_opencv_bounds_accept_exactly_what_colorfinder_accepts(t: BallThresholds) -> None:
    h, s, v = np.meshgrid(np.arange(180), np.arange(0, 256, 3), np.arange(0, 256, 5), indexing="ij")
    hsv = np.stack([h, s, v], axis=-1).reshape(-1, 1, 3).astype(np.uint8)
    mask = _hsv_mask(hsv, _codes(t))
    codes = hsv.reshape(-1, 3).astype(np.float64)
    expected = colorfinder_accepts(2.0 * codes[:, 0], codes[:, 1] * 100.0 / 255.0,
                                   codes[:, 2] * 100.0 / 255.0, t)
    assert expected.any() and not expected.all()
    assert np.array_equal(mask.reshape(-1) > 0, expected)


def test_schema_edges_give_usable_windows() -> None:
    assert BallThresholds(hue_tolerance_deg=0.0).hue_ranges() == []  # accepts nothing
    # everything but the opposite hue, 176° (code 88), which the strict window leaves out
    assert BallThresholds(hue_tolerance_deg=180.0).hue_ranges() == [(89, 179), (0, 87)]
    assert BallThresholds(hue_deg=360.0).hue_ranges() == BallThresholds(hue_deg=0.0).hue_ranges()
    assert BallThresholds(min_value_pct=100.0).min_value_code() == 255


def test_thresholds_come_from_the_per_robot_file_merged_over_the_default(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("ball:\n  hue_deg: 60\n  min_area_pct: 0.3\n")
    t = BallThresholds.from_settings(load_calibration(path).ball)
    assert t == BallThresholds(hue_deg=60.0, min_area_pct=0.3)
    assert all(isinstance(v, float) for v in dataclasses.astuple(t))


def test_written_thresholds_keep_the_other_sections_and_load_back(tmp_path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("joint_offsets:\n  head_pan: 3\nball:\n  hue_deg: 10\ncamera:\n  gain: 200\n")
    t = BallThresholds(hue_deg=118.5, hue_tolerance_deg=12.0, min_saturation_pct=40.0,
                       min_value_pct=20.0, min_area_pct=0.1, max_area_pct=12.0)
    write_overrides(path, t.overrides())
    data = yaml.safe_load(path.read_text())
    assert data["joint_offsets"] == {"head_pan": 3} and data["camera"] == {"gain": 200}
    assert data["ball"] == {"hue_deg": 118.5, "hue_tolerance_deg": 12.0, "min_saturation_pct": 40.0,
                            "min_value_pct": 20.0, "min_area_pct": 0.1, "max_area_pct": 12.0}
    loaded = load_calibration(path)
    assert BallThresholds.from_settings(loaded.ball) == t and loaded.camera.gain == 200
    assert [p.name for p in tmp_path.iterdir()] == ["robot.yaml"]  # no temporary file left


@pytest.mark.parametrize("t, message", [
    (BallThresholds(hue_deg=400.0), "ball.hue_deg: 400.0 is out of range 0.0 .. 360.0 deg"),
    (BallThresholds(min_area_pct=5.0, max_area_pct=4.0), "min_area_pct (5.0) must be below"),
])
def test_thresholds_outside_the_schema_are_not_written(tmp_path, t: BallThresholds,
                                                       message: str) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("ball:\n  hue_deg: 10.0\n")
    with pytest.raises(CalibrationError) as err:
        write_overrides(path, t.overrides())
    assert message in str(err.value)
    assert path.read_text() == "ball:\n  hue_deg: 10.0\n"


def camera(**values: int) -> CameraSettings:
    """A camera section with every control at the driver default but those given."""
    return CameraSettings(**{**{f.name: -1 for f in dataclasses.fields(CameraSettings)}, **values})


def test_stock_camera_section_is_robotis_manual_exposure_and_gain() -> None:
    assert opencv_controls(load_calibration().camera) == (
        ("CAP_PROP_AUTO_EXPOSURE", 1), ("CAP_PROP_EXPOSURE", 1000.0), ("CAP_PROP_GAIN", 255.0))


@pytest.mark.parametrize("values, expected", [
    ({}, ()),
    ({"white_balance": 4500}, (("CAP_PROP_AUTO_WB", 0), ("CAP_PROP_WB_TEMPERATURE", 4500.0))),
    ({"gain": 80}, (("CAP_PROP_AUTO_EXPOSURE", 1), ("CAP_PROP_GAIN", 80.0))),
    ({"brightness": 128, "saturation": 0}, (("CAP_PROP_BRIGHTNESS", 128.0),
                                            ("CAP_PROP_SATURATION", 0.0))),
    ({"saturation": 90, "white_balance": 5000, "exposure": 300, "gain": 10, "contrast": 32},
     (("CAP_PROP_AUTO_EXPOSURE", 1), ("CAP_PROP_AUTO_WB", 0), ("CAP_PROP_EXPOSURE", 300.0),
      ("CAP_PROP_GAIN", 10.0), ("CAP_PROP_WB_TEMPERATURE", 5000.0), ("CAP_PROP_CONTRAST", 32.0),
      ("CAP_PROP_SATURATION", 90.0))),
])
def test_manual_values_switch_their_automatics_off_first(values: dict, expected: tuple) -> None:
    assert opencv_controls(camera(**values)) == expected


class FakeCapture:
    """Records VideoCapture.set calls; refuses the properties it is told to."""

    def __init__(self, refuse: set[int]) -> None:
        self.calls: list[tuple[int, float]] = []
        self.refuse = refuse

    def set(self, prop: int, value: float) -> bool:
        self.calls.append((prop, value))
        return prop not in self.refuse


def test_controls_reach_opencv_in_order_and_a_refusal_is_logged_not_fatal(caplog) -> None:
    controls = opencv_controls(camera(exposure=300, gain=10, white_balance=5000, brightness=100,
                                      contrast=20, saturation=30))
    cap = FakeCapture(refuse={cv2.CAP_PROP_WB_TEMPERATURE})
    with caplog.at_level(logging.WARNING, logger="darwind.vision.sources"):
        apply_controls(cap, controls, "/dev/video0")
    assert cap.calls == [(cv2.CAP_PROP_AUTO_EXPOSURE, 1), (cv2.CAP_PROP_AUTO_WB, 0),
                         (cv2.CAP_PROP_EXPOSURE, 300.0), (cv2.CAP_PROP_GAIN, 10.0),
                         (cv2.CAP_PROP_WB_TEMPERATURE, 5000.0), (cv2.CAP_PROP_BRIGHTNESS, 100.0),
                         (cv2.CAP_PROP_CONTRAST, 20.0), (cv2.CAP_PROP_SATURATION, 30.0)]
    assert "camera /dev/video0 refused CAP_PROP_WB_TEMPERATURE=5000" in caplog.text
