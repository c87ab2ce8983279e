"""Ball detection: colour mask, clean-up, the largest blob, a circle fitted to its outline.

The pipeline, one pure function of an image (``detect_ball``):

1. **Mask** in HSV with the ColorFinder's rule (darwind.vision.calibration.BallThresholds):
   hue strictly inside (hue - tol, hue + tol) wrapping at 360, S > min, V > min, converted to
   OpenCV's 8-bit HSV once per threshold set (BallThresholds.hue_ranges and the *_code
   methods): the hue through a 256-entry table (a window that wraps round 0 costs nothing
   more), S and V by a threshold each.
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

**Cost.** Debian's i386 OpenCV has no SIMD baseline (its SSE4.1 and AVX code is never taken on
an Atom), so every pixel a stage touches is scalar code: steps 1–3 over a whole 320×240 frame
took 22 million instructions, two thirds of a 1-GIPS Atom at 30 frames/s. So the mask and its
blobs are found first on every second pixel of every second row (a **scout** pass over a
quarter of the pixels, without the opening, which would erase a small ball there); then steps
1–3 run on the full-resolution pixels of a window round each of the largest few scout blobs
that could pass the gate (``SCOUT_CANDIDATES``), and the largest in-gate blob of those windows
is chosen as above. A window whose blob reaches its edge is widened until the blob fits, so
the blob measured is always a whole full-resolution component. What the scout can miss: a ball
that covers fewer than two of its pixels (under 2.5 px across at full resolution, far below the
ROBOTIS size gate of 54 px), or one whose scout blobs are all smaller than three other blobs of
its colour that the gate then refuses.

Measured on the emulated Atom (``darwind bench atom``): 22.5 million instructions a frame
before, 5.1 million with the scout, the same detections on every frame of the vision tests'
random scenes (balls 4–60 px across, distractors, second balls, no ball). Searching only a
window round the previous frame's ball would save a further tenth and could miss a larger ball
elsewhere, so every frame is searched whole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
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

SCOUT_MIN_SIDE = 64     # frames narrower or lower than this are searched at full resolution only
SCOUT_CANDIDATES = 3    # scout blobs looked at closely, largest first
_SCOUT_MIN_AREA = 2     # scout pixels a blob needs to be looked at (2 px: 2.5 px across in full)
_SCOUT_SLACK = 2.0      # a scout blob up to this many times the gate's maximum is looked at
_WINDOW_MARGIN_PX = 6   # full-resolution pixels added round a scout blob's box


@dataclass(frozen=True, slots=True)
class _MaskCodes:
    """A threshold set in OpenCV's 8-bit HSV: the hue table and the S, V codes accepted."""

    hue_table: np.ndarray   # 256 entries, 255 where the hue code is in the window
    min_saturation: int
    min_value: int


@lru_cache(maxsize=32)
def _codes(thresholds: BallThresholds) -> _MaskCodes:
    table = np.zeros(256, np.uint8)
    for lo, hi in thresholds.hue_ranges():
        table[lo:hi + 1] = 255
    return _MaskCodes(table, thresholds.min_saturation_code(), thresholds.min_value_code())


def _check(image: np.ndarray) -> None:
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected a BGR uint8 image of shape (H, W, 3), "
                         f"got {image.dtype} {image.shape}")


def _hsv_mask(hsv: np.ndarray, codes: _MaskCodes) -> np.ndarray:
    """Step 1 on an 8-bit HSV image: 255 where the colour is the ball's, else 0."""
    hue, sat, val = cv2.split(hsv)
    mask = cv2.LUT(hue, codes.hue_table)
    # the codes are the first ones accepted (>= 1): S >= code is S > code - 1
    cv2.threshold(sat, codes.min_saturation - 1, 255, cv2.THRESH_BINARY, dst=sat)
    cv2.threshold(val, codes.min_value - 1, 255, cv2.THRESH_BINARY, dst=val)
    cv2.bitwise_and(mask, sat, dst=mask)
    cv2.bitwise_and(mask, val, dst=mask)
    return mask


def _mask(image: np.ndarray, codes: _MaskCodes, clean: bool = True) -> np.ndarray:
    """Step 1 (and 2 if clean) on a BGR image or a window of one: the mask, uint8 0/255."""
    mask = _hsv_mask(cv2.cvtColor(image, cv2.COLOR_BGR2HSV), codes)
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, _KERNEL) if clean else mask


def _components(mask: np.ndarray, opened: bool = True) -> tuple[int, np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    # Grana's algorithm with 16-bit labels is 2-3x faster than the default at 320x240. After the
    # opening every blob holds a 3x3 square, so a mask has at most H*W/16 of them, and without it
    # H*W/4 (8-connected blobs of one pixel, a pixel apart): 16 bits hold the labels of any
    # opened mask up to 2**20 pixels and of any other up to 2**17.
    limit = 1 << 20 if opened else 1 << 17
    ltype = cv2.CV_16U if mask.shape[0] * mask.shape[1] <= limit else cv2.CV_32S
    return cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, ltype, cv2.CCL_GRANA)


def ball_mask(image: np.ndarray, thresholds: BallThresholds = DEFAULT_THRESHOLDS) -> np.ndarray:
    """The cleaned-up colour mask (uint8 0/255) of a whole BGR image: steps 1–2."""
    _check(image)
    return _mask(image, _codes(thresholds))


