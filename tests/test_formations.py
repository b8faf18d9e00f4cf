"""Several formations in one fleet file (issue 11 item 5): the loader splits
the graph into formations, each gets its own planner and path topic, the
offline runner drives them all at once, and the safety layer alone keeps
them apart (they hear nothing of each other)."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import yaml

from agv_fleet.fleet import FleetError, formation_parameters, load_fleet, node_commands, parse_fleet
from agv_fleet.offline import run_offline

SCENARIOS = pathlib.Path(__file__).resolve().parent.parent / "agv_fleet" / "scenarios"


def _doc(name: str) -> dict:
    return yaml.safe_load((SCENARIOS / name).read_text(encoding="utf-8"))


def _fleet(name: str, **control):
    doc = _doc(name)
    doc["control"].update(control)
    return parse_fleet(doc, SCENARIOS, name)


def test_formations_are_the_connected_parts_of_the_graph():
    fleet = load_fleet(SCENARIOS / "crossing.yaml")
    assert [f.leader.name for f in fleet.formations] == ["agv1", "agv4"]
    assert [f.names for f in fleet.formations] == [["agv1", "agv2", "agv3"], ["agv4", "agv5", "agv6"]]
    assert fleet.formation_of("agv6").leader.name == "agv4"
    p = formation_parameters(fleet, "agv5")  # a node knows its own formation only
    assert p["agents"] == ["agv4", "agv5", "agv6"] and p["leader"] == "agv4"
    assert p["edges"] == ["agv5<-agv4", "agv6<-agv5"]
    assert p["slots"] == [0.0, 0.0, -1.2, 0.0, -2.4, 0.0]
    assert p["path_topic"] == "/agv4/leader_path"


def test_one_planner_per_formation_in_its_leaders_namespace(tmp_path):
    specs = node_commands(load_fleet(SCENARIOS / "crossing.yaml"), tmp_path)
    assert [s.name for s in specs][:3] == ["agv_sim", "agv1/planner", "agv4/planner"]
    argv = specs[2].argv
    assert argv[argv.index("__ns:=/agv4") - 1] == "-r" and "map:=/map" in argv  # one /map for all
    params = yaml.safe_load(pathlib.Path(specs[2].params_file).read_text())
    assert params["/agv4/planner"]["ros__parameters"]["leader"] == "agv4"
    # one formation keeps the names every single-formation tool knows
    single = node_commands(load_fleet(SCENARIOS / "uturn.yaml"), tmp_path / "single")
    assert single[1].name == "planner" and "__ns:=/" in single[1].argv and "map:=/map" not in single[1].argv


def test_hold_until_path_must_name_the_fleets_path_topics():
    doc = _doc("crossing.yaml")
    doc["sim"]["hold_until_path"] = "/leader_path"  # copied from a one-formation fleet
    with pytest.raises(FleetError, match=r"^sim\.hold_until_path: '/leader_path' is not a path topic of this "
                                         r"fleet; its planners publish /agv1/leader_path, /agv4/leader_path"):
        parse_fleet(doc, SCENARIOS)


def test_each_formations_slots_are_checked_round_its_own_leader():
    doc = _doc("crossing.yaml")
    doc["agvs"][4]["slot"] = [-1.2, 0.8]  # agv2's slot too, but in the other formation: fine
    parse_fleet(doc, SCENARIOS)
    doc["agvs"][4]["slot"] = [-3.5, 0.0]  # behind agv4 (it faces south): (20.5, 43.5), inside a shelf
    with pytest.raises(FleetError, match=r"^agvs\[4\]\.slot: agv5's slot around the leader's start pose"):
        parse_fleet(doc, SCENARIOS)


@pytest.fixture(scope="module")
def meeting_runs():
    """The two meeting scenarios with the safety layer on and off."""
    return {(name, on): run_offline(_fleet(name, safety=on), t_max_s=300.0 if on else 60.0)
            for name in ("crossing.yaml", "head_on.yaml") for on in (True, False)}


@pytest.mark.parametrize("name", ["crossing.yaml", "head_on.yaml"])
def test_formations_that_meet_collide_without_the_layer(meeting_runs, name):
    run = meeting_runs[(name, False)]
    first = run.collisions[0]
    a, b = run.formations
    # the first collision is between the two formations, not within one
    assert {first.agv in a.members, first.other in a.members} == {True, False}
    assert first.other in b.members or first.agv in b.members


@pytest.mark.parametrize("name", ["crossing.yaml", "head_on.yaml"])
def test_with_the_layer_both_formations_arrive_without_touching(meeting_runs, name):
    run = meeting_runs[(name, True)]
    assert run.collisions == []
    assert [f.reached for f in run.formations] == [True, True]
    assert run.reached and run.t_reached == max(f.t_reached for f in run.formations)
    p = run.pose[:, :, :2]
    a, b = (f.members for f in run.formations)
    gap = np.hypot(*(p[:, a, None, :] - p[:, None, b, :]).transpose(3, 0, 1, 2)).min() - 2 * run.radius_m
    assert gap > 0.0
    assert run.safety_steps.sum() > 0  # the layer acted


def test_head_on_is_resolved_by_a_replan(meeting_runs):
    run = meeting_runs[("head_on.yaml", True)]
    assert run.stalls.sum() >= 1 and len(run.replans) >= 1 and all(r.ok for r in run.replans)


def test_a_u_turn_keeps_the_slots_apart():
    run = run_offline(load_fleet(SCENARIOS / "uturn.yaml"))
    assert run.reached and run.collisions == []
    p = run.pose[:, :, :2]
    # the two outer slots (2.4 m apart) never swap through each other: they stay near the pair distance (1 m)
    assert np.hypot(*(p[:, 1] - p[:, 2]).T).min() > 0.9
    heading = run.pose[-1, 0, 2]
    assert abs(np.angle(np.exp(1j * (heading - np.pi)))) < 0.5  # it did turn round


def test_bench_safety_reports_each_formation(capsys):
    from agv_fleet import bench_safety

    assert {p.stem for p in bench_safety.scenario_files()} >= {"crossing", "head_on", "parked_aisle", "uturn"}
    row = bench_safety.run_one((str(SCENARIOS / "uturn.yaml"), True, 60.0))
    assert row["reached"] is True and row["collisions"] == 0 and row["first_collision"] is None
    assert list(row["formations"]) == ["agv1"] and row["formations"]["agv1"]["reached"] is True
    assert row["min_gap_m"] > 0.1  # the line abreast keeps the layer's margin (0.1 m) between discs in the turn
    assert bench_safety.main([str(SCENARIOS / "missing.yaml")]) == 2
    assert "no such fleet file" in capsys.readouterr().err
