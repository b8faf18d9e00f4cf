"""The pure formation controller (formation_control.controller): hold reasons
and their order, the settle rule, the leader's arrival and lock-step
readiness, with numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_common.limits import AgvLimits
from formation_control.consensus import FollowerGains, LeaderGains, follower_command, leader_command
from formation_control.controller import ControllerError, ControllerSettings, FormationController, LeaderExtras
from formation_control.graph import CommGraph
from formation_control.unicycle import UnicycleGains, unicycle_command

GRAPH = CommGraph(("agv1", "agv2", "agv3"), (("agv2", "agv1"), ("agv3", "agv2")), "agv1")
SLOTS = np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.0]])
DT = 0.05


def _settings(name: str, **kw) -> ControllerSettings:
    role = "leader" if name == "agv1" else "follower"
    base = dict(agent=name, role=role, graph=GRAPH, slots=SLOTS, dt_s=DT, follower=FollowerGains(epsilon=0.1),
                leader=LeaderGains(desired_speed_mps=0.6, lookahead_m=1.0), unicycle=UnicycleGains(),
                limits=AgvLimits(), odom_timeout_s=0.5, settle_tolerance_m=0.05,
                frame="leader", extras=LeaderExtras(feedback_gain_per_m=0.0))  # the paper's law: tests below
    base.update(kw)
    return ControllerSettings(**base)


def test_follower_command_is_the_consensus_law_through_the_limits():
    c = FormationController(_settings("agv2"))
    assert c.neighbours == ("agv1",)
    pose, vel = np.array([-1.5, 0.3, 0.0]), np.array([0.2, 0.0])
    c.neighbour_odometry(0, np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.0]), 1.0)
    ans = c.answer(pose, vel, 1.0)
    assert ans.hold_reason == "" and not ans.arrived_now
    fc = follower_command(pose[:2], SLOTS[1], c.nb_odom, SLOTS[[0]], FollowerGains(epsilon=0.1), DT,  # Eqs. 26-27
                          heading_weights=GRAPH.heading_weights("agv2"))
    want = unicycle_command(fc.velocity, pose[2], vel, DT, AgvLimits(), UnicycleGains())
    np.testing.assert_allclose(ans.cmd, want, rtol=0, atol=0)
    np.testing.assert_allclose(c.error_m, math.hypot(0.5, 0.3), rtol=1e-12)
    np.testing.assert_allclose(c.desired_xy, [-1.0, 0.0], atol=1e-12)


def test_follower_holds_invalid_before_stale_and_resumes():
    c = FormationController(_settings("agv3"))
    pose, vel = np.array([-2.0, 0.0, 0.0]), np.zeros(2)
    ans = c.answer(pose, vel, 0.0)  # nothing heard yet
    assert ans.hold_reason == "stale odometry from ['agv2'] (older than 0.5 s)"
    np.testing.assert_array_equal(ans.cmd, [0.0, 0.0])
    c.neighbour_invalid(0)
    assert c.answer(pose, vel, 0.0).hold_reason == "invalid odometry from ['agv2']"  # invalid wins
    c.neighbour_odometry(0, np.array([-1.0, 0.0, 0.0]), np.zeros(2), 0.0)
    assert c.answer(pose, vel, 0.5).hold_reason == ""  # exactly odom_timeout old: still fresh
    assert c.answer(pose, vel, 0.5 + 1e-9).hold_reason.startswith("stale odometry")


def test_follower_settles_beside_standing_neighbours_only():
    c = FormationController(_settings("agv2"))
    pose = np.array([-1.03, 0.0, 0.0])  # 0.03 m from its slot, inside settle_tolerance 0.05
    c.neighbour_odometry(0, np.array([0.0, 0.0, 0.0]), np.array([0.01, 0.0]), 2.0)  # below 0.02 m/s
    ans = c.answer(pose, np.zeros(2), 2.0)
    np.testing.assert_array_equal(ans.cmd, [0.0, 0.0])
    np.testing.assert_allclose(c.error_m, 0.03, atol=1e-12)
    c.neighbour_odometry(0, np.array([0.0, 0.0, 0.0]), np.array([0.03, 0.0]), 2.05)  # the leader moves
    assert c.answer(pose, np.zeros(2), 2.05).cmd[0] > 0.0


def test_leader_holds_without_path_tracks_and_arrives_once():
    c = FormationController(_settings("agv1"))
    pose = np.array([0.0, 0.0, 0.0])
    assert c.answer(pose, np.zeros(2), 0.0).hold_reason == "no valid path yet"
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    c.set_path(path)
    ans = c.answer(pose, np.zeros(2), 0.0)
    lc = leader_command(pose, path, 0, LeaderGains(desired_speed_mps=0.6, lookahead_m=1.0))
    want = unicycle_command(lc.velocity, 0.0, np.zeros(2), DT, AgvLimits(), UnicycleGains())
    np.testing.assert_array_equal(ans.cmd, want)
    np.testing.assert_allclose(c.distance_to_goal_m, 5.0, atol=1e-12)
    near = np.array([4.9, 0.0, 0.0])  # within xy_goal_tolerance 0.25
    first = c.answer(near, np.zeros(2), 10.0)
    assert first.arrived_now and c.arrived and first.hold_reason == ""
    np.testing.assert_array_equal(first.cmd, [0.0, 0.0])
    later = c.answer(np.array([4.8, 0.0, 0.0]), np.zeros(2), 10.05)
    assert not later.arrived_now and c.arrived
    np.testing.assert_allclose(c.distance_to_goal_m, 0.2, atol=1e-12)
    c.set_path(np.array([[4.8, 0.0], [9.0, 0.0]]))  # a new path: tracking again
    assert not c.arrived and c.answer(np.array([4.8, 0.0, 0.0]), np.zeros(2), 10.1).cmd[0] > 0.0


def test_ready_waits_for_every_neighbour_of_the_step():
    g = CommGraph(("agv1", "agv2", "agv3"), (("agv2", "agv1"), ("agv3", "agv1"), ("agv3", "agv2")), "agv1")
    c = FormationController(_settings("agv3", graph=g, follower=FollowerGains(epsilon=0.2)))
    assert c.neighbours == ("agv1", "agv2") and not c.ready(0.0)
    c.neighbour_odometry(0, np.zeros(3), np.zeros(2), 0.05)
    assert not c.ready(0.05)
    c.neighbour_odometry(1, np.zeros(3), np.zeros(2), 0.05 - 5e-7)  # float noise in the stamp
    assert c.ready(0.05) and not c.ready(0.1)


@pytest.mark.parametrize(("kw", "words"), [
    ({"agent": "agv9"}, "not in the agents"),
    ({"role": "leader"}, "contradicts"),
    ({"slots": SLOTS[:2]}, "2 finite numbers per agent"),
    ({"odom_timeout_s": 0.0}, "odom_timeout_s"),
    ({"follower": FollowerGains(epsilon=1.0)}, "epsilon"),
])
def test_settings_refuse_inconsistent_values(kw, words):
    with pytest.raises(ControllerError if "epsilon" not in words else ValueError, match=words):
        _settings("agv2", **kw)


def test_an_older_scan_is_placed_from_the_pose_it_was_taken_at():
    """With a scan period longer than a step, the latest scan is from an
    earlier step: its returns belong where the AGV stood then, not where it
    stands now (and they are not recomputed every step)."""
    from formation_control.safety import Scan

    c = FormationController(_settings("agv1"))
    c.set_path(np.array([[0.0, 0.0], [20.0, 0.0]]), 0.0)
    ranges = np.full(8, np.inf)
    ranges[4] = 1.5  # beam 4 of 8 from -pi: straight ahead
    scan = Scan(ranges, -math.pi, math.pi / 4, 0.05, 8.0, 1.0)
    first = c.answer(np.array([0.0, 0.0, 0.0]), np.array([0.5, 0.0]), 1.0, scan).safety
    np.testing.assert_allclose(first.points, [[1.5, 0.0]], atol=1e-12)
    later = c.answer(np.array([0.3, 0.1, 0.2]), np.array([0.5, 0.0]), 1.05, scan).safety  # same scan, moved
    np.testing.assert_allclose(later.points, [[1.5, 0.0]], atol=1e-12)  # the wall did not move with the AGV
    stale = c.answer(np.array([0.3, 0.1, 0.2]), np.array([0.5, 0.0]), 1.6, scan).safety  # older than 0.5 s
    assert stale.points.shape == (0, 2)


def _l_corner_clearance(p):
    """A shelf filling x < 9, y > 1 (the inside of an L-shaped turn): distance to it."""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    dx = np.maximum(p[:, 0] - 9.0, 0.0)
    dy = np.maximum(1.0 - p[:, 1], 0.0)
    return np.hypot(dx, dy)


def test_a_follower_lagging_round_a_corner_does_not_cut_through_the_shelf():
    """The path turns left round a shelf; agv2 lags 4 m behind its slot, which
    is already round the corner. The law pulls it straight at the slot,
    over the shelf's corner; with the map it drives round the corner the way
    the path goes and never comes near the shelf. Without the map (no line
    of sight) the same law drives it into the shelf's corner."""
    from formation_control.shape import ShapeSettings

    graph = CommGraph(("agv1", "agv2"), (("agv2", "agv1"),), "agv1")
    slots = np.array([[0.0, 0.0], [-1.0, 0.0]])
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    leader = np.array([10.0, 5.0, math.pi / 2])  # round the corner, standing
    kw = dict(graph=graph, slots=slots, frame="path", clearance=_l_corner_clearance,
              shape=ShapeSettings(), extras=LeaderExtras(feedback_gain_per_m=0.0), settle_tolerance_m=0.1)

    def drive(clearance) -> tuple[float, np.ndarray]:
        f = FormationController(_settings("agv2", **{**kw, "clearance": clearance}))
        f.set_path(path, 0.0)
        me, vel = np.array([6.0, 0.0, 0.0]), np.zeros(2)  # west of the shelf's corner (9, 1)
        closest = math.inf
        for k in range(600):
            f.neighbour_odometry(0, leader, np.zeros(2), k * DT)
            vel = f.answer(me, vel, k * DT).cmd
            me = me + DT * np.array([vel[0] * math.cos(me[2]), vel[0] * math.sin(me[2]), vel[1]])
            closest = min(closest, float(_l_corner_clearance(me[None, :2])[0]))
        return closest, me

    closest, end = drive(_l_corner_clearance)
    assert closest > 0.3 + 0.1  # the disc kept clear of the shelf all the way
    assert end[1] > 3.0 and abs(end[0] - 10.0) < 0.3  # round the corner, on the path's second leg
    closest_blind, _ = drive(None)
    assert closest_blind < 0.3  # straight at the slot: the disc would have hit the shelf


