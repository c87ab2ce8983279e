"""The daemon's loop, walking, over a real pty against `darwind sim-bus` in another process.

Starts ``darwind sim-bus`` and ``darwind run --port <its pty> --record FILE`` as two processes,
starts walking through the command socket once the robot stands, lets it walk for
``--seconds`` (60 by default), stops it with SIGTERM, and reports from the telemetry record of
the walking window: period lateness p50/p99/max, overruns, the margin left in each cycle
(from the end of the cycle's work to the next deadline, p1 and p50), the daemon's CPU time
per cycle (thread CPU time of the loop, so waiting on the wire does not count), bytes on the
wire per cycle against the protocol minimum for the register set, the replies lost, and the
daemon's peak RSS. The simulated link has an FTDI latency timer (``--usb-latency-ms``, 1 by
default as with the udev rule; 16 shows the kernel's default), and ``--sim`` passes fault
options to sim-bus (the soak test's drops and corruptions). sim-bus runs at real-time priority
just below the loop's where permitted: the robot's bus is hardware, whose answers wait for no
other program.

The CPU time per cycle comes two ways. ``loop_cpu_ms_p50/p99`` is the telemetry's ``cpu_us``:
the loop thread's CPU time from the start of a cycle to its telemetry record, user and kernel
time both, blocked time (sleeping until the replies are in, waiting in select) not. The
``loop_thread_cpu_*`` figures are the kernel's own accounting of the loop's thread (the daemon's
main thread) over the window, from /proc: everything that thread did (the cycles, the ticker,
garbage collection between cycles), per cycle, split into user and system (kernel) time with
their shares. The total is exact (scheduler accounting); the split is the kernel's tick
sampling (CONFIG_TICK_CPU_ACCOUNTING) scaled to that total, and a tick of a few ms (4 ms at
HZ=250) meets an 8 ms cycle at only a few points of it, so the split varies from run to run by
several points: read it as a rough share, not a measurement.

``sim_daemon`` and ``steady_window`` are the machinery, shared with ``darwind bench vision``
(which runs the same daemon with and without a camera).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from darwind.config import load_config
from darwind.control.ctl import Client
from darwind.robot.body import BodyIO
from darwind.robot.calibration import load_calibration
from darwind.telemetry.record import FAULT_BITS, names_of
from darwind.telemetry.recorder import load
from darwind.testing import real_time_when_permitted

SETTLE_S = 2.5  # after walk.start: amplitudes ramp up; measure the steady walk


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=60.0, help="walking time (default 60)")
    parser.add_argument("--compass", type=float, default=8.0, help="A_compass while walking")
    parser.add_argument("--usb-latency-ms", type=float, default=1.0, help="the simulated FTDI "
                        "latency timer (default 1, as with the udev rule; 16 is the kernel's "
                        "default); the daemon is told it, as it reads it from sysfs on the robot")
    parser.add_argument("--sim", default="", metavar="ARGS", help="more `darwind sim-bus` "
                        "options, e.g. '--drop 7:0.01 --corrupt 112:0.01'")


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise RuntimeError(f"darwind bench: {what} did not happen within {timeout:.0f} s")


def _rss_peak_kb(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    return 0


@dataclass(frozen=True)
class ThreadTimes:
    """CPU time one thread has used so far, as the kernel accounts it."""

    runtime_s: float   # exact (scheduler statistics)
    user_s: float      # tick-sampled split of it
    system_s: float


def thread_times(pid: int, tid: int | None = None) -> ThreadTimes:
    """The CPU time thread `tid` (default: the main thread) of process `pid` has used."""
    task = f"/proc/{pid}/task/{tid or pid}"
    with open(f"{task}/schedstat") as f:
        runtime_ns = int(f.read().split()[0])
    with open(f"{task}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()   # after "pid (comm)": field 3 on
    tick = os.sysconf("SC_CLK_TCK")
    return ThreadTimes(runtime_ns / 1e9, int(fields[11]) / tick, int(fields[12]) / tick)


def thread_cpu_figures(before: ThreadTimes, after: ThreadTimes, cycles: int,
                       common: dict) -> Iterator[dict]:
    """The loop thread's CPU time per cycle over a window, and its user/system split."""
    runtime = after.runtime_s - before.runtime_s
    user = after.user_s - before.user_s
    system = after.system_s - before.system_s
    sampled = user + system
    per_cycle = runtime / max(cycles, 1) * 1e3
    yield {"figure": "loop_thread_cpu_ms_per_cycle", "value": round(per_cycle, 3), "unit": "ms",
           **common}
    for name, part in (("user", user), ("system", system)):
        share = part / sampled if sampled > 0 else 0.0
        yield {"figure": f"loop_thread_cpu_{name}_ms_per_cycle",
               "value": round(per_cycle * share, 3), "unit": "ms", "share": round(share, 3),
               "split": "tick-sampled", **common}


