"""Tests of the exact clearance function (agv_common/clearance.py)."""

import numpy as np
import pytest

import agv_common.clearance as clearance_module
from agv_common.clearance import MapClearance, clearance, planning_grid
from agv_common.errors import MapError
from agv_common.grid import GridMap


def _brute_force(grid: GridMap, pts: np.ndarray, border_is_wall: bool) -> np.ndarray:
    """Distance to every occupied square (and the edge), the slow way."""
    res = grid.resolution
    x0, x1, y0, y1 = grid.extent
    iy, ix = np.nonzero(grid.occupied)
    lo = np.column_stack([x0 + ix * res, y0 + iy * res])  # lower-left corners (n, 2)
    hi = lo + res
    out = np.empty(len(pts))
    for k, p in enumerate(pts):
        if not (x0 <= p[0] < x1 and y0 <= p[1] < y1):
            out[k] = 0.0
            continue
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        d = np.hypot(gap[:, 0], gap[:, 1]).min() if len(lo) else np.inf
        if border_is_wall:
            d = min(d, p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1])
        out[k] = d
    return out


@pytest.fixture
def single():
    # 7 x 7 cells of 0.5 m from (-1, 2); cell (ix=2, iy=3) occupied: the square [0, 0.5] x [3.5, 4]
    occ = np.zeros((7, 7), bool)
    occ[3, 2] = True
    return GridMap(occ, resolution=0.5, origin=(-1.0, 2.0))


def test_single_cell_side_and_corner(single):
    pts = [
        [0.5 + 0.3, 3.75],  # right of the square, level with it: 0.3
        [0.25, 3.5 - 0.2],  # below it: 0.2
        [-0.4, 3.6],  # left of it: 0.4
        [0.5 + 0.3, 4.0 + 0.4],  # diagonal to the upper-right corner (0.5, 4.0): 0.5
        [0.0 - 0.6, 3.5 - 0.8],  # diagonal to the lower-left corner (0, 3.5): 1.0
    ]
    d = clearance(single, pts, border_is_wall=False)
    np.testing.assert_allclose(d, [0.3, 0.2, 0.4, 0.5, 1.0], rtol=0, atol=1e-12)


def test_inside_and_on_the_edge_of_an_occupied_cell_is_zero(single):
    pts = [[0.25, 3.75], [0.01, 3.99], [0.5, 3.7], [0.0, 3.5], [0.25, 4.0]]  # inside, inside, edge, corner, edge
    np.testing.assert_array_equal(clearance(single, pts), np.zeros(5))


def test_border_distance(single):
    # the map spans x in [-1, 2.5), y in [2, 5.5)
    pts = [[-0.9, 4.9], [2.4, 2.35], [1.5, 5.3], [1.9, 2.0]]
    d = clearance(single, pts, border_is_wall=True)
    # (-0.9, 4.9): wall 0.1 away, the cell farther; (2.4, 2.35): right edge 0.1; (1.5, 5.3): top 0.2
    np.testing.assert_allclose(d, [0.1, 0.1, 0.2, 0.0], rtol=0, atol=1e-12)
    # without the wall, the obstacle is what counts
    d = clearance(single, [[-0.9, 4.9], [2.4, 2.35]], border_is_wall=False)
    np.testing.assert_allclose(d, [np.hypot(0.9, 0.9), np.hypot(1.9, 1.15)], rtol=0, atol=1e-12)


def test_off_the_map_is_zero(single):
    pts = [[-1.01, 3.0], [2.5, 3.0], [0.0, 5.5], [100.0, -100.0], [0.0, 1.999]]
    for wall in (True, False):
        np.testing.assert_array_equal(clearance(single, pts, border_is_wall=wall), np.zeros(5))


def test_empty_map_is_inf_without_the_wall():
    g = GridMap(np.zeros((4, 6), bool), resolution=0.25, origin=(1.0, 1.0))
    pts = [[1.1, 1.2], [2.0, 1.5]]
    np.testing.assert_array_equal(clearance(g, pts, border_is_wall=False), [np.inf, np.inf])
    np.testing.assert_allclose(clearance(g, pts), [0.1, 0.5], rtol=0, atol=1e-12)


def test_full_map_is_zero():
    g = GridMap(np.ones((3, 3), bool))
    np.testing.assert_array_equal(clearance(g, [[0.5, 0.5], [1.5, 1.5]], border_is_wall=False), [0.0, 0.0])


