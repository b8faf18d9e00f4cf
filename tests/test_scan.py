"""Tests of agv_sim.scan: beam geometry (LaserScan semantics), exact ranges
to walls, the map edge and discs, own disc ignored, parked discs seen,
range limits (REP 117), noise from a seeded Generator only, the scan
schedule, validation, and agreement with a slow brute-force reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_common.grid import GridMap
from agv_fleet.bench_sim import bench_grid, start_poses
from agv_sim.errors import SimParameterError
from agv_sim.kinematics import SimConfig
from agv_sim.scan import ScanConfig, ScanMap, ScanSchedule, scan_map_for, scan_ranges

R = 0.3
EXACT = ScanConfig(noise_std_m=0.0)  # 180 beams, full circle, 0.05 .. 8 m
K_FWD, K_LEFT, K_BACK, K_RIGHT = 90, 135, 0, 45  # beams at 0, pi/2, -pi, -pi/2 (2 degrees apart)


def open_grid(w: int, h: int, res: float = 1.0, origin=(0.0, 0.0)) -> GridMap:
    return GridMap(np.zeros((h, w), dtype=bool), res, origin)


def scan1(pose, grid=None, discs=None, cfg=EXACT, **kw) -> np.ndarray:
    """One scanner at ``pose`` whose own disc is discs[0] (prepended)."""
    others = np.zeros((0, 2)) if discs is None else np.asarray(discs, dtype=float).reshape(-1, 2)
    d = np.vstack([np.asarray(pose, dtype=float)[None, :2], others])
    return scan_ranges(np.asarray([pose], dtype=float), d, R, grid, cfg, **kw)[0]


# ------------------------------------------------------------------ brute force
def _ray_box(ox, oy, dx, dy, x0, x1, y0, y1):
    """Entry distance of rays into boxes [x0, x1] x [y0, y1] (inf for a miss), numpy over boxes."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if dx != 0.0:
            a, b = (x0 - ox) / dx, (x1 - ox) / dx
            tx0, tx1 = np.minimum(a, b), np.maximum(a, b)
        else:
            inside = (x0 <= ox) & (ox <= x1)
            tx0, tx1 = np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
        if dy != 0.0:
            a, b = (y0 - oy) / dy, (y1 - oy) / dy
            ty0, ty1 = np.minimum(a, b), np.maximum(a, b)
        else:
            inside = (y0 <= oy) & (oy <= y1)
            ty0, ty1 = np.where(inside, -np.inf, np.inf), np.where(inside, np.inf, -np.inf)
    t0, t1 = np.maximum(tx0, ty0), np.minimum(tx1, ty1)
    return np.where((t0 <= t1) & (t1 >= 0.0), np.maximum(t0, 0.0), np.inf)


def brute_ranges(poses, discs, r, grid, cfg, own):
    """Exact ranges by testing every ray against every occupied square, the
    map rectangle and every disc (loops over rays; slow)."""
    poses = np.asarray(poses, dtype=float)
    out = np.full((poses.shape[0], cfg.n_beams), np.inf)
    if grid is not None:
        iy, ix = np.nonzero(grid.occupied)
        res = grid.resolution
        gx0, gx1, gy0, gy1 = grid.extent
        bx0, by0 = gx0 + ix * res, gy0 + iy * res
    for i, (x, y, yaw) in enumerate(poses):
        for k in range(cfg.n_beams):
            a = yaw + cfg.angle_min_rad + k * cfg.angle_increment_rad
            dx, dy = math.cos(a), math.sin(a)
            best = math.inf
            if grid is not None:
                if not (gx0 <= x < gx1 and gy0 <= y < gy1):
                    best = 0.0
                else:
                    edge = min((gx1 - x) / dx if dx > 0 else (gx0 - x) / dx if dx < 0 else math.inf,
                               (gy1 - y) / dy if dy > 0 else (gy0 - y) / dy if dy < 0 else math.inf)
                    best = min(best, edge)
                    if ix.size:
                        best = min(best, float(_ray_box(x, y, dx, dy, bx0, bx0 + res, by0, by0 + res).min()))
            for j, (cx, cy) in enumerate(discs):
                if j == own[i]:
                    continue
                ex, ey = cx - x, cy - y
                if ex * ex + ey * ey <= r * r:
                    best = 0.0
                    continue
                b = dx * ex + dy * ey
                disc = r * r - (ex * ex + ey * ey - b * b)
                if disc >= 0.0 and b > 0.0:
                    best = min(best, b - math.sqrt(disc))
            out[i, k] = best
    out[out > cfg.range_max_m] = np.inf
    out[out < cfg.range_min_m] = -np.inf
    return out


