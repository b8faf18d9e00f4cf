"""The simulator node in its own process, driven lock-step by a test node."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan

from agv_ros.conversions import odometry_to_arrays, time_to_sec, twist_msg
from agv_ros.qos import CLOCK, STATE
from agv_sim import kinematics

from .helpers import spin_until

DT = 0.05


def _sim_args(**extra):
    params = {"map_yaml": "none", "agents": "[a0]", "start_poses": "[1.0, 2.0, 0.0]", "dt": str(DT),
              "lockstep_timeout": "5.0", "wait_for_agents": "20.0", "use_sim_time": "true"}
    params.update(extra)
    args = ["--ros-args"]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    return args


def test_lockstep_integrates_waits_and_brakes_on_nan(ros_node, node_processes):
    node, ex = ros_node
    odoms: list[tuple[np.ndarray, np.ndarray, float]] = []
    clocks: list[float] = []
    node.create_subscription(Odometry, "/a0/odom", lambda m: odoms.append(odometry_to_arrays(m)), STATE)
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(time_to_sec(m.clock)), CLOCK)
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)
    proc = node_processes("agv_ros.sim_node", *_sim_args())
    assert spin_until(ex, lambda: len(odoms) >= 1, 30.0), proc.describe()

    cfg = kinematics.SimConfig(dt_s=DT)
    state = kinematics.make_state([[1.0, 2.0, 0.0]])
    cmd = np.array([[0.5, 0.4]])
    n_steps = 20
    for k in range(n_steps):
        assert len(odoms) == k + 1
        pub.publish(twist_msg(*cmd[0]))
        assert spin_until(ex, lambda k=k: len(odoms) >= k + 2, 5.0), proc.describe()
        state, _ = kinematics.step(state, cmd, 0.0, None, cfg)
        pose, vel, t = odoms[-1]
        np.testing.assert_allclose(pose, state.pose[0], atol=1e-9)
        np.testing.assert_allclose(vel, state.vel[0], atol=1e-12)
        assert math.isclose(t, (k + 1) * DT, abs_tol=1e-9)
    # /clock advanced by dt per step
    assert spin_until(ex, lambda: len(clocks) >= n_steps + 1, 2.0)
    np.testing.assert_allclose(np.diff(clocks[: n_steps + 1]), DT, atol=1e-9)

    # lock-step: without an answer the simulator does not advance
    before = len(odoms)
    assert not spin_until(ex, lambda: len(odoms) > before, 0.5)

    # a non-finite command is dropped and the AGV brakes at max_accel
    v0 = odoms[-1][1][0]
    for k in range(3):
        pub.publish(twist_msg(float("nan"), 0.0))
        assert spin_until(ex, lambda n=before + k + 1: len(odoms) >= n, 5.0), proc.describe()
        np.testing.assert_allclose(odoms[-1][1][0], max(v0 - (k + 1) * 1.0 * DT, 0.0), atol=1e-9)
    assert "non-finite cmd_vel" in proc.output()


def test_bad_parameters_refuse_to_start(node_processes):
    proc = node_processes("agv_ros.sim_node", *_sim_args(start_poses="[1.0, 2.0]"))
    assert proc.wait(30.0) == 1
    out = proc.output()
    assert "start_poses" in out and "Traceback" not in out


def test_time_stands_still_until_the_path_arrives(ros_node, node_processes):
    from nav_msgs.msg import Path

    from agv_ros.conversions import array_to_path, sec_to_time
    from agv_ros.qos import LATCHED

    node, ex = ros_node
    odoms: list[float] = []
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)

    def answer(msg):
        odoms.append(time_to_sec(msg.header.stamp))
        pub.publish(twist_msg(0.2, 0.0))  # answer every step, as a formation node does

    node.create_subscription(Odometry, "/a0/odom", answer, STATE)
    proc = node_processes("agv_ros.sim_node", *_sim_args(hold_until_path="[/test_path]", hold_republish="0.05"))
    # step 0 is re-published while the simulator holds; time does not move
    assert spin_until(ex, lambda: len(odoms) >= 4, 30.0), proc.describe()
    assert max(odoms) == 0.0
    path_pub = node.create_publisher(Path, "/test_path", LATCHED)
    path_pub.publish(array_to_path([[1.0, 2.0], [5.0, 2.0]], sec_to_time(0.0)))
    assert spin_until(ex, lambda: max(odoms) >= 10 * DT - 1e-9, 30.0), proc.describe()
    assert "path received" in proc.output()


def test_after_the_paths_time_waits_for_every_answer_to_step_0(ros_node, node_processes):
    """The simulator has the path, the leader (a0) not yet: it leaves step 0
    unanswered (FormationNode.waits_for_path) and time stands still, step 0
    re-published, until it answers."""
    from nav_msgs.msg import Path

    from agv_ros.conversions import array_to_path, sec_to_time
    from agv_ros.qos import LATCHED

    node, ex = ros_node
    stamps: dict[str, list[float]] = {"a0": [], "a1": []}
    leader_has_path = [False]
    pubs = {a: node.create_publisher(Twist, f"/{a}/cmd_vel", STATE) for a in stamps}

    def answer(a):
        def cb(msg):
            stamps[a].append(time_to_sec(msg.header.stamp))
            if a == "a1" or leader_has_path[0] or stamps[a][-1] > 0.0:
                pubs[a].publish(twist_msg(0.0, 0.0))
        return cb

    for a in stamps:
        node.create_subscription(Odometry, f"/{a}/odom", answer(a), STATE)
    proc = node_processes("agv_ros.sim_node", *_sim_args(
        agents="[a0, a1]", start_poses="[1.0, 2.0, 0.0, 3.0, 2.0, 0.0]", hold_until_path="[/test_path]",
        hold_republish="0.05"))
    path_pub = node.create_publisher(Path, "/test_path", LATCHED)
    path_pub.publish(array_to_path([[1.0, 2.0], [5.0, 2.0]], sec_to_time(0.0)))
    assert spin_until(ex, lambda: "until every AGV has answered step 0" in proc.output(), 30.0), proc.describe()
    n0 = len(stamps["a0"])
    assert spin_until(ex, lambda: len(stamps["a0"]) >= n0 + 5, 10.0), proc.describe()  # step 0 again and again
    assert max(stamps["a0"] + stamps["a1"]) == 0.0
    leader_has_path[0] = True
    assert spin_until(ex, lambda: min(max(stamps["a0"]), max(stamps["a1"])) >= 10 * DT - 1e-9, 30.0), \
        proc.describe()
    assert "every AGV answered step 0" in proc.output() and "did not answer step 0" not in proc.output()


def test_realtime_mode_advances_without_waiting_for_commands(ros_node, node_processes):
    node, ex = ros_node
    clocks: list[float] = []
    odoms: list[tuple[np.ndarray, np.ndarray, float]] = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(time_to_sec(m.clock)), CLOCK)
    node.create_subscription(Odometry, "/a0/odom", lambda m: odoms.append(odometry_to_arrays(m)), STATE)
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)
    proc = node_processes("agv_ros.sim_node", *_sim_args(mode="realtime", real_time_factor="20.0",
                                                         wait_for_agents="0.0"))
    # no command is ever answered, yet time runs (lock-step would stand still);
    # /clock and /a0/odom are matched separately, so wait for both to arrive
    assert spin_until(ex, lambda: len(clocks) >= 20 and len(odoms) >= 1, 30.0), proc.describe()
    np.testing.assert_allclose(np.diff(clocks[-10:]), DT, atol=1e-9)
    assert odoms[-1][0][0] == 1.0  # no command: the AGV stays put
    # a command moves it, and the command ages out after cmd_timeout (0.5 s of sim time)
    pub.publish(twist_msg(0.5, 0.0))
    assert spin_until(ex, lambda: odoms[-1][0][0] > 1.0 + 1e-6, 10.0), proc.describe()
    t_cmd = odoms[-1][2]
    assert spin_until(ex, lambda: odoms[-1][2] > t_cmd + 2.0 and odoms[-1][1][0] == 0.0, 20.0), proc.describe()


# ------------------------------------------------------------------ scans and parked obstacles
def _answering_fleet(node, agents, cmd, scans, odoms):
    """Subscribe to each AGV's scan and odometry; answer every odometry with ``cmd``."""
    pubs = {a: node.create_publisher(Twist, f"/{a}/cmd_vel", STATE) for a in agents}

    def on_odom(a):
        def cb(msg):
            odoms[a].append(odometry_to_arrays(msg))
            pubs[a].publish(twist_msg(*cmd))
        return cb

    for a in agents:
        node.create_subscription(LaserScan, f"/{a}/scan", scans[a].append, STATE)
        node.create_subscription(Odometry, f"/{a}/odom", on_odom(a), STATE)


