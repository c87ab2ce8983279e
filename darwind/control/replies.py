"""The socket's replies: the loop's outcome records (darwind.loop.commands) in the protocol's
words, arranged and rounded as the method table's examples show them (darwind.control.methods).

The loop answers a command with data; this is the one place that decides what a client reads.
It runs on the server's thread, once the loop has answered, so the loop's cycle does none of it.
"""

from __future__ import annotations

from typing import Any, Callable

from darwind.behaviour.buttons import EVENTS as BUTTON_EVENTS
from darwind.loop.commands import (EngineSet, GettingUp, HeadSet, ModeSet,
                                   MotionStarted, MotionStopped, MotionStopping, PostureSet,
                                   PresetApplied, RegulationSet, SafeNow, Snapshot, TorqueSet,
                                   Walking, WalkSettings)


def status(s: Snapshot) -> dict[str, Any]:
    """`status`'s reply."""
    return {
        "mode": s.mode.value,
        "ready": s.ready,
        "walking": s.walking,
        "stopped": s.stopped,
        "engine": s.engine,
        "preset": s.preset,
        "torque": s.torque,
        "phases": list(s.phases),
        "command": dict(s.command),
        "held": list(s.held),
        "head": list(s.head),
        "feet_n": [round(s.feet_n[0], 2), round(s.feet_n[1], 2)],
        "feet": {"read": s.feet_read, "regulation": s.regulation, "note": s.feet_note},
        "faults": dict(s.faults),
        "motion": {**s.motion, "recover": s.recover},
        "battery": {"volts": None if s.battery_volts is None else round(s.battery_volts, 2),
                    "low": s.battery_low, "cutoff": s.battery_cutoff},
        "buttons": {"enabled": s.buttons_enabled, "selected": s.selected,
                    "modes": list(s.menu), "held": s.buttons_held,
                    "last": BUTTON_EVENTS[s.button_last], "events": s.button_events},
        "leds": {"enabled": s.leds_enabled, **s.leds},
        "cycles": s.cycles,
        "overruns": s.overruns,
        "skipped": s.skipped,
        "lateness_ms": round(s.lateness_s * 1e3, 3),
        "vision_frames": s.vision_frames,
        "bus": dict(s.bus),
    }


def _walking(w: Walking) -> dict[str, Any]:
    return {"walking": w.walking} if w.mode is None else {"walking": w.walking,
                                                          "mode": w.mode.value}


def _mode_set(m: ModeSet) -> dict[str, Any]:
    return {"mode": m.mode.value} if m.then is None else {"mode": m.mode.value,
                                                          "then": m.then.value}


_REPLIES: dict[type, Callable[[Any], Any]] = {
    Snapshot: status,
    Walking: _walking,
    WalkSettings: lambda w: {**w.command, **w.values},
    PresetApplied: lambda p: {**p.command, "preset": p.name},
    EngineSet: lambda e: {"engine": e.engine, "command": dict(e.command)},
    RegulationSet: lambda r: {**r.mechanisms, **r.params},
    ModeSet: _mode_set,
    HeadSet: lambda h: {"pan": h.pan, "tilt": h.tilt},
    TorqueSet: lambda t: {"torque": t.torque, "mode": t.mode.value},
    PostureSet: lambda p: {"posture": p.name},
    SafeNow: lambda s: {"mode": "safe", "safe_state": s.safe_state},
    MotionStarted: lambda m: {"motion": m.name, "mode": "motion", "hold": m.hold},
    MotionStopping: lambda m: {"stopping": m.name, "brake": False},
    MotionStopped: lambda m: {"stopped": m.name, "brake": True, "mode": m.mode.value},
    GettingUp: lambda g: {"mode": "motion", "getup": g.phase},
}


def reply(outcome: Any) -> Any:
    """The reply to a loop's outcome; TypeError for a record this module does not know."""
    try:
        formatted = _REPLIES[type(outcome)]
    except KeyError:
        raise TypeError(f"no reply for the loop's {type(outcome).__name__}") from None
    return formatted(outcome)