@dataclass(frozen=True, slots=True)
class _Blob:
    """The chosen component: its pixels (a 0/1 crop) and where the crop sits in the frame."""

    area: int
    crop: np.ndarray
    x0: int
    y0: int
    centroid: tuple[float, float]


def _blob_in(image: np.ndarray, codes: _MaskCodes, box: tuple[int, int, int, int],
             gate: tuple[float, float]) -> _Blob | None:
    """The largest in-gate component of the mask of window box = (x0, y0, x1, y1) of image,
    the window widened until that component does not reach an edge of it inside the frame."""
    height, width = image.shape[:2]
    x0, y0, x1, y1 = max(0, box[0]), max(0, box[1]), min(width, box[2]), min(height, box[3])
    lo, hi = gate
    while True:
        n, labels, stats, centroids = _components(_mask(image[y0:y1, x0:x1], codes))
        if n < 2:
            return None
        areas = stats[1:, cv2.CC_STAT_AREA]
        in_gate = (areas > lo) & (areas <= hi)
        if not in_gate.any():
            return None
        label = 1 + int(np.argmax(np.where(in_gate, areas, -1)))
        bx, by, bw, bh = (int(v) for v in stats[label, :4])
        grow_x = max(bw, _WINDOW_MARGIN_PX)
        grow_y = max(bh, _WINDOW_MARGIN_PX)
        wider = (x0 - grow_x if bx == 0 and x0 > 0 else x0,
                 y0 - grow_y if by == 0 and y0 > 0 else y0,
                 x1 + grow_x if bx + bw == x1 - x0 and x1 < width else x1,
                 y1 + grow_y if by + bh == y1 - y0 and y1 < height else y1)
        wider = (max(0, wider[0]), max(0, wider[1]), min(width, wider[2]), min(height, wider[3]))
        if wider == (x0, y0, x1, y1):
            crop = np.ascontiguousarray(labels[by:by + bh, bx:bx + bw] == label, dtype=np.uint8)
            cx, cy = (float(v) for v in centroids[label])
            return _Blob(int(stats[label, cv2.CC_STAT_AREA]), crop, x0 + bx, y0 + by,
                         (x0 + cx, y0 + cy))
        x0, y0, x1, y1 = wider


def _scout(image: np.ndarray, codes: _MaskCodes,
           gate: tuple[float, float]) -> list[tuple[int, int, int, int]]:
    """Full-resolution windows round the largest blobs of the colour on every second pixel of
    every second row that could be in the gate: the mask there is not opened (the opening
    would erase a small ball's few pixels), so speckle shows as blobs of a pixel or two."""
    height, width = image.shape[:2]
    # nearest-neighbour halving takes pixel (2i, 2j): the same pixels as image[::2, ::2], without
    # the copy a strided view would cost OpenCV
    half = cv2.resize(image, (width // 2, height // 2), interpolation=cv2.INTER_NEAREST)
    _, _, stats, _ = _components(_mask(half, codes, clean=False), opened=False)
    areas = stats[1:, cv2.CC_STAT_AREA]
    # a quarter of the pixels: a full-resolution blob of area A shows about A / 4 of them
    possible = (areas >= _SCOUT_MIN_AREA) & (areas <= gate[1] * _SCOUT_SLACK / 4.0)
    order = [i for i in np.argsort(-areas, kind="stable") if possible[i]][:SCOUT_CANDIDATES]
    m = _WINDOW_MARGIN_PX
    windows = []
    for i in order:
        x, y, w, h = (int(v) for v in stats[1 + i, :4])
        windows.append((2 * x - m, 2 * y - m, 2 * (x + w) + m, 2 * (y + h) + m))
    return windows


def detect_ball(image: np.ndarray, thresholds: BallThresholds = DEFAULT_THRESHOLDS, *,
                fov_deg: tuple[float, float] = FOV_DEG) -> Detection | None:
    """The ball in a BGR uint8 image, or None: largest in-gate blob of the colour, circle-fitted."""
    _check(image)
    height, width = image.shape[:2]
    codes = _codes(thresholds)
    gate = thresholds.area_limits(height * width)
    if min(height, width) < SCOUT_MIN_SIDE:
        windows = [(0, 0, width, height)]
    else:
        windows = _scout(image, codes, gate)
    blob = None
    for window in windows:
        found = _blob_in(image, codes, window, gate)
        if found is not None and (blob is None or found.area > blob.area):
            blob = found
    if blob is None:
        return None
    return _measure(blob, width, height, fov_deg)


def _measure(blob: _Blob, width: int, height: int, fov_deg: tuple[float, float]) -> Detection:
    """Steps 4–6: centre and radius from the outline, angles, confidence."""
    contours, _ = cv2.findContours(blob.crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = max(contours, key=len).reshape(-1, 2).astype(np.float64) + (blob.x0, blob.y0)
    free = outline[(outline[:, 0] > 0) & (outline[:, 0] < width - 1)
                   & (outline[:, 1] > 0) & (outline[:, 1] < height - 1)]
    fit = _fit_circle(free) if len(free) >= _MIN_FIT_POINTS else None
    area = blob.area
    if fit is None:
        cx, cy = blob.centroid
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