def test_a_follower_that_does_not_hear_the_leader_reads_its_progress_round_a_bend():
    """A chain agv1 <- agv2 <- agv3 on the path frame. The leader stands
    0.3 m beside its path just past a left turn; agv2 stands in its slot
    round where the leader is (the arrival test's), before the turn. agv3
    hears only agv2: it must read the leader's arc length from agv2's place
    and find itself in its slot too (a world-vector shift of the slots would
    read as progress along the path there, and agv3 would see an error)."""
    from formation_control.arrival import desired_positions
    from formation_control.shape import ShapeSettings

    slots = np.array([[0.0, 0.0], [-3.5, 0.0], [-6.5, 0.0]])
    path = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])
    kw = dict(slots=slots, frame="path", shape=ShapeSettings(), extras=LeaderExtras(feedback_gain_per_m=0.0))
    lead = FormationController(_settings("agv1", **kw))
    lead.set_path(path, 0.0)
    leader = np.array([19.7, 2.0, math.pi / 2])
    want = desired_positions(lead.frame, lead.shape, leader)
    f = FormationController(_settings("agv3", **kw))
    f.set_path(path, 0.0)
    me = np.array([*want[2], 0.0])
    f.neighbour_odometry(0, np.array([*want[1], 0.3]), np.zeros(2), 1.0)
    f.answer(me, np.zeros(2), 1.0)
    np.testing.assert_allclose(f._s_leader, lead.frame.project(leader[:2]), atol=0.02)
    assert f.error_m < 0.02, f.error_m


