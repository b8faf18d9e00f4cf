"""The planner node in a subprocess, driven over real DDS from a test node."""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from agv_common.clearance import planning_grid
from agv_common.grid import GridMap
from agv_ros.conversions import odometry_msg, path_to_array, quaternion_to_yaw, sec_to_time, yaw_to_quaternion
from agv_ros.qos import LATCHED, STATE, STATUS
from formation_planner.maps import load_map, write_nav2_map

from .helpers import spin_until

MODULE = "agv_ros.planner_node"
INFLATION = 0.5
# 20 x 20 m, drawn top row first. A wall with a gap splits the map; the box
# at the top right encloses free cells that no path can reach.
ROWS = [
    "....................",
    "..............######",
    "..............#....#",
    "..............#....#",
    "..............#....#",
    "..............######",
    "....................",
    "....................",
    "....................",
    "....................",
    "######...###########",
    "....................",
    "....................",
    "....................",
    "....................",
    "....................",
    "....................",
    "....................",
    "....................",
    "....................",
]
START = (1.2, 1.7)  # inside cell (1, 1), off its centre: the path starts exactly here
GOAL = (10.5, 17.5)


@pytest.fixture
def test_map(tmp_path):
    return write_nav2_map(GridMap.from_rows(ROWS), tmp_path / "split.yaml")


def _goal_rig(node):
    """Recorders of /diagnostics and /leader_path, a /goal_pose publisher,
    and agv1's odometry at START every 0.1 s (the leader the planner waits for)."""
    diags = Recorder(node, DiagnosticArray, "/diagnostics", STATUS)
    paths = Recorder(node, Path, "/leader_path", LATCHED)
    odom_pub = node.create_publisher(Odometry, "/agv1/odom", STATE)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
    node.create_timer(0.1, lambda: odom_pub.publish(
        odometry_msg(START[0], START[1], 0.0, 0.0, 0.0, sec_to_time(0.0), "agv1/base_link")))
    return diags, paths, goal_pub


def _planner_args(map_yaml, goal=GOAL, planner="astar", inflation=INFLATION):
    return ["--ros-args", "-p", f"map_yaml:={map_yaml}", "-p", f"planner:={planner}",
            "-p", f"inflation_radius:={inflation}", "-p", "smooth:=true", "-p", "use_sim_time:=true",
            "-p", "goal:=[" + ", ".join(str(v) for v in goal) + "]"]


class Recorder:
    """Keeps every message a subscription delivers."""

    def __init__(self, node, msg_type, topic, qos):
        self.msgs = []
        self.sub = node.create_subscription(msg_type, topic, self.msgs.append, qos)


