"""Does a process SIGKILLed and started again still talk to the live ones?
(issue 14 item 4; Fast-DDS reports #5469 and #5053). Three patterns:

``--pattern publisher`` (default)
    A watcher node (this process) subscribes to ``/repro``
    (geometry_msgs/Twist, reliable). Each round starts a publisher process
    (1 kHz), waits a little, SIGKILLs it mid-stream and starts the next one;
    the round fails when the watcher hears fewer than 50 messages of the new
    publisher within 10 s.
``--pattern subscriber``
    This process publishes ``/repro`` at 1 kHz and a latched (transient
    local) std_msgs/String, as the simulator and the planner do for a
    formation node. Each round SIGKILLs the subscriber process while it
    receives, waits 0, 2, 4, 6 or 8 s and starts a new one; the round fails
    when the new one has not heard the latched message and 50 of the stream
    within 10 s.

``--pattern between-messages``
    As ``subscriber``, but the subscriber is killed at a chosen moment:
    stopped by gdb when the receive thread of its user-data port enters
    Fast DDS's ``SharedMemGlobal::Port::wait_pop`` (it has handled a
    message and is about to wait for the next;
    :func:`agv_ros.shm_ports.between_messages_gdb_script`) and SIGKILLed
    there, then started again at once. Fails every round on Fast DDS 2.14 (the new
    subscriber takes the killed one's port number and hears nothing: see
    :mod:`agv_ros.shm_ports`); each line names the ports the publisher maps
    that were removed. ``--guard``: the new subscriber calls
    :func:`agv_ros.shm_ports.guard_zombie_ports` before ``rclpy.init``, as
    this project's nodes do. Needs gdb.

Prints a line per failed round (every round for ``between-messages``) and
the count at the end. Run with its own domain, e.g.::

    ROS_DOMAIN_ID=77 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python tools/shm_restart_repro.py --rounds 40
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time


def _round(ok: bool, failure: str) -> int:
    """1 (and the failure printed) for a failed round, else 0."""
    if not ok:
        print(failure, flush=True)  # noqa: T201
    return 0 if ok else 1


def _end(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait()


def _summary(fails: int, rounds: int, what: str) -> int:
    print(f"{fails} of {rounds} rounds: {what}", flush=True)  # noqa: T201
    return fails


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _latched():
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def subscriber(guard: bool = False) -> int:
    """Subscribe to the stream and the latched topic; print "heard" once both
    came (``guard``: hold the zombie ports first, :mod:`agv_ros.shm_ports`)."""
    if guard:
        from agv_ros.shm_ports import guard_zombie_ports

        held = guard_zombie_ports()
        print(f"guarding ports {list(held.ports)}", flush=True)  # noqa: T201
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("repro_sub")
    got = {"stream": 0, "latched": False}
    node.create_subscription(Twist, "/repro", lambda _m: got.__setitem__("stream", got["stream"] + 1), _qos())
    node.create_subscription(String, "/repro_latched", lambda _m: got.__setitem__("latched", True), _latched())
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    print("ready", flush=True)  # noqa: T201
    said = False
    while True:
        ex.spin_once(timeout_sec=0.05)
        if not said and got["latched"] and got["stream"] > 50:
            said = True
            print("heard", flush=True)  # noqa: T201


def deleted_ports(pid: int) -> list[str]:
    """Shared-memory ports process ``pid`` maps that were removed (the
    orphans of :mod:`agv_ros.shm_ports`)."""
    try:
        with open(f"/proc/{pid}/maps", encoding="utf-8", errors="replace") as f:
            return sorted({m.group(1) for line in f
                           for m in [re.search(r"/dev/shm/(fastrtps_port\d+) \(deleted\)", line)] if m})
    except OSError:
        return []


def subscriber_rounds(rounds: int, *, between_messages: bool = False, guard: bool = False) -> int:
    """The publisher side and the kill loop of ``--pattern subscriber`` and
    ``between-messages``; returns the failed rounds."""
    import queue
    import threading

    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    rclpy.init()
    node = rclpy.create_node("repro_pub")
    pub = node.create_publisher(Twist, "/repro", _qos())
    node.create_publisher(String, "/repro_latched", _latched()).publish(String(data="path"))
    msg = Twist()
    node.create_timer(0.001, lambda: pub.publish(msg))
    ex = SingleThreadedExecutor()
    ex.add_node(node)

    def start():
        cmd = [sys.executable, __file__, "--run-subscriber"] + (["--guard"] if guard else [])
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
        lines: queue.Queue = queue.Queue()
        threading.Thread(target=lambda: [lines.put(x.strip()) for x in p.stdout], daemon=True).start()
        return p, lines

    said: list[str] = []  # the subscriber's other lines ("guarding ports [...]")

    def heard(lines, seconds: float) -> bool:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.005)
            try:
                line = lines.get_nowait()
            except queue.Empty:
                continue
            if line == "heard":
                return True
            said.append(line)
        return False

    fails = 0
    script = tempfile.NamedTemporaryFile("w", suffix=".gdb")  # noqa: SIM115 (closed in finally)
    if between_messages:
        from agv_ros.shm_ports import between_messages_gdb_script

        script.write(between_messages_gdb_script(int(os.environ.get("ROS_DOMAIN_ID") or 0)))
        script.flush()
    proc, lines = start()
    try:
        heard(lines, 20.0)
        for k in range(rounds):
            wait = 0.0 if between_messages else (k % 5) * 2.0
            if between_messages:  # the publisher keeps publishing while gdb waits for the moment
                gdb = subprocess.Popen(["gdb", "-p", str(proc.pid), "-batch", "-nx", "-x", script.name],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                end = time.monotonic() + 30.0
                while gdb.poll() is None and time.monotonic() < end:
                    ex.spin_once(timeout_sec=0.005)
                _end(gdb)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            end = time.monotonic() + wait
            while time.monotonic() < end:
                ex.spin_once(timeout_sec=0.005)
            proc, lines = start()
            ok = heard(lines, 10.0)
            fails += _round(ok, f"round {k} (restarted after {wait:g} s): the new subscriber heard nothing; "
                            f"the publisher maps removed ports {deleted_ports(os.getpid())}")
            if ok and between_messages:
                print(f"round {k}: heard; the publisher maps removed ports {deleted_ports(os.getpid())}; "  # noqa: T201
                      f"the new subscriber said {[x for x in said if x.startswith('guarding')][-1:]}", flush=True)
    finally:
        _end(proc)
        script.close()
    return _summary(fails, rounds, "the restarted subscriber heard nothing")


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
            ok = spin(10.0, lambda k=k: heard.get(float(k), 0) > 50)
            fails += _round(ok, f"round {k}: heard {heard.get(float(k), 0)} messages of the restarted publisher")
    finally:
        _end(proc)
    return _summary(fails, rounds, "the watcher did not hear the restarted publisher")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--rounds", type=int, default=40)
    p.add_argument("--pattern", choices=("publisher", "subscriber", "between-messages"), default="publisher")
    p.add_argument("--guard", action="store_true", help="the restarted subscriber guards the zombie ports first")
    p.add_argument("--publisher", type=int, default=None, help=argparse.SUPPRESS)
    p.add_argument("--run-subscriber", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.publisher is not None:
        return publisher(args.publisher)
    if args.run_subscriber:
        return subscriber(args.guard)
    if args.pattern == "publisher":
        fails = watcher(args.rounds)
    else:
        fails = subscriber_rounds(args.rounds, between_messages=args.pattern == "between-messages", guard=args.guard)
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