def test_a_follower_nearer_a_wall_than_the_sight_clearance_still_drives_along_it():
    """agv2 stands 0.44 m from a wall (less than ``radius + margin / 2`` = 0.5
    m), facing along the aisle, its slot 2.5 m ahead. The straight way there
    gets no nearer the wall, so the law's pull stands: it drives ahead. (Had
    the line of sight asked for 0.5 m from its very first step, no way would
    count as clear and it would turn to the aisle's centre line instead,
    where the AGVs beside it hold it: the knot of suite scenario 49.)"""
    from formation_control.shape import ShapeSettings

    def aisle(p):  # walls at y = +-1
        return 1.0 - np.abs(np.asarray(p, dtype=float).reshape(-1, 2)[:, 1])

    graph = CommGraph(("agv1", "agv2"), (("agv2", "agv1"),), "agv1")
    slots = np.array([[0.0, 0.0], [-1.5, -0.45]])
    kw = dict(graph=graph, slots=slots, frame="path", clearance=aisle, shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    f = FormationController(_settings("agv2", **kw))
    f.set_path(np.array([[0.0, 0.0], [30.0, 0.0]]), 0.0)
    me, vel = np.array([6.0, -0.56, 0.0]), np.array([0.3, 0.0])
    ys = []
    for k in range(40):  # 2 s, the leader driving on at 0.3 m/s
        t = 1.0 + k * DT
        f.neighbour_odometry(0, np.array([10.0 + 0.3 * k * DT, 0.0, 0.0]), np.array([0.3, 0.0]), t)
        ans = f.answer(me, vel, t)
        assert ans.hold_reason == ""
        vel = ans.nominal
        me = me + DT * np.array([vel[0] * math.cos(me[2]), vel[0] * math.sin(me[2]), vel[1]])
        ys.append(me[1])
    assert me[0] > 7.0, me  # it drove ahead
    assert max(ys) < -0.4, max(ys)  # along the wall, not over to the centre line (y = 0)


def test_a_follower_follows_a_path_that_passes_a_corner_nearer_than_the_sight_clearance():
    """The path enters an aisle 0.4 m below a shelf's corner (planned at a
    small inflation; the sight clearance is 0.5 m). agv2 stands 0.47 m from
    that corner, its slot 2.3 m ahead in the aisle. No straight way keeps 0.5
    m (or the 0.45 m it has) from the corner, but the path itself passes at
    0.4 m: it follows the path in (suite scenario 4, where such a follower
    stood at the corner for good and the followers behind it with it)."""
    from formation_control.shape import ShapeSettings

    def corner(p):  # a shelf filling x >= 14, y >= 48
        q = np.asarray(p, dtype=float).reshape(-1, 2)
        return np.hypot(np.maximum(14.0 - q[:, 0], 0.0), np.maximum(48.0 - q[:, 1], 0.0))

    graph = CommGraph(("agv1", "agv2"), (("agv2", "agv1"),), "agv1")
    slots = np.array([[0.0, 0.0], [-2.0, 0.0]])
    kw = dict(graph=graph, slots=slots, frame="path", clearance=corner, shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    f = FormationController(_settings("agv2", **kw))
    f.set_path(np.array([[0.0, 47.6], [30.0, 47.6]]), 0.0)
    me, vel = np.array([13.64, 47.7, -0.6]), np.zeros(2)
    closest = math.inf
    for k in range(200):  # 10 s, the leader standing at (18, 47.6)
        t = 1.0 + k * DT
        f.neighbour_odometry(0, np.array([18.0, 47.6, 0.0]), np.zeros(2), t)
        vel = f.answer(me, vel, t).cmd
        me = me + DT * np.array([vel[0] * math.cos(me[2]), vel[0] * math.sin(me[2]), vel[1]])
        closest = min(closest, float(corner(me[None, :2])[0]))
    assert me[0] > 15.5, me  # into the aisle, toward its slot at x = 16
    assert closest > 0.3, closest  # the disc never touched the corner


def test_the_leader_stops_inside_the_tolerance_and_where_it_is_held_within_it():
    """The leader drives on to half the tolerance (stopped on the tolerance's
    edge, a nudge undid the arrival: suite scenario 174); held within the
    tolerance (no progress for NO_PROGRESS_S) it stops where it is."""
    from formation_control.controller import LEADER_STOP_FRACTION, NO_PROGRESS_S

    c = FormationController(_settings("agv1"))
    c.set_path(np.array([[0.0, 0.0], [5.0, 0.0]]))
    tol = c.settings.leader.xy_goal_tolerance
    assert LEADER_STOP_FRACTION * tol < 0.2 < tol
    edge = np.array([4.8, 0.0, 0.0])  # 0.2 m short: within the tolerance, beyond half of it
    n = int(round(NO_PROGRESS_S / DT))
    for k in range(n + 2):  # held there: drives on until the window is over, then stops
        ans = c.answer(edge, np.zeros(2), 1.0 + k * DT)
        if k < n:
            assert not ans.arrived_now and ans.cmd[0] > 0.0, k
        if ans.arrived_now:
            break
    assert ans.arrived_now and c.arrived and k >= n
    np.testing.assert_array_equal(ans.cmd, [0.0, 0.0])
    near = FormationController(_settings("agv1"))
    near.set_path(np.array([[0.0, 0.0], [5.0, 0.0]]))
    assert near.answer(np.array([4.9, 0.0, 0.0]), np.zeros(2), 1.0).arrived_now  # inside half: at once

def test_a_follower_held_off_its_slot_beside_standing_neighbours_stops():
    """0.11 m from its slot (outside settle_tolerance, inside the goal
    tolerance), not getting nearer, the leader standing, and the safety
    layer's rows holding it (a return 0.5 m ahead): after NO_PROGRESS_S it
    stops instead of turning on the spot for good (suite scenario 174); a
    leader that turns, or an error beyond the tolerance, keeps it correcting.
    With nothing holding it, slow on its own way in (turning toward the slot),
    it never stops there (suite scenario 169: a follower stopped 0.23 m off
    after a give-way, and the followers that read it copied its offset)."""
    from formation_control.controller import NO_PROGRESS_S
    from formation_control.safety import Scan

    pose = np.array([-1.1, 0.05, 0.0])
    leader = np.array([0.0, 0.0, 0.0])
    n = int(round(NO_PROGRESS_S / DT))

    def scan(t: float) -> Scan:  # one return 0.5 m ahead: the disc 0.2 m from it, the rows hold v at 0
        return Scan(np.array([0.5]), 0.0, 0.01, 0.05, 8.0, t)

    c = FormationController(_settings("agv2"))
    for k in range(n + 2):
        t = 2.0 + k * DT
        c.neighbour_odometry(0, leader, np.zeros(2), t)
        ans = c.answer(pose, np.zeros(2), t, scan(t))
        if k < n:
            assert np.any(ans.cmd != 0.0), k
            assert ans.safety.active or ans.safety.relaxed, k  # the rows change its command
    np.testing.assert_array_equal(ans.cmd, [0.0, 0.0])  # within a step of NO_PROGRESS_S: stopped
    t += DT
    c.neighbour_odometry(0, leader, np.array([0.0, 0.3]), t)  # the leader turns: correct again
    assert np.any(c.answer(pose, np.zeros(2), t, scan(t)).cmd != 0.0)
    free = FormationController(_settings("agv2"))
    far = FormationController(_settings("agv2"))
    for k in range(int(round(3 * NO_PROGRESS_S / DT))):
        t = 2.0 + k * DT
        free.neighbour_odometry(0, leader, np.zeros(2), t)  # nothing near: never held
        assert np.any(free.answer(pose, np.zeros(2), t).cmd != 0.0), k
        far.neighbour_odometry(0, leader, np.zeros(2), t)  # 0.4 m off: beyond the tolerance, never stops
        assert np.any(far.answer(np.array([-1.4, 0.0, 0.0]), np.zeros(2), t, scan(t)).cmd != 0.0)


def test_a_follower_in_front_of_every_agv_it_hears_makes_room_in_a_column():
    """A chain agv1 <- agv2 <- agv3 whose slots are too close laterally to
    swap: the column keeps agv3 in front of agv2, its only reference. agv3
    reads the leader's progress from agv2, which it blocks, so neither moves
    (suite scenario 175's knot). With something that is not a shelf closer
    behind it than the column spacing in its own scan, agv3 moves up; with
    nothing there, or a shelf there, it does not."""
    from formation_control.safety import Scan
    from formation_control.shape import ShapeSettings

    graph = CommGraph(("agv1", "agv2", "agv3"), (("agv2", "agv1"), ("agv3", "agv2")), "agv1")
    slots = np.array([[0.0, 0.0], [-2.0, -0.25], [-1.0, 0.25]])

    def aisle(p):  # a straight 1.0 m aisle along x: room for a column only
        p = np.atleast_2d(np.asarray(p, dtype=float))
        return 0.5 - np.abs(p[:, 1])

    kw = dict(graph=graph, slots=slots, frame="path", clearance=aisle, shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0), safety=_settings("agv3").safety)
    path = np.array([[0.0, 0.0], [40.0, 0.0]])
    beams = np.arange(-math.pi, math.pi, math.radians(1.0))

    def along_speed(behind_m: float | None, lateral_m: float = 0.0) -> tuple[float, FormationController]:
        c = FormationController(_settings("agv3", **kw))
        c.set_path(path, 0.0)
        spacing = c.shape.settings.column_spacing_m
        me = np.array([20.0, 0.0, 0.0])
        ranges = np.full(beams.size, np.inf)
        if behind_m is not None:  # one return straight behind (lateral_m: toward the wall)
            k = int(np.argmin(np.abs(beams - math.atan2(lateral_m, -behind_m))))
            ranges[k] = math.hypot(behind_m, lateral_m)
        scan = Scan(ranges, float(beams[0]), math.radians(1.0), 0.05, 8.0, 1.0)
        agv2 = np.array([20.0 - spacing, 0.0, 0.0])  # agv2 where agv3's estimate puts it: agv3 settled
        for t in (1.0, 1.05):
            c.neighbour_odometry(0, agv2, np.zeros(2), t)
            ans = c.answer(me, np.zeros(2), t, scan._replace(t=t))
        return float(ans.nominal[0]), c

    v_free, c = along_speed(None)
    assert c._ahead_of_refs and c.sigma <= 1.0  # in front of its only reference, in a column
    assert abs(v_free) < 0.02
    v_pressed, _ = along_speed(0.45)  # something 0.45 m behind its centre (0.15 m behind the disc)
    assert v_pressed > 0.04
    v_shelf, _ = along_speed(0.45, lateral_m=0.5 - 1e-3)  # that return lies on the aisle's wall
    assert abs(v_shelf) < 0.02


def test_a_leader_passing_near_its_goal_early_on_the_path_follows_the_path():
    """Inside the goal tolerance but with most of the path still ahead (the
    path passes the goal and comes back to it): not the last straight creep
    of the goal, which would stop it there with the goal beside it."""
    c = FormationController(_settings("agv1"))
    c.set_path(np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 1.0], [2.0, 1.0], [2.0, 0.2], [4.0, 0.2]]))
    by = np.array([4.0, 0.0, 0.0])  # 0.2 m from the goal (4, 0.2), about 10 m of path still ahead
    ans = c.answer(by, np.zeros(2), 1.0)
    assert not ans.arrived_now and ans.cmd[0] >= 0.05 - 1e-9  # one step's acceleration along the path


