"""Write msgs_doc/reference.md from the nodes themselves.

Each node is constructed in-process (private context, a 3-AGV example
configuration) and asked what it declares: every parameter (type, default,
range, read-only, description) and every publisher and subscription (topic,
type, QoS). The file is therefore true by construction;
tests/test_msgs_doc.py fails when it is out of date.

Usage: python tools/gen_msgs_doc.py [--check]
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))

import rclpy  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
OUT = ROOT / "msgs_doc" / "reference.md"
sys.path.insert(0, str(ROOT))

AGENTS = ["agv1", "agv2", "agv3"]
COMMON = [
    Parameter("agents", Parameter.Type.STRING_ARRAY, AGENTS),
]
FORMATION = COMMON + [
    Parameter("edges", Parameter.Type.STRING_ARRAY, ["agv2<-agv1", "agv3<-agv2"]),
    Parameter("slots", Parameter.Type.DOUBLE_ARRAY, [0.0, 0.0, -0.9, 0.5, -1.1, -0.7]),
]
#: rclpy's own parameters and topics, the same on every node
STANDARD = {"use_sim_time", "start_type_description_service"}
STANDARD_TOPICS = {"/parameter_events", "/rosout"}
TYPE_NAMES = {
    Parameter.Type.BOOL: "bool", Parameter.Type.INTEGER: "int", Parameter.Type.DOUBLE: "double",
    Parameter.Type.STRING: "string", Parameter.Type.BOOL_ARRAY: "bool[]",
    Parameter.Type.INTEGER_ARRAY: "int[]", Parameter.Type.DOUBLE_ARRAY: "double[]",
    Parameter.Type.STRING_ARRAY: "string[]", Parameter.Type.NOT_SET: "(not set)",
}


def _qos(q) -> str:
    rel = "reliable" if q.reliability == ReliabilityPolicy.RELIABLE else "best effort"
    dur = "transient local" if q.durability == DurabilityPolicy.TRANSIENT_LOCAL else "volatile"
    return f"{rel}, {dur}, depth {q.depth}"


def _type_name(cls) -> str:
    mod = cls.__module__.split(".")[0]
    return f"{mod}/msg/{cls.__name__}"


def _param_rows(node, skip: set[str]) -> list[str]:
    rows = ["| parameter | type | default | range | read-only | meaning |", "|---|---|---|---|---|---|"]
    for name in sorted(node._parameters):
        if name in skip:
            continue
        p = node._parameters[name]
        d = node.describe_parameter(name)
        default = node._declared_defaults.get(name, p.value)
        rng = ""
        if d.floating_point_range:
            r = d.floating_point_range[0]
            rng = f"[{r.from_value:g}, {r.to_value:g}]"
        elif d.integer_range:
            r = d.integer_range[0]
            rng = f"[{r.from_value}, {r.to_value}]"
        shown = "(required)" if default is None else f"`{default!r}`"
        desc = (d.description or "").replace("|", "\\|").replace("\n", " ")
        ptype = Parameter.Type(d.type) if d.type else p.type_
        rows.append(f"| `{name}` | {TYPE_NAMES.get(ptype, str(ptype))} | {shown} | {rng} | "
                    f"{'yes' if d.read_only else ''} | {desc} |")
    return rows


def _topic_rows(node) -> list[str]:
    rows = ["| direction | topic | type | QoS |", "|---|---|---|---|"]
    for pub in sorted((p for p in node.publishers if p.topic_name not in STANDARD_TOPICS),
                      key=lambda p: p.topic_name):
        rows.append(f"| publishes | `{pub.topic_name}` | {_type_name(pub.msg_type)} | {_qos(pub.qos_profile)} |")
    for sub in sorted(node.subscriptions, key=lambda s: s.topic_name):
        rows.append(f"| subscribes | `{sub.topic_name}` | {_type_name(sub.msg_type)} | {_qos(sub.qos_profile)} |")
    return rows


def _make_nodes(ctx):
    from rclpy.node import Node

    orig = Node.declare_parameter

    def declare(self, name, value=None, descriptor=None, ignore_override=False):
        defaults = self.__dict__.setdefault("_declared_defaults", {})
        defaults[name] = None if isinstance(value, Parameter.Type) else value
        return orig(self, name, value, descriptor, ignore_override)

    Node.declare_parameter = declare
    try:
        from agv_ros.formation_node import FormationNode
        from agv_ros.planner_node import PlannerNode
        from agv_ros.sim_node import SimNode

        sim = SimNode(context=ctx, parameter_overrides=COMMON + [
            Parameter("start_poses", Parameter.Type.DOUBLE_ARRAY,
                      [1.8, 48.5, -0.785, 1.5, 49.5, -0.785, 0.5, 48.5, -0.785]),
            Parameter("wait_for_agents", Parameter.Type.DOUBLE, 0.0)])
        planner = PlannerNode(context=ctx)
        leader = FormationNode(context=ctx, namespace="/agv1", parameter_overrides=FORMATION + [
            Parameter("role", Parameter.Type.STRING, "leader")])
        follower = FormationNode(context=ctx, namespace="/agv3", parameter_overrides=FORMATION)
    finally:
        Node.declare_parameter = orig
    return [
        ("agv_sim `sim_node` (node `/agv_sim`, shown for agents agv1..agv3)", sim, STANDARD),
        ("formation_planner `planner_node` (node `/planner`, leader agv1)", planner, STANDARD),
        ("formation_control `formation_node`, leader (node `/agv1/formation`)", leader, STANDARD),
        ("formation_control `formation_node`, follower (node `/agv3/formation`, listening to agv2)",
         follower, STANDARD),
    ]


def generate() -> str:
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        nodes = _make_nodes(ctx)
        lines = [
            "# Reference: every node's topics and parameters",
            "",
            "Generated by `python tools/gen_msgs_doc.py` from the nodes themselves (each",
            "constructed with a 3-AGV example configuration and asked what it declares);",
            "`tests/test_msgs_doc.py` fails when this file is out of date. Meanings,",
            "frames and examples: [topics.md](topics.md). Every node also has the",
            "standard `use_sim_time` (the bring-up sets it to true) and rclpy's",
            "`/parameter_events`, `/rosout` and `start_type_description_service`.",
            "",
        ]
        for title, node, skip in nodes:
            lines += [f"## {title}", "", "### Topics", "", *_topic_rows(node), "",
                      "### Parameters", "", *_param_rows(node, skip), ""]
        for _, node, _ in nodes:
            node.destroy_node()
        return "\n".join(lines)
    finally:
        rclpy.try_shutdown(context=ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the file is out of date")
    args = ap.parse_args()
    text = generate()
    if args.check:
        same = OUT.is_file() and OUT.read_text() == text
        print("msgs_doc/reference.md is up to date" if same else "msgs_doc/reference.md is OUT OF DATE")
        return 0 if same else 1
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
