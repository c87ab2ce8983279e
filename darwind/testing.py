"""A simulated DARwIn-OP to test against, as gpsfake is for gpsd: the robot in one process, the
daemon in another, and darwinctl's own client between your test and the daemon.

``darwind sim-bus`` serves the simulated robot on a pseudo-terminal; ``darwind run --port PTY``
drives it exactly as it drives the CM-730's serial port on the robot (the same bus code, the same
timing rules), with its command socket, its telemetry record and its log in a directory of your
choosing. A test of your own script, or of darwind::

    from darwind.testing import FAST_START, simulated_robot, wait_for

    def test_my_script_walks(tmp_path):
        with simulated_robot(tmp_path, config=FAST_START) as robot:
            client = robot.client()               # darwind.control.ctl.Client, connected
            client.call("walk.start")
            wait_for(lambda: robot.records()["walking"].any(), 10.0, "a walking record")
        # left the block: SIGTERM, exit 0, no traceback, socket removed (else AssertionError)

`sim_bus` and `daemon` are the two halves, for a robot with injected faults (``sim_bus("--drop",
"7:0.1")``), a daemon on the in-process simulated robot (``daemon(dir, sim_options="seed=1")``)
or one that is expected to fail. Every wait is for an event, with a deadline (`wait_for`), never a
sleep; deadlines are generous, since they only bound how long a broken run takes to fail.
"""

from __future__ import annotations

import contextlib
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence, TypeVar

import numpy as np
import yaml

from darwind.config import load_config
from darwind.control.ctl import EXIT_NOT_RUNNING, Client, ClientError
from darwind.telemetry.record import DTYPE
from darwind.telemetry.recorder import load as load_partial

T = TypeVar("T")

# Deadlines for events (not speed checks): how long a broken run may take to fail. A loaded
# machine imports numpy and builds the robot slowly; a healthy run takes a few seconds.
START_TIMEOUT = 60.0   # s from exec to the robot standing (sim-bus: to its pty's path)
STOP_TIMEOUT = 30.0    # s from SIGTERM to exit (the walk's ramp-down of about 5 s, the crouch)
REPLY_TIMEOUT = 10.0   # s the client waits for each reply
# Stand up in 2 s, the shortest start-up move the configuration allows (the default is slower,
# to be gentle with a real robot).
FAST_START: dict[str, dict[str, Any]] = {"startup": {"move_s": 2.0}}


def wait_for(condition: Callable[[], T | None | bool], timeout: float, what: str,
             interval: float = 0.02) -> T:
    """Call `condition` until it returns a value that is neither None nor a false bool
    (Python's or numpy's), and return that value: 0, an empty list or an array count as
    answers, so ``lambda: s["ready"] and s`` and ``lambda: recs if len(recs) else None`` both
    work. At the deadline, fail naming `what`. An exception from `condition` ends the wait."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value is not None and not (isinstance(value, (bool, np.bool_)) and not value):
            return value  # type: ignore[return-value]
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


def records_so_far(path: str | os.PathLike[str]) -> np.ndarray:
    """The records a running daemon's recorder has written to `path` (it rewrites the header
    once a second; a file not created yet, or still without its header, holds none)."""
    try:
        return load_partial(str(path))
    except (FileNotFoundError, ValueError):
        return np.zeros(0, DTYPE)


def _command(*args: str) -> list[str]:
    """A darwind command line run by this interpreter (the venv the test runs in)."""
    return [sys.executable, "-m", "darwind.cli", *args]


def real_time_when_permitted() -> None:
    """A sim-bus child's preexec_fn: SCHED_FIFO just below the daemon's loop, if this user may.
    The robot's devices then answer on time, as real ones do, whatever else the host runs, but
    never ahead of the loop that commands them; where it is not permitted, sim-bus is an
    ordinary process (and may answer late on a busy machine)."""
    with contextlib.suppress(OSError):
        priority = load_config().loop.realtime_priority - 1
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))


@dataclass
class PtyProcess:
    """A running darwind command that serves a pty (``sim-bus``, ``replay --serve``,
    ``capture``): the path a program opens as a serial port, and the process."""

    proc: subprocess.Popen[str]
    path: str
    name: str          # the darwind command, for messages
    _log: Any = field(repr=False)
    _text: str = field(default="", repr=False)   # the log, kept when its file is closed

    def log_text(self) -> str:
        """What the process wrote to stderr so far (all of it, once the block has ended)."""
        if self._log.closed:
            return self._text
        self._log.flush()
        self._log.seek(0)
        return self._log.read()

    def stop(self, signum: int = signal.SIGTERM, timeout: float = STOP_TIMEOUT) -> int:
        """Send `signum`; the exit code (killed, and an AssertionError, past the deadline)."""
        if self.proc.poll() is None:
            self.proc.send_signal(signum)
        return self.wait_exit(timeout)

    def wait_exit(self, timeout: float = STOP_TIMEOUT) -> int:
        """Wait for the exit; its code (killed, and an AssertionError, past the deadline)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"darwind {self.name} still ran {timeout:g} s on\n"
                                 f"{self.log_text()[-3000:]}") from None


