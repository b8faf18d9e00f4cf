"""Which nodes a command starts and under which prefix (agv_fleet/placement.py),
and ``agv-fleet up --only / --launch-prefix / --list-nodes``."""

from __future__ import annotations

import pathlib

import pytest

from agv_fleet import bringup
from agv_fleet.fleet import load_fleet, node_commands
from agv_fleet.placement import PlacementError, apply_launch_prefixes, parse_launch_prefix, select_nodes

SHIPPED = pathlib.Path(bringup.__file__).resolve().parent / "fleets" / "warehouse.yaml"


@pytest.fixture
def specs(tmp_path):
    return node_commands(load_fleet(SHIPPED), tmp_path)


def test_only_keeps_the_matching_nodes_in_start_order(specs):
    kept = select_nodes(specs, "agv3/formation, agv_sim,agv[12]/*")
    assert [s.name for s in kept] == ["agv_sim", "agv1/formation", "agv2/formation", "agv3/formation"]
    assert [s.name for s in select_nodes(specs, "planner")] == ["planner"]


@pytest.mark.parametrize(("only", "message"), [
    ("agv9/*", "'agv9/*' matches no node of this fleet (its nodes: agv_sim, planner, agv1/formation"),
    (" , ", "no node pattern given"),
])
def test_only_refuses_a_pattern_that_matches_nothing(specs, only, message):
    with pytest.raises(PlacementError, match=message.replace("*", r"\*").replace("(", r"\(")):
        select_nodes(specs, only)


def test_a_launch_prefix_goes_in_front_of_the_first_and_the_restart_command(specs):
    out = apply_launch_prefixes(specs, ["agv_sim,*/formation=ip netns exec 'host 2'"])
    by = {s.name: s for s in out}
    assert by["agv_sim"].argv[:4] == ["ip", "netns", "exec", "host 2"]
    assert by["agv_sim"].argv[4:] == specs[0].argv
    assert by["agv_sim"].restart_argv[:4] == ["ip", "netns", "exec", "host 2"]
    assert by["agv_sim"].restart_argv[-1] == "resume:=true"
    assert by["agv2/formation"].argv[:4] == ["ip", "netns", "exec", "host 2"]
    assert by["agv2/formation"].restart_argv == []  # restarted with its (prefixed) first command
    assert by["planner"].argv == specs[1].argv  # not matched: unchanged
    assert specs[0].argv[0] != "ip"  # the input specs are not modified


@pytest.mark.parametrize(("rule", "message"), [
    ("agv_sim", "expected PATTERNS=COMMAND"),
    ("agv_sim=", "no command after '='"),
    ("=nice", "no node pattern given"),
    ("agv_sim=nice 'x", "No closing quotation"),
])
def test_a_malformed_launch_prefix_says_what_is_wrong(rule, message):
    with pytest.raises(PlacementError, match=message):
        parse_launch_prefix(rule)


def test_a_node_matched_by_two_prefixes_is_refused(specs):
    with pytest.raises(PlacementError, match="agv2/formation is matched by two launch prefixes"):
        apply_launch_prefixes(specs, ["agv*=nice", "agv2/formation=taskset -c 1"])


def test_up_lists_the_nodes_and_refuses_bad_placement_before_starting_anything(capsys):
    assert bringup.main([str(SHIPPED), "--list-nodes"]) == 0
    assert capsys.readouterr().out.split() == ["agv_sim", "planner", "agv1/formation", "agv2/formation",
                                               "agv3/formation"]
    assert bringup.main([str(SHIPPED), "--only", "nobody"]) == 2
    assert "--only: 'nobody' matches no node" in capsys.readouterr().err
    assert bringup.main([str(SHIPPED), "--launch-prefix", "planner"]) == 2
    assert "expected PATTERNS=COMMAND" in capsys.readouterr().err
