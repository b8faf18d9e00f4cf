"""Bad input: the nodes refuse bad files and parameters at start-up (exit 1, a
clear logged reason, no traceback), and drop, log and count bad messages at
run time while the AGVs hold or brake (never jump). The table of every case
is ``msgs_doc/faults.md``; cases already tested elsewhere are referenced
there, not repeated here.
"""

from __future__ import annotations

import copy
import math
import os
import pathlib
import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Twist
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter

from agv_common.grid import GridMap
from agv_common.limits import AgvLimits
from agv_ros.conversions import (
    array_to_path,
    odometry_msg,
    odometry_to_arrays,
    path_to_array,
    sec_to_time,
    twist_msg,
    twist_to_array,
    yaw_to_quaternion,
)
from agv_ros.formation_node import FormationNode, FormationNodeError
from agv_ros.planner_node import PlannerNode
from agv_ros.qos import LATCHED, STATE, STATUS
from agv_ros.sim_node import SimNode
from agv_sim.collisions import collision_map_for
from formation_planner.maps import write_nav2_map

from .helpers import spin_until

ROWS = [
    "..........",
    "..........",
    "...####...",
    "...#..#...",
    "...####...",  # a closed box: (4.5, 6.5)..(5.5, 6.5) is a walled-off pocket
    "..........",
    "......#...",
    "......#...",
    "..........",
    "..........",
]  # 10 x 10 m, 1 m cells, row 0 printed first (top)


@pytest.fixture
def small_map(tmp_path):
    return write_nav2_map(GridMap.from_rows(ROWS), tmp_path / "small.yaml")


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        out += ["-p", f"{k}:={v}"]
    return out


def _values(status: DiagnosticStatus) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


class _Diags:
    def __init__(self, node, prefix: str) -> None:
        self.msgs: list[DiagnosticStatus] = []
        self.prefix = prefix
        node.create_subscription(DiagnosticArray, "/diagnostics", self._cb, STATUS)

    def _cb(self, arr: DiagnosticArray) -> None:
        self.msgs += [s for s in arr.status if s.name.startswith(self.prefix)]

    def level(self, level: int) -> list[DiagnosticStatus]:
        return [s for s in self.msgs if s.level == level]


# --------------------------------------------------------------- start-up
def _map_cases(tmp_path):
    """(label, path, words the refusal must contain) for each bad map file."""
    pgm = pathlib_write(tmp_path)
    good = {"image": pgm.name, "resolution": "1.0", "origin": "[0.0, 0.0, 0.0]", "negate": "0",
            "occupied_thresh": "0.65", "free_thresh": "0.196"}
    cases = []

    def case(label, words, drop=(), **over):
        d = {k: v for k, v in {**good, **over}.items() if k not in drop}
        p = tmp_path / f"{label}.yaml"
        p.write_text("".join(f"{k}: {v}\n" for k, v in d.items()))
        cases.append((label, p, words))

    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh"):
        case(f"no_{key}", f"'{key}'", drop=(key,))
    case("origin_2", "'origin'", origin="[0.0, 0.0]")
    case("origin_nan", "'origin'", origin="[.nan, 0.0, 0.0]")
    case("image_missing", "'image'", image="nope.pgm")
    (tmp_path / "adir.pgm").mkdir()
    case("image_unreadable", "'image'", image="adir.pgm")  # a directory: cannot be read (we run as root)
    (tmp_path / "junk.pgm").write_bytes(b"P5\n10 10\n255\n\x00")
    case("image_corrupt", "'image'", image="junk.pgm")
    case("free_ge_occ", "'free_thresh'", free_thresh="0.7")
    case("occ_gt_1", "'occupied_thresh'", occupied_thresh="1.5")
    case("res_zero", "'resolution'", resolution="0")
    case("res_negative", "'resolution'", resolution="-1.0")
    mai = tmp_path / "wrong_dims.map"
    mai.write_text("type octile\nheight 3\nwidth 2\nmap\n..\n..\n")
    cases.append(("movingai_dims", mai, "height 3"))
    return cases