def _scan_at(scans, t):
    return next((m for m in reversed(scans) if abs(time_to_sec(m.header.stamp) - t) < 1e-9), None)


def test_scan_header_size_and_ranges_on_the_map(ros_node, node_processes):
    # warehouse map: from (2.5, 8.5) facing +x the shelf face x = 6 is 3.5 m ahead, the map edge 2.5 m behind
    node, ex = ros_node
    scans: dict[str, list] = {"a0": []}
    odoms: dict[str, list] = {"a0": []}
    _answering_fleet(node, ["a0"], (0.0, 0.0), scans, odoms)
    proc = node_processes("agv_ros.sim_node", *_sim_args(map_yaml="warehouse", start_poses="[2.5, 8.5, 0.0]",
                                                         scan_noise_std="0.0", scan_beams="360"))
    assert spin_until(ex, lambda: len(odoms["a0"]) >= 3, 30.0), proc.describe()
    t = odoms["a0"][-1][2]
    assert spin_until(ex, lambda: _scan_at(scans["a0"], t) is not None, 5.0), proc.describe()
    msg = _scan_at(scans["a0"], t)
    assert msg.header.frame_id == "a0/base_link"
    assert len(msg.ranges) == 360 and len(msg.intensities) == 0
    inc = 2 * math.pi / 360
    np.testing.assert_allclose([msg.angle_min, msg.angle_increment, msg.angle_max],
                               [-math.pi, inc, math.pi - inc], atol=1e-6)
    np.testing.assert_allclose([msg.range_min, msg.range_max, msg.scan_time, msg.time_increment],
                               [0.05, 8.0, DT, 0.0], atol=1e-7)
    r = np.asarray(msg.ranges, dtype=float)
    np.testing.assert_allclose(r[[180, 0]], [3.5, 2.5], atol=1e-6)  # beams at 0 and -pi
    # every beam is the core's scan of that pose and map (float32 in the message)
    from agv_sim.scan import ScanConfig, scan_ranges
    from formation_planner.maps import load_map

    want = scan_ranges(np.array([[2.5, 8.5, 0.0]]), np.array([[2.5, 8.5]]), 0.3, load_map("warehouse").grid(),
                       ScanConfig(n_beams=360, noise_std_m=0.0))[0]
    np.testing.assert_array_equal(np.isfinite(r), np.isfinite(want))
    np.testing.assert_allclose(r[np.isfinite(r)], want[np.isfinite(want)], rtol=2e-7, atol=0)
    assert np.isinf(r).any()  # beams up the open aisle see nothing within 8 m: +inf (REP 117)


