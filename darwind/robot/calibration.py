"""Per-robot calibration: its schema, YAML merged over a stock default, strict checks.

``calibration/default.yaml`` holds a value for every key and works on a stock robot; a per-robot
file holds only what differs and is merged over it (mappings key by key, lists whole). Every key
is checked against the schema (darwind.settings): unknown keys are errors with a "did you mean"
suggestion, values must have the declared type and lie in the declared range, and each error
names the file, the line, the key, the value and the allowed range. All errors of a load are
reported together.

The schema is the dataclasses below: each field is a ``setting`` with its spec (type, range,
unit) and a one-line doc; `Calibration`'s fields are the sections. To add a section, declare its
dataclass and add one field to `Calibration` (and its values to default.yaml); nothing else
changes. Joint offsets may be keyed by joint name or by ID (1..20); they are stored by name
(`JointMap`, which motion files use too).

`write_overrides` updates a per-robot file (the calibrate commands use it): every other key is
kept, comments are not (PyYAML does not round-trip them), and nothing is written that would not
load.
"""

from __future__ import annotations

import os
import sys
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from darwind.robot import joints as joint_table
from darwind.settings import files
from darwind.settings.tree import (BAD, Cells, Choice, Context, Keyed, KeyPath, Number, Record,
                                   SettingsError, Spec, setting)

def _default_path() -> Path:
    """calibration/default.yaml: beside the package in a source tree or an editable install,
    else under <data>/share/darwind/ where an install puts it (pyproject's data-files): the
    interpreter's prefix (/usr for the Debian package, a venv) or, for Debian's pip outside a
    venv, its data directory /usr/local. Missing everywhere: the source path, named on load."""
    here = Path(__file__).resolve().parents[2] / "calibration" / "default.yaml"
    if here.exists():
        return here
    relative = Path("share", "darwind", "calibration", "default.yaml")
    for prefix in (sys.prefix, sysconfig.get_path("data")):
        if (Path(prefix) / relative).exists():
            return Path(prefix) / relative
    return here


DEFAULT_PATH = _default_path()


class CalibrationError(SettingsError):
    """A calibration file that does not follow the schema; `problems` lists every fault."""

    what = "calibration"


@dataclass(frozen=True, slots=True)
class Vec3:
    """A per-axis value for the CM-730's x, y, z sensor axes."""

    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Axes(Keyed):
    """x, y and z, each with the same spec; builds a `Vec3`."""

    item: Spec

    def keys(self) -> dict[str, Spec]:
        return {"x": self.item, "y": self.item, "z": self.item}

    def describe(self) -> str:
        return f"a mapping x, y, z of {self.item.describe()}"

    def build(self, value: Any, path: KeyPath, ctx: Context) -> Any:
        items = self.build_items(value, path, ctx)
        return BAD if items is BAD else Vec3(**items)


@dataclass(frozen=True)
class JointMap(Keyed):
    """One value per joint, keyed by name or ID in files, by name once loaded."""

    item: Spec

    def keys(self) -> dict[str, Spec]:
        return {j.name: self.item for j in joint_table.JOINTS}

    def canonical(self, key: Any) -> Any:
        if isinstance(key, int) and not isinstance(key, bool) and key in joint_table.BY_ID:
            return joint_table.BY_ID[key].name
        return key

    def known(self) -> str:
        return ", ".join(self.keys()) + ", or IDs 1..20"

    def describe(self) -> str:
        return f"a mapping joint name or ID (1..20) -> {self.item.describe()}"

    def build(self, value: Any, path: KeyPath, ctx: Context) -> Any:
        return self.build_items(value, path, ctx)


# ---- the schema --------------------------------------------------------------------------------

_COUNTS = Number(float, 412, 612, "counts")