def pathlib_write(tmp_path):
    pgm = tmp_path / "m.pgm"
    pgm.write_bytes(b"P5\n2 2\n255\n" + bytes([254, 0, 254, 254]))
    return pgm


def _assert_refused(proc, words: str) -> None:
    # about 30 processes start at once on 2 cores, and in a fresh clone each
    # also compiles the project's modules on first import: the first wait
    # covers all their start-ups (it took over 60 s once in a fresh clone)
    try:
        rc = proc.wait(150.0)
    except subprocess.TimeoutExpired:
        pytest.fail(f"still running after 150 s (the machine's load, or a hang): {proc.describe()}")
    out = proc.output()
    assert rc == 1, proc.describe()
    assert "refusing to start" in out and words in out, proc.describe()
    assert "Traceback" not in out, proc.describe()


def test_bad_map_files_and_parameters_refuse_start(node_processes, tmp_path):
    """Case 1 (every bad map file, planner and simulator) and case 6 at start-up.
    All processes start at once and are awaited together (one start-up cost)."""
    jobs = []
    sim_labels = {"no_image", "origin_nan", "image_unreadable", "free_ge_occ", "res_zero", "movingai_dims"}
    for label, path, words in _map_cases(tmp_path):
        jobs.append((node_processes("agv_ros.planner_node", *_ros_args({"map_yaml": path})), words))
        if label in sim_labels:
            jobs.append((node_processes("agv_ros.sim_node", *_ros_args(
                {"map_yaml": path, "agents": "[a0]", "start_poses": "[0.5, 0.5, 0.0]"})), words))
    # case 6: invalid parameters
    fparams = {"role": "follower", "agents": "[agv1, agv2]", "leader": "agv1", "slots": "[0.0, 0.0, -1.0, 0.0]"}
    bad_params = [
        ("agv_ros.planner_node", {"ants": -3}, "ants"),
        ("agv_ros.planner_node", {"rho": 1.5}, "rho"),
        ("agv_ros.planner_node", {"rho": 0.0}, "rho"),
        ("agv_ros.planner_node", {"planner": "bogus"}, "bogus"),
        ("agv_ros.formation_node",
         {**fparams, "edges": "['agv2<-agv1']", "epsilon": 1.5}, "epsilon"),  # unstable on in-degree 1
        ("agv_ros.formation_node", {**fparams, "edges": "['agv2<-agv9']"}, "agv9"),
        ("agv_ros.formation_node", {**fparams, "edges": "['agv1<-agv2']"}, "spanning tree"),
        ("agv_ros.sim_node", {"agents": "[a0]", "start_poses": "[0.5, 0.5, 0.0]", "map_yaml": "none",
                              "dead_after_steps": 0}, "dead_after_steps"),
        ("agv_ros.sim_node", {"agents": "[a0, a0]", "start_poses": "[0.5, 0.5, 0.0, 3.5, 0.5, 0.0]",
                              "map_yaml": "none"}, "duplicate"),
    ]
    for module, params, words in bad_params:
        ns = ["-r", "__ns:=/agv2"] if module.endswith("formation_node") else []
        jobs.append((node_processes(module, *_ros_args(params), *ns), words))
    for proc, words in jobs:
        _assert_refused(proc, words)
    assert len(jobs) >= 30


