"""Timing gait engines' steps: each one alone in this thread's CPU time, interleaved in turns.

Engines are timed in turns of BLOCK steps each, so that a busy machine slows them alike; a step
is timed alone with time.thread_time_ns (what the step costs, not the scheduler's preemptions on
a shared machine, which wall time would count), the garbage collector off meanwhile (the
daemon's loop freezes it after start-up), after each engine's start and 4 s of untimed steps.
`darwind bench gait` and `darwind experiment compare-zmp` time with it.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable

from darwind.gait import GaitEngine
from darwind.ticker import CYCLE_S as DT

BLOCK = 500                # steps per engine per turn
Loads = Callable[[], tuple[float, float]]   # the foot loads (N) to step an engine with
Engines = dict[str, tuple[GaitEngine, Loads]]


def _time(engine: GaitEngine, loads: Loads, steps: int, costs: list[float]) -> None:
    """Step `engine` `steps` times, each step's cost (us) onto `costs`."""
    clock = time.thread_time_ns
    step = engine.step
    for _ in range(steps):
        left, right = loads()
        start = clock()
        step(DT, left, right)
        costs.append((clock() - start) / 1000.0)


def interleaved(engines: Engines, steps: int) -> dict[str, list[float]]:
    """Each engine's step cost, us, `steps` steps each (rounded down to whole BLOCKs), timed
    in turns of BLOCK steps after each engine's start and 4 s of untimed steps; the garbage
    collector off meanwhile."""
    costs: dict[str, list[float]] = {name: [] for name in engines}
    for engine, loads in engines.values():
        engine.start()
        _time(engine, loads, round(4.0 / DT), [])      # through the start, untimed
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(steps // BLOCK):
            for name, (engine, loads) in engines.items():
                _time(engine, loads, BLOCK, costs[name])
    finally:
        if gc_was_enabled:
            gc.enable()
    return costs