def minimum_bytes_per_cycle() -> int:
    """Protocol-1.0 floor for the cycle's register set: the SYNC_WRITE of 20 goals, the
    BULK_READ request and every status packet, as BodyIO builds them."""
    body = BodyIO(load_calibration())
    sync = 8 + len(body.ids) * (2 + 1)
    request = 7 + 3 * len(body.request.ids)
    return sync + request + body.request.reply_length


@dataclass
class SimDaemon:
    """A running `darwind run` on a `darwind sim-bus` pty (see ``sim_daemon``)."""

    client: Client  # connected to its command socket
    pid: int
    record: str  # its --record file, complete once the context has exited
    exit_code: int | None = None  # after SIGTERM, once the context has exited


@contextlib.contextmanager
def sim_daemon(work: str, *run_args: str, sim_args: Sequence[str] = ()) -> Iterator[SimDaemon]:
    """`darwind sim-bus [sim_args]` and `darwind run --port <its pty> --socket --record
    [run_args]`.

    Files (socket, record, daemon.log) go in the directory work. Yields once the robot stands;
    on exit closes the client, stops the daemon with SIGTERM (keeping its exit code) and ends
    both processes.
    """
    record = os.path.join(work, "telemetry.npy")
    sock = os.path.join(work, "control.sock")
    cli = [sys.executable, "-m", "darwind.cli"]
    sim = subprocess.Popen(cli + ["sim-bus", "--power", "on", *sim_args],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                           preexec_fn=real_time_when_permitted)
    daemon = None
    try:
        pty = sim.stdout.readline().strip() if sim.stdout is not None else ""
        if not pty:
            raise RuntimeError("darwind sim-bus printed no pty path")
        with open(os.path.join(work, "daemon.log"), "w") as log:
            daemon = subprocess.Popen(cli + ["run", "--port", pty, "--socket", sock, "--record",
                                             record, *run_args], stderr=log)
        try:
            _wait_for(lambda: os.path.exists(sock) or daemon.poll() is not None, 30,
                      "the command socket")
            if daemon.poll() is not None:
                raise RuntimeError("darwind bench: the daemon exited early")
        except RuntimeError as exc:
            with open(log.name) as f:
                raise RuntimeError(f"{exc}; its log:\n{f.read()[-2000:]}") from None
        client = Client(sock)
        client.connect()
        _wait_for(lambda: client.call("status", {}).get("ready"), 30, "standing up")
        running = SimDaemon(client, daemon.pid, record)
        yield running
        client.close()
        daemon.send_signal(signal.SIGTERM)
        running.exit_code = daemon.wait(timeout=30)
    finally:
        for proc in (daemon, sim):
            if proc is not None and proc.poll() is None:
                proc.terminate()
                proc.wait(timeout=10)


def steady_window(client: Client, seconds: float,
                  on_status: Callable[[], None] | None = None) -> tuple[dict, dict]:
    """`status` before and after `seconds` of the walk just started, once it has settled;
    `on_status` is called right after each of the two."""
    time.sleep(SETTLE_S)
    before = client.call("status", {})
    if on_status is not None:
        on_status()
    time.sleep(seconds)
    after = client.call("status", {})
    if on_status is not None:
        on_status()
    return before, after


def window(records: np.ndarray, before: dict, after: dict) -> np.ndarray:
    """The telemetry records of the cycles between two `status` replies."""
    return records[(records["cycle"] > before["cycles"]) & (records["cycle"] <= after["cycles"])]


