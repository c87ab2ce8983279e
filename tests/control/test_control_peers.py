"""Peers: SO_PEERCRED and supplementary groups against the allow-list."""

from __future__ import annotations

import os

import pytest

from control_helpers import PEER_GROUP, as_nobody, connect, needs_root
from darwind.control import jsonrpc
from darwind.control.ctl import ClientError


def test_a_peer_off_the_allow_list_is_refused_logged_and_hung_up_on(make_server, caplog):
    server = make_server(allow_uids=frozenset({424242}), allow_gids=frozenset({424242}))
    c = connect(server.config.path, greeting=False)
    refusal = c.receive()
    assert refusal["id"] is None and refusal["error"]["code"] == jsonrpc.FORBIDDEN
    message = refusal["error"]["message"]
    assert f"uid {os.getuid()}" in message and "424242" in message
    with pytest.raises(ClientError, match="closed the connection"):
        c.receive()
    assert server.stats.refused == 1
    assert f"refused pid {os.getpid()} uid {os.getuid()}" in caplog.text
    assert "is not allowed to command darwind" in caplog.text
    c.close()


PEER_SCRIPT = """
import socket, sys
s = socket.socket(socket.AF_UNIX)
s.settimeout(5)
try:
    s.connect(sys.argv[1])
except OSError as e:
    print("connect:", e.strerror)
    raise SystemExit
print(s.recv(4096).decode().strip())
"""


@needs_root
@pytest.mark.parametrize("groups,allowed,expect", [
    ((PEER_GROUP,), frozenset({PEER_GROUP}), '"method":"hello"'),   # a member: served
    ((), frozenset({PEER_GROUP}), "connect: Permission denied"),     # the file mode stops it
    ((PEER_GROUP,), frozenset({424243}), "permission denied: uid 65534"),  # the allow-list does
])
def test_peers_are_checked_with_their_supplementary_groups(make_server, shared_dir, groups,
                                                           allowed, expect):
    run = os.path.join(shared_dir, "run")
    os.mkdir(run, 0o750)
    os.chown(run, 0, PEER_GROUP)
    server = make_server(path=os.path.join(run, "control.sock"), allow_uids=frozenset(),
                         allow_gids=allowed)
    os.chown(server.config.path, 0, PEER_GROUP)
    result = as_nobody(["-c", PEER_SCRIPT, server.config.path], groups)
    assert expect in result.stdout, (result.stdout, result.stderr)
