"""agv_fleet.supervision: the policies a fleet file may set, and the
supervisor applying them to real child processes (short Python programs
standing in for nodes)."""

from __future__ import annotations

import sys
import time

import pytest

from agv_fleet.bringup import FleetProcessGroup
from agv_fleet.fleet import NodeSpec
from agv_fleet.supervision import NodePolicy, SupervisionError, Supervisor, parse_supervision

LABELS = ["agv_sim", "planner", "agv1/formation", "agv2/formation"]


def test_defaults_and_overrides():
    sup = parse_supervision(None, LABELS)
    assert sup.policy("agv2/formation") == NodePolicy("respawn", 5, 0.5)
    assert sup.policy("agv4/planner").policy == "respawn" and sup.policy("agv_sim").policy == "respawn"
    sup = parse_supervision({"formation": {"max_restarts": 2}, "nodes": {"agv2/formation": {"policy": "ignore"}}},
                            LABELS)
    assert sup.policy("agv1/formation") == NodePolicy("respawn", 2, 0.5)
    assert sup.policy("agv2/formation").policy == "ignore"


@pytest.mark.parametrize(("raw", "text"), [
    ({"sim": {"policy": "restart"}}, "supervision.sim.policy: must be one of respawn, stop-fleet, ignore"),
    ({"planner": {"policy": "retry"}}, "supervision.planner.policy: must be one of respawn, stop-fleet, ignore"),
    ({"formation": {"max_restarts": -1}}, "supervision.formation.max_restarts: must be an integer >= 0"),
    ({"formation": {"backoff": 60}}, "supervision.formation.backoff: must be a number of seconds in [0, 10]"),
    ({"nodes": {"agv9/formation": {}}}, "supervision.nodes.agv9/formation: no such node"),
    ({"followers": {}}, "supervision.followers: unknown key"),
])
def test_bad_sections_are_refused(raw, text):
    with pytest.raises(SupervisionError) as info:
        parse_supervision(raw, LABELS)
    assert str(info.value).startswith(text), str(info.value)


def _spec(label: str, code: int, run_s: float = 0.0) -> NodeSpec:
    return NodeSpec(label, [sys.executable, "-c", f"import sys, time; time.sleep({run_s}); sys.exit({code})"], env={})


def _run(group, sup, until_s: float = 10.0):
    lines: list[str] = []
    supervisor = Supervisor(group, sup, lines.append, lambda: 12.5)
    end = time.monotonic() + until_s
    why = None
    while time.monotonic() < end and why is None:
        why = supervisor.check()
        time.sleep(0.02)
    return supervisor, why, lines


def test_respawn_up_to_the_limit_then_stop(tmp_path):
    sup = parse_supervision({"formation": {"max_restarts": 2, "backoff": 0.05}}, LABELS)
    group = FleetProcessGroup([_spec("agv1/formation", 3)], stream=None, log_dir=tmp_path).start()
    try:
        supervisor, why, lines = _run(group, sup)
    finally:
        group.stop()
    assert why == "agv1/formation exited with code 3 after 2 restarts (max_restarts 2)"
    assert supervisor.restarts == {"agv1/formation": 2}
    assert [e["event"] for e in supervisor.events] == ["exit", "restart", "exit", "restart", "give-up"]
    assert all(e["sim_time_s"] == 12.5 for e in supervisor.events)
    assert lines[0] == ("[supervisor] agv1/formation exited with code 3; restarting in 0.05 s (restart 1 of 2) "
                        "at t=12.50 s")
    assert "restarting in 0.1 s (restart 2 of 2)" in lines[2]  # the back-off doubles


def test_ignore_goes_on_and_stop_fleet_stops(tmp_path):
    sup = parse_supervision({"nodes": {"agv2/formation": {"policy": "ignore"}}, "sim": {"policy": "stop-fleet"}},
                            LABELS)
    group = FleetProcessGroup([_spec("agv2/formation", 0), _spec("agv_sim", -9 % 256, 0.3)], stream=None,
                              log_dir=tmp_path).start()
    try:
        supervisor, why, _ = _run(group, sup)
    finally:
        group.stop()
    assert why == "agv_sim exited with code 247 (policy stop-fleet)"
    assert [(e["node"], e["event"]) for e in supervisor.events] == [("agv2/formation", "ignored"),
                                                                     ("agv_sim", "give-up")]
