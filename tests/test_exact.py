"""Tests of the exact reference planners (formation_planner/exact.py)
against the published Moving AI optima and the paper maps' optima."""

from __future__ import annotations

import numpy as np
import pytest

from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import SQRT2, GridMap
from formation_planner import exact
from formation_planner.exact import astar, dijkstra_path, distance_field, grid_graph
from formation_planner.maps import load_map, load_scenarios, package_map
from formation_planner.planning import CellPlan, validate_cell_path

MAI = "benchmarks/movingai/"


def _grid(name: str) -> GridMap:
    return load_map(package_map(name)).grid()


def _cell(grid: GridMap, col: int, row_from_top: int) -> int:
    """Flat index of a Moving AI (column, row) with row 0 at the top."""
    return int(grid.index(col, grid.height - 1 - row_from_top))


def _check(grid, plan, s, g):
    assert isinstance(plan, CellPlan)
    assert plan.cells.dtype == np.int64
    validate_cell_path(grid, plan.cells, s, g)
    return grid.path_length_cells(plan.cells)


def test_all_random_32_32_10_scenarios():
    grid = _grid(MAI + "random-32-32-10.map")
    scen = load_scenarios(package_map(MAI + "random-32-32-10-random-1.scen"))
    assert len(scen) == 461
    want = np.array([s.optimal_length for s in scen])
    got_a, got_d = np.empty(len(scen)), np.empty(len(scen))
    for k, s in enumerate(scen):
        a, b = int(grid.index(*s.start_cell)), int(grid.index(*s.goal_cell))
        got_a[k] = _check(grid, astar(grid, a, b), a, b)
        got_d[k] = _check(grid, dijkstra_path(grid, a, b), a, b)
    np.testing.assert_allclose(got_a, want, atol=1e-6, rtol=0)
    np.testing.assert_allclose(got_d, want, atol=1e-6, rtol=0)


@pytest.mark.parametrize(
    ("name", "start", "goal", "optimum"),
    [("maze-32-32-2.map", (1, 1), (31, 31), 125.79898987),
     ("room-32-32-4.map", (3, 0), (31, 31), 54.89949494),
     ("warehouse-10-20-10-2-1.map", (1, 1), (159, 61), 189.88225099)],
)
def test_movingai_quoted_optima(name, start, goal, optimum):
    grid = _grid(MAI + name)
    s, g = _cell(grid, *start), _cell(grid, *goal)
    np.testing.assert_allclose(_check(grid, astar(grid, s, g), s, g), optimum, atol=1e-6)
    np.testing.assert_allclose(_check(grid, dijkstra_path(grid, s, g), s, g), optimum, atol=1e-6)
    np.testing.assert_allclose(distance_field(grid, g)[s], optimum, atol=1e-6)


@pytest.mark.parametrize(
    ("name", "start_xy", "goal_xy", "a", "b"),
    [("paper-simple-10x10", (0.5, 0.5), (9.5, 9.5), 0, 9),
     ("paper-complex-10x10", (0.5, 0.5), (9.5, 9.5), 6, 6),
     ("classic-20x20", (0.5, 19.5), (19.5, 0.5), 28, 7)],
)
def test_paper_map_optima(name, start_xy, goal_xy, a, b):
    grid = _grid("benchmarks/paper/" + name)
    s = int(grid.index(*grid.world_to_cell(*start_xy)))
    g = int(grid.index(*grid.world_to_cell(*goal_xy)))
    length = _check(grid, astar(grid, s, g), s, g)
    np.testing.assert_allclose(length, a + b * SQRT2, atol=1e-9)
    np.testing.assert_allclose(_check(grid, dijkstra_path(grid, s, g), s, g), a + b * SQRT2)
    assert round(length, 4) == {9: 12.7279, 6: 14.4853, 7: 37.8995}[b]


def test_walled_off_goal():
    grid = GridMap.from_rows([
        ".......",
        "....@@@",
        "....@..",
        "....@..",
    ])
    s, g = int(grid.index(0, 0)), int(grid.index(6, 0))
    for fn in (astar, dijkstra_path):
        with pytest.raises(PlanningError) as info:
            fn(grid, s, g)
        assert info.value.code == ErrorCode.NO_VALID_PATH
        assert "walled off" in str(info.value)
    assert np.isinf(distance_field(grid, g)[s])