def test_parameter_sets_are_refused_with_reason(ros_context):
    """Case 6 at run time: a bad parameter set returns SetParametersResult with the reason."""
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter("agents", value=["a0"]), Parameter("start_poses", value=[0.5, 0.5, 0.0]),
        Parameter("map_yaml", value="none")])
    fn = FormationNode(namespace="/agv2", context=ros_context, own_deadline_timer=False, parameter_overrides=[
        Parameter(k, value=v) for k, v in {"role": "follower", "agents": ["agv1", "agv2"], "edges": ["agv2<-agv1"],
                                            "slots": [0.0, 0.0, -1.0, 0.0], "leader": "agv1"}.items()])
    try:
        cases = [
            (sim, Parameter("lockstep_timeout", value=-1.0), "lockstep_timeout"),
            (sim, Parameter("real_time_factor", value=math.inf), "real_time_factor"),
            (sim, Parameter("dead_after_steps", value=0), "dead_after_steps"),
            (sim, Parameter("dt", value=0.1), "read-only"),
            (fn, Parameter("epsilon", value=5.0), "read-only"),  # gain fixed at start: no unstable switch
            (fn, Parameter("edges", value=["agv2<-agv9"]), "read-only"),
            (fn, Parameter("neighbour_wait_s", value=-0.5), "neighbour_wait_s"),
            (fn, Parameter("marker_period", value=math.nan), "marker_period"),
        ]
        for node, p, words in cases:
            [r] = node.set_parameters([p])
            assert not r.successful and words in r.reason, (p.name, r.reason)
        assert sim.lockstep_timeout == 0.5 and fn.neighbour_wait_s == 0.05  # unchanged
        [r] = sim.set_parameters([Parameter("lockstep_timeout", value=0.7)])
        assert r.successful and sim.lockstep_timeout == 0.7
    finally:
        fn.destroy_node()
        sim.destroy_node()


def test_formation_node_refuses_bad_graph_and_gain_in_process(ros_context):
    base = {"role": "follower", "agents": ["agv1", "agv2", "agv3"], "slots": [0.0, 0.0, -1.0, 0.0, -2.0, 0.0],
            "leader": "agv1"}
    for extra, words in [
        ({"edges": ["agv2<-agv1", "agv3<-agv1", "agv3<-agv2"], "epsilon": 0.6}, "epsilon"),  # in-degree 2
        ({"edges": ["agv2<-agv1", "agv3<-ghost"]}, "ghost"),
        ({"edges": ["agv2<-agv1", "agv2<-agv3"]}, "agv3"),  # agv3 hears nobody: no spanning tree
        ({"edges": ["agv2 agv1"]}, "receiver<-sender"),
    ]:
        with pytest.raises(FormationNodeError, match=words):
            FormationNode(namespace="/agv2", context=ros_context, own_deadline_timer=False,
                          parameter_overrides=[Parameter(k, value=v) for k, v in {**base, **extra}.items()])


# --------------------------------------------------------------- goals and starts
def _goal(x, y, frame="map", q=None) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y = float(x), float(y)
    msg.pose.orientation = q if q is not None else yaw_to_quaternion(0.0)
    return msg