def test_parked_disc_is_scanned_not_waited_for_and_collided_with(ros_node, node_processes):
    from diagnostic_msgs.msg import DiagnosticArray

    from agv_ros.qos import STATUS

    node, ex = ros_node
    scans: dict[str, list] = {"a0": []}
    odoms: dict[str, list] = {"a0": []}
    collisions: list[dict] = []

    def on_diag(msg):
        for s in msg.status:
            if s.name == "agv_sim: collision":
                collisions.append({kv.key: kv.value for kv in s.values})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, STATUS)
    _answering_fleet(node, ["a0"], (1.0, 0.0), scans, odoms)
    proc = node_processes("agv_ros.sim_node", *_sim_args(parked_names="[p0]", parked_poses="[3.0, 2.0, 1.0]",
                                                         scan_noise_std="0.0"))
    # lock-step runs on a0's answers alone (the parked disc has no node and is never waited for);
    # contact when 3.0 - x < 0.6, so it is over well before 60 steps
    assert spin_until(ex, lambda: collisions, 60.0), proc.describe()
    c = collisions[0]
    assert (c["agent"], c["kind"], c["other"]) == ("a0", "parked", "p0")
    assert 3.0 - float(c["x"]) >= 0.6 and float(c["y"]) == 2.0
    assert "hit parked obstacle p0" in proc.output()
    # the parked disc is in a0's forward beam (index 90) at every step: 3.0 - x - 0.3
    n_checked = 0
    for pose, _, t in odoms["a0"]:
        msg = _scan_at(scans["a0"], t)
        if msg is not None:
            np.testing.assert_allclose(msg.ranges[90], 2.7 - pose[0], atol=2e-6)
            n_checked += 1
    assert n_checked >= 10
    # no topics for the parked obstacle
    names = {n for n, _ in node.get_topic_names_and_types()}
    assert "/a0/scan" in names and not any(n.startswith("/p0/") for n in names)


def test_parked_disc_on_an_agv_refuses_to_start(node_processes):
    proc = node_processes("agv_ros.sim_node", *_sim_args(parked_names="[p0]", parked_poses="[1.2, 2.0, 0.0]"))
    assert proc.wait(30.0) == 1
    out = proc.output()
    assert "parked_poses" in out and "AGV a0 and parked obstacle p0 overlap" in out and "Traceback" not in out


