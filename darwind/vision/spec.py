"""What a ``--camera`` value means, and the synthetic scenes: parsing and records, no OpenCV.

The daemon parses and checks its ``--camera`` value here before it starts anything, and the
vision process gets the parsed ``SourceSpec``; only the process itself (darwind.vision.sources)
needs OpenCV. Forms::

    none                 no vision
    /dev/videoN  or  N   V4L2 camera by path or index
    FILE                 a video file, an image, a directory of images, or a glob ("f/*.png")
    synthetic[:k=v,...]  a rendered ball; keys in SYNTHETIC_OPTIONS, e.g. synthetic:x=80,vx=40
    sim:PATH             the physics robot's head camera, served on the Unix socket PATH by
                         `darwind sim-bus --physics` or an in-process `darwind run --sim`

A synthetic scene is a set of records (``SyntheticScene``) that darwind.vision.synthetic renders;
``random_scene`` draws one at random for tests and benchmarks.
"""

from __future__ import annotations

import colorsys
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from darwind.settings.keys import suggest

FRAME_SIZE: tuple[int, int] = (320, 240)  # width, height: the ROBOTIS framework's capture mode
FRAME_RATE = 30.0


def hsv_colour(hue_deg: float, saturation_pct: float, value_pct: float) -> tuple[int, int, int]:
    """BGR (0..255) of a colour given like the ColorFinder: hue 0..360, S and V in percent."""
    h = (hue_deg % 360.0) / 60.0
    s, v = saturation_pct / 100.0, value_pct / 100.0
    c = v * s
    x = c * (1.0 - abs(h % 2.0 - 1.0))
    r, g, b = [(c, x, 0), (x, c, 0), (0, c, x), (0, x, c), (x, 0, c), (c, 0, x)][int(h) % 6]
    m = v - c
    return int(round(255.0 * (b + m))), int(round(255.0 * (g + m))), int(round(255.0 * (r + m)))


@dataclass(frozen=True, slots=True)
class SyntheticBall:
    """A shaded ball: centre (px, as seen with the head at pan = tilt = 0), radius, colour, motion.

    A still ball stays where it is put, even partly or wholly outside the frame. With a velocity
    (px/s) it moves along that axis and bounces off the frame's edges, as a function of the frame
    index and the scene's fps (so a run is reproducible, whatever the wall clock does).
    """

    x: float
    y: float
    radius: float
    colour_bgr: tuple[int, int, int] = hsv_colour(356.0, 85.0, 80.0)
    vx: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True, slots=True)
class Distractor:
    """A flat-coloured shape that is not the ball: "circle", "ellipse" or "rectangle"."""

    shape: str
    centre: tuple[float, float]
    size: tuple[float, float]  # half-axes (ellipse; a circle uses the first) or half-sides
    angle_deg: float
    colour_bgr: tuple[int, int, int]


@dataclass(frozen=True, slots=True)
class SyntheticScene:
    """Everything a synthetic source renders; its ``seed`` fixes background, lighting and noise."""

    balls: tuple[SyntheticBall, ...] = (SyntheticBall(159.5, 119.5, 20.0),)
    distractors: tuple[Distractor, ...] = ()
    width: int = FRAME_SIZE[0]
    height: int = FRAME_SIZE[1]
    fps: float = FRAME_RATE
    noise_sigma: float = 3.0  # additive Gaussian sensor noise, 0..255 units
    blur_sigma: float = 0.7  # Gaussian optical blur, pixels
    lighting: float = 0.3  # 0 = constant light; 1 = strong gradient, flicker and colour cast
    highlight: bool = True  # a specular spot on each ball (a desaturated hole in its mask)
    seed: int = 0


