"""Both gait engines' step cost in one run: the CPG and the ZMP walker, microseconds per 8 ms step.

The paper (section 4.5) timed its ZMP generator at 10 times its CPG (0.0233 ms against
0.0023 ms on a 2.4 GHz Core i5); this runs both here, interleaved in blocks so that a busy
machine slows both alike, and prints each one's median and 99th percentile and their ratio.
Each step is timed alone in this thread's CPU time (darwind.gaitcost: what the step costs,
not the scheduler's preemptions on a shared machine, which wall time would count), garbage
collector off (the daemon's loop freezes it after start-up), through the common interface
(darwind.gait), after each engine's start:

- CPG: the daemon's default preset, six primitives, phase regulation on, fed darwind.cpg.loads'
  synthetic loads with an early touchdown so the regulation works every cycle;
- ZMP: walking forward, turning and side-stepping at once (every planner branch), the preview
  servo reading 1 s ahead.

The budget: the robot's 1.6 GHz Atom runs this Python about 10 times slower than this machine
(darwind bench atom measures it); the ZMP step's target, 50 us here, is 0.5 ms there, 6 % of
the 8 ms cycle, and keeps the daemon's whole cycle within its 0.4 ms CPU budget here.
"""

from __future__ import annotations

import argparse
import statistics
from collections.abc import Iterator

from darwind.cpg import SyntheticLoads
from darwind.gait import make_engine
from darwind.gaitcost import BLOCK, Engines, interleaved
from darwind.ticker import CYCLE_S as DT

ZMP_TARGET_US = 50.0
CPG_TARGET_US = 15.0       # the CPG's own budget (darwind bench cpg)
ATOM_SLOWDOWN = 10.0       # the Atom against this machine, roughly (darwind bench atom)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench gait`."""
    parser.add_argument("--steps", type=int, default=20_000,
                        help="timed steps of each engine (default 20000, 160 s of walking)")
    parser.add_argument("--preset", default="table2", help="the CPG's preset (default table2)")


def _engines(preset: str) -> Engines:
    from darwind.cpg.params import load_preset
    cpg = make_engine("cpg", load_preset(preset))
    loads = SyntheticLoads(touchdown=-0.3, liftoff=-0.05)
    zmp = make_engine("zmp", {"vx": 0.06, "vy": 0.01, "vyaw": 5.0})
    return {"cpg": (cpg, lambda: loads(*cpg.phases)),
            "zmp": (zmp, lambda: (14.0, 14.0))}


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Yield each engine's median and p99 step cost, and the ZMP/CPG ratio of the medians."""
    if args.steps < BLOCK:
        raise SystemExit(f"--steps must be at least {BLOCK}")
    costs = interleaved(_engines(args.preset), args.steps)
    medians = {}
    for name, values in costs.items():
        medians[name] = statistics.median(values)
        target = ZMP_TARGET_US if name == "zmp" else CPG_TARGET_US
        yield {"figure": f"{name}_step_us_median", "value": round(medians[name], 2), "unit": "us",
               "target": target, "steps": len(values)}
        yield {"figure": f"{name}_step_us_p99",
               "value": round(statistics.quantiles(values, n=100)[98], 2), "unit": "us"}
        yield {"figure": f"{name}_step_us_median_atom_estimate",
               "value": round(medians[name] * ATOM_SLOWDOWN, 1), "unit": "us",
               "slowdown": ATOM_SLOWDOWN, "cycle_us": DT * 1e6}
    yield {"figure": "zmp_over_cpg_step_ratio", "value": round(medians["zmp"] / medians["cpg"], 2),
           "unit": "x", "paper": round(0.0233 / 0.0023, 1)}
