"""The spec file of a process hosting several formation nodes: common parameters written once."""

from __future__ import annotations

import re

import pytest
import yaml

from agv_ros.host_specs import HostSpecError, dump_host_specs, load_host_specs


def _specs(n: int) -> list[dict]:
    agents = [f"agv{i + 1}" for i in range(n)]
    slots = [float(v) for i in range(n) for v in (-1.0 * i, 0.0)]
    return [{"namespace": f"/{a}", "parameters": {"agent": a, "role": "leader" if a == "agv1" else "follower",
                                                  "agents": agents, "slots": slots, "use_sim_time": True}}
            for a in agents]


def test_the_shared_parameters_are_written_once_and_read_back_into_every_node():
    specs = _specs(40)
    text = dump_host_specs(specs)
    doc = yaml.safe_load(text)
    assert sorted(doc["common"]) == ["agents", "slots", "use_sim_time"]  # agent and role differ
    assert doc["nodes"][1] == {"namespace": "/agv2", "parameters": {"agent": "agv2", "role": "follower"}}
    assert load_host_specs(text) == specs
    per_node = yaml.safe_dump([{**n, "parameters": {k: list(v) if isinstance(v, list) else v  # no aliases
                                                    for k, v in n["parameters"].items()}} for n in specs])
    assert len(text) < len(per_node) / 10  # the formation-wide arrays once, not 40 times


def test_a_list_of_nodes_is_read_as_before_and_one_node_has_no_common_part():
    specs = _specs(2)
    assert load_host_specs(yaml.safe_dump(specs)) == specs
    one = _specs(1)
    assert yaml.safe_load(dump_host_specs(one))["common"] == {}
    assert load_host_specs(dump_host_specs(one)) == one


@pytest.mark.parametrize(("text", "words"), [
    ("[unclosed", "not YAML"),
    ("", "no nodes"),
    ("{common: {}, nodes: []}", "no nodes"),
    ("{common: {}, nodez: []}", "unknown key"),
    ("{common: [1], nodes: [{namespace: /a}]}", "'common' must map"),
    ("[{parameters: {}}]", "node 0 must be a mapping with a 'namespace'"),
    ("[{namespace: /a, parameters: [1]}]", "node 0 (/a): 'parameters' must be a mapping"),
])
def test_a_bad_spec_file_is_refused_with_its_name(text, words):
    with pytest.raises(HostSpecError, match=re.escape(words)) as info:
        load_host_specs(text, "hosts.yaml")
    assert str(info.value).startswith("hosts.yaml: ")
