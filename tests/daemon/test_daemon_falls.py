"""A fall while walking: the walk stops and the configured safe state (crouch or torque off)
is reached within 250 ms of the fall's onset, measured in the daemon's own telemetry record.

The simulated robot tips over at a set time (``fall=DIR@T``: the CM-730's gravity vector turns
to lying in 0.3 s, darwind.sim.config.Fall). The onset is the first cycle whose accelerometer
shows the trunk 10 degrees off upright, long before the framework's thresholds (lying, for a
forward fall) are reached; the reaction is the first cycle in mode safe.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from daemon_helpers import CROUCH, DT, LEG_IDS, MODE, first, has_fault, running, walking

from darwind.bus.capture import Direction, read_capture
from darwind.config import load_config
from darwind.testing import Daemon
from protocol.packet import BROADCAST_ID, Instruction, Packet, PacketParser
from protocol.tables.mx28 import MX28

FALL_AT_S = 5.5          # sim time: start-up takes about 2.5 s, then the robot walks
ONSET_TILT_DEG = 10.0
BUDGET_S = 0.250
GOAL = MX28["goal_position"].address
TORQUE = MX28["torque_enable"].address
SAFE_MOVE_S = load_config().safety.safe_move_s


def tilt_deg(records: np.ndarray) -> np.ndarray:
    """Per record: the angle between the measured gravity vector and upright (accel Z)."""
    a = records["accel"].astype(float)
    return np.degrees(np.arccos(np.clip(a[:, 2] / np.linalg.norm(a, axis=1), -1.0, 1.0)))


def fall_and_reaction(records: np.ndarray) -> tuple[int, int]:
    """(onset index, first safe index), after checking the robot walked up to the onset."""
    onset = first(tilt_deg(records) > ONSET_TILT_DEG, f"a tilt beyond {ONSET_TILT_DEG} deg")
    safe = first(records["mode"] == MODE["safe"], "mode safe")
    before = records[:onset]
    assert before["walking"][-1] == 1 and before["mode"][-1] == MODE["walk"], \
        "the robot was not walking when it fell"
    assert not np.any(before["mode"] == MODE["safe"]), "safe before the fall began"
    assert not np.any(has_fault(before, "fall")), "a fall reported before it began"
    return onset, safe


def fall_run(tmp_path: Path, direction: str, *args: str,
             config: dict | None = None) -> tuple[Daemon, int]:
    """Stand, walk, fall at FALL_AT_S, wait for the safe state to settle, SIGTERM: the daemon
    and its exit code."""
    # the kinematic robot: its IMU plays the injected fall (a physics body falls for real)
    with running(tmp_path, *args, sim_options=f"fall={direction}@{FALL_AT_S}",
                 config=config) as daemon:
        client = daemon.client()
        walking(client, daemon, seconds=1.0)
        daemon.wait_records(lambda r: np.count_nonzero(r["mode"] == MODE["safe"]) * DT > 1.0,
                            FALL_AT_S + 30.0, "a second in the safe state")
        assert client.call("status")["faults"]["fall"] == f"fallen {direction}"
        client.close()
        return daemon, daemon.stop()


def test_a_forward_fall_while_walking_crouches_within_250_ms(tmp_path: Path) -> None:
    daemon, code = fall_run(tmp_path, "forward")
    assert code == 0, daemon.tail()
    records = daemon.final_records()
    onset, safe = fall_and_reaction(records)
    latency = records["t"][safe] - records["t"][onset]
    assert 0.0 < latency <= BUDGET_S, f"safe {latency * 1e3:.0f} ms after the onset"
    # the framework's forward threshold (accel Y below -0.953 g) is met at the latest by then
    assert records["accel"][safe, 1] < -0.9
    after = records[safe:]
    assert not np.any(after["walking"]), "still walking in the safe state"
    assert np.all(after["mode"] == MODE["safe"]) and np.all(has_fault(after, "fall"))
    # the targets leave the walk for the crouch at once and arrive within safe_move_s
    target = records["target"].astype(float)
    legs = [i - 1 for i in LEG_IDS]
    gap = np.abs(target[:, legs] - CROUCH[legs]).max(axis=1)
    assert gap[safe] < gap[safe - 1], "the first safe cycle did not move towards the crouch"
    arrived = safe + first(gap[safe:] < 1e-3, "the legs' targets at the crouch")
    assert (arrived - safe) * DT <= SAFE_MOVE_S + 2 * DT
    assert np.all(np.diff(gap[safe:arrived + 1]) <= 1e-4), "the crouch move went back and forth"
    np.testing.assert_allclose(target[-1], CROUCH, atol=1e-3)
    # and the servos followed it there
    np.testing.assert_allclose(records["measured"][-1].astype(float), CROUCH, atol=0.5)
    print(f"forward fall: onset (tilt > {ONSET_TILT_DEG:g} deg) -> safe {latency * 1e3:.0f} ms; "
          f"crouch targets reached {(arrived - safe) * DT * 1e3:.0f} ms later")


def test_a_sideways_fall_with_safe_state_torque_off_cuts_torque_and_writes_no_goals(
        tmp_path: Path) -> None:
    capture = tmp_path / "bus.dxlcap"
    daemon, code = fall_run(tmp_path, "sideways", "--capture", str(capture),
                            config={"safety": {"safe_state": "torque_off"}})
    assert code == 0, daemon.tail()
    records = daemon.final_records()
    onset, safe = fall_and_reaction(records)
    latency = records["t"][safe] - records["t"][onset]
    assert 0.0 < latency <= BUDGET_S, f"safe {latency * 1e3:.0f} ms after the onset"
    after = records[safe:]
    assert not np.any(after["walking"]) and np.all(after["mode"] == MODE["safe"])
    # limp: the servos stay where they were when the torque went (this model has no gravity)
    measured = after["measured"].astype(float)
    assert np.abs(measured[-1] - measured[5]).max() < 0.2
    # on the wire: one torque off to the 20 servos by ID, after it not one goal position, and
    # nothing at address 24 for the CM-730 (its DXL power switch: a broadcast would cut it)
    writes = [p for p in _instructions(capture)
              if p.code in (Instruction.WRITE, Instruction.SYNC_WRITE)]
    servos_off = bytes([TORQUE, 1]) + b"".join(bytes([i, 0]) for i in range(1, 21))
    off = [k for k, p in enumerate(writes) if p.code == Instruction.SYNC_WRITE
           and p.params == servos_off]
    assert len(off) == 1, f"{len(off)} torque-off writes to the servos"
    assert not [p for p in writes if p.code == Instruction.WRITE and p.id == BROADCAST_ID
                and p.params[:1] == bytes([TORQUE])], "a broadcast write to address 24"
    later = writes[off[0] + 1:]
    assert not [p for p in later if p.code == Instruction.SYNC_WRITE and p.params[0] == GOAL]
    assert not [p for p in later if p.params[:1] == bytes([TORQUE])], "torque written again"
    goal_writes = sum(p.code == Instruction.SYNC_WRITE and p.params[0] == GOAL
                      for p in writes[:off[0]])
    assert goal_writes > 250, "fewer goal writes before the fall than cycles walked"
    print(f"sideways fall: onset -> torque off (mode safe) {latency * 1e3:.0f} ms; "
          f"{goal_writes} goal writes before it, none after")


def _instructions(path: Path) -> list[Packet]:
    """Every instruction packet the daemon wrote, in order, from a capture file."""
    parser = PacketParser(status=False)
    packets: list[Packet] = []
    with read_capture(path) as reader:
        for record in reader:
            if record.direction is Direction.TX:
                packets += [p for p in parser.feed(record.data) if isinstance(p, Packet)]
    return packets