def _goal(x, y, frame="map", q=None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp = sec_to_time(0.0)
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = q if q is not None else yaw_to_quaternion(0.0)
    return msg


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _assert_path_valid(path_msg: Path, grid: GridMap, start_xy, goal_xy) -> np.ndarray:
    assert path_msg.header.frame_id == "map"
    pts = path_to_array(path_msg)
    np.testing.assert_allclose(pts[0], start_xy, atol=1e-9)  # the exact start, not its cell's centre
    np.testing.assert_allclose(pts[-1], goal_xy, atol=1e-9)
    # every point along every segment (5 cm samples) lies in a free cell of the inflated grid
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        n = max(2, int(np.ceil(np.hypot(*(b - a)) / 0.05)) + 1)
        for x, y in np.linspace(a, b, n):
            cx, cy = grid.world_to_cell(x, y)
            assert grid.is_free(cx, cy), f"path point ({x:.3f}, {y:.3f}) is in blocked cell ({cx}, {cy})"
    return pts


def test_latched_map_and_path_bad_goals_keep_last_path(ros_node, node_processes, test_map):
    node, ex = ros_node
    diags = Recorder(node, DiagnosticArray, "/diagnostics", STATUS)
    odom_pub = node.create_publisher(Odometry, "/agv1/odom", STATE)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
    node.create_timer(0.1, lambda: odom_pub.publish(
        odometry_msg(START[0], START[1], 0.0, 0.0, 0.0, sec_to_time(0.0), "agv1/base_link")))
    proc = node_processes(MODULE, *_planner_args(test_map))

    def statuses(level):
        return [s for a in diags.msgs for s in a.status if s.name.startswith("/planner") and s.level == level]

    assert spin_until(ex, lambda: statuses(DiagnosticStatus.OK) or proc.proc.poll() is not None, 20.0), \
        proc.describe()
    ok = _values(statuses(DiagnosticStatus.OK)[0])
    assert ok["planner"] == "astar" and float(ok["length_m"]) > 0, ok

    # late joiners get the latched map and path
    maps = Recorder(node, OccupancyGrid, "/map", LATCHED)
    paths = Recorder(node, Path, "/leader_path", LATCHED)
    assert spin_until(ex, lambda: maps.msgs and paths.msgs, 10.0), proc.describe()
    m = maps.msgs[0]
    assert (m.info.width, m.info.height, m.header.frame_id) == (20, 20, "map")
    loaded = load_map(test_map)
    np.testing.assert_array_equal(np.asarray(m.data, dtype=np.int8).reshape(20, 20), loaded.values)
    inflated = planning_grid(loaded.grid(), INFLATION)
    good = _assert_path_valid(paths.msgs[0], inflated, START, GOAL)
    np.testing.assert_allclose(float(ok["length_m"]), np.sum(np.hypot(*np.diff(good, axis=0).T)), rtol=1e-5)

    nan_q = yaw_to_quaternion(0.0)
    nan_q.w = 2.0
    bad_goals = [
        (_goal(25.0, 5.0), "GOAL_OUTSIDE_MAP", 204),
        (_goal(3.5, 9.5), "GOAL_OCCUPIED", 206),  # a wall cell
        (_goal(17.5, 16.5), "NO_VALID_PATH", 208),  # inside the closed box
        (_goal(math.nan, 5.0), "GOAL_OUTSIDE_MAP", 204),
        (_goal(5.5, 5.5, frame="odom"), "TF_ERROR", 202),
        (_goal(5.5, 5.5, q=nan_q), "UNKNOWN", 200),
    ]
    for msg, name, code in bad_goals:
        before = len(statuses(DiagnosticStatus.ERROR))
        goal_pub.publish(msg)
        assert spin_until(ex, lambda b=before: len(statuses(DiagnosticStatus.ERROR)) > b, 10.0), \
            f"no ERROR for {name}\n{proc.describe()}"
        vals = _values(statuses(DiagnosticStatus.ERROR)[-1])
        assert (vals["error"], vals["error_code"]) == (name, str(code)), vals
        assert vals["planner"] == "astar" and vals["message"], vals
    # no new path was published, and a new late joiner still gets the good one
    paths2 = Recorder(node, Path, "/leader_path", LATCHED)
    assert spin_until(ex, lambda: paths2.msgs, 10.0)
    assert len(paths.msgs) == 1 and len(statuses(DiagnosticStatus.OK)) == 1
    np.testing.assert_allclose(path_to_array(paths2.msgs[0]), good)

    # a good goal_pose re-plans from the latest odometry
    goal_pub.publish(_goal(18.5, 2.5))
    assert spin_until(ex, lambda: len(paths.msgs) == 2, 10.0), proc.describe()
    _assert_path_valid(paths.msgs[1], inflated, START, (18.5, 2.5))
    assert "Traceback" not in proc.output()


def test_path_ends_at_the_exact_goal_with_its_yaw_and_falls_back_to_less_inflation(ros_node, node_processes,
                                                                                     test_map):
    """Off-centre goals are the path's last pose (with the goal's yaw when it
    has one); at inflation 2 m the wall's three-cell gap is closed (its middle
    cell's centre is 1.5 m from the wall), so the
    goal beyond it is planned at a smaller inflation (min_inflation_radius)."""
    node, ex = ros_node
    diags, paths, goal_pub = _goal_rig(node)
    far_goal = (10.3, 17.8, 1.0)  # in cell (10, 17), beyond the wall
    proc = node_processes(MODULE, *_planner_args(test_map, goal=far_goal, inflation=2.0),
                          "-p", "min_inflation_radius:=0.5")

    def ok_values():
        return [_values(s) for a in diags.msgs for s in a.status
                if s.name.startswith("/planner") and s.level == DiagnosticStatus.OK]

    def yaws(msg):
        return np.array([quaternion_to_yaw(p.pose.orientation) for p in msg.poses])

    assert spin_until(ex, lambda: paths.msgs and ok_values() or proc.proc.poll() is not None, 20.0), \
        proc.describe()
    vals = ok_values()[0]
    assert (vals["inflation_m"], vals["preferred_inflation_m"]) == ("1.25", "2"), vals
    raw = load_map(test_map).grid()
    # the start lies within 2 m of the map's edge: the path leaves that zone by the shortest way,
    # so it is checked on the map itself
    pts = _assert_path_valid(paths.msgs[0], raw, START, far_goal[:2])
    np.testing.assert_allclose(yaws(paths.msgs[0])[-1], far_goal[2], atol=1e-9)
    assert "planned with inflation 1.25 m (preferred 2 m failed: NO_VALID_PATH)" in proc.output()

    # a goal_pose with a yaw: the last pose carries it; the others face along the path
    goal_pub.publish(_goal(18.3, 2.6, q=yaw_to_quaternion(-2.0)))
    assert spin_until(ex, lambda: len(paths.msgs) == 2 and len(ok_values()) == 2, 10.0), proc.describe()
    pts = _assert_path_valid(paths.msgs[1], raw, START, (18.3, 2.6))
    y = yaws(paths.msgs[1])
    heads = np.arctan2(*np.diff(pts, axis=0).T[::-1])
    np.testing.assert_allclose(y[-1], -2.0, atol=1e-9)
    np.testing.assert_allclose(y[0], 0.0, atol=1e-9)  # the first pose: the leader's yaw when planned
    np.testing.assert_allclose(y[1:-1], heads[1:], atol=1e-6)
    assert ok_values()[-1]["inflation_m"] == "2"  # the preferred inflation suffices here

    # an identity orientation gives no yaw: the last pose faces along the last segment
    goal_pub.publish(_goal(17.6, 4.4))
    assert spin_until(ex, lambda: len(paths.msgs) == 3 and len(ok_values()) == 3, 10.0), proc.describe()
    pts = _assert_path_valid(paths.msgs[2], raw, START, (17.6, 4.4))
    heads = np.arctan2(*np.diff(pts, axis=0).T[::-1])
    np.testing.assert_allclose(yaws(paths.msgs[2])[1:], np.append(heads, heads[-1])[1:], atol=1e-6)
    assert "Traceback" not in proc.output()


def test_parameter_set_is_validated(ros_node, node_processes, test_map):
    node, ex = ros_node
    proc = node_processes(MODULE, *_planner_args(test_map))
    cli = node.create_client(SetParameters, "/planner/set_parameters")
    assert spin_until(ex, cli.service_is_ready, 20.0), proc.describe()

    def set_param(name, ptype, **value):
        req = SetParameters.Request(parameters=[ParameterMsg(name=name, value=ParameterValue(type=ptype, **value))])
        fut = cli.call_async(req)
        assert spin_until(ex, fut.done, 10.0), proc.describe()
        return fut.result().results[0]

    r = set_param("planner", ParameterType.PARAMETER_STRING, string_value="bogus")
    assert not r.successful and "bogus" in r.reason
    r = set_param("rho", ParameterType.PARAMETER_DOUBLE, double_value=0.01)  # below AcoParams.rho_min
    assert not r.successful and "rho" in r.reason
    r = set_param("goal", ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[1.0])
    assert not r.successful and "goal" in r.reason
    r = set_param("inflation_radius", ParameterType.PARAMETER_DOUBLE, double_value=2.0)
    assert not r.successful  # read-only after start-up
    r = set_param("ants", ParameterType.PARAMETER_INTEGER, integer_value=5)
    assert r.successful, r.reason


@pytest.mark.parametrize("case", ["missing", "bad_key"])
def test_bad_map_refuses_start(node_processes, tmp_path, case):
    if case == "missing":
        path, expect = tmp_path / "nope.yaml", "does not exist"
    else:
        path, expect = tmp_path / "broken.yaml", "'image'"
        path.write_text("resolution: 1.0\norigin: [0, 0, 0]\n")
    proc = node_processes(MODULE, "--ros-args", "-p", f"map_yaml:={path}")
    assert proc.wait(20.0) == 1, proc.describe()
    out = proc.output()
    assert "bad map" in out and expect in out, out
    assert "Traceback" not in out, out


def test_blocked_leader_gets_a_path_round_the_scanned_points(ros_node, node_processes, test_map):
    from geometry_msgs.msg import PoseArray

    from agv_ros.conversions import points_to_pose_array

    node, ex = ros_node
    diags, paths, _ = _goal_rig(node)
    blocked_pub = node.create_publisher(PoseArray, "/agv1/blocked", 10)
    proc = node_processes(MODULE, *_planner_args(test_map))
    assert spin_until(ex, lambda: paths.msgs and blocked_pub.get_subscription_count() > 0, 20.0), proc.describe()
    first = path_to_array(paths.msgs[0])
    mid = first[0] + 0.5 * (first[1] - first[0])  # on the first leg, in the open lower half
    blocked_pub.publish(points_to_pose_array([mid], sec_to_time(0.0)))
    assert spin_until(ex, lambda: len(paths.msgs) >= 2, 10.0), proc.describe()
    grid = planning_grid(load_map(test_map).grid(), INFLATION, [mid])
    assert not grid.is_free(*grid.world_to_cell(*mid))
    pts = _assert_path_valid(paths.msgs[1], grid, START, GOAL)
    assert not np.allclose(pts[:2], first[:2])
    def ok():
        return [_values(s) for a in diags.msgs for s in a.status
                if s.name.startswith("/planner") and s.level == DiagnosticStatus.OK]

    assert spin_until(ex, lambda: len(ok()) >= 2, 10.0), proc.describe()
    assert ok()[-1]["source"] == "blocked" and ok()[-1]["blocked_points"] == "1", ok()[-1]
    assert "Traceback" not in proc.output()


def test_a_plan_over_its_time_budget_gives_timeout_and_no_path(ros_node, node_processes, test_map):
    """max_planning_time: an answer after the budget is Nav2's TIMEOUT (207)
    and publishes no path; with the budget lifted the same goal plans."""
    node, ex = ros_node
    diags, paths, goal_pub = _goal_rig(node)
    # A* on this map takes far more than a microsecond
    proc = node_processes(MODULE, *_planner_args(test_map), "-p", "max_planning_time:=0.000001")

    def statuses(level):
        return [s for a in diags.msgs for s in a.status if s.name.startswith("/planner") and s.level == level]

    assert spin_until(ex, lambda: statuses(DiagnosticStatus.ERROR) or proc.proc.poll() is not None, 20.0), \
        proc.describe()
    vals = _values(statuses(DiagnosticStatus.ERROR)[0])
    assert (vals["error"], vals["error_code"]) == ("TIMEOUT", "207"), vals
    assert not paths.msgs and not statuses(DiagnosticStatus.OK)
    cli = node.create_client(SetParameters, "/planner/set_parameters")
    assert spin_until(ex, cli.service_is_ready, 20.0), proc.describe()
    req = SetParameters.Request(parameters=[ParameterMsg(
        name="max_planning_time", value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=0.0))])
    fut = cli.call_async(req)
    assert spin_until(ex, fut.done, 10.0) and fut.result().results[0].successful, proc.describe()
    goal_pub.publish(_goal(*GOAL))
    assert spin_until(ex, lambda: paths.msgs and statuses(DiagnosticStatus.OK), 20.0), proc.describe()
    ok = _values(statuses(DiagnosticStatus.OK)[0])
    assert ok["timed_out"] == "False" and ok["coarse_factor"] == "1", ok
    assert "Traceback" not in proc.output()


