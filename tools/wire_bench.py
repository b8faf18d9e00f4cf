"""What a per-step message costs through rclpy as a message object and as
bytes (agv_ros.cdr): the simulator's Odometry and LaserScan and a node's
Twist, 100 topics, one publisher process and one subscriber process.

    ROS_DOMAIN_ID=<n> ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \\
        .venv/bin/python tools/wire_bench.py [--rounds 200]

Prints, per message type: the publisher's wall microseconds per publish
(median over the rounds, the messages or bytes made beforehand) of a message
object and of the bytes our writers make, and the subscriber's CPU microseconds per message taken
(``time.process_time`` over the whole run, so the middleware's threads count
too) with ``raw=False`` (rclpy builds the message) and ``raw=True`` plus our
reader. Both halves run alternately in one process pair, so the machine's
load falls on both alike.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import sys
import time

import numpy as np

N_TOPICS = 100


def _messages():
    from agv_ros import cdr
    from agv_ros import conversions as cv

    rng = np.random.default_rng(0)
    stamp = cv.sec_to_time(12.35)
    odom = [cv.odometry_msg(*rng.normal(size=5), stamp, f"agv{i}/base_link") for i in range(N_TOPICS)]
    scan = [cv.laser_scan_msg(rng.uniform(0.5, 8.0, 180), stamp, f"agv{i}/base_link", -math.pi, 2 * math.pi / 180,
                              0.05, 8.0, scan_time=0.05) for i in range(N_TOPICS)]
    twist = [cv.twist_msg(*rng.normal(size=2)) for _ in range(N_TOPICS)]
    ow = [cdr.OdometryWriter(m) for m in odom]
    sw = [cdr.LaserScanWriter(m) for m in scan]
    tw = cdr.TwistWriter()

    def odom_bytes(i):
        q = odom[i].pose.pose.orientation
        p, t = odom[i].pose.pose.position, odom[i].twist.twist
        return ow[i].write(stamp.sec, stamp.nanosec, p.x, p.y, q.z, q.w, t.linear.x, t.angular.z)

    return {
        "Odometry": (odom, odom_bytes),
        "LaserScan": (scan, lambda i: sw[i].write(stamp.sec, stamp.nanosec, np.asarray(scan[i].ranges))),
        "Twist": (twist, lambda i: tw.write(twist[i].linear.x, twist[i].angular.z)),
    }


def _types():
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import LaserScan

    return {"Odometry": Odometry, "LaserScan": LaserScan, "Twist": Twist}


def _subscriber(kind: str, raw: bool, expect: int) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor

    from agv_ros import conversions as cv
    from agv_ros.qos import STATE

    read = {"Odometry": (cv.odometry_to_arrays, cv.odometry_wire_to_arrays),
            "LaserScan": (cv.laser_scan_to_arrays, cv.laser_scan_wire_to_arrays),
            "Twist": (cv.twist_to_array, cv.twist_wire_to_array)}[kind][raw]
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("wire_bench_sub", context=ctx)
    got = [0]

    def cb(m) -> None:
        read(m)
        got[0] += 1

    for i in range(N_TOPICS):
        node.create_subscription(_types()[kind], f"/wire_bench/t{i}", cb, STATE, raw=raw)
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    cpu0, deadline = None, time.monotonic() + 120.0
    while got[0] < expect and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.2)
        if cpu0 is None and got[0]:
            cpu0, first = time.process_time(), got[0]
    cpu = time.process_time() - (cpu0 or 0.0)
    print(f"{(cpu / max(got[0] - first, 1)) * 1e6:.1f}", flush=True)
    ex.shutdown()
    rclpy.shutdown(context=ctx)


def _run(kind: str, raw: bool, rounds: int) -> tuple[float, float]:
    """(publisher wall us per publish, subscriber CPU us per message)."""
    import rclpy
    from rclpy.context import Context

    from agv_ros.qos import STATE

    msgs, as_bytes = _messages()[kind]
    sub = subprocess.Popen([sys.executable, __file__, "--sub", kind, "1" if raw else "0", str(rounds * N_TOPICS)],
                           stdout=subprocess.PIPE, text=True)
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("wire_bench_pub", context=ctx)
        pubs = [node.create_publisher(_types()[kind], f"/wire_bench/t{i}", STATE) for i in range(N_TOPICS)]
        deadline = time.monotonic() + 30.0
        while not all(p.get_subscription_count() for p in pubs):
            if time.monotonic() > deadline:
                raise SystemExit("wire_bench: the subscriber did not match within 30 s")
            time.sleep(0.05)
        time.sleep(0.5)  # discovery's own traffic settles
        per = []
        for _ in range(rounds):
            data = [as_bytes(i) for i in range(N_TOPICS)] if raw else msgs
            t0 = time.perf_counter()
            for p, m in zip(pubs, data, strict=True):
                p.publish(m)
            per.append((time.perf_counter() - t0) / N_TOPICS * 1e6)
            time.sleep(0.01)  # the subscriber takes its share as in a lock-step
        out, _ = sub.communicate(timeout=150)
        return float(np.median(per)), float(out.strip().splitlines()[-1])
    finally:
        rclpy.shutdown(context=ctx)


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--sub":
        _subscriber(sys.argv[2], sys.argv[3] == "1", int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=200, help="publishes of all 100 topics per case")
    args = ap.parse_args()
    print(f"{'message':10s} {'publish: msg':>13s} {'bytes':>7s} {'take: msg':>10s} {'bytes':>7s}   (us per message)")
    for kind in ("Odometry", "LaserScan", "Twist"):
        pm, sm = _run(kind, False, args.rounds)
        pb, sb = _run(kind, True, args.rounds)
        print(f"{kind:10s} {pm:13.1f} {pb:7.1f} {sm:10.1f} {sb:7.1f}", flush=True)
    print("publish: the publisher's wall time per publish (median of the rounds; the messages and the bytes "
          "made beforehand); take: the subscriber's CPU time per message received and read (rclpy's message and "
          "agv_ros.conversions' reader, or raw=True and the wire reader), middleware threads included")


if __name__ == "__main__":
    main()
