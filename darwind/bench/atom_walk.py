"""The walk of `darwind bench atom`, inside the Atom machine: the daemon with everything on.

``walk(out, seconds, camera)`` starts ``darwind run --port /dev/cm730`` against the robot the
host serves on the emulated FTDI, with the recorder on (``out/telemetry.npy``), vision on
``camera`` at 30 frames/s and the command socket; once the robot stands it sets mode
ball_follow, starts a client polling ``status`` at 10 Hz (timing each answer) and a telemetry
subscriber (every field at 50 Hz, the most the socket allows), waits SETTLE_S, and measures a
window of ``seconds`` of guest time: ``status`` before and after (cycle numbers, overruns,
vision's frames), and from /proc the CPU time of each of the daemon's threads, of vision's
process and of the idle CPU, and the host's clock (QEMU's RTC follows it) to say how fast guest
time ran. Then SIGTERM, and the telemetry of the window is read back.

The guest never idles during a walk: a spinner at SCHED_IDLE (``spin_elf``, two bytes of
``jmp``) takes whatever CPU nothing else wants. Under icount an idle guest's clock follows the
host's, so a host that woke the emulator late (a busy shared VM, its hypervisor's steal time)
made the guest's timers late: lateness the robot would not have. A guest that is always busy
keeps time by its instructions alone, and every process of the robot's pre-empts the spinner at
once. What the spinner used is the figure ``cpu_idle_pct``: the CPU left over.

``figures(walk)`` turns that into the figures (loop CPU, instructions per cycle, lateness,
overruns, margin, the loop's waits, vision, CPU shares, the socket's answer time, RSS).
``profile_figures`` summarises a walk run under darwind.bench.atom_profile.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

from darwind.bench.atom_elf import spin_elf

PORT = "/dev/cm730"
SOCKET = "/run/darwind/control.sock"
SETTLE_S = 2.5
STATUS_HZ = 10.0
TELEMETRY_HZ = 50.0
PERIOD_MS = 8.0
# The daemon's threads in the order it starts them (darwind.daemon: Daemon.run, _start_services).
DAEMON_THREADS = ("loop", "recorder", "socket server", "vision reader")


def _read(path: str, default: str = "") -> str:
    try:
        with open(path) as f:
            return f.read().strip()
    except OSError:
        return default


def _schedstat_ns(pid: int, tid: int) -> int:
    """CPU time (ns) a thread has run, from the scheduler's own accounting."""
    return int(_read(f"/proc/{pid}/task/{tid}/schedstat", "0").split()[0])


def _threads_ns(pid: int | None) -> dict[int, int]:
    """CPU time (ns) of each thread of a process, by thread id (ascending: creation order)."""
    if pid is None:
        return {}
    try:
        tids = sorted(int(t) for t in os.listdir(f"/proc/{pid}/task"))
        return {t: _schedstat_ns(pid, t) for t in tids}
    except OSError:
        return {}


def _user_system_ticks(pid: int) -> tuple[int, int]:
    """(user, system) clock ticks the process's main thread (the loop) has used: the kernel's
    tick-sampled split of its CPU time."""
    fields = _read(f"/proc/{pid}/task/{pid}/stat", ") " + "0 " * 20).rsplit(")", 1)[1].split()
    return int(fields[11]), int(fields[12])


def _vision_pid(daemon_pid: int) -> int | None:
    """The daemon's vision child (multiprocessing's spawn_main), if it has one."""
    for child in _read(f"/proc/{daemon_pid}/task/{daemon_pid}/children").split():
        try:
            with open(f"/proc/{child}/cmdline", "rb") as f:
                if b"spawn_main" in f.read():
                    return int(child)
        except OSError:
            continue
    return None


def _peak_rss_mb(pid: int | None) -> float | None:
    for line in _read(f"/proc/{pid}/status").splitlines() if pid else ():
        if line.startswith("VmHWM:"):
            return round(int(line.split()[1]) / 1024.0, 1)
    return None


def start_spinner(out: str) -> subprocess.Popen:
    """The idle-priority spinner that keeps the guest busy (see the module's docstring)."""
    path = os.path.join(out, ".spin")
    with open(path, "wb") as f:
        f.write(spin_elf())
    os.chmod(path, 0o755)
    return subprocess.Popen([path], preexec_fn=lambda: os.sched_setscheduler(
        0, os.SCHED_IDLE, os.sched_param(0)))


