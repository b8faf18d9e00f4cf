"""Coarse-to-fine planning (formation_planner.multilevel), the ACO's time
limit, and the compiled A*."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import GridMap
from formation_planner import aco, exact, multilevel
from formation_planner.aco import AcoParams
from formation_planner.cellplan import validate_cell_path
from formation_planner.planning import plan, plan_with_fallback


def _opt(grid: GridMap, s: int, g: int) -> float:
    return grid.path_length_cells(exact.dijkstra_path(grid, s, g).cells)


def _warehouse(k: int) -> GridMap:
    """A 40 x 40 floor with four shelf rows and a cross-aisle, each cell
    split into k x k cells."""
    occ = np.zeros((40, 40), dtype=bool)
    for y in (6, 14, 22, 30):
        occ[y:y + 3, 4:17] = True
        occ[y:y + 3, 21:36] = True
    return GridMap(np.kron(occ, np.ones((k, k), dtype=bool)), resolution=1.0 / k)


def test_coarsen_keeps_a_block_free_when_any_cell_is_free_and_pads_with_occupied():
    occ = np.ones((5, 7), dtype=bool)
    occ[0, 0] = False  # block (0, 0)
    occ[4, 6] = False  # block (2, 3): the padded corner
    c = multilevel.coarsen(GridMap(occ, resolution=0.5, origin=(1.0, 2.0)), 2)
    assert (c.width, c.height, c.resolution, c.origin) == (4, 3, 1.0, (1.0, 2.0))
    expect = np.ones((3, 4), dtype=bool)
    expect[0, 0] = expect[2, 3] = False
    np.testing.assert_array_equal(c.occupied, expect)
    grid = GridMap(occ)
    assert multilevel.coarsen(grid, 1) is grid
    for bad in (0, -2, 1.5):
        with pytest.raises(ParameterError):
            multilevel.coarsen(grid, bad)


def test_coarse_factor_brings_the_free_cells_under_the_target():
    assert multilevel.coarse_factor(16384, 16384, 4096) == 1  # not above: full resolution
    assert multilevel.coarse_factor(10**6, 0, 4096) == 1  # 0: never
    assert multilevel.coarse_factor(16385, 16384, 4096) == 3  # 16385 / 2**2 > 4096
    k = multilevel.coarse_factor(850_000, 16384, 4096)
    assert 850_000 / k**2 <= 4096 < 850_000 / (k - 1) ** 2
    with pytest.raises(ParameterError):
        multilevel.coarse_factor(10**6, 10, 0)


def test_corridor_path_is_the_shortest_path_inside_the_mask():
    grid = _warehouse(2)
    s, g = int(grid.index(1, 1)), int(grid.index(78, 78))
    full = multilevel.corridor_path(grid, s, g, ~grid.occupied)
    validate_cell_path(grid, full.cells, s, g)
    assert grid.path_length_cells(full.cells) == pytest.approx(_opt(grid, s, g), abs=1e-9)
    # a mask that leaves out the left half: a longer path, still valid, and inside the mask
    mask = ~grid.occupied
    mask[:, :40] = False
    mask[:4, :] = ~grid.occupied[:4, :]  # a strip along the bottom joins the start
    mask[:, :4] = ~grid.occupied[:, :4]
    p = multilevel.corridor_path(grid, s, g, mask)
    validate_cell_path(grid, p.cells, s, g)
    assert mask.ravel()[p.cells].all()
    assert grid.path_length_cells(p.cells) >= _opt(grid, s, g) - 1e-9
    # a mask that does not join them
    cut = ~grid.occupied
    cut[:, 40] = False
    assert multilevel.corridor_path(grid, s, g, cut) is None


def test_corridor_path_does_not_cut_corners_of_cells_outside_the_mask():
    rows = ["...",
            ".#.",
            "..."]
    grid = GridMap.from_rows(rows)
    s, g = int(grid.index(0, 0)), int(grid.index(1, 2))
    mask = ~grid.occupied
    p = multilevel.corridor_path(grid, s, g, mask)
    validate_cell_path(grid, p.cells, s, g)  # (0,0) -> (0,1) -> (1,2) is allowed, (0,0)->(1,1) is not


def test_a_wall_the_blocks_hide_falls_back_to_the_full_grid():
    """A one-cell wall with a gap at its far end: every coarse grid joins the
    two sides straight through the wall, the corridors miss the gap, and the
    full grid answers with the optimum."""
    occ = np.zeros((40, 40), dtype=bool)
    occ[:38, 20] = True
    grid = GridMap(occ)
    s, g = int(grid.index(2, 2)), int(grid.index(37, 2))
    calls = []

    def coarse_plan(cg, cs, cgoal):
        calls.append(cg.width)
        return exact.astar(cg, cs, cgoal)

    cp, level = multilevel.plan_coarse_to_fine(grid, s, g, 4, coarse_plan)
    validate_cell_path(grid, cp.cells, s, g)
    assert grid.path_length_cells(cp.cells) == pytest.approx(_opt(grid, s, g), abs=1e-9)
    assert calls == [10, 20, 40] and level.factor == 1
    assert level.tries == 2 * len(multilevel.CORRIDOR_RADII) + 1


def test_apf_aco_on_a_large_grid_plans_coarse_to_fine_near_the_optimum():
    grid = _warehouse(5)  # 200 x 200 cells
    s, g = int(grid.index(3, 3)), int(grid.index(196, 190))
    params = AcoParams(coarse_above=5000, coarse_cells=2000)
    cp = aco.run("apf-aco", grid, s, g, params=params, rng=np.random.default_rng(1))
    validate_cell_path(grid, cp.cells, s, g)
    assert cp.coarse_factor == multilevel.coarse_factor(int(grid.free_flat.sum()), 5000, 2000) > 1
    assert grid.path_length_cells(cp.cells) / _opt(grid, s, g) <= 1.02
    assert cp.iterations >= 1 and len(cp.history) == cp.iterations
    # the same query at full resolution (coarse_above 0) never coarsens
    small = aco.run("apf-aco", _warehouse(1), 41, 1500, params=AcoParams(coarse_above=0, n_iterations=3))
    assert small.coarse_factor == 1
    with pytest.raises(ParameterError):
        AcoParams(coarse_cells=0)


class _Clock:
    """A fake time.monotonic that moves on by ``step`` seconds per call."""

    def __init__(self, step: float) -> None:
        self.t = itertools.count(0.0, step)

    def __call__(self) -> float:
        return next(self.t)


def test_aco_stops_at_its_deadline_with_the_best_path_so_far(monkeypatch):
    grid = _warehouse(1)
    s, g = int(grid.index(1, 1)), int(grid.index(38, 38))
    monkeypatch.setattr(time, "monotonic", _Clock(1.0))
    # the clock (0, 1, 2, ...) is read at the walk's first step and after each iteration: iteration 3
    # ends at 5 > 4.5
    cp = aco.run("apf-aco", grid, s, g, params=AcoParams(n_iterations=50), rng=np.random.default_rng(0),
                 deadline=4.5)
    validate_cell_path(grid, cp.cells, s, g)
    assert cp.timed_out and cp.iterations == 3
    with pytest.raises(PlanningError) as err:  # the deadline passed before the first step
        aco.run("apf-aco", grid, s, g, rng=np.random.default_rng(0), deadline=-1.0)
    assert err.value.code == ErrorCode.TIMEOUT


def test_plan_reports_timeout_and_the_stopped_colony(monkeypatch):
    grid = _warehouse(1)
    start, goal = (1.5, 1.5), (38.5, 38.5)
    res = plan(grid, start, goal, "astar", time_limit_s=1e-12)  # answered, but after the limit
    assert not res.ok and (res.error, res.error_code) == ("TIMEOUT", 207), res
    monkeypatch.setattr(time, "monotonic", _Clock(1.0))
    res = plan(grid, start, goal, "apf-aco", time_limit_s=5.5)
    assert res.ok and res.timed_out and "time limit" in res.message
    assert res.to_dict()["timed_out"] is True
    monkeypatch.undo()
    res = plan(grid, start, goal, "apf-aco", time_limit_s=60.0)
    assert res.ok and not res.timed_out and res.coarse_factor == 1


def test_fallback_shares_one_budget_and_gives_timeout_when_it_is_spent():
    raw = _warehouse(1)
    fb = plan_with_fallback(raw, (1.5, 1.5), (38.5, 38.5), (3.0, 1.0), "astar", time_limit_s=1e-12)
    assert not fb.result.ok and fb.result.error == "TIMEOUT"
    assert len(fb.attempts) == 1  # TIMEOUT is not a refusal that a smaller inflation could fix


def test_astar_matches_dijkstra_where_the_limit_must_grow_many_times():
    """A comb of walls: the optimum is several times the straight-line
    distance, so the reduced-cost limit doubles again and again."""
    occ = np.zeros((61, 61), dtype=bool)
    for x in range(4, 60, 6):
        if (x // 6) % 2:
            occ[1:, x] = True
        else:
            occ[:-1, x] = True
    grid = GridMap(occ)
    s, g = int(grid.index(0, 0)), int(grid.index(60, 60))
    a = exact.astar(grid, s, g)
    validate_cell_path(grid, a.cells, s, g)
    assert grid.path_length_cells(a.cells) == pytest.approx(_opt(grid, s, g), abs=1e-9)
    assert _opt(grid, s, g) > 5 * exact.octile(grid, g)[s]
    occ[:, 30] = True  # now walled off
    with pytest.raises(PlanningError) as err:
        exact.astar(GridMap(occ), s, g)
    assert err.value.code == ErrorCode.NO_VALID_PATH
