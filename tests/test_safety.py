"""The safety layer's core (formation_control.safety): the exact 2-variable
QP against quadprog, the barrier rows, and closed loops through the
simulator's own step that must never end in contact."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_common.limits import AgvLimits
from agv_sim.kinematics import SimConfig, make_state, step
from formation_control.safety import (
    SafetyError,
    SafetyFilter,
    SafetySettings,
    barrier_gap,
    barrier_rows,
    filter_many,
    scan_points,
    scan_points_many,
    select_points,
    solve_qp_2d,
)

LIM = AgvLimits()
DT = 0.05


def test_qp_matches_quadprog_on_random_problems():
    quadprog = pytest.importorskip("quadprog")
    rng = np.random.default_rng(7)
    compared = 0
    for _ in range(2000):
        m = int(rng.integers(1, 30))
        a = rng.normal(size=(m, 2))
        b = rng.normal(size=m) - 1.0
        u0 = rng.normal(size=2) * 2.0
        w = np.array([1.0, rng.uniform(0.005, 2.0)])
        u = solve_qp_2d(u0, w, a, b)
        try:
            ref = quadprog.solve_qp(np.diag(2.0 * w), 2.0 * w * u0, a.T, b, 0)[0]
        except ValueError:  # quadprog: "constraints are inconsistent, no solution"
            ref = None
        assert (u is None) == (ref is None)
        if u is not None:
            np.testing.assert_allclose(u, ref, atol=1e-6)
            compared += 1
    assert compared > 800


def test_box_shortcut_gives_the_full_qps_answer():
    """SafetyFilter._solve skips the enumeration when the nominal clipped to
    the box keeps every barrier row; on random problems it must agree with
    the enumeration over barrier rows plus box (which it replaces)."""
    from formation_control.safety import _box_rows

    rng = np.random.default_rng(11)
    vlo, vhi = np.array([-0.3, -1.5]), np.array([1.0, 1.5])
    shortcut = 0
    for _ in range(3000):
        m = int(rng.integers(0, 12))
        a = rng.normal(size=(m, 2))
        b = rng.normal(size=m) - 1.5
        u_nom = np.clip(rng.normal(size=2), vlo, vhi)
        vel = np.clip(rng.normal(size=2) * 0.5, vlo, vhi)
        lo, hi = np.maximum(vlo, vel - [0.05, 0.15]), np.minimum(vhi, vel + [0.05, 0.15])
        w = np.array([1.0, 0.0025])
        u, relaxed = SafetyFilter._solve(u_nom, w, a, b, lo, hi, vlo, vhi)
        ba, bb = _box_rows(lo, hi)
        ref = solve_qp_2d(u_nom, w, np.vstack([a, ba]), np.concatenate([b, bb]))
        if ref is None:
            assert relaxed != ""
            continue
        assert relaxed == ""
        np.testing.assert_allclose(u, np.clip(ref, vlo, vhi), atol=1e-7)
        shortcut += bool(m == 0 or np.all(a @ np.clip(u_nom, lo, hi) >= b - 1e-9))
    assert 300 < shortcut < 2900  # both branches were exercised


def test_qp_unconstrained_and_single_row():
    np.testing.assert_allclose(solve_qp_2d([1.0, 2.0], [1.0, 1.0], [[1.0, 0.0]], [0.0]), [1.0, 2.0])
    # v >= 3 from v0 = 1: the foot of the perpendicular, omega untouched
    np.testing.assert_allclose(solve_qp_2d([1.0, 2.0], [1.0, 0.01], [[1.0, 0.0]], [3.0]), [3.0, 2.0])
    assert solve_qp_2d([0.0, 0.0], [1.0, 1.0], [[1.0, 0.0], [-1.0, 0.0]], [1.0, 0.0]) is None


def test_barrier_row_numbers():
    s = SafetySettings(margin_m=0.1, lookahead_m=0.1, gamma_per_s=2.0, decel_mps2=0.5)
    # AGV at the origin facing +x, a point 1.5 m ahead: p = (0.1, 0), |p - o| = 1.4, h = 1.4 - 0.5 = 0.9;
    # alpha = min(2 * 0.9, sqrt(2 * 0.5 * 0.9)) = the braking branch
    a, b, gap = barrier_rows([0.0, 0.0, 0.0], [[1.5, 0.0]], None, s)
    np.testing.assert_allclose(a, [[-1.0, 0.0]])
    np.testing.assert_allclose(b, [-math.sqrt(0.9)])
    np.testing.assert_allclose(gap, [1.2])
    # the point moves away at 0.5 m/s: the AGV may close 0.5 m/s faster
    _, b2, _ = barrier_rows([0.0, 0.0, 0.0], [[1.5, 0.0]], [[0.5, 0.0]], s)
    np.testing.assert_allclose(b2, [-math.sqrt(0.9) - 0.5])
    # near the margin the linear branch: h = 0.1 -> min(0.2, sqrt(0.1))
    _, b3, _ = barrier_rows([0.0, 0.0, 0.0], [[0.7, 0.0]], None, s)
    np.testing.assert_allclose(b3, [-0.2])
    # inside the margin: move out at gamma |h|
    _, b4, _ = barrier_rows([0.0, 0.0, 0.0], [[0.55, 0.0]], None, s)
    np.testing.assert_allclose(b4, [2.0 * 0.05])


def test_nothing_near_leaves_the_command_alone():
    f = SafetyFilter(SafetySettings(), LIM, DT)
    rep = f.filter([0.6, 0.2], [0.0, 0.0, 0.0], [0.6, 0.2], 0.0, np.array([[5.0, 0.0], [0.0, -4.0]]))
    np.testing.assert_array_equal(rep.cmd, [0.6, 0.2])
    assert not rep.modified and rep.constraints == 0 and rep.slowdown == 0.0


def test_approach_speed_is_capped_at_gamma_h():
    s = SafetySettings(gamma_per_s=1.0, lookahead_m=0.1)
    f = SafetyFilter(s, LIM, DT)
    # a wall point 0.9 m ahead of the centre: h = 0.8 - 0.5 = 0.3, so v <= min(0.3, sqrt(0.3)) m/s
    rep = f.filter([1.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.0], 0.0, np.array([[0.9, 0.0]]))
    assert rep.cmd[0] == pytest.approx(0.3, abs=1e-9)
    assert rep.active == 1 and rep.slowdown == pytest.approx(0.7)
    np.testing.assert_allclose(rep.active_points, [[0.9, 0.0]])


def _wall_points(pose: np.ndarray, x_wall: float) -> np.ndarray:
    """What a scan sees of a wall x = x_wall: points every 5 cm along it within 3 m."""
    ys = np.arange(-3.0, 3.0, 0.05) + pose[1]
    return np.column_stack([np.full_like(ys, x_wall), ys])


def _drive(yaw: float, n_steps: int = 400) -> tuple[np.ndarray, list[float]]:
    s = SafetySettings()
    f = SafetyFilter(s, LIM, DT)
    cfg = SimConfig(dt_s=DT, limits=LIM)
    state = make_state([[0.0, 0.0, yaw]], vel=[[1.0, 0.0]])
    gaps = []
    for k in range(n_steps):
        pose, vel = state.pose[0], state.vel[0]
        rep = f.filter([1.0, 0.0], pose, vel, k * DT, _wall_points(pose, 3.0))
        state, _ = step(state, rep.cmd[None, :], 0.0, None, cfg)
        gaps.append(3.0 - state.pose[0, 0] - s.radius_m)
    return state.pose[0], gaps


def test_driving_straight_at_a_wall_brakes_outside_the_margin():
    pose, gaps = _drive(0.0, 100)
    assert min(gaps) >= 0.1 - 0.01  # never closer than the margin (to 1 cm)
    assert gaps[-1] < 0.35  # it closed in (at gamma * h, exponentially) instead of stopping early
    assert np.all(np.diff(gaps) <= 1e-12)  # and never backed off
    assert abs(pose[1]) < 0.05  # head-on: it brakes, it hardly steers


def test_driving_at_a_wall_at_an_angle_slides_along_it():
    pose, gaps = _drive(0.4)
    assert min(gaps) >= 0.1 - 0.01
    assert pose[1] > 5.0  # it kept moving along the wall instead of freezing


def _disc_surface(c: np.ndarray, other: np.ndarray, r: float) -> np.ndarray:
    """The point of ``other``'s disc nearest ``c`` (what a scan's closest beam returns)."""
    d = c - other
    return other + r * d / np.hypot(*d)


@pytest.mark.parametrize("offset", [0.0, 0.05, 0.3])
def test_two_agvs_head_on_never_touch(offset):
    """Each sees the other only as a static point of its scan: together they
    still keep both margins (the decentralised barrier argument)."""
    s = SafetySettings()
    fs = [SafetyFilter(s, LIM, DT) for _ in range(2)]
    cfg = SimConfig(dt_s=DT, limits=LIM)
    state = make_state([[0.0, 0.0, 0.0], [6.0, offset, math.pi]])
    closest = math.inf
    for k in range(300):
        cmd = np.zeros((2, 2))
        for i in range(2):
            me, other = state.pose[i], state.pose[1 - i]
            pts = _disc_surface(me[:2], other[:2], cfg.radius_m)[None, :]
            cmd[i] = fs[i].filter([1.0, 0.0], me, state.vel[i], k * DT, pts).cmd
        state, cols = step(state, cmd, 0.0, None, cfg)
        assert not cols
        closest = min(closest, float(np.hypot(*(state.pose[0, :2] - state.pose[1, :2]))))
    assert closest >= 2 * cfg.radius_m + s.margin_m - 0.02


def test_a_heard_neighbour_driving_away_does_not_slow_the_follower():
    s = SafetySettings()
    f = SafetyFilter(s, LIM, DT)
    me = np.array([0.0, 0.0, 0.0])
    ahead = np.array([0.85, 0.0, 0.0, 0.6, 0.0])  # 0.85 m ahead (0.25 m free), driving on at 0.6 m/s
    pts = _disc_surface(me[:2], ahead[:2], 0.3)[None, :]
    as_static = f.filter([0.6, 0.0], me, [0.6, 0.0], 0.0, pts)
    heard = f.filter([0.6, 0.0], me, [0.6, 0.0], 0.0, pts, ahead[None, :])
    assert as_static.cmd[0] < 0.3  # an unknown obstacle 0.25 m ahead: slow down
    assert heard.cmd[0] == pytest.approx(0.6)  # the same disc moving away at 0.6 m/s: no need


def test_stall_is_reported_after_stall_time():
    s = SafetySettings(stall_s=1.0)
    f = SafetyFilter(s, LIM, DT)
    wall = np.array([[0.5, 0.0]])  # inside the keep-out distance: forward is blocked
    flags = [f.filter([0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0], k * DT, wall).stalled for k in range(30)]
    assert not any(flags[:20]) and all(flags[21:])
    assert f.filter([0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0], 1.6, wall).stalled  # it holds while the AGV stands
    assert not f.filter([0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.0], 1.65, wall).stalled  # it moved: over


def test_disabled_filter_passes_through():
    f = SafetyFilter(SafetySettings(enabled=False), LIM, DT)
    rep = f.filter([1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0], 0.0, np.array([[0.35, 0.0]]))
    np.testing.assert_array_equal(rep.cmd, [1.0, 0.0])


def test_scan_points_and_sectors():
    pts = scan_points([1.0, 2.0, math.pi / 2], [1.0, math.inf, 2.0, 0.01, -math.inf, math.nan],
                      -math.pi / 2, math.pi / 2, range_min=0.05, range_max=8.0)
    # beam 0 along the world +x, beam 2 along -x, beam 4 (-inf: too close) at range_min along +x;
    # +inf, NaN and below range_min dropped
    np.testing.assert_allclose(pts, [[2.0, 2.0], [-1.0, 2.0], [1.05, 2.0]], atol=1e-12)
    many = np.array([[1.0, 0.0], [1.5, 0.0], [0.0, 1.0], [0.0, 3.0]])
    sel = select_points([0.0, 0.0], many, 2.0, 4)
    np.testing.assert_allclose(sorted(map(tuple, sel)), [(0.0, 1.0), (1.0, 0.0)])


@pytest.mark.parametrize("kw", [{"margin_m": -0.1}, {"gamma_per_s": 0.0}, {"lookahead_m": math.nan},
                                {"sectors": 0}, {"range_m": -1.0}])
def test_bad_settings_are_refused(kw):
    with pytest.raises(SafetyError):
        SafetySettings(**kw)
    assert issubclass(SafetyError, ValueError)


def test_a_stalled_agv_gives_way_to_its_right():
    """Blocked straight ahead, the AGV first only stops; once the stall is
    reported it turns right (clockwise) while it stays stalled and
    ``yield_s`` after; with ``yield_turn_rad = 0`` it never turns."""
    wall = np.array([[0.5, 0.0]])
    f = SafetyFilter(SafetySettings(stall_s=1.0, yield_s=2.0), LIM, DT)
    reps = [f.filter([0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0], k * DT, wall) for k in range(30)]
    assert all(abs(r.cmd[1]) < 1e-9 for r in reps[:20])  # before the stall: it brakes, it does not turn
    assert reps[25].stalled and reps[25].cmd[1] < -0.1  # stalled: the command turns clockwise
    after = f.filter([0.5, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0], 1.6, np.zeros((0, 2)))  # moved: not stalled
    assert not after.stalled and after.cmd[1] < 0.0  # the give-way holds yield_s after the stall
    late = f.filter([0.5, 0.0], [-0.5, 0.0, 0.0], [0.0, 0.0], 1.5 + 2.1, np.zeros((0, 2)))
    np.testing.assert_allclose(late.cmd[1], 0.0, atol=1e-12)  # ... and then ends
    off = SafetyFilter(SafetySettings(stall_s=1.0, yield_turn_rad=0.0), LIM, DT)
    reps = [off.filter([0.5, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0], k * DT, wall) for k in range(30)]
    assert reps[25].stalled and abs(reps[25].cmd[1]) < 1e-9


def test_the_give_way_does_not_keep_a_stall_going_by_itself():
    """A stall ends once the barrier no longer changes the command, even while
    the AGV stands (here its pose is held) and the give-way still turns the
    command: before, the give-way's own change counted as a block, and an AGV
    beside a wall with a free way ahead swung from side to side for good
    (suite scenario 47 with ``turn_slowdown`` 4). Blocked for good, it stays
    stalled."""
    wall = np.array([[0.5, 0.0]])
    free = np.zeros((0, 2))
    me, still = [0.0, 0.0, 0.0], [0.0, 0.0]
    for points, stays in ((free, False), (wall, True)):
        f = SafetyFilter(SafetySettings(stall_s=1.0, yield_s=2.0), LIM, DT)
        reps = [f.filter([0.5, 0.0], me, still, k * DT, wall) for k in range(30)]
        assert reps[-1].stalled
        reps = [f.filter([0.5, 0.0], me, still, (30 + k) * DT, points) for k in range(100)]
        assert reps[0].stalled  # the steps blocked before still count
        assert reps[-1].stalled is stays
        if not stays:
            assert reps[0].cmd[1] < -0.1  # the give-way turned the command meanwhile
            assert f.stalls == 1


def test_two_agvs_head_on_pass_each_other():
    """Two AGVs driving straight at each other, each seeing the other only as
    a static point (no odometry shared), stop at the margin, stall, give way
    to their right and pass; without the give-way they only creep."""
    def run(turn: float) -> tuple[float, float]:
        cfg = SimConfig(dt_s=DT, radius_m=0.3)
        state = make_state(np.array([[0.0, 0.0, 0.0], [4.0, 0.0, math.pi]]), cfg=cfg)
        filters = [SafetyFilter(SafetySettings(stall_s=1.0, yield_turn_rad=turn), LIM, DT) for _ in range(2)]
        closest = math.inf
        for k in range(600):
            p = state.pose
            cmd = np.zeros((2, 2))
            for i in range(2):
                other = p[1 - i, :2] + 0.3 * (p[i, :2] - p[1 - i, :2]) / np.hypot(*(p[i, :2] - p[1 - i, :2]))
                cmd[i] = filters[i].filter([0.5, 0.0], p[i], state.vel[i], k * DT, other[None, :]).cmd
            state, _ = step(state, cmd, np.zeros(2), None, cfg)
            closest = min(closest, float(np.hypot(*(state.pose[0, :2] - state.pose[1, :2]))))
        return float(state.pose[0, 0]), closest

    x_pass, closest = run(0.8)
    assert x_pass > 4.0 and closest > 0.6  # agv 0 got past the other's start, the discs never touched
    x_stuck, _ = run(0.0)
    assert x_stuck < 2.5  # without the give-way: in the same 30 s they barely creep round each other


def test_pressed_between_a_wall_and_a_neighbour_it_still_drives_along_them():
    """An AGV inside the margin of a wall on its left and of a neighbour on
    its right (a knot in a 2 m aisle) cannot move away from both: the rows
    that ask it to are relaxed to "not closer", so it drives on along them
    instead of braking for good, and closes on neither."""
    s = SafetySettings()
    f = SafetyFilter(s, LIM, DT)
    me = np.array([0.0, 0.0, 0.0])
    wall = np.array([[x, 0.37] for x in np.linspace(-0.6, 0.6, 7)])  # 0.07 from the disc: inside the 0.1 margin
    nb = np.array([0.0, -0.66, 0.0, 0.0, 0.0])  # a standing neighbour 0.06 from the disc
    pts = np.vstack([wall, _disc_surface(me[:2], nb[:2], 0.3)])
    worst = float(barrier_gap(me, pts, s).min())
    assert worst < 0.0
    pose, vel = me.copy(), np.array([0.5, 0.0])
    for k in range(40):
        rep = f.filter([0.5, 0.0], pose, vel, k * DT, wall, nb[None, :])
        assert rep.relaxed == "inside" if k == 0 else rep.relaxed != "brake"
        vel = rep.cmd
        pose = pose + DT * np.array([vel[0] * math.cos(pose[2]), vel[0] * math.sin(pose[2]), vel[1]])
        now = np.vstack([wall, _disc_surface(pose[:2], nb[:2], 0.3)])
        assert float(barrier_gap(pose, now, s).min()) >= worst - 2e-3  # never closer than it was
    assert pose[0] > 0.3  # it drove on along the wall, past the neighbour
    # a point straight ahead inside the margin still stops it
    ahead = f.filter([0.5, 0.0], me, [0.0, 0.0], 0.0, np.array([[0.35, 0.0]]))
    assert ahead.cmd[0] <= 1e-9


@pytest.mark.parametrize("nominal,yaw0", [([0.3, 1.5], 1.0), ([-0.3, -1.5], 0.0), ([0.5, 0.5], 2.5)])
def test_inside_the_margin_the_disc_gets_no_nearer_a_wall_while_it_turns(nominal, yaw0):
    """An AGV 0.08 m from a wall (inside the 0.1 m margin) asked to drive and
    turn: the relaxed rows hold its look-ahead point's distance, and while it
    turns that point keeps its distance as the centre drifts nearer (1.3-3.4
    cm over 4 s for these commands before the centre rows; a wall collision
    of random suite #74). With them the disc never gets nearer the wall."""
    s = SafetySettings()
    f = SafetyFilter(s, LIM, DT)
    wall = np.column_stack([np.linspace(-2.0, 2.0, 401), np.full(401, 0.38)])  # a dense scan of the wall
    pose, vel = np.array([0.0, 0.0, yaw0]), np.zeros(2)
    start = 0.38 - 0.3
    gaps = []
    for k in range(80):
        rep = f.filter(nominal, pose, vel, k * DT, wall)
        assert rep.relaxed != "brake"
        vel = rep.cmd
        pose = pose + DT * np.array([vel[0] * math.cos(pose[2]), vel[0] * math.sin(pose[2]), vel[1]])
        gaps.append(0.38 - pose[1] - 0.3)
    assert min(gaps) >= start - 1e-4, min(gaps)
    moved = math.hypot(pose[0], pose[1]) > 0.1 or abs(pose[2] - yaw0) > 0.3
    assert moved, pose  # it was not simply braked: it drove or turned


def test_an_agv_facing_into_a_corner_turns_on_the_spot_out_of_it(monkeypatch):
    """Inside the margin of two walls that meet ahead of it, the look-ahead
    point's rows forbid every turn (each swings the point nearer one wall):
    the AGV asked to turn stood for good (a follower wedged at a shelf's
    corner knotted a column, suite scenario 175). A turn on the spot moves no
    part of the disc, so the filter turns it and the disc gets no nearer."""
    from formation_control import safety

    s = SafetySettings()
    d = 0.36  # both walls inside the 0.4 m of radius + margin
    line = np.linspace(-1.5, d, 40)
    corner = np.vstack([np.column_stack([np.full(40, d), line]), np.column_stack([line, np.full(40, d)])])

    def drive(escape_v: float) -> tuple[np.ndarray, list[str]]:
        monkeypatch.setattr(safety, "TURN_ESCAPE_V_MPS", escape_v)
        f = SafetyFilter(s, LIM, DT)
        pose, vel, relaxed = np.array([0.0, 0.0, math.pi / 4]), np.zeros(2), []
        for k in range(40):
            rep = f.filter([0.1, 0.5], pose, vel, k * DT, corner)
            relaxed.append(rep.relaxed)
            vel = rep.cmd
            pose = pose + DT * np.array([vel[0] * math.cos(pose[2]), vel[0] * math.sin(pose[2]), vel[1]])
        return pose, relaxed

    escape = safety.TURN_ESCAPE_V_MPS
    stuck, _ = drive(0.0)  # without the turn on the spot
    np.testing.assert_allclose(stuck, [0.0, 0.0, math.pi / 4], atol=1e-9)
    pose, relaxed = drive(escape)
    assert "turn" in relaxed
    assert pose[2] - math.pi / 4 > 0.3  # it turned left, as asked
    assert min(d - pose[0], d - pose[1]) >= d - 1e-9  # and the disc never moved toward a wall


def _report_fields(rep) -> list:
    return [rep.cmd, rep.nominal, rep.constraints, rep.active, rep.slowdown, rep.min_gap_m, rep.relaxed,
            rep.stalled, rep.stall_started, rep.points, rep.active_points, rep.obstacle_points]


def test_filter_many_gives_every_filters_own_report_bit_for_bit():
    """Random scenes of several AGVs (walls of scan returns, heard neighbours,
    some of them NaN, some AGVs without a scan or neighbours, settings that
    differ per AGV, a disabled filter, close calls that take the QP and its
    relaxations): one filter_many call per step gives each filter the report
    its own filter() call gives, to the last bit, stall watches included."""
    rng = np.random.default_rng(11)
    paths = {"": 0, "acceleration": 0, "inside": 0, "turn": 0, "brake": 0}
    for scene in range(40):
        n = int(rng.integers(1, 7))
        settings = [SafetySettings(range_m=float(rng.choice([1.5, 2.0, 3.0])), sectors=int(rng.choice([8, 24])),
                                   margin_m=float(rng.choice([0.05, 0.1])), enabled=bool(scene % 9 or k))
                    for k in range(n)]
        alone = [SafetyFilter(s, LIM, DT) for s in settings]
        together = [SafetyFilter(s, LIM, DT) for s in settings]
        for k in range(25):
            t = DT * k
            args = []
            for _ in range(n):
                pose = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi)]
                vel = np.array([rng.uniform(-0.2, 1.0), rng.uniform(-1, 1)])
                nominal = np.array([rng.uniform(-0.3, 1.2), rng.uniform(-1.5, 1.5)])
                pts = None if rng.random() < 0.2 else pose[:2] + rng.uniform(-2.5, 2.5, (int(rng.integers(0, 60)), 2))
                m = int(rng.integers(0, 4))
                nbs = None if rng.random() < 0.2 else np.column_stack(
                    [pose[:2] + rng.uniform(-1.5, 1.5, (m, 2)), rng.uniform(-3, 3, (m, 1)), rng.uniform(-1, 1, (m, 2))])
                if nbs is not None and m and rng.random() < 0.3:
                    nbs[0, 2] = np.nan  # an invalid neighbour row: skipped
                args.append((nominal, pose, vel, t, pts, nbs))
            want = [f.filter(*a) for f, a in zip(alone, args, strict=True)]
            got = filter_many(together, *[list(x) for x in zip(*args, strict=True)])
            for w, g in zip(want, got, strict=True):
                for x, y in zip(_report_fields(w), _report_fields(g), strict=True):
                    np.testing.assert_array_equal(x, y)
                paths[w.relaxed] += 1
        assert [f.stalls for f in alone] == [f.stalls for f in together]
        assert [f.modified_steps for f in alone] == [f.modified_steps for f in together]
    assert paths[""] and paths["acceleration"] and paths["inside"] and paths["brake"], paths  # every branch taken