def _host_seconds() -> int:
    """The host's clock in whole seconds: QEMU's RTC follows the host (-rtc clock=host)."""
    return int(_read("/sys/class/rtc/rtc0/since_epoch", "0"))


class Sampler(threading.Thread):
    """Calls `fn` at `hz` on an absolute schedule until stopped; keeps the durations while
    `recording`, and the errors."""

    def __init__(self, hz: float, fn: Callable[[], Any]) -> None:
        super().__init__(daemon=True)
        self.period = 1.0 / hz
        self.fn = fn
        self.durations: list[float] = []
        self.errors: list[str] = []
        self.stopping = threading.Event()
        self.recording = False

    def run(self) -> None:
        due = time.monotonic()
        while not self.stopping.is_set():
            t0 = time.perf_counter()
            try:
                self.fn()
            except Exception as exc:  # reported with the figures; the walk goes on
                self.errors.append(f"{type(exc).__name__}: {exc}")
            if self.recording:
                self.durations.append(time.perf_counter() - t0)
            due += self.period
            self.stopping.wait(max(0.0, due - time.monotonic()))


class Subscriber(threading.Thread):
    """A telemetry subscriber on its own connection: every field at TELEMETRY_HZ, counted."""

    def __init__(self, client: Any) -> None:
        super().__init__(daemon=True)
        self.client = client
        self.received = 0
        self.errors: list[str] = []
        self.stopping = threading.Event()

    def run(self) -> None:
        try:
            self.client.call("telemetry.subscribe", {"rate": TELEMETRY_HZ})
            for message in self.client.notifications():
                if self.stopping.is_set():
                    return
                if message.get("method") == "telemetry":
                    self.received += 1
        except Exception as exc:  # after stopping it is the daemon hanging up
            if not self.stopping.is_set():
                self.errors.append(f"{type(exc).__name__}: {exc}")


@dataclass
class Walk:
    """What one walk measured (see the module's docstring)."""

    seconds: float
    camera: str
    records: np.ndarray            # telemetry of the window's cycles
    before: dict                   # status at the window's start and end
    after: dict
    wall_s: float                  # guest seconds the window took
    host_s: int                    # host seconds it took (1 s resolution)
    threads_ns: dict[int, int]     # CPU time in the window, per daemon thread
    loop_user_system: tuple[int, int]   # the loop thread's user and system ticks in the window
    vision_ns: int
    idle_fraction: float           # the CPU share the idle-priority spinner took
    answers_s: list[float]         # the status client's answer times
    poller_errors: list[str]
    notifications: int
    subscriber_errors: list[str]
    rss_mb: tuple[float | None, float | None]   # daemon, vision
    exit_code: int | None
    extra: dict = field(default_factory=dict)


def _wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise RuntimeError(f"atom guest: {what} did not happen within {timeout:.0f} s")


