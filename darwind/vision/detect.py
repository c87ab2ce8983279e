"""Ball detection: colour mask, clean-up, the largest blob, a circle fitted to its outline.

The pipeline, one pure function of an image (``detect_ball``):

1. **Mask** in HSV with the ColorFinder's rule (darwind.vision.calibration.BallThresholds):
   hue strictly inside (hue - tol, hue + tol) wrapping at 360, S > min, V > min, converted to
   OpenCV's 8-bit HSV once per threshold set (BallThresholds.hue_ranges and the *_code
   methods): one ``cv2.inRange``, or two OR-ed when the window wraps round 0.
2. **Clean-up**: a 3×3 opening (one erosion then one dilation, as ColorFinder does) removes
   speckle; unlike ColorFinder we leave border pixels alone so a ball at the edge keeps its rim.
3. **Largest blob**: ``cv2.connectedComponentsWithStats`` (8-connected); the largest component
   whose area lies in the size gate (min_area_pct < area ≤ max_area_pct of the frame). ColorFinder
   averages every masked pixel, so two blobs give a point between them; a region too big to be
   the ball no longer hides a ball elsewhere in the frame either.
4. **Centre and radius**: a least-squares circle (Kåsa) through the blob's outer contour,
   leaving out contour points on the image border. A specular highlight that punches a hole in
   the mask, or the frame edge cutting the ball, does not pull the centre the way a centroid
   would. The contour runs through boundary pixel centres, half a pixel inside the edge, so half a
   pixel is added to the radius. A blob with too few free contour points falls back to its
   centroid and the radius of a disc of its area.
5. **Angles** through a pinhole model of the 58° × 46° field of view (the ROBOTIS BallTracker
   uses a constant deg/px; the two agree at the centre and the edges and differ by up to ≈ 1°
   between).
   Signs as the BallTracker: + x = ball left of centre, + y = ball above.
6. **Confidence** = fill × roundness, both in [0, 1]: fill is the blob's area over the fitted
   disc's (holes and a frame edge lower it); roundness falls from 1 as the rms distance of the
   contour from the circle grows beyond the half pixel that pixelation costs, reaching 0 at 15 % of
   the radius (a 30 px square scores ≈ 0.5, a bar ≈ 0, a disc ≥ 0.9).
"""

from __future__ import annotations

import math
from functools import lru_cache

import cv2
import numpy as np

from darwind.vision.calibration import BallThresholds
from darwind.vision.observation import Detection

FOV_DEG: tuple[float, float] = (58.0, 46.0)  # horizontal, vertical (FW-x Camera.cpp; Webots)
DEFAULT_THRESHOLDS = BallThresholds()

_KERNEL = np.ones((3, 3), np.uint8)
_MIN_FIT_POINTS = 6
_ROUNDNESS_SLACK_PX = 0.5  # rms contour-to-circle distance that pixelation alone produces
_ROUNDNESS_ZERO = 0.15  # excess rms, as a fraction of the radius, at which roundness is 0


@lru_cache(maxsize=32)
def _hsv_bounds(thresholds: BallThresholds
                ) -> tuple[tuple[tuple[int, int, int], tuple[int, int, int]], ...]:
    """cv2.inRange (lower, upper) HSV bounds: one pair, or two when the hue window wraps."""
    s_lo, v_lo = thresholds.min_saturation_code(), thresholds.min_value_code()
    return tuple(((h_lo, s_lo, v_lo), (h_hi, 255, 255)) for h_lo, h_hi in thresholds.hue_ranges())


def ball_mask(image: np.ndarray, thresholds: BallThresholds = DEFAULT_THRESHOLDS) -> np.ndarray:
    """The cleaned-up colour mask (uint8 0/255) of a BGR image: steps 1–2 of the pipeline."""
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected a BGR uint8 image of shape (H, W, 3), "
                         f"got {image.dtype} {image.shape}")
    hsv = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    bounds = _hsv_bounds(thresholds)
    if not bounds:
        return np.zeros(image.shape[:2], np.uint8)
    mask = cv2.inRange(hsv, *bounds[0])
    if len(bounds) == 2:
        cv2.bitwise_or(mask, cv2.inRange(hsv, *bounds[1]), dst=mask)
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, _KERNEL)


