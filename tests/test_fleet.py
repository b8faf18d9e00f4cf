"""Fleet files: the example loads; every invalid case is refused naming its key."""

from __future__ import annotations

import copy
import pathlib

import pytest
import yaml

from agv_fleet.fleet import FleetError, load_fleet, node_commands, parse_fleet, startup_timeout
from agv_ros.host_specs import load_host_specs
from formation_planner.maps import package_map

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "agv_fleet" / "fleets" / "example.yaml"


@pytest.fixture(scope="module")
def example_doc() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


def test_example_loads():
    fleet = load_fleet(EXAMPLE)
    assert fleet.names == ["agv1", "agv2", "agv3"]
    assert fleet.leader.name == "agv1" and fleet.leader.goal == (49.5, 0.5)
    assert fleet.agv("agv2").start == (1.5, 49.5, 0.0)
    assert fleet.edges == ["agv2<-agv1", "agv3<-agv1", "agv3<-agv2"]
    assert pathlib.Path(fleet.map_yaml) == package_map("warehouse")


def test_node_commands_write_params_files(tmp_path):
    fleet = load_fleet(EXAMPLE)
    specs = node_commands(fleet, tmp_path)
    assert [s.name for s in specs] == ["agv_sim", "planner", "agv1/formation", "agv2/formation", "agv3/formation"]
    by = {s.name: s for s in specs}
    f2 = by["agv2/formation"]
    assert f2.argv[1:3] == ["-m", "agv_ros.formation_node"]
    assert f2.argv[f2.argv.index("--params-file") + 1] == f2.params_file
    assert "__ns:=/agv2" in f2.argv and "use_sim_time:=true" in f2.argv
    doc = yaml.safe_load(pathlib.Path(f2.params_file).read_text())
    p = doc["/agv2/formation"]["ros__parameters"]
    assert p["role"] == "follower" and p["leader"] == "agv1"
    assert p["slots"] == [0.0, 0.0, -0.3, 1.0, -1.3, 0.0]
    assert p["edges"] == ["agv2<-agv1", "agv3<-agv1", "agv3<-agv2"]
    assert p["startup_timeout_s"] == 60.0  # a process that hears nothing exits to be started again
    sim = yaml.safe_load(pathlib.Path(by["agv_sim"].params_file).read_text())["/agv_sim"]["ros__parameters"]
    assert sim["start_poses"] == [1.8, 48.5, 0.0, 1.5, 49.5, 0.0, 0.5, 48.5, 0.0]
    assert all(isinstance(v, float) for v in sim["start_poses"])
    pl = yaml.safe_load(pathlib.Path(by["planner"].params_file).read_text())["/planner"]["ros__parameters"]
    assert pl["goal"] == [49.5, 0.5] and pl["leader"] == "agv1" and pl["inflation_radius"] == 1.6
    assert pl["state_file"] == str(tmp_path / "planner.plan.json")
    assert str(pathlib.Path(__file__).resolve().parents[1]) in f2.env["PYTHONPATH"].split(":")
    # the simulator and the planner go on from their state files when restarted; a formation node starts anew
    slow = parse_fleet({**yaml.safe_load(EXAMPLE.read_text()), "sim": {"wait_for_agents": 120.0}})
    assert startup_timeout(slow) == 120.0 + 20.0 + 20.0  # its wait, the plan's budget and 20 s
    assert by["agv_sim"].restart_argv == [*by["agv_sim"].argv, "-p", "resume:=true"]
    assert by["planner"].restart_argv == [*by["planner"].argv, "-p", "resume:=true"]
    assert f2.restart_argv == []


def test_node_commands_remove_the_state_files_of_an_earlier_run(tmp_path):
    fleet = load_fleet(EXAMPLE)
    old = [tmp_path / "planner.plan.json", tmp_path / "agv_sim.state"]
    for f in old:
        f.write_text("left by an earlier run")
    node_commands(fleet, tmp_path)
    assert not any(f.exists() for f in old)