def test_bad_goals_and_starts_publish_no_path_and_say_why(ros_context, ros_node, small_map):
    """Cases 2 and 3 not covered by test_planner_node: infinite goal coordinates,
    a leader start inside an obstacle (205) or off the map (203); the last good
    path stays latched, /diagnostics names the error."""
    node, ex = ros_node
    planner = PlannerNode(context=ros_context, parameter_overrides=[
        Parameter("map_yaml", value=str(small_map)), Parameter("planner", value="astar")])
    ex.add_node(planner)
    try:
        diags = _Diags(node, "/planner")
        paths: list[Path] = []
        node.create_subscription(Path, "/leader_path", paths.append, LATCHED)
        odom_pub = node.create_publisher(Odometry, "/agv1/odom", STATE)
        goal_pub = node.create_publisher(PoseStamped, "/goal_pose", 10)
        assert spin_until(ex, lambda: odom_pub.get_subscription_count() > 0
                          and goal_pub.get_subscription_count() > 0, 10.0)

        def odom_at(x, y):
            odom_pub.publish(odometry_msg(x, y, 0.0, 0.0, 0.0, sec_to_time(0.0), "agv1/base_link"))
            assert spin_until(ex, lambda: planner._odom is not None and planner._odom[:2] == (x, y), 5.0)

        odom_at(0.5, 0.5)
        goal_pub.publish(_goal(9.5, 9.5))
        assert spin_until(ex, lambda: len(paths) == 1 and diags.level(DiagnosticStatus.OK), 10.0)
        good = path_to_array(paths[0])

        nonunit = yaw_to_quaternion(0.3)
        nonunit.z *= 3.0
        cases = [  # (leader start, goal message, expected error name, code)
            ((0.5, 0.5), _goal(math.inf, 2.0), "GOAL_OUTSIDE_MAP", 204),
            ((0.5, 0.5), _goal(2.0, -math.inf), "GOAL_OUTSIDE_MAP", 204),
            ((0.5, 0.5), _goal(-3.0, 2.0), "GOAL_OUTSIDE_MAP", 204),
            ((0.5, 0.5), _goal(3.5, 6.5), "GOAL_OCCUPIED", 206),
            ((0.5, 0.5), _goal(4.5, 6.5), "NO_VALID_PATH", 208),
            ((0.5, 0.5), _goal(2.0, 2.0, frame="base_link"), "TF_ERROR", 202),
            ((0.5, 0.5), _goal(2.0, 2.0, q=nonunit), "UNKNOWN", 200),
            ((6.5, 2.5), _goal(9.5, 9.5), "START_OCCUPIED", 205),
            ((12.0, 3.0), _goal(9.5, 9.5), "START_OUTSIDE_MAP", 203),
            ((-0.01, 3.0), _goal(9.5, 9.5), "START_OUTSIDE_MAP", 203),
        ]
        for start, goal, name, code in cases:
            odom_at(*start)
            before = len(diags.level(DiagnosticStatus.ERROR))
            goal_pub.publish(goal)
            assert spin_until(ex, lambda b=before: len(diags.level(DiagnosticStatus.ERROR)) > b, 10.0), name
            v = _values(diags.level(DiagnosticStatus.ERROR)[-1])
            assert (v["error"], v["error_code"]) == (name, str(code)), v
            assert v["message"]
        # nothing new was published; a late joiner still gets the good path
        late: list[Path] = []
        node.create_subscription(Path, "/leader_path", late.append, LATCHED)
        assert spin_until(ex, lambda: late, 5.0)
        assert len(paths) == 1 and planner.plans_published == 1
        np.testing.assert_allclose(path_to_array(late[0]), good)
    finally:
        ex.remove_node(planner)
        planner.close()
        planner.destroy_node()


# --------------------------------------------------------------- messages
def _lockstep_sim(ros_context, ros_node, map_yaml, start, **extra):
    """An in-process simulator for one AGV 'a0' and the test's odom/cmd endpoints."""
    node, ex = ros_node
    params = {"agents": ["a0"], "start_poses": list(start), "map_yaml": str(map_yaml), "dt": 0.05,
              "lockstep_timeout": 5.0, "wait_for_agents": 10.0, "diagnostics_period": 0.5, **extra}
    sim = SimNode(context=ros_context, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    ex.add_node(sim)
    odoms: list[tuple[np.ndarray, np.ndarray, float]] = []
    node.create_subscription(Odometry, "/a0/odom", lambda m: odoms.append(odometry_to_arrays(m)), STATE)
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)
    assert spin_until(ex, lambda: len(odoms) >= 1, 15.0)
    return sim, ex, odoms, pub


def _send(ex, odoms, pub, msg: Twist) -> None:
    n = len(odoms)
    pub.publish(msg)
    assert spin_until(ex, lambda: len(odoms) > n, 5.0)


def _raw_twist(f) -> Twist:
    m = Twist()
    m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y, m.angular.z = (float(v) for v in f)
    return m


LIM = AgvLimits()  # the simulator's default limits
DT = 0.05


def _check_odom_step(prev, cur, cmap) -> None:
    (p0, v0, t0), (p1, v1, t1) = prev, cur
    assert math.isclose(t1 - t0, DT, abs_tol=1e-6)
    assert LIM.min_v_mps - 1e-12 <= v1[0] <= LIM.max_v_mps + 1e-12 and abs(v1[1]) <= LIM.max_omega_radps + 1e-12
    stopped_now = v1[0] == 0.0 and v1[1] == 0.0 and np.allclose(p1, p0)
    if not stopped_now:  # a collision stops on the spot; otherwise accelerations are limited
        assert abs(v1[0] - v0[0]) <= LIM.max_accel_mps2 * DT + 1e-9
        assert abs(v1[1] - v0[1]) <= LIM.max_alpha_radps2 * DT + 1e-9
    assert np.hypot(*(p1[:2] - p0[:2])) <= LIM.max_speed_mps * DT + 1e-9  # never a jump
    wall, edge = cmap.check(p1[None, :2])
    assert not wall.any() and not edge.any(), p1


