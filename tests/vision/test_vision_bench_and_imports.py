"""`darwind bench vision` detection figures, and which modules may be imported without OpenCV.

The loop-lateness figures, which run the daemon, are tested in tests/vision_e2e.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

from darwind.bench import vision as bench_vision


def test_bench_yields_the_figures() -> None:
    parser = argparse.ArgumentParser()
    bench_vision.add_arguments(parser)
    args = parser.parse_args(["--frames", "60", "--seconds", "0.3", "--loop-seconds", "0"])
    figures = {f["figure"]: f for f in bench_vision.run(args)}
    assert set(figures) == {"vision_detect_ms_p50", "vision_detect_ms_p99",
                            "vision_detect_found_fraction", "vision_cpu_pct_at_30fps"}
    p50, p99 = figures["vision_detect_ms_p50"], figures["vision_detect_ms_p99"]
    assert p50["unit"] == "ms" and 0.0 < p50["value"] <= p99["value"]
    assert figures["vision_detect_found_fraction"]["value"] > 0.8
    cpu = figures["vision_cpu_pct_at_30fps"]
    assert cpu["unit"] == "%" and 0.0 < cpu["value"] < 100.0 and cpu["frames"] >= 5


def test_daemon_side_modules_do_not_import_opencv() -> None:
    code = ("import sys\n"
            "import darwind.vision.process, darwind.vision.spec, darwind.vision.calibration\n"
            "import darwind.vision.cli, darwind.behaviour.head, darwind.behaviour.ball_follow\n"
            "import darwind.loop, darwind.daemon, darwind.calibrate.cli, darwind.bench.vision\n"
            "assert 'cv2' not in sys.modules, 'cv2 imported'\n")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
