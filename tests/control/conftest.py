"""A real command server on a real Unix socket in a tmp dir, with a fake daemon behind it."""

from __future__ import annotations

import os
import shutil
import tempfile
from typing import Any, Callable, Iterator

import pytest

from control_helpers import TABLES, FakeLoop, Telemetry, connect
from darwind.control.ctl import Client
from darwind.control.methods import build_methods
from darwind.control.server import ControlServer, ServerConfig


@pytest.fixture
def loop() -> Iterator[FakeLoop]:
    fake = FakeLoop()
    yield fake
    fake.close()


@pytest.fixture
def make_server(tmp_path, loop) -> Iterator[Callable[..., ControlServer]]:
    """Start a server with the fake daemon; keyword args override ServerConfig fields."""
    servers: list[ControlServer] = []

    def make(telemetry: Callable[[], Any] | None | str = "default",
             handlers: dict | None = None, next_wake: Callable[[float], float | None] | None = None,
             **config: Any) -> ControlServer:
        config.setdefault("path", str(tmp_path / "run" / "control.sock"))
        methods = build_methods(TABLES, handlers or loop.handlers())
        server = ControlServer(methods, ServerConfig(**config),
                               telemetry=Telemetry() if telemetry == "default" else telemetry,
                               next_wake=next_wake)
        server.start()
        servers.append(server)
        return server

    yield make
    for server in servers:
        server.stop()


@pytest.fixture
def server(make_server) -> ControlServer:
    return make_server()


@pytest.fixture
def client(server) -> Iterator[Client]:
    """darwinctl's client, connected (the hello read)."""
    with connect(server.config.path) as c:
        yield c


@pytest.fixture
def shared_dir() -> Iterator[str]:
    """A directory other users can traverse (pytest's tmp root is 0700), removed afterwards."""
    path = tempfile.mkdtemp(prefix="darwind-test-", dir="/tmp")
    os.chmod(path, 0o711)
    yield path
    shutil.rmtree(path, ignore_errors=True)