_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([0.0, 1e300, -1e300, math.inf, -math.inf, math.nan, 1.0, -1.0, 0.5, 2.0]),
                 st.floats(-2.0, 2.0))


def test_fuzzed_twists_through_the_sim_node(ros_context, ros_node, small_map):
    """Case 4 (NaN/Inf Twist to the simulator) and case 5 (commands beyond the
    limits) through the real simulator node, lock-step: >= 300 Twists,
    random and extreme; the odometry never exceeds the limits, never jumps,
    never overlaps a wall; refused Twists are counted on /diagnostics."""
    node, _ = ros_node
    diags = _Diags(node, "agv_sim")
    sim, ex, odoms, pub = _lockstep_sim(ros_context, ros_node, small_map, (2.0, 5.0, 0.0))
    cmap = collision_map_for(GridMap.from_rows(ROWS), 0.3)
    fed = {"n": 0, "refused": 0}

    @settings(max_examples=40, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
    @given(seq=st.lists(st.tuples(_num, _num, _num, _num, _num, _num), min_size=6, max_size=10))
    def run(seq):
        for f in seq:
            prev = odoms[-1]
            _send(ex, odoms, pub, _raw_twist(f))
            fed["n"] += 1
            fed["refused"] += not all(math.isfinite(v) for v in f)
            _check_odom_step(prev, odoms[-1], cmap)

    try:
        run()
        # hypothesis may stop short of 300 Twists (40 examples of 6-10): top up with
        # extreme values from a seeded generator, the same checks every step
        rng = np.random.default_rng(7)
        extremes = np.array([0.0, 1e300, -1e300, math.inf, -math.inf, math.nan, 1.0, -1.0, 0.5, 2.0])
        while fed["n"] < 300:
            f = rng.choice(extremes, size=6)
            prev = odoms[-1]
            _send(ex, odoms, pub, _raw_twist(f))
            fed["n"] += 1
            fed["refused"] += not all(math.isfinite(v) for v in f)
            _check_odom_step(prev, odoms[-1], cmap)
        # hand-picked: full speed into the box wall (x = 3) must stop short of it
        for _ in range(80):
            prev = odoms[-1]
            _send(ex, odoms, pub, twist_msg(1e300, 0.0))
            _check_odom_step(prev, odoms[-1], cmap)
        assert fed["n"] >= 300 and fed["refused"] >= 30, fed
        assert sim.n_invalid_cmds == fed["refused"]
        assert spin_until(ex, lambda: any(_values(s).get("invalid_cmds") == str(fed["refused"])
                                          for s in diags.msgs if s.name == "agv_sim"), 5.0) or \
            _sim_diag_after(ex, odoms, pub, diags, fed["refused"])
    finally:
        ex.remove_node(sim)
        sim.destroy_node()


def _sim_diag_after(ex, odoms, pub, diags, refused) -> bool:
    """Step until the periodic report (every 0.5 s of sim time) carries the count."""
    for _ in range(12):
        _send(ex, odoms, pub, twist_msg(0.0, 0.0))
    return any(_values(s).get("invalid_cmds") == str(refused) for s in diags.msgs if s.name == "agv_sim")


def test_inf_twist_brakes_and_is_counted(ros_context, ros_node):
    node, _ = ros_node
    sim, ex, odoms, pub = _lockstep_sim(ros_context, ros_node, "none", (0.0, 0.0, 0.0))
    try:
        for _ in range(20):
            _send(ex, odoms, pub, twist_msg(0.8, 0.0))
        v0 = odoms[-1][1][0]
        assert v0 > 0.7
        for k, bad in enumerate([(math.inf, 0, 0, 0, 0, 0), (0.5, 0, 0, 0, 0, -math.inf),
                                 (0.5, math.nan, 0, 0, 0, 0)]):
            x0 = odoms[-1][0][0]
            _send(ex, odoms, pub, _raw_twist(bad))
            pose, vel, _ = odoms[-1]
            np.testing.assert_allclose(vel[0], v0 - (k + 1) * LIM.max_accel_mps2 * DT, atol=1e-9)  # brakes
            assert 0.0 < pose[0] - x0 <= LIM.max_v_mps * DT  # no jump
        assert sim.n_invalid_cmds == 3
    finally:
        ex.remove_node(sim)
        sim.destroy_node()


def _wait_more(ex, items: list) -> None:
    n = len(items)
    assert spin_until(ex, lambda: len(items) > n, 5.0)


def _formation(ctx, ns, role, **extra):
    params = {"role": role, "agents": ["agv1", "agv2"], "edges": ["agv2<-agv1"], "slots": [0.0, 0.0, -1.0, 0.0],
              "leader": "agv1", "neighbour_wait_s": 0.05, "diagnostics_period": 0.05, **extra}
    return FormationNode(namespace=ns, context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                                          for k, v in params.items()])


