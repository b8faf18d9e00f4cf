"""`agv-fleet plan`: JSON schema, exit codes and every Nav2 error code."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from agv_fleet.cli import main
from formation_planner.maps import package_map

SIMPLE = str(package_map("benchmarks/paper/paper-simple-10x10.map"))


def run_json(capsys, *args: str) -> tuple[int, dict]:
    rc = main(["plan", "--json", *args])
    out = capsys.readouterr().out
    return rc, json.loads(out)


def test_plan_json_schema_and_exact_optimum(capsys):
    rc, out = run_json(capsys, "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5", "--planner", "astar")
    assert rc == 0
    for key in ("planner", "ok", "error_code", "error", "message", "length_m", "path", "iterations",
                "best_iteration", "time_s", "history", "optimum_m"):
        assert key in out
    assert out["ok"] is True and out["error_code"] == 0 and out["error"] == "NONE"
    np.testing.assert_allclose(out["length_m"], 9 * math.sqrt(2), atol=1e-6)
    assert out["path"][0] == [0.5, 0.5] and out["path"][-1] == [9.5, 9.5]


def test_plan_apf_aco_reports_iterations(capsys):
    rc, out = run_json(capsys, "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5",
                       "--seed", "3", "--ants", "10", "--iterations", "5")
    assert rc == 0 and out["planner"] == "apf-aco"
    assert out["iterations"] == 5 and 1 <= out["best_iteration"] <= 5
    assert len(out["history"]) == 5
    assert out["length_m"] >= out["optimum_m"] - 1e-9


def test_plan_smooth_is_not_longer(capsys):
    rc, out = run_json(capsys, "--map", "warehouse", "--start", "1.8,48.5", "--goal", "49.5,0.5",
                       "--planner", "astar", "--smooth")
    assert rc == 0 and out["smoothed"] is True
    assert out["length_m"] <= out["grid_length_m"] + 1e-9


@pytest.mark.parametrize(
    ("start", "goal", "code", "name"),
    [
        ("-3,0.5", "9.5,9.5", 203, "START_OUTSIDE_MAP"),
        ("0.5,0.5", "9.5,12", 204, "GOAL_OUTSIDE_MAP"),
        ("1.5,8.5", "9.5,9.5", 205, "START_OCCUPIED"),
        ("0.5,0.5", "1.5,8.5", 206, "GOAL_OCCUPIED"),
        ("nan,0.5", "9.5,9.5", 203, "START_OUTSIDE_MAP"),
    ],
)
def test_plan_error_codes(capsys, start, goal, code, name):
    # a negative coordinate is a value, not an option
    rc, out = run_json(capsys, "--map", SIMPLE, "--start", start, "--goal", goal)
    assert rc == 1
    assert out["ok"] is False and out["error_code"] == code and out["error"] == name
    assert out["path"] == [] and out["message"]


def test_plan_no_valid_path(tmp_path, capsys):
    walled = tmp_path / "walled.map"
    rows = ["....@...", "....@...", "....@...", "....@..."]
    walled.write_text("type octile\nheight 4\nwidth 8\nmap\n" + "\n".join(rows) + "\n")
    for planner in ("astar", "apf-aco"):
        rc, out = run_json(capsys, "--map", str(walled), "--start", "0.5,0.5", "--goal", "7.5,3.5",
                           "--planner", planner)
        assert rc == 1 and out["error_code"] == 208 and out["error"] == "NO_VALID_PATH"


def test_plan_bad_usage_exit_2(tmp_path, capsys):
    assert main(["plan", "--map", str(tmp_path / "missing.yaml"), "--start", "0,0", "--goal", "1,1"]) == 2
    assert "bad map" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["plan", "--start", "1;2", "--goal", "1,1"])
    assert exc.value.code == 2
    assert main(["plan", "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5", "--planner", "astar",
                 "--ants", "3"]) == 2


def test_plan_human_summary_prints_optimum(capsys):
    rc = main(["plan", "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5", "--planner", "astar"])
    assert rc == 0
    assert "exact optimum 12.7279" in capsys.readouterr().out


def test_a_ros_command_without_ros_says_how_to_get_it(monkeypatch, capsys):
    """Issue 15 item 6: on a Python without rclpy (3.12 before sourcing a
    system ROS 2) a command that needs ROS exits 2 with the way out, not a
    traceback; the pure commands (plan) still work there."""
    import sys

    from agv_fleet import cli

    monkeypatch.setitem(sys.modules, "rclpy", None)  # import rclpy -> ModuleNotFoundError
    assert cli.main(["demo", "--out", "/nonexistent/never-written"]) == 2
    err = capsys.readouterr().err
    assert "needs ROS 2 Jazzy (rclpy is missing)" in err and "source /opt/ros/jazzy/setup.bash" in err


@pytest.mark.parametrize("bad", ["0", "-1", "nan"])
def test_plan_refuses_a_time_budget_that_is_not_positive(capsys, bad):
    rc = main(["plan", "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5", "--max-planning-time", bad])
    assert rc == 2
    assert "--max-planning-time must be > 0 s" in capsys.readouterr().err


def test_plan_with_a_generous_time_budget_reports_no_timeout(capsys):
    rc, out = run_json(capsys, "--map", SIMPLE, "--start", "0.5,0.5", "--goal", "9.5,9.5", "--seed", "1",
                       "--max-planning-time", "600")
    assert rc == 0 and out["timed_out"] is False and out["coarse_factor"] == 1
