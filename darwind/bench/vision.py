"""Ball detection at 320x240: ms per frame (p50, p99), CPU % of one core at 30 fps, and the
daemon loop's lateness p99 with vision on and off.

Frames are synthetic (darwind.vision.spec.random_scene: a ball, distractors, noise, blur,
lighting) and rendered before timing starts, so rendering is not counted. The detector runs with
one OpenCV thread, as in the vision process. The CPU figure is process CPU time over wall time
while detecting one frame every 1/30 s, plus the camera source's flip, for --seconds: the cost
of the vision process on a core, less the V4L2 capture and YUYV decoding.

The loop figures run the daemon twice as `darwind bench loop` does (darwind.bench.loop.sim_daemon:
`darwind sim-bus` in another process, `darwind run --port <pty> --record ...`), each walking for
--loop-seconds: once with ``--camera none`` in mode walk, once with ``--camera synthetic`` (a
ball at 30 fps) in mode ball_follow, so that the vision process, its reader thread and the loop's
side of ball following all run. The difference of the two p99 latenesses is the cost of vision
to the loop's timing (target: within 0.1 ms).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from typing import Iterator

from darwind.bench.loop import sim_daemon, steady_window, window
from darwind.telemetry.record import FAULT_BITS
from darwind.telemetry.recorder import load

VISION_CAMERA = "synthetic"  # a red ball in the middle of the view, 30 fps


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench vision`."""
    parser.add_argument("--frames", type=int, default=1000, help="frames timed for p50/p99 (1000)")
    parser.add_argument("--seconds", type=float, default=3.0,
                        help="duration of the 30 fps CPU run (3)")
    parser.add_argument("--seed", type=int, default=1,
                        help="random seed of the synthetic frames (1)")
    parser.add_argument("--loop-seconds", type=float, default=15.0,
                        help="walking time of each daemon run, vision off and on (15; 0 = leave "
                             "the loop figures out)")


def _percentile(sorted_values: list[float], q: float) -> float:
    """The q-quantile (0..1) of sorted values, nearest rank."""
    index = min(len(sorted_values) - 1, max(0, int(round(q * (len(sorted_values) - 1)))))
    return sorted_values[index]


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Yield the detection-time and CPU figures."""
    import cv2
    import numpy as np

    from darwind.vision.detect import detect_ball
    from darwind.vision.spec import random_scene
    from darwind.vision.synthetic import SyntheticSource

    if args.frames < 1 or args.seconds <= 0 or args.loop_seconds < 0:
        raise SystemExit("darwind bench vision: --frames must be >= 1, --seconds > 0 and "
                         "--loop-seconds >= 0")
    cv2.setNumThreads(1)
    rng = np.random.default_rng(args.seed)
    n_distinct = min(args.frames, 200)
    frames = []
    for _ in range(n_distinct):
        frame = SyntheticSource(random_scene(rng)).read()
        assert frame is not None
        frames.append(frame.image)
    for image in frames[:20]:  # warm caches and OpenCV's lazy initialisation
        detect_ball(image)

    times = []
    found = 0
    for i in range(args.frames):
        image = frames[i % n_distinct]
        t0 = time.perf_counter()
        detection = detect_ball(image)
        times.append(time.perf_counter() - t0)
        found += detection is not None
    times.sort()
    common = {"frames": args.frames, "size": f"{frames[0].shape[1]}x{frames[0].shape[0]}"}
    yield {"figure": "vision_detect_ms_p50", "value": round(_percentile(times, 0.5) * 1e3, 3),
           "unit": "ms", **common, "target": "<= 2 ms"}
    yield {"figure": "vision_detect_ms_p99", "value": round(_percentile(times, 0.99) * 1e3, 3),
           "unit": "ms", **common}
    yield {"figure": "vision_detect_found_fraction", "value": round(found / args.frames, 3),
           "unit": "", **common}

    period = 1.0 / 30.0
    wall0, cpu0 = time.monotonic(), time.process_time()
    due = wall0
    i = 0
    while time.monotonic() - wall0 < args.seconds:
        detect_ball(cv2.flip(frames[i % n_distinct], -1))
        i += 1
        due += period
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
    yield {"figure": "vision_cpu_pct_at_30fps", "value": round(100.0 * cpu / wall, 2), "unit": "%",
           "frames": i, "seconds": round(wall, 2)}
    if args.loop_seconds > 0:
        yield from loop_lateness(args.loop_seconds)


def _lateness_run(seconds: float, camera: str) -> dict:
    """One daemon run walking for seconds (mode walk without a camera, ball_follow with one):
    lateness p99 and what the window shows."""
    import numpy as np

    with tempfile.TemporaryDirectory(prefix="darwind-bench-vision-") as work:
        with sim_daemon(work, "--camera", camera) as daemon:
            if camera == "none":
                daemon.client.call("walk.start", {})
            else:
                daemon.client.call("mode.set", {"mode": "ball_follow"})
            before, after = steady_window(daemon.client, seconds)
        records = window(load(daemon.record), before, after)
    lateness = records["lateness_us"].astype(float) / 1000.0
    return {"p99": round(float(np.percentile(lateness, 99)), 3), "camera": camera,
            "mode": after["mode"], "walking": bool(records["walking"].all()),
            "camera_lost_cycles": int(np.count_nonzero(records["faults"]
                                                       & FAULT_BITS["camera_lost"])),
            "overruns": int(after["overruns"] - before["overruns"]), "cycles": int(len(records)),
            "exit_code": daemon.exit_code}


def loop_lateness(seconds: float) -> Iterator[dict]:
    """The loop's lateness p99 with vision off and on, and the difference (one figure each)."""
    off = _lateness_run(seconds, "none")
    on = _lateness_run(seconds, VISION_CAMERA)
    for name, result in (("off", off), ("on", on)):
        yield {"figure": f"loop_lateness_ms_p99_vision_{name}", "value": result["p99"],
               "unit": "ms", "seconds": seconds, **{k: v for k, v in result.items() if k != "p99"}}
    yield {"figure": "loop_lateness_ms_p99_vision_delta", "value": round(on["p99"] - off["p99"], 3),
           "unit": "ms", "target": "<= 0.1 ms", "seconds": seconds}
