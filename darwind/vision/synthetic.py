"""A synthetic scene rendered frame by frame, deterministic from its seed, with ground truth.

darwind.vision.spec describes the scene (``SyntheticScene``: balls, distractors, lighting, blur,
noise) and parses the ``synthetic[:k=v,...]`` camera value; this module draws it. Each frame
carries where every ball really is (``Frame.truth``), so the detector and the ball follower
can be tested against the truth without a camera.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from darwind.vision.detect import FOV_DEG
from darwind.vision.frame import BallTruth, Frame, FrameSource
from darwind.vision.spec import SyntheticScene, hsv_colour


class SyntheticSource(FrameSource):
    """Renders a SyntheticScene frame by frame, deterministic from its seed, with ground truth.

    The static layer (a textured low-saturation background and the distractors) is drawn once;
    each frame adds the balls (anti-aliased, Lambert-shaded, optional highlight), a lighting
    gradient that drifts slowly, a colour cast, blur and noise. ``set_gaze`` moves the balls as a
    head turn would (pinhole model, same field of view as the detector); the background stays
    put. ``max_frames`` ends the stream (None = endless).
    """

    def __init__(self, scene: SyntheticScene = SyntheticScene(), *,
                 max_frames: int | None = None) -> None:
        self.scene = scene
        self.fps = scene.fps
        self.max_frames = max_frames
        self._index = 0
        self._gaze = (0.0, 0.0)
        rng = np.random.default_rng([scene.seed, 0x5EED])
        self._base = _background(rng, scene)
        w, h = scene.width, scene.height
        gx, gy = rng.uniform(-1.0, 1.0, size=2) * scene.lighting * 0.5
        ramp = 1.0 + gx * (np.arange(w, dtype=np.float32) / w - 0.5)[None, :] \
            + gy * (np.arange(h, dtype=np.float32) / h - 0.5)[:, None]
        cast = 1.0 + rng.uniform(-1.0, 1.0, size=3).astype(np.float32) * scene.lighting * 0.08
        self._light = (ramp[:, :, None] * cast[None, None, :]).astype(np.float32)
        self._flicker_phase = float(rng.uniform(0.0, 2.0 * math.pi))
        self._light_dir = _unit((rng.uniform(-0.5, 0.5), rng.uniform(-0.6, 0.1), 1.0))

    def set_gaze(self, pan_deg: float, tilt_deg: float) -> None:
        """Point the virtual head: balls shift as seen from pan/tilt (degrees, + = left/up)."""
        self._gaze = (float(pan_deg), float(tilt_deg))

    def truth(self, index: int) -> tuple[BallTruth, ...]:
        """Where every ball is in frame ``index`` at the current gaze."""
        scene = self.scene
        t = index / scene.fps
        out = []
        for ball in scene.balls:
            x = ball.x if ball.vx == 0 else _bounce(ball.x + ball.vx * t, ball.radius,
                                                    scene.width - 1 - ball.radius)
            y = ball.y if ball.vy == 0 else _bounce(ball.y + ball.vy * t, ball.radius,
                                                    scene.height - 1 - ball.radius)
            out.append(BallTruth(_regaze((x, y), self._gaze, scene.width, scene.height),
                                 ball.radius))
        return tuple(out)

    def read(self) -> Frame | None:
        """Render the next frame, or None after max_frames."""
        if self.max_frames is not None and self._index >= self.max_frames:
            return None
        index = self._index
        self._index += 1
        truth = self.truth(index)
        return Frame(self.render(index, truth), time.monotonic(), index, truth)

    def render(self, index: int, truth: tuple[BallTruth, ...]) -> np.ndarray:
        """The image of frame ``index`` with balls at ``truth`` (pure in its arguments)."""
        scene = self.scene
        rng = np.random.default_rng([scene.seed, index])
        img = self._base.astype(np.float32)
        for ball, where in zip(scene.balls, truth):
            _draw_ball(img, where, np.array(ball.colour_bgr, np.float32) / 255.0,
                       self._light_dir, scene.highlight)
        flicker = 1.0 + 0.15 * scene.lighting * math.sin(2.0 * math.pi * index / (4.0 * scene.fps)
                                                         + self._flicker_phase)
        img *= self._light
        img *= 255.0 * flicker
        if scene.blur_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), scene.blur_sigma)
        if scene.noise_sigma > 0:
            img += rng.standard_normal(img.shape, dtype=np.float32) * np.float32(scene.noise_sigma)
        np.clip(img + 0.5, 0.0, 255.0, out=img)
        return img.astype(np.uint8)

    def close(self) -> None:
        """End the stream: further reads return None."""
        self.max_frames = self._index


def _unit(v: tuple[float, float, float]) -> np.ndarray:
    """v normalised, as float32."""
    a = np.array(v, np.float32)
    return a / np.float32(np.linalg.norm(a))


def _bounce(p: float, lo: float, hi: float) -> float:
    """p folded into [lo, hi] as a ball bouncing between two walls."""
    span = hi - lo
    if span <= 0:
        return lo
    q = (p - lo) % (2.0 * span)
    return lo + (q if q <= span else 2.0 * span - q)


def _regaze(xy: tuple[float, float], gaze: tuple[float, float], width: int,
            height: int) -> tuple[float, float]:
    """Pixel where a point seen at xy with the head at (0, 0) appears with the head at gaze."""
    if gaze == (0.0, 0.0):
        return xy
    out = []
    for p, g, n, fov in ((xy[0], gaze[0], width, FOV_DEG[0]), (xy[1], gaze[1], height, FOV_DEG[1])):
        f = 0.5 * n / math.tan(math.radians(0.5 * fov))
        c = 0.5 * (n - 1)
        angle = math.atan((c - p) / f) - math.radians(g)
        out.append(c - f * math.tan(angle) if abs(angle) < math.radians(89.0) else -1e6)
    return out[0], out[1]


def _background(rng: np.random.Generator, scene: SyntheticScene) -> np.ndarray:
    """The static layer, float32 BGR in 0..1: low-saturation texture, then the distractors."""
    w, h = scene.width, scene.height
    coarse = rng.uniform(0.25, 0.85, size=(6, 8)).astype(np.float32)
    lum = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    fine = rng.normal(0.0, 0.05, size=(h // 4 + 1, w // 4 + 1)).astype(np.float32)
    lum += cv2.resize(fine, (w, h), interpolation=cv2.INTER_LINEAR)
    theta, period = rng.uniform(0.0, math.pi), rng.uniform(12.0, 40.0)
    xx, yy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    lum += 0.05 * np.sin((xx * math.cos(theta) + yy * math.sin(theta)) * (2.0 * math.pi / period))
    np.clip(lum, 0.18, 0.95, out=lum)
    tints = [np.array(hsv_colour(rng.uniform(0, 360), rng.uniform(0, 20), 100.0),
                      np.float32) / 255.0
             for _ in range(2)]
    mix = cv2.resize(rng.uniform(0, 1, size=(3, 4)).astype(np.float32), (w, h),
                     interpolation=cv2.INTER_CUBIC)[:, :, None]
    img = lum[:, :, None] * (tints[0] * mix + tints[1] * (1.0 - mix))
    canvas = np.ascontiguousarray(np.clip(img * 255.0, 0, 255).astype(np.uint8))
    for d in scene.distractors:
        colour = tuple(int(c) for c in d.colour_bgr)
        centre = (int(round(d.centre[0])), int(round(d.centre[1])))
        if d.shape == "rectangle":
            corners = cv2.boxPoints((d.centre, (2 * d.size[0], 2 * d.size[1]), d.angle_deg))
            cv2.fillConvexPoly(canvas, np.round(corners).astype(np.int32), colour, cv2.LINE_AA)
        else:
            axes = (int(round(d.size[0])),
                    int(round(d.size[0] if d.shape == "circle" else d.size[1])))
            cv2.ellipse(canvas, centre, axes, d.angle_deg, 0, 360, colour, -1, cv2.LINE_AA)
    return canvas.astype(np.float32) / 255.0


def _draw_ball(img: np.ndarray, where: BallTruth, colour: np.ndarray, light: np.ndarray,
               highlight: bool) -> None:
    """Blend one shaded, anti-aliased ball into img (float32 BGR 0..1) in place."""
    (cx, cy), r = where.centre_px, where.radius_px
    h, w = img.shape[:2]
    x0, x1 = max(0, int(math.floor(cx - r - 1))), min(w, int(math.ceil(cx + r + 2)))
    y0, y1 = max(0, int(math.floor(cy - r - 1))), min(h, int(math.ceil(cy + r + 2)))
    if x0 >= x1 or y0 >= y1:
        return
    dx = (np.arange(x0, x1, dtype=np.float32) - np.float32(cx))[None, :]
    dy = (np.arange(y0, y1, dtype=np.float32) - np.float32(cy))[:, None]
    dist = np.sqrt(dx * dx + dy * dy)
    cover = np.clip(np.float32(r + 0.5) - dist, 0.0, 1.0)[:, :, None]
    nx, ny = dx / np.float32(r), dy / np.float32(r)
    nz = np.sqrt(np.clip(1.0 - nx * nx - ny * ny, 0.0, 1.0))
    lambert = np.clip(nx * light[0] + ny * light[1] + nz * light[2], 0.0, 1.0)
    shade = (0.55 + 0.45 * lambert)[:, :, None]
    rgb = colour[None, None, :] * shade
    if highlight:
        half = _unit((float(light[0]), float(light[1]), float(light[2]) + 1.0))
        spec = np.clip(nx * half[0] + ny * half[1] + nz * half[2], 0.0, 1.0) ** 40
        spec = (0.7 * spec)[:, :, None]
        rgb = rgb + (1.0 - rgb) * spec
    roi = img[y0:y1, x0:x1]
    roi *= 1.0 - cover
    roi += rgb * cover