@dataclass(frozen=True, slots=True)
class ImuCalibration:
    """CM-730 gyro and accelerometer: zero points and scales (docs/robot.md, IMU)."""

    gyro_bias_counts: Vec3 = setting(Axes(_COUNTS), "gyro reading at rest per axis (nominal 512); "
                                                    "measured by `darwind calibrate imu`")
    gyro_dps_per_count: float = setting(Number(float, 0.1, 10.0, "deg/s per count"),
                                        "gyro scale: 500/512 per the ROBOTIS e-Manual (+/-500 "
                                        "deg/s); Webots and NUbots imply about 3.1-3.5 (+/-1600 "
                                        "deg/s)")
    accel_zero_counts: Vec3 = setting(Axes(_COUNTS), "accelerometer reading at 0 g per axis "
                                                     "(nominal 512)")
    accel_gain: Vec3 = setting(Axes(Number(float, 0.5, 2.0)), "factor on the nominal 4 g / 512 "
                                                              "counts, per axis")


@dataclass(frozen=True, slots=True)
class FootCalibration:
    """One foot's FSR board: per-cell zero, contact threshold, centre-of-pressure axis signs."""

    zero_n: tuple[float, float, float, float] = setting(
        Cells(Number(float, 0.0, 20.0, "N"), 4),
        "reading of FSR1..FSR4 with the foot in the air, subtracted from every reading")
    load_threshold_n: float = setting(Number(float, 0.5, 30.0, "N"),
                                      "centre of the foot's contact floor band: the CPG's "
                                      "load_threshold_L/R")
    cop_x_sign: int = setting(Choice((1, -1)), "+1 if FSR_X grows towards the toes on this foot")
    cop_y_sign: int = setting(Choice((1, -1)), "+1 if FSR_Y grows towards the robot's left")


@dataclass(frozen=True, slots=True)
class FsrCalibration:
    """Both feet (FSR board IDs 111 right, 112 left) and the contact hysteresis they share.

    The absolute floor of phase regulation's contact test (the CPG's load_threshold_L/R and
    load_hysteresis): a foot reading below threshold - hysteresis/2 is lifted; above threshold +
    hysteresis/2 it is on the ground, and then its share of both feet's load decides whether it
    counts as loaded (the CPG's load_share_on/off and bearing_share_on/off, which need no
    calibration: darwind/cpg/params.py).
    """

    load_hysteresis_n: float = setting(Number(float, 0.0, 10.0, "N"), "width of the contact "
                                       "floor band: the CPG's load_hysteresis")
    right: FootCalibration = setting(Record(FootCalibration), "right foot, board ID 111")
    left: FootCalibration = setting(Record(FootCalibration), "left foot, board ID 112")

    def cpg_params(self) -> dict[str, float]:
        """The CPG parameters this calibration sets: the contact floor per foot and its band."""
        return {"load_threshold_L": self.left.load_threshold_n,
                "load_threshold_R": self.right.load_threshold_n,
                "load_hysteresis": self.load_hysteresis_n}

    def problems(self) -> list[tuple[tuple[str, ...], str]]:
        """Cross-key rule: the lifted level of each foot must stay above 0 N."""
        return [((f"{side}.load_threshold_n", "load_hysteresis_n"),
                 f"{side}.load_threshold_n ({foot.load_threshold_n}) must exceed half of "
                 f"load_hysteresis_n ({self.load_hysteresis_n}) so that a lifted foot reads lifted")
                for side, foot in (("right", self.right), ("left", self.left))
                if foot.load_threshold_n <= self.load_hysteresis_n / 2]


