"""`darwind vision detect`: check ball detection on saved frames; the core of `calibrate ball`.

    darwind vision detect FILE... [--json] [--calibration CALIB.yaml]

``add_calibrate_ball_arguments`` and ``run_calibrate_ball`` are the command
``darwind calibrate ball`` (registered by darwind.calibrate.cli with the other calibration
commands)::

    darwind calibrate ball --from FILE|DEVICE|synthetic:... [--pixel X,Y | --region X,Y,W,H]
                           [--frames N] -o CALIB.yaml

Both read the calibration through darwind.robot.calibration (the per-robot file merged over
calibration/default.yaml) and ``calibrate ball`` writes through its ``write_overrides``. OpenCV is
imported only when a command runs, so the rest of darwind works without it.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from types import ModuleType
from typing import Any

OPENCV_MISSING = ("darwind vision needs OpenCV: pip install 'darwind[vision]' "
                  "(on the robot's Debian: apt install python3-opencv)")
LIVE_WARMUP_FRAMES = 5  # frames a camera drops before sampling, while exposure settles


def _import_cv2() -> ModuleType | None:
    """The cv2 module, or None after printing how to install it."""
    try:
        import cv2
    except ImportError:
        print(f"darwind: {OPENCV_MISSING}", file=sys.stderr)
        return None
    return cv2


def _ints(text: str, n: int, what: str) -> tuple[int, ...]:
    """n comma-separated integers, for argparse; the error shows the expected form."""
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n:
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return values


def _detection_dict(detection: Any) -> dict[str, Any] | None:
    """A Detection as a JSON-ready dict (None stays None)."""
    if detection is None:
        return None
    return {
        "centre_px": [round(detection.centre_px[0], 2), round(detection.centre_px[1], 2)],
        "radius_px": round(detection.radius_px, 2),
        "angle_x_deg": round(detection.angle_x_deg, 2),
        "angle_y_deg": round(detection.angle_y_deg, 2),
        "area": detection.area,
        "confidence": round(detection.confidence, 3),
    }


def _describe(detection: Any) -> str:
    """One human line for a detection."""
    if detection is None:
        return "no ball"
    (x, y), d = detection.centre_px, detection
    return (f"ball at ({x:.1f}, {y:.1f}) px, radius {d.radius_px:.1f} px, angle "
            f"({d.angle_x_deg:+.1f}°, {d.angle_y_deg:+.1f}°), area {d.area} px, "
            f"confidence {d.confidence:.2f}")


def run_detect(args: argparse.Namespace) -> int:
    """Print the detection for each image file; 1 if any file could not be read."""
    cv2 = _import_cv2()
    if cv2 is None:
        return 1
    from darwind.robot.calibration import CalibrationError, load_calibration
    from darwind.vision.calibration import BallThresholds
    from darwind.vision.detect import detect_ball

    try:
        thresholds = BallThresholds.from_settings(load_calibration(args.calibration).ball)
    except CalibrationError as exc:
        print(f"darwind vision detect: {exc}", file=sys.stderr)
        return 1
    status = 0
    for name in args.files:
        image = cv2.imread(name, cv2.IMREAD_COLOR) if os.path.isfile(name) else None
        if image is None:
            why = "no such file" if not os.path.exists(name) else "cannot read it as an image"
            print(f"darwind vision detect: {name}: {why}", file=sys.stderr)
            status = 1
            continue
        detection = detect_ball(image, thresholds)
        if args.json:
            print(json.dumps({"file": name, "width": image.shape[1], "height": image.shape[0],
                              "ball": _detection_dict(detection)}), flush=True)
        else:
            print(f"{name}: {_describe(detection)}", flush=True)
    return status


def add_calibrate_ball_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of `darwind calibrate ball`."""
    parser.add_argument("--from", dest="source", required=True, metavar="SOURCE",
                        help="image, video, directory or glob of frames; /dev/videoN or N for a "
                             "camera; or synthetic[:k=v,...]")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--pixel", type=lambda t: _ints(t, 2, "X,Y"), metavar="X,Y",
                       help="a pixel on the ball (its 5x5 patch is sampled)")
    where.add_argument("--region", type=lambda t: _ints(t, 4, "X,Y,W,H"), metavar="X,Y,W,H",
                       help="a rectangle mostly covered by the ball")
    parser.add_argument("--frames", type=int, default=10, metavar="N",
                        help="frames to sample (default 10; fewer if the file ends)")
    parser.add_argument("-o", "--output", required=True, metavar="CALIB.yaml",
                        help="per-robot calibration file to write 'ball:' into (created if "
                             "absent, other keys kept); its camera section sets the camera")


def run_calibrate_ball(args: argparse.Namespace) -> int:
    """Learn the ball colour from frames, report it and write it under ``ball:`` in the file."""
    if _import_cv2() is None:
        return 1
    from darwind.robot.calibration import CalibrationError, load_calibration, write_overrides
    from darwind.vision.calibration import BallThresholds, opencv_controls
    from darwind.vision.colour_pick import ColourPickError, pick_ball_colour
    from darwind.vision.detect import detect_ball
    from darwind.vision.sources import SourceError, open_source

    prog = "darwind calibrate ball"
    if args.frames < 1:
        print(f"{prog}: --frames {args.frames}: must be at least 1", file=sys.stderr)
        return 1
    try:
        current = load_calibration(args.output if os.path.exists(args.output) else None)
        source = open_source(args.source, controls=opencv_controls(current.camera))
    except (CalibrationError, SourceError, ValueError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    if source is None:
        print(f"{prog}: --from none gives no frames", file=sys.stderr)
        return 1
    frames = []
    try:
        with source:
            for _ in range((LIVE_WARMUP_FRAMES if source.live else 0) + args.frames):
                frame = source.read()
                if frame is None:
                    break
                frames.append(frame.image)
        frames = frames[-args.frames:]
        pick = pick_ball_colour(frames, pixel=args.pixel, region=args.region,
                                base=BallThresholds.from_settings(current.ball))
    except (SourceError, ColourPickError) as exc:
        print(f"{prog}: {exc}", file=sys.stderr)
        return 1
    t = pick.thresholds
    found = [d for d in (detect_ball(image, t) for image in frames) if d is not None]
    print(f"ball colour from {len(frames)} frame(s), {pick.n_pixels} pixels: hue {t.hue_deg:g}° "
          f"± {t.hue_tolerance_deg:g}° (spread {pick.hue_spread_deg:.1f}°), "
          f"S > {t.min_saturation_pct:g} %, V > {t.min_value_pct:g} %")
    print(f"check: detected in {len(found)}/{len(frames)} frame(s)"
          + (f"; last: {_describe(found[-1])}" if found else ""))
    try:
        write_overrides(args.output, t.overrides())
    except CalibrationError as exc:
        print(f"{prog}: {args.output}: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"{prog}: cannot write {args.output}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    print(f"wrote ball: to {args.output}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `darwind vision` with its `detect` subcommand."""
    parser = sub.add_parser("vision", help="ball detection on saved frames")
    cmds = parser.add_subparsers(dest="vision_command", metavar="SUBCOMMAND", required=True)

    detect = cmds.add_parser("detect", help="print the ball detection for each image file")
    detect.add_argument("files", nargs="+", metavar="FILE", help="image files (PNG, JPEG, ...)")
    detect.add_argument("--json", action="store_true", help="one JSON object per file")
    detect.add_argument("--calibration", metavar="CALIB.yaml",
                        help="per-robot calibration whose 'ball:' thresholds to use, merged over "
                             "calibration/default.yaml (default: the stock thresholds)")
    detect.set_defaults(func=run_detect)
