"""The daemon on the robot's own CPU: a 1-GIPS Atom-class machine emulated with QEMU icount.

``darwind bench atom`` serves the simulated robot on the host (``darwind sim-bus``, a pty),
boots the Atom machine with ``.ci/atom.sh run`` (``-cpu n270 -smp 1 -m 1024 -icount
shift=N``: 2^N ns of guest time per instruction) with that pty wired to its emulated FTDI, and
runs ``darwind.bench.atom_guest`` inside it: the machine's facts and clock calibration, the
instruction counts of the pure parts, and one walk in ball_follow mode with vision at 30
frames/s, a status client at 10 Hz, a telemetry subscriber and the recorder (figures in that
module's docstring). It prints the guest's figures, and the host time the run took.

``--check-goal`` fails (exit 1) unless the walk met the goal on the 1-GIPS machine (GOALS).
``--compare [FILE]`` fails when an instruction count (BASELINE_FIGURES, the figures that do not
depend on the host) is more than 10 % above the committed baseline (``.ci/atom-baseline.json``);
``--write-baseline FILE`` writes one. Needs root only when the image must be built first; see
docs/atom.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

REPO = Path(__file__).resolve().parents[2]
MACHINE = REPO / ".ci" / "atom.sh"
BASELINE = REPO / ".ci" / "atom-baseline.json"
SOAK_S = 600.0
TOLERANCE = 0.10
SIM_PRIORITY = 60  # SCHED_FIFO of the host's robot: above any daemon (40) on the same host
# The guest writes a 76-byte request as a 64-byte USB packet and the rest, often in two of its
# 1 ms USB frames, which are 5-50 ms apart in host time: the host's robot must wait that long
# for a request's second piece (its default, 10 ms of silence, drops the first). 1 s is 10 ms of
# guest time at 0.01 guest seconds per host second, slower than any host seen here.
SIM_RX_IDLE_MS = 1000

# figure: (comparison, bound): the walk's goal on the 1-GIPS machine
GOALS: dict[str, tuple[str, float]] = {
    "loop_overruns": ("<=", 0),
    "loop_lateness_ms_p99": ("<=", 0.5),
    "loop_cpu_ms_p99": ("<=", 1.0),
    "vision_fps": (">=", 25.0),
}
# The figures --compare holds to the baseline: instruction counts, the same on any host.
BASELINE_FIGURES = ("loop_instructions_per_cycle_p50", "loop_instructions_per_cycle_p99",
                    "cpg_step_instructions_p50", "cpg_step_instructions_p99",
                    "vision_detect_instructions_p50", "bus_cycle_instructions_p50")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `darwind bench atom`."""
    parser.add_argument("--seconds", type=float, default=60.0,
                        help="guest seconds of the measured walk (default 60)")
    parser.add_argument("--soak", action="store_true",
                        help=f"the soak: a {SOAK_S / 60:.0f}-minute walk (overrides --seconds)")
    parser.add_argument("--shift", type=int, default=0,
                        help="icount shift: 2^N ns per instruction (default 0: 1 GIPS)")
    parser.add_argument("--no-micro", action="store_true",
                        help="leave out the calibration and the pure parts' counts; walk only")
    parser.add_argument("--profile", type=float, default=0.0, metavar="SECONDS",
                        help="then profile the loop in two more walks this long: instructions "
                             "per cycle of each step, and cProfile of the loop's thread (kept "
                             "in --keep DIR as cprofile.txt)")
    parser.add_argument("--check-goal", action="store_true",
                        help="exit 1 unless the walk meets the goal (" + ", ".join(
                            f"{k} {op} {v:g}" for k, (op, v) in GOALS.items()) + ")")
    parser.add_argument("--compare", nargs="?", const=str(BASELINE), metavar="FILE",
                        help="exit 1 if an instruction count is more than 10 %% above FILE's "
                             f"(default {BASELINE.relative_to(REPO)})")
    parser.add_argument("--write-baseline", metavar="FILE",
                        help="write this run's instruction counts as a baseline file")
    parser.add_argument("--keep", metavar="DIR",
                        help="keep what the guest wrote (telemetry.npy, daemon.log, "
                             "figures.jsonl) in DIR")
    parser.add_argument("--machine", default=str(MACHINE),
                        help="the machine's script (default: .ci/atom.sh of this checkout)")


