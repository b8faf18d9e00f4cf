"""The project's QoS profiles, one definition for every node and tool.

* ``LATCHED``: map and path, reliable + transient local, depth 1, as Nav2's
  map_server publishes ``map``: a late joiner still receives the last one.
* ``STATE``: odometry and velocity commands, reliable, keep last 10.
* ``CLOCK``: /clock, reliable, keep last 10 (lock-step needs every tick).
* ``STATUS``: /diagnostics, reliable, keep last 50.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["LATCHED", "STATE", "CLOCK", "STATUS"]

LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
STATE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
CLOCK = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
STATUS = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