def test_scan_points_many_places_every_scan_as_scan_points_does():
    rng = np.random.default_rng(3)
    poses = [np.r_[rng.uniform(-5, 5, 2), rng.uniform(-3, 3)] for _ in range(5)]
    ranges = [np.where(rng.random(b) < 0.2, rng.choice([np.inf, -np.inf, np.nan], b), rng.uniform(0.0, 9.0, b))
              for b in (180, 90, 0, 180, 7)]
    lim = [(0.05, 8.0), (0.1, 2.0), (0.05, 8.0), (0.0, np.inf), (0.5, 1.0)]
    got = scan_points_many(poses, ranges, [-math.pi] * 5, [2 * math.pi / max(len(r), 1) for r in ranges],
                           [lo for lo, _ in lim], [hi for _, hi in lim])
    for p, r, (lo, hi), g in zip(poses, ranges, lim, got, strict=True):
        np.testing.assert_array_equal(g, scan_points(p, r, -math.pi, 2 * math.pi / max(len(r), 1), lo, hi))
    assert scan_points_many([], [], [], [], [], []) == []


def test_filter_many_refuses_arguments_of_other_lengths():
    f = SafetyFilter(SafetySettings(), LIM, DT)
    with pytest.raises(ValueError, match="one entry per filter"):
        filter_many([f, f], [np.zeros(2)], [np.zeros(3)], [np.zeros(2)], [0.0], [None], [None])


def test_the_nearest_of_each_group_is_the_first_of_a_lexsort_on_both_paths(monkeypatch):
    """``_nearest_of_each``: its small-array path (one lexsort) and its
    grouped path (integer sort and each group's minimum) give the same
    indices, ties included (of equal distances the first point)."""
    from formation_control import safety

    rng = np.random.default_rng(3)
    for n in (0, 1, 7, 300, 2500):
        key = rng.integers(0, max(1, n // 4), n)
        dist = rng.integers(0, 5, n).astype(float) / 4.0  # many ties
        order = np.lexsort((dist, key))
        first = np.ones(order.size, dtype=bool)
        first[1:] = key[order[1:]] != key[order[:-1]]
        expect = order[first]
        for grouped_from in (0, 10**9):  # every size grouped, then none
            monkeypatch.setattr(safety, "_GROUPED_FROM", grouped_from)
            np.testing.assert_array_equal(safety._nearest_of_each(key, dist), expect)
