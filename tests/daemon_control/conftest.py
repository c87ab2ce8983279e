"""One real daemon per test module, on the simulated robot, with a calibration file to reload."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

import pytest

from daemon_helpers import running, settle_idle
from darwind.control.ctl import Client
from darwind.testing import Daemon

# The per-robot calibration the daemon starts with: the stock gyro bias, given explicitly so
# that calibration.reload has a file to re-read and a value to change.
CALIBRATION = "imu:\n  gyro_bias_counts: {x: 512.0, y: 512.0, z: 512.0}\n"


@pytest.fixture(scope="module")
def daemon() -> Iterator[Daemon]:
    """`darwind run --sim --socket … --record … --calibration …`, standing; SIGTERM and exit 0
    checked when the module is done.

    Its directory is one other users can traverse (pytest's tmp root is 0700), so that a test can
    connect as another user; the socket's own 0750 directory still keeps them out.
    """
    directory = Path(tempfile.mkdtemp(prefix="darwind-test-", dir="/tmp"))
    os.chmod(directory, 0o711)
    calibration = directory / "robot.yaml"
    calibration.write_text(CALIBRATION)
    try:
        with running(directory, "--calibration", str(calibration)) as d:
            yield d
    finally:
        shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture
def rpc(daemon: Daemon) -> Iterator[Client]:
    """A connection to the daemon, standing idle when the test starts."""
    with daemon.client() as connection:
        settle_idle(connection)
        yield connection


@pytest.fixture
def calibration_file(daemon: Daemon) -> Iterator[Path]:
    """The daemon's --calibration file, restored (and reloaded) after the test."""
    path = daemon.directory / "robot.yaml"
    yield path
    path.write_text(CALIBRATION)
    with daemon.client() as connection:
        connection.call("calibration.reload")
