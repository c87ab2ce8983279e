"""Make the committed captures by driving the simulated robot through a CapturingPort.

    python tests/captures/make_captures.py [OUTDIR]      (default: this file's directory)

The traffic is the daemon's own: start-up is darwind.startup.bring_up and the cycles use
darwind.robot.body.BodyIO's SYNC_WRITE and BULK_READ, all on darwind.bus.Bus, so a replay of
these files is a byte-for-byte check of what the daemon sends. Reproducible: the simulator has a
fixed seed, devices that boot at once (boot_ms=0) and the ``instant`` timing, and runs on a
ManualClock that also stamps the records; the clock moves only by the wire time of the bytes
written and read (10 µs a byte at 1 Mbps) and by the 8 ms cycle period. Running it again gives
byte-identical files (tests/bus/test_replay_captures.py checks that). Waits (bring_up's boot
wait, a reply that never came) take real time but no recorded time. One robot is driven through
all three captures in turn, so each starts where the previous one left it:

startup.dxlcap — `startup()`: bring_up with the default calibration, in its order: READ the
    CM-730's DXL power (24) and switch it on; PING 1..20, 111, 112, 200; READ model number and
    firmware (address 0, 3 bytes) from each; READ Return Delay Time and Status Return Level of
    each, writing 0 where the delay is not 0 (and 2 where the level is not); SYNC_WRITE the
    gains (26..28: D I P, P 8 on the arms and 32 elsewhere) and Moving Speed 0 with Torque
    Limit 1023 (32..35) to the 20 servo IDs, and READ 26..35 back from each; one BULK_READ
    (BodyIO's: the CM-730 block, every servo's position, both feet).

walk-cycles.dxlcap — `walk()`: torque on (a SYNC_WRITE of 24 = 1 to the servo IDs, as the
    loop does: never a broadcast, which would also hit the CM-730's DXL power), then
    WALK_CYCLES cycles of BodyIO's SYNC_WRITE of 20 goal positions (a stepping-in-place pattern:
    knees flexing in anti-phase, hips and ankles keeping the feet flat, a lateral sway) and its
    BULK_READ: the CM-730 30..50 first (it always leads the chain), then present position of
    1..20, then FSR 112 and 111 26..35.

walk-faults.dxlcap — FAULT_CYCLES more cycles while servo 7 drops every 3rd reply (the devices
    after it in the chain stall: no answer that cycle, and the Bus moves 7 to the end of the
    chain; the CM-730, listed first, answers every cycle) and the left FSR (112) has a byte of
    every 2nd reply corrupted.

Replaying a capture means calling the same function on a Bus over a ReplayPort with
``tick=None``.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any, Callable

from darwind.bus import Bus, Fault
from darwind.bus.capture import CaptureWriter, CapturingPort
from darwind.bus.port import open_port
from darwind.robot.body import BodyIO
from darwind.startup import Device, bring_up
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS
from darwind.sim.config import Rate
from darwind.sim.robot import ManualClock
from protocol.tables import fsr

HERE = Path(__file__).resolve().parent
SIM_URL = "dxlsim://?seed=2014&boot_ms=0&timing=instant"
BAUD = 1_000_000
BYTE_S = 10 / BAUD
PERIOD_S = 0.008
WALK_CYCLES = 80
FAULT_CYCLES = 12
STEP_PERIOD_S = 0.64          # one left-right stepping cycle over the 80 walking cycles
CAPTURES = ("startup.dxlcap", "walk-cycles.dxlcap", "walk-faults.dxlcap")


def body() -> BodyIO:
    """The daemon's body I/O with the default calibration: all 20 servos and both feet."""
    return BodyIO(load_calibration(), JOINTS, feet=True)


def startup(bus: Bus) -> tuple[dict[int, Device], list[float]]:
    """The daemon's start-up, short of moving (startup.dxlcap)."""
    return bring_up(bus, body(), boot_wait_s=0.0)


