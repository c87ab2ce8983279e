"""Frame sources: synthetic scenes, files, the camera's failure path, and --camera parsing."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from darwind.vision.detect import FOV_DEG, detect_ball
from darwind.vision.sources import CameraLost, CameraSource, FileSource, SourceError, open_source
from darwind.vision.spec import SyntheticBall, SyntheticScene, hsv_colour, parse_source_spec
from darwind.vision.synthetic import SyntheticSource
from vision_helpers import distance, render


def test_hsv_colour_matches_opencv() -> None:
    for hue, sat, val in [(0, 100, 100), (356, 85, 80), (120, 50, 40), (225, 70, 90),
                          (60, 30, 100)]:
        bgr = np.array([[hsv_colour(hue, sat, val)]], np.uint8)
        h, s, v = (int(c) for c in cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV)[0, 0])
        assert abs(2 * h - hue) % 360 <= 2 or abs(2 * h - hue) % 360 >= 358
        assert abs(s - sat * 2.55) <= 2 and abs(v - val * 2.55) <= 1


def test_synthetic_frames_are_deterministic_from_the_seed() -> None:
    scene = SyntheticScene(seed=11)
    a, b = SyntheticSource(scene), SyntheticSource(scene)
    fa0, fb0, fa1 = a.read(), b.read(), a.read()
    assert np.array_equal(fa0.image, fb0.image)
    assert not np.array_equal(fa0.image, fa1.image)  # fresh noise every frame
    other = SyntheticSource(SyntheticScene(seed=12)).read()
    assert not np.array_equal(fa0.image, other.image)
    assert fa0.image.shape == (240, 320, 3) and fa0.image.dtype == np.uint8
    assert (fa0.index, fa1.index) == (0, 1) and fa1.timestamp >= fa0.timestamp


def test_synthetic_ball_moves_and_bounces() -> None:
    scene = SyntheticScene(balls=(SyntheticBall(300.0, 120.0, 10.0, vx=60.0),), fps=30.0)
    source = SyntheticSource(scene)
    assert source.truth(0)[0].centre_px == (300.0, 120.0)
    assert source.truth(3)[0].centre_px[0] == pytest.approx(306.0)
    assert source.truth(15)[0].centre_px[0] == pytest.approx(309.0 - 21.0)  # 330, reflected at 309
    frame = render(scene, index=15)
    detection = detect_ball(frame.image)
    assert detection is not None and distance(detection.centre_px, frame.truth[0].centre_px) < 1.0


def test_gaze_moves_the_ball_like_a_head_turn() -> None:
    source = SyntheticSource(SyntheticScene(balls=(SyntheticBall(159.5, 119.5, 12.0),)))
    source.set_gaze(10.0, -5.0)  # head turned left and down: the ball drifts right and up
    frame = source.read()
    detection = detect_ball(frame.image)
    assert detection is not None
    assert detection.angle_x_deg == pytest.approx(-10.0, abs=0.2)
    assert detection.angle_y_deg == pytest.approx(5.0, abs=0.2)
    fx = 160.0 / math.tan(math.radians(FOV_DEG[0] / 2))
    assert frame.truth[0].centre_px[0] == pytest.approx(159.5 + fx * math.tan(math.radians(10.0)))


def test_synthetic_stream_ends_at_max_frames() -> None:
    source = SyntheticSource(max_frames=2)
    assert source.read() is not None and source.read() is not None
    assert source.read() is None


def test_file_source_reads_a_directory_a_glob_and_one_image(tmp_path) -> None:
    for i, x in enumerate((80.0, 160.0, 240.0)):
        image = render(SyntheticScene(balls=(SyntheticBall(x, 100.0, 15.0),), seed=i)).image
        assert cv2.imwrite(str(tmp_path / f"f{i}.png"), image)
    (tmp_path / "notes.txt").write_text("not an image")
    for spec in (str(tmp_path), str(tmp_path / "f*.png")):
        source = open_source(spec)
        assert isinstance(source, FileSource) and not source.live
        xs = []
        while (frame := source.read()) is not None:
            xs.append(detect_ball(frame.image).centre_px[0])
        assert xs == pytest.approx([80.0, 160.0, 240.0], abs=1.0)
        source.close()
    one = FileSource(tmp_path / "f1.png")
    assert one.read() is not None and one.read() is None


def test_file_source_resizes_to_the_frame_size(tmp_path) -> None:
    big = cv2.resize(render(SyntheticScene()).image, (640, 480))
    cv2.imwrite(str(tmp_path / "big.png"), big)
    frame = FileSource(tmp_path / "big.png").read()
    assert frame.image.shape == (240, 320, 3)


def test_file_source_reads_a_video(tmp_path) -> None:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (320, 240))
    assert writer.isOpened()
    source = SyntheticSource(SyntheticScene(balls=(SyntheticBall(50.0, 120.0, 15.0, vx=90.0),)))
    truths = []
    for _ in range(6):
        frame = source.read()
        writer.write(frame.image)
        truths.append(frame.truth[0].centre_px)
    writer.release()
    video = open_source(str(path))
    assert video.fps == pytest.approx(15.0)
    got = []
    while (frame := video.read()) is not None:
        got.append(detect_ball(frame.image).centre_px)
    video.close()
    assert len(got) == 6
    assert all(distance(a, b) < 1.5 for a, b in zip(got, truths))


def test_file_errors_name_the_file(tmp_path) -> None:
    with pytest.raises(SourceError, match="nothing-here.png"):
        FileSource(tmp_path / "nothing-here.png")
    with pytest.raises(SourceError, match="no file matches"):
        open_source(str(tmp_path / "*.png"))
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG not really")
    with pytest.raises(SourceError, match="broken.png"):
        FileSource(bad).read()
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "notes.txt").write_text("no frames here")
    with pytest.raises(SourceError, match="no images"):
        FileSource(empty)


def test_missing_camera_raises_camera_lost() -> None:
    with pytest.raises(CameraLost, match="/dev/video-darwind-test-absent"):
        CameraSource("/dev/video-darwind-test-absent")


def test_parse_source_spec_forms() -> None:
    assert parse_source_spec("none").kind == "none"
    assert open_source("none") is None
    assert parse_source_spec("0").device == 0 and parse_source_spec("0").kind == "camera"
    assert parse_source_spec("/dev/video2").device == "/dev/video2"
    assert parse_source_spec("clips/run.avi").path == "clips/run.avi"
    spec = parse_source_spec("synthetic:x=80,y=60,r=9,vx=40,hue=120,distractors=3,second=5,seed=4")
    scene = spec.scene
    assert spec.kind == "synthetic" and len(scene.distractors) == 3 and scene.seed == 4
    first, second = scene.balls
    assert (first.x, first.y, first.radius, first.vx) == (80.0, 60.0, 9.0, 40.0)
    assert first.colour_bgr == hsv_colour(120.0, 85.0, 80.0)
    assert (second.x, second.radius) == (319 - 80.0, 5.0)
    assert parse_source_spec("synthetic:bgr=10/20/200").scene.balls[0].colour_bgr == (10, 20, 200)
    assert parse_source_spec("synthetic").scene == SyntheticScene(
        balls=(SyntheticBall(159.5, 119.5, 20.0),))


@pytest.mark.parametrize("spec, message", [
    ("", "empty"),
    ("synthetic:radius=3", "unknown option 'radius'"),
    ("synthetic:r=abc", "r='abc' is not a valid float"),
    ("synthetic:r=-1", "r=-1.0 must be > 0"),
    ("synthetic:lighting=2", "lighting=2.0 is outside"),
    ("synthetic:bgr=1/2", "bgr='1/2'"),
    ("synthetic:x", "needs a value"),
])
def test_parse_source_spec_errors_name_the_problem(spec: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_source_spec(spec)


def test_synthetic_spec_distractors_avoid_the_ball_hue() -> None:
    scene = parse_source_spec("synthetic:distractors=8,seed=2").scene
    frame = SyntheticSource(scene).read()
    detection = detect_ball(frame.image)
    assert detection is not None and distance(detection.centre_px, (159.5, 119.5)) < 1.0


def test_file_source_can_flip_raw_camera_recordings(tmp_path) -> None:
    frame = render(SyntheticScene(balls=(SyntheticBall(60.0, 50.0, 12.0),)))
    cv2.imwrite(str(tmp_path / "raw.png"), frame.image)
    flipped = FileSource(tmp_path / "raw.png", flip=True).read()
    assert detect_ball(flipped.image).centre_px == pytest.approx((319 - 60.0, 239 - 50.0), abs=1.0)
