"""A small node process for tests/ros/test_shm_ports.py: it subscribes to a
reliable stream and a latched topic and logs ``heard the stream and the
latched message`` once both came.

``python -m tests.ros.shm_listener`` starts it the product's way
(:func:`agv_ros.runtime.run_node`, which guards the shared-memory ports a
killed process left deaf); ``--unguarded`` calls ``rclpy.init`` directly,
as a program that does not guard would.
"""

from __future__ import annotations

import sys

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from agv_ros.runtime import run_node, spin

STREAM = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
HEARD = "heard the stream and the latched message"
LISTENING = "listening"


class Listener(Node):
    """Counts the stream's messages and logs :data:`HEARD` once 50 and the latched one came."""

    def __init__(self) -> None:
        super().__init__("shm_listener")
        self.count = 0
        self.latched = False
        self.said = False
        self.create_subscription(Twist, "/shm_probe", lambda _m: self._got(1), STREAM)
        self.create_subscription(String, "/shm_probe_latched", lambda _m: self._got(0, latched=True), LATCHED)
        self.get_logger().info(LISTENING)

    def _got(self, n: int, latched: bool = False) -> None:
        self.count += n
        self.latched = self.latched or latched
        if not self.said and self.latched and self.count >= 50:
            self.said = True
            self.get_logger().info(HEARD)


def main(argv: list[str]) -> int:
    if "--unguarded" not in argv:
        return run_node(argv, Listener, logger_name="shm_listener")
    rclpy.init(args=argv)
    node = Listener()
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    spin(ex)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
