"""End to end (issue 4 item 8): `darwind sim-bus` in one process, `darwind run --port <its pty>`
in another, a walk started over the command socket, a few seconds of it, SIGTERM; then the
record file says whether the legs followed the CPG, the loop kept time, and the daemon exited
cleanly.

"Followed" is judged against the simulated servo's own model (darwind.sim.devices.MX28Servo):
each cycle the daemon reads where a servo is and then writes its new goal; until the next read
the servo approaches that goal exponentially at RATE_AT_P32 * P / 32 per second. So from one
record to the next the measured position must be what that model predicts from the last
measurement and the goal written in between, over the time between the two reads, up to the
part of the interval the previous goal still acted (the bulk read's wire time), rounding to
whole counts, and how late sim-bus (not a real-time process) may serve a request.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import subprocess
import sys
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from daemon_helpers import DT, LEG_IDS, MODE, daemon_process, walking

from darwind.config import load_config
from darwind.cpg import Cpg
from darwind.cpg.params import load_preset
from darwind.robot.calibration import load_calibration
from darwind.sim.devices import RATE_AT_P32
from protocol.tables.mx28 import DEG_PER_COUNT

pytestmark = pytest.mark.e2e

WALK_S = 4.0
# Overruns allowed, as a share of the cycles: `darwind bench loop` holds the loop to 0; here
# the daemon shares two cores with `darwind sim-bus` (no real-time priority: when it is late to
# answer, the daemon's cycle is late too), the test and whatever else the machine runs.
OVERRUN_SHARE = 0.02
# Goals take effect after the BULK_READ that precedes them: 23 replies, 363 bytes a cycle at
# 10 us a byte. For that part of the interval the servo still heads for the previous goal.
READ_WIRE_S = 0.0036
# The simulated servo moves by sim-bus's clock, when it serves a request; the record has the
# daemon's times. sim-bus is an ordinary process and may serve a request a few ms late.
SIM_JITTER_S = 0.005
SIM_PRIORITY = load_config().loop.realtime_priority - 10


def _real_time_when_permitted() -> None:
    """In the sim-bus child before exec: SCHED_FIFO below the daemon's priority, if this user may
    (the robot's devices answer on time whatever the host runs; an ordinary process on a busy
    machine does not). Where it may not, the test's tolerances still hold, just with less
    margin."""
    with contextlib.suppress(OSError):
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(SIM_PRIORITY))


@contextlib.contextmanager
def sim_bus(*options: str) -> Iterator[str]:
    """`darwind sim-bus` as a process: the pty path; SIGTERM and exit 0 checked afterwards."""
    proc = subprocess.Popen([sys.executable, "-m", "darwind.cli", "sim-bus", *options],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_real_time_when_permitted)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 20.0)
        assert ready, "sim-bus printed no path"
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), path
        yield path
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise
        stderr = proc.stderr.read()
        proc.stdout.close()
        proc.stderr.close()
    assert code == 0 and "Traceback" not in stderr, stderr


def test_the_daemon_walks_the_simulated_robot_over_a_pty_and_stops_cleanly(
        tmp_path: Path) -> None:
    with sim_bus() as pty, daemon_process(tmp_path, "--port", pty) as daemon:
        client = daemon.client()
        daemon.wait_ready(client)
        walking(client, daemon, seconds=WALK_S)
        client.close()
        signalled = int(daemon.records()["cycle"][-1])   # every cycle on file ran before it
        code = daemon.stop(signal.SIGTERM)
    assert code == 0, daemon.tail()
    records = daemon.final_records()
    assert records["mode"][-1] == MODE["safe"] and not records["walking"][-1]
    # the steady walk: after the 2 s amplitude ramp, until SIGTERM started the ramp down
    walk = records[(records["mode"] == MODE["walk"]) & (records["cycle"] <= signalled)]
    steady = walk[(walk["t"] - walk["t"][0] > 2.0)]
    assert len(steady) * DT > WALK_S - 2.5, f"only {len(steady) * DT:.1f} s of steady walking"
    assert np.all(np.diff(steady["cycle"]) == 1), "cycles missing from the record"

    _legs_follow_the_servo_model(walk)
    _phases_advance_at_omega(records, steady)
    _feet_take_turns(steady)
    overruns = int(records["overruns"][-1])
    assert overruns <= OVERRUN_SHARE * len(records), f"{overruns} overruns in {len(records)} cycles"
    lateness = np.percentile(records["lateness_us"], 99)
    print(f"e2e: {len(records)} cycles, {overruns} overruns, lateness p99 {lateness:.0f} us")


def _legs_follow_the_servo_model(walk: np.ndarray) -> None:
    """Each measured leg position is the servo model's response to the goal written before it,
    over the time between the two reads (each cycle's wake-up: deadline + lateness)."""
    k = RATE_AT_P32 * load_config().startup.p_gain / 32.0
    legs = [i - 1 for i in LEG_IDS]
    measured = walk["measured"][:, legs].astype(float)
    target = walk["target"][:, legs].astype(float)
    read = walk["t"] + walk["lateness_us"] * 1e-6
    interval = np.diff(read)[:, None]
    error = measured[:-1] - target[:-1]
    slow = target[:-1] + error * np.exp(-k * np.maximum(interval - SIM_JITTER_S, 0.0))
    fast = target[:-1] + error * np.exp(-k * (interval + SIM_JITTER_S))
    low, high = np.minimum(slow, fast), np.maximum(slow, fast)
    # the previous goal acted for READ_WIRE_S of the interval: at most that part of the step
    # between the two goals; plus a count of rounding on each side
    step = np.abs(np.diff(target, axis=0, prepend=target[:1]))[:-1]
    slack = step * (1 - math.exp(-k * READ_WIRE_S)) + 2 * DEG_PER_COUNT
    miss = np.maximum(low - measured[1:], measured[1:] - high) - slack
    stale = ((walk["stale"][:, None] >> np.array(legs)) & 1).astype(bool)
    heard = ~(stale[:-1] | stale[1:])           # a stale position is a held one, not a reading
    assert heard.mean() > 0.9, f"only {heard.mean():.1%} of the leg readings were heard"
    miss = miss[heard]
    assert (miss > 0).mean() < 0.01 and miss.max() < 1.0, (
        f"{(miss > 0).mean():.2%} of leg samples outside the servo model's band; worst by "
        f"{miss.max():.2f} deg")
    # and so the legs track the CPG's targets within the servo's lag behind the fastest target:
    # speed / k, plus the cycle between a goal's write and the read that shows it
    speed = np.abs(np.diff(target, axis=0)).max(axis=0) / DT
    lag = np.abs(measured[1:] - target[:-1])
    lag = np.where(heard, lag, 0.0).max(axis=0)
    bound = speed * (1 / k + DT + SIM_JITTER_S) + 2 * DEG_PER_COUNT
    assert np.all(lag <= bound), (lag, bound)
    assert np.max(np.ptp(target, axis=0)) > 20.0, "the legs hardly moved: not walking"
    print(f"servo model: {heard.mean():.1%} of leg readings heard, {(miss > 0).mean():.2%} of "
          f"them outside the band (worst by {max(miss.max(), 0.0):.2f} deg); largest lag "
          f"{lag.max():.1f} deg")


def _phases_advance_at_omega(records: np.ndarray, steady: np.ndarray) -> None:
    """Both oscillators run at the preset's omega: outside phase regulation each cycle adds
    (omega + k sin(phi_o - phi_i + pi)) dt to a leg's phase (DESIGN.md's rhythm equation, as the
    CPG integrates it), a delay divides that by 1 + tau_del. Which mechanism acts follows from
    the recorded foot loads by the paper's rules: a loaded foot early in swing-to-stance
    (0 <= phi < pi/2) advances, loaded at the lift-off point (|phi + pi/2| < w_b_del) delays;
    an unloaded one before lift-off (phi < -pi/2) advances, at the touchdown point
    (|phi - pi/2| < w_a_del) delays."""
    cpg = Cpg(load_preset(load_config().gait.preset))
    omega, k, tau_del = (float(cpg.get(n)) for n in ("omega", "k", "tau_del"))
    w_a, w_b = float(cpg.get("w_a_del")), float(cpg.get("w_b_del"))
    on, off = _contact_levels()
    loaded = [True, True]                     # the CPG's contact state, replayed from the loads
    free = held = advanced = 0
    worst = 0.0
    first_steady, last_steady = int(steady["cycle"][0]), int(steady["cycle"][-1])
    for n in range(1, len(records)):
        for foot in (0, 1):
            load = float(records["load"][n, foot])
            loaded[foot] = True if load > on[foot] else False if load < off[foot] else loaded[foot]
        if not first_steady < records["cycle"][n] <= last_steady:
            continue
        before, after = records["phase"][n - 1].astype(float), records["phase"][n].astype(float)
        for leg in (0, 1):
            phi, other = before[leg], before[1 - leg]
            rate = omega + k * math.sin(other - phi + math.pi)
            if loaded[leg]:
                mechanism = "adv" if 0 <= phi < math.pi / 2 else \
                    "del" if abs(phi + math.pi / 2) < w_b else None
            else:
                mechanism = "adv" if phi < -math.pi / 2 else \
                    "del" if abs(phi - math.pi / 2) < w_a else None
            if mechanism == "adv":
                advanced += 1
                continue
            expected = rate * DT / (1 + tau_del if mechanism == "del" else 1)
            step = math.remainder(after[leg] - phi, 2 * math.pi)
            worst = max(worst, abs(step - expected))
            free, held = free + (mechanism is None), held + (mechanism == "del")
    assert worst < 1e-4, f"a phase step missed the rhythm equation by {worst:.2e} rad"
    assert free >= (free + held + advanced) / 3, ("regulation left the phases too few free "
                                                  "steps to judge omega", free, held, advanced)
    cadence = np.polyfit(steady["t"], np.unwrap(steady["phase"][:, 0].astype(float)), 1)[0]
    print(f"phases: {free} free steps at omega = {omega:g} rad/s, {held} delayed, {advanced} "
          f"advanced; mean phase rate {cadence:.2f} rad/s")


def _contact_levels() -> tuple[list[float], list[float]]:
    """Per foot (left, right): the load above which the CPG counts it loaded, below which lifted
    (the calibration's threshold plus and minus half the hysteresis)."""
    fsr = load_calibration().fsr
    half = fsr.load_hysteresis_n / 2
    centre = (fsr.left.load_threshold_n, fsr.right.load_threshold_n)
    return [c + half for c in centre], [c - half for c in centre]


def _feet_take_turns(steady: np.ndarray) -> None:
    """Each foot is unloaded once a step cycle while the other carries the robot."""
    on, off = _contact_levels()
    load = steady["load"].astype(float)
    omega = float(load_preset(load_config().gait.preset)["omega"])
    cycles = (steady["t"][-1] - steady["t"][0]) * omega / (2 * math.pi)
    lifts = []
    for foot in (0, 1):
        unloaded = load[:, foot] < off[foot]
        starts = np.flatnonzero(np.diff(unloaded.astype(int)) == 1) + 1
        assert abs(len(starts) - cycles) <= 1.5, (foot, len(starts), cycles)
        other = load[unloaded, 1 - foot]
        assert np.all(other > on[1 - foot]), "both feet unloaded at once"
        assert np.any(load[:, foot] > on[foot] * 2), "a foot never carried the robot"
        lifts += [(int(s), foot) for s in starts]
    order = [foot for _, foot in sorted(lifts)]
    assert all(a != b for a, b in zip(order, order[1:])), f"lift-offs out of turn: {order}"
