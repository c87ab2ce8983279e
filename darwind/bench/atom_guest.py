"""The guest half of `darwind bench atom`: what runs inside the emulated Atom machine.

``python3 -m darwind.bench.atom_guest --out DIR`` (started by ``.ci/atom.sh run`` in the guest,
as root, with this checkout on PYTHONPATH) measures, in order, and writes one JSON object per
figure to DIR/figures.jsonl:

1. **The machine**: CPU model, TSC frequency, clocksource, kernel; the CM-730 port's driver
   and the FTDI latency timer the udev rule set.
2. **The clock's calibration**: a hand-made 32-bit ELF runs a loop of exactly 2·N + 4
   instructions (``mov ecx, N; l: dec ecx; jnz l; xor ebx, ebx; mov eax, 1; int 0x80``) for
   two values of N; the difference of the guest times over the difference of the counts is the
   guest's nanoseconds per instruction (2^shift under ``-icount shift=N``).
3. **Instruction counts of the pure parts**: one CPG step (``darwind bench cpg``), one ball
   detection at 320×240 (``darwind bench vision``'s frames), one synthetic frame rendered (the
   test camera's own cost, not the robot's), one bus cycle's encode + parse (``darwind bench
   bus``). Under icount a guest nanosecond is 2^-shift instructions, so these are instruction
   counts, the same from run to run whatever the host does.
4. **The link**: the round trip of a small READ to the CM-730 through the emulated FTDI.
5. **The walk** (``--seconds``, 60 by default; darwind.bench.atom_walk): the daemon in
   ball_follow mode with vision at 30 frames/s, a status client, a telemetry subscriber and the
   recorder.
6. With ``--profile SECONDS``: two more walks under darwind.bench.atom_profile, one with the
   loop's steps timed (instructions per cycle of each), one with cProfile on the loop's thread.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import math
from typing import Callable, Iterator

import numpy as np

from darwind.bench import atom_walk
from darwind.bench.atom_elf import count_loop_elf
from darwind.bench.atom_walk import PORT, _pct, _read
# The test camera: the synthetic ball without sensor noise and blur, whose rendering alone would
# cost more than the detector (figure synthetic_render_instructions_*: the robot's camera costs a
# V4L2 dequeue and a YUYV conversion instead).
CAMERA = "synthetic:noise=0,blur=0"
CALIBRATION_LOOPS = (1_000_000, 101_000_000)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the guest run (the host's `darwind bench atom` passes them on)."""
    parser.add_argument("--out", required=True, help="directory for figures.jsonl and the logs")
    parser.add_argument("--seconds", type=float, default=60.0, help="walking window (60)")
    parser.add_argument("--shift", type=int, default=0, help="the machine's icount shift (0)")
    parser.add_argument("--camera", default=CAMERA, help=f"vision source ({CAMERA})")
    parser.add_argument("--no-micro", action="store_true", help="skip points 2-3, walk only")
    parser.add_argument("--no-walk", action="store_true", help="skip the walk")
    parser.add_argument("--profile", type=float, default=0.0, metavar="SECONDS",
                        help="then two more walks this long: the loop's steps timed, and "
                             "cProfiled (0: none)")


# ---- the machine ------------------------------------------------------------------------------

def machine_figures() -> Iterator[dict]:
    """What the guest is: CPU, TSC, clocksource, kernel, and the CM-730 port as udev set it up."""
    cpuinfo = _read("/proc/cpuinfo")
    fields = dict(line.split(":", 1) for line in cpuinfo.splitlines() if ":" in line)
    fields = {k.strip(): v.strip() for k, v in fields.items()}
    yield {"figure": "atom_cpu", "value": fields.get("model name", "?"), "unit": "",
           "cpus": cpuinfo.count("processor\t:"), "flags": fields.get("flags", "")}
    yield {"figure": "atom_tsc_mhz", "value": float(fields.get("cpu MHz", "nan")), "unit": "MHz"}
    yield {"figure": "atom_clocksource", "unit": "",
           "value": _read("/sys/devices/system/clocksource/clocksource0/current_clocksource")}
    yield {"figure": "atom_kernel", "value": os.uname().release, "unit": ""}
    tty = os.path.basename(os.path.realpath(PORT))
    driver = os.path.basename(os.path.realpath(f"/sys/class/tty/{tty}/device/driver"))
    yield {"figure": "atom_port", "value": f"{PORT} -> /dev/{tty}", "unit": "", "driver": driver}
    latency = _read(f"/sys/bus/usb-serial/devices/{tty}/latency_timer", "nan")
    yield {"figure": "atom_ftdi_latency_timer_ms", "value": float(latency), "unit": "ms",
           "set_by": "systemd/99-darwind-cm730.rules"}


# ---- what kinds of code cost ---------------------------------------------------------------

