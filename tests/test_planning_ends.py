"""plan() ends at the exact start and goal (as Nav2's planners do), the goal's
yaw reaches the path's last pose, and the clearance fallback retries a refused
query at smaller inflations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_common.grid import GridMap
from agv_common.schema import ParamError
from agv_ros.conversions import array_to_path, quaternion_to_yaw, sec_to_time
from agv_ros.schemas import PLANNER
from formation_planner.planning import (
    FALLBACK_CODES,
    attach_exact_ends,
    fallback_radii,
    plan,
    plan_with_fallback,
)
from formation_planner.smoothing import segment_free

# 12 x 8 m, top row first: a block in the middle and a pillar.
ROOM = GridMap.from_rows([
    "............",
    "............",
    "...####.....",
    "...####..#..",
    "...####.....",
    "............",
    "............",
    "............",
])

# 15 x 15 m: a wall across the middle with a 3-cell gap (x = 6..8, y = 7), and
# a closed box with a 3 x 3 interior at the top right (interior x = 11..13, y = 11..13).
SPLIT = GridMap.from_rows([
    "..........#####",
    "..........#...#",
    "..........#...#",
    "..........#...#",
    "..........#####",
    "...............",
    "...............",
    "######...######",
    "...............",
    "...............",
    "...............",
    "...............",
    "...............",
    "...............",
    "...............",
])


def _length(pts: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0


def _assert_free(grid: GridMap, pts: np.ndarray) -> None:
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        assert segment_free(grid, a, b), f"segment {a} -> {b} is not free"


@pytest.mark.parametrize("planner", ["astar", "apf-aco"])
@pytest.mark.parametrize("smooth", [False, True])
def test_path_runs_from_exact_start_to_exact_goal(planner, smooth):
    start, goal = (0.2, 0.9), (11.3, 6.05)  # in cells (0, 0) and (11, 6), off their centres
    res = plan(ROOM, start, goal, planner, seed=1, smooth=smooth)
    assert res.ok, res.message
    np.testing.assert_array_equal(res.path[0], start)
    np.testing.assert_array_equal(res.path[-1], goal)
    _assert_free(ROOM, res.path)
    np.testing.assert_allclose(res.length_m, _length(res.path), rtol=1e-12)
    # the grid length stays the centre-to-centre length of the cell path
    ref = plan(ROOM, start, goal, planner, seed=1, smooth=smooth, exact_ends=False)
    assert res.grid_length_m == ref.grid_length_m
    np.testing.assert_array_equal(ref.path[0], ROOM.cell_to_world(0, 0))
    np.testing.assert_array_equal(ref.path[-1], ROOM.cell_to_world(11, 6))


def test_cell_centre_query_is_unchanged():
    """A query at cell centres gives the same points and lengths as before
    (the benchmark figures against the exact optimum do not move)."""
    s, g = ROOM.cell_to_world(0, 0), ROOM.cell_to_world(11, 7)
    for smooth in (False, True):
        a = plan(ROOM, s, g, "astar", smooth=smooth)
        b = plan(ROOM, s, g, "astar", smooth=smooth, exact_ends=False)
        np.testing.assert_array_equal(a.path, b.path)
        assert a.length_m == b.length_m and a.grid_length_m == b.grid_length_m


def test_many_off_centre_queries_stay_free_and_use_both_branches():
    """Random points strictly inside free cells: the ends are exact, every
    segment is free, and both ways of reaching an exact end occur (the cell
    centre replaced, or kept with the exact point after it)."""
    rng = np.random.default_rng(4)
    free = np.argwhere(~ROOM.occupied)  # (iy, ix)
    kinds = set()
    for _ in range(60):
        (iy0, ix0), (iy1, ix1) = free[rng.choice(len(free), 2, replace=False)]
        s = np.array([ix0, iy0]) + rng.uniform(0.05, 0.95, 2)
        g = np.array([ix1, iy1]) + rng.uniform(0.05, 0.95, 2)
        for smooth in (False, True):
            res = plan(ROOM, s, g, "astar", smooth=smooth)
            assert res.ok, res.message
            np.testing.assert_array_equal(res.path[0], s)
            np.testing.assert_array_equal(res.path[-1], g)
            _assert_free(ROOM, res.path)
            np.testing.assert_allclose(res.length_m, _length(res.path), rtol=1e-12)
            centres = plan(ROOM, s, g, "astar", smooth=smooth, exact_ends=False).path
            kinds.add(len(res.path) - len(centres))  # 0: both replaced, 1 or 2: appended
    assert 0 in kinds and (kinds & {1, 2}), kinds


def test_blocked_end_segment_keeps_the_cell_centre():
    # cell (1, 1) occupied; the path's last segment arrives at goal cell (2, 1)
    # from (1, 2)'s centre; the straight line to the exact goal would cut (1, 1)
    grid = GridMap.from_rows(["...", ".#.", "..."])
    pts = np.array([[0.5, 2.5], [1.5, 2.5], [2.5, 2.5], [2.5, 1.5]])
    out = attach_exact_ends(grid, [[0.5, 2.5], [1.5, 2.5], [2.5, 1.5]], (0.5, 2.5), (2.1, 1.1))
    assert not segment_free(grid, (1.5, 2.5), (2.1, 1.1))
    np.testing.assert_array_equal(out, [[0.5, 2.5], [1.5, 2.5], [2.5, 1.5], [2.1, 1.1]])
    # free end segments: the end points are replaced
    out = attach_exact_ends(grid, pts, (0.2, 2.2), (2.8, 1.2))
    np.testing.assert_array_equal(out, [[0.2, 2.2], [1.5, 2.5], [2.5, 2.5], [2.8, 1.2]])
    _assert_free(grid, out)


def test_start_and_goal_in_one_cell():
    res = plan(ROOM, (0.2, 0.3), (0.8, 0.6), "astar")
    assert res.ok
    np.testing.assert_array_equal(res.path, [[0.2, 0.3], [0.8, 0.6]])
    np.testing.assert_allclose(res.length_m, math.hypot(0.6, 0.3))
    same = plan(ROOM, (0.2, 0.3), (0.2, 0.3), "astar")
    assert same.ok and same.path.shape == (1, 2) and same.length_m == 0.0


def test_goal_yaw_in_the_last_pose_else_segment_headings():
    res = plan(ROOM, (0.2, 0.9), (11.3, 6.05), "astar", smooth=True)
    pts = res.path
    heads = np.arctan2(*np.diff(pts, axis=0).T[::-1])
    msg = array_to_path(pts, sec_to_time(0.0), "map", end_yaw=2.5)
    yaws = np.array([quaternion_to_yaw(p.pose.orientation) for p in msg.poses])
    assert len(msg.poses) == len(pts)
    np.testing.assert_allclose(yaws[:-1], heads, atol=1e-12)
    np.testing.assert_allclose(yaws[-1], 2.5, atol=1e-12)
    np.testing.assert_allclose([msg.poses[-1].pose.position.x, msg.poses[-1].pose.position.y], (11.3, 6.05))
    # no goal yaw: the last pose faces along the last segment
    msg = array_to_path(pts, sec_to_time(0.0), "map")
    yaws = np.array([quaternion_to_yaw(p.pose.orientation) for p in msg.poses])
    np.testing.assert_allclose(yaws, np.append(heads, heads[-1]), atol=1e-12)


def test_fallback_radii():
    assert fallback_radii(3.1, 1.2) == pytest.approx((3.1, 2.15, 1.675, 1.2))
    assert fallback_radii(3.1, 1.2)[-1] == 1.2
    assert fallback_radii(2.0, 0.0) == (2.0,)  # 0: no fallback
    assert fallback_radii(2.0, 2.0) == (2.0,)
    assert fallback_radii(2.0, 1.0, tries=1) == (2.0, 1.0)
    assert {c.name for c in FALLBACK_CODES} == {"START_OCCUPIED", "GOAL_OCCUPIED", "NO_VALID_PATH"}


def test_fallback_finds_the_narrow_gap_and_reports_the_inflation():
    start, goal = (2.3, 2.2), (7.4, 11.6)
    assert plan(SPLIT.inflate(2.5), start, goal, "astar").error == "NO_VALID_PATH"  # the gap is closed
    fb = plan_with_fallback(SPLIT, start, goal, fallback_radii(2.5, 1.0), "astar", smooth=True,
                            inflate=SPLIT.inflate)
    res = fb.result
    assert res.ok, res.message
    assert fb.inflation_m == 1.75  # the first smaller radius that opens the gap (the middle cell is 2 m away)
    assert [(r, a.error) for r, a in fb.attempts] == [(2.5, "NO_VALID_PATH"), (1.75, "NONE")]
    np.testing.assert_array_equal(res.path[0], start)
    np.testing.assert_array_equal(res.path[-1], goal)
    _assert_free(SPLIT.inflate(1.75), res.path)
    # inflated grids come from the caller's function (the node's cache)
    asked = []

    def inflate(r):
        asked.append(r)
        return SPLIT.inflate(r)

    plan_with_fallback(SPLIT, start, goal, fallback_radii(2.5, 1.0), "astar", inflate=inflate)
    assert asked == [2.5, 1.75]


def test_fallback_refused_everywhere_reports_the_last_error():
    # the goal, in the closed box, is occupied at 2.5 m and enclosed at every smaller inflation
    start, goal = (2.5, 2.5), (12.5, 12.5)
    fb = plan_with_fallback(SPLIT, start, goal, fallback_radii(2.5, 1.0), "astar", inflate=SPLIT.inflate)
    assert not fb.result.ok and fb.result.path.shape == (0, 2)
    assert [a.error for _, a in fb.attempts] == ["GOAL_OCCUPIED", "NO_VALID_PATH", "NO_VALID_PATH",
                                                 "NO_VALID_PATH"]
    assert (fb.result.error, fb.result.error_code) == ("NO_VALID_PATH", 208)
    assert fb.inflation_m == 1.0 and [r for r, _ in fb.attempts] == [2.5, 1.75, 1.375, 1.0]


def test_fallback_stops_at_other_errors():
    fb = plan_with_fallback(SPLIT, (2.5, 2.5), (30.0, 2.5), fallback_radii(2.5, 1.0), "astar",
                            inflate=SPLIT.inflate)
    assert fb.result.error == "GOAL_OUTSIDE_MAP" and len(fb.attempts) == 1 and fb.inflation_m == 2.5


def test_fallback_does_not_replan_an_identical_grid():
    # on a 1 m grid, 0.6 m and 0.3 m inflate nothing (no other cell centre is that close)
    fb = plan_with_fallback(SPLIT, (2.5, 2.5), (12.5, 12.5), fallback_radii(0.6, 0.3), "astar",
                            inflate=SPLIT.inflate)
    assert [r for r, _ in fb.attempts] == pytest.approx([0.6, 0.45, 0.375, 0.3])
    assert len({id(a) for _, a in fb.attempts}) == 1 and fb.result.error == "NO_VALID_PATH"


def test_min_inflation_radius_is_validated():
    cfg = PLANNER.configure({"inflation_radius": 2.0, "min_inflation_radius": 0.5})
    assert (cfg.inflation_radius, cfg.min_inflation_radius) == (2.0, 0.5)
    assert PLANNER.configure({}).min_inflation_radius == 0.0
    with pytest.raises(ParamError) as exc:
        PLANNER.configure({"inflation_radius": 1.0, "min_inflation_radius": 1.5})
    assert exc.value.param == "min_inflation_radius"


def test_a_goal_near_a_wall_is_reached_from_its_cell_centre_not_along_the_wall():
    """With the shortcuts' clearance test (``visible``), the last cell centre
    is kept when the straight leg to an exact goal near a wall would run
    along the wall; without it the goal replaces the last point."""
    grid = GridMap.from_rows(["......"])  # one row of cells: y in [0, 1]
    pts = np.array([[0.5, 0.5], [5.5, 0.5]])
    goal = (5.4, 0.9)  # 0.1 from the map's upper edge

    def visible(a, b):  # the straight way keeps 0.3 from y = 0 and y = 1
        ys = np.linspace(a[1], b[1], 50)
        return bool(np.all(np.minimum(ys, 1.0 - ys) >= 0.3))

    np.testing.assert_array_equal(attach_exact_ends(grid, pts, (0.5, 0.5), goal), [[0.5, 0.5], [5.4, 0.9]])
    np.testing.assert_array_equal(attach_exact_ends(grid, pts, (0.5, 0.5), goal, visible),
                                  [[0.5, 0.5], [5.5, 0.5], [5.4, 0.9]])


def test_a_radius_that_walls_the_goal_off_falls_back_to_a_smaller_one():
    from agv_common.errors import ErrorCode
    from formation_planner.planning import plan_with_fallback

    occ = np.zeros((40, 60), dtype=bool)  # 0.25 m cells: 15 m x 10 m
    occ[:, 30] = True
    occ[18:22, 30] = False  # a 1 m door: open for r = 0.3, shut for r = 1.0
    raw = GridMap(occ, resolution=0.25)
    fb = plan_with_fallback(raw, (2.0, 5.0), (13.0, 5.0), [1.0, 0.3], "apf-aco", seed=0, time_limit_s=60.0)
    assert fb.result.ok and fb.inflation_m == pytest.approx(0.3)
    (r0, first), _ = fb.attempts
    assert r0 == pytest.approx(1.0) and first.error_code == ErrorCode.NO_VALID_PATH
    assert "walled off" in first.message


@pytest.mark.parametrize("end", ["start", "goal"])
def test_an_end_clear_of_the_inflation_in_a_cell_inside_it_is_left_straight(end):
    """An untuned fleet file's leader at (4, 35), a cell corner 2.24 m from a
    shelf's corner: clear of the 1.9 m inflation itself, but the centre of
    its cell is not. The way out of the inflated zone led to the nearest
    free cell's centre, north-west, and the path turned back south from
    there (2.36 rad on the spot for the AGV; as a goal, 2.82 rad just before
    it); now the path leaves (reaches) the point straight, keeping the
    inflation's clearance."""
    from agv_common.clearance import clearance, planning_grid
    from formation_planner.maps import load_map

    raw = load_map("warehouse").grid()
    corner, far = np.array([4.0, 35.0]), (40.5, 6.2)
    assert clearance(raw, corner[None, :])[0] > 1.9 and planning_grid(raw, 1.9).occupied[35, 4]
    a, b = (corner, far) if end == "start" else (far, corner)
    fb = plan_with_fallback(raw, a, b, [1.9], "astar", smooth=True)
    assert fb.result.ok
    p = fb.result.path if end == "start" else fb.result.path[::-1]  # from the corner on
    np.testing.assert_array_equal(p[0], corner)
    d = np.diff(p[:3], axis=0)
    assert abs(math.remainder(math.atan2(d[1, 1], d[1, 0]) - math.atan2(d[0, 1], d[0, 0]), 2 * math.pi)) < math.pi / 2
    line = corner + np.linspace(0.0, 1.0, 200)[:, None] * (p[1] - corner)
    assert segment_free(raw, corner, p[1]) and clearance(raw, line).min() >= 1.9 - 1e-9
