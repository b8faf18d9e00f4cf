"""``agv-fleet chaos``: a fleet with nodes killed at random moments still
arrives (issue 14 item 5), and the kill plan is reproducible."""

from __future__ import annotations

import json
import os
import pathlib

import numpy as np
import pytest

from agv_fleet import chaos


def test_kill_plan_is_seeded_and_covers_every_node():
    labels = ["agv_sim", "planner", "agv1/formation", "agv2/formation"]
    a = chaos.plan_kills(np.random.default_rng(3), 20, 80.0, labels)
    assert a == chaos.plan_kills(np.random.default_rng(3), 20, 80.0, labels)
    assert [t for t, _, _ in a] == sorted(t for t, _, _ in a) and all(5.0 <= t <= 80.0 for t, _, _ in a)
    assert {lab for _, lab, _ in a} == set(labels) and {s for _, _, s in a} == {"SIGKILL", "SIGTERM"}


@pytest.mark.slow
def test_a_short_chaos_run(tmp_path, capsys):
    """3 kills during the shipped demo."""
    fleet = pathlib.Path(chaos.__file__).resolve().parent / "fleets" / "warehouse.yaml"
    rc = chaos.main([str(fleet), "--kills", "3", "--seed", "1", "--no-baseline", "--horizon", "100",
                     "--out", str(tmp_path), "--domain-id", os.environ["ROS_DOMAIN_ID"]])
    report = json.loads((tmp_path / "chaos.json").read_text())
    if rc != 0:  # say where each AGV ended and what the nodes logged last, for a failure seen once
        summary = json.loads((tmp_path / "chaos" / "summary.json").read_text())
        logs = "\n".join(f"---- {f.name} ----\n{f.read_text(errors='replace')[-1500:]}"
                         for f in sorted((tmp_path / "chaos" / "logs").glob("*.log")))
        pytest.fail(f"{report}\nfinal errors {summary.get('formation_final_error_m')}, poses "
                    f"{summary.get('final_poses')}\n{capsys.readouterr().out[-3000:]}\n{logs}")
    assert report["goal_reached"] is True and report["collisions"] == 0 and report["orphans"] == []
    assert len(report["kills"]) == 3 and sum(report["restarts"].values()) == 3


def test_a_named_kill_plan_is_parsed_and_checked():
    labels = ["agv_sim", "planner", "agv1/formation"]
    assert chaos.parse_kill_at(["planner=112", "agv_sim=30.5:SIGTERM"], labels) == \
        [(30.5, "agv_sim", "SIGTERM"), (112.0, "planner", "SIGKILL")]
    for spec, text in [("planner", "expected NODE=T"), ("agv9/formation=3", "no node 'agv9/formation'"),
                       ("planner=soon", "not a number"), ("planner=-1", ">= 0 s"), ("planner=inf", ">= 0 s"),
                       ("planner=3:SIGHUP", "SIGKILL or SIGTERM")]:
        with pytest.raises(ValueError, match=text):
            chaos.parse_kill_at([spec], labels)


def test_a_bad_kill_plan_exits_2_before_any_run(capsys):
    fleet = pathlib.Path(chaos.__file__).resolve().parent / "fleets" / "warehouse.yaml"
    assert chaos.main([str(fleet), "--kill-at", "agv9/formation=3"]) == 2
    assert "no node 'agv9/formation' in this fleet" in capsys.readouterr().err
