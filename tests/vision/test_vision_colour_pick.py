"""Learning the ball colour from frames: by pixel, by region, by the most saturated blob."""

from __future__ import annotations

import numpy as np
import pytest

from darwind.vision.calibration import BallThresholds
from darwind.vision.colour_pick import ColourPickError, pick_ball_colour
from darwind.vision.detect import detect_ball
from darwind.vision.spec import Distractor, SyntheticBall, SyntheticScene, hsv_colour
from darwind.vision.synthetic import SyntheticSource
from vision_helpers import distance

GREEN = hsv_colour(120.0, 80.0, 70.0)


def frames_of(scene: SyntheticScene, n: int) -> list[np.ndarray]:
    """n consecutive images of a scene."""
    source = SyntheticSource(scene)
    return [source.read().image for _ in range(n)]


def scene_with(ball: SyntheticBall, seed: int = 0) -> SyntheticScene:
    """A scene with one ball and a pale distractor of another hue."""
    pale = Distractor("rectangle", (260.0, 180.0), (30.0, 20.0), 10.0, hsv_colour(30.0, 45.0, 80.0))
    return SyntheticScene(balls=(ball,), distractors=(pale,), seed=seed)


def check_learnt(t: BallThresholds, hue: float) -> None:
    """The learnt window is centred on the ball's hue and detects it in fresh frames."""
    assert abs((t.hue_deg - hue + 180.0) % 360.0 - 180.0) < 4.0
    assert 8.0 <= t.hue_tolerance_deg <= 45.0
    assert 15.0 <= t.min_saturation_pct <= 80.0 and 5.0 <= t.min_value_pct <= 50.0
    for x, y, seed in ((70.0, 60.0, 31), (250.0, 90.0, 32)):
        frame = SyntheticSource(scene_with(SyntheticBall(x, y, 14.0, GREEN), seed)).read()
        detection = detect_ball(frame.image, t)
        assert detection is not None and distance(detection.centre_px, (x, y)) < 1.5
    red = frames_of(scene_with(SyntheticBall(100.0, 100.0, 14.0)), 1)[0]
    assert detect_ball(red, t) is None


def test_pick_from_a_pixel() -> None:
    ball = SyntheticBall(120.0, 110.0, 20.0, GREEN)
    pick = pick_ball_colour(frames_of(scene_with(ball), 5), pixel=(114, 116))
    assert pick.n_pixels > 50
    check_learnt(pick.thresholds, 120.0)


def test_pick_from_a_region_that_includes_background() -> None:
    ball = SyntheticBall(120.0, 110.0, 20.0, GREEN)
    pick = pick_ball_colour(frames_of(scene_with(ball), 3), region=(100, 90, 41, 41))
    check_learnt(pick.thresholds, 120.0)


def test_pick_the_most_saturated_blob() -> None:
    ball = SyntheticBall(120.0, 110.0, 20.0, GREEN)
    pick = pick_ball_colour(frames_of(scene_with(ball), 3))
    check_learnt(pick.thresholds, 120.0)


def test_pick_a_hue_across_zero() -> None:
    red = hsv_colour(358.0, 85.0, 75.0)
    pick = pick_ball_colour(frames_of(scene_with(SyntheticBall(160.0, 120.0, 20.0, red)), 3),
                            region=(150, 110, 20, 20))
    assert abs((pick.thresholds.hue_deg - 358.0 + 180.0) % 360.0 - 180.0) < 4.0


def test_size_gate_comes_from_the_base_thresholds() -> None:
    base = BallThresholds(min_area_pct=0.2, max_area_pct=10.0)
    ball = SyntheticBall(120.0, 110.0, 20.0, GREEN)
    t = pick_ball_colour(frames_of(scene_with(ball), 1), pixel=(120, 112), base=base).thresholds
    assert (t.min_area_pct, t.max_area_pct) == (0.2, 10.0)


def test_errors() -> None:
    frames = frames_of(SyntheticScene(balls=(), lighting=0.0), 1)
    with pytest.raises(ColourPickError, match="grey or dark"):
        pick_ball_colour(frames, pixel=(50, 50))
    with pytest.raises(ColourPickError, match="no saturated blob"):
        pick_ball_colour(frames)
    with pytest.raises(ColourPickError, match="outside the 320x240 frame"):
        pick_ball_colour(frames, region=(400, 10, 5, 5))
    with pytest.raises(ColourPickError, match="not both"):
        pick_ball_colour(frames, pixel=(1, 1), region=(0, 0, 2, 2))
    with pytest.raises(ColourPickError, match="no frames"):
        pick_ball_colour([])
