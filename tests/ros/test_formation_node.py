"""The formation node in-process (private context), fed fake odometry and a
fake latched path by a test node; one answer per lock-step odometry."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter

from agv_ros.conversions import array_to_path, odometry_msg, sec_to_time, twist_to_array
from agv_ros.formation_node import FormationNode
from agv_ros.qos import LATCHED, STATE

from .helpers import spin_until


def _node(ctx, ns, role, **extra):
    params = {"role": role, "agents": ["agv1", "agv2"], "edges": ["agv2<-agv1"], "slots": [0.0, 0.0, -1.0, 0.0],
              "leader": "agv1", "neighbour_wait_s": 0.05, **extra}
    return FormationNode(namespace=ns, context=ctx,
                         parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def _odom(x, y, yaw, t, v=0.0, agv="agv2"):
    return odometry_msg(x, y, yaw, v, 0.0, sec_to_time(t), f"{agv}/base_link")


def _setup(ros_context, ros_node, ns, role, **extra):
    node, ex = ros_node
    fn = _node(ros_context, ns, role, **extra)
    ex.add_node(fn)
    cmds: list[np.ndarray] = []
    node.create_subscription(Twist, f"{ns}/cmd_vel", lambda m: cmds.append(twist_to_array(m)), STATE)
    pubs = {a: node.create_publisher(Odometry, f"/{a}/odom", STATE) for a in ("agv1", "agv2")}
    assert spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()) or role == "leader"
                      and pubs["agv1"].get_subscription_count() > 0, 10.0)
    assert spin_until(ex, lambda: fn._cmd_pub.get_subscription_count() > 0, 10.0)
    return fn, ex, cmds, pubs


def test_follower_commands_toward_its_slot_and_holds_on_nan(ros_context, ros_node):
    fn, ex, cmds, pubs = _setup(ros_context, ros_node, "/agv2", "follower")
    try:
        # slot is 1 m behind the leader at (5, 5): (4, 5); the follower is at (2, 5) facing +x
        pubs["agv1"].publish(_odom(5.0, 5.0, 0.0, 0.05, agv="agv1"))
        pubs["agv2"].publish(_odom(2.0, 5.0, 0.0, 0.05))
        assert spin_until(ex, lambda: len(cmds) >= 1, 5.0)
        assert cmds[0][0] > 0.0 and abs(cmds[0][1]) < 1e-9
        # slot to the left of a follower facing +x: it turns left (omega > 0)
        pubs["agv1"].publish(_odom(5.0, 5.0, 0.0, 0.10, agv="agv1"))
        pubs["agv2"].publish(_odom(4.0, 3.0, 0.0, 0.10))
        assert spin_until(ex, lambda: len(cmds) >= 2, 5.0)
        assert cmds[1][1] > 0.0
        # a NaN neighbour odometry is dropped, counted, and the follower holds
        bad = _odom(float("nan"), 5.0, 0.0, 0.15, agv="agv1")
        pubs["agv1"].publish(bad)
        pubs["agv2"].publish(_odom(2.0, 5.0, 0.0, 0.15))
        assert spin_until(ex, lambda: len(cmds) >= 3, 5.0)
        np.testing.assert_array_equal(cmds[2], [0.0, 0.0])
        assert fn.n_bad_odom == 1 and "invalid odometry" in fn.hold_reason
        # stale neighbour data (older than odom_timeout_s = 0.5 s of sim time) -> hold
        pubs["agv1"].publish(_odom(5.0, 5.0, 0.0, 0.15, agv="agv1"))
        assert spin_until(ex, lambda: not fn.nb_bad.any(), 5.0)
        pubs["agv2"].publish(_odom(2.0, 5.0, 0.0, 1.0))
        assert spin_until(ex, lambda: len(cmds) >= 4, 5.0)
        np.testing.assert_array_equal(cmds[3], [0.0, 0.0])
        assert "stale" in fn.hold_reason
        # exactly one answer per own odometry
        assert not spin_until(ex, lambda: len(cmds) > 4, 0.3)
    finally:
        ex.remove_node(fn)
        fn.destroy_node()


def test_leader_follows_latched_path_and_stops_at_goal(ros_context, ros_node):
    node, _ = ros_node
    path_pub = node.create_publisher(Path, "/leader_path", LATCHED)
    bad = array_to_path([[0.0, 0.0], [float("nan"), 0.0]], sec_to_time(0.0))
    path_pub.publish(bad)
    fn, ex, cmds, pubs = _setup(ros_context, ros_node, "/agv1", "leader")
    try:
        assert spin_until(ex, lambda: fn.n_bad_path == 1, 5.0)
        pubs["agv1"].publish(_odom(0.0, 0.0, 0.0, 0.05, agv="agv1"))
        assert spin_until(ex, lambda: len(cmds) >= 1, 5.0)
        np.testing.assert_array_equal(cmds[0], [0.0, 0.0])  # no valid path: holds
        path_pub.publish(array_to_path([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]], sec_to_time(0.0)))
        assert spin_until(ex, lambda: fn.path is not None, 5.0)
        pubs["agv1"].publish(_odom(0.0, 0.0, 0.0, 0.10, agv="agv1"))
        assert spin_until(ex, lambda: len(cmds) >= 2, 5.0)
        assert cmds[1][0] > 0.0 and abs(cmds[1][1]) < 1e-9  # drives along +x
        pubs["agv1"].publish(_odom(9.9, 0.0, 0.0, 0.15, agv="agv1"))
        assert spin_until(ex, lambda: len(cmds) >= 3, 5.0)
        np.testing.assert_array_equal(cmds[2], [0.0, 0.0])
        assert fn.arrived
    finally:
        ex.remove_node(fn)
        fn.destroy_node()


def test_a_leader_without_a_path_leaves_step_0_unanswered_until_its_path_comes(ros_context, ros_node):
    """Lock-step start: a simulator holding time for the paths starts the
    clock once every AGV answered step 0; the leader answers it only with its
    path, so its path coming late costs no sim time. A later step is answered
    with or without a path (it holds)."""
    node, _ = ros_node
    fn, ex, cmds, pubs = _setup(ros_context, ros_node, "/agv1", "leader")
    path_pub = node.create_publisher(Path, "/leader_path", LATCHED)
    try:
        pubs["agv1"].publish(_odom(0.0, 0.0, 0.0, 0.0, agv="agv1"))
        assert spin_until(ex, lambda: fn.pending, 5.0)
        assert not spin_until(ex, lambda: len(cmds) > 0, 0.5)  # 10 x neighbour_wait_s: still no answer
        path_pub.publish(array_to_path([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]], sec_to_time(0.0)))
        assert spin_until(ex, lambda: len(cmds) >= 1, 5.0)  # step 0 answered as the path came in
        assert cmds[0][0] > 0.0 and not fn.pending
    finally:
        ex.remove_node(fn)
        fn.destroy_node()
    fn, ex, cmds, pubs = _setup(ros_context, ros_node, "/agv1", "leader", path_topic="/no_path_here")
    try:
        pubs["agv1"].publish(_odom(0.0, 0.0, 0.0, 0.05, agv="agv1"))
        assert spin_until(ex, lambda: len(cmds) >= 1, 5.0)
        np.testing.assert_array_equal(cmds[0], [0.0, 0.0])
    finally:
        ex.remove_node(fn)
        fn.destroy_node()


def test_bad_graph_refuses_to_start(ros_context):
    import pytest

    from agv_ros.formation_node import FormationNodeError

    with pytest.raises(FormationNodeError, match="spanning tree|cut off"):
        _node(ros_context, "/agv2", "follower", edges=["agv1<-agv2"])


@pytest.mark.parametrize("services", ["on", "off"])
def test_many_nodes_in_one_process_answer_each_step(ros_node, node_processes, tmp_path, services):
    """`formation_node --spec-file`: several AGVs' nodes hosted by one process
    (one executor, shared odometry subscriptions) each answer once per step;
    with `--parameter-services off` (the spec file in its common-part form)
    the hosted nodes have no parameter services, the host node keeps its own."""
    import yaml
    from rosgraph_msgs.msg import Clock

    from agv_ros.host_specs import dump_host_specs
    from agv_ros.qos import CLOCK

    node, ex = ros_node
    common = {"agents": ["agv1", "agv2", "agv3"], "edges": ["agv2<-agv1", "agv3<-agv1"],
              "slots": [0.0, 0.0, -1.0, 1.0, -1.0, -1.0], "leader": "agv1", "role": "follower"}
    specs = [{"namespace": f"/{a}", "parameters": dict(common)} for a in ("agv2", "agv3")]
    spec_file = tmp_path / "specs.yaml"
    spec_file.write_text(yaml.safe_dump(specs) if services == "on" else dump_host_specs(specs))
    cmds: dict[str, list[np.ndarray]] = {"agv2": [], "agv3": []}
    for a in cmds:
        node.create_subscription(Twist, f"/{a}/cmd_vel", lambda m, a=a: cmds[a].append(twist_to_array(m)), STATE)
    pubs = {a: node.create_publisher(Odometry, f"/{a}/odom", STATE) for a in ("agv1", "agv2", "agv3")}
    clock = node.create_publisher(Clock, "/clock", CLOCK)
    proc = node_processes("agv_ros.formation_node", "--spec-file", str(spec_file), "--parameter-services", services)
    assert spin_until(ex, lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 30.0), \
        proc.describe()
    # leader at (5, 5) facing +x: slots (4, 6) for agv2 and (4, 4) for agv3; both start at x = 2
    for k in range(1, 4):
        t = 0.05 * k
        clock.publish(Clock(clock=sec_to_time(t)))
        pubs["agv1"].publish(_odom(5.0, 5.0, 0.0, t, agv="agv1"))
        pubs["agv2"].publish(_odom(2.0, 6.0, 0.0, t, agv="agv2"))
        pubs["agv3"].publish(_odom(2.0, 4.0, 0.0, t, agv="agv3"))
        assert spin_until(ex, lambda k=k: all(len(c) >= k for c in cmds.values()), 10.0), proc.describe()
    assert all(len(c) == 3 for c in cmds.values())  # exactly one answer per step each
    assert all(c[-1][0] > 0.0 for c in cmds.values())  # both drive forward toward their slots

    def service_names() -> set[str]:
        return {name for name, _types in node.get_service_names_and_types()}

    assert spin_until(ex, lambda: "/formation_host/get_parameters" in service_names(), 10.0)
    if services == "on":
        assert spin_until(ex, lambda: "/agv2/formation/get_parameters" in service_names(), 10.0)
    else:  # created before its cmd_vel publisher, which was heard: it would be known by now
        assert not any(n.startswith(("/agv2/", "/agv3/")) for n in service_names()), sorted(service_names())


def test_scan_obstacle_ahead_cuts_the_command(ros_context, ros_node):
    """The same step with and without a scan return 0.5 m ahead: the safety
    layer brakes the follower (its slot is 2 m ahead) and says so."""
    from sensor_msgs.msg import LaserScan

    from agv_ros.conversions import laser_scan_msg

    fn, ex, cmds, pubs = _setup(ros_context, ros_node, "/agv2", "follower")
    node, _ = ros_node
    scan_pub = node.create_publisher(LaserScan, "/agv2/scan", STATE)
    try:
        assert spin_until(ex, lambda: scan_pub.get_subscription_count() > 0, 10.0)
        far = np.full(180, np.inf)
        near = far.copy()
        near[90] = 0.5  # beam 90 of 180 over 360 degrees: straight ahead
        for k, ranges in enumerate((far, near)):
            t = 0.05 * (k + 1)
            scan_pub.publish(laser_scan_msg(ranges, sec_to_time(t), "agv2/base_link", -np.pi, 2 * np.pi / 180,
                                            0.05, 8.0, scan_time=0.05))
            pubs["agv1"].publish(_odom(5.0, 5.0, 0.0, t, agv="agv1"))
            pubs["agv2"].publish(_odom(2.0, 5.0, 0.0, t, v=0.5))
            assert spin_until(ex, lambda k=k: len(cmds) >= k + 1, 5.0)
        assert cmds[0][0] > 0.5  # nothing near: the law's command
        assert cmds[1][0] < cmds[0][0] - 0.2  # a return 0.5 m ahead: braked
        rep = fn.safety_report
        assert rep is not None and rep.active >= 1 and rep.slowdown > 0.3
        np.testing.assert_allclose(rep.active_points[0], [2.5, 5.0], atol=1e-6)
    finally:
        node.destroy_publisher(scan_pub)


def test_the_leaders_progress_is_relayed_on_leader_arc(ros_context, ros_node):
    """A chain agv1 <- agv2 <- agv3 on the path frame: agv2 (which hears the
    leader) publishes its estimate of the leader's progress on
    /agv2/leader_arc before its command; agv3 reads it, carried forward to its
    own step; a message in another frame is dropped and counted."""
    from geometry_msgs.msg import PoseStamped

    from agv_ros.conversions import arc_estimate_msg, msg_to_arc_estimate
    from formation_control.controller import ArcEstimate, path_key

    node, ex = ros_node
    chain = {"agents": ["agv1", "agv2", "agv3"], "edges": ["agv2<-agv1", "agv3<-agv2"],
             "slots": [0.0, 0.0, -1.5, 0.0, -3.0, 0.0], "frame": "path", "safety": False}
    pts = [[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]]
    path_pub = node.create_publisher(Path, "/leader_path", LATCHED)
    path_pub.publish(array_to_path(pts, sec_to_time(0.0)))
    f2 = _node(ros_context, "/agv2", "follower", **chain, neighbour_wait_s=30.0)  # answers only with the leader's step
    f3 = _node(ros_context, "/agv3", "follower", **chain)
    for f in (f2, f3):
        ex.add_node(f)
    arcs: list = []
    node.create_subscription(PoseStamped, "/agv2/leader_arc", arcs.append, STATE)  # the bad one below too
    pubs = {a: node.create_publisher(Odometry, f"/{a}/odom", STATE) for a in ("agv1", "agv2", "agv3")}
    fake = node.create_publisher(PoseStamped, "/agv2/leader_arc", STATE)
    try:
        assert f2.ctl.arc_wanted and f3.ctl.arc_sources == (0,) and not f3.ctl.arc_wanted
        assert spin_until(ex, lambda: f2.path is not None and f3.path is not None
                          and all(p.get_subscription_count() > 0 for p in pubs.values())
                          and f2._arc_pub.get_subscription_count() >= 2, 10.0)
        pubs["agv1"].publish(_odom(6.0, 0.0, 0.0, 0.05, v=0.5, agv="agv1"))
        pubs["agv2"].publish(_odom(4.5, 0.0, 0.0, 0.05))
        assert spin_until(ex, lambda: len(arcs) >= 1, 5.0)
        key = path_key(np.array(pts))
        first = msg_to_arc_estimate(arcs[0])
        np.testing.assert_allclose([first.s_m, first.rate_mps, first.t], [6.0, 0.5, 0.05], atol=1e-9)
        assert first.path_key == key
        assert spin_until(ex, lambda: f3.ctl.nb_arc[0] is not None, 5.0)
        pubs["agv2"].publish(_odom(4.5, 0.0, 0.0, 0.10))  # agv3's step 0.10 (agv2 waits for the leader's):
        # agv3 uses agv2's estimate of 0.05, carried on by 0.05 s
        pubs["agv3"].publish(_odom(1.0, 0.0, 0.0, 0.10, agv="agv3"))
        assert spin_until(ex, lambda: f3.n_answers >= 1, 5.0)
        np.testing.assert_allclose(f3.ctl.arc.s_m, 6.0 + 0.5 * 0.05, atol=1e-9)
        bad = arc_estimate_msg(ArcEstimate(7.0, 0.5, 0.1, key))
        bad.header.frame_id = "map"
        fake.publish(bad)
        assert spin_until(ex, lambda: f3.n_bad_arc == 1, 5.0)
    finally:
        for f in (f2, f3):
            ex.remove_node(f)
            f.destroy_node()


def test_a_node_that_hears_no_own_odometry_exits_to_be_started_again(node_processes, tmp_path):
    """``startup_timeout_s`` (issue 14 item 4's restarted process that heard
    nothing): with no simulator, a node, and a hosting process of two,
    exit with code 75 (EX_TEMPFAIL) after the timeout and say why; the
    supervisor restarts any exit."""
    import yaml

    from agv_ros.runtime import EXIT_RETRY

    params = {"role": "follower", "agents": ["agv1", "agv2", "agv3"], "edges": ["agv2<-agv1", "agv3<-agv1"],
              "slots": [0.0, 0.0, -1.0, 1.0, -1.0, -1.0], "leader": "agv1", "startup_timeout_s": 1.0}
    params_file = tmp_path / "agv2.params.yaml"
    params_file.write_text(yaml.safe_dump({"/agv2/formation": {"ros__parameters": params}}))
    alone = node_processes("agv_ros.formation_node", "--ros-args", "-r", "__ns:=/agv2", "--params-file",
                           str(params_file))
    spec_file = tmp_path / "specs.yaml"
    spec_file.write_text(yaml.safe_dump([{"namespace": f"/{a}", "parameters": params} for a in ("agv2", "agv3")]))
    hosted = node_processes("agv_ros.formation_node", "--spec-file", str(spec_file))
    for proc in (alone, hosted):
        assert proc.wait(30.0) == EXIT_RETRY, proc.describe()
        assert "no own odometry in the 1 s (wall) since this node started (path not heard either): exiting " \
               "with code 75" in proc.output(), proc.describe()
        assert "Traceback" not in proc.output()


def test_hosted_nodes_answer_together_when_the_executor_has_no_more_input(ros_context):
    """AnswerBatch (run_many's): ready nodes wait while inputs still arrive,
    then one flush answers all of them with the commands each would have
    given alone; a hold published meanwhile replaces the waiting answer."""
    from agv_ros.conversions import MessageError
    from agv_ros.formation_node import AnswerBatch

    common = {"agents": ["agv1", "agv2", "agv3"], "edges": ["agv2<-agv1", "agv3<-agv1"],
              "slots": [0.0, 0.0, -1.0, 1.0, -1.0, -1.0], "leader": "agv1", "role": "follower"}

    def make(ns, batch=None):
        return FormationNode(namespace=ns, context=ros_context, batch=batch, own_deadline_timer=False,
                             parameter_overrides=[Parameter(k, value=v) for k, v in common.items()])

    batch = AnswerBatch(idle_timeout_s=0.25)
    hosted = [make("/agv2", batch), make("/agv3", batch)]
    alone = [make("/agv2"), make("/agv3")]
    leader = (np.array([5.0, 5.0, 0.0]), np.array([0.5, 0.0]))
    own = [(np.array([2.0, 6.0, 0.1]), np.array([0.2, 0.0])), (np.array([2.5, 4.0, -0.2]), np.array([0.3, 0.1]))]
    try:
        for k in (1, 2):
            t = 0.05 * k
            for nodes in (hosted, alone):
                for fn, (pose, vel) in zip(nodes, own, strict=True):
                    fn.neighbour_odometry(0, *leader, t)
                    fn.own_odometry(pose, vel, t)
            assert [fn.n_answers for fn in hosted] == [k - 1, k - 1]  # ready, but waiting
            assert list(batch.pending) == hosted
            assert batch.after_spin() == 0.0 and batch.pending  # inputs came in this spin: look again at once
            assert batch.after_spin() == 0.25 and not batch.pending  # none came: answered together
            assert [fn.n_answers for fn in hosted] == [k, k] and batch.flushes == k and batch.answers == 2 * k
            for a, b in zip(hosted, alone, strict=True):
                np.testing.assert_array_equal(a.last_cmd, b.last_cmd)  # the same command as alone
            assert all(fn.last_cmd[0] > 0.0 for fn in hosted)
        # agv2 is ready; then its next odometry is invalid: the hold goes out at once, the waiting answer never
        hosted[0].neighbour_odometry(0, *leader, 0.15)
        hosted[0].own_odometry(*own[0], 0.15)
        assert batch.pending
        hosted[0].own_odometry(*own[0], 0.2, MessageError("not a unit quaternion"))
        assert not batch.pending and hosted[0].n_answers == 3
        np.testing.assert_array_equal(hosted[0].last_cmd, [0.0, 0.0])
        assert batch.flush() == 0
    finally:
        for fn in hosted + alone:
            fn.destroy_node()


def test_the_law_is_computed_before_the_scan_comes_and_the_answer_waits_for_it(ros_context, ros_node):
    """The simulator publishes each step's odometry before its scans: once the
    odometry is in, a node computes its law (alone: at once; hosted: at the
    batch's next flush, without spinning while it waits), and it answers only
    when its scan of the step is in, with the command a node that had every
    input at once gives. Before the first scan it waits only because a scan
    publisher is matched."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import LaserScan

    from agv_ros.conversions import laser_scan_msg
    from agv_ros.formation_node import AnswerBatch
    from formation_control.controller import FormationController

    common = {"agents": ["agv1", "agv2"], "edges": ["agv2<-agv1"], "slots": [0.0, 0.0, -1.0, 0.0],
              "leader": "agv1", "role": "follower"}

    def make(batch=None):
        return FormationNode(namespace="/agv2", context=ros_context, batch=batch, own_deadline_timer=False,
                             parameter_overrides=[Parameter(k, value=v) for k, v in common.items()])

    leader = (np.array([5.0, 5.0, 0.0]), np.array([0.5, 0.0]))
    own = (np.array([3.6, 5.0, 0.0]), np.array([0.4, 0.0]))
    ranges = np.full(180, np.inf)
    ranges[88:92] = 0.6  # something 0.6 m ahead: the layer must cut the command
    node, ex = ros_node
    scan_pub = node.create_publisher(LaserScan, "/agv2/scan", STATE)
    batch = AnswerBatch(idle_timeout_s=0.25)
    alone, hosted = make(), make(batch)
    reference = FormationController(alone.ctl.settings)  # every input at once
    try:
        assert spin_until(ex, lambda: alone._scan_sub.get_publisher_count() == 1, 10.0)
        t = 0.05
        buf = serialize_message(laser_scan_msg(ranges, sec_to_time(t), "agv2/base_link", -np.pi, 2 * np.pi / 180,
                                               0.05, 8.0, scan_time=0.05))
        for fn in (alone, hosted):
            fn.neighbour_odometry(0, *leader, t)
            fn.own_odometry(*own, t)
        assert alone._law is not None and alone._law[0] == t and alone.n_answers == 0  # the law, not the answer
        assert batch.after_spin() == 0.0  # an input came: look again
        assert batch.after_spin() == 0.25  # flushed: the law is computed, the answer waits, no busy spinning
        assert hosted._law is not None and hosted._law[0] == t and hosted.n_answers == 0
        for fn in (alone, hosted):
            fn._on_scan(buf)
        assert alone.n_answers == 1
        assert batch.after_spin() == 0.0 and batch.after_spin() == 0.25 and hosted.n_answers == 1
        reference.neighbour_odometry(0, *leader, t)
        want = reference.answer(*own, t, alone.scan)
        assert want.safety.active and want.cmd[0] < want.nominal[0]  # the scan did change the command
        np.testing.assert_array_equal(alone.last_cmd, want.cmd)
        np.testing.assert_array_equal(hosted.last_cmd, want.cmd)
        # no scan publisher: nobody waits for a first scan
        node.destroy_publisher(scan_pub)
        assert spin_until(ex, lambda: alone._scan_sub.get_publisher_count() == 0, 10.0)
        late = make()
        late.neighbour_odometry(0, *leader, t)
        late.own_odometry(*own, t)
        assert late.n_answers == 1
        late.destroy_node()
    finally:
        for fn in (alone, hosted):
            fn.destroy_node()
