"""The loop's two gait engines, the one in use, and its step: a cycle's walking.

Both engines are built once (the ZMP walker's gains take milliseconds, too long for a command
on the loop's thread). `step` steps the engine in use with the foot loads and answers its 12 leg
targets; it also keeps what telemetry records of the step (the phase-regulation events, the
step's CPU time) and what the ZMP walker held this cycle (a target at a joint limit, a leg at
its reach, a step at max_step_*): said in the log once per change, kept for status.
"""

from __future__ import annotations

import logging
import time

from darwind.cpg import Cpg
from darwind.cpg.params import load_preset
from darwind.gait import ENGINE_TITLES, ENGINES, GaitEngine
from darwind.telemetry.record import EVENT_BITS
from darwind.zmp import ZmpWalker

log = logging.getLogger("darwind.loop")

NOTHING_HELD: tuple[tuple[str, ...], bool, bool] = ((), False, False)


class Engines:
    """The CPG (`cpg`), the ZMP walker (`zmp`), the one in use (`current`) and its step."""

    def __init__(self, preset: str, engine: str, dt: float) -> None:
        """The CPG with the gait preset `preset`, the walker at the loop's period `dt`, and
        `engine` ("cpg" or "zmp") in use; ValueError naming the engines for any other."""
        self.cpg = Cpg(load_preset(preset))
        self.zmp = ZmpWalker(dt=dt)
        self.by_name: dict[str, GaitEngine] = {"cpg": self.cpg, "zmp": self.zmp}
        if engine not in self.by_name:
            raise ValueError(f"unknown gait engine {engine!r}; engines: {', '.join(ENGINES)}")
        self.current: GaitEngine = self.by_name[engine]
        self.code = ENGINES.index(engine)   # telemetry's engine field
        self.events = 0                     # this cycle's phase-regulation events (EVENT_BITS)
        self.cpu = 0.0                      # this cycle's step, CPU seconds
        self._held = NOTHING_HELD           # the ZMP walker's (clamped, unreachable, step_held)

    @property
    def regulating(self) -> bool:
        """Phase regulation acts: the CPG is in use and its master switch is on."""
        return self.current is self.cpg and bool(self.cpg.get("regulation"))

    def step(self, dt: float, load_left: float, load_right: float) -> list[float]:
        """One step of the engine in use: its 12 leg targets (darwind.cpg.conventions order)."""
        cpu = time.thread_time()
        if self.current is self.cpg:
            out = self.cpg.step(dt, load_left, load_right)
            self.cpu = time.thread_time() - cpu
            events = 0
            for ev in out.events:
                events |= EVENT_BITS[f"{ev.mechanism}_{ev.leg}"]
            self.events = events
            return out.targets
        step = self.zmp.step(dt, load_left, load_right)
        self.cpu = time.thread_time() - cpu
        if step.clamped or step.unreachable or step.step_held or self._held is not NOTHING_HELD:
            held = (step.clamped, step.unreachable, step.step_held)
            if held != self._held:   # the common case builds nothing: nothing held, as before
                self._report(held)
        return step.targets

    def cycle_done(self) -> None:
        """After the cycle's record: the next cycle's events and CPU start from none."""
        self.events = 0
        self.cpu = 0.0

    def switch(self, name: str) -> None:
        """Walk with engine `name` from the next cycle on, standing (the caller has checked that
        the engine in use stands still)."""
        new = self.by_name[name]
        new.reset()
        self.current = new
        self.code = ENGINES.index(name)
        self._held = NOTHING_HELD
        log.info("gait engine: %s", ENGINE_TITLES[name])

    def held(self) -> list[str]:
        """What the ZMP walker holds now, in words (status); nothing for the CPG."""
        return held_text(*self._held) if self.current is self.zmp else []

    def _report(self, held: tuple[tuple[str, ...], bool, bool]) -> None:
        """The walker started or stopped holding something: one line (rare). Nothing beyond a
        limit is sent: the walker holds the target at the limit."""
        if held != NOTHING_HELD:
            self._held = held
            log.warning("ZMP walker: %s", "; ".join(held_text(*held)))
        else:
            self._held = NOTHING_HELD
            log.info("ZMP walker: no target, leg or step held any more")


def held_text(clamped: tuple[str, ...], unreachable: bool, step_held: bool) -> list[str]:
    """What the ZMP walker held, in words for the log and status."""
    out = []
    if clamped:
        out.append(f"{', '.join(clamped)} held at the joint limit")
    if unreachable:
        out.append("a foot beyond the leg's reach: the leg straightened towards it")
    if step_held:
        out.append("the command asks for longer steps than max_step_x/y/yaw allow: held to them")
    return out