def walk(out: str, seconds: float, camera: str, daemon_prefix: list[str] | None = None,
         tag: str = "") -> Walk:
    """One walk in ball_follow mode with everything on (``daemon_prefix``: what runs `darwind
    run ARGS` instead of ``python3 -m darwind.cli``, e.g. the profiler)."""
    from darwind.control.ctl import Client
    from darwind.telemetry.recorder import load

    record = os.path.join(out, f"telemetry{tag}.npy")
    if os.path.exists(SOCKET):
        os.unlink(SOCKET)
    os.makedirs(os.path.dirname(SOCKET), exist_ok=True)
    prefix = daemon_prefix or [sys.executable, "-m", "darwind.cli"]
    log = open(os.path.join(out, f"daemon{tag}.log"), "w")
    spinner = start_spinner(out)
    try:
        daemon = subprocess.Popen([*prefix, "run", "--port", PORT, "--camera", camera,
                                   "--socket", SOCKET, "--record", record], stderr=log)
    except OSError:
        spinner.kill()
        raise
    try:
        _wait_for(lambda: os.path.exists(SOCKET) or daemon.poll() is not None, 120,
                  "the command socket")
        if daemon.poll() is not None:
            raise RuntimeError(f"atom guest: the daemon exited early ({daemon.returncode}); "
                               f"see {log.name}")
        control = Client(SOCKET, timeout=10.0).connect()
        _wait_for(lambda: control.call("status", {}).get("ready"), 120, "standing up")
        control.call("mode.set", {"mode": "ball_follow"})
        polling = Client(SOCKET, timeout=10.0).connect()
        poller = Sampler(STATUS_HZ, lambda: polling.call("status", {}))
        subscriber = Subscriber(Client(SOCKET, timeout=10.0).connect())
        poller.start()
        subscriber.start()
        time.sleep(SETTLE_S)

        vision = _vision_pid(daemon.pid)
        t0 = time.monotonic()
        before = control.call("status", {})
        poller.recording = True
        got0 = subscriber.received
        threads0, vision0, idle0, host0 = (_threads_ns(daemon.pid), _threads_ns(vision),
                                           _threads_ns(spinner.pid), _host_seconds())
        ticks0 = _user_system_ticks(daemon.pid)
        time.sleep(seconds)
        ticks1 = _user_system_ticks(daemon.pid)
        host1, idle1, vision1, threads1 = (_host_seconds(), _threads_ns(spinner.pid),
                                           _threads_ns(vision), _threads_ns(daemon.pid))
        after = control.call("status", {})
        poller.recording = False
        got1 = subscriber.received
        wall = time.monotonic() - t0
        rss = (_peak_rss_mb(daemon.pid), _peak_rss_mb(vision))
        poller.stopping.set()
        subscriber.stopping.set()
        control.close()
        daemon.send_signal(signal.SIGTERM)
        exit_code = daemon.wait(timeout=60)
    finally:
        for process in (daemon, spinner):
            if process.poll() is None:
                process.kill()
                process.wait()
        log.close()
    records = load(record)
    records = records[(records["cycle"] > before["cycles"]) & (records["cycle"] <= after["cycles"])]
    return Walk(
        seconds=seconds, camera=camera, records=records, before=before, after=after, wall_s=wall,
        host_s=host1 - host0,
        threads_ns={t: threads1[t] - threads0[t] for t in threads0 if t in threads1},
        loop_user_system=(ticks1[0] - ticks0[0], ticks1[1] - ticks0[1]),
        vision_ns=sum(vision1.values()) - sum(vision0.values()),
        idle_fraction=(sum(idle1.values()) - sum(idle0.values())) / (wall * 1e9),
        answers_s=list(poller.durations), poller_errors=poller.errors[:3],
        notifications=got1 - got0, subscriber_errors=subscriber.errors[:3], rss_mb=rss,
        exit_code=exit_code)


def _pct(values: np.ndarray, q: float) -> float:
    return round(float(np.percentile(values, q)), 3) if len(values) else float("nan")


