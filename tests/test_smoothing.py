"""Tests of line-of-sight checks and shortcutting (formation_planner/smoothing.py)
and of the constraints the shipped warehouse map must meet."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from agv_common.errors import ParameterError, PlanningError
from agv_common.grid import MOVES, GridMap
from formation_planner.exact import astar
from formation_planner.maps import load_map, package_map
from formation_planner.smoothing import segment_cells, segment_free, shortcut


def _sat_touches(a, b, ix, iy) -> bool:
    """Exact test: does the closed segment a-b meet the closed unit square of
    cell (ix, iy)? (separating axis theorem)"""
    lo, hi = np.array([ix, iy], float), np.array([ix + 1, iy + 1], float)
    if max(a[0], b[0]) < lo[0] or min(a[0], b[0]) > hi[0]:
        return False
    if max(a[1], b[1]) < lo[1] or min(a[1], b[1]) > hi[1]:
        return False
    n = np.array([b[1] - a[1], a[0] - b[0]])
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [lo[0], hi[1]], [hi[0], hi[1]]])
    s = (corners - a) @ n
    return bool(s.min() <= 0 <= s.max())


def _length(p):
    return float(np.sum(np.hypot(*np.diff(p, axis=0).T))) if len(p) > 1 else 0.0


# ------------------------------------------------------------- segment_free
def test_corner_grazing_segment_rejected():
    # obstacle (1, 1) = square [1, 2] x [1, 2]; the segment x + y = 2 touches its corner (1, 1)
    occ = np.zeros((3, 3), bool)
    occ[1, 1] = True
    g = GridMap(occ)
    assert not segment_free(g, (0.25, 1.75), (1.75, 0.25))
    # shifted by 0.1 m it misses the square and is free
    assert segment_free(g, (0.2, 1.7), (1.7, 0.2))


def test_no_slipping_between_diagonal_obstacles():
    g = GridMap.from_rows(["@.", ".@"])  # (0,1) and (1,0) blocked
    g2 = GridMap(np.array([[True, False], [False, True]]))  # the other diagonal
    for grid in (g, g2):
        free = np.argwhere(~grid.occupied)  # (iy, ix)
        (y0, x0), (y1, x1) = free
        assert not segment_free(grid, grid.cell_to_world(x0, y0), grid.cell_to_world(x1, y1))


def test_segment_off_map_and_bad_points():
    g = GridMap(np.zeros((4, 4), bool), resolution=0.5, origin=(1.0, 1.0))
    assert segment_free(g, (1.25, 1.25), (2.75, 2.75))
    assert not segment_free(g, (1.25, 1.25), (3.5, 1.25))
    assert not segment_free(g, (0.5, 1.25), (1.25, 1.25))
    assert segment_free(g, (1.6, 2.2), (1.6, 2.2))  # a point
    with pytest.raises(ParameterError):
        segment_free(g, (np.nan, 1.0), (1.25, 1.25))
    with pytest.raises(ParameterError):
        segment_free(g, (1.0, 1.0, 1.0), (1.25, 1.25))


def test_segment_along_grid_line_touches_both_sides():
    occ = np.zeros((4, 4), bool)
    occ[0, 2] = True  # cell (2, 0) below the line y = 1
    g = GridMap(occ)
    assert not segment_free(g, (0.5, 1.0), (3.5, 1.0))
    assert segment_free(g, (0.5, 1.5), (3.5, 1.5))


def test_segment_free_matches_neighbour_table_moves():
    rng = np.random.default_rng(5)
    g = GridMap(rng.random((15, 15)) < 0.3)
    table = g.neighbour_table
    for c in np.flatnonzero(g.free_flat):
        ix, iy = g.unravel(c)
        p0 = g.cell_to_world(int(ix), int(iy))
        for k, (dx, dy) in enumerate(MOVES):
            jx, jy = int(ix) + dx, int(iy) + dy
            if not g.is_free(jx, jy):
                continue
            ok = segment_free(g, p0, g.cell_to_world(jx, jy))
            # an allowed move is a free segment; a corner-cutting diagonal is not
            assert ok == (table[c, k] >= 0)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-0.5, 6.5, allow_nan=False), min_size=4, max_size=4))
def test_segment_cells_is_exact_supercover(coords):
    g = GridMap(np.zeros((6, 6), bool))
    a, b = np.array(coords[:2]), np.array(coords[2:])
    ix, iy = segment_cells(g, a, b)
    got = set(zip(ix.tolist(), iy.tolist(), strict=True))
    want = {(x, y) for x in range(-2, 9) for y in range(-2, 9) if _sat_touches(a, b, x, y)}
    # the traversal may add cells within 1e-9 of the segment, never miss one
    assert want <= got
    extra = got - want
    for x, y in extra:
        d = _box_distance(a, b, x, y)
        assert d < 1e-6


def _box_distance(a, b, x, y):
    ts = np.linspace(0, 1, 2001)
    pts = a + ts[:, None] * (b - a)
    dx = np.maximum(0, np.maximum(x - pts[:, 0], pts[:, 0] - (x + 1)))
    dy = np.maximum(0, np.maximum(y - pts[:, 1], pts[:, 1] - (y + 1)))
    # sampling error is at most half a step along the segment
    return float(np.hypot(dx, dy).min()) - np.hypot(*(b - a)) / 4000


# ------------------------------------------------------------------ shortcut
def test_shortcut_open_map_is_straight():
    g = GridMap(np.zeros((20, 30), bool), resolution=0.5, origin=(-3.0, 2.0))
    s, t = int(g.index(0, 0)), int(g.index(29, 13))
    pts = g.cells_to_world(astar(g, s, t).cells)
    out = shortcut(g, pts)
    np.testing.assert_array_equal(out, [pts[0], pts[-1]])
    np.testing.assert_allclose(_length(out), np.hypot(29 * 0.5, 13 * 0.5))


def test_shortcut_small_inputs_and_errors():
    g = GridMap(np.zeros((3, 3), bool))
    np.testing.assert_array_equal(shortcut(g, np.zeros((0, 2))), np.zeros((0, 2)))
    np.testing.assert_array_equal(shortcut(g, [[0.5, 0.5]]), [[0.5, 0.5]])
    with pytest.raises(ParameterError):
        shortcut(g, [[0.5, 0.5, 0.5]])
    with pytest.raises(ParameterError):
        shortcut(g, [[0.5, np.inf], [1.5, 1.5]])


def test_shortcut_goes_round_a_wall():
    g = GridMap.from_rows([
        "........",
        "...@....",
        "...@....",
        "...@....",
        "........",
    ])
    s, t = int(g.index(0, 2)), int(g.index(7, 2))
    pts = g.cells_to_world(astar(g, s, t).cells)
    out = shortcut(g, pts)
    assert 2 < len(out) < len(pts)
    assert all(segment_free(g, p, q) for p, q in zip(out[:-1], out[1:], strict=True))
    assert _length(out) < _length(pts)


def test_shortcut_never_crosses_an_obstacle_random_grids():
    rng = np.random.default_rng(2024)
    done = 0
    for _ in range(60):
        h, w = rng.integers(8, 25, size=2)
        g = GridMap(rng.random((h, w)) < rng.uniform(0.1, 0.35),
                    resolution=float(rng.choice([0.5, 1.0, 2.0])),
                    origin=tuple(rng.uniform(-5, 5, 2)))
        free = np.flatnonzero(g.free_flat)
        if free.size < 2:
            continue
        s, t = (int(v) for v in rng.choice(free, 2, replace=False))
        try:
            cells = astar(g, s, t).cells
        except PlanningError:
            continue
        pts = g.cells_to_world(cells)
        out = shortcut(g, pts)
        np.testing.assert_array_equal(out[0], pts[0])
        np.testing.assert_array_equal(out[-1], pts[-1])
        assert len(out) <= len(pts)
        assert _length(out) <= _length(pts) + 1e-9
        # every kept point is one of the path's points, in order
        idx = [int(np.flatnonzero((pts == p).all(axis=1))[0]) for p in out]
        assert idx == sorted(idx)
        for p, q in zip(out[:-1], out[1:], strict=True):
            assert segment_free(g, p, q)
            # independent check: dense samples of the segment lie in free cells
            ts = np.linspace(0, 1, 400)
            xy = p + ts[:, None] * (q - p)
            cx = np.floor((xy[:, 0] - g.origin[0]) / g.resolution).astype(int)
            cy = np.floor((xy[:, 1] - g.origin[1]) / g.resolution).astype(int)
            assert not g.occupied[cy, cx].any()
        done += 1
    assert done >= 30


# ----------------------------------------------------------- warehouse map
LEADER = (1.8, 48.5)
FOLLOWERS = ((1.5, 49.5), (0.5, 48.5))
GOAL = (49.5, 0.5)


@pytest.fixture(scope="module")
def warehouse() -> GridMap:
    return load_map(package_map("warehouse")).grid()


def _clearance(g: GridMap, x: float, y: float) -> float:
    """Distance in metres from a point to the nearest occupied square."""
    iy, ix = np.nonzero(g.occupied)
    x0 = g.origin[0] + ix * g.resolution
    y0 = g.origin[1] + iy * g.resolution
    dx = np.maximum(0, np.maximum(x0 - x, x - (x0 + g.resolution)))
    dy = np.maximum(0, np.maximum(y0 - y, y - (y0 + g.resolution)))
    return float(np.hypot(dx, dy).min())


def test_warehouse_geometry(warehouse):
    g = warehouse
    assert (g.width, g.height, g.resolution, g.origin) == (50, 50, 1.0, (0.0, 0.0))
    for p in (LEADER, *FOLLOWERS, GOAL):
        assert g.is_free(*g.world_to_cell(*p))
        assert _clearance(g, *p) >= 3.5


def test_warehouse_aprons_and_no_perimeter_wall(warehouse):
    occ = warehouse.occupied
    assert not occ[44:50, 0:6].any()  # start corner, 6 m x 6 m
    assert not occ[0:6, 44:50].any()  # goal corner, 6 m x 6 m
    for edge in (occ[0, :], occ[-1, :], occ[:, 0], occ[:, -1]):
        assert edge.mean() < 0.5
    assert not occ[0, :].any() and not occ[-1, :].any() and not occ[:, 0].any()


def test_warehouse_straight_line_blocked(warehouse):
    assert not segment_free(warehouse, LEADER, GOAL)


def test_warehouse_shelves_are_rectangles_with_wide_aisles(warehouse):
    occ = warehouse.occupied
    labels, n = ndimage.label(occ, structure=np.ones((3, 3)))
    assert n >= 10
    boxes = []
    for k, sl in enumerate(ndimage.find_objects(labels), start=1):
        block = labels[sl] == k
        assert block.all()  # a filled rectangle
        hgt, wid = block.shape
        assert 2 <= min(hgt, wid) <= 3 and 8 <= max(hgt, wid) <= 14
        boxes.append((sl[1].start, sl[1].stop, sl[0].start, sl[0].stop))
    for i, (ax0, ax1, ay0, ay1) in enumerate(boxes):
        # to the map edge: touching (0) or an aisle of at least 5 m
        for gap in (ax0, 50 - ax1, ay0, 50 - ay1):
            assert gap == 0 or gap >= 5
        for bx0, bx1, by0, by1 in boxes[i + 1:]:
            gx = max(bx0 - ax1, ax0 - bx1, 0)
            gy = max(by0 - ay1, ay0 - by1, 0)
            assert np.hypot(gx, gy) >= 5


def test_warehouse_formation_path_on_inflated_map(warehouse):
    results = {}
    for name, g in (("raw", warehouse), ("inflated", warehouse.inflate(2.0))):
        s = int(g.index(*g.world_to_cell(*LEADER)))
        t = int(g.index(*g.world_to_cell(*GOAL)))
        for p in (*FOLLOWERS,):
            assert g.is_free(*g.world_to_cell(*p))
        cells = astar(g, s, t).cells
        results[name] = g.path_length_cells(cells)
        pts = shortcut(g, g.cells_to_world(cells))
        assert all(segment_free(g, p, q) for p, q in zip(pts[:-1], pts[1:], strict=True))
    straight = np.hypot(GOAL[0] - 1.5, LEADER[1] - GOAL[1])
    assert straight < results["raw"] <= results["inflated"]
