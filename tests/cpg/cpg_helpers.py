"""Shared helpers for the CPG tests."""

from __future__ import annotations

from darwind.cpg import Cpg, load_preset

DT = 0.008  # the loop's step


def run(cpg: Cpg, seconds: float, load_left: float = 0.0, load_right: float = 0.0) -> None:
    """Step cpg for seconds with constant loads."""
    for _ in range(round(seconds / DT)):
        cpg.step(DT, load_left, load_right)


def open_loop(**overrides: float | bool) -> dict:
    """Table 2's parameters with phase regulation off, and any overrides."""
    params = load_preset("table2")
    params["regulation"] = False
    params.update(overrides)
    return params
