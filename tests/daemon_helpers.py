"""What the tests of a whole daemon share, beyond darwind.testing (the processes, the client,
`wait_for`): the daemon run in this process, the simulated robot it ran on, and readers of its
telemetry record.

tests/conftest.py puts this directory on sys.path, so every test directory imports it.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from darwind.cli import build_parser
from darwind.config import load_config
from darwind.control.ctl import Client
from darwind.control.jsonrpc import RpcError
from darwind.robot.joints import JOINTS
from darwind.robot.postures import POSTURES
from darwind.sim import SimulatedRobot, robot_for_url, serve
from darwind.telemetry.record import FAULT_BITS, MODES
from darwind.testing import FAST_START, Daemon, config_text as yaml_of, daemon, wait_for

DT = 1.0 / load_config().loop.rate_hz    # one cycle
MODE = {name: i for i, name in enumerate(MODES)}
LEG_IDS = tuple(j.id for j in JOINTS if j.limb == "leg")
CROUCH = np.array([POSTURES["crouch"][j.name] for j in JOINTS])   # servo ID order


def fast(config: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """FAST_START with `config`'s sections merged over it."""
    merged = {name: dict(keys) for name, keys in FAST_START.items()}
    for name, keys in (config or {}).items():
        merged.setdefault(name, {}).update(keys)
    return merged


def config_text(config: Mapping[str, Mapping[str, Any]] | None = None) -> str:
    """A daemon.yaml: FAST_START with `config`'s sections merged over it."""
    return yaml_of(fast(config))


@contextlib.contextmanager
def running(directory: Path, *args: str, port: str | None = None,
            config: Mapping[str, Mapping[str, Any]] | None = None,
            sim_options: str = "", ready: bool = True) -> Iterator[Daemon]:
    """A daemon standing up in 2 s: on `port`, or else on the in-process kinematic robot with
    `sim_options`; stopped cleanly after the block (see darwind.testing.daemon)."""
    with daemon(directory, *args, port=port, sim_options=None if port else sim_options,
                config=fast(config), ready=ready) as d:
        yield d


# -- the telemetry record ------------------------------------------------------------------

def has_fault(records: np.ndarray, name: str) -> np.ndarray:
    """Per record: whether fault `name` is up."""
    return (records["faults"] & FAULT_BITS[name]) != 0


def first(mask: np.ndarray, what: str) -> int:
    """Index of the first True in `mask`; fails naming `what` if there is none."""
    hits = np.flatnonzero(mask)
    assert len(hits), f"no record shows {what}"
    return int(hits[0])


def at_cycle(records: np.ndarray, cycle: int) -> np.void:
    """The record of a cycle (or the first one after it, if the ticker skipped it)."""
    index = int(np.searchsorted(records["cycle"], cycle))
    assert index < len(records), f"no record of cycle {cycle} (last {records['cycle'][-1]})"
    return records[index]


def between(records: np.ndarray, first: int, last: int) -> np.ndarray:
    """The records of cycles first..last inclusive."""
    cycles = records["cycle"]
    return records[(cycles >= first) & (cycles <= last)]


def mode_of(record: np.void) -> str:
    """A record's mode by name."""
    return MODES[int(record["mode"])]


# -- commands ------------------------------------------------------------------------------

def walking(client: Client, running: Daemon, seconds: float = 0.0) -> None:
    """Start walking and wait until the record shows it (and `seconds` more of it)."""
    client.call("walk.start", {})
    running.wait_records(lambda r: bool(r["walking"][-1]) and
                         np.count_nonzero(r["walking"]) * DT >= seconds, 20.0 + 2 * seconds,
                         f"{seconds:g} s of walking in the record")


def applied(client: Client, method: str, params: Mapping[str, Any] | None = None
            ) -> tuple[int, Any, int]:
    """Run a command between two status calls in one batch: (cycle before, result, cycle
    after). The loop drains its inbox once a cycle, so the command ran in a cycle from the
    first to the second, and its effect shows in that cycle's telemetry record."""
    before, response, after = client.batch([("status", None), (method, params),
                                            ("status", None)])
    if "error" in response:
        error = response["error"]
        raise RpcError(error["code"], error["message"], error.get("data"))
    return before["result"]["cycles"], response["result"], after["result"]["cycles"]


def settle_idle(client: Client, timeout: float = 30.0) -> dict[str, Any]:
    """Bring the daemon back to standing idle with torque on and no faults, whatever a test left.

    From the safe state `mode.set idle` stands the robot up again (and clears estop); from any
    other mode `walk.stop` and `mode.set idle` suffice.
    """
    status = client.call("status")
    if not status["torque"]:
        client.call("torque.set", {"enabled": True})
        status = client.call("status")
    if status["mode"] != "starting":
        client.call("walk.stop")
        client.call("mode.set", {"mode": "idle"})
    return wait_for(lambda: ((s := client.call("status"))["mode"] == "idle" and not s["faults"]
                             and s["stopped"] and s), timeout, "the daemon to stand idle")


# -- the daemon in this process ------------------------------------------------------------

def run_in_process(argv: list[str], driver: Callable[[], None] | None = None,
                   driver_timeout: float = 120.0) -> int:
    """`darwind run ARGV` in this process: the CLI's own `run` function in the main thread (it
    installs the daemon's signal handlers there) and `driver` in a thread beside it; the exit
    code. A driver that fails stops the daemon (stop_this_process) and its exception is raised
    here. Meanwhile a SIGTERM outside the daemon's own handling is ignored, never fatal to the
    test run; the garbage collector the loop froze is thawed, and the interpreter's switch
    interval the daemon set is restored, afterwards."""
    args = build_parser().parse_args(["run", *argv])
    failures: list[BaseException] = []

    def drive() -> None:
        try:
            if driver is not None:
                driver()
        except BaseException as exc:
            failures.append(exc)
            with contextlib.suppress(AssertionError):   # the daemon may be gone already
                stop_this_process(timeout=5.0)

    previous = signal.signal(signal.SIGTERM, _not_handled)
    switch_interval = sys.getswitchinterval()        # the daemon shortens it for its loop
    thread = threading.Thread(target=drive, name="test-driver", daemon=True)
    try:
        thread.start()
        code = args.func(args)
        thread.join(driver_timeout)
    finally:
        signal.signal(signal.SIGTERM, previous)
        sys.setswitchinterval(switch_interval)
        gc.unfreeze()
    if failures:
        raise failures[0]
    assert not thread.is_alive(), f"the test driver still runs {driver_timeout:g} s on"
    return code


def _not_handled(signum: int, _frame: Any) -> None:
    """run_in_process's SIGTERM handler while the daemon has not installed its own."""


def stop_this_process(timeout: float = 60.0) -> None:
    """SIGTERM to this process, once the daemon run by run_in_process handles it (a signal sent
    before would be lost): what stops that daemon, as systemd stops the service."""
    wait_for(lambda: signal.getsignal(signal.SIGTERM) is not _not_handled, timeout,
             "the daemon's SIGTERM handler")
    os.kill(os.getpid(), signal.SIGTERM)


@contextlib.contextmanager
def served_robot(options: str = "") -> Iterator[tuple[str, SimulatedRobot]]:
    """For the block: a simulated robot built as the URL query `options` says, served in this
    process: the ``dxlsim://`` URL an in-process daemon's ``--port`` reaches it by, and the
    robot, to change its faults and look at its devices before, during and after the run."""
    robot = robot_for_url(f"dxlsim://?{options}", start=time.monotonic())
    try:
        with serve(robot) as url:
            yield url, robot
    finally:
        robot.close()
