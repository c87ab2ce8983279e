"""The ball detector on synthetic frames with known truth, and on real encoded image files."""

from __future__ import annotations

import math
import time

import cv2
import numpy as np
import pytest

from darwind.vision.calibration import BallThresholds
from darwind.vision.detect import FOV_DEG, ball_mask, detect_ball
from darwind.vision.spec import Distractor, SyntheticBall, SyntheticScene, hsv_colour, random_scene
from vision_helpers import distance, render

# The ROBOTIS default size gate (0.07 % of 76,800 px = 54 px) is a disc of 8.3 px diameter; the
# accuracy test covers balls from 8 px, so it opens the gate a little and keeps the colour window.
SMALL_GATE = BallThresholds(min_area_pct=0.03)
RED = hsv_colour(356.0, 85.0, 80.0)


def test_centre_within_2px_on_95_percent_of_500_random_frames() -> None:
    rng = np.random.default_rng(20240501)
    errors = []
    for _ in range(500):
        frame = render(random_scene(rng, diameter_px=(8.0, 60.0), distractors=(0, 3)))
        truth = frame.truth[0]
        assert 2 * truth.radius_px >= 8.0
        detection = detect_ball(frame.image, SMALL_GATE)
        errors.append(math.inf if detection is None
                      else distance(detection.centre_px, truth.centre_px))
    errors_arr = np.array(errors)
    assert np.mean(errors_arr <= 2.0) >= 0.95, np.sort(errors_arr)[-30:]


def test_no_detection_without_the_ball_on_200_frames_with_distractors() -> None:
    rng = np.random.default_rng(7)
    false_hits = []
    for i in range(200):
        scene = random_scene(rng, ball=False, distractors=(1, 5))
        assert scene.distractors and not scene.balls
        detection = detect_ball(render(scene).image)
        if detection is not None:
            false_hits.append((i, detection))
    assert not false_hits


def test_two_balls_of_the_colour_give_the_larger_one() -> None:
    rng = np.random.default_rng(99)
    for _ in range(100):
        frame = render(random_scene(rng, second_ball=True, diameter_px=(10.0, 60.0),
                                    distractors=(0, 2)))
        big, small = sorted(frame.truth, key=lambda t: -t.radius_px)
        detection = detect_ball(frame.image, SMALL_GATE)
        assert detection is not None
        assert distance(detection.centre_px, big.centre_px) <= 2.0
        # the ROBOTIS centroid of all masked pixels would land between the two
        assert (distance(detection.centre_px, big.centre_px)
                < distance(detection.centre_px, small.centre_px))


@pytest.mark.parametrize("suffix, params", [(".png", []), (".jpg", [cv2.IMWRITE_JPEG_QUALITY, 85])])
def test_real_encoded_file_round_trip(tmp_path, suffix: str, params: list[int]) -> None:
    scene = SyntheticScene(balls=(SyntheticBall(211.3, 77.8, 17.0, RED),), seed=5)
    frame = render(scene)
    path = tmp_path / f"frame{suffix}"
    assert cv2.imwrite(str(path), frame.image, params)
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (240, 320, 3)
    if suffix == ".jpg":
        assert not np.array_equal(image, frame.image)  # lossy: the decoder really ran
    detection = detect_ball(image)
    assert detection is not None
    assert distance(detection.centre_px, frame.truth[0].centre_px) <= 1.0
    assert abs(detection.radius_px - 17.0) <= 1.5
    assert detection.confidence > 0.8


@pytest.mark.parametrize("x, y, sign_x, sign_y", [(60, 120, +1, 0), (260, 120, -1, 0),
                                                  (160, 40, 0, +1), (160, 200, 0, -1)])
def test_angle_signs_follow_the_ball_tracker(x: float, y: float, sign_x: int, sign_y: int) -> None:
    scene = SyntheticScene(balls=(SyntheticBall(x, y, 12.0, RED),), noise_sigma=1.0)
    detection = detect_ball(render(scene).image)
    assert detection is not None
    for angle, sign in ((detection.angle_x_deg, sign_x), (detection.angle_y_deg, sign_y)):
        if sign == 0:
            assert abs(angle) < 0.3
        else:
            assert angle * sign > 5.0


def test_angles_use_the_field_of_view_through_a_pinhole() -> None:
    scene = SyntheticScene(balls=(SyntheticBall(159.5 - 100.0, 119.5 + 60.0, 10.0, RED),),
                           noise_sigma=0.0)
    detection = detect_ball(render(scene).image)
    assert detection is not None
    fx = 160.0 / math.tan(math.radians(FOV_DEG[0] / 2))
    fy = 120.0 / math.tan(math.radians(FOV_DEG[1] / 2))
    assert detection.angle_x_deg == pytest.approx(math.degrees(math.atan(100.0 / fx)), abs=0.1)
    assert detection.angle_y_deg == pytest.approx(-math.degrees(math.atan(60.0 / fy)), abs=0.1)


@pytest.mark.parametrize("hue", [342.0, 350.0, 0.0, 4.0, 10.0])
def test_hue_window_wraps_round_zero(hue: float) -> None:
    scene = SyntheticScene(balls=(SyntheticBall(100, 100, 15, hsv_colour(hue, 90, 80)),),
                           lighting=0.0, noise_sigma=1.0, highlight=False)
    assert detect_ball(render(scene).image) is not None