@contextlib.contextmanager
def pty_process(*args: str, realtime: bool = False) -> Iterator[PtyProcess]:
    """``darwind ARGS`` (a command whose first line on stdout is its pty's path) for the block,
    at real-time priority when `realtime` and this user may. Its stderr goes to a file, so a
    chatty process never blocks on a pipe. When the block ends, a process still running gets
    SIGTERM and must exit 0 without a traceback; if the block raised, it is killed instead."""
    log = tempfile.TemporaryFile("w+")
    proc = subprocess.Popen(_command(*args), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=log, text=True,
                            preexec_fn=real_time_when_permitted if realtime else None)
    assert proc.stdout is not None
    running: PtyProcess | None = None
    try:
        ready, _, _ = select.select([proc.stdout], [], [], START_TIMEOUT)
        running = PtyProcess(proc, proc.stdout.readline().strip() if ready else "", args[0], log)
        assert running.path.startswith("/dev/"), (
            f"darwind {args[0]} printed {running.path!r}, not a pty path, within "
            f"{START_TIMEOUT:g} s", running.log_text()[-3000:])
        yield running
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    else:
        if proc.poll() is None:
            code = running.stop()
            text = running.log_text()
            assert code == 0, f"darwind {args[0]} exited {code} after SIGTERM:\n{text[-3000:]}"
            assert "Traceback" not in text, text[-3000:]
    finally:
        proc.stdout.close()
        if running is not None:
            running._text = running.log_text()
        log.close()


def sim_bus(*options: str, realtime: bool = False) -> contextlib.AbstractContextManager[PtyProcess]:
    """``darwind sim-bus OPTIONS``: the simulated robot on a pty (see `pty_process`)."""
    return pty_process("sim-bus", *options, realtime=realtime)


