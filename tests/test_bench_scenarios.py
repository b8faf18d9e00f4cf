"""Tests of ``agv-fleet bench scenarios`` (offline only, no ROS)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from agv_fleet import bench_scenarios as bs
from agv_fleet.fleet import parse_fleet


@pytest.mark.parametrize("index", [0, 1, 2, 7])
def test_generator_is_deterministic_and_loads(index: int) -> None:
    """The same (seed, index) gives the same fleet; it loads, also after a YAML round trip."""
    map_name = bs.MAPS[index % len(bs.MAPS)]
    a = bs.scenario(3, index, map_name)
    b = bs.scenario(3, index, map_name)
    assert a.doc == b.doc and a.meta == b.meta
    assert a.doc != bs.scenario(4, index, map_name).doc
    doc = yaml.safe_load(yaml.safe_dump(a.doc, sort_keys=False, default_flow_style=None))
    assert doc == a.doc
    fleet = parse_fleet(doc)
    assert set(a.doc) == {"map", "planner", "control", "sim", "agvs", "graph"}
    assert "inflation_radius" not in a.doc["planner"]
    assert len(fleet.agvs) == a.meta["n_agvs"]
    assert bs.N_MIN <= a.meta["n_agvs"] <= bs.N_MAX
    assert a.meta["shape"] in bs.SHAPES and a.meta["graph"] in bs.GRAPHS


def test_random_fleet_uses_the_rng_only() -> None:
    d1 = bs.random_fleet(np.random.default_rng([5, 1]), "warehouse", turn_slowdown=2.5)
    d2 = bs.random_fleet(np.random.default_rng([5, 1]), "warehouse", turn_slowdown=2.5)
    assert d1 == d2
    assert d1["control"]["turn_slowdown"] == 2.5
    assert d1 == bs.scenario(5, 1, "warehouse", turn_slowdown=2.5).doc


@pytest.mark.parametrize("shape", bs.SHAPES)
@pytest.mark.parametrize("n", [3, 5, 9])
def test_formation_slots_count_and_spacing(shape: str, n: int) -> None:
    slots = bs.formation_slots(shape, n, 1.0, np.random.default_rng(0))
    assert slots.shape == (n, 2)
    assert tuple(slots[0]) == (0.0, 0.0)
    d = np.hypot(*(slots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(n, 1)].min() >= 1.0 - 1e-9


@pytest.mark.parametrize("shape", bs.SHAPES)
def test_each_shape_gives_the_claimed_fleet(shape: str) -> None:
    """A forced shape and size comes out as asked and loads."""
    n = 4
    doc = bs.random_fleet(np.random.default_rng([11, bs.SHAPES.index(shape)]), "warehouse", shape=shape, n_agvs=n)
    assert len(doc["agvs"]) == n
    assert [a["role"] for a in doc["agvs"]] == ["leader"] + ["follower"] * (n - 1)
    slots = np.array([[0.0, 0.0]] + [a["slot"] for a in doc["agvs"][1:]])
    d = np.hypot(*(slots[:, None, :] - slots[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(n, 1)].min() >= 1.0 - 1e-3
    fleet = parse_fleet(doc)
    assert len(fleet.agvs) == n


def test_start_and_goal_rules() -> None:
    """Leader clearance covers the formation; goal far, off cell centres; followers in their slots."""
    from agv_common.clearance import clearance

    for i in range(6):
        sc = bs.scenario(2, i, bs.MAPS[i % 3])
        grid = bs._grid(sc.meta["map"])
        lead = sc.doc["agvs"][0]
        x, y, yaw = lead["start"]
        far = sc.meta["farthest_slot_m"]
        assert clearance(grid, [[x, y]])[0] >= far + bs.AGV_RADIUS_M + bs.START_MARGIN_M - 1e-3
        gx, gy = lead["goal"]
        assert math.hypot(gx - x, gy - y) >= bs.GOAL_MIN_DISTANCE_M - 1e-3
        assert clearance(grid, [[gx, gy]])[0] >= bs.GOAL_CLEARANCE_M - 1e-3
        for a in sc.doc["agvs"][1:]:
            sx, sy = a["slot"]
            want = (x + math.cos(yaw) * sx - math.sin(yaw) * sy, y + math.sin(yaw) * sx + math.cos(yaw) * sy)
            off = math.hypot(a["start"][0] - want[0], a["start"][1] - want[1])
            assert off <= (bs.PERTURB_M if sc.meta["perturbed"] else 0.0) + 1e-3
            assert a["start"][2] == yaw


@pytest.mark.parametrize("kind", bs.GRAPHS)
def test_graphs_listen_to_earlier_agvs(kind: str) -> None:
    names = [f"agv{i + 1}" for i in range(9)]
    g = bs._graph(kind, names, np.random.default_rng(0))
    assert set(g) == set(names[1:])
    for recv, senders in g.items():
        i = names.index(recv)
        assert senders and all(names.index(s) < i for s in senders)
        assert len(senders) <= 3 and len(set(senders)) == len(senders)
    if kind == "star":
        assert all(s == ["agv1"] for s in g.values())
    if kind == "chain":
        assert all(s == [names[names.index(r) - 1]] for r, s in g.items())


def test_reason_lines() -> None:
    assert bs._reason({"plan_ok": False, "plan_error": "NO_VALID_PATH", "plan_message": "m"}).startswith(
        "plan refused: NO_VALID_PATH")
    row = {"plan_ok": True, "collisions": 2, "collision_kinds": ["agv", "wall"],
           "first_collision": {"kind": "wall", "agv": "agv3", "other": None, "t_s": 12.3, "x_m": 1.0, "y_m": 2.0}}
    assert bs._reason(row).startswith("collision: wall agv3 at t=12.3 s")
    row = {"plan_ok": True, "collisions": 0, "reached": False, "t_leader_s": None, "final_goal_distance_m": 3.0,
           "final_worst_error_m": 1.5, "final_worst_agv": "agv2", "t_end_s": 600.0}
    assert bs._reason(row).startswith("not reached (sim-time limit): leader 3.00 m from goal")


def test_main_json(capsys) -> None:
    """Two offline scenarios end to end (the sim-time limit keeps it fast)."""
    code = bs.main(["--count", "2", "--maps", "warehouse", "--json", "--jobs", "1", "--t-max", "60"])
    out = json.loads(capsys.readouterr().out)
    for key in ("scenarios", "reached", "collisions", "rows", "per_map", "per_shape", "failures"):
        assert key in out
    assert out["scenarios"] == 2 and len(out["rows"]) == 2
    assert code == (0 if out["passed"] == 2 else 1) == out["exit_code"]
    for row in out["rows"]:
        assert row["map"] == "warehouse"
        assert row["passed"] == (row["reason"] == "")
        for key in ("n_agvs", "shape", "graph", "plan_ok", "reached", "collisions", "rms_m", "max_m",
                    "oscillation_m", "min_agv_distance_m", "min_wall_clearance_m", "t_reached_s", "t_ratio",
                    "sigma_min"):
            assert key in row


def test_first_runs_the_same_scenarios_as_one_suite(capsys) -> None:
    """``--first I`` runs scenario I itself (the fleet ``scenario(seed, I)``
    draws), so a suite split into parts is the same suite; the SIGTERM
    handler the run installs is put back."""
    import signal

    before = signal.getsignal(signal.SIGTERM)
    bs.main(["--first", "5", "--count", "1", "--maps", "warehouse", "--json", "--jobs", "1", "--t-max", "5"])
    out = json.loads(capsys.readouterr().out)
    assert out["first"] == 5 and [r["index"] for r in out["rows"]] == [5]
    assert out["rows"][0]["fleet"] == bs.scenario(0, 5, "warehouse").doc
    assert signal.getsignal(signal.SIGTERM) is before
