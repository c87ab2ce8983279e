"""What the control tests share: the daemon's tables, a fake loop, darwinctl's client on the
server's socket.

The fake loop drains the daemon's Inbox every 8 ms, like the real loop will, and resolves each
command; it can be stalled to show that a waiting command blocks nobody else.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from typing import Any, Callable

import pytest

import darwind
from darwind.control.ctl import Client, ClientError
from darwind.control.jsonrpc import Param
from darwind.control.methods import COMMANDS, WATCH_FIELDS, Tables
from darwind.mailbox import Inbox
from darwind.testing import REPLY_TIMEOUT

TABLES = Tables(
    walk=(Param("compass", min=0, max=13.7, unit="deg", doc="step amplitude"),
          Param("turn", min=-15, max=15, unit="deg", doc="turn amplitude"),
          Param("lateral", min=-0.08, max=0.08, unit="m/s", doc="sideways speed"),
          Param("omega", min=1, max=8, unit="rad/s", doc="step frequency"),
          Param("A_hip", min=0, max=30, unit="deg", doc="hip flexion"),
          Param("O_kPitch", min=0, max=60, unit="deg", doc="knee offset")),
    head=(Param("pan", min=-70, max=70, unit="deg", doc="head pan, + left"),
          Param("tilt", min=-25, max=40, unit="deg", doc="head tilt, + up")),
    regulation=(Param("tau_adv", min=0, max=2, doc="phase advance gain"),
                Param("tau_del", min=0, max=2, doc="phase delay gain")),
    mechanisms=("advance_touchdown", "delay_touchdown", "advance_liftoff", "delay_liftoff"),
    presets=("table1", "table2", "table3"),
    postures=("init", "crouch", "stand"),
    telemetry_fields=WATCH_FIELDS + ("cycle",),
)

STATUS = {"mode": "idle", "walking": False, "torque": True, "faults": [],
          "loop": {"cycles": 1200, "lateness_p99_ms": 0.21}}

RECORD = {"mode": "walk", "phase": [1.5708, -1.5708], "compass": 8.0, "turn": 0.0,
          "load": [12.25, 0.5], "lateness_us": 120.0, "faults": [], "engine": "cpg",
          "lateral": 0.0, "cycle": 0}


class FakeLoop:
    """Applies the inbox's commands every 8 ms in its own thread, as the daemon's loop will."""

    def __init__(self, capacity: int = 8) -> None:
        self.inbox = Inbox(capacity)
        self.applied: list[tuple[str, dict[str, Any]]] = []
        self.running = threading.Event()
        self.running.set()
        self.drains = 0                       # inbox drains so far
        self._drained = threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.008):
            if not self.running.is_set():
                continue
            with self._drained:
                self.drains += 1
                self._drained.notify_all()
            for pending in self.inbox.drain():
                name, params = pending.command
                if name == "posture.set" and params.get("name") == "stand":
                    pending.fail(ValueError("cannot stand up while walking; walk.stop first"))
                    continue
                self.applied.append((name, params))
                pending.resolve({"applied": name, **params})

    def wait_drains(self, count: int, timeout: float = 30.0) -> None:
        """Wait until the loop has drained its inbox `count` more times (when running)."""
        with self._drained:
            until = self.drains + count
            assert self._drained.wait_for(lambda: self.drains >= until, timeout), \
                f"the fake loop did not drain {count} times in {timeout:g} s"

    def handlers(self) -> dict[str, Callable[[dict[str, Any]], Any]]:
        """A handler per daemon method: status answers at once, the rest go through the inbox."""
        out: dict[str, Callable[[dict[str, Any]], Any]] = {
            name: (lambda params, name=name: self.inbox.submit((name, params)))
            for name in COMMANDS}
        out["status"] = lambda params: STATUS
        return out

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)


@dataclass
class Telemetry:
    """A telemetry source: the latest record, with a cycle count that moves on every call."""

    record: dict[str, Any] = field(default_factory=lambda: dict(RECORD))
    calls: int = 0

    def __call__(self) -> dict[str, Any]:
        self.calls += 1
        self.record["cycle"] = self.calls
        return self.record


def connect(path: str, greeting: bool = True, timeout: float = REPLY_TIMEOUT) -> Client:
    """darwinctl's client on a server's socket (without `greeting`, the first message is left
    for `receive`: a refusal, or the hello itself)."""
    return Client(path, timeout=timeout).connect(greeting)


def reply_to(client: Client, data: bytes) -> Any:
    """Send one line as it is; the next message back, decoded."""
    client.send(data + b"\n")
    return client.receive()


def notifications(client: Client, count: int) -> list[dict[str, Any]]:
    """The next `count` notifications (each waited for up to the client's timeout)."""
    got: list[dict[str, Any]] = []
    for message in client.notifications():
        got.append(message)
        if len(got) == count:
            break
    return got


def drain(client: Client, quiet: float) -> list[dict[str, Any]]:
    """Every notification received so far or arriving until `quiet` seconds pass without one
    (a wait for nothing more to come is bounded by nature: that is the `quiet`)."""
    got: list[dict[str, Any]] = []
    client.set_timeout(quiet)
    try:
        for message in client.notifications():
            got.append(message)
    except ClientError as exc:
        if "no answer" not in str(exc):
            raise
    finally:
        client.set_timeout(REPLY_TIMEOUT)
    return got


NOBODY = 65534
PEER_GROUP = 4242  # a gid no account has, handed to nobody as a supplementary group


def _open_to_others(path: str) -> bool:
    """Whether any user may run this file: it and every directory above it are o+x."""
    path = os.path.realpath(path)
    while True:
        if not os.stat(path).st_mode & stat.S_IXOTH:
            return False
        if path == "/":
            return True
        path = os.path.dirname(path)


# An interpreter user nobody may run (a pyenv or venv under /root is not one), or None.
OTHERS_PYTHON = next((p for p in (sys.executable, "/usr/bin/python3")
                      if os.path.exists(p) and _open_to_others(p)), None)
needs_root = pytest.mark.skipif(os.geteuid() != 0 or OTHERS_PYTHON is None,
                                reason="needs root, to run a Python as user nobody")


def as_nobody(args: list[str], groups: tuple[int, ...] = (),
              pythonpath: str = "") -> subprocess.CompletedProcess:
    """Run Python with these args as user nobody with these supplementary groups."""
    assert OTHERS_PYTHON is not None
    return subprocess.run([OTHERS_PYTHON, *args], user=NOBODY, group=NOBODY,
                          extra_groups=list(groups), capture_output=True, text=True, timeout=20,
                          cwd="/", env={"PYTHONPATH": pythonpath, "PATH": "/usr/bin:/bin"})


def copy_for_others(directory: str) -> str:
    """A copy of the darwind package that user nobody can import, wherever the checkout is."""
    lib = os.path.join(directory, "lib")
    shutil.copytree(os.path.dirname(os.path.abspath(darwind.__file__)),
                    os.path.join(lib, "darwind"), ignore=shutil.ignore_patterns("__pycache__"))
    for root, dirs, files in os.walk(lib):
        os.chmod(root, 0o755)
        for name in files:
            os.chmod(os.path.join(root, name), 0o644)
    return lib