def _op_costs() -> dict[str, tuple[str, Callable[[int], None]]]:
    """Kinds of work the daemon's cycle is made of, each a loop of n of them."""
    import math
    import struct as struct_module

    a, b, c = np.linspace(0.1, 2.0, 20), np.linspace(2.0, 0.1, 20), np.empty(20)
    record = struct_module.Struct("<" + "d" * 60)
    values = [0.5] * 60

    def int_loop(n: int) -> None:
        s = 0
        for i in range(n):
            s += i

    def float_loop(n: int) -> None:
        x = 0.5
        for _ in range(n):
            x = x * 1.000001 + 0.5

    def call(n: int) -> None:
        f = _noop
        for _ in range(n):
            f(1.0)

    def math_sin(n: int) -> None:
        sin, x = math.sin, 0.5
        for _ in range(n):
            sin(x)

    def np_add(n: int) -> None:
        for _ in range(n):
            a + b

    def np_add_out(n: int) -> None:
        add = np.add
        for _ in range(n):
            add(a, b, out=c)

    def np_sin(n: int) -> None:
        sin = np.sin
        for _ in range(n):
            sin(a)

    def np_item(n: int) -> None:
        for _ in range(n):
            a[3]

    def np_tolist(n: int) -> None:
        for _ in range(n):
            a.tolist()

    def pack(n: int) -> None:
        p = record.pack
        for _ in range(n):
            p(*values)

    return {
        "python_int_add": ("s += i in a for loop (pure Python, integers)", int_loop),
        "python_float_madd": ("x = x * k + c in a for loop (pure Python, floats)", float_loop),
        "python_call": ("calling a one-argument Python function", call),
        "math_sin": ("math.sin of a float", math_sin),
        "numpy_add_20": ("a + b, 20 float64 (a new array)", np_add),
        "numpy_add_out_20": ("np.add(a, b, out=c), 20 float64", np_add_out),
        "numpy_sin_20": ("np.sin(a), 20 float64", np_sin),
        "numpy_item": ("a[3]: one element of an array as a numpy scalar", np_item),
        "numpy_tolist_20": ("a.tolist(), 20 float64", np_tolist),
        "struct_pack_60": ("struct.pack of 60 doubles", pack),
    }


def _noop(x: float) -> float:
    return x