def test_default_graph_is_a_star_and_ints_become_doubles(example_doc):
    doc = copy.deepcopy(example_doc)
    del doc["graph"]
    doc["sim"]["real_time_factor"] = 2  # an int for a double parameter
    fleet = parse_fleet(doc)
    assert fleet.edges == ["agv2<-agv1", "agv3<-agv1"]
    assert isinstance(fleet.sim["real_time_factor"], float)
    # dt: 1 (the int this test used before the fleet loader ran the simulator's own rules) is a
    # value the simulator refuses: 1 m/s for 1 s tunnels through a 0.3 m AGV
    doc["sim"]["dt"] = 1
    with pytest.raises(FleetError, match=r"^sim\.dt: .*no-tunnelling"):
        parse_fleet(doc)


def _set(doc, path, value):
    *head, last = path
    d = doc
    for k in head:
        d = d[k]
    if value is _DEL:
        del d[last]
    else:
        d[last] = value


_DEL = object()

INVALID = [
    # (path into the document, new value, key named in the message, text in the message)
    (("colour",), "red", "colour", "unknown key"),
    (("planner", "ants_per_iteration"), 5, "planner.ants_per_iteration", "unknown key"),
    (("sim", "mode"), "fast", "sim.mode", "lockstep"),
    (("sim", "dt"), -0.1, "sim.dt", "> 0"),
    (("sim", "dt"), "0.05", "sim.dt", "type double"),
    (("planner", "planner"), "dijkstra", "planner.planner", "unknown planner"),
    (("planner", "smooth"), 1, "planner.smooth", "type bool"),
    (("planner", "min_inflation_radius"), 12.0, "planner.min_inflation_radius", "inflation_radius"),
    (("control", "epsilon"), 0.6, "control.epsilon", "unstable gain"),
    (("map",), "no_such_map", "map", "no_such_map"),
    (("agvs",), [], "agvs", "non-empty"),
    (("agvs", 0, "speed"), 1.0, "agvs[0].speed", "unknown key"),
    (("agvs", 1, "name"), "agv1", "agvs[1].name", "duplicate"),
    (("agvs", 1, "name"), "2agv", "agvs[1].name", "namespace"),
    (("agvs", 1, "name"), "agv-2", "agvs[1].name", "namespace"),
    (("agvs", 1, "role"), "boss", "agvs[1].role", "leader"),
    (("agvs", 1, "role"), "leader", "agvs[1].goal", "leader needs a goal"),
    (("agvs", 0, "role"), "follower", "agvs[0].goal", "only the leader"),
    (("agvs", 0, "goal"), _DEL, "agvs[0].goal", "leader needs a goal"),
    (("agvs", 0, "goal"), [60.0, 0.5], "agvs[0].goal", "off the map"),
    (("agvs", 0, "start"), [1.8, 48.5], "agvs[0].start", "3 numbers"),
    (("agvs", 0, "start"), [1.8, ".nan", 0.0], "agvs[0].start", "3 numbers"),
    (("agvs", 0, "start"), [1.8, float("nan"), 0.0], "agvs[0].start", "finite"),
    (("agvs", 2, "start"), [-0.5, 48.5, 0.0], "agvs[2].start", "off the map"),
    (("agvs", 2, "start"), [15.5, 43.5, 0.0], "agvs[2].start", "inside a wall"),
    (("agvs", 2, "start"), [1.9, 48.6, 0.0], "agvs[2].start", "closer than two AGV radii"),
    (("agvs", 2, "slot"), _DEL, "agvs[2].slot", "needs its slot"),
    (("agvs", 2, "slot"), [-0.3, 1.0], "agvs[2].slot", "same slot"),
    (("agvs", 0, "slot"), [1.0, 0.0], "agvs[0].slot", "[0, 0]"),
    (("graph", "agv4"), ["agv1"], "graph.agv4", "unknown robot"),
    (("graph", "agv2"), ["agv9"], "graph.agv2", "unknown robot"),
    (("graph", "agv2"), ["agv2"], "graph.agv2", "itself"),
    (("graph",), {"agv2": ["agv3"], "agv3": ["agv2"]}, "graph", "agv2, agv3 hear no leader"),
    (("graph",), {"agv1": ["agv2"], "agv2": ["agv3"]}, "graph", "no spanning tree"),
    (("supervision",), {"sim": {"policy": "restart"}}, "supervision.sim.policy", "must be one of"),
    (("supervision",), {"nodes": {"agv7/formation": {}}}, "supervision.nodes.agv7/formation", "no such node"),
]


