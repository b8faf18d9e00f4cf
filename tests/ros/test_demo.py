"""The whole warehouse case (paper Figs. 8-9): every node in its own process,
lock-step, through ``agv-fleet demo``."""

from __future__ import annotations

import json
import os

from agv_fleet import demo


def test_warehouse_demo_arrives_without_collision(tmp_path):
    out = tmp_path / "demo"
    rc = demo.main(["--out", str(out), "--timeout", "300", "--wall-timeout", "240",
                    "--domain-id", os.environ["ROS_DOMAIN_ID"], "--progress", "60"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 0, summary
    assert summary["goal_reached"] is True
    assert summary["collisions"] == 0
    assert summary["planner"] == "apf-aco"
    assert summary["path_length_m"] > 67.0  # longer than the straight line (67.7 m minus cell offsets)
    assert summary["formation_rms_error_m"] < 0.3
    assert summary["formation_max_error_m"] < 1.5
    assert max(summary["formation_final_error_m"].values()) <= 0.25
    assert summary["min_wall_clearance_m"] > 0.0
    assert all(v is not None for v in summary["arrival_s"].values())
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert (out / "formation_error.png").stat().st_size > 5_000
