"""What vision makes of the calibration: detector thresholds and the camera's OpenCV controls.

The calibration file has one schema, darwind.robot.calibration: its ``ball`` section
(``BallSettings``) and its ``camera`` section (``CameraSettings``) are read, checked (types,
ranges, the min/max area rule) and written (``write_overrides``) there, like every other
section. This module only turns the loaded, valid sections into what vision works with:

- ``BallThresholds.from_settings(calibration.ball)``: the detector's threshold type, in the
  ROBOTIS ColorFinder's units (hue 0..360°, S and V in percent, sizes in percent of the frame),
  with the conversions to OpenCV's 8-bit HSV codes; ``overrides()`` is the update that
  ``write_overrides`` puts back into a per-robot file.
- ``opencv_controls(calibration.camera)``: the camera section as ordered ``VideoCapture.set``
  calls (OpenCV property name, value), −1 meaning "leave the driver's default".

Camera controls follow ROBOTIS LinuxCamera, which switches the camera's automatics off at
start-up so that the ball's colour does not drift with the scene: a manual exposure first sets
auto exposure to manual (V4L2_EXPOSURE_MANUAL), a manual white balance first switches auto white
balance off, and a manual gain also sets auto exposure to manual: OpenCV has no property for
V4L2_CID_AUTOGAIN, and on UVC cameras such as the DARwIn-OP's Logitech C905 the gain is driven by
auto exposure, so manual exposure is what stops it. A control left at −1 is not touched, and
neither is its automatic: the driver keeps doing what it does by default. The automatic switch
always comes before its value, because a driver ignores (or refuses) a manual value while its
automatic is on. Values are raw V4L2 values (`v4l2-ctl -L` lists them): OpenCV's V4L2 backend
passes them through unchanged unless range normalisation (CAP_PROP_MODE) is switched on, which
darwind never does.

Pure: no OpenCV and no numpy, so the daemon can build both before it starts vision.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from darwind.robot.calibration import BallSettings, CameraSettings

BALL_KEY = "ball"

V4L2_EXPOSURE_MANUAL = 1  # V4L2_CID_EXPOSURE_AUTO menu: 0 auto, 1 manual, 2 shutter, 3 aperture
AUTO_WB_OFF = 0  # V4L2_CID_AUTO_WHITE_BALANCE is a boolean

CameraControls = tuple[tuple[str, float], ...]  # (cv2 property name, raw value), in set order

# camera section key -> (OpenCV property, the automatic switched off first: (property, value))
_MANUAL_EXPOSURE = ("CAP_PROP_AUTO_EXPOSURE", float(V4L2_EXPOSURE_MANUAL))
_CAMERA_PROPERTIES: dict[str, tuple[str, tuple[str, float] | None]] = {
    "exposure": ("CAP_PROP_EXPOSURE", _MANUAL_EXPOSURE),
    "gain": ("CAP_PROP_GAIN", _MANUAL_EXPOSURE),
    "white_balance": ("CAP_PROP_WB_TEMPERATURE", ("CAP_PROP_AUTO_WB", float(AUTO_WB_OFF))),
    "brightness": ("CAP_PROP_BRIGHTNESS", None),
    "contrast": ("CAP_PROP_CONTRAST", None),
    "saturation": ("CAP_PROP_SATURATION", None),
}
DRIVER_DEFAULT = -1


def opencv_controls(camera: CameraSettings) -> CameraControls:
    """The camera section as ``VideoCapture.set`` calls: automatics off first, then the values.

    Every automatic that a manual value needs is switched off once, before any value is set;
    the values follow in the schema's order. Controls at −1 (driver default) are left out.
    """
    autos: list[tuple[str, float]] = []
    values: list[tuple[str, float]] = []
    for key, (prop, auto) in _CAMERA_PROPERTIES.items():
        value = getattr(camera, key)
        if value == DRIVER_DEFAULT:
            continue
        if auto is not None and auto not in autos:
            autos.append(auto)
        values.append((prop, float(value)))
    return tuple(autos + values)


@dataclass(frozen=True, slots=True)
class BallThresholds:
    """The ball's colour window and blob-size gate, in ColorFinder units (degrees, percent).

    The defaults are the ROBOTIS ColorFinder's code defaults, the same values as the ``ball``
    section of calibration/default.yaml (a test keeps the two equal); they serve the detector
    when it runs without a calibration (tests, benchmarks). Values are checked by the schema
    when they come from or go to a calibration file, not here.
    """

    hue_deg: float = 356.0
    hue_tolerance_deg: float = 15.0
    min_saturation_pct: float = 50.0
    min_value_pct: float = 10.0
    min_area_pct: float = 0.07
    max_area_pct: float = 30.0

    @classmethod
    def from_settings(cls, ball: BallSettings) -> "BallThresholds":
        """The thresholds of a loaded calibration's ``ball`` section."""
        return cls(**{key: float(value) for key, value in asdict(ball).items()})

    def overrides(self) -> dict[str, Any]:
        """These thresholds as a calibration update: ``write_overrides(path, t.overrides())``."""
        return {BALL_KEY: {key: round(float(value), 3) for key, value in asdict(self).items()}}

    # --- conversion to OpenCV's 8-bit HSV (H 0..179 = degrees / 2, S and V 0..255) ----------

    def hue_ranges(self) -> list[tuple[int, int]]:
        """OpenCV hue codes (0..179) accepted, as inclusive (lo, hi) runs: one, or two if wrapping.

        OpenCV stores 8-bit hue as round(degrees / 2), so code h stands for 2·h degrees; the
        ColorFinder's strict open window (hue - tol, hue + tol) on 0..360 becomes the codes whose
        2·h lies strictly inside it, measured the short way round the circle. A window that
        crosses 0/360 (like the default 356 ± 15: codes 171..179 and 0..5) gives two runs.
        """
        codes = [h for h in range(180)
                 if _hue_distance(2.0 * h, self.hue_deg) < self.hue_tolerance_deg]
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


def _hue_distance(a_deg: float, b_deg: float) -> float:
    """Angular distance between two hues in degrees, 0..180."""
    d = abs(a_deg - b_deg) % 360.0
    return min(d, 360.0 - d)


def _first_code_above(pct: float) -> int:
    """First 8-bit code c with c/255·100 > pct (the ColorFinder compares strictly)."""
    return min(255, math.floor(pct * 255.0 / 100.0) + 1)
