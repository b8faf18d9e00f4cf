"""The simulator node in its own process, driven lock-step by a test node."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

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
    proc = node_processes("agv_ros.sim_node", *_sim_args(hold_until_path="/test_path", hold_republish="0.05"))
    # step 0 is re-published while the simulator holds; time does not move
    assert spin_until(ex, lambda: len(odoms) >= 4, 30.0), proc.describe()
    assert max(odoms) == 0.0
    path_pub = node.create_publisher(Path, "/test_path", LATCHED)
    path_pub.publish(array_to_path([[1.0, 2.0], [5.0, 2.0]], sec_to_time(0.0)))
    assert spin_until(ex, lambda: max(odoms) >= 10 * DT - 1e-9, 30.0), proc.describe()
    assert "path received" in proc.output()


def test_realtime_mode_advances_without_waiting_for_commands(ros_node, node_processes):
    node, ex = ros_node
    clocks: list[float] = []
    odoms: list[tuple[np.ndarray, np.ndarray, float]] = []
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(time_to_sec(m.clock)), CLOCK)
    node.create_subscription(Odometry, "/a0/odom", lambda m: odoms.append(odometry_to_arrays(m)), STATE)
    pub = node.create_publisher(Twist, "/a0/cmd_vel", STATE)
    proc = node_processes("agv_ros.sim_node", *_sim_args(mode="realtime", real_time_factor="20.0",
                                                         wait_for_agents="0.0"))
    # no command is ever answered, yet time runs (lock-step would stand still)
    assert spin_until(ex, lambda: len(clocks) >= 20, 30.0), proc.describe()
    np.testing.assert_allclose(np.diff(clocks[-10:]), DT, atol=1e-9)
    assert odoms[-1][0][0] == 1.0  # no command: the AGV stays put
    # a command moves it, and the command ages out after cmd_timeout (0.5 s of sim time)
    pub.publish(twist_msg(0.5, 0.0))
    assert spin_until(ex, lambda: odoms[-1][0][0] > 1.0 + 1e-6, 10.0), proc.describe()
    t_cmd = odoms[-1][2]
    assert spin_until(ex, lambda: odoms[-1][2] > t_cmd + 2.0 and odoms[-1][1][0] == 0.0, 20.0), proc.describe()