def figures(w: Walk, shift: int) -> Iterator[dict]:
    """The walk's figures (one dict each), instruction counts at 2^shift ns per instruction."""
    r = w.records
    cycles = int(w.after["cycles"] - w.before["cycles"])
    lateness = r["lateness_us"].astype(float) / 1e3
    cpu = r["cpu_us"].astype(float) / 1e3
    margin = r["margin_us"].astype(float) / 1e3
    wait = PERIOD_MS - margin - cpu - lateness
    ns = 2.0 ** shift
    common = {"seconds": w.seconds, "cycles": cycles, "mode": w.after["mode"],
              "walking": bool(r["walking"].all()), "camera": w.camera}

    def fig(name: str, value: Any, unit: str, **extra: Any) -> dict:
        return {"figure": name, "value": value, "unit": unit, **extra, **common}

    yield fig("loop_cpu_ms_p50", _pct(cpu, 50), "ms")
    yield fig("loop_cpu_ms_p99", _pct(cpu, 99), "ms")
    yield fig("loop_instructions_per_cycle_p50", int(np.percentile(cpu, 50) * 1e6 / ns),
              "instructions", what="the loop thread's CPU time in a cycle (kernel time "
              "included), from the bulk read to the telemetry record")
    yield fig("loop_instructions_per_cycle_p99", int(np.percentile(cpu, 99) * 1e6 / ns),
              "instructions")
    yield fig("loop_lateness_ms_p50", _pct(lateness, 50), "ms")
    yield fig("loop_lateness_ms_p99", _pct(lateness, 99), "ms")
    yield fig("loop_lateness_ms_max", round(float(lateness.max()), 3), "ms")
    yield fig("loop_overruns", int(w.after["overruns"] - w.before["overruns"]), "cycles")
    yield fig("loop_margin_ms_p50", _pct(margin, 50), "ms",
              what="from the end of the cycle's work to the next deadline (telemetry margin_us)")
    yield fig("loop_margin_ms_p1", _pct(margin, 1), "ms")
    yield fig("loop_margin_ms_min", round(float(margin.min()), 3), "ms")
    yield fig("loop_wait_ms_p50", _pct(wait, 50), "ms", what="a cycle's time neither on the CPU "
              "nor late: the wire and USB, the interpreter lock, preemption")
    yield fig("loop_wait_ms_p99", _pct(wait, 99), "ms")
    frames = w.after["vision_frames"] - w.before["vision_frames"]
    yield fig("vision_fps", round(frames / w.wall_s, 2), "1/s", frames=int(frames))
    window_ns = w.wall_s * 1e9
    yield fig("vision_cpu_pct", round(100.0 * w.vision_ns / window_ns, 1), "%",
              what="the vision process, the test camera's rendering included")
    tids = sorted(w.threads_ns)
    names = DAEMON_THREADS if len(tids) == len(DAEMON_THREADS) else [f"thread {t}" for t in tids]
    for name, tid in zip(names, tids):
        yield fig("daemon_thread_cpu_pct", round(100.0 * w.threads_ns[tid] / window_ns, 1), "%",
                  thread=name)
    user, system = w.loop_user_system
    yield fig("loop_thread_system_share", round(system / max(user + system, 1), 2), "",
              ticks=user + system, what="the kernel's share of the loop thread's CPU time "
              "(system calls, the tty and USB drivers), tick-sampled: a rough share")
    yield fig("cpu_idle_pct", round(100.0 * w.idle_fraction, 1), "%",
              what="the guest CPU nothing of the robot's wanted (taken by the idle-priority "
              "spinner that keeps the guest's clock on its instructions)")
    answers = np.array(w.answers_s) * 1e3
    yield fig("socket_status_ms_p50", _pct(answers, 50), "ms", requests=len(answers),
              errors=w.poller_errors)
    yield fig("socket_status_ms_p99", _pct(answers, 99), "ms")
    yield fig("socket_status_ms_max", round(float(answers.max()), 3) if len(answers) else None,
              "ms")
    yield fig("telemetry_notifications_per_s", round(w.notifications / w.wall_s, 1), "1/s",
              asked=TELEMETRY_HZ, errors=w.subscriber_errors)
    yield fig("guest_speed", round(w.seconds / w.host_s, 3) if w.host_s > 0 else None,
              "guest s per host s", host_seconds=w.host_s, resolution_s=1,
              what="how fast guest time ran against the host's during the window")
    yield fig("daemon_rss_peak_mb", w.rss_mb[0], "MB")
    yield fig("vision_rss_peak_mb", w.rss_mb[1], "MB")
    yield {"figure": "daemon_exit_code", "value": w.exit_code, "unit": "", "after": "SIGTERM"}


def profile_figures(out: str, seconds: float, camera: str, shift: int) -> Iterator[dict]:
    """A walk under darwind.bench.atom_profile: instructions per cycle of each step, and where
    the loop thread's Python time goes (cProfile, a second walk)."""
    import json

    from darwind.bench.atom_profile import summarise
    samples = os.path.join(out, "profile.json")
    w = walk(out, seconds, camera, [sys.executable, "-m", "darwind.bench.atom_profile",
                                    "--out", samples, "--"], tag="-profile")
    with open(samples) as f:
        summary = summarise(json.load(f), w.before["cycles"], w.after["cycles"], 2.0 ** shift)
    for part, values in summary.items():
        yield {"figure": "profile_instructions_per_cycle", "part": part, **values,
               "value": values.get("mean"), "unit": "instructions", "seconds": seconds}
    walk(out, seconds, camera, [sys.executable, "-m", "darwind.bench.atom_profile", "--cprofile",
                                "--out", os.path.join(out, "cprofile.txt"), "--"], tag="-cprofile")
    yield {"figure": "profile_cprofile", "value": "cprofile.txt", "unit": "",
           "what": "the loop thread's functions by own time, in the kept guest files"}