# ------------------------------------------------------------------ beams
def test_beam_angles_follow_laserscan_semantics():
    full = ScanConfig(n_beams=180)
    assert full.full_circle
    np.testing.assert_allclose([full.angle_min_rad, full.angle_increment_rad, full.angle_max_rad],
                               [-math.pi, 2 * math.pi / 180, math.pi - 2 * math.pi / 180], rtol=0, atol=1e-15)
    a = full.beam_angles()
    assert a.shape == (180,)
    np.testing.assert_allclose(a[[K_BACK, K_RIGHT, K_FWD, K_LEFT]], [-math.pi, -math.pi / 2, 0.0, math.pi / 2],
                               rtol=0, atol=1e-15)
    part = ScanConfig(n_beams=5, fov_rad=math.pi)  # edges included: -90, -45, 0, 45, 90 degrees
    assert not part.full_circle
    np.testing.assert_allclose(part.beam_angles(), np.radians([-90, -45, 0, 45, 90]), rtol=0, atol=1e-15)
    np.testing.assert_allclose([part.angle_min_rad, part.angle_max_rad, part.angle_increment_rad],
                               [-math.pi / 2, math.pi / 2, math.pi / 4], rtol=0, atol=1e-15)
    assert ScanConfig(fov_rad=2 * math.pi + 5e-13).full_circle  # rounding of 2 pi still a full circle
    assert full.scan_time_s(0.05) == 0.05 and ScanConfig(period_s=0.2).scan_time_s(0.05) == 0.2


# ------------------------------------------------------------------ walls and edge
def test_beam_straight_at_a_wall_and_the_map_edge():
    # 10 x 6 map, 0.5 m cells, origin (-1, 2): a wall column at ix = 7, i.e. x in [2.5, 3.0]
    occ = np.zeros((6, 10), dtype=bool)
    occ[:, 7] = True
    g = GridMap(occ, 0.5, (-1.0, 2.0))  # extent x [-1, 4], y [2, 5]
    x, y = 0.3, 3.1
    r = scan1([x, y, 0.0], g)
    np.testing.assert_allclose(r[[K_FWD, K_LEFT, K_BACK, K_RIGHT]], [2.5 - x, 5.0 - y, x + 1.0, y - 2.0],
                               rtol=0, atol=1e-12)
    # turned left by 90 degrees, each wall is seen a quarter turn (45 beams) further clockwise
    r90 = scan1([x, y, math.pi / 2], g)
    np.testing.assert_allclose(r90[[K_RIGHT, K_FWD, K_LEFT]], [2.5 - x, 5.0 - y, x + 1.0], rtol=0, atol=1e-12)
    # a slanted beam: 2 degrees left of forward still meets the wall face x = 2.5
    np.testing.assert_allclose(r[K_FWD + 1], (2.5 - x) / math.cos(math.radians(2)), rtol=0, atol=1e-12)


def test_range_max_gives_inf_and_range_min_minus_inf():
    g = open_grid(20, 3)
    cfg = ScanConfig(noise_std_m=0.0, range_max_m=5.0)
    near = scan1([15.01, 1.5, 0.0], g, cfg=cfg)[K_FWD]   # edge 4.99 m ahead
    far = scan1([14.99, 1.5, 0.0], g, cfg=cfg)[K_FWD]    # edge 5.01 m ahead
    np.testing.assert_allclose(near, 4.99, rtol=0, atol=1e-12)
    assert far == np.inf
    # a wall closer than range_min: -inf (REP 117), here with range_min above the distance
    close = ScanConfig(noise_std_m=0.0, range_min_m=0.5)
    r = scan1([19.6, 1.5, 0.0], g, cfg=close)
    assert r[K_FWD] == -np.inf
    assert r[K_BACK] == np.inf  # 19.6 m behind, beyond range_max 8 m
    # a scanner off the map, inside an occupied cell or inside another disc sees it at 0
    zero_min = ScanConfig(noise_std_m=0.0, range_min_m=0.0)
    assert np.all(scan1([25.0, 1.5, 0.0], g) == -np.inf)
    assert np.all(scan1([25.0, 1.5, 0.0], g, cfg=zero_min) == 0.0)
    walled = GridMap(np.eye(3, dtype=bool))
    assert np.all(scan1([1.5, 1.5, 0.0], walled, cfg=zero_min) == 0.0)
    assert np.all(scan1([0.0, 0.0, 0.0], None, discs=[[0.1, 0.0]], cfg=zero_min) == 0.0)