def test_scan_period_and_scan_disabled(ros_node, node_processes):
    node, ex = ros_node
    scans: dict[str, list] = {"a0": [], "a1": []}
    odoms: dict[str, list] = {"a0": [], "a1": []}
    _answering_fleet(node, ["a0", "a1"], (0.0, 0.0), scans, odoms)
    # two simulators would clash on /clock: a0's runs first with scans every 0.1 s (every other step)
    proc = node_processes("agv_ros.sim_node", *_sim_args(scan_period="0.1"))
    assert spin_until(ex, lambda: len(odoms["a0"]) >= 12, 30.0), proc.describe()
    assert spin_until(ex, lambda: scans["a0"] and time_to_sec(scans["a0"][-1].header.stamp) >= 0.5 - 1e-9, 5.0)
    stamps = sorted({round(time_to_sec(m.header.stamp), 6) for m in scans["a0"]})
    assert all(abs(t / 0.1 - round(t / 0.1)) < 1e-6 for t in stamps), stamps  # only on the 0.1 s grid
    assert len(stamps) >= 5 and all(math.isclose(m.scan_time, 0.1, abs_tol=1e-7) for m in scans["a0"])
    proc.stop()
    # scan_enabled false: no scan topic at all
    proc2 = node_processes("agv_ros.sim_node", *_sim_args(agents="[a1]", scan_enabled="false"))
    assert spin_until(ex, lambda: len(odoms["a1"]) >= 3, 30.0), proc2.describe()
    assert node.count_publishers("/a1/scan") == 0 and not scans["a1"]


# ------------------------------------------------------------------ restart from the state file
def test_a_killed_simulator_resumes_from_its_state_file(ros_node, node_processes, tmp_path):
    """Issue 14 item 3: SIGKILL the simulator mid-run and start it again with
    ``resume``: its first step is the last one published before the kill
    (pose, velocity, stamp: the clock never goes backwards) and the next step
    integrates from there with the command the test sends."""
    node, ex = ros_node
    odoms: list[tuple[np.ndarray, np.ndarray, float]] = []
    node.create_subscription(Odometry, "/a0/odom", lambda m: odoms.append(odometry_to_arrays(m)), STATE)
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)
    state_file = tmp_path / "sim.state"
    args = _sim_args(state_file=str(state_file))
    proc = node_processes("agv_ros.sim_node", *args)
    assert spin_until(ex, lambda: len(odoms) >= 1, 30.0), proc.describe()
    cmd = np.array([[0.6, 0.3]])
    for k in range(15):
        pub.publish(twist_msg(*cmd[0]))
        assert spin_until(ex, lambda k=k: len(odoms) >= k + 2, 5.0), proc.describe()
    last_pose, last_vel, last_t = odoms[-1]
    assert last_vel[0] > 0.3  # moving when killed
    proc.kill()
    assert proc.wait(5.0) == -9

    n_before = len(odoms)
    again = node_processes("agv_ros.sim_node", *args, "-p", "resume:=true")
    assert spin_until(ex, lambda: len(odoms) > n_before, 30.0), again.describe()
    pose, vel, t = odoms[n_before]
    np.testing.assert_allclose(pose, last_pose, atol=1e-12)
    np.testing.assert_allclose(vel, last_vel, atol=1e-12)
    assert t == last_t
    assert "resumed from" in again.output()

    cfg = kinematics.SimConfig(dt_s=DT)
    state = kinematics.make_state([last_pose], t_s=last_t, vel=[last_vel])
    pub.publish(twist_msg(*cmd[0]))
    assert spin_until(ex, lambda: len(odoms) > n_before + 1, 5.0), again.describe()
    state, _ = kinematics.step(state, cmd, 0.0, None, cfg)
    pose, vel, t = odoms[-1]
    np.testing.assert_allclose(pose, state.pose[0], atol=1e-9)
    np.testing.assert_allclose(vel, state.vel[0], atol=1e-12)
    assert math.isclose(t, last_t + DT, abs_tol=1e-9)


def test_resume_with_a_state_file_of_another_fleet_refuses_to_start(node_processes, tmp_path):
    from agv_sim.checkpoint import SavedState, write_state

    f = tmp_path / "other.json"
    write_state(f, SavedState(1.0, 20, ("b0",), (), np.array([[1.0, 2.0, 0.0]]), np.zeros((1, 2)),
                              np.array([False]), 0))
    proc = node_processes("agv_ros.sim_node", *_sim_args(state_file=str(f), resume="true"))
    assert proc.wait(30.0) == 1
    out = proc.output()
    assert "refusing to start" in out and "agents ['b0'] are not this simulator's ['a0']" in out
    assert "Traceback" not in out