def test_a_restarted_planner_publishes_its_saved_path_again(ros_node, node_processes, test_map, tmp_path):
    """Issue 14 item 2: with ``state_file``, a planner SIGKILLed and started
    again with ``resume`` publishes the last path it published (here one for
    a later ``goal_pose`` with a yaw, not its goal parameter) again: the same
    points, orientations and stamp, without planning (the leader's odometry
    has stopped, so a new plan could not start)."""
    node, ex = ros_node
    paths = Recorder(node, Path, "/leader_path", LATCHED)
    odom_pub = node.create_publisher(Odometry, "/agv1/odom", STATE)
    goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
    timer = node.create_timer(0.1, lambda: odom_pub.publish(
        odometry_msg(START[0], START[1], 0.0, 0.0, 0.0, sec_to_time(0.0), "agv1/base_link")))
    state = tmp_path / "planner.plan.json"
    args = [*_planner_args(test_map), "-p", f"state_file:={state}"]
    first = node_processes(MODULE, *args)
    assert spin_until(ex, lambda: len(paths.msgs) == 1, 20.0), first.describe()
    goal_pub.publish(_goal(18.5, 2.5, q=yaw_to_quaternion(0.5)))
    assert spin_until(ex, lambda: len(paths.msgs) == 2, 20.0), first.describe()
    node.destroy_timer(timer)
    first.kill()
    assert first.wait(5.0) == -9

    again = node_processes(MODULE, *args, "-p", "resume:=true")
    assert spin_until(ex, lambda: len(paths.msgs) == 3, 20.0), again.describe()
    old, new = paths.msgs[1], paths.msgs[2]
    np.testing.assert_array_equal(path_to_array(new), path_to_array(old))
    assert [p.pose.orientation for p in new.poses] == [p.pose.orientation for p in old.poses]
    assert new.header.stamp == old.header.stamp
    assert quaternion_to_yaw(new.poses[-1].pose.orientation) == pytest.approx(0.5, abs=1e-9)

    # (its /diagnostics report is published at once, before the test's subscription may be matched: the log)
    assert spin_until(ex, lambda: "published again from" in again.output(), 10.0), again.describe()
    log = again.output()
    assert f"to [18.5, 2.5, 0.5] published again from {state}" in log and "goal_pose)" in log, log
    assert "Traceback" not in log