def test_no_walls_and_no_discs_is_all_inf():
    r = scan1([3.0, -4.0, 1.0], None)
    assert r.shape == (180,) and np.all(r == np.inf)


# ------------------------------------------------------------------ discs
def test_beam_at_another_disc_own_disc_ignored():
    x, y = 1.0, 2.0
    r = scan1([x, y, 0.0], None, discs=[[x + 2.0, y]])
    np.testing.assert_allclose(r[K_FWD], 2.0 - R, rtol=0, atol=1e-12)
    # the neighbouring beam (2 degrees) hits the circle off-centre: b - sqrt(r^2 - c^2)
    a = math.radians(2.0)
    b, c2 = 2.0 * math.cos(a), (2.0 * math.sin(a)) ** 2
    np.testing.assert_allclose(r[K_FWD + 1], b - math.sqrt(R * R - c2), rtol=0, atol=1e-12)
    # a 0.3 m disc at 2 m subtends asin(0.15) = 8.6 degrees each side: beams 86..94 see it, 85/95 do not
    seen = np.flatnonzero(np.isfinite(r))
    np.testing.assert_array_equal(seen, np.arange(86, 95))
    # only its own disc: nothing to see
    assert np.all(scan1([x, y, 0.7], None) == np.inf)


def test_fleet_scan_sees_others_and_parked_discs_not_itself():
    agvs = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, math.pi]])
    parked = np.array([[0.0, 2.5]])
    discs = np.vstack([agvs[:, :2], parked])
    r = scan_ranges(agvs, discs, R, None, EXACT)  # default: scanner i owns discs[i]
    np.testing.assert_allclose(r[0, [K_FWD, K_LEFT]], [3.0 - R, 2.5 - R], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r[1, K_FWD], 3.0 - R, rtol=0, atol=1e-12)  # facing -x, sees AGV 0
    # explicit self_index gives the same; -1 for a scanner without a disc (it sees the others)
    r2 = scan_ranges(agvs, discs, R, None, EXACT, self_index=np.array([0, 1]))
    np.testing.assert_array_equal(r, r2)
    probe = scan_ranges(np.array([[0.0, -2.0, math.pi / 2]]), discs, R, None, EXACT, self_index=np.array([-1]))
    np.testing.assert_allclose(probe[0, K_FWD], 2.0 - R, rtol=0, atol=1e-12)
    # a disc is not seen through another one (the nearer hit wins)
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    r3 = scan_ranges(np.array([[0.0, 0.0, 0.0]]), line, R, None, EXACT)
    np.testing.assert_allclose(r3[0, K_FWD], 1.0 - R, rtol=0, atol=1e-12)


def test_disc_behind_a_wall_is_hidden_and_wall_behind_a_disc_too():
    occ = np.zeros((3, 10), dtype=bool)
    occ[:, 5] = True  # wall x in [5, 6]
    g = GridMap(occ)
    r = scan1([2.0, 1.5, 0.0], g, discs=[[7.5, 1.5]])
    np.testing.assert_allclose(r[K_FWD], 3.0, rtol=0, atol=1e-12)
    r = scan1([2.0, 1.5, 0.0], g, discs=[[3.5, 1.5]])
    np.testing.assert_allclose(r[K_FWD], 1.5 - R, rtol=0, atol=1e-12)


def test_partial_field_of_view_wraps_through_the_back():
    # 300 degrees, 61 beams (5 degrees apart): the back 60 degrees are blind
    cfg = ScanConfig(n_beams=61, fov_rad=math.radians(300), noise_std_m=0.0)
    behind = scan1([0.0, 0.0, 0.0], None, discs=[[-2.0, 0.0]], cfg=cfg)
    assert np.all(behind == np.inf)
    # a disc at bearing 148 degrees (within the edge beam at 150) is seen by the last beams only
    b = math.radians(148.0)
    left = scan1([0.0, 0.0, 0.0], None, discs=[[2.0 * math.cos(b), 2.0 * math.sin(b)]], cfg=cfg)
    assert np.isfinite(left[-1]) and np.isfinite(left[-2]) and not np.isfinite(left[:-3]).any()
    # the same on the right edge, with the scanner's yaw near pi so the interval crosses -pi/pi
    yaw = math.pi - 0.01
    right = scan1([0.0, 0.0, yaw], None,
                  discs=[[2.0 * math.cos(yaw - b), 2.0 * math.sin(yaw - b)]], cfg=cfg)
    assert np.isfinite(right[0]) and np.isfinite(right[1]) and not np.isfinite(right[3:]).any()


