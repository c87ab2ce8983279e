"""Telemetry packing on its own: each of a cycle's facts lands in its field of the record."""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import pytest

from darwind.loop.record import NO_MOTION, RecordWriter, pad20
from darwind.telemetry.ring import TelemetryRing

FOOT = SimpleNamespace(cells_n=(1.0, 2.0, 3.0, 4.0), total_n=10.0, cop_x_mm=5.0, cop_y_mm=None)
IMU = SimpleNamespace(gyro_x_dps=1.0, gyro_y_dps=2.0, gyro_z_dps=3.0, accel_x_g=0.1,
                      accel_y_g=0.2, accel_z_g=-1.0, battery_v=12.1)
GAIT = SimpleNamespace(walking=True, stopped=False, phases=(0.5, -0.5),
                       walk_command=lambda: (8.0, 2.0, 0.0))
BUTTONS = SimpleNamespace(held=2, last=3, count=7)
LEDS = SimpleNamespace(panel=1, head=0, eye=31744)


def frame(ids: tuple[int, ...]) -> SimpleNamespace:
    return SimpleNamespace(measured=[float(i) for i in ids], stale_mask=0b100,
                           feet=(None, FOOT), cm730=IMU)


def write(writer: RecordWriter, ids: tuple[int, ...], ticker: object = None) -> None:
    writer.write(frame(ids), ticker, 4, GAIT, True, [i + 0.5 for i in ids], ids, True, 0b11,
                 0b1, 1, 250e-6, [10.0, -5.0], (2, 3), BUTTONS, LEDS, time.thread_time())


def test_every_fact_of_the_cycle_lands_in_its_field() -> None:
    ring = TelemetryRing(8)
    writer = RecordWriter(ring, 0.008)
    ids = tuple(range(1, 21))
    write(writer, ids)
    r = ring.latest()
    assert r is not None
    assert r["t"] == 0.0 and r["cycle"] == 0, "no ticker (a cycle outside run): no time"
    assert (r["mode"], r["walking"], r["engine"], r["faults"], r["events"]) == (4, 1, 1, 3, 1)
    assert list(r["phase"]) == [0.5, -0.5] and r["target"][0] == 1.5 and r["measured"][19] == 20
    assert (r["compass"], r["turn"], r["lateral"]) == (8.0, 2.0, 0.0)
    assert r["feet"] == 3, "boards read, phase regulation on"
    assert list(r["fsr"]) == [0, 0, 0, 0, 1, 2, 3, 4] and list(r["load"]) == [0.0, 10.0]
    assert math.isnan(r["cop"][0]) and r["cop"][2] == 5.0 and math.isnan(r["cop"][3])
    assert r["voltage"] == pytest.approx(12.1) and r["gyro"][2] == 3.0
    assert r["gait_us"] == pytest.approx(250.0) and list(r["head"]) == [10.0, -5.0]
    assert (r["motion"], r["motion_pose"]) == (2, 3) and NO_MOTION == (0, 0)
    assert (r["buttons"], r["button_event"], r["button_events"]) == (2, 3, 7)
    assert list(r["leds"]) == [1, 0, 31744] and r["cpu_us"] >= 0.0


def test_the_ticker_gives_time_cycle_lateness_and_margin() -> None:
    ring = TelemetryRing(8)
    writer = RecordWriter(ring, 0.008)
    now = time.monotonic()
    ticker = SimpleNamespace(start=now - 1.0, deadline=now, cycle=125, lateness=20e-6,
                             overruns=2)
    write(writer, tuple(range(1, 21)), ticker)
    r = ring.latest()
    assert r["t"] == pytest.approx(1.0) and r["cycle"] == 125 and r["overruns"] == 2
    assert r["lateness_us"] == pytest.approx(20.0)
    assert 0.0 < r["margin_us"] <= 8000.0


def test_a_body_with_fewer_joints_leaves_the_others_nan() -> None:
    values = pad20([1.0, 2.0], (3, 19))
    assert values[2] == 1.0 and values[18] == 2.0 and sum(math.isnan(v) for v in values) == 18
    full = [0.0] * 20
    assert pad20(full, tuple(range(1, 21))) is full, "all 20: no copy made each cycle"