def test_a_follower_that_does_not_hear_the_leader_ends_the_turn_round_the_start_once_its_reference_left():
    """A chain agv1 <- agv2 <- agv3 whose leader starts facing away from its
    path (the formation turns round the start first). agv3 reads the turn
    from agv2's bearing round the start; once agv2 drives along the path,
    far beyond its slot's reach from the start, that bearing says nothing
    about the turn: agv3 must take its slot along the path (suite scenario
    131: it kept its slot round the start and lagged the formation for good)."""
    from formation_control.arrival import desired_positions
    from formation_control.shape import ShapeSettings

    slots = np.array([[0.0, 0.0], [-1.0, 0.0], [-1.0, 1.0]])
    path = np.array([[0.0, 0.0], [20.0, 0.0]])
    kw = dict(slots=slots, frame="path", shape=ShapeSettings(), extras=LeaderExtras(feedback_gain_per_m=0.0))
    lead = FormationController(_settings("agv1", **kw))
    lead.set_path(path, math.pi)
    # mid-turn: agv2 in its slot of the formation heading pi/2, round the start: agv3 still turns
    turning = FormationController(_settings("agv3", **kw))
    turning.set_path(path, math.pi)
    turning.neighbour_odometry(0, np.array([0.0, -1.0, math.pi / 2]), np.zeros(2), 1.0)
    turning.answer(np.array([-1.0, -1.0, math.pi / 2]), np.zeros(2), 1.0)
    assert not turning._turned
    # later: the leader at s = 10 m, agv2 in its slot along the path
    leader = np.array([10.0, 0.0, 0.0])
    want = desired_positions(lead.frame, lead.shape, leader)
    f = FormationController(_settings("agv3", **kw))
    f.set_path(path, math.pi)
    f.neighbour_odometry(0, np.array([*want[1], 0.0]), np.array([0.6, 0.0]), 30.0)
    f.answer(np.array([*want[2], 0.0]), np.array([0.6, 0.0]), 30.0)
    assert f._turned
    np.testing.assert_allclose(f._s_leader, 10.0, atol=0.05)
    assert f.error_m < 0.05, f.error_m