@dataclass(frozen=True, slots=True)
class BallSettings:
    """Ball colour and size for the vision process (ROBOTIS ColorFinder semantics)."""

    hue_deg: float = setting(Number(float, 0.0, 360.0, "deg"), "ball hue")
    hue_tolerance_deg: float = setting(Number(float, 0.0, 180.0, "deg"), "accepted +/- around it")
    min_saturation_pct: float = setting(Number(float, 0.0, 100.0, "%"), "least saturation")
    min_value_pct: float = setting(Number(float, 0.0, 100.0, "%"), "least value (brightness)")
    min_area_pct: float = setting(Number(float, 0.0, 100.0, "% of frame"), "smallest ball")
    max_area_pct: float = setting(Number(float, 0.0, 100.0, "% of frame"), "largest ball")

    def problems(self) -> list[tuple[tuple[str, ...], str]]:
        """Cross-key rule: the size window must be open."""
        if self.min_area_pct < self.max_area_pct:
            return []
        return [(("min_area_pct", "max_area_pct"), f"min_area_pct ({self.min_area_pct}) must be "
                                                   f"below max_area_pct ({self.max_area_pct})")]


_DRIVER_DEFAULT = "; -1 = driver default"


@dataclass(frozen=True, slots=True)
class CameraSettings:
    """V4L2 controls the vision process sets at start-up (ROBOTIS LinuxCamera). A manual value
    switches its automatic off first (exposure and gain: auto exposure; white balance: auto
    white balance); -1 leaves both to the driver (darwind.vision.calibration.opencv_controls)."""

    exposure: int = setting(Number(int, -1, 10000), "absolute exposure" + _DRIVER_DEFAULT)
    gain: int = setting(Number(int, -1, 255), "gain" + _DRIVER_DEFAULT)
    white_balance: int = setting(Number(int, -1, 10000, "K"), "white balance" + _DRIVER_DEFAULT)
    brightness: int = setting(Number(int, -1, 255), "brightness" + _DRIVER_DEFAULT)
    contrast: int = setting(Number(int, -1, 255), "contrast" + _DRIVER_DEFAULT)
    saturation: int = setting(Number(int, -1, 255), "saturation" + _DRIVER_DEFAULT)


OFFSET_RANGE = 512  # counts (45 deg): a horn off by three spline teeth, never an absolute position


@dataclass(frozen=True, slots=True)
class Calibration:
    """Everything per-robot. Each field is one top-level section of the YAML file."""

    joint_offsets: dict[str, int] = setting(
        JointMap(Number(int, -OFFSET_RANGE, OFFSET_RANGE, "counts")),
        "raw counts added to each goal (ROBOTIS [Offset] semantics), by joint name or ID")
    imu: ImuCalibration = setting(Record(ImuCalibration), "gyro and accelerometer")
    fsr: FsrCalibration = setting(Record(FsrCalibration), "foot pressure boards")
    ball: BallSettings = setting(Record(BallSettings), "ball colour for vision")
    camera: CameraSettings = setting(Record(CameraSettings), "camera controls")


SCHEMA = Record(Calibration)


# ---- reading and writing -----------------------------------------------------------------------

def load_calibration(path: str | os.PathLike | None = None,
                     default: str | os.PathLike = DEFAULT_PATH) -> Calibration:
    """The default calibration with the per-robot file at `path` (if any) merged over it."""
    return files.load_tree(SCHEMA, [default] + ([path] if path is not None else []),
                           CalibrationError)


def check_overrides(tree: Mapping[str, Any], source: str,
                    lines: dict[KeyPath, int] | None = None) -> dict:
    """Validate a partial tree (as a per-robot file would hold it); return it normalised."""
    return files.check_tree(SCHEMA, tree, source, lines, CalibrationError)


def write_overrides(path: str | os.PathLike, updates: Mapping[str, Any],
                    default: str | os.PathLike = DEFAULT_PATH) -> dict:
    """Merge `updates` into the per-robot file at `path` (created if absent), keeping the rest.

    Nothing is written unless the result loads over `default`; returns the file's new tree.
    """
    return files.write_overrides(path, updates, default, SCHEMA, CalibrationError)


def dump_yaml(tree: Mapping[str, Any]) -> str:
    """A checked calibration tree as YAML, sections and keys in schema order."""
    return files.dump_yaml(tree, SCHEMA)
