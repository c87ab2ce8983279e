"""`darwind calibrate imu` / `fsr` against the simulated robot, and the guided FSR session."""

import pytest
import yaml

from darwind.bus.core import Reply
from darwind.bus.bulk import NO_ERROR
from darwind.calibrate.session import fsr_session
from darwind.cli import main
from darwind.robot.calibration import load_calibration, write_overrides
from protocol.packet import BROADCAST_ID, Instruction, PacketParser
from protocol.tables.cm730 import CM730
from protocol.tables.fsr import FSR
from protocol.tables.mx28 import MX28

FSR_CELLS = ("fsr1", "fsr2", "fsr3", "fsr4")
# The commands' logic against the simulated robot, its replies at once: on the wall clock's
# timing a loaded machine can cut a reply at its deadline, which is the bus's test, not these.
INSTANT = "timing=instant"


class FakeBus:
    """Devices as memory images; READ and WRITE act on them, and a log keeps the writes."""

    def __init__(self):
        self.memory = {200: CM730.defaults(), 111: FSR.defaults(), 112: FSR.defaults()}
        for i in range(1, 21):
            self.memory[i] = MX28.defaults()
            self.poke(i, MX28, "present_position", 2000 + i)
        self.writes = []

    def poke(self, device, table, name, value):
        reg = table[name]
        self.memory[device][reg.address:reg.address + reg.size] = reg.encode(value)

    def peek(self, device, table, name):
        reg = table[name]
        return int.from_bytes(self.memory[device][reg.address:reg.address + reg.size], "little")

    def read(self, device, address, length):
        return Reply(device, NO_ERROR, bytes(self.memory[device][address:address + length]))

    def write(self, device, address, data):
        self.writes.append((device, address, bytes(data)))
        for target in (self.memory if device == BROADCAST_ID else (device,)):  # the CM-730 too
            self.memory[target][address:address + len(data)] = data

    def send(self, frame):
        """A SYNC_WRITE, carried out as the devices would: one write per ID it names."""
        (packet,) = PacketParser(status=False).feed(frame)
        assert packet.code == Instruction.SYNC_WRITE
        address, length, body = packet.params[0], packet.params[1], packet.params[2:]
        for k in range(0, len(body), length + 1):
            self.write(body[k], address, body[k + 1:k + 1 + length])

    def feet(self, right_mn, left_mn):
        for board, cells in ((111, right_mn), (112, left_mn)):
            for name, value in zip(FSR_CELLS, cells):
                self.poke(board, FSR, name, value)


def test_the_session_powers_up_holds_the_pose_measures_and_lets_go():
    bus = FakeBus()
    asked = []

    def prompt(text):
        asked.append(text)
        if text.startswith("Stand"):
            assert bus.peek(200, CM730, "dxl_power") == 1
            bus.feet((200, 0, 100, 0), (0, 50, 0, 50))          # still held up: preload only
        elif text.startswith("Let go"):
            assert all(bus.peek(i, MX28, "torque_enable") == 1 for i in range(1, 21))
            assert all(bus.peek(i, MX28, "goal_position") == 2000 + i for i in range(1, 21))
            bus.feet((4000, 3500, 3000, 3500), (3000, 3000, 3500, 4000))
        elif text.startswith("Lift"):
            bus.feet((200, 0, 100, 0), (0, 50, 0, 50))
        return ""

    levels = fsr_session(bus, load_calibration(), prompt, period=0.0)
    assert [a.split()[0] for a in asked] == ["Stand", "Let", "Lift", "Hold"]
    assert all(bus.peek(i, MX28, "torque_enable") == 0 for i in range(1, 21))
    assert bus.peek(200, CM730, "dxl_power") == 1     # limp, not unpowered
    assert levels.right.zero_n == pytest.approx((0.2, 0.0, 0.1, 0.0))
    assert levels.left.standing_n == pytest.approx(13.5 - 0.1)
    assert levels.hysteresis_n == pytest.approx(0.25 * (13.4 - 0.0))


def test_the_servos_go_limp_even_when_the_session_is_interrupted():
    bus = FakeBus()

    def prompt(text):
        if text.startswith("Lift"):
            raise KeyboardInterrupt
        return ""

    with pytest.raises(KeyboardInterrupt):
        fsr_session(bus, load_calibration(), prompt, period=0.0)
    torque = MX28["torque_enable"].address
    assert bus.writes[-20:] == [(i, torque, b"\x00") for i in range(1, 21)]
    assert bus.peek(200, CM730, "dxl_power") == 1     # limp, not unpowered


def test_imu_on_the_simulator_writes_the_bias(tmp_path, capsys):
    out = tmp_path / "robot.yaml"
    write_overrides(out, {"ball": {"hue_deg": 20.0}})
    assert main(["calibrate", "imu", "--port", f"dxlsim://?seed=4&imu_noise=0.6&{INSTANT}", "-o",
                 str(out)]) == 0
    assert "at rest: 100 samples" in capsys.readouterr().err
    cal = load_calibration(out)
    for axis in "xyz":
        assert abs(getattr(cal.imu.gyro_bias_counts, axis) - 512) < 0.3
    assert cal.ball.hue_deg == 20.0


def test_imu_refuses_a_shaking_robot(capsys):
    assert main(["calibrate", "imu", "--port", f"dxlsim://?seed=4&imu_noise=5&{INSTANT}"]) == 1
    err = capsys.readouterr().err
    assert "darwind calibrate imu: the robot moved while sampling" in err


def test_fsr_on_the_simulator_cannot_be_lifted_and_says_so(monkeypatch, capsys):
    # The kinematic simulator keeps its feet on the ground, so the lifted reading is as loaded
    # as the standing one: the command must refuse rather than write nonsense.
    monkeypatch.setattr("builtins.input", lambda text: "")
    assert main(["calibrate", "fsr", "--port", f"dxlsim://?seed=5&{INSTANT}"]) == 1
    assert "foot: standing reads" in capsys.readouterr().err


def test_a_port_that_does_not_open_is_one_line(capsys):
    assert main(["calibrate", "imu", "--port", "/nonexistent/ttyUSB9"]) == 1
    assert "darwind calibrate imu: cannot open /nonexistent/ttyUSB9" in capsys.readouterr().err


def test_without_output_the_measurement_is_printed(capsys):
    assert main(["calibrate", "imu", "--port", f"dxlsim://?seed=6&{INSTANT}"]) == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert set(printed["imu"]["gyro_bias_counts"]) == {"x", "y", "z"}
