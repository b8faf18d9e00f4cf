"""Issue 11 scenarios offline (the nodes' cores, scans and step; see
agv_fleet.offline): the safety layer keeps every AGV clear of what the map
does not show, and costs the shipped demo nothing measurable."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import yaml

from agv_fleet.fleet import load_fleet, parse_fleet
from agv_fleet.offline import agv_distance, run_offline

HERE = pathlib.Path(__file__).resolve().parent
SHIPPED = HERE.parent / "agv_fleet" / "fleets" / "warehouse.yaml"
SCENARIOS = HERE.parent / "agv_fleet" / "scenarios"


def _fleet(path: pathlib.Path, **control):
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    doc.setdefault("control", {}).update(control)
    return parse_fleet(doc, path.parent, str(path))


@pytest.fixture(scope="module")
def parked_runs():
    path = SCENARIOS / "parked_aisle.yaml"
    runs = {on: run_offline(_fleet(path, safety=on), t_max_s=60.0) for on in (True, False)}
    runs["no replan"] = run_offline(_fleet(path, replan_on_stall=False), t_max_s=60.0)
    runs["full"] = run_offline(_fleet(path))  # to the goal (600 s limit)
    return runs


def test_parked_agv_is_in_the_sim_not_in_the_plan(parked_runs):
    run = parked_runs[True]
    np.testing.assert_allclose(run.parked, [[44.5, 27.0]])
    # the planner does not see it: the straight corridor path runs through it
    a, b = run.plan.path[:-1], run.plan.path[1:]
    u = np.clip(np.sum((run.parked[0] - a) * (b - a), axis=1) / np.sum((b - a) ** 2, axis=1), 0.0, 1.0)
    d = np.hypot(*(a + u[:, None] * (b - a) - run.parked[0]).T)  # distance to each segment
    assert d.min() < 0.3


def test_without_the_layer_the_leader_hits_the_parked_agv(parked_runs):
    run = parked_runs[False]
    assert [(c.agv, c.other, c.kind) for c in run.collisions][:1] == [(0, 3, "agv")]


def test_with_the_layer_nobody_touches_it_and_the_stall_is_reported(parked_runs):
    run = parked_runs["no replan"]  # the layer alone: it stops the leader in front of the parked AGV
    assert run.collisions == []
    gap = np.hypot(*(run.pose[:, :, :2] - run.parked[0]).transpose(2, 0, 1)).min() - 2 * run.radius_m
    assert gap >= 0.1 - 0.02  # the margin, to 2 cm (scan noise 1 cm)
    assert run.stalls[0] >= 1 and run.safety_steps[0] > 0
    assert not run.reached and run.replans == []


def test_the_stalled_leader_replans_round_the_parked_agv_and_arrives(parked_runs):
    run = parked_runs["full"]
    assert run.reached and run.collisions == []
    assert len(run.replans) >= 1 and run.replans[0].ok
    # the new path no longer runs through the parked AGV (the first one passed within 0.3 m of its centre)
    path = run.replans[0].path
    a, b = path[:-1], path[1:]
    p = run.parked[0]
    u = np.clip(np.sum((p - a) * (b - a), axis=1) / np.maximum(np.sum((b - a) ** 2, axis=1), 1e-12), 0.0, 1.0)
    assert np.hypot(*(a + u[:, None] * (b - a) - p).T).min() > 0.6
    gap = np.hypot(*(run.pose[:, :, :2] - p).transpose(2, 0, 1)).min() - 2 * run.radius_m
    assert gap >= 0.1 - 0.02


@pytest.fixture(scope="module")
def shipped_runs():
    return {on: run_offline(_fleet(SHIPPED, safety=on)) for on in (True, False)}


def test_shipped_demo_costs_at_most_ten_percent_rms(shipped_runs):
    rms = {}
    for on, run in shipped_runs.items():
        assert run.reached and run.collisions == []
        e = run.errors[:, [i for i in range(len(run.names)) if i != run.leader_index]]
        rms[on] = float(np.sqrt(np.mean(e ** 2)))
    assert rms[True] <= 1.10 * rms[False]
    assert agv_distance(shipped_runs[True]) > 0.6


def test_loader_refuses_bad_parked_entries(tmp_path):
    doc = yaml.safe_load((SCENARIOS / "parked_aisle.yaml").read_text(encoding="utf-8"))
    doc["agvs"][3]["slot"] = [1.0, 0.0]
    with pytest.raises(ValueError, match=r"agvs\[3\]\.slot: a parked AGV has no node"):
        parse_fleet(doc, SHIPPED.parent)
    doc["agvs"][3].pop("slot")
    doc["agvs"][3]["start"] = [44.5, 44.3, 0.0]  # on the leader
    with pytest.raises(ValueError, match=r"agvs\[3\]\.start"):
        parse_fleet(doc, SHIPPED.parent)
    fleet = load_fleet(SCENARIOS / "parked_aisle.yaml")
    assert fleet.names == ["agv1", "agv2", "agv3"] and [a.name for a in fleet.parked] == ["box1"]
