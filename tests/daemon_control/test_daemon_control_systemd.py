"""The daemon under a stand-in service manager: its sd_notify messages, in order and on time,
and a watchdog that goes quiet when (only) the loop's thread is stalled.

The test binds the AF_UNIX datagram socket systemd would, passes it as NOTIFY_SOCKET with
WATCHDOG_USEC, and sets WATCHDOG_PID to the daemon's own pid the way systemd does (a shell that
exports its $$ and execs the daemon, so the pid is the same). A thread records every datagram with
its arrival time. The loop's thread is stalled from outside with ptrace, which stops one thread of
a process and leaves the others running, so the socket server can show that it still answers
while the loop does not.
"""

from __future__ import annotations

import ctypes
import os
import signal
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np
import pytest

from daemon_helpers import fast
from darwind.control.ctl import Client, ClientError
from darwind.control.jsonrpc import TIMEOUT, RpcError
from darwind.testing import Daemon, daemon, run_command, wait_for

pytestmark = pytest.mark.e2e

WATCHDOG_USEC = 200_000
PING = b"WATCHDOG=1"
# Servo 9 leaves the bus for 0.6 s of simulated time, well after the robot stands (~3 s in):
# a real device fault for the STATUS= lines to report, and clear.
SIM_OPTIONS = "vanish=9@6-6.6"

PTRACE_SEIZE, PTRACE_INTERRUPT, PTRACE_DETACH = 0x4206, 0x4207, 17
WALL = 0x40000000  # waitpid's __WALL: wait for a thread of another process too


@dataclass
class Manager:
    """The service manager's end of NOTIFY_SOCKET: every datagram with its arrival time."""

    sock: socket.socket
    path: str
    messages: list[tuple[float, bytes]] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        self.sock.settimeout(0.05)
        while not self._stop.is_set():
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            self.messages.append((time.monotonic(), data))

    def close(self) -> None:
        self._stop.set()

    def pings(self, since: float = 0.0, until: float = float("inf")) -> list[float]:
        return [t for t, m in self.messages if m == PING and since <= t <= until]

    def statuses(self, since: float = 0.0) -> list[str]:
        """The STATUS= values, in order."""
        return [line[len("STATUS="):] for t, m in self.messages if t >= since
                for line in m.decode().splitlines() if line.startswith("STATUS=")]

    def first(self, assignment: str) -> float:
        """When the first message holding `assignment` (e.g. READY=1) arrived."""
        return wait_for(lambda: next((t for t, m in self.messages
                                      if assignment in m.decode().splitlines()), None),
                        30.0, f"{assignment} from the daemon")


@pytest.fixture
def manager(tmp_path: Path) -> Iterator[Manager]:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    path = str(tmp_path / "notify")
    sock.bind(path)
    mgr = Manager(sock, path)
    thread = threading.Thread(target=mgr.run, daemon=True)
    thread.start()
    yield mgr
    mgr.close()
    thread.join(1.0)
    sock.close()


class ThreadStall:
    """One thread of another process stopped with ptrace (PTRACE_SEIZE + PTRACE_INTERRUPT)
    and let go again (PTRACE_DETACH); the process's other threads keep running."""

    def __init__(self, tid: int) -> None:
        self.tid = tid
        self._libc = ctypes.CDLL(None, use_errno=True)
        self._libc.ptrace.argtypes = [ctypes.c_long, ctypes.c_long, ctypes.c_void_p,
                                      ctypes.c_void_p]
        self._libc.ptrace.restype = ctypes.c_long

    def _ptrace(self, request: int) -> None:
        if self._libc.ptrace(request, self.tid, None, None) != 0:
            code = ctypes.get_errno()
            raise OSError(code, f"ptrace({request:#x}, {self.tid}): {os.strerror(code)}")

    def stop(self) -> None:
        self._ptrace(PTRACE_SEIZE)
        self._ptrace(PTRACE_INTERRUPT)
        os.waitpid(self.tid, WALL)

    def resume(self) -> None:
        self._ptrace(PTRACE_DETACH)


