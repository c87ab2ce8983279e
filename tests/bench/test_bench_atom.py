"""`darwind bench atom`'s parts that run without the emulator: the calibration program, the
walk's figures from telemetry, the profile's arithmetic, the goal and baseline checks, and the
machine script's refusals."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from darwind.bench import atom
from darwind.bench.atom_elf import count_loop_elf
from darwind.bench.atom_profile import summarise
from darwind.bench.atom_walk import Walk, figures
from darwind.telemetry.record import DTYPE

REPO = Path(__file__).resolve().parents[2]


def test_the_calibration_program_is_a_runnable_i386_executable(tmp_path):
    elf = count_loop_elf(1000)
    assert elf[:4] == b"\x7fELF" and elf[4] == 1 and elf[18] == 3   # 32-bit, EM_386
    path = tmp_path / "loop"
    path.write_bytes(elf)
    path.chmod(0o755)
    try:
        result = subprocess.run([str(path)], timeout=10)
    except OSError as exc:  # a kernel without 32-bit support cannot run it at all
        pytest.skip(f"this kernel does not run i386 executables: {exc}")
    assert result.returncode == 0
    with pytest.raises(ValueError, match="loop count"):
        count_loop_elf(0)


def _walk(cycles: int = 500) -> Walk:
    records = np.zeros(cycles, DTYPE)
    records["cycle"] = np.arange(101, 101 + cycles)
    records["walking"] = 1
    records["cpu_us"] = 400.0
    records["cpu_us"][::50] = 900.0              # one cycle in fifty costs more
    records["lateness_us"] = 20.0
    records["margin_us"] = 3580.0                # 8000 - (20 late + 400 CPU + 4000 on the wire)
    before = {"cycles": 100, "overruns": 3, "vision_frames": 10, "mode": "ball_follow"}
    after = {"cycles": 100 + cycles, "overruns": 3, "vision_frames": 130, "mode": "ball_follow"}
    return Walk(seconds=4.0, camera="synthetic", records=records, before=before, after=after,
                wall_s=4.0, host_s=40, threads_ns={1: 160_000_000, 2: 4_000_000},
                loop_user_system=(30, 10),
                vision_ns=1_200_000_000, idle_fraction=0.25, answers_s=[0.002] * 40,
                poller_errors=[], notifications=200, subscriber_errors=[], rss_mb=(34.0, 110.0),
                exit_code=0)


def test_the_walk_figures_come_from_the_window_of_telemetry():
    by_name = {}
    for f in figures(_walk(), shift=0):
        by_name.setdefault(f["figure"], f)
    assert by_name["loop_cpu_ms_p50"]["value"] == 0.4
    assert by_name["loop_cpu_ms_p99"]["value"] > 0.8
    assert by_name["loop_instructions_per_cycle_p50"]["value"] == 400_000
    assert by_name["loop_overruns"]["value"] == 0
    assert by_name["loop_margin_ms_p50"]["value"] == pytest.approx(3.58)
    assert by_name["loop_wait_ms_p50"]["value"] == pytest.approx(4.0)
    assert by_name["vision_fps"]["value"] == 30.0
    assert by_name["vision_cpu_pct"]["value"] == 30.0
    assert by_name["guest_speed"]["value"] == 0.1
    assert by_name["loop_thread_system_share"]["value"] == 0.25
    assert by_name["telemetry_notifications_per_s"]["value"] == 50.0
    # at shift 1 a guest nanosecond is half an instruction
    at_shift_1 = {f["figure"]: f for f in figures(_walk(), shift=1)}
    assert at_shift_1["loop_instructions_per_cycle_p50"]["value"] == 200_000


def test_the_profile_takes_nested_parts_and_its_own_cost_out():
    # three cycles; each part's samples carry 100 ns of timing, and a wrapped call costs 300 ns
    # to the part around it
    cycles = [11, 12, 13]
    dump = {"inner_ns": 100.0, "outer_ns": 300.0, "inside": {"cpg": "behave"}, "gc": [[12, 50]],
            "parts": {
                "bulk_read": {"cycle": cycles, "ns": [1100] * 3},
                "behave": {"cycle": cycles, "ns": [5100 + 300] * 3},   # holds cpg and its wrapper
                "cpg": {"cycle": cycles, "ns": [4100] * 3},
                "cycle": {"cycle": cycles, "ns": [100 + 1000 + 1000 + 4000 + 3 * 300 + 700] * 3},
            }}
    out = summarise(dump, 10, 13)
    assert out["bulk_read"]["p50"] == 1000
    assert out["cpg"]["p50"] == 4000
    assert out["behave"]["p50"] == 1000
    assert out["rest"]["p50"] == 700
    assert out["gc"] == {"collections": 1, "mean": 16}


def _figure(name: str, value: float) -> dict:
    return {"figure": name, "value": value, "unit": ""}


def test_goals_name_each_figure_that_misses_or_is_missing():
    good = [_figure("loop_overruns", 0), _figure("loop_lateness_ms_p99", 0.2),
            _figure("loop_cpu_ms_p99", 0.6), _figure("vision_fps", 29.0)]
    assert atom.goal_failures(good) == []
    bad = [_figure("loop_overruns", 2), _figure("loop_lateness_ms_p99", 0.2),
           _figure("vision_fps", 20.0)]
    missed = atom.goal_failures(bad)
    assert [m.split(" ")[0] for m in missed] == ["loop_overruns", "loop_cpu_ms_p99", "vision_fps"]


def test_a_baseline_round_trips_and_catches_a_regression_over_ten_percent(tmp_path):
    run = [_figure(name, 1000.0) for name in atom.BASELINE_FIGURES] + [_figure("vision_fps", 30)]
    path = tmp_path / "baseline.json"
    atom.write_baseline(str(path), run, shift=0)
    baseline = atom.read_baseline(str(path))
    assert baseline == {name: 1000.0 for name in atom.BASELINE_FIGURES}
    assert atom.regressions(run, baseline) == []
    worse = [dict(f, value=1099.0) if f["figure"] == "cpg_step_instructions_p50" else f
             for f in run]
    assert atom.regressions(worse, baseline) == []
    worse = [dict(f, value=1101.0) if f["figure"] == "cpg_step_instructions_p50" else f
             for f in run]
    (regression,) = atom.regressions(worse, baseline)
    assert regression.startswith("cpg_step_instructions_p50 = 1101.0, +10.1 %")
    missing = [f for f in run if f["figure"] != "bus_cycle_instructions_p50"]
    assert "bus_cycle_instructions_p50: not measured" in atom.regressions(missing, baseline)[0]


def test_the_pure_parts_are_set_beside_the_hosts_fastest_run_of_the_same_bench(monkeypatch):
    import darwind.bench.atom_guest as guest
    runs = iter([9.0, 6.5, None, 8.0] * 3)   # host runs of bench cpg, in µs (None: it failed)

    def bench(name, argv):
        value = next(runs)
        if value is None:
            raise RuntimeError("a reply came late on the busy host")
        return {"cpg_step_us_median": {"value": value}}
    monkeypatch.setattr(guest, "_bench", bench)
    (ratio,) = atom._pure_ratios([_figure("cpg_step_instructions_p50", 65000),
                                  _figure("vision_fps", 30.0)])
    assert ratio["part"] == "cpg_step_instructions_p50"
    assert ratio["host_ns"] == 6500.0      # the fastest of the runs that worked
    assert ratio["host_runs"] == 7 and "came late" in ratio["host_errors"][0]
    assert ratio["value"] == 10.0          # 65 000 instructions at 1 GIPS over 6.5 µs


def test_a_bad_baseline_file_is_refused_with_its_format(tmp_path):
    path = tmp_path / "baseline.json"
    path.write_text(json.dumps({"cpg": 3}))
    with pytest.raises(SystemExit, match="figures"):
        atom.read_baseline(str(path))


def test_the_committed_baseline_holds_every_baseline_figure():
    baseline = atom.read_baseline(str(REPO / ".ci" / "atom-baseline.json"))
    assert set(baseline) == set(atom.BASELINE_FIGURES)
    assert all(v > 0 for v in baseline.values())


@pytest.mark.skipif(shutil.which("bash") is None, reason="needs bash")
@pytest.mark.parametrize("args, message", [
    (["run", "--shift", "11", "--", "true"], "--shift must be 0..10"),
    (["run", "--serial", "/nonexistent", "--", "true"], "is not a character device"),
    (["run", "--bogus"], "unknown option '--bogus'"),
    (["run"], "give the command to run in the guest"),
])
def test_the_machine_script_refuses_bad_options_before_building_anything(args, message):
    result = subprocess.run(["bash", str(REPO / ".ci" / "atom.sh"), *args], capture_output=True,
                            text=True, timeout=30, env={**os.environ, "DARWIND_I386_CACHE":
                                                        "/nonexistent/darwind-cache"})
    assert result.returncode != 0
    assert message in result.stderr


def test_bench_atom_says_where_the_machine_script_is_when_it_is_missing(tmp_path):
    result = subprocess.run([sys.executable, "-m", "darwind.cli", "bench", "atom", "--machine",
                             str(tmp_path / "atom.sh"), "--seconds", "5"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert "no machine script" in result.stderr


def _machine_ready() -> str | None:
    """Why the Atom machine cannot run here, or None."""
    if shutil.which("qemu-system-i386") is None:
        return "no qemu-system-i386 (apt-get install qemu-system-x86)"
    cache = Path(os.environ.get("DARWIND_I386_CACHE", "/var/cache/darwind"))
    if not (cache / "atom-bookworm" / "stamp").exists() and os.geteuid() != 0:
        return "the Atom image is not built and building it needs root (.ci/atom.sh build)"
    return None


@pytest.mark.soak
def test_a_ten_minute_walk_on_the_atom_machine_meets_the_goal(tmp_path):
    # about an hour of host time: 600 guest seconds at 0.1-0.2 guest seconds per host second
    reason = _machine_ready()
    if reason:
        pytest.skip(reason)
    result = subprocess.run([sys.executable, "-m", "darwind.cli", "bench", "atom", "--soak",
                             "--no-micro", "--check-goal", "--json", "--keep", str(tmp_path)],
                            capture_output=True, text=True, timeout=3 * 3600)
    figures = {f["figure"]: f for f in map(json.loads, result.stdout.splitlines())}
    assert result.returncode == 0, (result.stderr[-3000:], figures)
    assert figures["loop_overruns"]["value"] == 0
    assert figures["loop_overruns"]["soak"] and figures["loop_overruns"]["seconds"] == 600
    assert figures["daemon_exit_code"]["value"] == 0


def test_every_part_the_profile_times_is_a_method_the_loop_calls_by_that_name():
    import importlib
    import inspect

    from darwind.bench.atom_profile import PARTS
    from darwind.loop.core import Loop
    cycle = inspect.getsource(Loop.cycle)
    for name, module, cls, method in PARTS:
        owner = getattr(importlib.import_module(module), cls)
        assert callable(getattr(owner, method, None)), f"{name}: {module}.{cls}.{method} is gone"
        if module.startswith("darwind.loop") and name != "cycle":
            assert f".{method}(" in cycle, f"{name}: Loop.cycle no longer calls {method}"
