"""Ball-colour thresholds and camera controls: the vision part of a calibration file.

The calibration YAML keeps vision's settings under two top-level keys; every other key belongs
to someone else and is preserved when this module writes the file::

    ball:                      # HSV thresholds in the ROBOTIS ColorFinder's units
      hue_deg: 356             # 0..360
      hue_tolerance_deg: 15    # accepted: |hue - hue_deg| < tolerance, wrapping at 360
      min_saturation_pct: 50   # accepted: S > this, 0..100
      min_value_pct: 10        # accepted: V > this, 0..100
      min_area_pct: 0.07       # blob must be larger than this % of the frame...
      max_area_pct: 30.0       # ...and at most this %
    camera:                    # V4L2 controls, raw driver values (`v4l2-ctl -L` lists them)
      auto_exposure: 1         # 1 = manual on UVC cameras
      exposure: 300
      gain: 255
      auto_white_balance: 0
      white_balance: 4500

Defaults are the ROBOTIS ColorFinder's code defaults (shared/reference/darwin-op-hardware.md §7).
This module needs neither OpenCV nor numpy, so the daemon can validate a file before it starts
vision.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import yaml

BALL_KEY = "ball"
CAMERA_KEY = "camera"

# Camera control name in the calibration file -> OpenCV property name (looked up on cv2 by the
# camera source). Controls are applied in this order: the auto switches first, so that the
# manual values after them are not ignored by the driver.
CAMERA_CONTROLS: dict[str, str] = {
    "auto_exposure": "CAP_PROP_AUTO_EXPOSURE",
    "auto_white_balance": "CAP_PROP_AUTO_WB",
    "autofocus": "CAP_PROP_AUTOFOCUS",
    "exposure": "CAP_PROP_EXPOSURE",
    "gain": "CAP_PROP_GAIN",
    "white_balance": "CAP_PROP_WB_TEMPERATURE",
    "brightness": "CAP_PROP_BRIGHTNESS",
    "contrast": "CAP_PROP_CONTRAST",
    "saturation": "CAP_PROP_SATURATION",
    "sharpness": "CAP_PROP_SHARPNESS",
    "focus": "CAP_PROP_FOCUS",
}


class CalibrationError(ValueError):
    """A calibration file or value that cannot be used; the message names the key and value."""


@dataclass(frozen=True, slots=True)
class BallThresholds:
    """The ball's colour window and blob-size gate, in ColorFinder units (degrees, percent)."""

    hue_deg: float = 356.0
    hue_tolerance_deg: float = 15.0
    min_saturation_pct: float = 50.0
    min_value_pct: float = 10.0
    min_area_pct: float = 0.07
    max_area_pct: float = 30.0

    def __post_init__(self) -> None:
        _check_range("hue_deg", self.hue_deg, 0.0, 360.0, hi_open=True)
        _check_range("hue_tolerance_deg", self.hue_tolerance_deg, 0.0, 180.0, lo_open=True)
        _check_range("min_saturation_pct", self.min_saturation_pct, 0.0, 100.0, hi_open=True)
        _check_range("min_value_pct", self.min_value_pct, 0.0, 100.0, hi_open=True)
        _check_range("min_area_pct", self.min_area_pct, 0.0, 100.0, hi_open=True)
        _check_range("max_area_pct", self.max_area_pct, self.min_area_pct, 100.0, lo_open=True)

    # --- conversion to OpenCV's 8-bit HSV (H 0..179 = degrees / 2, S and V 0..255) ----------

    def hue_ranges(self) -> list[tuple[int, int]]:
        """OpenCV hue codes (0..179) accepted, as inclusive (lo, hi) runs: one, or two if wrapping.

        OpenCV stores 8-bit hue as round(degrees / 2), so code h stands for 2·h degrees; the
        ColorFinder's strict open window (hue - tol, hue + tol) on 0..360 becomes the codes whose
        2·h lies strictly inside it, measured the short way round the circle. A window that
        crosses 0/360 (like the default 356 ± 15: codes 171..179 and 0..5) gives two runs.
        """
        codes = [h for h in range(180) if _hue_distance(2.0 * h, self.hue_deg) < self.hue_tolerance_deg]
        if not codes:
            return []
        runs: list[tuple[int, int]] = []
        start = prev = codes[0]
        for h in codes[1:]:
            if h != prev + 1:
                runs.append((start, prev))
                start = h
            prev = h
        runs.append((start, prev))
        if len(runs) == 2 and runs[0][0] == 0 and runs[1][1] == 179:
            return [runs[1], runs[0]]  # the wrapping window, listed from its low end
        return runs

    def min_saturation_code(self) -> int:
        """Smallest OpenCV S (0..255) accepted: the first code whose percent exceeds the limit."""
        return _first_code_above(self.min_saturation_pct)

    def min_value_code(self) -> int:
        """Smallest OpenCV V (0..255) accepted: the first code whose percent exceeds the limit."""
        return _first_code_above(self.min_value_pct)

    def area_limits(self, n_pixels: int) -> tuple[float, float]:
        """Blob area gate in pixels for a frame of n_pixels: accepted when lo < area <= hi."""
        return n_pixels * self.min_area_pct / 100.0, n_pixels * self.max_area_pct / 100.0

    # --- mapping (YAML) form -------------------------------------------------------------------

    def to_mapping(self) -> dict[str, float]:
        """The thresholds as the plain dict written under ``ball:``."""
        return {k: round(float(v), 3) for k, v in asdict(self).items()}

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = BALL_KEY) -> "BallThresholds":
        """Thresholds from a ``ball:`` mapping; missing keys keep their defaults, unknown ones fail."""
        if not isinstance(data, Mapping):
            raise CalibrationError(f"{where}: expected a mapping of thresholds, got {data!r}")
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise CalibrationError(f"{where}.{unknown[0]}: unknown key (known: {', '.join(sorted(names))})")
        values: dict[str, float] = {}
        for key, value in data.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise CalibrationError(f"{where}.{key}: expected a number, got {value!r}")
            values[key] = float(value)
        try:
            return cls(**values)
        except CalibrationError as exc:
            raise CalibrationError(f"{where}.{exc}") from None


