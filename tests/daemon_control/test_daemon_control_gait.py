"""The gait engine over the socket of a running `darwind run --sim`: `darwinctl gait zmp|cpg`,
refused while walking, walk.set's lateral and the ZMP walker's speeds, each engine's parameters
refused by the other, and the engine in status, the telemetry record and `darwinctl watch`."""

from __future__ import annotations

import io

import pytest

from darwind.control import ctl
from darwind.control.ctl import Client
from darwind.control.jsonrpc import COMMAND_FAILED, RpcError
from darwind.gait import ENGINES
from darwind.testing import Daemon, wait_for

pytestmark = pytest.mark.e2e


def darwinctl(daemon: Daemon, *argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = ctl.main(["--socket", daemon.socket, *argv], out=out, err=err)
    return code, out.getvalue(), err.getvalue()


def stopped(rpc: Client) -> bool:
    status = rpc.call("status")
    return not status["walking"] and status["stopped"]


def test_darwinctl_gait_switches_while_standing_and_is_refused_while_walking(
        daemon: Daemon, rpc: Client) -> None:
    assert rpc.call("status")["engine"] == "cpg"            # daemon.yaml's
    code, out, err = darwinctl(daemon, "gait", "zmp")
    assert code == 0, err
    assert "engine" in out and "zmp" in out and "vx" in out
    status = rpc.call("status")
    assert status["engine"] == "zmp" and set(status["command"]) == {
        "compass", "turn", "lateral", "vx", "vy", "vyaw"}
    wait_for(lambda: ENGINES[daemon.records()["engine"][-1]] == "zmp", 5.0,
             "the record naming the ZMP walker")

    code, out, err = darwinctl(daemon, "walk", "--lateral", "0.02", "--vx", "0.0")
    assert code == 0, err
    assert rpc.call("status")["command"]["vy"] == 0.02
    rpc.call("walk.start")
    code, out, err = darwinctl(daemon, "gait", "cpg")
    assert code == ctl.EXIT_ERROR and out == ""
    assert "cannot switch gait engines while walking: the ZMP walker is walking" in err
    with pytest.raises(RpcError) as refused:
        rpc.call("walk.set", {"omega": 5.0})
    assert refused.value.code == COMMAND_FAILED
    assert "omega is a parameter of the CPG, not of the ZMP walker in use" in \
        refused.value.message
    code, out, _ = darwinctl(daemon, "watch", "--count", "1")
    assert code == 0 and out.startswith("mode walk (zmp) | ") and "lateral +0.020" in out

    rpc.call("walk.stop")
    wait_for(lambda: stopped(rpc), 15.0, "the ZMP walker to stop")
    code, out, err = darwinctl(daemon, "gait", "cpg")
    assert code == 0, err
    with pytest.raises(RpcError) as refused:
        rpc.call("walk.set", {"lateral": 0.02})
    assert "the CPG cannot step sideways" in refused.value.message
    assert rpc.call("walk.set", {"compass": 8})["compass"] == 8.0
    assert rpc.call("status")["engine"] == "cpg"
