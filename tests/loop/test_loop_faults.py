"""Fault bookkeeping: bits and reasons together, one log line per change."""

from __future__ import annotations

import logging

import pytest

from darwind.loop.faults import EYE_FAULTS, WALK_BLOCKERS, Faults
from darwind.telemetry.record import FAULT_BITS


def test_a_fault_is_logged_when_it_comes_up_or_its_reason_changes_and_when_it_clears(
        caplog: pytest.LogCaptureFixture) -> None:
    faults = Faults()
    with caplog.at_level(logging.INFO, logger="darwind.loop"):
        faults.raise_("stale_device", "no answer from device(s) 7")
        faults.raise_("stale_device", "no answer from device(s) 7")    # every cycle: silent
        faults.raise_("stale_device", "no answer from device(s) 7, 8")
        faults.clear("stale_device")
        faults.clear("stale_device")                                   # not up: silent
    assert [r.getMessage() for r in caplog.records] == [
        "fault stale_device: no answer from device(s) 7",
        "fault stale_device: no answer from device(s) 7, 8",
        "fault stale_device cleared"]
    assert caplog.records[0].name == "darwind.loop"   # the loop's log lines keep their name
    assert faults.bits == 0 and faults.text == {}


def test_bits_and_reasons_stay_together_in_the_order_faults_came_up() -> None:
    faults = Faults()
    faults.raise_("fall", "fallen forward")
    faults.raise_("estop", "emergency stop requested")
    faults.raise_("fall", "fallen backward")
    assert faults.bits == FAULT_BITS["fall"] | FAULT_BITS["estop"]
    assert faults.describe() == "fall: fallen backward; estop: emergency stop requested"
    assert faults.bits & WALK_BLOCKERS
    faults.clear("fall")
    assert faults.describe() == "estop: emergency stop requested"
    assert not faults.bits & EYE_FAULTS, "the estop has an eye colour of its own (safe)"
    with pytest.raises(KeyError):
        faults.raise_("no_such_fault", "")
