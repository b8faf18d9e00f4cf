"""Runs recorded to MCAP (the rosbag2 default storage since Iron), readable by
Foxglove, ``ros2 bag info`` / ``ros2 bag play`` and :func:`bag_info`.

:class:`Recorder` subscribes, in an existing rclpy node, to every topic of
the graph (re-discovered every ``discover_every_s`` wall seconds; latched
topics with transient-local durability so the map and the paths are in)
and writes each message as it arrived, still serialised (CDR, ``raw``
subscriptions: no decoding cost), with the ``ros2`` MCAP profile: one
schema per message type holding its ``.msg`` definition and those of every
type it uses (``ros2msg`` encoding: the definitions joined by a line of 80
``=`` and ``MSG: pkg/Type``, read from the ``share/<pkg>/msg`` folders of
the installed message packages), one channel per topic. ``log_time`` and
``publish_time`` are the wall time of arrival (nanoseconds); the sim time
of a message is in its header.

``agv-fleet bag info FILE`` prints topics, types, message counts, the time
span and the file's size.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import re
import struct
import sys
import time
from dataclasses import dataclass

__all__ = ["BagInfo", "Recorder", "bag_info", "fleet_recorder", "main", "msg_definition"]

_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
               "uint32", "int64", "uint64", "string", "wstring"}
_SEPARATOR = "=" * 80


def _share_dirs() -> list[pathlib.Path]:
    """Where installed message packages keep ``share/<pkg>/msg``: the
    AMENT_PREFIX_PATH entries, then this interpreter's prefix (the PyPI
    wheels install into the venv)."""
    dirs = [pathlib.Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    dirs.append(pathlib.Path(sys.prefix) / "share")
    return dirs


def _msg_file(pkg: str, name: str) -> pathlib.Path:
    for d in _share_dirs():
        f = d / pkg / "msg" / f"{name}.msg"
        if f.is_file():
            return f
    raise FileNotFoundError(f"no definition of {pkg}/msg/{name} (share/{pkg}/msg/{name}.msg) under "
                            + ", ".join(str(d) for d in _share_dirs()))


def _field_types(text: str, pkg: str) -> list[tuple[str, str]]:
    """The (package, type) of every non-primitive field of a ``.msg`` text."""
    out = []
    for line in text.splitlines():
        words = line.split("#", 1)[0].split()
        if len(words) < 2:
            continue
        base = re.sub(r"\[.*\]$", "", words[0]).split("<=")[0]  # float64[36], int32[<=5], string<=10
        if base in _PRIMITIVES:  # constants (TYPE NAME=VALUE) are always primitive
            continue
        if base == "Header":
            out.append(("std_msgs", "Header"))
        elif "/" in base:
            p, _, n = base.rpartition("/")
            out.append((p.split("/")[0], n))
        else:
            out.append((pkg, base))
    return out


def msg_definition(type_name: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/msg/Type``: its ``.msg`` file,
    then each type it uses (depth first, once each) after a separator line
    and ``MSG: pkg/Type``.

    Raises
    ------
    FileNotFoundError
        When a definition is not installed.
    """
    pkg, _, name = type_name.split("/")
    main_text = _msg_file(pkg, name).read_text(encoding="utf-8")
    parts, seen = [], {(pkg, name)}
    stack = list(reversed(_field_types(main_text, pkg)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = _msg_file(*dep).read_text(encoding="utf-8")
        parts.append(f"{_SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text}")
        stack.extend(reversed(_field_types(text, dep[0])))
    return "\n".join([main_text.rstrip("\n"), *(p.rstrip("\n") for p in parts)]) + "\n"


class Recorder:
    """Record every topic the node ``node`` sees into ``path`` (see the module docstring).

    Call :meth:`subscribe` for the topics known in advance (recorded from
    their first message), :meth:`poll` from the spin loop (it discovers the
    others now and then: those are recorded from the discovery on, within
    about ``discover_every_s`` of their first publisher) and :meth:`close`
    at the end. ``exclude``: topic names, or name endings such as
    ``"_markers"``, not to record.
    """

    def __init__(self, node, path, *, discover_every_s: float = 1.0, exclude: tuple[str, ...] = ()) -> None:
        from mcap.writer import Writer

        self.node = node
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 -- closed in close()
        self._writer = Writer(self._file)
        self._writer.start(profile="ros2", library="agv-fleet")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._subs = []
        self.counts: dict[str, int] = {}
        self.skipped: dict[str, str] = {}  # topic -> why it is not recorded
        self._exclude = set(exclude)
        self._every = discover_every_s
        self._next = 0.0
        self._closed = False
        self._stamped: set[str] = set()
        self.last_stamp: dict[str, float] = {}  # stamped topics: the newest stamp recorded (s)
        self.cutoff: float | None = None  # stamped messages newer than this are not recorded

    def subscribe(self, topic: str, type_name: str, qos, *, stamped: bool = False) -> None:
        """Record ``topic`` from now on, with subscription QoS ``qos``
        (before its publishers exist: nothing of it is missed). ``stamped``:
        its messages begin with a time (a ``std_msgs/Header`` or a
        ``builtin_interfaces/Time``), read for :meth:`finish_at`."""
        if stamped:
            self._stamped.add(topic)
        if topic not in self._channels:
            self._add(topic, [type_name], qos)

    def finish_at(self, t: float) -> None:
        """End the recording of stamped topics at sim time ``t``: newer
        messages are not recorded, and :meth:`caught_up` tells when every
        stamped topic has delivered ``t`` (a loaded machine delivers them
        late: spin until then, then :meth:`close`)."""
        self.cutoff = float(t)

    def caught_up(self) -> bool:
        """Every stamped topic that delivered anything has reached :attr:`cutoff`."""
        if self.cutoff is None:
            return True
        return all(ts >= self.cutoff - 1e-9 for ts in self.last_stamp.values())

    def poll(self) -> None:
        """Subscribe to topics that appeared since the last discovery."""
        now = time.monotonic()
        if now < self._next or self._closed:
            return
        self._next = now + self._every
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self._channels or topic in self.skipped or any(topic.endswith(e) for e in self._exclude):
                continue
            self._add(topic, types)

    def _add(self, topic: str, types: list[str], qos=None) -> None:
        from agv_fleet.topic_tool import matching_qos, message_class

        if len(types) != 1:
            self.skipped[topic] = f"several types {types}"
            return
        if qos is None:
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                return  # subscribers only so far: try again at the next discovery
            qos = matching_qos(infos, depth=100)
        tname = types[0]
        try:
            cls = message_class(tname)
            if tname not in self._schemas:
                self._schemas[tname] = self._writer.register_schema(
                    name=tname, encoding="ros2msg", data=msg_definition(tname).encode("utf-8"))
        except (ValueError, FileNotFoundError) as exc:
            self.skipped[topic] = str(exc)
            self.node.get_logger().warning(f"not recording {topic}: {exc}")
            return
        cid = self._writer.register_channel(topic=topic, message_encoding="cdr", schema_id=self._schemas[tname],
                                            metadata={"offered_qos_profiles": ""})
        self._channels[topic] = cid
        self.counts[topic] = 0
        self._subs.append(self.node.create_subscription(cls, topic, self._callback(topic, cid), qos, raw=True))

    def _callback(self, topic: str, cid: int):
        stamped = topic in self._stamped

        def cb(data: bytes) -> None:
            if self._closed:
                return
            if stamped:
                stamp = _stamp_s(data)
                if self.cutoff is not None and stamp > self.cutoff + 1e-9:
                    return
                self.last_stamp[topic] = max(stamp, self.last_stamp.get(topic, -math.inf))
            t = time.time_ns()
            self._writer.add_message(channel_id=cid, log_time=t, data=data, publish_time=t,
                                     sequence=self.counts[topic])  # 0, 1, 2, ... per topic
            self.counts[topic] += 1

        return cb

    def close(self) -> None:
        """Finish the file (its summary and index); the subscriptions are destroyed."""
        if self._closed:
            return
        self._closed = True
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._writer.finish()
        self._file.close()


def _stamp_s(data: bytes) -> float:
    """The time (s) a serialised message begins with: after the 4-byte CDR
    encapsulation header (its second byte 1: little endian), int32 seconds
    and uint32 nanoseconds (``builtin_interfaces/Time``, the start of every
    ``std_msgs/Header``)."""
    sec, nsec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec + 1e-9 * nsec


def fleet_recorder(node, fleet, path) -> Recorder:
    """A :class:`Recorder` in ``node``, already subscribed to the topics of
    ``fleet`` (so their first messages are in; with
    ``node_commands(..., odom_watchers=...)`` counting it, the simulator waits
    for it before its first step); the rest (/rosout, /<leader>/blocked,
    ...) from their discovery on. Not the markers: a formation node builds
    them only for a subscriber, and recording them slowed the shipped demo
    from about 146 to 36 steps/s."""
    from rclpy.qos import QoSProfile

    from agv_ros.qos import CLOCK, LATCHED, STATE, STATUS

    def deep(q):  # the recorder must not drop a message while it writes
        return QoSProfile(depth=1000, history=q.history, reliability=q.reliability, durability=q.durability)

    rec = Recorder(node, path, exclude=("_markers",))
    rec.subscribe("/map", "nav_msgs/msg/OccupancyGrid", LATCHED)
    rec.subscribe("/clock", "rosgraph_msgs/msg/Clock", deep(CLOCK), stamped=True)
    rec.subscribe("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", deep(STATUS))
    for topic in fleet.path_topics:
        rec.subscribe(topic, "nav_msgs/msg/Path", LATCHED)
    for a in fleet.agvs:
        rec.subscribe(f"/{a.name}/odom", "nav_msgs/msg/Odometry", deep(STATE), stamped=True)
        rec.subscribe(f"/{a.name}/cmd_vel", "geometry_msgs/msg/Twist", deep(STATE))
        if fleet.setting("sim", "scan_enabled"):
            rec.subscribe(f"/{a.name}/scan", "sensor_msgs/msg/LaserScan", deep(STATE), stamped=True)
    return rec


@dataclass(frozen=True)
class BagInfo:
    """What :func:`bag_info` reads from an MCAP file's summary."""

    path: str
    size_bytes: int
    start_ns: int
    end_ns: int
    topics: dict[str, tuple[str, int]]  # topic -> (type, message count)

    @property
    def duration_s(self) -> float:
        """Span of the log times."""
        return (self.end_ns - self.start_ns) / 1e9 if self.end_ns >= self.start_ns else 0.0

    @property
    def messages(self) -> int:
        """Messages in all."""
        return sum(n for _t, n in self.topics.values())


def bag_info(path) -> BagInfo:
    """Topics, types, counts and time span of an MCAP file.

    Raises
    ------
    ValueError
        When the file is missing or not a readable MCAP file.
    """
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    p = pathlib.Path(path)
    if not p.is_file():
        raise ValueError(f"{p}: no such file")
    try:
        with open(p, "rb") as f:
            summary = make_reader(f).get_summary()
    except (McapError, OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{p}: not a readable MCAP file ({type(exc).__name__}: {exc})") from None
    if summary is None or summary.statistics is None:
        raise ValueError(f"{p}: the MCAP file has no summary (was the recording finished?)")
    st = summary.statistics
    topics = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topics[ch.topic] = (schema.name if schema else "?", int(st.channel_message_counts.get(cid, 0)))
    return BagInfo(str(p), p.stat().st_size, int(st.message_start_time), int(st.message_end_time), topics)


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet bag info FILE``; returns the exit code."""
    ap = argparse.ArgumentParser(prog="agv-fleet bag", description="inspect a recorded run (MCAP)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    info = sub.add_parser("info", help="topics, types, message counts and duration of a recording")
    info.add_argument("file")
    args = ap.parse_args(argv)
    try:
        bi = bag_info(args.file)
    except ValueError as exc:
        print(f"agv-fleet bag info: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    print(f"file:      {bi.path}\nsize:      {bi.size_bytes / 1e6:.2f} MB\n"  # noqa: T201
          f"duration:  {bi.duration_s:.2f} s (wall)\nmessages:  {bi.messages}\ntopics:    {len(bi.topics)}")
    w = max((len(t) for t in bi.topics), default=5)
    for topic, (tname, n) in sorted(bi.topics.items()):
        print(f"  {topic:<{w}}  {n:>8}  {tname}")  # noqa: T201
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
