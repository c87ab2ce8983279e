"""`darwind motion`: import and export ROBOTIS action files, check motion files.

- ``import motion_4096.bin [-o motions.yaml] [--calibration robot.yaml]``: every page that plays
  becomes a motion (darwind.motion.robotis); pages darwind may not play (beyond a joint limit,
  faster than the servos) are left out, each named with the reason. Without ``-o`` the YAML is
  printed.
- ``export [MOTIONS.yaml ...] -o motion_4096.bin [--base FILE] [--calibration robot.yaml]``:
  the motions (default: the shipped ones) as an action file the ROBOTIS action editor opens;
  ``--base`` keeps an existing file's other pages.
- ``check [MOTIONS.yaml ...]``: load and check motion files as the daemon will, and list them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path
from typing import Mapping

from darwind.motion import actionfile, robotis
from darwind.motion.actionfile import ActionFileError
from darwind.motion.library import MotionError, dump_motions, load_motions
from darwind.robot.calibration import CalibrationError, load_calibration


def _fail(command: str, message: object) -> int:
    print(f"darwind motion {command}: {message}", file=sys.stderr)
    return 1


def _offsets(args: argparse.Namespace) -> Mapping[str, int]:
    return load_calibration(args.calibration).joint_offsets


def _write(path: str, data: bytes) -> None:
    """Write a file whole or not at all (a temporary file renamed over it)."""
    target = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise


def _import(args: argparse.Namespace) -> int:
    try:
        data = Path(args.file).read_bytes()
    except OSError as exc:
        return _fail("import", f"cannot read {args.file}: {exc.strerror}")
    try:
        pages = actionfile.parse(data, args.file)
        found = robotis.import_pages(pages, args.file, _offsets(args))
    except (ActionFileError, CalibrationError) as exc:
        return _fail("import", exc)
    for line in found.notes:
        print(f"note: {line}", file=sys.stderr)
    for line in found.skipped:
        print(f"skipped: {line}", file=sys.stderr)
    text = dump_motions(found.motions, header=f"darwind motions imported from {args.file} "
                                              f"(ROBOTIS action file)")
    summary = (f"imported {len(found.motions)} pages from {args.file}"
               + (f"; skipped {len(found.skipped)} (above)" if found.skipped else ""))
    if args.output:
        try:
            _write(args.output, text.encode())
        except OSError as exc:
            return _fail("import", f"cannot write {args.output}: {exc.strerror}")
        print(f"{summary}; written to {args.output}", file=sys.stderr)
    else:
        print(summary, file=sys.stderr)
        print(text, end="")
    return 0


def _export(args: argparse.Namespace) -> int:
    try:
        library = load_motions(args.files or None)
        base = None
        if args.base:
            base = actionfile.parse(Path(args.base).read_bytes(), args.base)
        pages, notes = robotis.export_motions(library.motions, _offsets(args), base)
    except OSError as exc:
        return _fail("export", f"cannot read {exc.filename}: {exc.strerror}")
    except (MotionError, ActionFileError, CalibrationError) as exc:
        return _fail("export", exc)
    for line in notes:
        print(f"note: {line}", file=sys.stderr)
    try:
        _write(args.output, actionfile.write(pages))
    except OSError as exc:
        return _fail("export", f"cannot write {args.output}: {exc.strerror}")
    print(f"exported {len(library)} motions to {args.output}", file=sys.stderr)
    return 0


def _check(args: argparse.Namespace) -> int:
    try:
        library = load_motions(args.files or None)
    except MotionError as exc:
        return _fail("check", exc)
    for name, m in library.motions.items():
        seconds = sum(p.play_s + p.pause_s for p in m.poses)
        links = ", ".join(f"{key} {getattr(m, key)}" for key in ("next", "exit")
                          if getattr(m, key))
        repeat = f" x{m.repeat}" if m.repeat > 1 else ""
        print(f"{name}: {len(m.poses)} pose{'s' if len(m.poses) != 1 else ''}, "
              f"{seconds:.2f} s{repeat}"
              + (f"; {links}" if links else "") + (f" - {m.doc}" if m.doc else ""))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add `darwind motion` and its subcommands."""
    parser = sub.add_parser("motion", help="keyframe motions: import/export ROBOTIS action "
                                           "files, check motion files")
    commands = parser.add_subparsers(dest="motion_command", metavar="WHAT", required=True)
    cal_help = ("per-robot calibration whose joint offsets the page words are converted "
                "through (default: the stock calibration)")

    imp = commands.add_parser(
        "import", help="convert a ROBOTIS action file (motion_4096.bin) to motions",
        description="Convert every page of a ROBOTIS action file that plays into a darwind "
                    "motion; pages darwind may not play are skipped and named with the reason.")
    imp.add_argument("file", metavar="FILE.bin", help="the action file (motion_4096.bin)")
    imp.add_argument("-o", "--output", metavar="OUT.yaml",
                     help="motion file to write (default: print the YAML)")
    imp.add_argument("--calibration", metavar="FILE", help=cal_help)
    imp.set_defaults(func=_import)

    exp = commands.add_parser(
        "export", help="write motions as a ROBOTIS action file",
        description="Write motions as a ROBOTIS action file (256 pages of 512 bytes) that the "
                    "action editor opens; a motion's `page` is kept, the others take free "
                    "pages, longer motions a chain of pages.")
    exp.add_argument("files", nargs="*", metavar="MOTIONS.yaml",
                     help="motion files, each merged over the one before (default: the "
                          "shipped motions)")
    exp.add_argument("-o", "--output", required=True, metavar="OUT.bin", help="file to write")
    exp.add_argument("--base", metavar="FILE.bin",
                     help="start from this action file: its pages stay unless a motion is "
                          "written over them")
    exp.add_argument("--calibration", metavar="FILE", help=cal_help)
    exp.set_defaults(func=_export)

    chk = commands.add_parser(
        "check", help="check motion files as the daemon will and list their motions",
        description="Load motion files (default: the shipped ones), check every move against "
                    "the joint limits and the servos' speed, and list the motions.")
    chk.add_argument("files", nargs="*", metavar="MOTIONS.yaml",
                     help="motion files, each merged over the one before")
    chk.set_defaults(func=_check)
