"""The parameter schema (agv_common.schema, agv_ros.schemas): rows check
values as the nodes do, defaults come from the cores, and the fleet loader
refuses what a node would refuse, naming the key."""

from __future__ import annotations

import copy
import math
import pathlib

import numpy as np
import pytest
import yaml

from agv_common.limits import AgvLimits
from agv_common.schema import Param, ParamError, Schema, core_default
from agv_fleet.fleet import CONTROL_PARAMS, PLANNER_PARAMS, SIM_PARAMS, FleetError, parse_fleet
from agv_ros import schemas
from agv_sim.kinematics import SimConfig
from formation_control.consensus import LeaderGains
from formation_planner.aco import AcoParams

EXAMPLE = pathlib.Path(__file__).resolve().parents[1] / "agv_fleet" / "fleets" / "example.yaml"


@pytest.fixture(scope="module")
def example_doc() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


# ------------------------------------------------------------------ one row
def test_param_check_converts_bounds_and_types():
    p = Param("x", "double", 1.0, "a length", "m", min=0.0, max=2.0, min_open=True)
    assert p.check(1) == 1.0 and isinstance(p.check(1), float)
    np.testing.assert_equal(p.check(2.0), 2.0)  # closed upper bound
    for bad, words in [(0.0, "> 0 and <= 2"), (2.5, "> 0 and <= 2"), (math.nan, "finite"), (math.inf, "finite"),
                       ("1.0", "type double"), (True, "type double")]:
        with pytest.raises(ParamError, match=words) as info:
            p.check(bad)
        assert info.value.param == "x"
    assert p.rule() == "> 0 and <= 2" and p.descriptor_range() == (0.0, 2.0)
    i = Param("n", "int", 5, "a count", min=1)
    assert i.check(3) == 3 and i.descriptor_range() == (1, 2**63 - 1)
    with pytest.raises(ParamError, match=">= 1"):
        i.check(0)
    with pytest.raises(ParamError, match="type int"):
        i.check(2.0)
    c = Param("mode", "string", "a", "a mode", choices=("a", "b"))
    with pytest.raises(ParamError, match="unknown mode; choose one of a, b"):
        c.check("z")
    arr = Param("v", "double[]", None, "numbers")
    assert arr.check((1, 2.5)) == [1.0, 2.5] and arr.check(None) == []
    for bad in ([1.0, math.nan], ["a"], "1,2"):
        with pytest.raises(ParamError, match="'v'"):
            arr.check(bad)


def test_a_bad_default_is_refused_when_the_row_is_written():
    with pytest.raises(ParamError, match="'x' must be >= 0"):
        Param("x", "double", -1.0, "a length", min=0.0)


def test_schema_resolve_and_unknown_names():
    s = Schema("n", [Param("a", "int", 1, "a"), Param("b", "string[]", None, "b")])
    assert s.resolve({}) == {"a": 1, "b": []}
    assert s.resolve({"a": 4, "b": ("x",)}) == {"a": 4, "b": ["x"]}
    with pytest.raises(ParamError, match="'c' is not a parameter of n"):
        s.check({"c": 1})


def test_defaults_come_from_the_cores():
    assert schemas.SIM["dt"].default == core_default(SimConfig, "dt_s") == SimConfig().dt_s
    assert schemas.SIM["max_alpha"].default == AgvLimits().max_alpha_radps2
    assert schemas.FORMATION["max_v"].default == AgvLimits().max_v_mps
    assert schemas.FORMATION["k"].default == LeaderGains().speed_gain_per_m
    assert schemas.PLANNER["ants"].default == AcoParams().n_ants
    assert schemas.PLANNER["rho"].default == AcoParams().rho
    with pytest.raises(KeyError):
        core_default(SimConfig, "no_such_field")


def test_every_fleet_key_is_a_row_of_its_node():
    for table, schema, section in ((PLANNER_PARAMS, schemas.PLANNER, "planner"),
                                   (CONTROL_PARAMS, schemas.FORMATION, "control"), (SIM_PARAMS, schemas.SIM, "sim")):
        assert table, section
        for name, row in table.items():
            assert schema[name] is row and row.fleet == section


