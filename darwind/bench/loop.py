"""The daemon's loop, walking, over a real pty against `darwind sim-bus` in another process.

Starts ``darwind sim-bus`` and ``darwind run --port <its pty> --record FILE`` as two processes,
starts walking through the command socket once the robot stands, lets it walk for
``--seconds`` (60 by default), stops it with SIGTERM, and reports from the telemetry record of
the walking window: period lateness p50/p99/max, overruns, the daemon's CPU time per cycle
(thread CPU time of the loop, so waiting on the wire does not count), bytes on the wire per
cycle against the protocol minimum for the register set, and the daemon's peak RSS.

``sim_daemon`` and ``steady_window`` are the machinery, shared with ``darwind bench vision``
(which runs the same daemon with and without a camera).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterator

import numpy as np

from darwind.control.ctl import Client
from darwind.robot.body import BodyIO
from darwind.robot.calibration import load_calibration
from darwind.telemetry.recorder import load

SETTLE_S = 2.5  # after walk.start: amplitudes ramp up; measure the steady walk


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=60.0, help="walking time (default 60)")
    parser.add_argument("--compass", type=float, default=8.0, help="A_compass while walking")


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
def sim_daemon(work: str, *run_args: str) -> Iterator[SimDaemon]:
    """`darwind sim-bus` and `darwind run --port <its pty> --socket --record [run_args]`.

    Files (socket, record, daemon.log) go in the directory work. Yields once the robot stands;
    on exit closes the client, stops the daemon with SIGTERM (keeping its exit code) and ends
    both processes.
    """
    record = os.path.join(work, "telemetry.npy")
    sock = os.path.join(work, "control.sock")
    cli = [sys.executable, "-m", "darwind.cli"]
    sim = subprocess.Popen(cli + ["sim-bus", "--power", "on"], stdout=subprocess.PIPE,
                           stderr=subprocess.DEVNULL, text=True)
    daemon = None
    try:
        pty = sim.stdout.readline().strip()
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


def steady_window(client: Client, seconds: float) -> tuple[dict, dict]:
    """`status` before and after `seconds` of the walk just started, once it has settled."""
    time.sleep(SETTLE_S)
    before = client.call("status", {})
    time.sleep(seconds)
    return before, client.call("status", {})


def window(records: np.ndarray, before: dict, after: dict) -> np.ndarray:
    """The telemetry records of the cycles between two `status` replies."""
    return records[(records["cycle"] > before["cycles"]) & (records["cycle"] <= after["cycles"])]


def run(args: argparse.Namespace) -> Iterator[dict]:
    """Run the two processes, walk, and yield the figures."""
    with tempfile.TemporaryDirectory(prefix="darwind-bench-loop-") as work:
        with sim_daemon(work) as daemon:
            daemon.client.call("walk.set", {"compass": args.compass})
            daemon.client.call("walk.start", {})
            before, after = steady_window(daemon.client, args.seconds)
            rss_kb = _rss_peak_kb(daemon.pid)
        exit_code = daemon.exit_code
        records = window(load(daemon.record), before, after)
    cycles = after["cycles"] - before["cycles"]
    lateness = records["lateness_us"].astype(float) / 1000.0
    cpu = records["cpu_us"].astype(float) / 1000.0
    wire = (after["bus"]["tx_bytes"] + after["bus"]["rx_bytes"]
            - before["bus"]["tx_bytes"] - before["bus"]["rx_bytes"]) / max(cycles, 1)
    common = {"seconds": args.seconds, "cycles": int(cycles), "walking": bool(records["walking"].all())}
    yield {"figure": "loop_lateness_ms_p50", "value": round(float(np.percentile(lateness, 50)), 3),
           "unit": "ms", **common}
    yield {"figure": "loop_lateness_ms_p99", "value": round(float(np.percentile(lateness, 99)), 3),
           "unit": "ms", "target": 0.3, **common}
    yield {"figure": "loop_lateness_ms_max", "value": round(float(lateness.max()), 3), "unit": "ms",
           **common}
    yield {"figure": "loop_overruns", "value": int(after["overruns"] - before["overruns"]),
           "unit": "cycles", "target": 0, **common}
    yield {"figure": "loop_cpu_ms_p50", "value": round(float(np.percentile(cpu, 50)), 3),
           "unit": "ms", "target": 0.4, **common}
    yield {"figure": "loop_cpu_ms_p99", "value": round(float(np.percentile(cpu, 99)), 3),
           "unit": "ms", **common}
    yield {"figure": "loop_wire_bytes_per_cycle", "value": round(wire, 1), "unit": "B",
           "minimum": minimum_bytes_per_cycle(), **common}
    yield {"figure": "daemon_rss_peak_mb", "value": round(rss_kb / 1024.0, 1), "unit": "MB",
           "target": 50, **common}
    yield {"figure": "daemon_exit_code", "value": exit_code, "unit": "", "after": "SIGTERM"}