@dataclass
class Daemon:
    """A ``darwind run`` process and where it keeps its socket, its record and its log."""

    proc: subprocess.Popen[bytes]
    directory: Path
    socket: str
    record: Path
    log: Path
    clients: list[Client] = field(default_factory=list)

    def log_text(self) -> str:
        """Everything the daemon logged so far."""
        try:
            return self.log.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def tail(self, lines: int = 40) -> str:
        """The end of the log, for failure messages."""
        return "\n".join(self.log_text().splitlines()[-lines:])

    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.proc.poll() is None

    def _check_alive(self) -> None:
        assert self.alive(), f"darwind exited {self.proc.returncode}\n{self.tail()}"

    def client(self, timeout: float = REPLY_TIMEOUT) -> Client:
        """darwinctl's client, connected once the socket listens; closed when the daemon is
        stopped (or earlier by the caller)."""
        def connected() -> Client | None:
            self._check_alive()
            try:
                return Client(self.socket, timeout=timeout).connect()
            except ClientError as exc:
                if exc.exit_code == EXIT_NOT_RUNNING:
                    return None
                raise
        client = wait_for(connected, START_TIMEOUT, f"the socket {self.socket}")
        self.clients.append(client)
        return client

    def wait_ready(self, client: Client | None = None,
                   timeout: float = START_TIMEOUT) -> dict[str, Any]:
        """Wait until `status` says the robot stands (the start-up move is over); that status."""
        client = client or self.client()
        return wait_for(lambda: (s := client.call("status"))["ready"] and s, timeout,
                        "status to say ready")

    def records(self) -> np.ndarray:
        """The telemetry records written so far."""
        return records_so_far(self.record)

    def wait_records(self, condition: Callable[[np.ndarray], Any], timeout: float,
                     what: str) -> np.ndarray:
        """The records, once `condition(records)` holds for what the recorder has written
        (it writes 4 times a second)."""
        def ready() -> np.ndarray | None:
            self._check_alive()
            recs = self.records()
            return recs if len(recs) and condition(recs) else None
        return wait_for(ready, timeout, what, interval=0.1)

    def records_through(self, cycle: int, timeout: float = 15.0) -> np.ndarray:
        """The records, once the file holds the record of `cycle`."""
        return self.wait_records(lambda r: r["cycle"][-1] >= cycle, timeout,
                                 f"the record of cycle {cycle} in {self.record}")

    def stop(self, signum: int = signal.SIGTERM, timeout: float = STOP_TIMEOUT) -> int:
        """Close the clients, send `signum` and wait for the exit; its code (killed, and an
        AssertionError, past the deadline)."""
        for client in self.clients:
            client.close()
        self.clients.clear()
        if self.alive():
            self.proc.send_signal(signum)
        return self.wait_exit(timeout)

    def wait_exit(self, timeout: float) -> int:
        """Wait for the daemon to exit; its exit code (killed, and an AssertionError, if it
        still runs at the deadline)."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"darwind still ran {timeout:g} s on\n{self.tail()}") from None

    def assert_clean_exit(self, code: int) -> None:
        """What a clean stop leaves: exit 0, no traceback in the log, no socket file."""
        assert code == 0, f"darwind exited {code}\n{self.tail()}"
        assert "Traceback" not in self.log_text(), self.tail(80)
        assert not os.path.exists(self.socket), "the socket file outlived the daemon"

    def final_records(self) -> np.ndarray:
        """After the exit: the whole record file, the way users open it (numpy.load)."""
        assert not self.alive(), "the daemon still runs"
        return np.load(self.record)


def config_text(config: Mapping[str, Mapping[str, Any]] | None) -> str:
    """A daemon.yaml holding these sections (each merged by the daemon over its defaults)."""
    return yaml.safe_dump({name: dict(keys) for name, keys in (config or {}).items()})


def run_command(directory: Path, *args: str, port: str | None = None,
                sim_options: str | None = None,
                config: Mapping[str, Mapping[str, Any]] | None = None) -> list[str]:
    """The ``darwind run`` command line `daemon` runs, writing its daemon.yaml (when `config`
    is given) into `directory`; useful to wrap in another program that execs it."""
    directory.mkdir(parents=True, exist_ok=True)
    robot: list[str] = []
    if port is not None:
        robot = ["--port", port]
    elif sim_options is not None:
        robot = ["--sim", "--kinematic", "--sim-options", f"?{sim_options.lstrip('?')}"]
    files = ["--socket", str(directory / "run" / "control.sock"),
             "--record", str(directory / "telemetry.npy")]
    if config is not None:
        (directory / "daemon.yaml").write_text(config_text(config))
        files += ["--config", str(directory / "daemon.yaml")]
    return _command("run", *robot, *files, *args)


@contextlib.contextmanager
def daemon(directory: Path, *args: str, port: str | None = None, sim_options: str | None = None,
           config: Mapping[str, Mapping[str, Any]] | None = None,
           env: Mapping[str, str] | None = None, argv: Sequence[str] | None = None,
           ready: bool = True) -> Iterator[Daemon]:
    """``darwind run`` for the block, its socket (run/control.sock), record (telemetry.npy) and
    log (daemon.log) in `directory`: on `port` (a sim-bus pty, a ``dxlsim://`` URL), or with
    `sim_options` on the in-process kinematic robot (a URL query, "" for none), with `config`
    sections in its daemon.yaml and `args` added. `argv` runs that instead (a wrapper that execs
    the `run_command`). With `ready`, yields once the robot stands.

    When the block ends, a daemon still running gets SIGTERM and must stop cleanly (exit 0, no
    traceback, socket removed); if the block raised, it is killed instead.
    """
    command = list(argv) if argv is not None else run_command(
        directory, *args, port=port, sim_options=sim_options, config=config)
    directory.mkdir(parents=True, exist_ok=True)
    log = directory / "daemon.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT,
                                env={**(os.environ if env is None else env),
                                     "PYTHONUNBUFFERED": "1"})
    running = Daemon(proc, directory, str(directory / "run" / "control.sock"),
                     directory / "telemetry.npy", log)
    try:
        if ready:
            running.wait_ready()
        yield running
    except BaseException:
        if running.alive():
            proc.kill()
            proc.wait()
        raise
    if running.alive():
        running.assert_clean_exit(running.stop())


@contextlib.contextmanager
def simulated_robot(directory: Path, *sim_options: str, run_args: Sequence[str] = (),
                    config: Mapping[str, Mapping[str, Any]] | None = None,
                    realtime: bool = False) -> Iterator[Daemon]:
    """``darwind sim-bus SIM_OPTIONS`` and ``darwind run --port <its pty> RUN_ARGS`` for the
    block, yielded once the robot stands; both stopped and checked afterwards (see `daemon`
    and `sim_bus`). `realtime` runs sim-bus at real-time priority where permitted, so that its
    answers are on time on a busy machine."""
    with sim_bus(*sim_options, realtime=realtime) as robot, \
            daemon(directory, *run_args, port=robot.path, config=config) as running:
        yield running