def random_scene(rng: np.random.Generator, *, ball: bool = True, second_ball: bool = False,
                 distractors: tuple[int, int] = (0, 3),
                 diameter_px: tuple[float, float] = (8.0, 60.0),
                 hue_deg: float = 356.0, hue_spread_deg: float = 8.0, width: int = FRAME_SIZE[0],
                 height: int = FRAME_SIZE[1]) -> SyntheticScene:
    """A random scene for tests and benchmarks: balls wholly in frame, distractors clear of them.

    Ball hues lie within hue_spread_deg of hue_deg (S 65–100 %, V 45–100 %); distractor hues at
    least 45° away from hue_deg, so a detector tuned to it must ignore them. With second_ball
    the second ball is at most 1/1.3 the first's radius.
    """
    balls: list[SyntheticBall] = []
    lo, hi = diameter_px[0] / 2.0, diameter_px[1] / 2.0
    if not ball:
        radii: list[float] = []
    elif second_ball:
        big = float(rng.uniform(1.3 * lo, hi))
        radii = [big, float(rng.uniform(lo, big / 1.3))]
    else:
        radii = [float(rng.uniform(lo, hi))]
    for r in radii:
        for _ in range(200):
            x = float(rng.uniform(r + 1.0, width - 2.0 - r))
            y = float(rng.uniform(r + 1.0, height - 2.0 - r))
            if all(math.hypot(x - b.x, y - b.y) > r + b.radius + 4.0 for b in balls):
                break
        colour = hsv_colour(hue_deg + rng.uniform(-hue_spread_deg, hue_spread_deg),
                            rng.uniform(65.0, 100.0), rng.uniform(45.0, 100.0))
        balls.append(SyntheticBall(x, y, r, colour))
    shapes: list[Distractor] = []
    for _ in range(int(rng.integers(distractors[0], distractors[1] + 1))):
        shapes.append(_random_distractor(rng, width, height, hue_deg, balls))
    return SyntheticScene(
        balls=tuple(balls), distractors=tuple(shapes), width=width, height=height,
        noise_sigma=float(rng.uniform(0.0, 6.0)), blur_sigma=float(rng.uniform(0.0, 1.2)),
        lighting=float(rng.uniform(0.0, 1.0)), highlight=bool(rng.random() < 0.7),
        seed=int(rng.integers(0, 2**31)))


def _random_distractor(rng: np.random.Generator, width: int, height: int, hue_deg: float,
                       balls: list[SyntheticBall]) -> Distractor:
    """One saturated shape of a hue ≥ 45° from hue_deg, placed clear of the balls."""
    for _ in range(200):
        size = (float(rng.uniform(5.0, 35.0)), float(rng.uniform(5.0, 35.0)))
        centre = (float(rng.uniform(0, width)), float(rng.uniform(0, height)))
        reach = math.hypot(*size)
        if all(math.hypot(centre[0] - b.x, centre[1] - b.y) > reach + b.radius + 3.0
               for b in balls):
            break
    hue = hue_deg + 45.0 + float(rng.uniform(0.0, 270.0))
    colour = hsv_colour(hue, float(rng.uniform(50.0, 100.0)), float(rng.uniform(35.0, 100.0)))
    shape = ("circle", "ellipse", "rectangle")[int(rng.integers(0, 3))]
    return Distractor(shape, centre, size, float(rng.uniform(0, 180)), colour)


# key -> (type, meaning); every option of ``synthetic:k=v,...``
SYNTHETIC_OPTIONS: dict[str, tuple[type, str]] = {
    "x": (float, "ball centre x, px (default: frame centre)"),
    "y": (float, "ball centre y, px (default: frame centre)"),
    "r": (float, "ball radius, px (20)"),
    "vx": (float, "ball speed in x, px/s, bouncing (0)"),
    "vy": (float, "ball speed in y, px/s, bouncing (0)"),
    "hue": (float, "ball hue, degrees 0..360 (356)"),
    "sat": (float, "ball saturation, % (85)"),
    "val": (float, "ball value, % (80)"),
    "bgr": (str, "ball colour as B/G/R 0..255, instead of hue/sat/val"),
    "second": (float, "radius of a second ball of the same colour, px (none)"),
    "x2": (float, "second ball x (default: mirror of x)"),
    "y2": (float, "second ball y (default: y)"),
    "distractors": (int, "number of shapes in other colours (0)"),
    "noise": (float, "sensor noise sigma, 0..255 units (3)"),
    "blur": (float, "blur sigma, px (0.7)"),
    "lighting": (float, "lighting variation 0..1 (0.3)"),
    "highlight": (int, "1 = specular spot on the ball, 0 = none (1)"),
    "seed": (int, "random seed (0)"),
    "fps": (float, "frame rate (30)"),
    "width": (int, "frame width (320)"),
    "height": (int, "frame height (240)"),
}


@dataclass(frozen=True, slots=True)
class SourceSpec:
    """A parsed ``--camera`` value: kind is "none", "camera", "file", "synthetic" or "sim"
    (path: the simulator's camera socket)."""

    kind: str
    device: int | str | None = None
    path: str | None = None
    scene: SyntheticScene | None = None