def timing_config(work: str, usb_latency_ms: float) -> str:
    """A daemon config telling it the latency timer behind the pty (on the robot it reads the
    tty's from sysfs; a pty has none): the built-in USB margin plus the timer above 1 ms."""
    margin = load_config().bus.latency_ms + max(0.0, usb_latency_ms - 1.0)
    path = os.path.join(work, "timing.yaml")
    with open(path, "w") as f:
        f.write(f"bus:\n  latency_ms: {margin:g}\n")
    return path


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Run the two processes, walk, and yield the figures."""
    with tempfile.TemporaryDirectory(prefix="darwind-bench-loop-") as work:
        sim_args = ["--usb-latency-ms", f"{args.usb_latency_ms:g}", *shlex.split(args.sim)]
        with sim_daemon(work, "--config", timing_config(work, args.usb_latency_ms),
                        sim_args=sim_args) as daemon:
            daemon.client.call("walk.set", {"compass": args.compass})
            daemon.client.call("walk.start", {})
            times: list[ThreadTimes] = []
            before, after = steady_window(daemon.client, args.seconds,
                                          lambda: times.append(thread_times(daemon.pid)))
            rss_kb = _rss_peak_kb(daemon.pid)
        exit_code = daemon.exit_code
        records = window(load(daemon.record), before, after)
    cycles = after["cycles"] - before["cycles"]
    lateness = records["lateness_us"].astype(float) / 1000.0
    cpu = records["cpu_us"].astype(float) / 1000.0
    wire = (after["bus"]["tx_bytes"] + after["bus"]["rx_bytes"]
            - before["bus"]["tx_bytes"] - before["bus"]["rx_bytes"]) / max(cycles, 1)
    margin = records["margin_us"].astype(float) / 1000.0
    common = {"seconds": args.seconds, "cycles": int(cycles),
              "walking": bool(records["walking"].all()), "usb_latency_ms": args.usb_latency_ms}
    yield {"figure": "loop_lateness_ms_p50", "value": round(float(np.percentile(lateness, 50)), 3),
           "unit": "ms", **common}
    yield {"figure": "loop_lateness_ms_p99", "value": round(float(np.percentile(lateness, 99)), 3),
           "unit": "ms", "target": 0.3, **common}
    yield {"figure": "loop_lateness_ms_max", "value": round(float(lateness.max()), 3), "unit": "ms",
           **common}
    yield {"figure": "loop_overruns", "value": int(after["overruns"] - before["overruns"]),
           "unit": "cycles", "target": 0, **common}
    for pct in (1, 50):    # from the end of the cycle's work to the next cycle's deadline
        yield {"figure": f"loop_margin_ms_p{pct}",
               "value": round(float(np.percentile(margin, pct)), 3), "unit": "ms", **common}
    seen = names_of(int(np.bitwise_or.reduce(records["faults"])) if len(records) else 0,
                    FAULT_BITS)
    yield {"figure": "loop_faults", "value": len(seen), "unit": "faults", "names": seen,
           **common}
    lost = {k: after["bus"][k] - before["bus"][k] for k in ("timeouts", "corrupt")
            if k in after["bus"]}
    if lost:
        yield {"figure": "loop_replies_lost", "value": int(sum(lost.values())),
               "unit": "replies", **lost, **common}
    yield {"figure": "loop_cpu_ms_p50", "value": round(float(np.percentile(cpu, 50)), 3),
           "unit": "ms", "target": 0.4, **common}
    yield {"figure": "loop_cpu_ms_p99", "value": round(float(np.percentile(cpu, 99)), 3),
           "unit": "ms", **common}
    yield from thread_cpu_figures(times[0], times[1], cycles, common)
    yield {"figure": "loop_wire_bytes_per_cycle", "value": round(wire, 1), "unit": "B",
           "minimum": minimum_bytes_per_cycle(), **common}
    yield {"figure": "daemon_rss_peak_mb", "value": round(rss_kb / 1024.0, 1), "unit": "MB",
           "target": 50, **common}
    yield {"figure": "daemon_exit_code", "value": exit_code, "unit": "", "after": "SIGTERM"}