@pytest.mark.parametrize(("path", "value", "key", "text"), INVALID, ids=[f"{c[2]}:{c[3]}" for c in INVALID])
def test_invalid_fleet_is_refused(example_doc, path, value, key, text):
    doc = copy.deepcopy(example_doc)
    _set(doc, path, value)
    with pytest.raises(FleetError) as info:
        parse_fleet(doc)
    msg = str(info.value)
    assert msg.startswith(f"{key}:"), msg
    assert text in msg, msg


def test_two_leaders_need_a_graph_that_keeps_them_apart(example_doc):
    doc = copy.deepcopy(example_doc)
    doc["agvs"][1] = {"name": "agv2", "role": "leader", "start": [2.5, 48.0, 0.0], "goal": [49.5, 1.5]}
    doc.pop("graph", None)
    with pytest.raises(FleetError, match=r"^graph: required with several leaders \(agv1, agv2\)"):
        parse_fleet(doc)
    doc["graph"] = {"agv3": ["agv1", "agv2"]}
    with pytest.raises(FleetError, match=r"^graph: leaders agv1 and agv2 are in one connected part"):
        parse_fleet(doc)
    doc["graph"] = {"agv3": ["agv2"]}  # agv1 alone, agv2 leads agv3
    fleet = parse_fleet(doc)
    assert [f.leader.name for f in fleet.formations] == ["agv1", "agv2"]
    assert [f.names for f in fleet.formations] == [["agv1"], ["agv2", "agv3"]]
    assert fleet.path_topics == ["/agv1/leader_path", "/agv2/leader_path"]
    with pytest.raises(ValueError, match="2 formations"):
        _ = fleet.leader


