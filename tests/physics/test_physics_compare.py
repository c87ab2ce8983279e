"""`darwind experiment compare-zmp` on a reduced plan: both engines walk through the daemon,
every walk gets a row of the comparison's figures, the step costs are timed in the loop and
alone, and the four plots are written. The gait itself is the model's and is reported in
docs/experiments.md; what is checked here is that each figure is measured, and where it must
be, what it is."""

from __future__ import annotations

import csv
import math
import os

import pytest

pytest.importorskip("mujoco")

from darwind.experiments import compare  # noqa: E402
from darwind.experiments.harness import Options  # noqa: E402

pytestmark = pytest.mark.physics

PLAN = compare.Plan(2.6, (11.0,), (0.089,), (0.03,), 1000)


def _rows(path: str) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_compare_walks_both_engines_and_writes_the_figures(tmp_path) -> None:
    lines = compare.run(PLAN, Options("table3", str(tmp_path)))
    for name in ("", "-joints", "-fsr", "-feet"):
        assert os.path.getsize(tmp_path / f"experiment-compare-zmp{name}.png") > 1000
    rows = _rows(str(tmp_path / "experiment-compare-zmp.csv"))
    walks = [(r["engine"], r["sweep"]) for r in rows]
    assert walks == [("cpg", "forward"), ("zmp", "forward"), ("zmp", "longest"),
                     ("zmp", "sideways"), ("zmp", "matched")]
    for r in rows:
        assert r["fell_at_s"] == "", r          # none of these falls in 4.6 s
        assert float(r["work_j"]) > 0.0 and float(r["work_drive_j"]) > float(r["work_j"])
        assert float(r["steps"]) >= 2 and float(r["gait_us_median"]) > 0.0
    cpg, zmp, longest, side, _ = rows
    # the ZMP walker at the paper's conditions: its planned 1.28 s cycle and 0.057 m steps
    # (the body makes 0.052), straight; its side steps go sideways, not forward
    assert float(zmp["touchdown_period_s"]) == pytest.approx(1.28, abs=0.02)
    assert 0.045 < float(zmp["step_m"]) < 0.06 and abs(float(zmp["yaw_rate_deg_s"])) < 1.0
    assert float(zmp["com_back_mm_per_step"]) < 0.5
    assert float(side["lateral_step_m"]) > 0.03 and abs(float(side["step_m"])) < 0.005
    assert math.isnan(float(side["work_j_per_m"]))      # no metres walked forward
    assert float(longest["step_m"]) > float(zmp["step_m"])
    # the CPG at Table 3: its 1.28 s period (2 pi / 4.9), and no sideways step
    assert float(cpg["touchdown_period_s"]) == pytest.approx(1.28, abs=0.05)
    assert float(cpg["lateral_step_m"]) < 0.01
    costs = _rows(str(tmp_path / "experiment-compare-zmp-cpu.csv"))
    assert [(c["engine"], c["where"]) for c in costs] == [
        ("cpg", "loop"), ("zmp", "loop"), ("cpg", "alone"), ("zmp", "alone")]
    assert all(float(c["mean_us"]) > 0.0 for c in costs)
    assert any(line.startswith("zmp: largest lateral step") for line in lines)
    assert any("the CPG has no sideways step" in line for line in lines)
