"""docs/socket.md is what the daemon's method table generates, and documents every error code."""

from __future__ import annotations

from pathlib import Path

from darwind.control import docs, jsonrpc
from darwind.control.methods import method_table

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