def pose(cycle: int) -> list[float]:
    """Joint-space targets (degrees, JOINTS order) at a walking cycle: stepping in place."""
    angles = dict.fromkeys((j.name for j in JOINTS), 0.0)
    phase = 2 * math.pi * cycle * PERIOD_S / STEP_PERIOD_S
    for side, shift in (("r", 0.0), ("l", math.pi)):
        lift = max(0.0, math.sin(phase + shift))
        sway = 5.0 * math.cos(phase + shift)
        angles[f"{side}_hip_pitch"] = -25.0 - 10.0 * lift
        angles[f"{side}_knee"] = 40.0 + 20.0 * lift
        angles[f"{side}_ankle_pitch"] = 20.0 + 10.0 * lift
        angles[f"{side}_hip_roll"] = -1.5 + sway
        angles[f"{side}_ankle_roll"] = 1.5 - sway
    return [angles[j.name] for j in JOINTS]


def walk(bus: Bus, cycles: int, *, torque_on: bool = True,
         tick: Callable[[int], None] | None = None) -> list[dict[int, Fault]]:
    """Walking cycles: BodyIO's SYNC_WRITE of goal positions, then its BULK_READ.

    Returns each cycle's devices without data and why (BulkResult.faults()).
    """
    io = body()
    if torque_on:
        bus.send(io.torque_frame(True))
    faults = []
    for cycle in range(cycles):
        if tick is not None:
            tick(cycle)
        goals, _ = io.encode(pose(cycle))
        bus.send(goals)
        faults.append(bus.bulk_read(io.request).faults())
    return faults


class WireClock:
    """A port wrapper that moves a ManualClock by the wire time of every byte through it."""

    __slots__ = ("port", "clock")

    def __init__(self, port: Any, clock: ManualClock) -> None:
        object.__setattr__(self, "port", port)
        object.__setattr__(self, "clock", clock)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.port, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self.port, name, value)

    def write(self, data: bytes) -> int:
        """Write, after the bytes' time on the wire."""
        self.clock.advance(len(data) * BYTE_S)
        return self.port.write(data)

    def read(self, size: int = 1) -> bytes:
        """Read, then account for the time the bytes took to arrive."""
        data = self.port.read(size)
        self.clock.advance(len(data) * BYTE_S)
        return data


def make(outdir: Path) -> list[Path]:
    """Write the three captures into `outdir`; return their paths."""
    clock = ManualClock()
    sim = open_port(SIM_URL, BAUD, clock=clock, timeout=0.01)
    port = WireClock(sim, clock)

    def ns() -> int:
        return round(clock() * 1e9)

    def record(name: str, what: str, drive: Callable[[Bus], object]) -> Path:
        path = outdir / name
        meta = {"baud": str(BAUD), "source": SIM_URL, "tool": "tests/captures/make_captures.py",
                "content": what}
        with CaptureWriter(path, meta=meta, clock=ns) as writer:
            drive(Bus(CapturingPort(port, writer)))
        return path

    def ticker() -> Callable[[int], None]:
        start = clock()
        return lambda cycle: clock.advance(max(0.0, start + cycle * PERIOD_S - clock()))

    paths = [record(CAPTURES[0], "the daemon's start-up (bring_up)", startup)]
    paths.append(record(CAPTURES[1], f"torque on, {WALK_CYCLES} walking cycles",
                        lambda bus: walk(bus, WALK_CYCLES, tick=ticker())))
    sim.robot.faults.drop[7] = Rate(every=3)
    sim.robot.faults.corrupt[fsr.LEFT_ID] = Rate(every=2)
    paths.append(record(CAPTURES[2], f"{FAULT_CYCLES} walking cycles, servo 7 drops every "
                        "3rd reply, FSR 112 corrupts every 2nd",
                        lambda bus: walk(bus, FAULT_CYCLES, torque_on=False, tick=ticker())))
    sim.close()
    return paths


if __name__ == "__main__":
    target = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    os.makedirs(target, exist_ok=True)
    for written in make(target):
        print(f"{written}: {written.stat().st_size} bytes")
