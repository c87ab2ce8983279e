"""Ball detection at 320x240: ms per frame (p50, p99) and CPU % of one core at 30 fps.

Frames are synthetic (darwind.vision.spec.random_scene: a ball, distractors, noise, blur,
lighting) and rendered before timing starts, so rendering is not counted. The detector runs with
one OpenCV thread, as in the vision process. The CPU figure is process CPU time over wall time
while detecting one frame every 1/30 s, plus the camera source's flip, for --seconds: the cost
of the vision process on a core, less the V4L2 capture and YUYV decoding.
"""

from __future__ import annotations

import argparse
import time
from typing import Iterator


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench vision`."""
    parser.add_argument("--frames", type=int, default=1000, help="frames timed for p50/p99 (1000)")
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of the 30 fps CPU run (3)")
    parser.add_argument("--seed", type=int, default=1, help="random seed of the synthetic frames (1)")


def _percentile(sorted_values: list[float], q: float) -> float:
    """The q-quantile (0..1) of sorted values, nearest rank."""
    index = min(len(sorted_values) - 1, max(0, int(round(q * (len(sorted_values) - 1)))))
    return sorted_values[index]


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Yield the detection-time and CPU figures."""
    import cv2
    import numpy as np

    from darwind.vision.detect import detect_ball
    from darwind.vision.sources import SyntheticSource
    from darwind.vision.spec import random_scene

    if args.frames < 1 or args.seconds <= 0:
        raise SystemExit("darwind bench vision: --frames must be >= 1 and --seconds > 0")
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