def test_file_errors_and_relative_map(tmp_path, example_doc):
    with pytest.raises(FleetError, match="does not exist"):
        load_fleet(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: [unclosed\n")
    with pytest.raises(FleetError, match="not valid YAML"):
        load_fleet(bad)
    # a map path relative to the fleet file
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "w.yaml").write_text(package_map("warehouse").read_text())
    (tmp_path / "maps" / "warehouse.pgm").write_bytes(package_map("warehouse").with_suffix(".pgm").read_bytes())
    doc = copy.deepcopy(example_doc)
    doc["map"] = "maps/w.yaml"
    f = tmp_path / "fleet.yaml"
    f.write_text(yaml.safe_dump(doc))
    assert load_fleet(f).map_yaml == str((tmp_path / "maps" / "w.yaml").resolve())
    # the error of a fleet file names the file and the key
    doc["agvs"][0]["start"] = [15.5, 43.5, 0.0]
    f.write_text(yaml.safe_dump(doc))
    with pytest.raises(FleetError, match=r"fleet\.yaml: agvs\[0\]\.start: .*inside a wall"):
        load_fleet(f)


def test_formation_nodes_share_processes_as_the_hosting_section_or_the_fleet_size_says(example_doc, tmp_path):
    from agv_fleet.fleet import ONE_PROCESS_PER_AGV_MAX, default_agvs_per_process, sim_parameters

    assert load_fleet(EXAMPLE).hosts == ()  # 3 AGVs: one process each
    assert default_agvs_per_process(ONE_PROCESS_PER_AGV_MAX) == 1
    assert default_agvs_per_process(ONE_PROCESS_PER_AGV_MAX + 1) > 1
    doc = copy.deepcopy(example_doc)
    doc["hosting"] = {"agvs_per_process": 2}
    fleet = parse_fleet(doc)
    assert fleet.hosts == (("agv1", "agv2"), ("agv3",))
    assert fleet.node_labels == ["agv_sim", "planner", "formation_host1", "formation_host2"]
    # agv1's odometry: host 1 (agv1 itself, agv2 hears it) and host 2 (agv3 hears it), the planner, 1 watcher
    assert sim_parameters(fleet, odom_watchers=1)["odom_subscribers"] == [4, 3, 2]
    specs = node_commands(fleet, tmp_path)
    host = specs[-1]
    assert host.name == "formation_host2"
    assert host.argv[1:] == ["-m", "agv_ros.formation_node", "--spec-file", host.params_file,
                             "--host-name", "formation_host2"]
    hosted = load_host_specs(pathlib.Path(specs[-2].params_file).read_text())
    assert [h["namespace"] for h in hosted] == ["/agv1", "/agv2"]
    assert hosted[1]["parameters"]["role"] == "follower" and hosted[1]["parameters"]["use_sim_time"] is True
    assert hosted[1]["parameters"]["slots"] == [0.0, 0.0, -0.3, 1.0, -1.3, 0.0]
    doc["supervision"] = {"nodes": {"formation_host1": {"policy": "ignore"}}}
    assert parse_fleet(doc).supervision.policy("formation_host1").policy == "ignore"


def test_large_hosts_start_their_nodes_without_parameter_services(example_doc, tmp_path):
    """hosting.parameter_services: by default on up to HOSTED_PARAMETER_SERVICES_MAX nodes in a
    process, off above (their endpoints slow a large host's start-up); the fleet file decides."""
    from agv_fleet.fleet import HOSTED_PARAMETER_SERVICES_MAX, default_parameter_services

    assert default_parameter_services(HOSTED_PARAMETER_SERVICES_MAX)
    assert not default_parameter_services(HOSTED_PARAMETER_SERVICES_MAX + 1)
    doc = copy.deepcopy(example_doc)
    doc["hosting"] = {"agvs_per_process": 3}
    fleet = parse_fleet(doc)
    assert fleet.parameter_services  # 3 in one process: kept
    assert "--parameter-services" not in node_commands(fleet, tmp_path)[-1].argv
    doc["hosting"]["parameter_services"] = False
    fleet = parse_fleet(doc)
    assert not fleet.parameter_services
    assert node_commands(fleet, tmp_path)[-1].argv[-2:] == ["--parameter-services", "off"]
    doc["hosting"] = {"agvs_per_process": 1, "parameter_services": True}  # a node alone keeps them
    assert parse_fleet(doc).parameter_services
    doc["hosting"] = {"parameter_services": False}  # 3 AGVs: one process each by default, nothing to switch off
    with pytest.raises(FleetError, match="hosting.parameter_services: false applies to processes that host"):
        parse_fleet(doc)


@pytest.mark.parametrize(("value", "text"), [
    ({"agvs_per_process": 2, "parameter_services": "no"}, "hosting.parameter_services: must be true or false"),
    (0, "hosting.agvs_per_process: must be an integer >= 1, got 0"),
    ("all", "hosting.agvs_per_process: must be an integer >= 1"),
    ({"per": 2}, "hosting.per: unknown key"),
    (3, None),
])
def test_a_bad_hosting_section_is_refused(example_doc, value, text):
    doc = copy.deepcopy(example_doc)
    doc["hosting"] = value if isinstance(value, dict) else {"agvs_per_process": value}
    if text is None:
        assert parse_fleet(doc).hosts == (("agv1", "agv2", "agv3"),)
    else:
        with pytest.raises(FleetError, match=text):
            parse_fleet(doc)


def test_setting_is_the_file_value_else_the_value_the_node_resolves(example_doc):
    from agv_fleet.fleet import formation_parameters, sim_parameters
    from agv_ros.schemas import FORMATION, SIM

    doc = copy.deepcopy(example_doc)
    doc["control"] = {"yaw_goal_tolerance": 0.1}
    doc.setdefault("sim", {}).pop("radius", None)
    fleet = parse_fleet(doc, base_dir=EXAMPLE.parent)
    node = FORMATION.resolve({**formation_parameters(fleet, "agv1"), "agent": "agv1"})
    sim = SIM.resolve(sim_parameters(fleet))
    assert fleet.setting("control", "yaw_goal_tolerance") == 0.1 == node["yaw_goal_tolerance"]
    # not in the file: the schema's default, as the nodes run it
    assert fleet.setting("control", "xy_goal_tolerance") == node["xy_goal_tolerance"] \
        == FORMATION["xy_goal_tolerance"].default
    assert fleet.setting("sim", "radius") == sim["radius"] == SIM["radius"].default
    with pytest.raises(KeyError, match="sim.no_such"):
        fleet.setting("sim", "no_such")