def test_diagonal_gap_is_a_wall():
    # two diagonal obstacles: no corner cutting, so the goal is walled off
    grid = GridMap.from_rows([".@", "@."])
    with pytest.raises(PlanningError) as info:
        astar(grid, int(grid.index(1, 0)), int(grid.index(0, 1)))
    assert info.value.code == ErrorCode.NO_VALID_PATH


def test_bad_start_and_goal():
    grid = GridMap.from_rows(["..@", "..."])
    free, blocked = int(grid.index(0, 0)), int(grid.index(2, 1))
    cases = [((blocked, free), ErrorCode.START_OCCUPIED), ((free, blocked), ErrorCode.GOAL_OCCUPIED),
             ((-1, free), ErrorCode.START_OUTSIDE_MAP), ((free, 6), ErrorCode.GOAL_OUTSIDE_MAP)]
    for (s, g), code in cases:
        with pytest.raises(PlanningError) as info:
            astar(grid, s, g)
        assert info.value.code == code
    with pytest.raises(PlanningError) as info:
        distance_field(grid, blocked)
    assert info.value.code == ErrorCode.GOAL_OCCUPIED


def test_start_equals_goal():
    grid = GridMap(np.zeros((3, 3), bool))
    np.testing.assert_array_equal(astar(grid, 4, 4).cells, [4])
    np.testing.assert_array_equal(dijkstra_path(grid, 4, 4).cells, [4])


def test_distance_field_agrees_with_astar():
    grid = _grid(MAI + "room-32-32-4.map")
    rng = np.random.default_rng(11)
    free = np.flatnonzero(grid.free_flat)
    goal = int(free[0])
    field = distance_field(grid, goal)
    assert field.shape == (grid.n_cells,)
    assert np.isinf(field[grid.occupied.ravel()]).all()
    assert field[goal] == 0.0
    for s in rng.choice(free, 40, replace=False):
        s = int(s)
        if np.isfinite(field[s]):
            np.testing.assert_allclose(grid.path_length_cells(astar(grid, s, goal).cells),
                                       field[s], atol=1e-9)
        else:
            with pytest.raises(PlanningError):
                astar(grid, s, goal)


def test_grid_graph_symmetric_and_matches_table():
    grid = _grid("benchmarks/paper/paper-complex-10x10")
    m = grid_graph(grid)
    assert m.shape == (100, 100)
    assert abs(m - m.T).max() == 0
    assert m.nnz == int((grid.neighbour_table >= 0).sum())
    np.testing.assert_allclose(np.unique(m.data), [1.0, SQRT2])


def test_astar_deterministic_and_open_map_straight():
    grid = GridMap(np.zeros((20, 20), bool))
    a = astar(grid, 0, grid.n_cells - 1)
    b = astar(grid, 0, grid.n_cells - 1)
    np.testing.assert_array_equal(a.cells, b.cells)
    np.testing.assert_allclose(grid.path_length_cells(a.cells), 19 * SQRT2)
    assert len(a.cells) == 20


def test_astar_on_open_256():
    # Speed is measured by `agv-fleet bench planners`, not asserted here.
    grid = GridMap(np.zeros((256, 256), bool))
    plan = astar(grid, int(grid.index(0, 0)), int(grid.index(255, 200)))
    np.testing.assert_allclose(grid.path_length_cells(plan.cells), 55 + 200 * SQRT2)


def test_prepare_builds_the_tables_astar_uses_once():
    g = GridMap(np.zeros((20, 30), dtype=bool))
    assert g not in exact._ROWS_CACHE
    exact.prepare(g)
    rows = exact._ROWS_CACHE[g]
    graph = exact.grid_graph(g)
    assert rows.shape == graph.data.shape
    np.testing.assert_array_equal(np.bincount(rows, minlength=g.n_cells), np.diff(graph.indptr))
    exact.astar(g, 0, g.n_cells - 1)
    assert exact._ROWS_CACHE[g] is rows  # the query reused them


