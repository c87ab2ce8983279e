"""The CM-730's two back buttons, MODE and START: debounced presses, taken when released, a long
press of START, and the menu of modes that MODE steps through.

Pure: `Buttons.step(mode, start, dt)` takes each cycle's two button bits (None when the CM-730
was not heard: the last reading holds) and returns the cycle's event, one of EVENTS.

- Debouncing. A button's state changes once its raw bit has read the same for ``debounce_s``
  (the board's firmware reads the two pins as they are and the framework takes every change of
  the register as a press, so a bouncing contact would count twice).
- A press is taken on its release, so a held button never repeats and a long press is never a
  short one first. START held for ``long_press_s`` is START_LONG at that moment, while still
  held (stopping a robot must not wait for the finger to let go); its release is then nothing.
  The times count from the first raw reading of the press, the debounce included.
- The menu (`ModeMenu`): MODE steps to the next mode, wrapping; while something runs, MODE stops
  it and goes back to the first mode, as the ROBOTIS demo's StatusCheck::Check does. What START
  does with the selected mode is `start_action`'s decision.
- A menu entry is a behaviour mode or ``motion:NAME``, a motion START plays once (the demo's
  MOTION mode plays its action pages the same way); `menu_motion` tells them apart and
  `unknown_motions` finds the entries that name no motion, for the daemon to refuse at load.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Collection

NONE, MODE, START, START_LONG = range(4)
MOTION_ENTRY = "motion:"   # a menu entry "motion:NAME" plays motion NAME
EVENTS = ("none", "mode", "start", "start_long")   # by code, as telemetry names them


@dataclass(frozen=True, slots=True)
class ButtonConfig:
    """How the buttons are read; the values are daemon.yaml's buttons section."""

    enabled: bool                 # False: the button register is ignored
    debounce_s: float             # a raw bit must hold this long to count
    long_press_s: float           # START held this long: the safe state
    modes: tuple[str, ...]        # what MODE cycles through, the first one selected at start


class Debounced:
    """One button: its debounced state and how long it has been held."""

    __slots__ = ("debounce_s", "pressed", "held_s", "_raw", "_stable_s")

    def __init__(self, debounce_s: float) -> None:
        self.debounce_s = debounce_s
        self.pressed = False
        self.held_s = 0.0       # since the press's first raw reading, while pressed
        self._raw = False
        self._stable_s = 0.0    # how long the raw bit has read as it does now

    def step(self, raw: bool | None, dt: float) -> int:
        """One reading (None: none this cycle, the last one holds); +1 on the debounced press,
        -1 on the debounced release, 0 otherwise."""
        if raw is None:
            raw = self._raw
        if raw != self._raw:
            self._raw = raw
            self._stable_s = 0.0
        else:
            self._stable_s += dt
        if self.pressed:
            self.held_s += dt
        if raw == self.pressed or self._stable_s < self.debounce_s:
            return 0
        self.pressed = raw
        if raw:
            self.held_s = self._stable_s
            return 1
        return -1


class Buttons:
    """MODE and START, debounced, turned into events; counts the events and keeps the last."""

    __slots__ = ("config", "mode", "start", "count", "last", "_long_done")

    def __init__(self, config: ButtonConfig) -> None:
        self.config = config
        self.mode = Debounced(config.debounce_s)
        self.start = Debounced(config.debounce_s)
        self.count = 0          # events so far
        self.last = NONE        # the latest event
        self._long_done = False

    @property
    def held(self) -> int:
        """The debounced states as the register has them: bit 0 MODE, bit 1 START."""
        return (1 if self.mode.pressed else 0) | (2 if self.start.pressed else 0)

    def step(self, mode: bool | None, start: bool | None, dt: float) -> int:
        """This cycle's readings in, this cycle's event out (NONE, MODE, START or START_LONG).
        Both buttons in one cycle: START's event wins, MODE's is dropped."""
        event = MODE if self.mode.step(mode, dt) < 0 else NONE
        edge = self.start.step(start, dt)
        if edge > 0:
            self._long_done = False
        elif edge < 0:
            if not self._long_done:
                event = START
        if (self.start.pressed and not self._long_done
                and self.start.held_s >= self.config.long_press_s):
            self._long_done = True
            event = START_LONG
        if event:
            self.count += 1
            self.last = event
        return event


class ModeMenu:
    """The modes MODE steps through, and which one is selected (its index shows on the panel)."""

    __slots__ = ("modes", "index")

    def __init__(self, modes: tuple[str, ...]) -> None:
        self.modes = modes
        self.index = 0

    @property
    def selected(self) -> str:
        """The mode START would start."""
        return self.modes[self.index]

    def on_mode(self, running: bool) -> bool:
        """A MODE press: True means stop what runs (the menu is back at its first mode),
        False that the next mode is selected."""
        if running:
            self.index = 0
            return True
        self.index = (self.index + 1) % len(self.modes)
        return False


def menu_motion(entry: str) -> str | None:
    """The motion a menu entry plays ("motion:wave": "wave"), or None for a behaviour mode."""
    return entry[len(MOTION_ENTRY):] if entry.startswith(MOTION_ENTRY) else None


def unknown_motions(modes: tuple[str, ...], motions: Collection[str]) -> list[str]:
    """The menu's ``motion:NAME`` entries whose NAME is none of `motions`."""
    return [entry for entry in modes
            if (name := menu_motion(entry)) is not None and name not in motions]


# What a START press does (start_action's answers).
STAND_UP, BUSY, BEGIN, STOP = "stand_up", "busy", "start", "stop"


def start_action(selected: str, mode: str, walking: bool, playing: bool = False) -> str:
    """What a short START press does with the `selected` mode while the robot is in `mode`
    (walking or not; `playing`: a motion plays, not a get-up): STAND_UP out of the safe state,
    BUSY while it stands up, STOP if the selected mode is the one running (walk: while it
    walks; a motion entry: while a motion plays, which its links may have moved on from), else
    BEGIN it ("idle" begun is a stop of whatever runs)."""
    if mode == "safe":
        return STAND_UP
    if mode == "starting":
        return BUSY
    if menu_motion(selected) is not None:
        return STOP if mode == "motion" and playing else BEGIN
    if selected != "idle" and mode == selected and (walking or selected != "walk"):
        return STOP
    return BEGIN
