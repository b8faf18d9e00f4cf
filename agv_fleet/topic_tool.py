"""``agv-fleet topic list|echo|pub``: a small ``ros2 topic`` for the pip world (no ros2cli).

* ``agv-fleet topic list [-t] [--wait S] [--settle S] [--expect TOPIC]``: topic
  names (and types with ``-t``) once the graph is stable (:func:`settle_graph`:
  no new topic or node for ``--settle`` seconds, default 1, after at least
  2 s; at most ``--wait`` seconds, default 10).
* ``agv-fleet topic echo TOPIC [--once] [--timeout S] [--no-arr]``: waits
  for a publisher of TOPIC, takes the message type from the graph, subscribes
  with the publishers' reliability and durability (so a latched topic such
  as ``/map`` or ``/leader_path`` reaches a late joiner) and prints each
  message as YAML followed by ``---``. ``--once`` exits 0 after the first
  message; ``--timeout`` exits 1 if none arrived within S seconds.
* ``agv-fleet topic pub TOPIC TYPE [YAML] [--once | --rate HZ [--times N]]
  [--latched]``: publishes a message of TYPE (``geometry_msgs/msg/Twist``)
  built from the YAML mapping (unset fields keep their defaults), after
  waiting up to ``--wait`` seconds (default 5) for a subscriber; ``--once``
  (the default) one message, ``--rate`` HZ until Ctrl-C or ``--times``
  messages. Exit 2 for an unknown type, bad YAML or a field the type does
  not have.

Uses the environment's ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE``.
"""

from __future__ import annotations

import argparse
import array
import contextlib
import importlib
import os
import sys
import time

import numpy as np
import yaml

__all__ = ["main", "message_to_dict", "message_from_dict", "message_class", "matching_qos", "settle_graph",
           "tool_node"]

#: Shortest discovery before a graph counts as stable (an empty graph is listed after this).
MIN_DISCOVERY_S = 2.0


def settle_graph(node, executor, *, max_s: float, settle_s: float = 1.0, min_s: float = MIN_DISCOVERY_S,
                 until=None) -> bool:
    """Spin ``executor`` until the ROS graph node ``node`` sees is stable:
    its topic names and node names unchanged for ``settle_s``, after at
    least ``min(min_s, max_s)``; at most ``max_s`` seconds. ``until()``
    (optional) ends the wait as soon as it is true. Returns whether the
    graph settled (or ``until`` held) before ``max_s``."""
    t0 = time.monotonic()
    end = t0 + max(0.0, max_s)
    seen = None
    changed = t0
    while True:
        now = time.monotonic()
        snap = (frozenset(n for n, _ in node.get_topic_names_and_types()),
                frozenset(node.get_node_names_and_namespaces()))
        if snap != seen:
            seen, changed = snap, now
        if until is not None and until():
            return True
        if now - t0 >= min(min_s, max_s) and now - changed >= settle_s:
            return True
        if now >= end:
            return False
        executor.spin_once(timeout_sec=min(0.1, max(0.0, end - now)))


