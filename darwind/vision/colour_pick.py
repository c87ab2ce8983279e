"""Learn the ball's colour from frames: sample it at a pixel, in a region, or find it.

The core of ``darwind calibrate ball``. The sample is, in every frame, either a 5×5 patch round
a given pixel, a given rectangle, or the most saturated blob (no hint: the ball is expected to be
the most colourful thing in view). Pixels too grey or too dark to carry a hue are dropped (S below
half the sample's 90th percentile, or below 15 %; V at or below 10 %), then:

- hue: the circular mean of the remaining pixels' hues;
- hue tolerance: 1.25 × the 95th percentile of their distance from it, + 4° (OpenCV's hue is
  quantised to 2°), within 8..45°;
- min saturation: 0.6 × the 5th percentile of their saturation, within 15..80 %;
- min value: 0.5 × the 5th percentile of their value, within 5..50 %.

The margins keep the window wide enough for the lighting to change a little after calibration;
the size gate (min/max area) is not learnt and is kept from the thresholds passed as ``base``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import cv2
import numpy as np

from darwind.vision.calibration import BallThresholds

PATCH_RADIUS = 2  # a pixel pick samples the (2r+1)² patch round it
_MIN_PIXELS = 5


class ColourPickError(ValueError):
    """The frames and hint give no usable colour sample; the message says why."""


@dataclass(frozen=True, slots=True)
class ColourPick:
    """The learnt thresholds and what they were learnt from."""

    thresholds: BallThresholds
    n_pixels: int  # pixels that entered the statistics, over all frames
    hue_spread_deg: float  # 95th percentile of the hue's distance from the mean


def pick_ball_colour(frames: Sequence[np.ndarray], *, pixel: tuple[int, int] | None = None,
                     region: tuple[int, int, int, int] | None = None,
                     base: BallThresholds = BallThresholds()) -> ColourPick:
    """Ball thresholds from BGR frames, sampled at pixel (x, y), in region (x, y, w, h), or
    found."""
    if pixel is not None and region is not None:
        raise ColourPickError("give a pixel or a region, not both")
    if not frames:
        raise ColourPickError("no frames to learn the colour from")
    samples = []
    for image in frames:
        hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
        if pixel is not None:
            x, y = pixel
            r = PATCH_RADIUS
            samples.append(_crop(hsv, (x - r, y - r, 2 * r + 1, 2 * r + 1), what=f"pixel {x},{y}"))
        elif region is not None:
            samples.append(_crop(hsv, region, what="region {},{},{},{}".format(*region)))
        else:
            samples.append(_most_saturated_blob(hsv, base))
    hsv_pixels = np.concatenate(samples).astype(np.float64)
    return _thresholds_from(hsv_pixels, base)


def _crop(hsv: np.ndarray, rect: tuple[int, int, int, int], *, what: str) -> np.ndarray:
    """The HSV pixels (N, 3) inside rect, clipped to the frame; an error if nothing is left."""
    x, y, w, h = rect
    height, width = hsv.shape[:2]
    x0, y0, x1, y1 = max(0, x), max(0, y), min(width, x + w), min(height, y + h)
    if x0 >= x1 or y0 >= y1:
        raise ColourPickError(f"{what} lies outside the {width}x{height} frame")
    return hsv[y0:y1, x0:x1].reshape(-1, 3)


def _most_saturated_blob(hsv: np.ndarray, base: BallThresholds) -> np.ndarray:
    """HSV pixels (N, 3) of the blob with the highest mean saturation that is big enough."""
    sat, val = hsv[:, :, 1], hsv[:, :, 2]
    level = max(102, int(np.percentile(sat, 90)) * 8 // 10)  # at least 40 % saturation
    mask = ((sat >= level) & (val > 51)).astype(np.uint8)  # and brighter than 20 %
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    min_area, _ = base.area_limits(mask.size)
    best, best_sat = 0, -1.0
    for label in range(1, n):
        if stats[label, cv2.CC_STAT_AREA] > min_area:
            mean_sat = float(sat[labels == label].mean())
            if mean_sat > best_sat:
                best, best_sat = label, mean_sat
    if best == 0:
        raise ColourPickError("no saturated blob of at least the minimum ball size in view; "
                              "give --pixel or --region")
    return hsv[labels == best]


def _thresholds_from(hsv_pixels: np.ndarray, base: BallThresholds) -> ColourPick:
    """Thresholds from an (N, 3) array of OpenCV HSV pixels (see the module doc for the rule)."""
    hue = hsv_pixels[:, 0] * 2.0
    sat = hsv_pixels[:, 1] * (100.0 / 255.0)
    val = hsv_pixels[:, 2] * (100.0 / 255.0)
    keep = (sat >= max(15.0, 0.5 * float(np.percentile(sat, 90)))) & (val > 10.0)
    if int(keep.sum()) < _MIN_PIXELS:
        raise ColourPickError("the sampled pixels are grey or dark: there is no colour to learn "
                              "(point at the ball, or light it better)")
    hue, sat, val = hue[keep], sat[keep], val[keep]
    rad = np.radians(hue)
    mean = math.degrees(math.atan2(float(np.sin(rad).mean()), float(np.cos(rad).mean()))) % 360.0
    distance = np.abs((hue - mean + 180.0) % 360.0 - 180.0)
    spread = float(np.percentile(distance, 95))
    thresholds = replace(
        base,
        hue_deg=round(mean, 1) % 360.0,
        hue_tolerance_deg=round(min(45.0, max(8.0, 1.25 * spread + 4.0)), 1),
        min_saturation_pct=round(min(80.0, max(15.0, 0.6 * float(np.percentile(sat, 5)))), 1),
        min_value_pct=round(min(50.0, max(5.0, 0.5 * float(np.percentile(val, 5)))), 1),
    )
    return ColourPick(thresholds=thresholds, n_pixels=int(keep.sum()), hue_spread_deg=spread)
