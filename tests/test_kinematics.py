"""Tests of agv_sim.kinematics: exact unicycle arcs, limits, time-out braking,
collisions with walls, the map edge and other AGVs, purity and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agv_common.angles import wrap_angle
from agv_common.grid import GridMap
from agv_common.limits import AgvLimits, LimitError
from agv_fleet.bench_sim import bench_grid, naive_step, start_poses
from agv_sim.collisions import CollisionMap, collision_map_for
from agv_sim.kinematics import (
    SimConfig,
    SimParameterError,
    make_state,
    odometry_arrays,
    step,
)

CFG = SimConfig()
DT = CFG.dt_s
LIM = CFG.limits


def open_grid(w: int = 10, h: int = 10) -> GridMap:
    return GridMap(np.zeros((h, w), dtype=bool))


def run(state, cmd, n_steps, grid=None, cfg=CFG, age=0.0):
    """Step ``n_steps`` times with a constant command; returns states, collisions."""
    states, cols = [state], []
    for _ in range(n_steps):
        state, c = step(state, cmd, age, grid, cfg)
        states.append(state)
        cols.append(c)
    return states, cols


def first_collision_step(cols) -> int:
    return next(k for k, c in enumerate(cols) if c)


# ------------------------------------------------------------ integration
ARCS = [(1.0, 0.0), (0.5, 1.0), (0.8, -1.5), (-0.3, 0.7), (-0.2, -1.2), (0.0, 1.5),
        (1.0, 1e-14)]


@pytest.mark.parametrize(("v", "w"), ARCS)
def test_step_follows_closed_form_arc(v, w):
    x0, y0, th0 = 1.0, -2.0, 0.4
    s = make_state([[x0, y0, th0]], vel=[[v, w]])
    n = 60  # 3 s: long enough for the arc to curl well past straight
    states, _ = run(s, [[v, w]], n)
    for k in (1, 7, n):
        t = k * DT
        if abs(w) < 1e-9:
            ex, ey = x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0)
        else:
            ex = x0 + v / w * (math.sin(th0 + w * t) - math.sin(th0))
            ey = y0 - v / w * (math.cos(th0 + w * t) - math.cos(th0))
        eth = math.atan2(math.sin(th0 + w * t), math.cos(th0 + w * t))
        np.testing.assert_allclose(states[k].pose[0], [ex, ey, eth], rtol=0, atol=1e-12)
        np.testing.assert_allclose(states[k].t_s, t, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(states[-1].vel, [[v, w]])


def test_yaw_stays_wrapped():
    s = make_state([[0.0, 0.0, 3.1]], vel=[[0.0, 1.5]])
    states, _ = run(s, [[0.0, 1.5]], 200)
    yaw = np.array([st_.pose[0, 2] for st_ in states])
    assert np.all(yaw > -np.pi) and np.all(yaw <= np.pi)
    assert np.any(np.diff(yaw) < -6.0)  # it did wrap through pi


def test_wrap_angle_interval():
    a = np.array([np.pi, -np.pi, 3 * np.pi, -3 * np.pi, np.pi + 1e-20, 0.1, 7.0, -7.0])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_array_equal(w[:5], np.pi)
    assert w[5] == 0.1  # in-range angles come back unchanged
    np.testing.assert_allclose(w[6:], [7.0 - 2 * np.pi, -7.0 + 2 * np.pi], atol=1e-15)
    assert isinstance(wrap_angle(4.0), float)


# ------------------------------------------------------------------ limits
def test_velocity_clamped_to_box():
    s = make_state([[0, 0, 0], [5, 5, 0]])
    states, _ = run(s, [[50.0, 40.0], [-50.0, -40.0]], 60)
    np.testing.assert_array_equal(states[-1].vel, [[LIM.max_v_mps, LIM.max_omega_radps],
                                                   [LIM.min_v_mps, -LIM.max_omega_radps]])


def test_acceleration_clamped():
    s = make_state([[0, 0, 0]])
    states, _ = run(s, [[1.0, -1.5]], 30)
    vel = np.array([x.vel[0] for x in states])
    dv = np.abs(np.diff(vel, axis=0))
    assert np.all(dv[:, 0] <= LIM.max_accel_mps2 * DT + 1e-15)
    assert np.all(dv[:, 1] <= LIM.max_alpha_radps2 * DT + 1e-15)
    np.testing.assert_allclose(vel[1], [LIM.max_accel_mps2 * DT, -LIM.max_alpha_radps2 * DT])
    # full speed reached after v / (a dt) = 20 steps, full turn rate after 10
    np.testing.assert_allclose(vel[19:21, 0], [0.95, 1.0], atol=1e-12)
    np.testing.assert_allclose(vel[10, 1], -1.5, atol=1e-12)


@pytest.mark.parametrize("v0", [1.0, -0.3, 0.37])
def test_timeout_brakes_to_stop_without_reversing(v0):
    s = make_state([[0, 0, 0]], vel=[[v0, 1.2]])
    age = CFG.cmd_timeout_s + 0.01
    states, _ = run(s, [[1.0, 1.0]], 40, age=age)
    v = np.array([x.vel[0, 0] for x in states])
    w = np.array([x.vel[0, 1] for x in states])
    assert all(x.timed_out[0] for x in states[1:])
    assert np.all(np.sign(v) * np.sign(v0) >= 0)  # never reverses
    assert np.all(w >= 0)
    t_stop = next(x.t_s for x in states if x.vel[0, 0] == 0.0)
    assert t_stop <= abs(v0) / LIM.max_accel_mps2 + DT + 1e-12
    assert np.all(np.abs(np.diff(v)) <= LIM.max_accel_mps2 * DT + 1e-15)  # full decel, no more
    np.testing.assert_allclose(v[1], v0 - np.sign(v0) * LIM.max_accel_mps2 * DT)


def test_timeout_boundary_and_per_agv_ages():
    s = make_state([[0, 0, 0], [5, 0, 0], [10, 0, 0]], vel=[[0.5, 0], [0.5, 0], [0.5, 0]])
    s1, _ = step(s, [[0.5, 0]] * 3, [CFG.cmd_timeout_s, CFG.cmd_timeout_s + 1e-9, np.inf], None,
                 CFG)
    np.testing.assert_array_equal(s1.timed_out, [False, True, True])
    np.testing.assert_allclose(s1.vel[:, 0], [0.5, 0.45, 0.45])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_command_brakes_and_is_flagged(bad):
    s = make_state([[0, 0, 0], [3, 0, 0]], vel=[[1.0, 0.5], [1.0, 0.5]])
    s1, cols = step(s, [[bad, 0.0], [1.0, 0.5]], 0.0, None, CFG)
    np.testing.assert_array_equal(s1.cmd_invalid, [True, False])
    np.testing.assert_allclose(s1.vel, [[0.95, 0.35], [1.0, 0.5]])
    assert np.all(np.isfinite(s1.pose)) and not cols


# -------------------------------------------------------------- collisions
@pytest.mark.parametrize(("v0", "expected_k", "x_kept"), [
    # at full speed: x_k = 0.5 + 0.05 k; hit when x_k + 0.3 > 3  ->  k = 45
    (1.0, 45, 0.5 + 0.05 * 44),
    # from rest: x = 0.5 + 0.00125 k (k + 1) for k <= 20 (1.025 at k = 20), then
    # + 0.05 per step; hit when > 2.7: 1.025 + 0.05 m > 2.7  ->  m = 34, k = 54
    (0.0, 54, 1.025 + 0.05 * 33),
])
def test_wall_collision_at_the_right_step(v0, expected_k, x_kept):
    g = GridMap.from_rows(["......", "......", "......", "......", "...@..", "......"])
    s = make_state([[0.5, 1.5, 0.0]], vel=[[v0, 0.0]], check=g)
    states, cols = run(s, [[1.0, 0.0]], 80, grid=g)
    k = first_collision_step(cols) + 1  # number of the step that detected it
    assert k == expected_k
    (c,) = cols[k - 1]
    assert (c.agv, c.other, c.kind) == (0, None, "wall")
    np.testing.assert_allclose([c.x_m, c.y_m], [x_kept, 1.5], atol=1e-12)
    np.testing.assert_allclose(c.t_s, k * DT, atol=1e-12)
    np.testing.assert_allclose(states[k].pose[0], [x_kept, 1.5, 0.0], atol=1e-12)
    np.testing.assert_array_equal(states[k].vel, [[0.0, 0.0]])
    assert states[k].stopped[0] and not states[k - 1].stopped[0]
    # frozen for good, bit-identical, and never inside the wall
    for later in states[k:]:
        np.testing.assert_array_equal(later.pose, states[k].pose)
        np.testing.assert_array_equal(later.vel, 0.0)
    assert not any(cols[k:])
    wall, edge = collision_map_for(g, CFG.radius_m).check(states[-1].pose[:, :2])
    assert not wall[0] and not edge[0]


def test_head_on_agvs_collide_at_the_right_step():
    # centres 6.03 m apart, closing at 0.1 m per step: hit when 6.03 - 0.1 k < 0.6 -> k = 55
    s = make_state([[2.0, 1.0, 0.0], [8.03, 1.0, np.pi]], vel=[[1.0, 0.0], [1.0, 0.0]])
    states, cols = run(s, [[1.0, 0.0], [1.0, 0.0]], 70)
    k = first_collision_step(cols) + 1
    assert k == 55
    got = sorted((c.agv, c.other, c.kind) for c in cols[k - 1])
    assert got == [(0, 1, "agv"), (1, 0, "agv")]
    np.testing.assert_allclose(states[k].pose[:, 0], [2.0 + 0.05 * 54, 8.03 - 0.05 * 54],
                               atol=1e-12)
    assert states[k].stopped.all()
    np.testing.assert_array_equal(states[-1].pose, states[k].pose)
    d = np.hypot(*(states[-1].pose[0, :2] - states[-1].pose[1, :2]))
    assert d >= 2 * CFG.radius_m


def test_map_edge_collision():
    g = open_grid(5, 5)
    # reversing towards x = 0 at 0.3 m/s: x_k = 2.5 - 0.015 k; hit when x_k < 0.3 -> k = 147
    s = make_state([[2.5, 2.5, 0.0]], vel=[[-0.3, 0.0]], check=g)
    states, cols = run(s, [[-1.0, 0.0]], 160, grid=g)
    k = first_collision_step(cols) + 1
    assert k == 147
    (c,) = cols[k - 1]
    assert c.kind == "map_edge" and c.other is None
    np.testing.assert_allclose(states[-1].pose[0, 0], 2.5 - 0.015 * 146, atol=1e-12)


def test_stopped_agv_is_an_obstacle_and_chain_resolves():
    # leader hits the wall; the follower, close behind, then hits the leader's kept pose
    g = GridMap.from_rows(["......", "...@..", "......"])
    s = make_state([[2.68, 1.5, 0.0], [2.07, 1.5, 0.0]], vel=[[1.0, 0.0], [1.0, 0.0]], check=g)
    s1, cols = step(s, [[1.0, 0.0], [1.0, 0.0]], 0.0, g, CFG)
    kinds = {c.agv: (c.kind, c.other) for c in cols}
    assert kinds == {0: ("wall", None), 1: ("agv", 0)}
    np.testing.assert_array_equal(s1.pose, s.pose)
    # a third AGV later drives into the two wrecks: it stops, they get no new record
    s2 = make_state(np.vstack([s1.pose, [[0.5, 1.5, 0.0]]]), vel=[[0, 0], [0, 0], [1.0, 0]])
    s2 = type(s2)(s2.t_s, s2.pose, s2.vel, np.array([True, True, False]), s2.cmd_invalid,
                  s2.timed_out)
    states, cols = run(s2, [[1.0, 0.0]] * 3, 30, grid=g)
    allc = [c for cs in cols for c in cs]
    assert [(c.agv, c.kind, c.other) for c in allc] == [(2, "agv", 1)]
    assert np.hypot(*(states[-1].pose[2, :2] - states[-1].pose[1, :2])) >= 0.6


def test_parked_disc_is_a_pre_stopped_agv():
    # AGV 0 at full speed towards a parked disc 1.52 m ahead: x_k = 1 + 0.05 k, contact when
    # 2.52 - x_k < 0.6 -> k = 19; it keeps x_18 = 1.9 and the collision names the parked disc
    g = open_grid(6, 3)
    s = make_state([[1.0, 1.5, 0.0], [2.52, 1.5, 0.3]], vel=[[1.0, 0.0], [0.7, 0.2]], check=g,
                   stopped=np.array([False, True]))
    np.testing.assert_array_equal(s.stopped, [False, True])
    np.testing.assert_array_equal(s.vel, [[1.0, 0.0], [0.0, 0.0]])  # a stopped AGV has no velocity
    states, cols = run(s, [[1.0, 0.0], [1.0, 1.0]], 30, grid=g)
    k = first_collision_step(cols) + 1
    assert k == 19
    assert [(c.agv, c.other, c.kind) for c in cols[k - 1]] == [(0, 1, "agv")]
    assert not any(cols[k:])  # the parked disc never gets a record of its own
    np.testing.assert_allclose(states[-1].pose[0], [1.9, 1.5, 0.0], atol=1e-12)
    for st_ in states:  # it never moves, whatever its command
        np.testing.assert_array_equal(st_.pose[1], [2.52, 1.5, 0.3])
        np.testing.assert_array_equal(st_.vel[1], [0.0, 0.0])
    with pytest.raises(SimParameterError, match="stopped"):
        make_state([[1, 1, 0], [3, 1, 0]], stopped=[0, 1])
    with pytest.raises(SimParameterError, match="stopped"):
        make_state([[1, 1, 0], [3, 1, 0]], stopped=np.array([True]))
    # parked discs are checked like AGVs: not in a wall, not overlapping an AGV
    with pytest.raises(SimParameterError, match="AGVs 0 and 1 overlap"):
        make_state([[1.0, 1.5, 0], [1.5, 1.5, 0]], check=g, stopped=np.array([False, True]))
    with pytest.raises(SimParameterError, match="AGV 1 .* not inside the map"):
        make_state([[1.0, 1.5, 0], [5.9, 1.5, 0]], check=g, stopped=np.array([False, True]))


def test_revert_cascade_needs_a_second_round():
    # A and B meet head-on and keep their old poses; C behind A clears A's new
    # pose (0.61 m) but not A's old one (0.56 m), so it must stop too
    s = make_state([[5.0, 1.0, 0.0], [5.65, 1.0, np.pi], [4.39, 1.0, 0.0]],
                   vel=[[1.0, 0.0]] * 3)
    s1, cols = step(s, [[1.0, 0.0]] * 3, 0.0, None, CFG)
    assert [(c.agv, c.other, c.kind) for c in cols] == [(0, 1, "agv"), (1, 0, "agv"),
                                                        (2, 0, "agv")]
    np.testing.assert_array_equal(s1.pose, s.pose)
    assert s1.stopped.all()


def test_disc_vs_square_is_exact_at_a_corner():
    g = GridMap.from_rows(["...", ".@.", "..."])  # cell (1, 1): square [1, 2] x [1, 2]
    cm = CollisionMap(g, 0.3)
    e = 0.3 / math.sqrt(2)
    # diagonal from the corner (2, 2): inside the bounding box test would say "hit"
    near = [2.0 + e - 1e-9, 2.0 + e - 1e-9]
    far = [2.0 + e + 1e-9, 2.0 + e + 1e-9]
    wall, edge = cm.check(np.array([near, far, [1.5, 2.31], [1.5, 2.29]]))
    np.testing.assert_array_equal(wall, [True, False, False, True])
    assert not edge.any()


def test_collision_map_cached_and_radius_checked():
    g = open_grid()
    assert collision_map_for(g, 0.3) is collision_map_for(g, 0.3)
    with pytest.raises(SimParameterError, match="radius"):
        step(make_state([[5, 5, 0]]), [[0, 0]], 0.0, CollisionMap(g, 0.2), CFG)


# ------------------------------------------------------ validation, purity
def test_parameter_validation():
    with pytest.raises(SimParameterError, match="no-tunnelling"):
        SimConfig(dt_s=0.5)
    with pytest.raises(LimitError, match="min_v_mps"):
        AgvLimits(min_v_mps=0.1)
    with pytest.raises(LimitError, match="max_accel_mps2"):
        AgvLimits(max_accel_mps2=0.0)
    with pytest.raises(SimParameterError, match="cmd_timeout_s"):
        SimConfig(cmd_timeout_s=float("nan"))
    assert isinstance(SimParameterError("x"), ValueError)
    SimConfig(cmd_timeout_s=float("inf"))  # disables the time-out


def test_make_state_checks_start():
    g = GridMap.from_rows(["....", ".@..", "...."])
    with pytest.raises(SimParameterError, match="AGV 1 .* wall"):
        make_state([[3.5, 0.5, 0], [1.5, 1.5, 0]], check=g)
    with pytest.raises(SimParameterError, match="AGVs 0 and 1 overlap"):
        make_state([[3.5, 0.5, 0], [3.4, 1.0, 0]], check=g)
    with pytest.raises(SimParameterError, match="not inside the map"):
        make_state([[0.1, 0.5, 0]], check=g)
    with pytest.raises(SimParameterError, match="shape"):
        step(make_state([[0, 0, 0]]), [[0, 0], [0, 0]], 0.0, None, CFG)


def test_step_is_pure():
    s = make_state([[1, 1, 0], [3, 3, 1]], vel=[[0.5, 0.1], [0.2, -0.3]])
    cmd = np.array([[1.0, 1.0], [np.nan, 0.0]])
    snap = (s.pose.copy(), s.vel.copy(), s.stopped.copy(), cmd.copy())
    s1, _ = step(s, cmd, 0.0, open_grid(), CFG)
    for a, b in zip(snap, (s.pose, s.vel, s.stopped, cmd), strict=True):
        np.testing.assert_array_equal(a, b)
    assert s1 is not s and s.n_steps == 0 and s1.n_steps == 1
    assert not s1.pose.flags.writeable


def test_odometry_arrays():
    s = make_state([[1, 2, np.pi / 2]], vel=[[0.4, -0.2]])
    od = odometry_arrays(s)
    np.testing.assert_allclose(od.position, [[1, 2, 0]])
    np.testing.assert_allclose(od.orientation_xyzw, [[0, 0, math.sin(np.pi / 4),
                                                      math.cos(np.pi / 4)]])
    np.testing.assert_allclose([od.linear_x_mps[0], od.angular_z_radps[0]], [0.4, -0.2])


# ------------------------------------------ fleets: determinism and oracle
def _fleet_run(n: int, n_steps: int, seed: int):
    grid, _ = bench_grid()
    s = make_state(start_poses(grid, n, CFG), check=grid)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_steps):
        cmd = np.column_stack([rng.uniform(-0.5, 1.2, n), rng.uniform(-2, 2, n)])
        s, cols = step(s, cmd, 0.0, grid, CFG)
        out.append((s, cols))
    return out


def test_deterministic_bit_identical():
    a, b = _fleet_run(40, 150, 3), _fleet_run(40, 150, 3)
    for (sa, ca), (sb, cb) in zip(a, b, strict=True):
        for f in ("pose", "vel", "stopped", "cmd_invalid", "timed_out"):
            np.testing.assert_array_equal(getattr(sa, f), getattr(sb, f))
        assert ca == cb and sa.t_s == sb.t_s
    assert sum(len(c) for _, c in a) > 0  # the run did exercise collisions


@pytest.mark.parametrize("n", [20, 60])  # dense-matrix and KD-tree pair search
def test_vectorised_step_matches_naive_reference(n):
    grid, _ = bench_grid()
    s_v = s_n = make_state(start_poses(grid, n, CFG), check=grid)
    rng = np.random.default_rng(7)
    n_cols = 0
    for _ in range(120):
        cmd = np.column_stack([rng.uniform(-0.5, 1.2, n), rng.uniform(-2, 2, n)])
        cmd[rng.integers(n)] = np.nan
        age = rng.uniform(0.0, 0.6, n)
        s_v, c_v = step(s_v, cmd, age, grid, CFG)
        s_n, c_n = naive_step(s_n, cmd, age, grid, CFG)
        np.testing.assert_array_equal(s_v.stopped, s_n.stopped)
        np.testing.assert_allclose(s_v.pose, s_n.pose, rtol=0, atol=1e-9)
        np.testing.assert_allclose(s_v.vel, s_n.vel, rtol=0, atol=1e-12)
        assert [(c.agv, c.other, c.kind) for c in c_v] == [(c.agv, c.other, c.kind) for c in c_n]
        n_cols += len(c_v)
        s_n = s_v  # keep the oracle on the same trajectory despite ulp differences
    assert n_cols >= 2  # collisions were exercised


# ---------------------------------------------------------------- property
_G = GridMap.from_rows([
    "........",
    "..@@....",
    "..@@..@.",
    "......@.",
    ".@......",
    "........",
])
_CM = collision_map_for(_G, CFG.radius_m)
_START = np.array([[0.5, 0.5, 0.0], [4.5, 3.5, 1.0], [7.5, 0.5, 2.0], [4.5, 0.5, -2.5],
                   [0.5, 4.5, -1.0]])
_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, 1e300, -1e300, 1.0, -1.0, 0.3, -0.3]))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cmds=st.lists(st.lists(st.tuples(_num, _num), min_size=5, max_size=5), min_size=1,
                     max_size=12),
       hold=st.integers(1, 30), ages=st.lists(st.floats(0.0, 1.0), min_size=5, max_size=5))
def test_random_extreme_commands_keep_every_invariant(cmds, hold, ages):
    s = make_state(_START, check=_G)
    r2 = (2 * CFG.radius_m) ** 2
    for cmd in cmds:
        for _ in range(hold):
            prev = s
            s, cols = step(s, np.array(cmd, dtype=float), np.array(ages), _G, CFG)
            v, w = s.vel[:, 0], s.vel[:, 1]
            assert np.all((v >= LIM.min_v_mps) & (v <= LIM.max_v_mps))
            assert np.all(np.abs(w) <= LIM.max_omega_radps)
            moving = ~s.stopped
            dv = np.abs(s.vel - prev.vel)[moving]
            assert np.all(dv[:, 0] <= LIM.max_accel_mps2 * DT + 1e-12)
            assert np.all(dv[:, 1] <= LIM.max_alpha_radps2 * DT + 1e-12)
            assert np.all(np.isfinite(s.pose))
            wall, edge = _CM.check(s.pose[:, :2])
            assert not wall.any() and not edge.any()
            d = s.pose[:, None, :2] - s.pose[None, :, :2]
            d2 = (d ** 2).sum(-1) + np.eye(len(s.pose)) * 1e9
            assert np.all(d2 >= r2)
            np.testing.assert_array_equal(s.pose[prev.stopped], prev.pose[prev.stopped])
            assert np.all(s.stopped >= prev.stopped)
            assert {c.agv for c in cols} == set(np.flatnonzero(s.stopped & ~prev.stopped))