@pytest.mark.parametrize("on_map", [False, True], ids=["unknown obstacle", "the map's shelf"])
def test_a_stalled_leader_asks_for_a_way_round_only_what_the_map_does_not_show(on_map):
    """A leader alone on a straight path, its scan showing a wall 0.4 m
    ahead across the path (its disc 0.1 m from it: the layer's margin). It stalls; it asks the planner for a way round
    the returns only when the map does not show them (a re-plan round a
    shelf of the map gives the same path, restarted: suite scenario 96)."""
    from formation_control.safety import SafetySettings, Scan

    graph = CommGraph(("agv1",), (), "agv1")

    def clearance(p):
        d = np.abs(np.asarray(p, dtype=float)[:, 0] - 1.3) if on_map else np.full(len(p), 5.0)
        return d

    kw = dict(graph=graph, slots=np.zeros((1, 2)), frame="path", clearance=clearance,
              extras=LeaderExtras(feedback_gain_per_m=0.0), safety=SafetySettings())
    lead = FormationController(_settings("agv1", **kw))
    lead.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.0)
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    ranges = np.where(np.cos(angles) > 0.2, 0.4 / np.maximum(np.cos(angles), 1e-9), np.inf)  # a wall at x = 1.3
    pose, vel = np.array([0.9, 0.0, 0.0]), np.zeros(2)
    asked, stalled = [], False
    for k in range(200):  # 10 s
        t = k * DT
        ans = lead.answer(pose, vel, t, Scan(ranges, -math.pi, 2 * math.pi / 360, 0.05, 8.0, t))
        stalled |= ans.safety.stalled
        if ans.blocked is not None:
            asked.append(ans.blocked)
    assert stalled
    if on_map:
        assert asked == []
    else:
        assert len(asked) == 1 and np.all(np.abs(asked[0][:, 0] - 1.3) < 0.05)


