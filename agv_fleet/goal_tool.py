"""``agv-fleet goal X,Y[,YAW] [--leader NAME]``: send a running fleet a new
goal and report the planner's answer.

The planner of the formation (``/planner``, or ``/<leader>/planner`` in a
fleet of several formations) is found in the ROS graph: the node that
subscribes to a ``goal_pose`` topic, and the leader whose ``/<leader>/odom``
it subscribes to. Without ``--leader`` the fleet must have one planner. The
goal is published once on that planner's ``goal_pose`` (frame ``map``; no
YAW: the identity orientation, "no yaw"; a YAW of exactly 0 reads the same),
then the command waits for the planner's ``/diagnostics`` report of that
plan and prints it: exit 0 for a published path, 1 for a refusal (the Nav2
error name and code, msgs_doc/error_codes.md) or no answer within
``--timeout``, 2 for bad arguments or no planner in the graph.

Uses the environment's ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass

__all__ = ["PlannerEndpoint", "find_planners", "main", "parse_goal"]


def parse_goal(text: str) -> tuple[float, float, float | None]:
    """``"X,Y"`` or ``"X,Y,YAW"`` (metres, radians) as ``(x, y, yaw or None)``.

    Raises
    ------
    ValueError
        For anything but two or three finite numbers.
    """
    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"goal must be X,Y or X,Y,YAW (numbers), got {text!r}") from None
    if len(vals) not in (2, 3) or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"goal must be X,Y or X,Y,YAW (finite numbers), got {text!r}")
    return vals[0], vals[1], (vals[2] if len(vals) == 3 else None)


@dataclass(frozen=True)
class PlannerEndpoint:
    """A planner found in the graph: its full node name, goal topic and leader."""

    node: str
    goal_topic: str
    leader: str | None


#: What rmw reports for an endpoint whose participant is not discovered yet.
_UNKNOWN = "_NODE_NAME_UNKNOWN_"


def _full(ns: str, name: str) -> str:
    return f"{ns.rstrip('/')}/{name}" if ns != "/" else f"/{name}"


def _readers(node, topic: str) -> set[str]:
    """Full names of the known nodes subscribed to ``topic``."""
    return {_full(i.node_namespace, i.node_name) for i in node.get_subscriptions_info_by_topic(topic)
            if i.node_name != _UNKNOWN}


def find_planners(node) -> list[PlannerEndpoint]:
    """Every node subscribed to a ``.../goal_pose`` topic of type
    geometry_msgs/msg/PoseStamped, with the leader whose odometry it reads."""
    topics = node.get_topic_names_and_types()
    out = []
    for name, types in topics:
        if not name.endswith("/goal_pose") or "geometry_msgs/msg/PoseStamped" not in types:
            continue
        for full in _readers(node, name):  # endpoints of undiscovered participants are skipped
            leader = None
            for odom, otypes in topics:
                if odom.endswith("/odom") and "nav_msgs/msg/Odometry" in otypes and full in _readers(node, odom):
                    leader = odom.strip("/").split("/")[0]
                    break
            out.append(PlannerEndpoint(full, name, leader))
    return sorted(set(out), key=lambda p: p.node)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agv-fleet goal", description=__doc__.split("\n\n")[0])
    p.add_argument("goal", help="X,Y or X,Y,YAW in the map frame (metres, radians)")
    p.add_argument("--leader", default=None, help="the formation's leader (needed when the fleet has several)")
    p.add_argument("--discovery", type=float, default=10.0, metavar="S",
                   help="longest search for the planner in the graph, seconds (default 10; it ends when the "
                        "graph is stable, see agv-fleet topic list)")
    p.add_argument("--timeout", type=float, default=60.0, metavar="S",
                   help="seconds to wait for the planner's answer (default 60)")
    p.add_argument("--no-wait", action="store_true", help="exit after sending the goal")
    return p


def _answers(status, goal: tuple[float, ...]) -> bool:
    """Whether a planner's diagnostics status reports a plan for ``goal``
    asked on ``goal_pose`` (its ``goal`` value, ``[x, y(, yaw)]`` to 6
    significant digits; a re-plan of a stalled leader says source blocked)."""
    vals = {kv.key: kv.value for kv in status.values}
    if vals.get("source", "goal_pose") != "goal_pose":
        return False
    try:
        got = [float(v) for v in vals.get("goal", "").strip("[]").split(",")]
    except ValueError:
        return False
    return len(got) == len(goal) and all(abs(a - b) <= 1e-5 * max(1.0, abs(b)) for a, b in zip(got, goal, strict=True))


def _choose(planners: list[PlannerEndpoint], leader: str | None) -> PlannerEndpoint | str:
    """The planner to send to, or the reason there is none."""
    if not planners:
        return "no planner in the graph (no node subscribes to a goal_pose topic): is the fleet up, on this domain?"
    if leader is not None:
        mine = [p for p in planners if p.leader == leader]
        if not mine:
            known = ", ".join(sorted(p.leader or "?" for p in planners))
            return f"no planner serves leader {leader!r}; the planners' leaders are {known}"
        return mine[0]
    if len(planners) > 1:
        return ("the fleet has several formations (leaders " + ", ".join(p.leader or "?" for p in planners)
                + "): choose one with --leader")
    return planners[0]


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet goal``; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        x, y, yaw = parse_goal(args.goal)
    except ValueError as exc:
        print(f"agv-fleet goal: {exc}", file=sys.stderr)  # noqa: T201
        return 2

    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped

    from agv_fleet.topic_tool import settle_graph, tool_node
    from agv_ros.conversions import goal_pose_msg
    from agv_ros.qos import STATUS

    answers: list = []
    with tool_node("goal") as (node, ex, stop):
        def found() -> bool:  # the asked-for leader's planner: no need to wait for the rest
            return stop.requested() or (args.leader is not None and isinstance(
                _choose(find_planners(node), args.leader), PlannerEndpoint))

        t_end = time.monotonic() + max(args.discovery, 0.0)
        # a stable graph, with a planner in it (a node's endpoints can be seen before its name)
        while not stop.requested():
            settle_graph(node, ex, max_s=t_end - time.monotonic(), until=found)
            if found() or find_planners(node) or time.monotonic() >= t_end:
                break
        if stop.requested():
            return 130
        chosen = _choose(find_planners(node), args.leader)
        if isinstance(chosen, str):
            print(f"agv-fleet goal: {chosen}", file=sys.stderr)  # noqa: T201
            return 2
        diag_name = f"{chosen.node}: global path"
        want = (x, y) if yaw is None else (x, y, yaw)

        def on_diag(msg) -> None:  # the planner's report of this goal (not of a re-plan or an older goal)
            answers.extend(st for st in msg.status if st.name == diag_name and _answers(st, want))

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, STATUS)
        pub = node.create_publisher(PoseStamped, chosen.goal_topic, 10)
        end = time.monotonic() + 5.0
        while pub.get_subscription_count() == 0 and time.monotonic() < end and not stop.requested():
            ex.spin_once(timeout_sec=0.05)
        for _ in range(10):  # let the diagnostics subscription match before the answer can come
            ex.spin_once(timeout_sec=0.02)
        pub.publish(goal_pose_msg(x, y, yaw, node.get_clock().now().to_msg()))
        what = f"[{x:g}, {y:g}" + (f", {yaw:g}]" if yaw is not None else "]")
        print(f"agv-fleet goal: sent {what} to {chosen.node} on {chosen.goal_topic}"  # noqa: T201
              + (f" (leader {chosen.leader})" if chosen.leader else ""), flush=True)
        if args.no_wait:
            for _ in range(10):  # let the message leave before the node goes
                ex.spin_once(timeout_sec=0.02)
            return 0
        end = time.monotonic() + max(args.timeout, 0.0)
        while not answers and time.monotonic() < end and not stop.requested():
            ex.spin_once(timeout_sec=0.1)
        if stop.requested():
            return 130
        if not answers:
            print(f"agv-fleet goal: no answer from {chosen.node} within {args.timeout:g} s", file=sys.stderr)  # noqa: T201
            return 1
        st = answers[0]
        vals = {kv.key: kv.value for kv in st.values}
        if st.level in (0, b"\x00"):
            print(f"agv-fleet goal: {chosen.node}: {st.message} ({vals.get('planner')}, "  # noqa: T201
                  f"{float(vals.get('time_s', 'nan')):.3f} s)")
            return 0
        print(f"agv-fleet goal: {chosen.node} refused: {vals.get('error')} ({vals.get('error_code')}): "  # noqa: T201
              f"{vals.get('message', st.message)}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
