"""Does a live subscriber still hear a publisher that was SIGKILLed and
started again? (issue 14 item 4; Fast-DDS reports #5469 and #5053).

A watcher node (this process) subscribes to ``/repro`` (geometry_msgs/Twist,
reliable, depth 1000). Each round starts a publisher process (1 kHz),
waits a little, SIGKILLs it mid-stream and starts the next one; the round
fails when the watcher hears fewer than 50 messages of the new publisher
within 10 s. Prints a line per failed round and the count at the end.

Run with its own domain, e.g.::

    ROS_DOMAIN_ID=77 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python tools/shm_restart_repro.py --rounds 40
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import time


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def publisher(tag: int) -> int:
    """Publish Twist(linear.y = tag, linear.x = a counter) at 1 kHz until killed."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node(f"repro_pub_{tag}")
    pub = node.create_publisher(Twist, "/repro", _qos())
    msg = Twist()
    msg.linear.y = float(tag)

    def tick() -> None:
        msg.linear.x += 1.0
        pub.publish(msg)

    node.create_timer(0.001, tick)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print("ready", flush=True)  # noqa: T201
    while True:
        ex.spin_once(timeout_sec=0.1)


def watcher(rounds: int) -> int:
    """The watcher and the kill loop; returns the number of failed rounds."""
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor

    rclpy.init()
    node = rclpy.create_node("repro_watcher")
    heard: dict[float, int] = {}
    node.create_subscription(Twist, "/repro", lambda m: heard.__setitem__(m.linear.y, heard.get(m.linear.y, 0) + 1),
                             _qos())
    ex = SingleThreadedExecutor()
    ex.add_node(node)

    def spin(seconds: float, until=None) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.01)
            if until is not None and until():
                return True
        return until() if until is not None else True

    def start(tag: int) -> subprocess.Popen:
        p = subprocess.Popen([sys.executable, __file__, "--publisher", str(tag)], stdout=subprocess.PIPE, text=True)
        p.stdout.readline()
        return p

    fails = 0
    proc = start(0)
    try:
        spin(5.0, lambda: heard.get(0.0, 0) > 50)
        for k in range(1, rounds + 1):
            spin(0.2 + (k % 7) * 0.05)  # kill at varying moments of the stream
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc = start(k)
            if not spin(10.0, lambda k=k: heard.get(float(k), 0) > 50):
                fails += 1
                print(f"round {k}: heard {heard.get(float(k), 0)} messages of the restarted publisher", flush=True)  # noqa: T201
    finally:
        proc.kill()
        proc.wait()
    print(f"{fails} of {rounds} rounds: the watcher did not hear the restarted publisher", flush=True)  # noqa: T201
    return fails


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--publisher", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.publisher is not None:
        return publisher(args.publisher)
    return 1 if watcher(args.rounds) else 0


if __name__ == "__main__":
    sys.exit(main())