def message_class(type_name: str):
    """The Python class of a ROS type name such as ``nav_msgs/msg/Path``.

    Raises
    ------
    ValueError
        For a malformed name or a type whose package is not installed.
    """
    parts = type_name.split("/")
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"malformed message type {type_name!r} (expected pkg/msg/Type)")
    pkg, kind, name = parts
    try:
        return getattr(importlib.import_module(f"{pkg}.{kind}"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r} is not available in this Python environment") from None


def message_to_dict(msg, no_arr: bool = False):
    """A ROS message as plain dicts/lists/scalars, field order kept (for YAML)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {k: message_to_dict(getattr(msg, k), no_arr) for k in msg.get_fields_and_field_types()}
    if isinstance(msg, (bytes, bytearray)):
        msg = list(msg)
    if isinstance(msg, (list, tuple, array.array, np.ndarray)):
        if no_arr:
            return f"<sequence of length {len(msg)}>"
        return [message_to_dict(v, no_arr) for v in msg]
    if isinstance(msg, np.generic):
        return msg.item()
    return msg


def message_from_dict(cls, data):
    """A message of class ``cls`` with the fields given in ``data`` (a
    mapping, nested for nested messages, lists for sequences); fields not
    given keep their defaults.

    Raises
    ------
    ValueError
        For a field the type does not have or a value of the wrong type (the
        message names the field).
    """
    from rosidl_parser.definition import AbstractNestedType, NamespacedType

    def cls_of(t) -> type:
        return getattr(importlib.import_module(".".join(t.namespaces)), t.name)

    def build(c, d, where: str):
        msg = c()
        if d is None:
            return msg
        if not isinstance(d, dict):
            raise ValueError(f"{where or c.__name__}: expected a mapping of fields, got {d!r}")
        fields = list(c.get_fields_and_field_types())
        for key, value in d.items():
            if key not in fields:
                raise ValueError(f"{where + '.' if where else ''}{key}: {c.__name__} has no such field; "
                                 f"its fields are {', '.join(fields)}")
            slot = c.SLOT_TYPES[fields.index(key)]
            name = f"{where + '.' if where else ''}{key}"
            if isinstance(slot, NamespacedType):
                value = build(cls_of(slot), value, name)
            elif isinstance(slot, AbstractNestedType) and isinstance(slot.value_type, NamespacedType):
                if not isinstance(value, list):
                    raise ValueError(f"{name}: expected a list, got {value!r}")
                value = [build(cls_of(slot.value_type), v, f"{name}[{k}]") for k, v in enumerate(value)]
            else:
                value = _primitive(c.get_fields_and_field_types()[key], value, name)
            try:
                setattr(msg, key, value)
            except (AssertionError, TypeError, ValueError) as exc:
                raise ValueError(f"{name}: {value!r} does not fit {c.get_fields_and_field_types()[key]}"
                                 f"{': ' + str(exc) if str(exc) else ''}") from None
        return msg

    return build(cls, data, "")


_INTS = ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "byte", "octet", "char")


def _primitive(ftype: str, value, name: str):
    """``value`` checked against a primitive field type (``double``,
    ``int32``, ``string``, ``boolean``, ``sequence<double>``, ``double[3]``
    ...): rclpy's own setter checks are off by default."""
    base = ftype
    if ftype.startswith("sequence<"):
        base = ftype[len("sequence<"):].split(",")[0].rstrip(">")
    elif "[" in ftype:
        base = ftype.split("[")[0]
    if base != ftype:
        if not isinstance(value, list):
            raise ValueError(f"{name}: {value!r} does not fit {ftype} (a list)")
        return [_primitive(base, v, f"{name}[{k}]") for k, v in enumerate(value)]
    base = base.split("<")[0]  # string<=10
    ok = {"double": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          "float": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
          "boolean": lambda v: isinstance(v, bool),
          "string": lambda v: isinstance(v, str), "wstring": lambda v: isinstance(v, str)}
    check = ok.get(base, (lambda v: isinstance(v, int) and not isinstance(v, bool)) if base in _INTS else None)
    if check is not None and not check(value):
        raise ValueError(f"{name}: {value!r} does not fit {ftype}")
    return float(value) if base in ("double", "float") else value


def matching_qos(infos, depth: int = 10):
    """A subscription QoS compatible with every publisher in ``infos``
    (``Node.get_publishers_info_by_topic``): reliable only if all are,
    transient local only if all are (as ``ros2 topic echo`` chooses)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    rel = ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.TRANSIENT_LOCAL
    for info in infos:
        q = info.qos_profile
        if q.reliability != ReliabilityPolicy.RELIABLE:
            rel = ReliabilityPolicy.BEST_EFFORT
        if q.durability != DurabilityPolicy.TRANSIENT_LOCAL:
            dur = DurabilityPolicy.VOLATILE
    return QoSProfile(depth=depth, history=HistoryPolicy.KEEP_LAST, reliability=rel, durability=dur)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="agv-fleet topic", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    ls = sub.add_parser("list", help="list the topics in the graph")
    ls.add_argument("-t", "--show-types", action="store_true", help="also print each topic's type(s)")
    ls.add_argument("--wait", type=float, default=10.0,
                    help="longest discovery before listing, seconds (default 10)")
    ls.add_argument("--settle", type=float, default=1.0,
                    help="list once no topic or node has appeared for this long, seconds (default 1)")
    ls.add_argument("--expect", action="append", default=[], metavar="TOPIC",
                    help="list as soon as TOPIC is seen (repeatable; the graph need not be stable)")
    ec = sub.add_parser("echo", help="print the messages of a topic as YAML")
    ec.add_argument("topic", help="topic name, e.g. /map or /agv1/odom")
    ec.add_argument("--once", action="store_true", help="exit after the first message")
    ec.add_argument("--timeout", type=float, default=None,
                    help="exit 1 if no message arrived within this many seconds")
    ec.add_argument("--no-arr", action="store_true", help="print array fields as their length only")
    pb = sub.add_parser("pub", help="publish a message built from YAML")
    pb.add_argument("topic", help="topic name, e.g. /goal_pose")
    pb.add_argument("type", help="message type, e.g. geometry_msgs/msg/PoseStamped")
    pb.add_argument("values", nargs="?", default="{}", help="YAML mapping of the fields to set (default {})")
    how = pb.add_mutually_exclusive_group()
    how.add_argument("--once", action="store_true", help="publish one message (the default)")
    how.add_argument("--rate", type=float, default=None, metavar="HZ", help="publish at HZ until Ctrl-C")
    pb.add_argument("--times", type=int, default=None, metavar="N", help="with --rate: stop after N messages")
    pb.add_argument("--wait", type=float, default=5.0, metavar="S",
                    help="wait up to S seconds for a subscriber before publishing (default 5)")
    pb.add_argument("--latched", action="store_true", help="transient-local durability (a late joiner gets it)")
    return ap


def _list(node, executor, args, stop) -> int:
    expect = {t if t.startswith("/") else "/" + t for t in args.expect}

    def seen_all() -> bool:
        return stop.requested() or (bool(expect) and expect <= {name for name, _ in node.get_topic_names_and_types()})

    # with --expect, only the expected topics (or --wait) end the wait
    settle_graph(node, executor, max_s=args.wait, settle_s=float("inf") if expect else args.settle, until=seen_all)
    for name, types in sorted(node.get_topic_names_and_types()):
        sys.stdout.write(f"{name} [{', '.join(types)}]\n" if args.show_types else f"{name}\n")
    sys.stdout.flush()
    return 0


def _echo(node, executor, args, stop) -> int:
    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    deadline = None if args.timeout is None else time.monotonic() + args.timeout

    def left() -> float:
        return 0.1 if deadline is None else min(0.1, deadline - time.monotonic())

    infos = []
    while not infos and not stop.requested():
        infos = [i for i in node.get_publishers_info_by_topic(topic) if i.node_name != node.get_name()]
        if infos:
            break
        if left() <= 0:
            sys.stderr.write(f"agv-fleet topic echo: no publisher of {topic} within {args.timeout:g} s\n")
            return 1
        executor.spin_once(timeout_sec=left())
    if stop.requested():
        return 0
    types = sorted({i.topic_type for i in infos})
    if len(types) != 1:
        sys.stderr.write(f"agv-fleet topic echo: {topic} has several types {types}; cannot choose\n")
        return 1
    try:
        cls = message_class(types[0])
    except ValueError as exc:
        sys.stderr.write(f"agv-fleet topic echo: {exc}\n")
        return 1
    got: list = []

    def on_msg(msg) -> None:
        got.append(msg)
        sys.stdout.write(yaml.safe_dump(message_to_dict(msg, args.no_arr), sort_keys=False,
                                        default_flow_style=False, allow_unicode=True))
        sys.stdout.write("---\n")
        sys.stdout.flush()

    node.create_subscription(cls, topic, on_msg, matching_qos(infos))
    while not (args.once and got) and not stop.requested():
        if left() <= 0:
            if not got:
                sys.stderr.write(f"agv-fleet topic echo: no message on {topic} within {args.timeout:g} s\n")
                return 1
            return 0
        executor.spin_once(timeout_sec=left())
    return 0


def _pub_message(args):
    """The message ``pub`` sends, or the reason it cannot (a string)."""
    try:
        cls = message_class(args.type)
    except ValueError as exc:
        return str(exc)
    try:
        data = yaml.safe_load(args.values)
    except yaml.YAMLError as exc:
        return f"the values are not valid YAML: {exc}"
    try:
        return message_from_dict(cls, data)
    except ValueError as exc:
        return str(exc)


def _pub(node, executor, args, msg, stop) -> int:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    topic = args.topic if args.topic.startswith("/") else "/" + args.topic
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL if args.latched else DurabilityPolicy.VOLATILE)
    pub = node.create_publisher(type(msg), topic, qos)
    end = time.monotonic() + max(0.0, args.wait)
    while pub.get_subscription_count() == 0 and time.monotonic() < end and not stop.requested():
        executor.spin_once(timeout_sec=0.05)
    if pub.get_subscription_count() == 0:
        sys.stderr.write(f"agv-fleet topic pub: no subscriber of {topic} after {args.wait:g} s; publishing anyway\n")
    sent = 0
    period = 1.0 / args.rate if args.rate else None
    while not stop.requested():
        pub.publish(msg)
        sent += 1
        sys.stdout.write(f"publishing #{sent}: {message_to_dict(msg, no_arr=True)}\n")
        sys.stdout.flush()
        if period is None or (args.times is not None and sent >= args.times):
            break
        due = time.monotonic() + period
        while time.monotonic() < due and not stop.requested():
            executor.spin_once(timeout_sec=max(0.0, min(0.05, due - time.monotonic())))
    for _ in range(10):  # let the last message leave before the node goes
        executor.spin_once(timeout_sec=0.02)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet topic``; returns the exit code."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == ["topic"]:
        args_list = args_list[1:]
    args = _parser().parse_args(args_list)
    msg = None
    if args.cmd == "pub":
        if args.rate is not None and not args.rate > 0:
            sys.stderr.write(f"agv-fleet topic pub: --rate must be > 0, got {args.rate:g}\n")
            return 2
        msg = _pub_message(args)
        if isinstance(msg, str):
            sys.stderr.write(f"agv-fleet topic pub: {msg}\n")
            return 2

    with tool_node("topic") as (node, executor, stop):
        if args.cmd == "pub":
            return _pub(node, executor, args, msg, stop)
        return (_list if args.cmd == "list" else _echo)(node, executor, args, stop)


@contextlib.contextmanager
def tool_node(kind: str):
    """``(node, executor, stop)`` for a command-line tool: a private rclpy
    context, a hidden node (``_agv_fleet_<kind>_<pid>``, no parameter
    services) on a SingleThreadedExecutor, and the stop handlers of
    :mod:`agv_ros.signals` (Ctrl-C ends the tool's loop, no traceback);
    everything is shut down on exit."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from agv_ros.shm_ports import guard_zombie_ports
    from agv_ros.signals import StopSignals

    ctx = Context()
    with guard_zombie_ports():  # before the participant: off the ports a killed node left deaf
        rclpy.init(args=[], context=ctx, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node(f"_agv_fleet_{kind}_{os.getpid()}", context=ctx, start_parameter_services=False)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        try:
            with StopSignals() as stop:
                yield node, executor, stop
        finally:
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            ctx.try_shutdown()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
