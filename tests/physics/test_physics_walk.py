"""The CPG driving the physics body for 10 s: does it stay up, does it go forward.

These are checks of the model, not claims about the real robot. What this model does at its
defaults (12 N m/rad at P = 32, datasheet speed limit, Webots masses), 10 s after a 1 s stand:

- Table 1 (A_compass 8) with the FSR loads fed back (phase regulation on): it stays up but
  creeps (about 5 cm): in double support the lifting foot still carries about half the weight
  at phi = -pi/2, so the stance-to-swing delay (b_del) holds nearly every lift-off.
- Table 2 with regulation off walks about 0.6 m; Table 2 with regulation on falls backward
  after about 4 s; Table 1 with regulation off falls after about 3.5 s.
The outcome is sensitive to the servo stiffness (at 10 N m/rad Table 2 without regulation falls),
so the assertions below hold only what these runs justify.
"""

from __future__ import annotations

import pytest

import darwind.sim.physics  # noqa: F401  (chooses MUJOCO_GL before mujoco is imported)

pytest.importorskip("mujoco")

from physics_helpers import walk  # noqa: E402

from darwind.cpg import load_preset  # noqa: E402

pytestmark = pytest.mark.physics


def _report(label: str, result) -> None:
    fell = "no" if result.fell_at_s is None else f"at {result.fell_at_s:.2f} s"
    print(f"{label}: forward {result.forward_m:+.3f} m, sideways {result.sideways_m:+.3f} m, "
          f"yaw {result.yaw_deg:+.1f} deg, fell {fell}, min upright {result.min_upright:.2f}, "
          f"RTF {result.real_time_factor:.1f} (1 ms physics, 8 ms CPG + FSR reads)")


def test_table1_with_fsr_feedback_stays_up_and_moves_forward():
    params = load_preset("table1")                  # A_compass 8, regulation on
    assert params["A_compass"] == 8 and params["regulation"] is True
    result = walk(params, 10.0)
    _report("Table 1, A_compass 8, loads fed back", result)
    assert result.fell_at_s is None and result.min_upright > 0.8
    assert result.forward_m > 0.0


def test_table2_without_regulation_walks():
    params = dict(load_preset("table2"), regulation=False)
    result = walk(params, 10.0)
    _report("Table 2, regulation off", result)
    assert result.fell_at_s is None and result.min_upright > 0.8
    assert result.forward_m > 0.3
