"""CPG step cost: microseconds per 8 ms step, six primitives and phase regulation on.

Each step is timed alone with perf_counter_ns (the timer's own ~0.1 us is included); the foot
loads come from darwind.cpg.loads.SyntheticLoads, computed outside the timed region, with an
early touchdown and a late unload so that the regulation mechanisms trigger every step cycle.
The CPG first walks through its start ramp untimed; the ramp itself is reported as its own
figure because every amplitude change costs a coefficient rebuild per step. The garbage
collector is off while timing, as the daemon's loop freezes it after start-up. No maximum is
reported: on a shared machine it measures the scheduler (single steps of milliseconds when the
process is preempted), not the CPG.

Parameter access is timed too, as the loop uses it every cycle: ``set`` of an amplitude to a new
value (ball following sets A_compass and A_turn each cycle; the value is validated against its
key) and ``get``. A call costs about as much as the timer, so calls are timed in blocks of 100.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from collections.abc import Callable, Iterator

from darwind.cpg import Cpg, SyntheticLoads, load_primitives
from darwind.ticker import CYCLE_S as DT
TARGET_US = 15.0  # budget for CPG + regulation + behaviour here (README, Benchmarks: the target)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench cpg`."""
    parser.add_argument("--steps", type=int, default=50_000,
                        help="timed steps of steady walking (default 50000, 400 s of walking)")
    parser.add_argument("--preset", default="table2", help="CPG preset (default table2)")


def _time_steps(cpg: Cpg, loads: SyntheticLoads, steps: int) -> tuple[list[float], int]:
    """Per-step cost in microseconds, and the number of regulation events, over steps."""
    clock = time.perf_counter_ns
    costs, events = [], 0
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(steps):
            load_left, load_right = loads(*cpg.phases)
            start = clock()
            out = cpg.step(DT, load_left, load_right)
            costs.append((clock() - start) / 1000.0)
            events += len(out.events)
    finally:
        if gc_was_enabled:
            gc.enable()
    return costs, events


def _per_call_us(call: Callable[[int], object], blocks: int, block: int = 100) -> list[float]:
    """Microseconds per call of `call(i)`, from `blocks` blocks of `block` calls timed together."""
    clock = time.perf_counter_ns
    costs = []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for b in range(blocks):
            start = clock()
            for i in range(b * block, (b + 1) * block):
                call(i)
            costs.append((clock() - start) / 1000.0 / block)
    finally:
        if gc_was_enabled:
            gc.enable()
    return costs


def _percentile(sorted_values: list[float], fraction: float) -> float:
    return sorted_values[min(len(sorted_values) - 1, int(fraction * len(sorted_values)))]


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Yield the figures: median, p99, p99.9 of a steady step, the ramp's median, events/s."""
    loads = SyntheticLoads(touchdown=-0.3, liftoff=-0.05)
    primitives = load_primitives()
    cpg = Cpg.from_preset(args.preset, primitives)
    cpg.start()
    largest = max(abs(float(cpg.get(name))) for name in cpg.amplitudes)
    ramp_costs, _ = _time_steps(cpg, loads, round(largest / cpg.get("amplitude_ramp") / DT))
    _time_steps(cpg, loads, round(4.0 / DT))  # let alpha's transient pass
    costs, events = _time_steps(cpg, loads, args.steps)
    costs.sort()
    common = {"preset": args.preset, "steps": args.steps, "regulation": cpg.get("regulation"),
              "primitives": len(primitives.enabled)}
    yield {"figure": "cpg_step_us_median", "value": round(statistics.median(costs), 2),
           "unit": "us", "target": TARGET_US, **common}
    yield {"figure": "cpg_step_us_p99", "value": round(_percentile(costs, 0.99), 2), "unit": "us",
           **common}
    yield {"figure": "cpg_step_us_p99_9", "value": round(_percentile(costs, 0.999), 2),
           "unit": "us", **common}
    yield {"figure": "cpg_step_us_median_during_start_ramp",
           "value": round(statistics.median(ramp_costs), 2), "unit": "us",
           "steps": len(ramp_costs)}
    yield {"figure": "cpg_regulation_events_per_s", "value": round(events / (args.steps * DT), 2),
           "unit": "1/s", **common}
    compass = (8.0, 8.5)   # alternate, so that every set changes the value and carries it in
    blocks = max(10, args.steps // 100)
    sets = _per_call_us(lambda i: cpg.set("A_compass", compass[i & 1]), blocks)
    gets = _per_call_us(lambda i: cpg.get("A_compass"), blocks)
    yield {"figure": "cpg_set_us_median", "value": round(statistics.median(sets), 3),
           "unit": "us", "calls": 100 * blocks}
    yield {"figure": "cpg_get_us_median", "value": round(statistics.median(gets), 3),
           "unit": "us", "calls": 100 * blocks}
