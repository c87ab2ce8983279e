"""`darwind bench bus` runs, compares with dynamixel-sdk on one port, and counts bytes right."""

import argparse

import pytest

from darwind.bench import bus as bench


def figures(**overrides) -> dict[str, dict]:
    args = argparse.Namespace(repeat=200, warmup=20, no_sdk=False, **overrides)
    return {f["figure"]: f for f in bench.run(args)}


def test_every_figure_is_reported_and_the_wire_count_is_the_minimum():
    pytest.importorskip("dynamixel_sdk")  # the [test] extra; the robot's Debian root has none
    got = figures()
    for name in ("darwind.sync_write_us", "darwind.bulk_read_us", "darwind.cycle_us",
                 "sdk.sync_write_us", "sdk.bulk_read_us", "sdk.cycle_us", "ratio.cycle"):
        assert got[name]["value"] > 0 and got[name]["unit"] in ("us", "x"), name
    assert got["darwind.wire_bytes_per_cycle"]["value"] == got["wire_bytes_minimum"]["value"] \
        == got["sdk.wire_bytes_per_cycle"]["value"] == 68 + 76 + 219
    assert got["darwind.silent_servo_cycle1_devices_kept"]["value"] == 6
    assert got["darwind.silent_servo_cycle2_devices_kept"]["value"] == 22
    assert got["sdk.silent_servo_cycle2_devices_kept"]["value"] == 0


@pytest.mark.perf
def test_a_cycle_costs_darwind_less_than_the_sdk():
    pytest.importorskip("dynamixel_sdk")
    assert figures()["ratio.cycle"]["value"] > 1   # same port, interleaved: the SDK does more work


def test_both_sides_extract_the_same_values():
    pytest.importorskip("dynamixel_sdk")
    packets = bench.status_packets()
    port = bench.MemoryPort(packets)
    _, bulk_read = bench._darwind_side(port)
    positions, cm, right, left = bulk_read()
    _, sdk_bulk_read, _ = bench._sdk_side(bench.MemoryPort(packets))
    _, values = sdk_bulk_read()
    assert [*positions, *cm, *right, *left] == values


def test_no_sdk_skips_the_comparison():
    args = argparse.Namespace(repeat=20, warmup=2, no_sdk=True)
    names = {f["figure"] for f in bench.run(args)}
    assert "darwind.cycle_us" in names and not any(n.startswith(("sdk.", "ratio.")) for n in names)