def test_interior_cells_are_not_needed():
    # a 5 x 5 block: the nearest point to (x, 2.5) left of it is on its west face
    occ = np.zeros((9, 15), bool)
    occ[2:7, 5:10] = True
    g = GridMap(occ)
    d = clearance(g, [[1.0, 4.5], [12.25, 4.5], [7.5, 4.5], [3.0, 0.0 + 1.0]], border_is_wall=False)
    np.testing.assert_allclose(d, [4.0, 2.25, 0.0, np.hypot(2.0, 1.0)], rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("wall", [True, False])
def test_agrees_with_brute_force_on_a_random_map(seed, wall):
    rng = np.random.default_rng(seed)
    occ = rng.random((23, 31)) < (0.05, 0.2, 0.5)[seed]
    g = GridMap(occ, resolution=0.3, origin=(-2.0, 1.5))
    x0, x1, y0, y1 = g.extent
    pts = rng.uniform([x0 - 0.5, y0 - 0.5], [x1 + 0.5, y1 + 0.5], (600, 2))
    # and points exactly on cell corners and edges
    cx = x0 + rng.integers(0, g.width + 1, 100) * g.resolution
    cy = y0 + rng.integers(0, g.height + 1, 100) * g.resolution
    pts = np.vstack([pts, np.column_stack([cx, cy]), np.column_stack([cx, cy + 0.1])])
    np.testing.assert_allclose(clearance(g, pts, border_is_wall=wall), _brute_force(g, pts, wall),
                               rtol=0, atol=1e-9)


def test_large_map_subset_against_brute_force():
    rng = np.random.default_rng(5)
    occ = np.zeros((1000, 1000), bool)
    for _ in range(200):
        x, y = rng.integers(0, 1000, 2)
        w, h = rng.integers(2, 50, 2)
        occ[y:y + h, x:x + w] = True
    g = GridMap(occ, resolution=0.05, origin=(0.0, 0.0))
    pts = rng.uniform(0.0, 50.0, (10_000, 2))
    d = clearance(g, pts)
    assert d.shape == (10_000,) and np.isfinite(d).all() and (d >= 0).all()
    sub = pts[::100]
    np.testing.assert_allclose(d[::100], _brute_force(g, sub, True), rtol=0, atol=1e-9)


def test_no_points_and_shape():
    g = GridMap(np.zeros((2, 2), bool))
    out = clearance(g, np.zeros((0, 2)))
    assert out.shape == (0,) and out.dtype == float
    assert clearance(g, [[1.0, 1.0]]).shape == (1,)


@pytest.mark.parametrize("bad", [
    [1.0, 2.0],  # 1-D
    [[1.0, 2.0, 3.0]],  # (1, 3)
    np.zeros((2, 2, 2)),
    [[0.5, np.nan]],
    [[np.inf, 0.5]],
    [["a", "b"]],
    [[1.0, 2.0], [3.0]],  # ragged
])
def test_bad_points_raise_map_error(bad):
    g = GridMap(np.zeros((2, 2), bool))
    with pytest.raises(MapError):
        clearance(g, bad)
    assert issubclass(MapError, ValueError)


def test_bad_grid_raises_map_error():
    with pytest.raises(MapError):
        clearance(np.zeros((2, 2), bool), [[0.5, 0.5]])


def test_planning_grid_keeps_clear_of_obstacle_points():
    g = GridMap.from_rows([".....", ".....", "....."])
    # radius 0: only the cell holding the point is blocked
    np.testing.assert_array_equal(planning_grid(g, 0.0, [[2.5, 1.5]]).occupied,
                                  [[0, 0, 0, 0, 0], [0, 0, 1, 0, 0], [0, 0, 0, 0, 0]])
    # 0.9 m: the edge blocks rows 0 and 2 (0.5 m), the point its own cell only (neighbours 1 m away)
    np.testing.assert_array_equal(planning_grid(g, 0.9, [[2.5, 1.5]]).occupied,
                                  [[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [1, 1, 1, 1, 1]])
    # 1.1 m: the neighbours go too; a point off the map changes nothing
    assert planning_grid(g, 1.1, [[2.5, 1.5]]).occupied.all()
    np.testing.assert_array_equal(planning_grid(g, 0.4, [[-3.0, 1.0]]).occupied, planning_grid(g, 0.4).occupied)
    with pytest.raises(MapError):
        planning_grid(g, 0.4, [[np.nan, 1.0]])


def test_planning_grid_equals_the_exact_clearance_test_at_every_free_centre():
    """The distance-transform bounds only skip the exact query where they
    decide the test: the grid is the one the exact clearance at every free
    centre gives, on random maps, resolutions, origins and radii (the radii
    on and beside the bounds' edges)."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        h, w = (int(v) for v in rng.integers(3, 40, 2))
        occ = rng.random((h, w)) < rng.uniform(0.0, 0.4)
        res = float(rng.choice([0.05, 0.5, 1.0, 2.0]))
        g = GridMap(occ, resolution=res, origin=(float(rng.uniform(-3, 3)), 1.0))
        free = np.flatnonzero(~occ.ravel())
        for r in np.array([0.3, 0.5, 0.5 * np.sqrt(2.0), 1.0, 1.3, 2.5]) * res:
            expect = occ.copy()
            if free.size:
                expect.ravel()[free[clearance(g, g.cells_to_world(free)) < r - 1e-9]] = True
            np.testing.assert_array_equal(planning_grid(g, r).occupied, expect)


def test_the_nearest_centres_shortcut_and_the_ball_query_agree(monkeypatch):
    """clearance() looks at the few nearest boundary centres first and runs the
    ball query only where the ball may hold more: both ways give the same
    distances, whichever way each point goes."""
    from agv_common import clearance as mod
    from formation_planner.maps import load_map

    rng = np.random.default_rng(7)
    for name in ("warehouse", "movingai-room"):
        grid = load_map(name).grid()
        x0, x1, y0, y1 = grid.extent
        pts = np.column_stack([rng.uniform(x0, x1, 3000), rng.uniform(y0, y1, 3000)])
        got = {}
        for k in (1, 8, 10_000):  # 1: nearly every point takes the ball query; 10_000: none does
            monkeypatch.setattr(mod, "_NEAREST_K", k)
            got[k] = mod.clearance(grid, pts)
        np.testing.assert_array_equal(got[1], got[10_000])
        np.testing.assert_array_equal(got[8], got[10_000])


@pytest.mark.parametrize("wall", [True, False])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_at_least_gives_the_exact_test_s_booleans(seed, wall, monkeypatch):
    """MapClearance.at_least against ``clearance >= d``: random points (off the
    map and in shelves too) and thresholds, among them each point's own
    clearance (a tie is clear) and the values one ulp either side; and the
    bounds decide most points (else the shortcut would buy nothing)."""
    rng = np.random.default_rng(seed)
    occ = rng.random((30, 40)) < 0.15
    grid = GridMap(occ, resolution=0.25, origin=(-2.0, 1.0))
    x0, x1, y0, y1 = grid.extent
    pts = np.column_stack([rng.uniform(x0 - 0.5, x1 + 0.5, 400), rng.uniform(y0 - 0.5, y1 + 0.5, 400)])
    fn = MapClearance(grid, border_is_wall=wall)
    exact = clearance(grid, pts, border_is_wall=wall)
    np.testing.assert_array_equal(fn(pts), exact)
    for need in (0.0, -1.0, 0.1, 0.3, 0.6, 1.5):
        np.testing.assert_array_equal(fn.at_least(pts, need), exact >= need)
    finite = exact[np.isfinite(exact) & (exact > 0)]
    for e in finite[:60]:
        for need in (np.nextafter(e, -np.inf), e, np.nextafter(e, np.inf)):
            np.testing.assert_array_equal(fn.at_least(pts, need), exact >= need)
    # once the sub-cells' centres are known, the bounds decide most points
    calls = []
    monkeypatch.setattr(clearance_module, "clearance", lambda g, p, **kw: calls.append(len(p)) or clearance(g, p, **kw))
    np.testing.assert_array_equal(fn.at_least(pts, 0.6), exact >= 0.6)
    assert 0 < sum(calls) < 0.25 * len(pts)


def test_at_least_refuses_bad_input(single):
    fn = MapClearance(single)
    with pytest.raises(MapError, match="finite"):
        fn.at_least([[0.0, 3.0]], float("nan"))
    with pytest.raises(MapError, match="shape"):
        fn.at_least([0.0, 3.0], 0.5)
    with pytest.raises(MapError, match="GridMap"):
        MapClearance(np.zeros((3, 3)))
    assert fn.at_least(np.zeros((0, 2)), 0.5).shape == (0,)