def answers_hello(path: str) -> bool:
    """Whether a new connection gets the hello within 1 s (the socket server's thread runs)."""
    try:
        with Client(path, timeout=1.0) as probe:
            return probe.hello["daemon"] == "darwind"
    except ClientError:
        return False


def stall_the_loop(daemon: Daemon) -> ThreadStall:
    """Stop the loop's thread (the main thread) while it does not hold the interpreter lock:
    stopped while it held it, every thread of the daemon would wait, not only the loop."""
    stall = ThreadStall(daemon.proc.pid)

    def stalled_alone() -> bool:
        stall.stop()
        if answers_hello(daemon.socket):
            return True
        stall.resume()
        return False
    wait_for(stalled_alone, 30.0, "a stall of the loop thread alone", interval=0.05)
    return stall


def _ptrace_permitted() -> bool:
    """Whether this process may ptrace its child (Yama: 0-1 yes, 2 with CAP_SYS_PTRACE, 3 no)."""
    scope = Path("/proc/sys/kernel/yama/ptrace_scope")
    level = int(scope.read_text()) if scope.exists() else 0
    return level <= 1 or (level == 2 and os.geteuid() == 0)


def _story(directory: Path, manager: Manager) -> dict[str, Any]:
    """The daemon under the stand-in manager, from start to SIGTERM, every message checked;
    its timing figures (s): the watchdog's gaps while healthy, the first ping after a stall,
    STOPPING=1 after SIGTERM."""
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "NOTIFY_SOCKET")}
    env |= {"NOTIFY_SOCKET": manager.path, "WATCHDOG_USEC": str(WATCHDOG_USEC)}
    command = run_command(directory, sim_options=SIM_OPTIONS, config=fast())
    started = time.monotonic()
    figures: dict[str, Any] = {}
    with daemon(directory, env=env, argv=["/bin/sh", "-c", 'export WATCHDOG_PID=$$; exec "$@"',
                                          "sh", *command]) as running:
        # READY=1 once the robot stood up: after the 2 s stand-up move of the running loop
        # (which pings from its first cycle), and a status asked after it says ready
        ready_at = manager.first("READY=1")
        first_ping = manager.pings()[0]
        assert first_ping >= started
        assert ready_at - first_ping >= 1.9, (ready_at - first_ping)
        with running.client() as rpc:
            status = rpc.call("status")
            assert status["ready"] and status["mode"] == "idle"
            assert manager.statuses()[:3] == ["mode starting", "standing in the offset posture",
                                              "mode idle"]
            assert [m for _, m in manager.messages if b"READY=1" in m] == [
                b"READY=1\nSTATUS=standing in the offset posture"]

            # WATCHDOG=1 while the loop runs
            healthy = wait_for(lambda: p if len(p := manager.pings(since=ready_at)) >= 15
                               else None, 30.0, "15 watchdog pings")
            figures["gaps"] = gaps = np.diff(healthy)
            print(f"\nwatchdog: READY {ready_at - first_ping:.2f} s after the first ping; pings "
                  f"every {np.median(gaps) * 1e3:.1f} ms (median), "
                  f"{np.percentile(gaps, 95) * 1e3:.1f} ms (p95), {gaps.max() * 1e3:.1f} ms (max)")

            # STATUS= on mode changes and on faults, and when they clear
            since = time.monotonic()
            rpc.call("walk.start")
            wait_for(lambda: "mode walk" in manager.statuses(since), 10.0, "STATUS=mode walk")
            fault = wait_for(lambda: next((s for s in manager.statuses(since)
                                           if "stale_device" in s), None),
                             30.0, "STATUS= with the vanished servo's fault")
            assert fault.startswith("mode walk; faults: stale_device: no answer for more than 10 "
                                    "cycles from device(s) 9")
            wait_for(lambda: manager.statuses(since)[-1] == "mode walk", 30.0,
                     "STATUS= once the fault cleared")
            since = time.monotonic()
            rpc.call("estop")
            wait_for(lambda: "mode safe; faults: estop: emergency stop requested" in
                     manager.statuses(since), 10.0, "STATUS= for the estop")
            rpc.call("mode.set", {"mode": "idle"})
            wait_for(lambda: manager.statuses(since)[-2:] == ["mode starting", "mode idle"], 30.0,
                     "STATUS= while standing up again")

            # the loop's thread stalled: the server still answers, the loop and the pings do not
            stall = stall_the_loop(running)
            stalled_at = time.monotonic()
            try:
                with running.client() as other:
                    with pytest.raises(RpcError) as late:
                        other.call("status")
                    assert late.value.code == TIMEOUT
                    assert "the loop did not apply it within 2 s" in late.value.message
                resumed_at = time.monotonic()
            finally:
                stall.resume()
            assert resumed_at - stalled_at >= 2.0
            # (a ping sent just before the stall may be read a little later)
            assert manager.pings(since=stalled_at + 0.25, until=resumed_at) == []
            print(f"loop thread stalled {resumed_at - stalled_at:.2f} s: no ping, the server "
                  "answered TIMEOUT")
            back = wait_for(lambda: manager.pings(since=resumed_at) or None, 30.0,
                            "watchdog pings once the loop runs again")
            figures["back"] = back[0] - resumed_at
            assert rpc.call("status")["overruns"] >= 1

        # STOPPING=1 as soon as SIGTERM arrives, while the robot still has to crouch; exit 0
        signalled = time.monotonic()
        running.assert_clean_exit(running.stop())
        exited = time.monotonic()
    stopping = manager.first("STOPPING=1")
    print(f"STOPPING=1 {(stopping - signalled) * 1e3:.0f} ms after SIGTERM, exit "
          f"{exited - signalled:.2f} s after")
    figures["stopping"] = stopping - signalled
    assert exited - stopping > 0.5
    stops = [m.decode() for _, m in manager.messages if b"STOPPING=1" in m]
    assert stops == ["STOPPING=1\nSTATUS=stopping (SIGTERM): walk ramping down, then crouch"]
    assert manager.statuses()[-1] == "stopped: robot crouched"
    return figures