# ------------------------------------------------------------------ noise
def test_noise_reproducible_from_a_seeded_generator_and_absent_without():
    g = open_grid(6, 4)
    cfg = ScanConfig()  # noise 0.01 m
    pose = [2.2, 1.7, 0.3]
    exact = scan1(pose, g, cfg=cfg)
    assert np.all(np.isfinite(exact))
    np.testing.assert_array_equal(exact, scan1(pose, g, cfg=EXACT))  # rng None: no noise
    a = scan1(pose, g, cfg=cfg, rng=np.random.default_rng(42))
    b = scan1(pose, g, cfg=cfg, rng=np.random.default_rng(42))
    c = scan1(pose, g, cfg=cfg, rng=np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # it is N(0, 0.01): exactly the generator's normal draw of shape (1, 180)
    expected = exact + np.random.default_rng(42).normal(0.0, 0.01, size=(1, 180))[0]
    np.testing.assert_allclose(a, expected, rtol=0, atol=1e-15)
    err = a - exact
    assert abs(err.mean()) < 0.003 and 0.008 < err.std() < 0.012
    # std 0: nothing is drawn (the generator is untouched)
    rng = np.random.default_rng(5)
    scan1(pose, g, cfg=EXACT, rng=rng)
    assert rng.normal() == np.random.default_rng(5).normal()


def test_noise_is_clipped_and_leaves_infinities_alone():
    g = open_grid(20, 3)
    cfg = ScanConfig(noise_std_m=5.0, range_min_m=0.2, range_max_m=4.0)
    r = scan1([16.5, 1.5, 0.0], g, cfg=cfg, rng=np.random.default_rng(1))
    fin = np.isfinite(r)
    assert fin.sum() > 50 and np.all((r[fin] >= 0.2) & (r[fin] <= 4.0))
    assert np.any(r[fin] == 0.2) and np.any(r[fin] == 4.0)  # clipped both ways
    assert r[K_BACK] == np.inf  # 16.5 m behind: no return, no noise


# ------------------------------------------------------------------ reference
@pytest.mark.parametrize("cfg", [EXACT, ScanConfig(n_beams=37, fov_rad=math.radians(270), noise_std_m=0.0,
                                                   range_max_m=5.0)],
                         ids=["full-180", "fov270-37"])
def test_matches_brute_force_on_random_poses(cfg):
    rng = np.random.default_rng(11)
    occ = rng.random((14, 21)) < 0.12
    g = GridMap(occ, 0.37, (-2.3, 1.1))
    iy, ix = np.nonzero(~occ)
    pick = rng.choice(ix.size, 14, replace=False)
    xy = np.column_stack([g.origin[0] + (ix[pick] + rng.random(14)) * g.resolution,
                          g.origin[1] + (iy[pick] + rng.random(14)) * g.resolution])
    poses = np.column_stack([xy[:10], rng.uniform(-math.pi, math.pi, 10)])
    poses[0, 2] = math.pi  # yaw on the wrap
    discs = np.vstack([xy, [[g.origin[0] + 3.0, g.origin[1] + 2.0]]])  # 10 scanners + 4 other AGVs + 1 parked
    got = scan_ranges(poses, discs, 0.12, g, cfg)
    want = brute_ranges(poses, discs, 0.12, g, cfg, own=np.arange(10))
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    np.testing.assert_array_equal(np.sign(got[~np.isfinite(got)]), np.sign(want[~np.isfinite(want)]))
    fin = np.isfinite(want)
    assert fin.mean() > 0.5
    np.testing.assert_allclose(got[fin], want[fin], rtol=0, atol=1e-11)  # measured: about 1e-13 m


def test_fine_map_gives_the_coarse_map_ranges():
    # the warehouse (1 m cells) upsampled to 0.05 m cells is the same geometry: same ranges
    g, _ = bench_grid()
    fine = GridMap(np.repeat(np.repeat(g.occupied, 20, axis=0), 20, axis=1), g.resolution / 20, g.origin)
    poses = start_poses(g, 100, SimConfig())
    coarse_r = scan_ranges(poses, poses[:, :2], R, g, EXACT)
    fine_r = scan_ranges(poses, poses[:, :2], R, fine, EXACT)
    np.testing.assert_array_equal(np.isfinite(coarse_r), np.isfinite(fine_r))
    fin = np.isfinite(coarse_r)
    assert fin.mean() > 0.5
    np.testing.assert_allclose(fine_r[fin], coarse_r[fin], rtol=0, atol=1e-11)
    # spot check against the brute force on the coarse map
    want = brute_ranges(poses[:3], poses[:, :2], R, g, EXACT, own=np.arange(3))
    np.testing.assert_allclose(np.where(fin[:3], coarse_r[:3], 0), np.where(fin[:3], want, 0), rtol=0, atol=1e-9)


def test_large_fleet_uses_the_kd_tree_path_with_the_same_result(monkeypatch):
    import agv_sim.scan as scan_mod

    g, _ = bench_grid()
    poses = start_poses(g, 60, SimConfig())
    dense = scan_ranges(poses, poses[:, :2], R, g, EXACT)
    monkeypatch.setattr(scan_mod, "_DENSE_PAIRS", 0)
    tree = scan_ranges(poses, poses[:, :2], R, g, EXACT)
    np.testing.assert_array_equal(dense, tree)


# ------------------------------------------------------------------ schedule, cache, validation
def test_schedule_every_step_and_with_a_period():
    every = ScanSchedule(0.0)
    assert [every.due(k * 0.05) for k in range(4)] == [True] * 4
    assert not every.due(3 * 0.05)  # the same step again (a re-publication): no new scan
    sched = ScanSchedule(0.12)
    times = [k * 0.05 for k in range(13)]
    due = [t for t in times if sched.due(t)]
    # first step of each 0.12 s period: [0, .12) -> 0, [.12, .24) -> .15, [.24, .36) -> .25, ... (no drift)
    np.testing.assert_allclose(due, [0.0, 0.15, 0.25, 0.4, 0.5, 0.6], atol=1e-12)
    aligned = ScanSchedule(0.1)
    assert [round(t, 2) for t in (k * 0.05 for k in range(7)) if aligned.due(t)] == [0.0, 0.1, 0.2, 0.3]
    with pytest.raises(SimParameterError, match="period_s"):
        ScanSchedule(-1.0)


def test_scan_map_cached_per_grid():
    g = open_grid(4, 4)
    assert scan_map_for(g) is scan_map_for(g)
    assert isinstance(scan_map_for(g), ScanMap)
    r1 = scan1([1.5, 1.5, 0.0], g)
    r2 = scan1([1.5, 1.5, 0.0], scan_map_for(g))
    np.testing.assert_array_equal(r1, r2)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"n_beams": 1}, "n_beams"), ({"n_beams": 2.0}, "n_beams"), ({"n_beams": True}, "n_beams"),
    ({"fov_rad": 0.0}, "fov_rad"), ({"fov_rad": 7.0}, "fov_rad"), ({"fov_rad": float("nan")}, "fov_rad"),
    ({"range_min_m": -0.1}, "range_min_m"), ({"range_max_m": 0.05}, "range_max_m"),
    ({"range_max_m": float("inf")}, "range_max_m"), ({"noise_std_m": -1e-3}, "noise_std_m"),
    ({"period_s": -0.1}, "period_s"), ({"period_s": float("nan")}, "period_s"),
])
def test_config_validation(kwargs, match):
    with pytest.raises(SimParameterError, match=match):
        ScanConfig(**kwargs)


def test_input_validation():
    p = np.array([[0.0, 0.0, 0.0]])
    with pytest.raises(SimParameterError, match="poses"):
        scan_ranges(p[:, :2], p[:, :2], R, None, EXACT)
    with pytest.raises(SimParameterError, match="discs"):
        scan_ranges(p, p, R, None, EXACT)
    with pytest.raises(SimParameterError, match="finite"):
        scan_ranges(np.array([[np.nan, 0.0, 0.0]]), p[:, :2], R, None, EXACT)
    with pytest.raises(SimParameterError, match="disc_radius"):
        scan_ranges(p, p[:, :2], 0.0, None, EXACT)
    with pytest.raises(SimParameterError, match="M >= N"):
        scan_ranges(p, np.zeros((0, 2)), R, None, EXACT)
    with pytest.raises(SimParameterError, match="self_index"):
        scan_ranges(p, p[:, :2], R, None, EXACT, self_index=np.array([1]))
    with pytest.raises(SimParameterError, match="ScanConfig"):
        scan_ranges(p, p[:, :2], R, None, SimConfig())
    assert scan_ranges(np.zeros((0, 3)), np.zeros((0, 2)), R, None, EXACT).shape == (0, 180)
