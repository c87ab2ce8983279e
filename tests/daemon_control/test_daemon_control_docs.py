"""docs/socket.md is what the daemon's method table generates, and documents every error code."""

from __future__ import annotations

from pathlib import Path

import darwind.sim  # noqa: F401  (registers dxlsim://, the simulated robot's port)
from darwind.bus import Bus, open_port
from darwind.config import load_config
from darwind.control import docs, jsonrpc
from darwind.control.methods import method_table
from darwind.control.service import tables_for
from darwind.loop import Loop
from darwind.robot.body import BodyIO
from darwind.robot.calibration import load_calibration
from darwind.robot.joints import JOINTS

SOCKET_MD = Path(__file__).resolve().parents[2] / "docs" / "socket.md"


def test_the_committed_socket_reference_is_up_to_date() -> None:
    assert docs.main(["--check", str(SOCKET_MD)]) == 0, (
        "docs/socket.md is out of date: run `python -m darwind.control.docs -o docs/socket.md`")


def test_the_check_fails_on_a_stale_or_missing_copy(tmp_path: Path) -> None:
    stale = tmp_path / "socket.md"
    stale.write_text(SOCKET_MD.read_text().replace("walk.start", "walk.begin", 1))
    assert docs.main(["--check", str(stale)]) == 1
    assert docs.main(["--check", str(tmp_path / "missing.md")]) == 1
    assert docs.main(["-o", str(stale)]) == 0 and docs.main(["--check", str(stale)]) == 0


def test_every_method_and_every_error_code_is_documented() -> None:
    text = SOCKET_MD.read_text()
    for method in method_table(docs.daemon_tables()):
        assert f"### `{method.name}`" in text
    codes = {value for name, value in vars(jsonrpc).items()
             if name.isupper() and isinstance(value, int) and -32768 <= value <= -32000}
    assert codes == {code for code, _ in docs.ERRORS}
    for code in codes:
        assert f"| {code} |" in text


def test_the_reference_reads_the_tables_a_running_loop_serves() -> None:
    # docs reads the specs and limits from their owners; a daemon's socket reads them from its
    # loop: the two must be the same tables
    config = load_config()
    port = open_port("dxlsim://")
    try:
        body = BodyIO(load_calibration(), JOINTS, feet=True)
        loop = Loop(Bus(port, latency=config.bus_latency_s), body, config.loop_config)
        assert docs.daemon_tables() == tables_for(loop)
    finally:
        port.close()
