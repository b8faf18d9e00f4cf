"""The project's QoS profiles, one definition for every node and tool.

* ``LATCHED``: map and path, reliable + transient local, depth 1, as Nav2's
  map_server publishes ``map``: a late joiner still receives the last one.
* ``STATE``: odometry and velocity commands, reliable, keep last 10
  (``STATE_WRITER``: the same with a writer history of 100, for the
  simulator's odometry).
* ``CLOCK``: /clock, reliable, keep last 10 (lock-step needs every tick).
* ``STATUS``: /diagnostics, reliable, keep last 50.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ["LATCHED", "STATE", "STATE_WRITER", "CLOCK", "STATUS"]

LATCHED = QoSProfile(
    depth=1,
    history=HistoryPolicy.KEEP_LAST,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
STATE = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
#: The simulator's odometry publishers: STATE with a deeper writer history, so a
#: reader starved of CPU (the demo's recorder, depth 1000) still gets every step;
#: each reader's own queue stays its own depth.
STATE_WRITER = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
CLOCK = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
STATUS = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
