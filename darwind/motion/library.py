"""Motion files: loaded, checked and refused as a whole, like the calibration; written back.

``load_motions(paths)`` reads YAML files of motions (names -> motions, darwind.motion.model),
each merged over the ones before (a motion by name, key by key: a file may change one motion's
``accel_s`` and nothing else), and checks the result: the schema (types, ranges, unknown keys)
and then everything that needs all motions at once (darwind.motion.check: links, joint limits
over every move, servo speed). Every problem of every file is reported together, each with the
file and line of the key at fault; nothing loads unless all of it may play.

The shipped motions are the YAML files in darwind/motion/library/ (``shipped_paths()``), the
motion counterpart of darwind/cpg/presets/.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import yaml

from darwind.motion.check import MAX_SPEED_DPS, check_motions
from darwind.motion.model import DEFAULT_ACCEL_S, Motion, Named, Pose
from darwind.settings.files import load_tree
from darwind.settings.tree import Context, KeyPath, SettingsError
from darwind.robot.joints import JOINTS


class MotionError(SettingsError):
    """Motion files that cannot be played; `problems` lists every fault with its file and line."""

    what = "motions"


class _Checked(Named):
    """The motion file schema, with the whole-library checks run once the motions are built."""

    def __init__(self, max_speed_dps: float) -> None:
        self.max_speed_dps = max_speed_dps

    def build(self, value: Any, path: KeyPath, ctx: Context) -> Any:
        motions = super().build(value, path, ctx)
        if not ctx.problems:
            for finding in check_motions(motions, self.max_speed_dps):
                ctx.fail(path + finding.path(), finding.text(motions))
        return motions


@dataclass(frozen=True)
class MotionLibrary:
    """Motions that passed every check, by name."""

    motions: Mapping[str, Motion]

    def __contains__(self, name: object) -> bool:
        return name in self.motions

    def __iter__(self) -> Iterator[str]:
        return iter(self.motions)

    def __len__(self) -> int:
        return len(self.motions)

    def get(self, name: str) -> Motion:
        """A motion by name, with an error that lists the known ones."""
        try:
            return self.motions[name]
        except KeyError:
            raise KeyError(f"no motion {name!r}; known: "
                           f"{', '.join(sorted(self.motions)) or 'none'}") from None


def library_dir() -> Path:
    """darwind/motion/library/, where the shipped motions live."""
    return Path(str(resources.files("darwind.motion").joinpath("library")))


def shipped_paths() -> list[Path]:
    """The shipped motion files, in name order."""
    return sorted(library_dir().glob("*.yaml"))


def load_motions(paths: Sequence[str | os.PathLike] | None = None,
                 max_speed_dps: float = MAX_SPEED_DPS) -> MotionLibrary:
    """The motions of `paths` (default: the shipped ones), each file merged over the one before,
    checked; MotionError lists every problem."""
    files = list(shipped_paths() if paths is None else paths)
    return MotionLibrary(load_tree(_Checked(max_speed_dps), files, MotionError))


def listing(motions: Mapping[str, Motion]) -> dict[str, dict[str, Any]]:
    """The motions as motion.list answers, in name order (telemetry's motion codes count in
    it): what each does, its poses, its play time (poses' play and pause times over its
    repeats; the first move may take longer, rate-limited), its ROBOTIS page, its links, and
    how the robot must lie for it if it is a get-up."""
    from darwind.motion.getup import GETUP_MOTION
    lying = {name: side for side, name in GETUP_MOTION.items()}
    return {name: {"doc": m.doc, "poses": len(m.poses),
                   "seconds": round(m.repeat * sum(p.play_s + p.pause_s for p in m.poses), 3),
                   "page": m.page, "next": m.next, "exit": m.exit, "getup": lying.get(name)}
            for name, m in sorted(motions.items())}


# ---- writing ------------------------------------------------------------------------------------

class _Dumper(yaml.SafeDumper):
    """Block mappings; a pose's joint and stiffness maps on one line each."""


class _Flow(dict):
    """A mapping dumped in flow style: {r_knee: 40.0, ...}."""


_Dumper.add_representer(_Flow, lambda dumper, data: dumper.represent_mapping(
    "tag:yaml.org,2002:map", data, flow_style=True))


def motion_tree(motion: Motion) -> dict[str, Any]:
    """A motion as its file entry: defaults left out, joints in ID order."""
    tree: dict[str, Any] = {}
    if motion.doc:
        tree["doc"] = motion.doc
    if motion.page is not None:
        tree["page"] = motion.page
    if motion.accel_s != DEFAULT_ACCEL_S:
        tree["accel_s"] = motion.accel_s
    if motion.repeat != 1:
        tree["repeat"] = motion.repeat
    for key in ("next", "exit"):
        if getattr(motion, key) is not None:
            tree[key] = getattr(motion, key)
    if motion.stiffness:
        tree["stiffness"] = _by_id(motion.stiffness)
    tree["poses"] = [_pose_tree(p) for p in motion.poses]
    return tree


def _pose_tree(pose: Pose) -> dict[str, Any]:
    tree: dict[str, Any] = {"play_s": pose.play_s}
    if pose.pause_s:
        tree["pause_s"] = pose.pause_s
    if pose.stiffness:
        tree["stiffness"] = _by_id(pose.stiffness)
    tree["joints"] = _by_id(pose.joints)
    return tree


def _by_id(values: Mapping[str, Any]) -> _Flow:
    return _Flow((j.name, values[j.name]) for j in JOINTS if j.name in values)


def dump_motions(motions: Mapping[str, Motion], header: str = "") -> str:
    """Motions as a motion file's text (ending with a newline), with `header` as comment lines."""
    comment = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    body = yaml.dump({name: motion_tree(m) for name, m in motions.items()}, Dumper=_Dumper,
                     sort_keys=False, default_flow_style=False, width=100)
    return comment + body