def _odom(x, y, t, v=0.0, agv="agv2", frame="map", yaw=0.0):
    m = odometry_msg(x, y, yaw, v, 0.0, sec_to_time(t), f"{agv}/base_link")
    m.header.frame_id = frame
    return m


def test_follower_drops_inf_and_misframed_neighbour_odometry(ros_context, ros_node):
    """Case 4, follower side (NaN is in test_formation_node): an Inf or wrongly
    framed neighbour odometry is dropped and counted (/diagnostics
    'bad_odometry'); the follower answers zero (holds) and resumes on the
    next good message."""
    node, ex = ros_node
    fn = _formation(ros_context, "/agv2", "follower")
    ex.add_node(fn)
    diags = _Diags(node, "formation: agv2")
    cmds: list[np.ndarray] = []
    node.create_subscription(Twist, "/agv2/cmd_vel", lambda m: cmds.append(twist_to_array(m)), STATE)
    pubs = {a: node.create_publisher(Odometry, f"/{a}/odom", STATE) for a in ("agv1", "agv2")}
    try:
        assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pubs.values())
                          and fn._cmd_pub.get_subscription_count(), 10.0)
        t = 0.0
        bads = [_odom(math.inf, 5.0, 0, agv="agv1"), _odom(5.0, 5.0, 0, agv="agv1", frame="odom"),
                _odom(5.0, 5.0, 0, v=-math.inf, agv="agv1")]
        for k, bad in enumerate(bads):
            t += DT
            pubs["agv1"].publish(_odom(5.0, 5.0, t, agv="agv1"))
            pubs["agv2"].publish(_odom(2.0, 5.0, t))
            _wait_more(ex, cmds)
            assert cmds[-1][0] > 0.0  # drives toward its slot
            t += DT
            bad.header.stamp = sec_to_time(t)
            pubs["agv1"].publish(bad)
            pubs["agv2"].publish(_odom(2.0, 5.0, t, v=cmds[-1][0]))
            _wait_more(ex, cmds)
            np.testing.assert_array_equal(cmds[-1], [0.0, 0.0])
            assert fn.n_bad_odom == k + 1 and "invalid odometry from ['agv1']" in fn.hold_reason
        assert spin_until(ex, lambda: any(_values(s).get("bad_odometry") == "3" for s in diags.msgs), 5.0)
        assert any(s.level == DiagnosticStatus.WARN and "invalid odometry" in s.message for s in diags.msgs)
    finally:
        ex.remove_node(fn)
        fn.destroy_node()