# ------------------------------------------------------------------ configure
def test_configure_builds_the_cores_and_blames_the_parameter():
    cfg = schemas.SIM.configure({"agents": ["a0"], "start_poses": [0.5, 0.5, 0.0], "cmd_timeout": 0.0})
    assert cfg.config.cmd_timeout_s == math.inf and cfg.agents == ("a0",)
    np.testing.assert_array_equal(cfg.start_poses, [[0.5, 0.5, 0.0]])
    cases = [
        (schemas.PLANNER, {"rho": 0.04}, "rho", "rho_min"),  # AcoParams: rho_min = 0.05 <= rho
        (schemas.SIM, {"agents": ["a0"], "start_poses": [0.5, 0.5, 0.0], "dt": 0.5}, "dt", "no-tunnelling"),
        (schemas.SIM, {"agents": ["_a1"], "start_poses": [0.5, 0.5, 0.0]}, "agents", "not a valid AGV name"),
        (schemas.SIM, {"agents": ["a0", "a0"], "start_poses": [0.0] * 6}, "agents", "duplicate"),
        (schemas.FORMATION, {"agent": "b", "agents": ["a", "b"], "edges": ["b<-a"], "slots": [0, 0, 1, 0],
                             "leader": "a", "epsilon": 1.0}, "epsilon", "epsilon"),
        (schemas.FORMATION, {"agent": "b", "agents": ["a", "b"], "edges": ["b a"], "slots": [0, 0, 1, 0],
                             "leader": "a"}, "edges", "receiver<-sender"),
    ]
    for schema, values, param, words in cases:
        with pytest.raises(ParamError, match=words) as info:
            schema.configure(values)
        assert info.value.param == param, (values, info.value)


def test_the_nodes_of_one_formation_share_its_graph_and_shape():
    """The settings of the formation nodes of one formation in a process share
    one CommGraph and one FormationShape (built once, not once per node); other
    slots give another shape, and the shared shape's arrays cannot be written."""
    base = {"agents": ["a", "b", "c"], "edges": ["b<-a", "c<-b"], "slots": [0, 0, -1, 0, -2, 0], "leader": "a"}
    b = schemas.FORMATION.configure({**base, "agent": "b"}).controller
    c = schemas.FORMATION.configure({**base, "agent": "c"}).controller
    assert b.graph is c.graph and b.formation_shape is c.formation_shape
    assert b.agent == "b" and c.agent == "c"
    other = schemas.FORMATION.configure({**base, "agent": "c", "slots": [0, 0, -1, 0, -2.5, 0]}).controller
    assert other.graph is b.graph and other.formation_shape is not b.formation_shape
    np.testing.assert_array_equal(other.formation_shape.slots, [[0, 0], [-1, 0], [-2.5, 0]])
    with pytest.raises(ValueError, match="read-only"):
        b.formation_shape.slots[1, 0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        b.graph.references()[2][0] = 0


# ------------------------------------------------------------------ fleet loader
@pytest.mark.parametrize(("section", "key", "value", "words"), [
    ("planner", "rho", 5.0, "< 1"),
    ("planner", "rho", 0.04, "rho_min"),
    ("planner", "q", 0.0, "> 0"),
    ("control", "unicycle_mode", "sideways", "unknown unicycle_mode"),
    ("control", "epsilon", 0.0, "> 0"),
    ("control", "max_accel", 0.0, "> 0"),
    ("sim", "dt", 0.5, "no-tunnelling"),
    ("sim", "radius", 0.0, ">= 0.01"),
])
def test_fleet_refuses_what_a_node_refuses(example_doc, section, key, value, words):
    doc = copy.deepcopy(example_doc)
    doc.setdefault(section, {})[key] = value
    with pytest.raises(FleetError) as info:
        parse_fleet(doc)
    msg = str(info.value)
    assert msg.startswith(f"{section}.{key}:") and words in msg, msg


def test_fleet_refuses_an_agv_name_the_simulator_refuses(example_doc):
    doc = copy.deepcopy(example_doc)
    doc["agvs"][2]["name"] = "_a1"
    doc["graph"] = None
    with pytest.raises(FleetError, match=r"^agvs\[2\]\.name: '_a1' is not a valid AGV name"):
        parse_fleet(doc)


def test_fleet_refuses_a_start_whose_disc_touches_a_shelf(example_doc):
    """Cell (14, 42) is free and (14, 43) is a shelf: a 0.3 m disc centred
    0.1 m below the shelf's edge would touch it. The simulator refuses such
    a start, so the loader does too (before, only the centre cell was checked)."""
    doc = copy.deepcopy(example_doc)
    doc["agvs"][2]["start"] = [14.5, 42.5, 0.0]  # the cell's centre: 0.5 m from the shelf
    parse_fleet(doc)
    doc["agvs"][2]["start"] = [14.5, 42.9, 0.0]
    with pytest.raises(FleetError, match=r"^agvs\[2\]\.start: agv3: AGV 2 .* touches a wall"):
        parse_fleet(doc)