def _check_range(name: str, value: float, lo: float, hi: float, *,
                 lo_open: bool = False, hi_open: bool = False) -> None:
    """Raise CalibrationError naming the key, the value and the range when value is outside."""
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and \
        (value < hi if hi_open else value <= hi)
    if not ok:
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        raise CalibrationError(f"{name}: {value!r} is outside {left}{lo:g}, {hi:g}{right}")


def _hue_distance(a_deg: float, b_deg: float) -> float:
    """Angular distance between two hues in degrees, 0..180."""
    d = abs(a_deg - b_deg) % 360.0
    return min(d, 360.0 - d)


def _first_code_above(pct: float) -> int:
    """First 8-bit code c with c/255·100 > pct (the ColorFinder compares strictly)."""
    return min(255, math.floor(pct * 255.0 / 100.0) + 1)


@dataclass(frozen=True, slots=True)
class VisionCalibration:
    """Everything vision reads from a calibration file."""

    ball: BallThresholds = BallThresholds()
    camera_controls: Mapping[str, float] | None = None


def check_camera_controls(data: Any, *, where: str = CAMERA_KEY) -> dict[str, float]:
    """Validate a ``camera:`` mapping: known control names, numeric values."""
    if not isinstance(data, Mapping):
        raise CalibrationError(f"{where}: expected a mapping of camera controls, got {data!r}")
    controls: dict[str, float] = {}
    for key, value in data.items():
        if key not in CAMERA_CONTROLS:
            raise CalibrationError(f"{where}.{key}: unknown camera control "
                                   f"(known: {', '.join(CAMERA_CONTROLS)})")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CalibrationError(f"{where}.{key}: expected a number, got {value!r}")
        controls[key] = float(value)
    return controls


def _read_yaml(path: Path) -> dict[str, Any]:
    """A calibration file's top-level mapping ({} for an empty file)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise CalibrationError(f"{path}: cannot read calibration file: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise CalibrationError(f"{path}: not valid YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise CalibrationError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return data


def load_vision_calibration(path: str | os.PathLike[str]) -> VisionCalibration:
    """Read ``ball:`` and ``camera:`` from a calibration file; absent sections keep defaults."""
    path = Path(path)
    data = _read_yaml(path)
    ball = BallThresholds.from_mapping(data.get(BALL_KEY) or {}, where=f"{path}: {BALL_KEY}")
    camera = data.get(CAMERA_KEY)
    controls = None if camera is None else check_camera_controls(camera, where=f"{path}: {CAMERA_KEY}")
    return VisionCalibration(ball=ball, camera_controls=controls)


def write_ball_thresholds(path: str | os.PathLike[str], thresholds: BallThresholds) -> None:
    """Write thresholds under ``ball:`` in path, keeping every other key; atomic replace."""
    path = Path(path)
    data = _read_yaml(path) if path.exists() else {}
    data[BALL_KEY] = thresholds.to_mapping()
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=False)
    directory = path.parent if str(path.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=directory)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
        os.chmod(tmp, path.stat().st_mode & 0o7777 if path.exists() else 0o644)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise
