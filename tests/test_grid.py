"""Tests of the lead's GridMap core (agv_common/grid.py)."""

import numpy as np
import pytest

from agv_common.errors import MapError
from agv_common.grid import MOVES, SQRT2, GridMap


def test_world_cell_round_trip_non_unit_resolution_and_origin():
    rng = np.random.default_rng(3)
    g = GridMap(np.zeros((7, 11), bool), resolution=0.25, origin=(-1.5, 2.0))
    for _ in range(100):
        ix, iy = int(rng.integers(0, 11)), int(rng.integers(0, 7))
        x, y = g.cell_to_world(ix, iy)
        np.testing.assert_allclose([x, y], [-1.5 + (ix + 0.5) * 0.25, 2.0 + (iy + 0.5) * 0.25])
        assert g.world_to_cell(x, y) == (ix, iy)
        # any point inside the cell maps back to it
        u, v = rng.uniform(0.01, 0.99, 2)
        assert g.world_to_cell(-1.5 + (ix + u) * 0.25, 2.0 + (iy + v) * 0.25) == (ix, iy)
    assert g.world_to_cell(-1.5, 2.0) == (0, 0)
    assert g.world_to_cell(-1.5 - 1e-9, 2.0) == (-1, 0)
    assert not g.contains_world(-1.5 + 11 * 0.25, 2.1)
    assert g.contains_world(-1.5 + 11 * 0.25 - 1e-6, 2.1)


def test_index_unravel_and_cells_to_world():
    g = GridMap(np.zeros((3, 4), bool), resolution=2.0, origin=(1.0, 1.0))
    idx = g.index(3, 2)
    assert idx == 2 * 4 + 3
    ix, iy = g.unravel(idx)
    assert (int(ix), int(iy)) == (3, 2)
    np.testing.assert_allclose(g.cells_to_world([0, idx]), [[2.0, 2.0], [8.0, 6.0]])


def test_extent_is_left_right_bottom_top_in_metres():
    # 11 columns x 7 rows of 0.25 m from (-1.5, 2.0): x spans 2.75 m, y 1.75 m
    g = GridMap(np.zeros((7, 11), bool), resolution=0.25, origin=(-1.5, 2.0))
    assert g.extent == (-1.5, 1.25, 2.0, 3.75)
    assert all(isinstance(v, float) for v in g.extent)
    x0, x1, y0, y1 = g.extent
    assert g.contains_world(x0, y0) and g.contains_world(x1 - 1e-9, y1 - 1e-9)
    assert not g.contains_world(x1, y0) and not g.contains_world(x0, y1)
    assert GridMap(np.zeros((2, 3), bool)).extent == (0.0, 3.0, 0.0, 2.0)


def test_neighbour_table_forbids_corner_cutting():
    # centre cell (1,1) free; (2,1) blocked  ->  diagonals (1,1)->(2,2) and (2,0) forbidden
    g = GridMap.from_rows(["...", "..@", "..."])
    c = g.index(1, 1)
    row = g.neighbour_table[c]
    targets = {tuple(MOVES[k]): int(t) for k, t in enumerate(row)}
    assert targets[(1, 0)] == -1  # into the obstacle
    assert targets[(1, 1)] == -1  # would cut the corner of (2, 1)
    assert targets[(1, -1)] == -1
    assert targets[(0, 1)] == g.index(1, 2)
    assert targets[(-1, 1)] == g.index(0, 2)
    assert targets[(-1, -1)] == g.index(0, 0)
    # an occupied cell has no moves
    assert (g.neighbour_table[g.index(2, 1)] == -1).all()
    # map edges: the corner cell has only 3 moves
    assert (g.neighbour_table[g.index(0, 0)] >= 0).sum() == 3


def test_diagonal_between_two_diagonal_obstacles_is_forbidden():
    g = GridMap.from_rows([".@", "@."])
    assert (g.neighbour_table[g.index(0, 0)] == -1).all()
    assert (g.neighbour_table[g.index(1, 1)] == -1).all()


def test_inflate_by_hand():
    occ = np.zeros((5, 5), bool)
    occ[2, 2] = True
    g = GridMap(occ, resolution=1.0)
    one = g.inflate(1.0).occupied
    expect = np.zeros((5, 5), bool)
    expect[2, 1:4] = True
    expect[1:4, 2] = True
    np.testing.assert_array_equal(one, expect)
    # radius sqrt(2) also takes the diagonal neighbours
    expect[1:4, 1:4] = True
    np.testing.assert_array_equal(g.inflate(SQRT2).occupied, expect)
    # resolution scales the radius: 0.5 m cells, 1 m radius = 2 cells straight
    g2 = GridMap(occ, resolution=0.5)
    infl = g2.inflate(1.0).occupied
    assert infl[2, 0] and infl[2, 4] and infl[0, 2] and not infl[0, 0]
    np.testing.assert_array_equal(g.inflate(0.0).occupied, occ)
    with pytest.raises(MapError):
        g.inflate(-1.0)


def test_path_length_cells_is_a_plus_b_sqrt2():
    g = GridMap(np.zeros((10, 10), bool))
    cells = [g.index(0, 0), g.index(1, 1), g.index(2, 2), g.index(3, 2), g.index(4, 2),
             g.index(5, 2), g.index(5, 3)]
    np.testing.assert_allclose(g.path_length_cells(cells), 4 + 2 * SQRT2)
    assert g.path_length_cells([g.index(3, 3)]) == 0.0


def test_obstacle_distance_metres():
    occ = np.zeros((1, 6), bool)
    occ[0, 0] = True
    g = GridMap(occ, resolution=0.5)
    np.testing.assert_allclose(g.obstacle_distance[0], [0, 0.5, 1.0, 1.5, 2.0, 2.5])
    assert np.isinf(GridMap(np.zeros((2, 2), bool)).obstacle_distance).all()


@pytest.mark.parametrize(
    "kwargs",
    [dict(occupied=np.zeros((0, 3), bool)), dict(occupied=np.zeros(4, bool)),
     dict(occupied=np.zeros((2, 2), bool), resolution=0.0),
     dict(occupied=np.zeros((2, 2), bool), origin=(np.nan, 0.0))],
)
def test_bad_grid_raises(kwargs):
    with pytest.raises(MapError):
        GridMap(**kwargs)


def test_components_join_only_what_the_moves_join():
    # the two halves touch only at a corner: no move crosses it (no corner cutting)
    g = GridMap.from_rows(["..#", "..#", "##.", "##."])
    c = g.components
    top_left, bottom_right = g.index(0, 3), g.index(2, 0)
    assert g.connected(g.index(0, 3), g.index(1, 2))
    assert not g.connected(top_left, bottom_right)
    assert not g.connected(top_left, g.index(2, 3))  # occupied
    assert c[g.index(2, 3)] == 0 and len(set(c[g.free_flat].tolist())) == 2


def test_components_match_the_move_graph_on_a_random_map():
    from scipy.sparse.csgraph import connected_components

    from formation_planner.exact import grid_graph

    g = GridMap(np.random.default_rng(3).random((40, 50)) < 0.35)
    _, ref = connected_components(grid_graph(g), directed=False)
    free = np.flatnonzero(g.free_flat)
    ours = g.components[free]
    # the same partition of the free cells: each label maps to one label of the other
    pairs = set(zip(ours.tolist(), ref[free].tolist(), strict=True))
    assert len(pairs) == len(set(ours.tolist())) == len(set(ref[free].tolist()))
    assert len(pairs) > 5  # the map is split, so the check means something
