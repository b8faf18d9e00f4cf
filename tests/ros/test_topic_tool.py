"""``agv-fleet topic``: echo a latched topic to a late joiner, echo /clock, list."""

from __future__ import annotations

import yaml

from agv_common.grid import GridMap
from formation_planner.maps import write_nav2_map

from .helpers import FakeClock, spin_until

TOOL = "agv_fleet.topic_tool"


def _docs(text: str) -> list[dict]:
    return [d for d in yaml.safe_load_all(text) if d is not None]


def test_echo_once_latched_map_from_late_joiner(ros_node, node_processes, tmp_path):
    node, ex = ros_node
    map_yaml = write_nav2_map(GridMap.from_rows(["....", ".##.", "...."]), tmp_path / "m.yaml")
    planner = node_processes("agv_ros.planner_node", "--ros-args", "-p", f"map_yaml:={map_yaml}",
                             "-p", "planner:=astar")
    # the planner published its map before the echo process even exists
    assert spin_until(ex, lambda: node.count_publishers("/map") > 0, 20.0), planner.describe()
    echo = node_processes(TOOL, "echo", "/map", "--once", "--timeout", "20")
    assert echo.wait(30.0) == 0, echo.describe()
    docs = _docs(echo.output())
    assert len(docs) == 1, echo.output()
    m = docs[0]
    assert m["header"]["frame_id"] == "map"
    assert (m["info"]["width"], m["info"]["height"], m["info"]["resolution"]) == (4, 3, 1.0)
    assert m["data"] == [0, 0, 0, 0, 0, 100, 100, 0, 0, 0, 0, 0]

    missing = node_processes(TOOL, "echo", "/no_such_topic", "--timeout", "1")
    assert missing.wait(20.0) == 1, missing.describe()
    assert "no publisher of /no_such_topic" in missing.output()


def test_echo_clock_and_list(ros_node, node_processes):
    node, ex = ros_node
    clock = FakeClock(node, dt=0.5, t0=100.0)
    node.create_timer(0.05, clock.tick)
    echo = node_processes(TOOL, "echo", "clock", "--once", "--timeout", "20")
    ls = node_processes(TOOL, "list", "-t", "--wait", "20", "--expect", "/clock")
    assert spin_until(ex, lambda: echo.proc.poll() is not None and ls.proc.poll() is not None, 30.0), \
        echo.describe() + ls.describe()
    assert echo.proc.returncode == 0, echo.describe()
    (c,) = _docs(echo.output())
    assert c["clock"]["sec"] >= 100 and 0 <= c["clock"]["nanosec"] < 10**9
    assert ls.proc.returncode == 0, ls.describe()
    assert "/clock [rosgraph_msgs/msg/Clock]" in ls.output().splitlines()


def test_pub_builds_the_message_from_yaml(ros_node, node_processes):
    from geometry_msgs.msg import PoseStamped

    from agv_ros.qos import STATE

    node, ex = ros_node
    got: list = []
    node.create_subscription(PoseStamped, "/tool_goal", got.append, STATE)
    pub = node_processes(TOOL, "pub", "/tool_goal", "geometry_msgs/msg/PoseStamped",
                         "{header: {frame_id: map}, pose: {position: {x: 3.5, y: -1.0}, orientation: {w: 1.0}}}",
                         "--once", "--wait", "20")
    assert spin_until(ex, lambda: got and pub.proc.poll() is not None, 30.0), pub.describe()
    assert pub.proc.returncode == 0, pub.describe()
    (m,) = got
    assert m.header.frame_id == "map" and (m.pose.position.x, m.pose.position.y) == (3.5, -1.0)
    bad = node_processes(TOOL, "pub", "/tool_goal", "geometry_msgs/msg/PoseStamped", "{pose: {positon: {x: 1}}}")
    assert bad.wait(20.0) == 2, bad.describe()
    assert "pose.positon: Pose has no such field" in bad.output(), bad.describe()
    wrong = node_processes(TOOL, "pub", "/tool_goal", "geometry_msgs/msg/PoseStamped", "{pose: {position: {x: abc}}}")
    assert wrong.wait(20.0) == 2 and "pose.position.x: 'abc' does not fit double" in wrong.output(), wrong.describe()
    rate = node_processes(TOOL, "pub", "/tool_twist", "geometry_msgs/msg/Twist", "{linear: {x: 0.5}}",
                          "--rate", "20", "--times", "3", "--wait", "0")
    assert rate.wait(20.0) == 0 and rate.output().count("publishing #") == 3, rate.describe()