def parse_source_spec(spec: str) -> SourceSpec:
    """Parse ``none | /dev/videoN | N | FILE | synthetic[:k=v,...] | sim:PATH``; ValueError names
    the problem."""
    text = spec.strip()
    if not text:
        raise ValueError("camera: empty value (use none, /dev/videoN, N, FILE, synthetic[:k=v,...] "
                         "or sim:PATH)")
    if text == "none":
        return SourceSpec("none")
    if re.fullmatch(r"\d+", text):
        return SourceSpec("camera", device=int(text))
    if text.startswith("/dev/"):
        return SourceSpec("camera", device=text)
    if text == "synthetic" or text.startswith("synthetic:"):
        options = _parse_options(text.partition(":")[2])
        return SourceSpec("synthetic", scene=_scene_from_options(options))
    if text.startswith("sim:"):
        path = text[len("sim:"):].strip()
        if not path:
            raise ValueError("camera: sim: needs the simulator's camera socket, sim:PATH (`darwind "
                             "sim-bus --physics` logs it at start-up)")
        return SourceSpec("sim", path=path)
    return SourceSpec("file", path=text)


def _parse_options(text: str) -> dict[str, Any]:
    """``k=v,k=v`` into typed values; errors name the key and the value."""
    options: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        key, eq, raw = item.partition("=")
        key = key.strip()
        if key not in SYNTHETIC_OPTIONS:
            close = suggest(key, SYNTHETIC_OPTIONS)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"synthetic: unknown option {key!r}{hint} (known: "
                             f"{', '.join(SYNTHETIC_OPTIONS)})")
        if not eq:
            raise ValueError(f"synthetic: option {key!r} needs a value ({key}=...)")
        kind = SYNTHETIC_OPTIONS[key][0]
        try:
            options[key] = kind(raw.strip())
        except ValueError:
            raise ValueError(f"synthetic: {key}={raw!r} is not a valid {kind.__name__}") from None
    return options


def _scene_from_options(o: Mapping[str, Any]) -> SyntheticScene:
    """The scene a ``synthetic:`` option set describes, validated."""
    width, height = o.get("width", FRAME_SIZE[0]), o.get("height", FRAME_SIZE[1])
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise ValueError(f"synthetic: frame size {width}x{height} is outside 16..4096")
    for key in ("r", "second", "fps"):
        if key in o and not o[key] > 0:
            raise ValueError(f"synthetic: {key}={o[key]} must be > 0")
    for key in ("noise", "blur"):
        if o.get(key, 0.0) < 0:
            raise ValueError(f"synthetic: {key}={o[key]} must be >= 0")
    if not 0.0 <= o.get("lighting", 0.3) <= 1.0:
        raise ValueError(f"synthetic: lighting={o['lighting']} is outside [0, 1]")
    if "bgr" in o:
        try:
            colour = tuple(int(c) for c in o["bgr"].split("/"))
        except ValueError:
            colour = ()
        if len(colour) != 3 or not all(0 <= c <= 255 for c in colour):
            raise ValueError(f"synthetic: bgr={o['bgr']!r} is not B/G/R with each 0..255")
    else:
        colour = hsv_colour(o.get("hue", 356.0), o.get("sat", 85.0), o.get("val", 80.0))
    cx, cy = 0.5 * (width - 1), 0.5 * (height - 1)
    x, y = o.get("x", cx), o.get("y", cy)
    balls = [SyntheticBall(x, y, o.get("r", 20.0), colour, o.get("vx", 0.0), o.get("vy", 0.0))]
    if "second" in o:
        balls.append(SyntheticBall(o.get("x2", width - 1 - x), o.get("y2", y), o["second"], colour,
                                   o.get("vx", 0.0), o.get("vy", 0.0)))
    n = o.get("distractors", 0)
    if n < 0:
        raise ValueError(f"synthetic: distractors={n} must be >= 0")
    seed = o.get("seed", 0)
    rng = np.random.default_rng([seed, 0xD15])
    hue = _hue_of(colour) if "bgr" in o else o.get("hue", 356.0)
    shapes = tuple(_random_distractor(rng, width, height, hue, balls) for _ in range(n))
    return SyntheticScene(balls=tuple(balls), distractors=shapes, width=width, height=height,
                          fps=o.get("fps", FRAME_RATE), noise_sigma=o.get("noise", 3.0),
                          blur_sigma=o.get("blur", 0.7), lighting=o.get("lighting", 0.3),
                          highlight=bool(o.get("highlight", 1)), seed=seed)


def _hue_of(bgr: tuple[int, ...]) -> float:
    """Hue in degrees (0..360) of a BGR colour."""
    b, g, r = (c / 255.0 for c in bgr)
    return 360.0 * colorsys.rgb_to_hsv(r, g, b)[0]
