"""Where a cycle's instructions go: `darwind run` in this process with the loop's steps timed.

``python3 -m darwind.bench.atom_profile --out FILE [--cprofile] -- run RUN_ARGS`` runs ``darwind
run RUN_ARGS`` (darwind.cli) in this process, after wrapping the steps of ``Loop.cycle``
(PARTS: the bulk read, decoding it, supervision, vision, behaviour, the CPG step inside it,
encoding the goals, the sync write, the telemetry record, the systemd report) and the cycle
itself so that each call's thread CPU time (``time.thread_time_ns``: user and kernel time, no
waiting) is kept with its cycle number, plus the loop thread's garbage collections. At exit it
writes FILE (JSON): per part, the cycle numbers and nanoseconds; the collections; and the cost
of the timing itself (a wrapped empty call, measured before the daemon starts), which
``summarise`` subtracts. Under QEMU icount a guest nanosecond is 2^-shift instructions.

With ``--cprofile`` it instead runs cProfile on the loop's thread only, for every cycle, and
writes the functions by their own time (pstats text) to FILE: where the Python time goes
inside the steps, at the price of a loop two or three times slower.

Used by ``darwind bench atom --profile`` inside the Atom machine; it runs anywhere.
"""

from __future__ import annotations

import argparse
import cProfile
import functools
import gc
import io
import json
import pstats
import sys
import threading
import time
from typing import Any, Callable

import numpy as np

# (name, module, class, method): the steps of Loop.cycle, in order, and the cycle itself
PARTS: tuple[tuple[str, str, str, str], ...] = (
    ("bulk_read", "darwind.bus", "Bus", "bulk_read"),
    ("decode", "darwind.robot.body", "BodyIO", "decode"),
    ("supervise", "darwind.loop.core", "Loop", "supervise"),
    ("vision", "darwind.loop.camera", "CameraWatch", "step"),
    ("behave", "darwind.loop.core", "Loop", "behave"),
    ("cpg", "darwind.cpg", "Cpg", "step"),
    ("encode", "darwind.robot.body", "BodyIO", "encode"),
    ("send", "darwind.bus", "Bus", "send"),
    ("publish", "darwind.loop.record", "RecordWriter", "write"),
    ("report", "darwind.loop.core", "Loop", "report"),
    ("cycle", "darwind.loop.core", "Loop", "cycle"),
)
INSIDE = {"cpg": "behave"}   # a part timed inside another: subtracted from it
CALIBRATION_CALLS = 20000


class Profile:
    """The samples: per part, (cycle, ns) of each call made by the loop's thread in Loop.run."""

    def __init__(self) -> None:
        self.samples: dict[str, tuple[list[int], list[int]]] = {p[0]: ([], []) for p in PARTS}
        self.gc: list[tuple[int, int]] = []   # (cycle, ns) of the loop thread's collections
        self.loop: Any = None                 # the running Loop (its ticker numbers cycles)
        self.thread: int | None = None
        self.inner_ns = 0.0   # what timing adds to a sample: the clock call between its two reads
        self.outer_ns = 0.0   # what a timed call adds to the part around it: the whole wrapper
        self._gc_start = 0

    def wrap(self, name: str, method: Callable) -> Callable:
        cycles, costs = self.samples[name]
        clock = time.thread_time_ns
        profile = self

        @functools.wraps(method)
        def timed(*args: Any, **kwargs: Any) -> Any:
            if threading.get_ident() != profile.thread:
                return method(*args, **kwargs)
            t0 = clock()
            try:
                return method(*args, **kwargs)
            finally:
                costs.append(clock() - t0)
                cycles.append(profile.cycle())
        return timed

    def cycle(self) -> int:
        """The running loop's cycle number (0 before its ticker starts)."""
        ticker = self.loop.ticker
        return 0 if ticker is None else ticker.cycle

    def on_gc(self, phase: str, info: dict) -> None:
        if threading.get_ident() != self.thread:
            return
        if phase == "start":
            self._gc_start = time.thread_time_ns()
        else:
            self.gc.append((self.cycle(), time.thread_time_ns() - self._gc_start))

    def calibrate(self) -> None:
        """The timing's own costs, from timed calls of an empty function on this thread."""
        self.samples["_probe"] = ([], [])
        probe = self.wrap("_probe", lambda: None)
        self.thread, self.loop = threading.get_ident(), _Ticked()
        t0 = time.thread_time_ns()
        for _ in range(CALIBRATION_CALLS):
            probe()
        self.outer_ns = (time.thread_time_ns() - t0) / CALIBRATION_CALLS
        self.inner_ns = float(np.median(self.samples.pop("_probe")[1]))
        self.thread = self.loop = None

    def dump(self) -> dict:
        return {"inner_ns": self.inner_ns, "outer_ns": self.outer_ns, "inside": INSIDE,
                "parts": {k: {"cycle": c, "ns": n} for k, (c, n) in self.samples.items()},
                "gc": self.gc}


