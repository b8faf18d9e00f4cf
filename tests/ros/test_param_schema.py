"""The nodes and the fleet loader share one schema: every fleet-file key is a
parameter each node declares with the row's type, default and range, and
every value the loader refuses is one the node refuses at start-up (and
the other way round for the cross-parameter rules)."""

from __future__ import annotations

import copy
import math
import pathlib

import pytest
import yaml
from rclpy.parameter import Parameter

from agv_common.errors import ParameterError
from agv_common.schema import Param
from agv_fleet.fleet import (
    CONTROL_PARAMS,
    PLANNER_PARAMS,
    SIM_PARAMS,
    FleetError,
    formation_parameters,
    parse_fleet,
    planner_parameters,
    sim_parameters,
)
from agv_ros.formation_node import FormationNode, FormationNodeError
from agv_ros.params import descriptor, value
from agv_ros.planner_node import PlannerNode
from agv_ros.sim_node import SimNode, SimNodeError

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "agv_fleet" / "fleets" / "example.yaml"
TABLES = {"planner": PLANNER_PARAMS, "control": CONTROL_PARAMS, "sim": SIM_PARAMS}


@pytest.fixture(scope="module")
def example_doc() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


def _bad_values(row: Param) -> list[object]:
    """Values the row refuses: a wrong type, and past each bound or off the choices."""
    out: list[object] = [[1, 2] if row.type != "double[]" else "x"]
    if row.choices:
        out.append("no_such_choice")
    if row.type in ("int", "double"):
        step = 1 if row.type == "int" else 0.5
        if row.min is not None:
            out.append(row.min if row.min_open else row.min - step)
        if row.max is not None:
            out.append(row.max if row.max_open else row.max + step)
        if row.type == "double" and row.min is None and row.max is None:
            out.append(math.nan)
    return out


def _node_params(fleet, section: str) -> tuple[type, dict, dict]:
    """(node class, constructor kwargs, parameters) of the node that section configures."""
    if section == "planner":
        return PlannerNode, {}, planner_parameters(fleet)
    if section == "control":
        return FormationNode, {"namespace": "/agv3", "own_deadline_timer": False}, formation_parameters(fleet, "agv3")
    params = sim_parameters(fleet)
    params["wait_for_agents"] = 0.0
    return SimNode, {}, params


def _construct(ctx, cls, kwargs, params):
    node = cls(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()], **kwargs)
    if hasattr(node, "close"):
        node.close()  # the planner's worker thread
    node.destroy_node()


REFUSED = (ParameterError, FormationNodeError, SimNodeError)


def test_every_fleet_key_is_declared_by_its_node_as_the_row_says(ros_context, example_doc):
    fleet = parse_fleet(copy.deepcopy(example_doc))
    for section, table in TABLES.items():
        cls, kwargs, params = _node_params(fleet, section)
        node = cls(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
                   **kwargs)
        try:
            for name, row in table.items():
                assert node.has_parameter(name), (section, name)
                d = node.describe_parameter(name)
                want = descriptor(row)
                assert d.read_only == want.read_only and d.description == want.description, (section, name)
                assert list(d.floating_point_range) == list(want.floating_point_range), (section, name)
                assert list(d.integer_range) == list(want.integer_range), (section, name)
                if name not in params:  # not set by the fleet: the node runs with the row's default
                    assert value(node, name) == row.default, (section, name)  # None: an array left unset
        finally:
            node.destroy_node()


def test_every_bad_fleet_value_is_refused_by_loader_and_node(ros_context, example_doc):
    good = parse_fleet(copy.deepcopy(example_doc))
    n_cases = 0
    for section, table in TABLES.items():
        cls, kwargs, base = _node_params(good, section)
        for name, row in table.items():
            for bad in _bad_values(row):
                doc = copy.deepcopy(example_doc)
                doc.setdefault(section, {})[name] = bad
                with pytest.raises(FleetError) as info:
                    parse_fleet(doc)
                assert str(info.value).startswith(f"{section}.{name}:"), (bad, str(info.value))
                with pytest.raises(REFUSED, match=name):
                    _construct(ros_context, cls, kwargs, {**base, name: bad})
                n_cases += 1
    assert n_cases >= 80


@pytest.mark.parametrize(("section", "name", "value"), [
    ("planner", "rho", 0.04),  # AcoParams: rho_min 0.05 must not exceed rho
    ("control", "epsilon", 0.6),  # unstable: agv3 listens to two robots
    ("sim", "dt", 0.5),  # no-tunnelling rule
])
def test_cross_parameter_rules_are_the_same_in_loader_and_node(ros_context, example_doc, section, name, value):
    doc = copy.deepcopy(example_doc)
    doc[section][name] = value
    with pytest.raises(FleetError, match=rf"^{section}\.{name}:"):
        parse_fleet(doc)
    cls, kwargs, base = _node_params(parse_fleet(copy.deepcopy(example_doc)), section)
    with pytest.raises(REFUSED, match=name):
        _construct(ros_context, cls, kwargs, {**base, name: value})
    _construct(ros_context, cls, kwargs, base)  # and the example's own values start
