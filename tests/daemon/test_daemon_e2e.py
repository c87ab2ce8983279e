"""End to end, as on the robot: `darwind sim-bus` in one process, `darwind run --port <its pty>`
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

import math
import signal
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import DT, LEG_IDS, MODE, fast, walking

from darwind.config import load_config
from darwind.cpg import Cpg
from darwind.cpg.params import load_preset
from darwind.robot.calibration import load_calibration
from darwind.sim.devices import RATE_AT_P32
from darwind.testing import simulated_robot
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
# The link delays both ends of that: the CM-730's reply comes before the servos' (0.36 ms), each
# device adds its turnaround (22 us), and the FTDI latency timer (1 ms) holds the replies, so
# the goals go out later in the cycle.
LINK_S = 0.002


def _walk_over_a_pty(directory: Path) -> tuple[np.ndarray, int]:
    """Stand, walk WALK_S, SIGTERM (exit 0 checked): the whole record, and the last cycle on
    file before the signal."""
    with simulated_robot(directory, config=fast(), realtime=True) as daemon:
        client = daemon.client()
        walking(client, daemon, seconds=WALK_S)
        client.close()
        signalled = int(daemon.records()["cycle"][-1])   # every cycle on file ran before it
        code = daemon.stop(signal.SIGTERM)
    assert code == 0, daemon.tail()
    return daemon.final_records(), signalled


def _steady(records: np.ndarray, signalled: int) -> tuple[np.ndarray, np.ndarray]:
    """The walk, and its steady part: after the 2 s amplitude ramp, until SIGTERM started the
    ramp down."""
    walk = records[(records["mode"] == MODE["walk"]) & (records["cycle"] <= signalled)]
    return walk, walk[(walk["t"] - walk["t"][0] > 2.0)]


def test_the_daemon_walks_the_simulated_robot_over_a_pty_and_stops_cleanly(
        tmp_path: Path) -> None:
    records, signalled = _walk_over_a_pty(tmp_path)
    assert records["mode"][-1] == MODE["safe"] and not records["walking"][-1]
    walk, steady = _steady(records, signalled)
    assert len(steady) * DT > WALK_S - 2.5, f"only {len(steady) * DT:.1f} s of steady walking"
    # no record lost: a cycle number jumps only where the ticker dropped deadlines, which it
    # counts as an overrun (that none is dropped is the perf test's claim)
    jumps = np.flatnonzero(np.diff(steady["cycle"].astype(np.int64)) != 1)
    assert np.all(np.diff(steady["cycle"].astype(np.int64)) >= 1), "cycles out of order"
    assert np.all(np.diff(steady["overruns"].astype(np.int64))[jumps] >= 1), \
        "cycles missing from the record"

    _legs_follow_the_servo_model(walk)
    _phases_advance_at_omega(records, steady)
    _feet_take_turns(steady)
    overruns = int(records["overruns"][-1])
    lateness = np.percentile(records["lateness_us"], 99)
    print(f"e2e: {len(records)} cycles, {overruns} overruns, lateness p99 {lateness:.0f} us")


@pytest.mark.perf
def test_the_loop_keeps_its_time_walking_over_a_pty(tmp_path: Path) -> None:
    records, signalled = _walk_over_a_pty(tmp_path)
    _, steady = _steady(records, signalled)
    assert np.all(np.diff(steady["cycle"]) == 1), "deadlines dropped in the steady walk"
    overruns = int(records["overruns"][-1])
    assert overruns <= OVERRUN_SHARE * len(records), f"{overruns} overruns in {len(records)} cycles"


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
    bound = speed * (1 / k + DT + SIM_JITTER_S + LINK_S) + 2 * DEG_PER_COUNT
    assert np.all(lag <= bound), (lag, bound)
    assert np.max(np.ptp(target, axis=0)) > 20.0, "the legs hardly moved: not walking"
    print(f"servo model: {heard.mean():.1%} of leg readings heard, {(miss > 0).mean():.2%} of "
          f"them outside the band (worst by {max(miss.max(), 0.0):.2f} deg); largest lag "
          f"{lag.max():.1f} deg")


def _phases_advance_at_omega(records: np.ndarray, steady: np.ndarray) -> None:
    """Both oscillators run at the preset's omega: outside phase regulation each cycle adds
    (omega + k sin(phi_o - phi_i + pi)) dt to a leg's phase (docs/cpg.md's rhythm equation, as the
    CPG integrates it), a delay divides that by 1 + tau_del. Which mechanism acts follows from
    the recorded foot loads by the paper's rules, with the CPG's contact test (darwind.cpg.core):
    a foot loaded again after it was lifted, early in swing-to-stance (0 <= phi < pi/2),
    advances; one still bearing the body at the lift-off point (|phi + pi/2| < w_b_del) delays;
    an unloaded one before lift-off (phi < -pi/2) advances, at the touchdown point
    (|phi - pi/2| < w_a_del) delays. Loaded and bearing are shares of both feet's load, with
    hysteresis, over each foot's absolute floor."""
    cpg = Cpg(load_preset(load_config().gait.preset))
    omega, k, tau_del = (float(cpg.get(n)) for n in ("omega", "k", "tau_del"))
    w_a, w_b = float(cpg.get("w_a_del")), float(cpg.get("w_b_del"))
    on, off = _contact_levels()
    d_on, d_off, b_on, b_off = (float(cpg.get(n)) for n in (
        "load_share_on", "load_share_off", "bearing_share_on", "bearing_share_off"))
    loaded, bearing = [True, True], [True, True]  # the CPG's contact state, replayed
    last, lifted = [0.0, 0.0], [False, False]  # lifted: unloaded since it last entered stance
    free = held = advanced = 0
    worst = 0.0
    first_steady, last_steady = int(steady["cycle"][0]), int(steady["cycle"][-1])
    for n in range(1, len(records)):
        loads = [float(records["load"][n, foot]) for foot in (0, 1)]
        last = [x if x == x else y for x, y in zip(loads, last)]
        total = sum(last)
        for foot, load in enumerate(loads):
            share = load / total if total > 0 else (1.0 if load > on[foot] else 0.0)
            if load < off[foot]:
                loaded[foot] = bearing[foot] = False
            elif load == load:
                up = load > on[foot]            # above the floor a share may switch on
                loaded[foot] = (up and share > d_on) or (loaded[foot] and share >= d_off)
                bearing[foot] = (up and share > b_on) or (bearing[foot] and share >= b_off)
        before, after = records["phase"][n - 1].astype(float), records["phase"][n].astype(float)
        touchdown = [loaded[leg] and lifted[leg] for leg in (0, 1)]
        for leg in (0, 1):
            if not loaded[leg]:
                lifted[leg] = True
            elif before[leg] < math.pi / 2 <= after[leg]:
                lifted[leg] = False
        if not first_steady < records["cycle"][n] <= last_steady:
            continue
        for leg in (0, 1):
            phi, other = before[leg], before[1 - leg]
            rate = omega + k * math.sin(other - phi + math.pi)
            if phi >= 0:
                mechanism = ("adv" if phi < math.pi / 2 and touchdown[leg] else None) \
                    if loaded[leg] else \
                    "del" if abs(phi - math.pi / 2) < w_a else None
            elif phi < -math.pi / 2 and not loaded[leg]:
                mechanism = "adv"
            else:
                mechanism = "del" if bearing[leg] and abs(phi + math.pi / 2) < w_b else None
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