def op_costs_ns(n: int = 20000, repeats: int = 3) -> dict[str, float]:
    """ns per operation of each kind (the fastest of a few runs; the loop's own cost included,
    as it is in the daemon)."""
    out = {}
    for name, (_, fn) in _op_costs().items():
        fn(n // 10)
        best = math.inf
        for _ in range(repeats):
            t0 = time.perf_counter_ns()
            fn(n)
            best = min(best, (time.perf_counter_ns() - t0) / n)
        out[name] = best
    return out


def op_figures(shift: int) -> Iterator[dict]:
    """Instructions per operation of each kind of work (darwind bench atom sets them beside the
    host's nanoseconds for the same loops)."""
    ns = 2.0 ** shift
    kinds = _op_costs()
    for name, cost in op_costs_ns().items():
        yield {"figure": "op_instructions", "op": name, "value": round(cost / ns, 1),
               "unit": "instructions", "what": kinds[name][0]}


# ---- the wire ---------------------------------------------------------------------------------

def link_figures(out: str, transactions: int = 300) -> Iterator[dict]:
    """Round trip of one small transaction on the emulated FTDI, in guest time, as the guest sees
    it: a READ of the CM-730's 2-byte model number (8 bytes out, 8 back: 160 µs of wire time at
    1 Mbps) with nothing else running but the walk's idle-priority spinner."""
    import serial

    from protocol.packet import Instruction, encode_packet
    from protocol.tables import cm730

    request = encode_packet(cm730.ID, Instruction.READ, bytes((0, 2)))
    reply_length = 8
    times = []
    spinner = atom_walk.start_spinner(out)
    try:
        with serial.Serial(PORT, 1_000_000, timeout=0.1) as port:
            port.reset_input_buffer()
            for _ in range(transactions):
                t0 = time.perf_counter()
                port.write(request)
                got = port.read(reply_length)
                times.append(time.perf_counter() - t0)
                if len(got) != reply_length:
                    raise RuntimeError(f"atom guest: the CM-730 did not answer a READ on {PORT} "
                                       f"({len(got)} of {reply_length} bytes in 0.1 s)")
                time.sleep(0.002)
    finally:
        spinner.kill()
        spinner.wait()
    rtt = np.array(times) * 1e3
    common = {"transactions": transactions, "wire_ms": 0.16,
              "what": "READ of 2 bytes from the CM-730: write, then read the 8-byte reply"}
    yield {"figure": "link_round_trip_ms_p50", "value": _pct(rtt, 50), "unit": "ms", **common}
    yield {"figure": "link_round_trip_ms_p99", "value": _pct(rtt, 99), "unit": "ms", **common}
    yield {"figure": "link_round_trip_ms_max", "value": round(float(rtt.max()), 3), "unit": "ms",
           **common}


# ---- the clock's calibration -----------------------------------------------------------------

def _time_run(path: str) -> float:
    """Guest seconds one run of the program at path takes, start to exit."""
    t0 = time.perf_counter()
    subprocess.run([path], check=True)
    return time.perf_counter() - t0


def calibration_figures(shift: int, repeats: int = 3) -> Iterator[dict]:
    """Guest ns per executed instruction, from two loop lengths (process start cancels out)."""
    small, large = CALIBRATION_LOOPS
    times = {}
    with tempfile.TemporaryDirectory() as work:
        for n in (small, large):
            path = os.path.join(work, f"loop{n}")
            with open(path, "wb") as f:
                f.write(count_loop_elf(n))
            os.chmod(path, 0o755)
            _time_run(path)   # page cache and dynamic state warm
            times[n] = min(_time_run(path) for _ in range(repeats))
    instructions = 2 * (large - small)
    ns = (times[large] - times[small]) * 1e9
    yield {"figure": "atom_ns_per_instruction", "value": round(ns / instructions, 4), "unit": "ns",
           "expected": 2.0 ** shift, "instructions": instructions,
           "guest_s": [round(times[small], 6), round(times[large], 6)]}


# ---- instruction counts of the pure parts -----------------------------------------------------

def _bench(name: str, argv: list[str]) -> dict[str, dict]:
    """Run `darwind bench NAME argv` in this process; its figures by name."""
    import importlib
    module = importlib.import_module(f"darwind.bench.{name}")
    parser = argparse.ArgumentParser()
    module.add_arguments(parser)
    return {f["figure"]: f for f in module.run(parser.parse_args(argv))}


def _instructions(figure: dict, unit_ns: float, per_unit: float, name: str, what: str) -> dict:
    """A timing figure (in ms or µs of guest time) as instructions."""
    out = {"figure": name, "value": int(round(figure["value"] * per_unit / unit_ns)),
           "unit": "instructions", "what": what, "from": figure["figure"]}
    for key in ("frames", "steps", "repeat"):
        if key in figure:
            out[key] = figure[key]
    return out


def micro_figures(shift: int) -> Iterator[dict]:
    """Instructions per CPG step, per detection, per synthetic frame, per bus encode + parse."""
    ns = 2.0 ** shift
    cpg = _bench("cpg", ["--steps", "5000"])
    yield _instructions(cpg["cpg_step_us_median"], ns, 1e3, "cpg_step_instructions_p50",
                        "one 8 ms CPG step, Table 2, six primitives, regulation on")
    yield _instructions(cpg["cpg_step_us_p99"], ns, 1e3, "cpg_step_instructions_p99",
                        "one 8 ms CPG step, Table 2, six primitives, regulation on")
    vision = _bench("vision", ["--frames", "60", "--seconds", "0.5", "--loop-seconds", "0"])
    yield _instructions(vision["vision_detect_ms_p50"], ns, 1e6, "vision_detect_instructions_p50",
                        "ball detection at 320x240, bench vision's random scenes")
    yield _instructions(vision["vision_detect_ms_p99"], ns, 1e6, "vision_detect_instructions_p99",
                        "ball detection at 320x240, bench vision's random scenes")
    yield from _render_figures(ns)
    bus = _bench("bus", ["--no-sdk", "--repeat", "2000", "--warmup", "200"])
    yield _instructions(bus["darwind.cycle_us"], ns, 1e3, "bus_cycle_instructions_p50",
                        "encode the SYNC_WRITE + parse the 23-device BULK_READ (in memory)")


def _render_figures(ns: float, frames: int = 30) -> Iterator[dict]:
    """What the test camera itself costs per frame, so it can be told apart from vision's."""
    from darwind.vision.sources import open_source
    for camera in (CAMERA, "synthetic"):
        source = open_source(camera)
        if source is None:
            raise ValueError(f"camera {camera!r} opened no frame source")
        source.read()
        costs = []
        for _ in range(frames):
            t0 = time.perf_counter_ns()
            source.read()
            costs.append(time.perf_counter_ns() - t0)
        source.close()
        suffix = "" if camera == CAMERA else "_noisy"
        yield {"figure": "synthetic_render_instructions_p50" + suffix,
               "value": int(round(float(np.median(costs)) / ns)), "unit": "instructions",
               "camera": camera, "frames": frames,
               "what": "the test camera rendering one frame (not a cost the robot has)"}


def _walk_figures(out: str, seconds: float, camera: str, shift: int) -> Iterator[dict]:
    yield from atom_walk.figures(atom_walk.walk(out, seconds, camera), shift)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m darwind.bench.atom_guest",
                                     description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    parts: list[Iterator[dict]] = [machine_figures()]
    if not args.no_micro:
        parts += [calibration_figures(args.shift), micro_figures(args.shift),
                  op_figures(args.shift)]
    parts.append(link_figures(args.out))
    if not args.no_walk:
        parts.append(_walk_figures(args.out, args.seconds, args.camera, args.shift))
    if args.profile > 0:
        parts.append(atom_walk.profile_figures(args.out, args.profile, args.camera, args.shift))
    with open(os.path.join(args.out, "figures.jsonl"), "w") as f:
        for part in parts:
            for figure in part:
                line = json.dumps(figure)
                f.write(line + "\n")
                f.flush()
                print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