def _chain_on_a_straight_path(leader_s: float):
    """agv1 <- agv2 <- agv3 on the path frame, the leader at ``leader_s`` on a
    straight 20 m path, agv2 standing in its slot; returns (agv3's controller,
    agv3's slot, the leader's controller)."""
    from formation_control.arrival import desired_positions
    from formation_control.shape import ShapeSettings

    kw = dict(slots=np.array([[0.0, 0.0], [-1.5, 0.0], [-3.0, 0.0]]), frame="path", shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    path = np.array([[0.0, 0.0], [20.0, 0.0]])
    lead = FormationController(_settings("agv1", **kw))
    lead.set_path(path, 0.0)
    want = desired_positions(lead.frame, lead.shape, np.array([leader_s, 0.0, 0.0]))
    f = FormationController(_settings("agv3", **kw))
    f.set_path(path, 0.0)
    f.neighbour_odometry(0, np.array([*want[1], 0.0]), np.zeros(2), 1.0)
    return f, want[2], lead


@pytest.mark.parametrize("offset, drives", [((-0.03, 0.0), True), ((0.0, 0.03), False)],
                         ids=["3 cm behind its slot", "3 cm beside it"])
def test_a_follower_that_does_not_hear_the_leader_settles_closer_along_the_path(offset, drives):
    """Within the settle tolerance (5 cm) of its slot beside a standing
    neighbour, a follower that reads the leader's progress from that
    neighbour still closes a shortfall along the path (a fifth of the
    tolerance): shortfalls that each follower keeps add up down a chain
    (suite scenario 96: 0.34 m at the ninth AGV). Across the path it stops
    (a correction there would turn it on the spot)."""
    f, slot, _ = _chain_on_a_straight_path(10.0)
    ans = f.answer(np.array([slot[0] + offset[0], slot[1] + offset[1], 0.0]), np.zeros(2), 1.0)
    assert f.error_m < 0.05
    assert (ans.cmd[0] > 0.0) == drives, ans.cmd


def test_the_leaders_arc_length_never_passes_the_paths_end():
    """Past the goal the path goes on straight (slots ahead of the leader
    exist there), but the leader's arc length stops at the path's end: on a
    path that ends in a hook that extension runs back past the leader, and
    the leader's arc length jumped onto it, 3.8 m ahead (suite scenario 96)."""
    _, _, lead = _chain_on_a_straight_path(10.0)
    for x in (19.0, 19.8, 20.6, 21.5):  # driving on past the goal at x = 20
        lead.answer(np.array([x, 0.0, 0.0]), np.array([0.5, 0.0]), 1.0)
        assert lead._s_leader <= lead.frame.length_m + 1e-9, (x, lead._s_leader)
    np.testing.assert_allclose(lead._s_leader, lead.frame.length_m)


def test_a_follower_that_does_not_hear_the_leader_takes_its_progress_relayed():
    """agv3 hears agv2 only. agv2 stands in its slot for a leader at 8 m, but
    its relayed estimate (0.05 s old) says 10 m at 0.5 m/s: agv3 takes
    10.025 m, passes that on, and, behind agv2 in the column, still matches
    agv2's error (the paper's law: it does not run ahead of a lagging
    neighbour). An estimate on another path, or older than
    ``odom_timeout_s``, is not used: it reads the progress from agv2's place."""
    from formation_control.controller import ArcEstimate, path_key

    f, slot, lead = _chain_on_a_straight_path(8.0)
    key = path_key(lead.path)
    assert f.arc_sources == (0,) and not f.arc_wanted and not lead.arc_wanted  # agv2 reads the leader itself
    f.neighbour_arc(0, ArcEstimate(10.0, 0.5, 0.95, key))
    ans = f.answer(np.array([*slot, 0.0]), np.zeros(2), 1.0)
    np.testing.assert_allclose(f._s_leader, 10.025, rtol=0, atol=1e-12)
    assert f.arc == ArcEstimate(f._s_leader, 0.5, 1.0, key)
    assert f.error_m < 0.02 and abs(ans.cmd[0]) < 0.02, (f.error_m, ans.cmd)
    for bad in (ArcEstimate(10.0, 0.5, 0.95, key ^ 1), ArcEstimate(10.0, 0.5, 0.45, key)):
        g, slot, _ = _chain_on_a_straight_path(8.0)
        g.neighbour_arc(0, bad)
        g.answer(np.array([*slot, 0.0]), np.zeros(2), 1.0)
        np.testing.assert_allclose(g._s_leader, 8.0, atol=0.03)
        assert g.arc is None


def test_the_leader_and_its_listeners_give_their_estimate_of_its_progress():
    """The leader's estimate is its own arc length and speed along the path;
    a follower that hears it passes on the arc length of the leader's place
    and its speed along the path (here 0.4 m/s at 60 degrees: 0.2 m/s)."""
    from formation_control.controller import path_key

    _, _, lead = _chain_on_a_straight_path(10.0)
    lead.answer(np.array([6.0, 0.1, 0.0]), np.array([0.5, 0.0]), 2.0)
    assert lead.arc.path_key == path_key(np.array([[0.0, 0.0], [20.0, 0.0]]))
    np.testing.assert_allclose([lead.arc.s_m, lead.arc.rate_mps, lead.arc.t], [6.0, 0.5, 2.0], atol=1e-9)
    kw = dict(slots=np.array([[0.0, 0.0], [-1.5, 0.0], [-3.0, 0.0]]), frame="path",
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    from formation_control.shape import ShapeSettings

    f = FormationController(_settings("agv2", shape=ShapeSettings(), **kw))
    f.set_path(np.array([[0.0, 0.0], [20.0, 0.0]]), 0.0)
    assert f.arc_sources == () and f.arc_wanted
    f.neighbour_odometry(0, np.array([6.0, 0.0, math.pi / 3]), np.array([0.4, 0.0]), 2.0)
    f.answer(np.array([4.5, 0.0, 0.0]), np.zeros(2), 2.0)
    np.testing.assert_allclose([f.arc.s_m, f.arc.rate_mps], [6.0, 0.2], atol=1e-9)


def test_a_follower_in_front_of_its_references_in_a_column_drives_to_its_slot_at_the_relayed_progress():
    """The column of the make-room test: agv3 in front of agv2, its only
    reference, in a 1 m aisle, agv2 where agv3's estimate from its place
    puts it (agv3 settled). With agv2's relayed estimate 2 m further on,
    agv3 drives to its slot at that progress (matching agv2's error along
    the path, it would wait for an AGV that waits behind it: suite scenarios
    74, 125, 194); with the estimate where agv2's place says, it stands.
    agv2's error across the path (the leader's offset from it, which every
    slot shares) it still matches (suite scenario 33)."""
    from formation_control.controller import ArcEstimate, path_key
    from formation_control.shape import ShapeSettings

    graph = CommGraph(("agv1", "agv2", "agv3"), (("agv2", "agv1"), ("agv3", "agv2")), "agv1")
    slots = np.array([[0.0, 0.0], [-2.0, -0.25], [-1.0, 0.25]])

    def aisle(p):  # 1.24 m: a column only, and 0.12 m of room beside it before the sight clearance
        p = np.atleast_2d(np.asarray(p, dtype=float))
        return 0.62 - np.abs(p[:, 1])

    kw = dict(graph=graph, slots=slots, frame="path", clearance=aisle, shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    path = np.array([[0.0, 0.0], [40.0, 0.0]])

    def nominal_speed(ahead_m: float, agv2_left_m: float = 0.0) -> tuple[float, FormationController]:
        c = FormationController(_settings("agv3", **kw))
        c.set_path(path, 0.0)
        me = np.array([20.0, 0.0, 0.0])
        agv2 = np.array([20.0 - c.shape.settings.column_spacing_m, agv2_left_m, 0.0])
        s_from_place = 20.0 - float(c.shape.column_x[2])  # agv3 in its column slot
        for t in (1.0, 1.05):
            c.neighbour_odometry(0, agv2, np.zeros(2), t)
            c.neighbour_arc(0, ArcEstimate(s_from_place + ahead_m, 0.0, t - 0.05, path_key(path)))
            ans = c.answer(me, np.zeros(2), t)
        return float(ans.cmd[0]), c

    v_ahead, c = nominal_speed(2.0)
    assert c._ahead_of_refs and c.sigma <= 1.0
    np.testing.assert_allclose(c.error_m, 2.0, atol=0.02)  # its slot at the relayed progress, alone
    assert v_ahead > 0.04, v_ahead  # from rest: the acceleration limit allows 0.05 m/s in a step
    v_same, c = nominal_speed(0.0)
    assert abs(v_same) < 0.02 and c.error_m < 0.02, (v_same, c.error_m)
    slot = c.frame.desired(c._s_leader, c.sigma)[2]
    _, c = nominal_speed(0.0, agv2_left_m=0.08)  # agv2 8 cm left of its slot: agv3's slot too
    np.testing.assert_allclose(c.desired_xy - slot, [0.0, 0.08], atol=0.005)


def test_a_relayed_turn_at_the_goal_stays_within_the_frames_own_turn():
    """A follower that does not hear the leader turns its slots at the goal
    by the turn its references relay (``ArcEstimate.turn_rad``), but never
    past the frame's own turn or the other way round, whoever sent it."""
    from formation_control.controller import ArcEstimate
    from formation_control.shape import ShapeSettings

    kw = dict(slots=np.array([[0.0, 0.0], [-1.5, 0.0], [-3.0, 0.0]]), frame="path", shape=ShapeSettings(),
              extras=LeaderExtras(feedback_gain_per_m=0.0))
    f = FormationController(_settings("agv3", **kw))
    f.set_path(np.array([[0.0, 0.0], [20.0, 0.0]]), 0.0, math.pi / 2)  # the goal's yaw: a quarter turn left
    turn = f.frame.end_turn_rad
    np.testing.assert_allclose(turn, math.pi / 2)
    end = f.frame.length_m
    for relayed, used in ((3.0, turn), (-0.5, 0.0), (0.4, 0.4)):
        f.arc = ArcEstimate(end, 0.0, 1.0, f.path_key, relayed)
        np.testing.assert_allclose(f._end_angle(end), used, err_msg=f"relayed {relayed}")