ptrace_permitted = pytest.mark.skipif(not _ptrace_permitted(),
                                      reason="ptrace of a child's thread is not permitted")


@ptrace_permitted
def test_ready_watchdog_status_and_stopping(tmp_path: Path, manager: Manager) -> None:
    gaps = _story(tmp_path, manager)["gaps"]
    # about half the timeout: not every cycle, and well inside the timeout (the perf test holds
    # the figure to the millisecond)
    assert WATCHDOG_USEC / 4e6 < np.median(gaps) < WATCHDOG_USEC / 1e6, gaps


@pytest.mark.perf
@ptrace_permitted
def test_the_watchdog_and_stopping_are_on_time(tmp_path: Path, manager: Manager) -> None:
    figures = _story(tmp_path, manager)
    gaps = figures["gaps"]
    assert np.median(gaps) == pytest.approx(WATCHDOG_USEC / 2e6, abs=0.012), gaps
    assert np.percentile(gaps, 95) < WATCHDOG_USEC / 1e6, gaps
    assert figures["back"] < WATCHDOG_USEC / 1e6, figures["back"]
    assert figures["stopping"] < 0.5, figures["stopping"]


def test_more_stop_signals_during_the_shutdown_change_nothing(tmp_path: Path,
                                                              manager: Manager) -> None:
    """A person's Ctrl-C while systemd stops the service, and then some: the shutdown that began
    goes on, with one STOPPING=1, to a crouch and exit 0. (The signal handler must not take a
    lock a nested run of itself could wait on: a burst of SIGTERMs once deadlocked the daemon.)"""
    env = {k: v for k, v in os.environ.items() if k not in ("WATCHDOG_PID", "WATCHDOG_USEC")}
    with daemon(tmp_path, sim_options="", config=fast(),
                env=env | {"NOTIFY_SOCKET": manager.path}) as running:
        with running.client() as rpc:
            rpc.call("walk.start")
        running.proc.send_signal(signal.SIGTERM)
        manager.first("STOPPING=1")
        for k in range(20):
            running.proc.send_signal(signal.SIGINT if k % 2 else signal.SIGTERM)
        running.assert_clean_exit(running.wait_exit(30.0))
    assert len([m for _, m in manager.messages if b"STOPPING=1" in m]) == 1
    assert manager.statuses()[-1] == "stopped: robot crouched"
