"""Issue 14 item 4: a restarted node that hears nothing, reproduced and cured.

Fast DDS 2.14 (:mod:`agv_ros.shm_ports` explains it): a reader killed
between two messages leaves its shared-memory port looking healthy to the
writers, which keep pushing into the segment after a restarted reader on
the same port number has replaced it. The test is the writer (a 1 kHz
stream and a latched message); gdb stops the listener process at the entry
of Fast DDS's ``SharedMemGlobal::Port::wait_pop`` on its data port's
thread, and it is SIGKILLed there.

1. Started again without the guard, the listener takes the same port and
   hears nothing, while this process maps that port's removed segment (the
   defect, checked so that the test fails when a Fast DDS update removes
   it: then the guard may go).
2. Started again the product's way (:func:`agv_ros.runtime.run_node`, as
   every node of the project), it keeps off the poisoned port, says so, and
   hears both.

Skipped when gdb is missing or may not attach (ptrace not permitted).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess

import pytest
from geometry_msgs.msg import Twist
from std_msgs.msg import String

from agv_ros.shm_ports import between_messages_gdb_script

from .helpers import spin_until
from .shm_listener import HEARD, LATCHED, LISTENING, STREAM


def _deleted_ports(pid: int) -> set[int]:
    with open(f"/proc/{pid}/maps", encoding="utf-8") as f:
        return {int(m.group(1)) for line in f for m in [re.search(r"fastrtps_port(\d+) \(deleted\)$", line)] if m}


def _ports_of(pid: int) -> set[int]:
    """The shared-memory ports process ``pid`` reads (the lock files it holds open)."""
    ports = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            m = re.search(r"fastrtps_port(\d+)_el$", os.readlink(f"/proc/{pid}/fd/{fd}"))
        except OSError:
            continue
        if m:
            ports.add(int(m.group(1)))
    return ports


def _kill_between_messages(ex, proc, tmp_path) -> str:
    """SIGKILL ``proc`` with gdb at its data port's wait; the stream goes on meanwhile."""
    domain = int(os.environ["ROS_DOMAIN_ID"])
    script = tmp_path / "between.gdb"
    script.write_text(between_messages_gdb_script(domain))
    gdb = subprocess.Popen(["gdb", "-p", str(proc.proc.pid), "-batch", "-nx", "-x", str(script)],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert spin_until(ex, lambda: gdb.poll() is not None, 60.0), "gdb never stopped the listener"
    finally:
        if gdb.poll() is None:
            gdb.kill()
        out = gdb.communicate()[0]
    if "ptrace" in out and "not permitted" in out:
        pytest.skip("gdb may not attach here (ptrace not permitted)")
    hit = next((line for line in out.splitlines() if "hit Breakpoint" in line), None)
    assert hit, out[-2000:]
    proc.signal(signal.SIGKILL)  # gdb's kill, made sure
    proc.wait(10.0)
    return hit.split(" hit ")[0]


@pytest.mark.skipif(shutil.which("gdb") is None, reason="needs gdb")
def test_a_listener_killed_between_messages_is_deaf_restarted_unguarded_and_hears_the_product_way(
        ros_node, node_processes, tmp_path):
    node, ex = ros_node
    pub = node.create_publisher(Twist, "/shm_probe", STREAM)
    node.create_publisher(String, "/shm_probe_latched", LATCHED).publish(String(data="path"))
    msg = Twist()
    node.create_timer(0.001, lambda: pub.publish(msg))

    def heard(p, seconds: float) -> bool:
        return spin_until(ex, lambda: HEARD in p.output(), seconds)

    first = node_processes("tests.ros.shm_listener", "--unguarded")
    assert heard(first, 60.0), first.describe()
    first_ports = _ports_of(first.proc.pid)
    stopped = _kill_between_messages(ex, first, tmp_path)

    # 1. the defect: restarted without the guard, the listener hears nothing
    deaf = node_processes("tests.ros.shm_listener", "--unguarded")
    assert spin_until(ex, lambda: LISTENING in deaf.output(), 60.0), deaf.describe()
    why = f"killed {first_ports} at {stopped}, restarted on {_ports_of(deaf.proc.pid)}"
    assert not heard(deaf, 8.0), f"Fast DDS no longer loses a restarted reader (the guard may go?): {why}"
    orphans = _deleted_ports(os.getpid())
    assert orphans, "the writer maps no removed port segment"
    deaf.signal(signal.SIGKILL)
    deaf.wait(10.0)

    # 2. the product's way: the guard keeps it off the poisoned port
    cured = node_processes("tests.ros.shm_listener")
    assert heard(cured, 30.0), cured.describe()
    said = re.search(r"keeping off \d+ shared-memory port\(s\) .*: \[([0-9, ]+)\]", cured.output())
    assert said, cured.output()
    assert orphans <= {int(x) for x in said.group(1).split(",")}, (orphans, said.group(0))
    assert "Traceback" not in cured.output()
