"""ROBOTIS action-file pages <-> darwind motions: what each field means, both ways.

A page that plays becomes one motion, a motion becomes one page or, when it has more than 7
poses or its poses change stiffness, a chain of pages linked by ``next``. How each field maps
(sources: ROBOTIS ``Framework/src/motion/modules/Action.cpp`` and ``MotionManager.cpp``;
docs/motion-file.md has the whole table):

- name -> the motion's name, made a darwind name (lower case, ``_`` for anything else; empty or
  taken: ``page<N>``/``<name>_p<N>``); the page number is kept in ``page``.
- step time and pause are counted in motion-timer ticks of 8 ms (MotionModule::TIME_UNIT); the
  page's speed scales them as Action::Process does: a step moves for max(1, time*speed/32)
  ticks and pauses for pause*32/speed ticks (integer divisions). darwind keeps the seconds; an
  export picks a speed (32 when it can) that gives the same ticks back.
- accel -> accel_s (ticks); 0, which ROBOTIS plays with a jump in speed, becomes one tick.
- repeat, next, exit -> the same, links by motion name; a link to a page that does not play is
  no link (Action::Process ends there too).
- slope -> stiffness: Action::Process sets P = (256 >> (slope >> 4)) << 2 from the high
  nibble: 0x55 -> 32 (the default), 0x44 -> 64, 0x77 -> 8. A nibble below 3 gives P >= 256,
  which CM730::SyncWrite truncates to a byte (0: a limp joint); such pages are refused.
- position[ID] for IDs 1..20 -> joint-space degrees: the word is the goal before the [Offset]
  (MotionManager::Process writes word + offset), so it goes through the calibration's ServoMap
  as that goal: degrees = ServoMap(offsets).angles(word + offset), kept to 0.001 deg (a count
  is 0.088 deg, so export finds the same word). 0x4000 (invalid) -> the joint is left out of
  the pose (it holds). IDs 0 and 21..30 are not servos of the DARwIn-OP.

Refused (with the page and the field): speed-based pages (schedule 0, whose step times depend
on where the robot happens to be), a speed of 0, the action editor's torque-off mark (0x2000,
which Action::Process would play as count 8192), words beyond 4095.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Mapping

from darwind.motion.actionfile import (INVALID, PAGES, STEPS, TIME_BASE,
                                       TORQUE_OFF, WORDS, ActionFileError, Page, Step)
from darwind.motion.check import check_motions
from darwind.motion.model import NAME, TICK_S, Motion, Pose
from darwind.robot.convert import ServoMap
from darwind.robot.joints import JOINTS
from protocol.tables.mx28 import CENTRE, RESOLUTION

ANGLE_DIGITS = 3           # 0.001 deg: a count is 0.088 deg, so the count comes back exactly
SPEED_UNIT = 32            # the page speed that plays steps at their own time (Action::Process)
P_DEFAULT = 32
_SLUG = re.compile(r"[^a-z0-9_-]+")


def slope_gain(slope: int) -> int:
    """The P gain Action::Process sets for a slope byte (its high nibble)."""
    return (256 >> (slope >> 4)) << 2


def gain_slope(p_gain: int) -> int | None:
    """The slope byte (both nibbles) that gives P gain `p_gain`, or None if none does."""
    for nibble in range(3, 8):
        if slope_gain(nibble << 4) == p_gain:
            return nibble << 4 | nibble
    return None


WRITABLE_GAINS = tuple(slope_gain(n << 4) for n in range(3, 8))   # 128, 64, 32, 16, 8


# ---- import -------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Imported:
    """What an import made: the motions that may play, the pages skipped and why, and notes
    about conversions a person should know of."""

    motions: dict[str, Motion]
    skipped: tuple[str, ...]
    notes: tuple[str, ...]


def import_pages(pages: list[Page | None], source: str,
                 offsets: Mapping[str, int] | None = None) -> Imported:
    """Every page that plays, as a motion; pages darwind may not play are skipped, named."""
    servo = ServoMap(JOINTS, offsets or {})
    names = _names(pages)
    problems: list[str] = []
    notes: list[str] = []
    motions: dict[str, Motion] = {}
    for index, page in enumerate(pages):
        if page is None or not page.plays or index == 0:
            continue
        motion = _motion(index, page, names, servo, problems, notes)
        if motion is not None:
            motions[motion.name] = motion
    if problems:
        raise ActionFileError(source, problems)
    motions, skipped = _playable(motions)
    return Imported(motions, tuple(skipped), tuple(notes))


def _names(pages: list[Page | None]) -> dict[int, str]:
    """darwind names for the pages that play, unique, in page order."""
    names: dict[int, str] = {}
    taken: set[str] = set()
    for index, page in enumerate(pages):
        if page is None or not page.plays or index == 0:
            continue
        slug = _SLUG.sub("_", page.title.strip().lower()).strip("_-")[:30]
        if not slug or not NAME.fullmatch(slug):
            slug = f"page{index}"
        if slug in taken:
            slug = f"{slug}_p{index}"
        taken.add(slug)
        names[index] = slug
    return names


def _motion(index: int, page: Page, names: dict[int, str], servo: ServoMap,
            problems: list[str], notes: list[str]) -> Motion | None:
    where = f"page {index} {page.title!r}"
    if page.schedule != TIME_BASE:
        problems.append(f"{where}: schedule (byte 16) is 0x{page.schedule:02x}, a speed-based "
                        f"page, whose step times depend on where the robot is when it starts; "
                        f"darwind reads time-based pages (0x0a): switch it with the action "
                        f"editor's 'time' command")
        return None
    if page.speed == 0:
        problems.append(f"{where}: speed (byte 22) is 0; Action::Process divides by it")
        return None
    gains = {}
    for j in JOINTS:
        slope = page.slope[j.id]
        p = slope_gain(slope)
        if p > 254:
            problems.append(f"{where}: slope[{j.id}] (byte {32 + j.id}, {j.name}) is "
                            f"0x{slope:02x}: P gain {p}, which CM730::SyncWrite truncates to "
                            f"{p & 0xFF} (a limp joint)")
        elif p != P_DEFAULT:
            gains[j.name] = p
    poses = []
    for k, step in enumerate(page.steps[:page.stepnum]):
        goals = [CENTRE + offset for offset in servo.offsets]   # as MotionManager writes them
        given = []
        for slot, (j, offset) in enumerate(zip(JOINTS, servo.offsets)):
            word = step.positions[j.id]
            if word & INVALID:
                continue
            if word & TORQUE_OFF or word >= RESOLUTION:
                what = ("the action editor's torque-off mark (0x2000), which Action plays as "
                        "count 8192" if word & TORQUE_OFF else "beyond the servo's 0..4095")
                problems.append(f"{where}: step {k + 1} position[{j.id}] ({j.name}) is "
                                f"{word}: {what}")
                continue
            goals[slot] = word + offset
            given.append(slot)
        angles = servo.angles(goals)
        ticks = max(1, step.time * page.speed >> 5)
        pause = (step.pause << 5) // page.speed
        poses.append(Pose(play_s=round(ticks * TICK_S, 6),
                          joints={JOINTS[slot].name: round(angles[slot], ANGLE_DIGITS)
                                  for slot in given},
                          pause_s=round(pause * TICK_S, 6)))
    if page.accel == 0:
        notes.append(f"{where}: accel 0 (a jump in speed at every step) played with one tick "
                     f"(8 ms) of blend")
    links = {}
    for key in ("next", "exit"):
        target = getattr(page, key)
        links[key] = names.get(target) if target else None
        if target and target not in names:
            notes.append(f"{where}: {key} links to page {target}, which does not play: no link")
    return Motion(poses=tuple(poses), accel_s=round(max(page.accel, 1) * TICK_S, 6),
                  repeat=page.repeat, next=links["next"], exit=links["exit"], stiffness=gains,
                  page=index, name=names[index],
                  doc=f"ROBOTIS page {index} {page.title!r}")


def _playable(motions: dict[str, Motion]) -> tuple[dict[str, Motion], list[str]]:
    """The motions that pass darwind's check, and a line per page left out and why (a page that
    links to one left out goes too: its link could not be followed)."""
    skipped: list[str] = []
    while True:
        findings = check_motions(motions)
        if not findings:
            return motions, skipped
        bad: dict[str, str] = {}
        for f in findings:
            step = "" if f.pose is None else f", step {f.pose + 1}"
            bad.setdefault(f.motion, f"{step}: {f.message}")
        for name, why in bad.items():
            m = motions.pop(name)
            skipped.append(f"page {m.page} ({name}){why}")
        gone = set(bad)
        while True:       # a chain is one motion to its owner: no part of it plays cut short
            linking = [n for n, m in motions.items() if m.next in gone or m.exit in gone]
            if not linking:
                break
            for name in linking:
                m = motions.pop(name)
                target = m.next if m.next in gone else m.exit
                skipped.append(f"page {m.page} ({name}): links to {target}, skipped")
                gone.add(name)


# ---- export -------------------------------------------------------------------------------------

def export_motions(motions: Mapping[str, Motion], offsets: Mapping[str, int] | None = None,
                   base: list[Page | None] | None = None) -> tuple[list[Page | None], list[str]]:
    """Pages for `motions` (over `base`'s, if given: those not written over are kept), and notes
    about values rounded to what a page holds. ActionFileError names every motion that cannot be
    written."""
    pages: list[Page | None] = list(base) if base is not None else [None] * PAGES
    servo = ServoMap(JOINTS, offsets or {})
    problems: list[str] = []
    notes: list[str] = []
    chunks = {name: _chunks(m) for name, m in motions.items()}
    first = _assign(motions, chunks, pages, problems)
    for name, m in motions.items():
        if name not in first:
            continue
        numbers = first[name]
        for i, (k0, poses) in enumerate(chunks[name]):
            last = i + 1 == len(chunks[name])
            nxt = first.get(m.next, [0])[0] if last and m.next else (
                0 if last else numbers[i + 1])
            page = _page(m, k0, poses, nxt, first.get(m.exit, [0])[0] if m.exit else 0,
                         servo, problems, notes)
            if page is not None:
                pages[numbers[i]] = page
    if problems:
        raise ActionFileError("export", problems)
    return pages, notes


def _chunks(m: Motion) -> list[tuple[int, tuple[Pose, ...]]]:
    """The motion's poses cut into pages: at most 7 each, a new page where stiffness changes."""
    out: list[tuple[int, list[Pose]]] = []
    for k, pose in enumerate(m.poses):
        if not out or len(out[-1][1]) == STEPS or pose.stiffness != out[-1][1][-1].stiffness:
            out.append((k, []))
        out[-1][1].append(pose)
    return [(k, tuple(poses)) for k, poses in out]


def _assign(motions: Mapping[str, Motion], chunks: dict, pages: list[Page | None],
            problems: list[str]) -> dict[str, list[int]]:
    """Page numbers for each motion's chunks: its own `page` first, then free pages."""
    used: dict[int, str] = {}
    for name, m in motions.items():
        if m.page is not None:
            if m.page in used:
                problems.append(f"{name}: page {m.page} is also {used[m.page]}'s")
            used[m.page] = name
        if len(chunks[name]) > 1 and m.repeat > 1:
            problems.append(f"{name}: {len(m.poses)} poses make {len(chunks[name])} pages, and "
                            f"a page repeats alone: a chain cannot repeat {m.repeat} times; "
                            f"split it into motions of at most {STEPS} poses")
    free = (n for n in range(1, PAGES)
            if n not in used and ((page := pages[n]) is None or not page.plays))
    first: dict[str, list[int]] = {}
    for name, m in motions.items():
        numbers = [m.page] if m.page is not None else []
        try:
            while len(numbers) < len(chunks[name]):
                numbers.append(next(free))
        except StopIteration:
            problems.append(f"{name}: no free page left (an action file has {PAGES - 1})")
            continue
        first[name] = numbers
    return first


def _page(m: Motion, k0: int, poses: tuple[Pose, ...], nxt: int, exit_page: int,
          servo: ServoMap, problems: list[str], notes: list[str]) -> Page | None:
    where = f"{m.name}, poses {k0}..{k0 + len(poses) - 1}"
    stiffness = m.stiffness_of(poses[0])
    slope = [0] * WORDS
    for j in JOINTS:
        p = stiffness.get(j.name, P_DEFAULT)
        s = gain_slope(p)
        if s is None:
            problems.append(f"{where}: {j.name} stiffness {p} cannot be written: a page's "
                            f"slope gives P = {', '.join(map(str, WRITABLE_GAINS))}")
            return None
        slope[j.id] = s
    slope[0] = slope[1]
    accel = _ticks(m.accel_s, f"{m.name}: accel_s", notes)
    if accel > 255:
        problems.append(f"{m.name}: accel_s {m.accel_s} s is more than a page's 255 ticks "
                        f"(2.04 s)")
        return None
    times = [(_ticks(p.play_s, f"{m.name}, pose {k0 + i}: play_s", notes),
              _ticks(p.pause_s, f"{m.name}, pose {k0 + i}: pause_s", notes))
             for i, p in enumerate(poses)]
    found = _speed_for(times)
    if found is None:
        problems.append(f"{where}: no page speed gives these play and pause times (a step "
                        f"plays at most 255 x 255/32 ticks, 16.3 s, and pauses at most 255 x "
                        f"32 ticks; long play times and long pauses do not fit one page)")
        return None
    speed, bytes_ = found
    steps = []
    for pose, (t_byte, p_byte) in zip(poses, bytes_):
        servo.encode([pose.joints.get(j.name, 0.0) for j in JOINTS])
        words = [INVALID] * WORDS
        for slot, j in enumerate(JOINTS):
            if j.name in pose.joints:     # the goal, less the offset MotionManager adds
                words[j.id] = servo.goals[slot] - servo.offsets[slot]
        steps.append(Step(tuple(words), p_byte, t_byte))
    steps += [Step()] * (STEPS - len(steps))
    return Page(name=m.name.encode("ascii")[:13], repeat=m.repeat, schedule=TIME_BASE,
                stepnum=len(poses), speed=speed, accel=max(accel, 1), next=nxt, exit=exit_page,
                slope=tuple(slope), steps=tuple(steps))


def _ticks(seconds: float, what: str, notes: list[str]) -> int:
    ticks = seconds / TICK_S
    whole = round(ticks)
    if abs(ticks - whole) > 1e-6:
        notes.append(f"{what} {seconds} s rounded to {whole * TICK_S:.3f} s (whole 8 ms ticks)")
    return whole


def _speed_for(times: list[tuple[int, int]]) -> tuple[int, list[tuple[int, int]]] | None:
    """A page speed and (time, pause) bytes per step that play exactly these ticks: 32 if it
    does, else the nearest that does."""
    for speed in sorted(range(1, 256), key=lambda s: (abs(s - SPEED_UNIT), s)):
        out = []
        for play, pause in times:
            t = math.ceil(play * SPEED_UNIT / speed)
            p = math.ceil(pause * speed / SPEED_UNIT)
            if t > 255 or p > 255 or max(1, t * speed >> 5) != play or (p << 5) // speed != pause:
                break
            out.append((t, p))
        else:
            return speed, out
    return None
