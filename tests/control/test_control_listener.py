"""The socket file: where it is, its modes, stale and live sockets, and what stop removes."""

from __future__ import annotations

import logging
import os
import socket
import stat

import pytest

from control_helpers import STATUS, TABLES, connect
from darwind.control.methods import build_methods
from darwind.control.listener import ServerError, socket_path
from darwind.control.server import ControlServer, ServerConfig


def test_the_socket_is_0660_in_a_0750_directory_it_created(server):
    path = server.config.path
    assert stat.S_ISSOCK(os.lstat(path).st_mode)
    assert stat.S_IMODE(os.lstat(path).st_mode) == 0o660
    assert stat.S_IMODE(os.stat(os.path.dirname(path)).st_mode) == 0o750
    assert not [n for n in os.listdir(os.path.dirname(path)) if n != "control.sock"]


def test_an_existing_directory_keeps_its_mode(make_server, tmp_path):
    (tmp_path / "mine").mkdir(mode=0o700)
    make_server(path=str(tmp_path / "mine" / "control.sock"))
    assert stat.S_IMODE(os.stat(tmp_path / "mine").st_mode) == 0o700


def test_a_stale_socket_is_replaced(make_server, tmp_path, caplog):
    caplog.set_level(logging.INFO, "darwind.control")
    path = str(tmp_path / "control.sock")
    dead = socket.socket(socket.AF_UNIX)
    dead.bind(path)
    dead.close()  # the file stays, nobody listens: a daemon that died
    server = make_server(path=path)
    assert connect(server.config.path).hello["daemon"] == "darwind"
    assert "removing stale socket" in caplog.text


def test_a_live_socket_is_not_taken_over(server, loop):
    other = ControlServer(build_methods(TABLES, loop.handlers()), ServerConfig(server.config.path))
    with pytest.raises(ServerError, match="another process is listening"):
        other.start()
    other.stop()
    assert connect(server.config.path).request("status")["result"] == STATUS


def test_the_server_is_a_context_manager(tmp_path, loop):
    path = str(tmp_path / "control.sock")
    with ControlServer(build_methods(TABLES, loop.handlers()), ServerConfig(path)):
        assert connect(path).request("status")["result"] == STATUS
    assert not os.path.exists(path)


def test_a_file_that_is_not_a_socket_is_left_alone(make_server, tmp_path):
    path = tmp_path / "control.sock"
    path.write_text("precious")
    with pytest.raises(ServerError, match="exists and is not a socket"):
        make_server(path=str(path))
    assert path.read_text() == "precious"


def test_stop_removes_the_socket_but_not_a_successors(make_server, tmp_path):
    first = make_server(path=str(tmp_path / "a.sock"))
    first.stop()
    assert not os.path.exists(first.config.path)
    second = make_server(path=str(tmp_path / "b.sock"))
    os.unlink(second.config.path)
    (tmp_path / "b.sock").write_text("a newer daemon's")
    second.stop()
    assert (tmp_path / "b.sock").read_text() == "a newer daemon's"


def test_a_directory_that_cannot_be_made_is_a_clear_error(make_server, tmp_path):
    with pytest.raises(ServerError, match="cannot create the socket directory"):
        make_server(path=str(tmp_path / "no" / "such" / "control.sock"))


def test_an_over_long_socket_path_is_a_clear_error(make_server, tmp_path):
    with pytest.raises(ServerError, match="too long for a Unix socket"):
        make_server(path=str(tmp_path / ("x" * 100)))


def test_the_socket_path_comes_from_the_flag_then_systemd_then_the_environment():
    assert socket_path("/tmp/x.sock", {"RUNTIME_DIRECTORY": "/run/darwind"}) == "/tmp/x.sock"
    assert socket_path(None, {"RUNTIME_DIRECTORY": "/run/darwind:/run/other"}) == \
        "/run/darwind/control.sock"
    assert socket_path(None, {"DARWIND_SOCKET": "/tmp/d.sock"}) == "/tmp/d.sock"
    assert socket_path(None, {}) == "/run/darwind/control.sock"
