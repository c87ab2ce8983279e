"""Absolute-deadline ticking for the 125 Hz loop: no drift, no catch-up bursts.

Deadlines are ``start + n * period`` on the monotonic clock. The ticker sleeps until the next
deadline (CPython 3.11 sleeps with clock_nanosleep on CLOCK_MONOTONIC) and reports how late it
woke. A cycle that ran past one or more later deadlines is an overrun: those deadlines are
counted and skipped, never run back to back; a cycle that only ran past its successor's
deadline is counted as an overrun and that successor starts at once, late.
"""

from __future__ import annotations

import time
from typing import Callable

CYCLE_S = 0.008
"""The control cycle: the ROBOTIS motion timer's 8 ms (MotionManager), the period of the loop at
daemon.yaml's default rate (125 Hz), and the step of everything that plays the loop's part
(experiments, benches, the ZMP walker's default sample time)."""


class Ticker:
    """Yields control at absolute monotonic deadlines ``start + n * period``."""

    __slots__ = ("period", "_clock", "_sleep", "start", "deadline", "cycle", "overruns",
                 "skipped", "lateness")

    def __init__(self, period_s: float, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if period_s <= 0:
            raise ValueError(f"loop period must be positive, got {period_s}")
        self.period = period_s
        self._clock = clock
        self._sleep = sleep
        self.start = clock()
        self.deadline = self.start
        self.cycle = 0
        self.overruns = 0      # cycles that found their deadline already passed
        self.skipped = 0       # deadlines dropped because a cycle ran more than a period
        self.lateness = 0.0    # seconds between the last deadline and waking up

    def wait(self) -> float:
        """Sleep until the next deadline; return the time woken (monotonic seconds)."""
        self.cycle += 1
        deadline = self.start + self.cycle * self.period
        now = self._clock()
        if now >= deadline:
            self.overruns += 1
            if now >= deadline + self.period:
                missed = int((now - deadline) / self.period)
                self.skipped += missed
                self.cycle += missed
                deadline = self.start + self.cycle * self.period
        else:
            self._sleep(deadline - now)
            now = self._clock()
        self.deadline = deadline
        self.lateness = now - deadline
        return now