def detect_ball(image: np.ndarray, thresholds: BallThresholds = DEFAULT_THRESHOLDS, *,
                fov_deg: tuple[float, float] = FOV_DEG) -> Detection | None:
    """The ball in a BGR uint8 image, or None: largest in-gate blob of the colour, circle-fitted."""
    mask = ball_mask(image, thresholds)
    height, width = mask.shape
    # Grana's algorithm with 16-bit labels is 2-3x faster than the default at 320x240. After the
    # opening every blob holds a 3x3 square, so a frame has at most H*W/16 of them: 16 bits hold
    # the labels of any frame up to 2**20 pixels.
    ltype = cv2.CV_16U if height * width <= 1 << 20 else cv2.CV_32S
    n, labels, stats, centroids = cv2.connectedComponentsWithStatsWithAlgorithm(
        mask, 8, ltype, cv2.CCL_GRANA)
    if n < 2:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]
    lo, hi = thresholds.area_limits(height * width)
    in_gate = (areas > lo) & (areas <= hi)
    if not in_gate.any():
        return None
    label = 1 + int(np.argmax(np.where(in_gate, areas, -1)))
    area = int(stats[label, cv2.CC_STAT_AREA])
    x0, y0, w, h = (int(v) for v in stats[label, :4])

    blob = np.ascontiguousarray(labels[y0:y0 + h, x0:x0 + w] == label, dtype=np.uint8)
    contours, _ = cv2.findContours(blob, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = max(contours, key=len).reshape(-1, 2).astype(np.float64) + (x0, y0)
    free = outline[(outline[:, 0] > 0) & (outline[:, 0] < width - 1)
                   & (outline[:, 1] > 0) & (outline[:, 1] < height - 1)]
    fit = _fit_circle(free) if len(free) >= _MIN_FIT_POINTS else None
    if fit is None:
        cx, cy = (float(v) for v in centroids[label])
        radius = math.sqrt(area / math.pi)
        roundness = 1.0
    else:
        cx, cy, r_contour, rms = fit
        radius = r_contour + 0.5
        excess = max(0.0, rms - _ROUNDNESS_SLACK_PX) / radius
        roundness = max(0.0, 1.0 - excess / _ROUNDNESS_ZERO)
    fill = min(1.0, area / (math.pi * radius * radius))

    fx = 0.5 * width / math.tan(math.radians(0.5 * fov_deg[0]))
    fy = 0.5 * height / math.tan(math.radians(0.5 * fov_deg[1]))
    angle_x = -math.degrees(math.atan((cx - 0.5 * (width - 1)) / fx))
    angle_y = -math.degrees(math.atan((cy - 0.5 * (height - 1)) / fy))
    return Detection(centre_px=(cx, cy), radius_px=radius, angle_x_deg=angle_x,
                     angle_y_deg=angle_y, area=area, confidence=fill * roundness)


def _fit_circle(points: np.ndarray) -> tuple[float, float, float, float] | None:
    """Kåsa least-squares circle (cx, cy, r, rms residual) through points, or None if degenerate."""
    mean = points.mean(axis=0)
    u = points - mean
    a = np.column_stack((u, np.ones(len(u))))
    b = (u * u).sum(axis=1)
    try:
        (p, q, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    except np.linalg.LinAlgError:
        return None
    cu, cv = 0.5 * p, 0.5 * q
    r2 = c + cu * cu + cv * cv
    if not math.isfinite(r2) or r2 <= 0.25:
        return None
    r = math.sqrt(r2)
    rms = float(np.sqrt(np.mean((np.hypot(u[:, 0] - cu, u[:, 1] - cv) - r) ** 2)))
    return float(mean[0] + cu), float(mean[1] + cv), r, rms