def test_leader_drops_empty_misframed_and_inf_paths_keeps_last_good(ros_context, ros_node):
    """Case 4, leader side: an empty path, a path in frame 'odom' and an Inf
    path are dropped and counted (/diagnostics 'bad_paths'); the leader keeps
    tracking the last good path (no jump in its command)."""
    node, ex = ros_node
    path_pub = node.create_publisher(Path, "/leader_path", LATCHED)
    fn = _formation(ros_context, "/agv1", "leader")
    ex.add_node(fn)
    diags = _Diags(node, "formation: agv1")
    cmds: list[np.ndarray] = []
    node.create_subscription(Twist, "/agv1/cmd_vel", lambda m: cmds.append(twist_to_array(m)), STATE)
    odom_pub = node.create_publisher(Odometry, "/agv1/odom", STATE)
    try:
        assert spin_until(ex, lambda: odom_pub.get_subscription_count() and path_pub.get_subscription_count()
                          and fn._cmd_pub.get_subscription_count(), 10.0)
        good = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
        path_pub.publish(array_to_path(good, sec_to_time(0.0)))
        assert spin_until(ex, lambda: fn.path is not None, 5.0)
        t, x, v = 0.0, 0.0, 0.0
        empty = Path()
        empty.header.frame_id = "map"
        bads = [empty, array_to_path(good, sec_to_time(0.0), frame_id="odom"),
                array_to_path([[0.0, 0.0], [math.inf, 0.0]], sec_to_time(0.0))]
        for k in range(len(bads) + 1):
            for _ in range(5):
                t += DT
                odom_pub.publish(_odom(x, 0.0, t, v=v, agv="agv1"))
                _wait_more(ex, cmds)
                prev_v, v = v, float(cmds[-1][0])
                x += v * DT
                assert v > 0.0 and abs(v - prev_v) <= LIM.max_accel_mps2 * DT + 1e-9  # smooth, no jump
            if k < len(bads):
                path_pub.publish(bads[k])
                assert spin_until(ex, lambda k=k: fn.n_bad_path == k + 1, 5.0)
                np.testing.assert_allclose(fn.path, good)  # the last good one is kept
        assert spin_until(ex, lambda: any(_values(s).get("bad_paths") == "3" for s in diags.msgs), 5.0)
        assert fn.hold_reason == ""
    finally:
        ex.remove_node(fn)
        fn.destroy_node()


# --------------------------------------------------------------- fleet files
def _children() -> set[int]:
    me = str(os.getpid())
    kids = set()
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    if f.read().rsplit(") ", 1)[1].split()[1] == me:
                        kids.add(int(d))
            except (FileNotFoundError, IndexError):
                pass
    return kids


def test_up_refuses_bad_fleet_files_before_starting_anything(tmp_path, capsys):
    """Case 7 through ``agv-fleet up`` (parse_fleet's full table is in
    tests/test_fleet.py; a start inside a wall is in tests/ros/test_bringup.py):
    exit 2, the key at fault named, no process started, no log dir made."""
    import yaml

    from agv_fleet import bringup

    # the example's map is a shipped name, so the copy may live anywhere
    example = yaml.safe_load((pathlib.Path(__file__).resolve().parents[2] / "agv_fleet" / "fleets"
                              / "example.yaml").read_text())
    cases = [
        (lambda d: d.update(colour="red"), "colour: unknown key"),
        (lambda d: d["agvs"][1].update(speed=1.0), "agvs[1].speed: unknown key"),
        (lambda d: d["sim"].update(max_speed=2.0), "sim.max_speed: unknown key"),
        (lambda d: d["agvs"][2].update(name="agv2"), "agvs[2].name: duplicate AGV name"),
        (lambda d: d["agvs"][1].update(start=[15.5, 43.5, 0.0]), "agvs[1].start"),
    ]
    before = _children()
    for k, (mutate, words) in enumerate(cases):
        doc = copy.deepcopy(example)
        mutate(doc)
        f = tmp_path / f"bad{k}.yaml"
        f.write_text(yaml.safe_dump(doc))
        logs = tmp_path / f"logs{k}"
        rc = bringup.main(["up", str(f), "--log-dir", str(logs)])
        err = capsys.readouterr().err
        assert rc == 2 and words in err and "invalid fleet" in err, (words, err)
        assert "started" not in err and not logs.exists()
        assert _children() <= before  # nothing was started