class _Ticked:
    """Stands in for a Loop while the timing's own cost is measured."""

    class ticker:  # noqa: N801 - mirrors Loop.ticker
        cycle = 0


def install(profile: Profile) -> None:
    """Wrap every part, and Loop.run so that the loop's thread is known while it runs."""
    import importlib

    from darwind.loop import Loop
    for name, module, cls, method in PARTS:
        owner = getattr(importlib.import_module(module), cls)
        setattr(owner, method, profile.wrap(name, getattr(owner, method)))
    run = Loop.run

    @functools.wraps(run)
    def running(self: Loop, *args: Any, **kwargs: Any) -> Any:
        profile.loop, profile.thread = self, threading.get_ident()
        try:
            return run(self, *args, **kwargs)
        finally:
            profile.thread = None
    setattr(Loop, "run", running)
    gc.callbacks.append(profile.on_gc)


def install_cprofile(profiler: cProfile.Profile) -> None:
    """cProfile on the loop's thread while Loop.run runs."""
    from darwind.loop import Loop
    run = Loop.run

    @functools.wraps(run)
    def running(self: Loop, *args: Any, **kwargs: Any) -> Any:
        profiler.enable()
        try:
            return run(self, *args, **kwargs)
        finally:
            profiler.disable()
    setattr(Loop, "run", running)


def summarise(dump: dict, first: int, last: int, ns_per_instruction: float = 1.0) -> dict:
    """Per part, over cycles first < c <= last: instructions per cycle (median, mean, p99),
    the timing's own cost taken off, nested parts taken out of the part around them; "rest" is
    what the cycle did outside the parts (the inbox, the watchdog ping)."""
    n = last - first
    per_cycle: dict[str, np.ndarray] = {}
    calls: dict[str, np.ndarray] = {}
    for name, data in dump["parts"].items():
        cycles = np.asarray(data["cycle"], dtype=np.intp)   # bincount's index type (32-bit here)
        ns = np.asarray(data["ns"], dtype=np.float64) - dump["inner_ns"]
        keep = (cycles > first) & (cycles <= last)
        per_cycle[name] = np.bincount(cycles[keep] - first - 1, weights=ns[keep], minlength=n)[:n]
        calls[name] = np.bincount(cycles[keep] - first - 1, minlength=n)[:n]
    # a part around another holds the inner part and its wrapper
    for inner, outer in dump["inside"].items():
        per_cycle[outer] = per_cycle[outer] - per_cycle[inner] - calls[inner] * dump["outer_ns"]
    steps = [name for name in per_cycle if name != "cycle"]
    per_cycle["rest"] = per_cycle["cycle"] - sum(per_cycle[name] for name in steps) \
        - sum(calls[name] for name in steps) * dump["outer_ns"]
    gc_ns = sum(ns for c, ns in dump["gc"] if first < c <= last)
    out = {}
    for name, values in per_cycle.items():
        values = values / ns_per_instruction
        out[name] = {"p50": int(np.median(values)), "mean": int(values.mean()),
                     "p99": int(np.percentile(values, 99))}
    out["gc"] = {"collections": sum(1 for c, _ in dump["gc"] if first < c <= last),
                 "mean": int(gc_ns / max(last - first, 1) / ns_per_instruction)}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m darwind.bench.atom_profile",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="where to write the samples (JSON) or, "
                        "with --cprofile, the pstats text")
    parser.add_argument("--cprofile", action="store_true", help="cProfile the loop's thread")
    parser.add_argument("command", nargs=argparse.REMAINDER,
                        help="-- then the darwind command line: run ARGS")
    args = parser.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if command[:1] != ["run"]:
        parser.error("give the daemon's command line after --: -- run --port ...")
    from darwind.cli import main as darwind_main
    if args.cprofile:
        profiler = cProfile.Profile()
        install_cprofile(profiler)
        try:
            return darwind_main(command)
        finally:
            text = io.StringIO()
            pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(45)
            with open(args.out, "w") as f:
                f.write(text.getvalue())
    profile = Profile()
    profile.calibrate()
    install(profile)
    try:
        return darwind_main(command)
    finally:
        with open(args.out, "w") as f:
            json.dump(profile.dump(), f)


if __name__ == "__main__":
    sys.exit(main())
