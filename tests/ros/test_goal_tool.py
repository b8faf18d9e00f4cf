"""``agv-fleet goal``: a running fleet takes a new goal from the command line
(issue 15 item 3), and the tool says which planner answered, or why none."""

from __future__ import annotations

import math

import numpy as np
import yaml
from nav_msgs.msg import Odometry, Path

from agv_common.grid import GridMap
from agv_fleet.bringup import FleetProcessGroup
from agv_fleet.fleet import load_fleet, node_commands
from agv_fleet.goal_tool import parse_goal
from agv_ros.conversions import odometry_to_arrays, path_to_array
from agv_ros.qos import LATCHED, STATE
from formation_planner.maps import write_nav2_map

from .helpers import spin_until

TOOL = "agv_fleet.goal_tool"


def test_parse_goal():
    assert parse_goal("1,2") == (1.0, 2.0, None)
    assert parse_goal("1, 2, 0.5") == (1.0, 2.0, 0.5)
    for bad in ("1", "1,2,3,4", "a,b", "1,nan"):
        try:
            parse_goal(bad)
        except ValueError:
            continue
        raise AssertionError(bad)


def test_a_running_fleet_turns_to_a_goal_from_the_command_line(ros_node, node_processes, tmp_path):
    node, ex = ros_node
    write_nav2_map(GridMap.from_rows(["." * 40] * 8), tmp_path / "corridor.yaml")
    doc = {"map": "corridor.yaml", "planner": {"planner": "astar"},
           "control": {"desired_speed": 0.6},
           "sim": {"mode": "realtime", "real_time_factor": 2.0, "wait_for_agents": 20.0},
           "agvs": [{"name": "agv1", "role": "leader", "start": [3.5, 4.0, 0.0], "goal": [37.5, 4.0]},
                    {"name": "agv2", "role": "follower", "start": [2.3, 4.0, 0.0], "slot": [-1.2, 0.0]}]}
    (tmp_path / "fleet.yaml").write_text(yaml.safe_dump(doc))
    group = FleetProcessGroup(node_commands(load_fleet(tmp_path / "fleet.yaml"), tmp_path / "params"),
                              log_dir=tmp_path / "logs").start()
    pose: list[np.ndarray] = []
    paths: list[np.ndarray] = []
    node.create_subscription(Odometry, "/agv1/odom", lambda m: pose.append(odometry_to_arrays(m)[0]), STATE)
    node.create_subscription(Path, "/leader_path", lambda m: paths.append(path_to_array(m)), LATCHED)
    try:
        assert spin_until(ex, lambda: paths and pose and pose[-1][0] > 5.0, 60.0), "the fleet did not start"
        np.testing.assert_allclose(paths[-1][-1], [37.5, 4.0])
        # topic list (defaults): it waits for a stable graph, so it sees every node's topics
        ls = node_processes("agv_fleet.topic_tool", "list")
        assert spin_until(ex, lambda: ls.proc.poll() is not None, 30.0), ls.describe()
        listed = set(ls.output().split())
        assert {"/leader_path", "/map", "/clock", "/agv1/cmd_vel", "/agv2/odom", "/agv2/scan"} <= listed, listed
        wrong = node_processes(TOOL, "5.5,4.0", "--leader", "nobody", "--discovery", "5")
        assert spin_until(ex, lambda: wrong.proc.poll() is not None, 30.0), wrong.describe()
        assert wrong.proc.returncode == 2 and "no planner serves leader 'nobody'" in wrong.output(), wrong.describe()
        goal = node_processes(TOOL, "3.5,2.5", "--timeout", "30")  # behind the leader: it must turn round
        assert spin_until(ex, lambda: goal.proc.poll() is not None, 60.0), goal.describe()
        assert goal.proc.returncode == 0, goal.describe()
        assert "sent [3.5, 2.5] to /planner on /goal_pose (leader agv1)" in goal.output(), goal.describe()
        assert "/planner: path of" in goal.output(), goal.describe()
        assert spin_until(ex, lambda: len(paths) >= 2, 10.0)
        np.testing.assert_allclose(paths[-1][-1], [3.5, 2.5])  # the new path ends at the goal sent
        d0 = math.dist(pose[-1][:2], (3.5, 2.5))
        assert spin_until(ex, lambda: math.dist(pose[-1][:2], (3.5, 2.5)) < d0 - 2.0, 30.0), \
            f"the leader did not head for the new goal: {d0:.2f} m -> {math.dist(pose[-1][:2], (3.5, 2.5)):.2f} m"
        assert group.running()
    finally:
        group.stop()