@pytest.mark.parametrize("hue", [330.0, 20.0, 120.0, 240.0])
def test_other_hues_are_not_the_ball(hue: float) -> None:
    scene = SyntheticScene(balls=(SyntheticBall(100, 100, 15, hsv_colour(hue, 90, 80)),),
                           lighting=0.0)
    assert detect_ball(render(scene).image) is None


def test_a_region_too_big_for_the_ball_does_not_hide_the_ball() -> None:
    wall = Distractor("rectangle", (250.0, 120.0), (50.0, 80.0), 0.0, RED)  # 21 % of the frame
    scene = SyntheticScene(balls=(SyntheticBall(60, 60, 12, RED),), distractors=(wall,),
                           lighting=0.0)
    frame = render(scene)
    narrow = BallThresholds(max_area_pct=5.0)
    detection = detect_ball(frame.image, narrow)
    assert detection is not None and distance(detection.centre_px, (60, 60)) <= 1.0
    wall_seen = detect_ball(frame.image, BallThresholds(max_area_pct=30.0))
    assert wall_seen.centre_px[0] > 200  # the wall


def test_blob_below_the_size_gate_is_ignored() -> None:
    scene = SyntheticScene(balls=(SyntheticBall(100, 100, 3.5, RED),), lighting=0.0,
                           highlight=False)
    image = render(scene).image
    assert ball_mask(image).any()
    assert detect_ball(image) is None  # ~38 px < 54 px, the ROBOTIS minimum
    assert detect_ball(image, BallThresholds(min_area_pct=0.02)) is not None


def test_ball_cut_by_the_frame_edge_keeps_its_centre() -> None:
    scene = SyntheticScene(balls=(SyntheticBall(10.0, 120.0, 25.0, RED),), lighting=0.0,
                           highlight=False)
    frame = render(scene)
    truth = (10.0, 120.0)
    detection = detect_ball(frame.image)
    assert detection is not None
    centroid_x = float(np.nonzero(ball_mask(frame.image))[1].mean())
    assert abs(centroid_x - truth[0]) > 5.0  # a centroid is pulled inwards...
    assert distance(detection.centre_px, truth) <= 1.5  # ...the fitted circle is not


def test_confidence_prefers_a_disc_to_a_square_or_a_bar() -> None:
    def confidence(scene: SyntheticScene) -> float:
        detection = detect_ball(render(scene).image)
        assert detection is not None
        return detection.confidence

    disc = confidence(SyntheticScene(balls=(SyntheticBall(160, 120, 18, RED),), highlight=False))
    square = confidence(SyntheticScene(balls=(), distractors=(
        Distractor("rectangle", (160.0, 120.0), (18.0, 18.0), 0.0, RED),)))
    bar = confidence(SyntheticScene(balls=(), distractors=(
        Distractor("rectangle", (160.0, 120.0), (35.0, 6.0), 20.0, RED),)))
    assert disc > 0.9
    assert square < 0.6
    assert bar < 0.2
    assert 0.0 <= bar <= square < disc <= 1.0


def test_rejects_anything_but_bgr_uint8() -> None:
    with pytest.raises(ValueError, match="BGR uint8"):
        detect_ball(np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="BGR uint8"):
        detect_ball(np.zeros((240, 320, 3), np.float32))


@pytest.mark.perf
def test_detection_time_per_frame() -> None:
    # the bench reports the real figure (target <= 2 ms p50); this guards against regressions
    # by a wide margin
    rng = np.random.default_rng(3)
    frames = [render(random_scene(rng)).image for _ in range(40)]
    times = []
    for image in frames * 5:
        t0 = time.perf_counter()
        detect_ball(image)
        times.append(time.perf_counter() - t0)
    assert float(np.median(times)) < 0.005


@pytest.mark.parametrize("seed, kind", [(21, {}), (22, {"diameter_px": (4.0, 12.0)}),
                                        (23, {"second_ball": True, "diameter_px": (10.0, 60.0)}),
                                        (24, {"ball": False, "distractors": (1, 5)})])
def test_the_scout_finds_what_a_search_of_every_pixel_finds(seed, kind, monkeypatch) -> None:
    import darwind.vision.detect as detect
    rng = np.random.default_rng(seed)
    frames = [render(random_scene(rng, **kind)).image for _ in range(60)]
    scouted = [detect_ball(image, SMALL_GATE) for image in frames]
    monkeypatch.setattr(detect, "SCOUT_MIN_SIDE", 10**6)   # every frame searched whole
    for image, found in zip(frames, scouted):
        assert found == detect_ball(image, SMALL_GATE)


def test_a_window_that_cuts_the_blob_is_widened_until_the_whole_blob_is_in() -> None:
    from darwind.vision.detect import _blob_in, _codes
    scene = SyntheticScene(balls=(SyntheticBall(150.0, 110.0, 30.0, RED),), lighting=0.0,
                           highlight=False, noise_sigma=0.0)
    image = render(scene).image
    gate = BallThresholds().area_limits(320 * 240)
    whole = _blob_in(image, _codes(BallThresholds()), (0, 0, 320, 240), gate)
    cut = _blob_in(image, _codes(BallThresholds()), (140, 100, 160, 120), gate)
    assert whole is not None and cut is not None
    assert (cut.area, cut.x0, cut.y0) == (whole.area, whole.x0, whole.y0)
    assert np.array_equal(cut.crop, whole.crop)
