"""Camera liveness on its own: silence, LOST reports and frames, counted in cycles."""

from __future__ import annotations

from darwind.loop.camera import VISION_START_S, CameraWatch
from darwind.loop.faults import CAMERA_LOST, Faults
from darwind.vision.observation import Observation, Status

DT = 0.008
FRAME = Observation(0.0, Status.NO_BALL)
LOST = Observation(0.0, Status.LOST, reason="/dev/video0 is gone")


def watch(head_slots: tuple[int, int] = (0, 1)) -> tuple[CameraWatch, Faults, list]:
    faults = Faults()
    camera = CameraWatch(faults, DT, max_silence_s=0.5, head_slots=head_slots)
    gazes: list[tuple[float, float]] = []
    camera.attach(lambda pan, tilt: gazes.append((pan, tilt)))
    return camera, faults, gazes


def silent(camera: CameraWatch, seconds: float, targets: list[float]) -> None:
    for _ in range(round(seconds / DT)):
        camera.step(None, targets)


def test_vision_gets_its_start_up_time_then_the_heads_silence_limit() -> None:
    camera, faults, _ = watch()
    silent(camera, VISION_START_S - 0.1, [0.0, 0.0])
    assert not faults.bits & CAMERA_LOST, "vision is still starting"
    silent(camera, 0.2, [0.0, 0.0])
    assert faults.text["camera_lost"] == "no message from vision for more than 10 s"
    camera.step(FRAME, [0.0, 0.0])
    assert not faults.bits & CAMERA_LOST and camera.frames == 1
    silent(camera, 0.4, [0.0, 0.0])
    assert not faults.bits & CAMERA_LOST
    silent(camera, 0.2, [0.0, 0.0])
    assert "more than 0.5 s" in faults.text["camera_lost"]


def test_a_lost_report_keeps_its_reason_through_the_silence_after_it() -> None:
    camera, faults, _ = watch()
    camera.step(LOST, [0.0, 0.0])
    silent(camera, 1.0, [0.0, 0.0])
    assert faults.text["camera_lost"] == "/dev/video0 is gone" and camera.frames == 0


def test_the_gaze_goes_out_only_when_the_head_target_changes() -> None:
    camera, _, gazes = watch(head_slots=(2, 3))
    targets = [9.0, 9.0, 10.0, -5.0]
    camera.step(FRAME, targets)
    camera.step(FRAME, targets)
    targets[3] = -6.0
    camera.step(FRAME, targets)
    assert gazes == [(10.0, -5.0), (10.0, -6.0)]
    headless, _, none = watch(head_slots=(-1, -1))
    headless.step(FRAME, targets)
    assert none == [] and headless.frames == 1