# --- the landmark-bounded search of large grids (exact._landmark_search) ---


def _random_grid(rng: np.random.Generator, h: int, w: int, density: float) -> GridMap:
    return GridMap(rng.random((h, w)) < density)


def test_landmark_bounds_are_lower_bounds():
    grid = _random_grid(np.random.default_rng(3), 40, 50, 0.25)
    fields = exact.landmarks(grid)
    assert fields.shape == (exact.N_LANDMARKS, grid.n_cells) and fields.dtype == np.float32
    assert np.isinf(fields[:, grid.occupied.ravel()]).all()
    free = np.flatnonzero(grid.free_flat)
    rng = np.random.default_rng(4)
    for u in rng.choice(free, 15, replace=False):
        exact_d = distance_field(grid, int(u))
        bound = exact._lower_bound(grid, int(u), fields)
        reach = np.isfinite(exact_d)
        assert (bound[reach] <= exact_d[reach] + 1e-3).all()
        if np.isfinite(fields[:, u]).any():  # a landmark in u's region: other regions are out of bounds
            assert np.isinf(bound[~reach & grid.free_flat]).all()
    assert exact.landmarks(grid) is fields  # cached


def test_landmark_search_matches_dijkstra_on_random_grids(monkeypatch):
    monkeypatch.setattr(exact, "LANDMARK_MIN_CELLS", 0)  # every grid takes the landmark search
    rng = np.random.default_rng(7)
    calls = []
    real = exact.corridor_path
    monkeypatch.setattr(exact, "corridor_path", lambda *a: calls.append(1) or real(*a))
    tries = []
    for trial in range(12):
        grid = _random_grid(rng, int(rng.integers(20, 60)), int(rng.integers(20, 60)), [0.1, 0.25, 0.35][trial % 3])
        free = np.flatnonzero(grid.free_flat)
        for _ in range(15):
            s, g = (int(c) for c in rng.choice(free, 2, replace=False))
            calls.clear()
            try:
                want = grid.path_length_cells(dijkstra_path(grid, s, g).cells)
            except PlanningError:
                with pytest.raises(PlanningError) as info:
                    astar(grid, s, g)
                assert info.value.code == ErrorCode.NO_VALID_PATH
                continue
            got = _check(grid, astar(grid, s, g), s, g)
            np.testing.assert_allclose(got, want, atol=1e-9)
            tries.append(len(calls))
    # the first band sufficed for most queries; some needed the longer route's bound or a wider band
    assert max(tries) >= 2 and np.median(tries) == 1


def test_landmark_search_on_movingai_optima(monkeypatch):
    monkeypatch.setattr(exact, "LANDMARK_MIN_CELLS", 0)
    grid = _grid(MAI + "random-32-32-10.map")
    scen = load_scenarios(package_map(MAI + "random-32-32-10-random-1.scen"))
    got = [grid.path_length_cells(astar(grid, int(grid.index(*s.start_cell)), int(grid.index(*s.goal_cell))).cells)
           for s in scen[::5]]
    np.testing.assert_allclose(got, [s.optimal_length for s in scen[::5]], atol=1e-6, rtol=0)
    for name, start, goal, optimum in [("maze-32-32-2.map", (1, 1), (31, 31), 125.79898987),
                                       ("room-32-32-4.map", (3, 0), (31, 31), 54.89949494)]:
        g = _grid(MAI + name)
        s, t = _cell(g, *start), _cell(g, *goal)
        np.testing.assert_allclose(_check(g, astar(g, s, t), s, t), optimum, atol=1e-6)


def test_large_grid_takes_the_landmark_search():
    grid = GridMap(np.zeros((300, 300), dtype=bool))  # 90000 cells > LANDMARK_MIN_CELLS
    assert grid.n_cells > exact.LANDMARK_MIN_CELLS
    exact.prepare(grid)
    assert grid in exact._LANDMARK_CACHE and grid in exact._GRAPH_CACHE
    assert grid not in exact._ROWS_CACHE  # the reduced-cost search's table: not used here
    plan = astar(grid, 0, grid.n_cells - 1)
    np.testing.assert_allclose(grid.path_length_cells(plan.cells), 299 * SQRT2)
