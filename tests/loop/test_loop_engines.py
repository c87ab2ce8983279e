"""The loop's gait engines on their own (darwind.loop.engines): the step, its record, a switch."""

from __future__ import annotations

import logging

import pytest

from darwind.loop.engines import Engines, held_text

DT = 0.008


def test_an_unknown_engine_is_refused_naming_the_engines() -> None:
    with pytest.raises(ValueError, match="engines: cpg, zmp"):
        Engines("table1", "hoap", DT)


def test_a_cpg_walk_records_its_regulation_events_for_one_cycle_only() -> None:
    engines = Engines("table1", "cpg", DT)
    assert engines.regulating == bool(engines.cpg.get("regulation"))
    engines.cpg.set("regulation", True)
    engines.current.start()
    seen = 0
    for k in range(int(4.0 / DT)):   # ground contact at every step: the touch-down resets
        load = 20.0 if (k // 60) % 2 else 0.0
        targets = engines.step(DT, load, 20.0 - load)
        assert len(targets) == 12 and engines.cpu >= 0.0
        seen |= engines.events
        engines.cycle_done()
        assert engines.events == 0 and engines.cpu == 0.0
    assert seen, "four seconds of alternating contact produced no regulation event"


def test_a_switch_puts_the_new_engine_in_use_standing_and_says_so(caplog) -> None:
    engines = Engines("table1", "cpg", DT)
    engines.zmp.start()
    with caplog.at_level(logging.INFO, logger="darwind.loop"):
        engines.switch("zmp")
    assert engines.current is engines.zmp and engines.code == 1
    assert not engines.zmp.walking and engines.zmp.stopped
    assert not engines.regulating and engines.held() == []
    assert "gait engine: ZMP walker" in caplog.messages


def test_a_zmp_walk_past_its_step_limit_is_reported_once_and_kept_for_status(caplog) -> None:
    engines = Engines("table1", "zmp", DT)
    zmp = engines.zmp
    zmp.set("max_step_x", 0.01)   # a 1 cm step cannot carry the default 0.089 m/s
    zmp.start()
    with caplog.at_level(logging.INFO, logger="darwind.loop"):
        for _ in range(int(3.0 / DT)):
            engines.step(DT, 10.0, 10.0)
    warned = [m for m in caplog.messages if m.startswith("ZMP walker:")]
    assert len(warned) == 1 and "max_step_x/y/yaw" in warned[0]
    assert engines.held() == held_text((), False, True)
