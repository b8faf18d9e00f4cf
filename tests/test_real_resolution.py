"""The shipped warehouse at 0.05 m per cell (``warehouse-5cm``, 1000 x 1000
cells): the same floor as ``warehouse``, planned coarse-to-fine, and the
shipped fleet file driving on it."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest
import yaml

from agv_fleet.bench_planners import upscale
from agv_fleet.fleet import parse_fleet
from agv_fleet.offline import plan_for_fleet, run_offline
from formation_planner.maps import load_map, package_map

FLEETS = pathlib.Path(__file__).resolve().parents[1] / "agv_fleet" / "fleets"


def _fine_fleet():
    doc = yaml.safe_load((FLEETS / "warehouse.yaml").read_text())
    doc["map"] = "warehouse-5cm"
    return parse_fleet(doc, base_dir=FLEETS)


def test_warehouse_5cm_is_the_warehouse_floor_at_twenty_cells_a_metre():
    coarse = load_map(package_map("warehouse")).grid()
    fine = load_map(package_map("warehouse-5cm")).grid()
    assert (fine.width, fine.height, fine.resolution, fine.origin) == (1000, 1000, 0.05, (0.0, 0.0))
    np.testing.assert_array_equal(fine.occupied, upscale(coarse, 1000).occupied)


def test_the_fleets_path_on_the_fine_map_is_planned_coarse_to_fine_and_ends_at_the_goal():
    fleet = _fine_fleet()
    res = plan_for_fleet(fleet)
    assert res.ok, res.message
    assert res.coarse_factor > 1 and "blocks of" in res.message
    np.testing.assert_allclose(res.path[0], fleet.leader.start[:2], atol=1e-9)
    np.testing.assert_allclose(res.path[-1], fleet.leader.goal[:2], atol=1e-9)


@pytest.mark.slow
def test_the_shipped_fleet_reaches_its_goal_on_the_fine_map():
    run = run_offline(_fine_fleet())
    assert run.reached, "the shipped fleet did not reach its goal on warehouse-5cm"