def _sim_bus() -> tuple[subprocess.Popen, str]:
    """`darwind sim-bus --power on` on the host, and its pty."""
    sim = subprocess.Popen([sys.executable, "-m", "darwind.cli", "sim-bus", "--power", "on",
                            "--rx-idle-ms", str(SIM_RX_IDLE_MS)],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:  # the robot answers in host time: a busy host must not delay it (it mostly sleeps)
        os.sched_setscheduler(sim.pid, os.SCHED_FIFO, os.sched_param(SIM_PRIORITY))
    except OSError:
        print("darwind bench atom: no SCHED_FIFO for darwind sim-bus (not root): replies may "
              "come late on a busy host", file=sys.stderr)
    pty = sim.stdout.readline().strip() if sim.stdout else ""
    if not pty:
        sim.terminate()
        raise SystemExit("darwind bench atom: darwind sim-bus printed no pty path")
    return sim, pty


def _guest(args: argparse.Namespace, seconds: float, out: str) -> float:
    """Boot the machine and run the guest half; its files land in out. Host seconds taken."""
    machine = Path(args.machine)
    if not machine.is_file():
        raise SystemExit(f"darwind bench atom: no machine script at {machine}; run from a "
                         "darwind checkout or give --machine PATH/.ci/atom.sh")
    guest = ["python3", "-m", "darwind.bench.atom_guest", "--out", "/atom/out",
             "--seconds", f"{seconds:g}", "--shift", str(args.shift)]
    if args.no_micro:
        guest.append("--no-micro")
    if args.profile > 0:
        guest += ["--profile", f"{args.profile:g}"]
    sim, pty = _sim_bus()
    # boot and the pure parts take some minutes of host time; the walk a few host s per guest s
    timeout = int(1800 + 30 * (seconds + 2 * args.profile))
    command = ["bash", str(machine), "run", "--serial", pty, "--out", out,
               "--shift", str(args.shift), "--timeout", str(timeout), "--", *guest]
    print("darwind bench atom: " + shlex.join(command), file=sys.stderr, flush=True)
    start = time.monotonic()
    try:
        status = subprocess.run(command, stdout=sys.stderr).returncode
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    if status != 0:
        raise SystemExit(f"darwind bench atom: the Atom machine run failed (exit {status}); "
                         "its console is above")
    return time.monotonic() - start


def _load(path: str) -> list[dict]:
    try:
        with open(path) as f:
            return [json.loads(line) for line in f if line.strip()]
    except OSError as exc:
        raise SystemExit(f"darwind bench atom: the guest wrote no figures ({exc})") from None


def goal_failures(figures: list[dict]) -> list[str]:
    """Each goal the figures miss, as a sentence; a goal whose figure is absent is missed."""
    by_name = {f["figure"]: f["value"] for f in figures}
    missed = []
    for name, (op, bound) in GOALS.items():
        value = by_name.get(name)
        ok = value is not None and (value <= bound if op == "<=" else value >= bound)
        if not ok:
            missed.append(f"{name} = {value} (goal {op} {bound:g})")
    return missed


def regressions(figures: list[dict], baseline: dict[str, float]) -> list[str]:
    """Each baseline figure more than TOLERANCE above its baseline value, as a sentence."""
    by_name = {f["figure"]: f["value"] for f in figures}
    worse = []
    for name in BASELINE_FIGURES:
        if name not in baseline:
            continue
        value = by_name.get(name)
        if value is None:
            worse.append(f"{name}: not measured (baseline {baseline[name]})")
        elif value > baseline[name] * (1.0 + TOLERANCE):
            worse.append(f"{name} = {value}, {100.0 * (value / baseline[name] - 1.0):+.1f} % "
                         f"against the baseline {baseline[name]}")
    return worse


def read_baseline(path: str) -> dict[str, float]:
    """The instruction counts of a baseline file ({"figures": {name: value}, ...})."""
    try:
        with open(path) as f:
            data = json.load(f)
        return {k: float(v) for k, v in data["figures"].items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise SystemExit(f"darwind bench atom: cannot read the baseline {path}: {exc}; it is "
                         "JSON {\"figures\": {name: instructions}} as --write-baseline "
                         "writes it") from None


def write_baseline(path: str, figures: list[dict], shift: int) -> None:
    by_name = {f["figure"]: f["value"] for f in figures}
    data = {"what": "instruction counts of `darwind bench atom` (QEMU -cpu n270 -icount "
                    f"shift={shift}); --compare fails above these by more than "
                    f"{TOLERANCE:.0%}",
            "figures": {name: by_name[name] for name in BASELINE_FIGURES if name in by_name}}
    with open(path, "w") as f:
        json.dump(data, f, indent=2)
        f.write("\n")


def _op_ratios(figures: list[dict]) -> Iterator[dict]:
    """The guest's instructions per operation over this host's nanoseconds for the same loops
    (darwind.bench.atom_guest.op_costs_ns, run natively here): how much slower the 1-GIPS
    machine is than this host, kind of work by kind of work."""
    from darwind.bench.atom_guest import op_costs_ns
    guest = {f["op"]: f for f in figures if f["figure"] == "op_instructions"}
    if not guest:
        return
    host = op_costs_ns(repeats=9)   # the fastest of several: this host may be busy
    for op, figure in guest.items():
        yield {"figure": "op_ratio_guest_to_host", "op": op, "unit": "x",
               "value": round(figure["value"] / host[op], 2), "guest_instructions": figure["value"],
               "host_ns": round(host[op], 1), "what": figure["what"]}


# The pure parts measured in the guest, measured again on this host in the same run:
# (guest figure, bench, its arguments, the host figure, ns per unit of it)
PURE_PARTS: tuple[tuple[str, str, list[str], str, float], ...] = (
    ("cpg_step_instructions_p50", "cpg", ["--steps", "1000"], "cpg_step_us_median", 1e3),
    ("vision_detect_instructions_p50", "vision",
     ["--frames", "60", "--seconds", "0.5", "--loop-seconds", "0"], "vision_detect_ms_p50", 1e6),
    ("bus_cycle_instructions_p50", "bus", ["--no-sdk", "--repeat", "2000", "--warmup", "200"],
     "darwind.cycle_us", 1e3),
)


def _pure_ratios(figures: list[dict], repeats: int = 9) -> Iterator[dict]:
    """Each pure part's instructions in the guest over this host's nanoseconds for the same
    bench run natively here (the fastest of several short runs, as for the operations: this
    host may be busy, and a busy host's median is its load's): the 1-GIPS machine's slowdown
    against this host, part by part."""
    from darwind.bench.atom_guest import _bench
    guest = {f["figure"]: f["value"] for f in figures}
    for name, bench, argv, host_figure, unit_ns in PURE_PARTS:
        if name not in guest:
            continue
        times, errors = [], []
        for _ in range(repeats):
            try:
                times.append(_bench(bench, argv)[host_figure]["value"] * unit_ns)
            except Exception as exc:  # the host's timing is the noisy half: a failed run is
                errors.append(f"{type(exc).__name__}: {exc}")   # reported, the others count
        host_ns = min(times) if times else None
        yield {"figure": "pure_ratio_guest_to_host", "part": name, "unit": "x",
               "value": round(guest[name] / host_ns, 2) if host_ns else None,
               "guest_instructions": guest[name],
               "host_ns": round(host_ns, 1) if host_ns else None, "host_runs": len(times),
               "host_errors": errors[:3], "host_figure": f"darwind bench {bench}: {host_figure}",
               "what": "instructions at 1 GIPS over this host's time, measured in the same run"}


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Run the machine, yield its figures, then fail on a missed goal or a regression."""
    if not 0 <= args.shift <= 10:
        raise SystemExit("darwind bench atom: --shift must be 0..10")
    seconds = SOAK_S if args.soak else args.seconds
    if seconds < 5:
        raise SystemExit("darwind bench atom: --seconds must be at least 5")
    baseline = read_baseline(args.compare) if args.compare else None
    with tempfile.TemporaryDirectory(prefix="darwind-bench-atom-") as work:
        out = args.keep or work
        host_s = _guest(args, seconds, out)
        figures = _load(os.path.join(out, "figures.jsonl"))
    for figure in figures:
        if figure["figure"] in GOALS:
            op, bound = GOALS[figure["figure"]]
            figure["goal"] = f"{op} {bound:g}"
        if baseline is not None and figure["figure"] in baseline:
            figure["baseline"] = baseline[figure["figure"]]
        if args.soak:
            figure["soak"] = True
        yield figure
    yield from _op_ratios(figures)
    yield from _pure_ratios(figures)
    yield {"figure": "host_seconds", "value": round(host_s, 1), "unit": "s",
           "guest_walk_s": seconds, "what": "host time of the whole run: boot, pure parts, walk"}
    if args.write_baseline:
        write_baseline(args.write_baseline, figures, args.shift)
    failures = []
    if args.check_goal:
        failures += [f"goal missed: {m}" for m in goal_failures(figures)]
    if baseline is not None:
        failures += [f"regression: {m}" for m in regressions(figures, baseline)]
    if failures:
        raise SystemExit("darwind bench atom: " + "; ".join(failures))
