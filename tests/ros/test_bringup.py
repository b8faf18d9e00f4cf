"""``agv-fleet up``: refuse a bad fleet before starting anything; start the
example fleet, see every node, stop them all on SIGINT with no orphan."""

from __future__ import annotations

import io
import os
import re
import signal
import sys
import time

import yaml

from agv_fleet.bringup import FleetProcessGroup
from agv_fleet.fleet import NodeSpec

from .helpers import REPO_ROOT, pid_alive, spin_until

EXAMPLE = REPO_ROOT / "agv_fleet" / "fleets" / "example.yaml"
# (name, namespace), as rclpy's get_node_names_and_namespaces returns them
EXPECTED_NODES = {("agv_sim", "/"), ("planner", "/"), ("formation", "/agv1"), ("formation", "/agv2"),
                  ("formation", "/agv3")}


def test_up_refuses_invalid_fleet_before_starting(node_processes, tmp_path):
    doc = yaml.safe_load(EXAMPLE.read_text())
    doc["agvs"][2]["start"] = [15.5, 43.5, 0.0]  # inside a shelf
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    logs = tmp_path / "logs"
    up = node_processes("agv_fleet.bringup", "up", str(bad), "--log-dir", str(logs))
    assert up.wait(20.0) == 2, up.describe()
    out = up.output()
    assert "agvs[2].start" in out and "inside a wall" in out, out
    assert "started" not in out and not logs.exists(), out


def test_up_starts_example_and_stops_all_on_sigint(ros_node, node_processes, tmp_path):
    node, ex = ros_node
    logs = tmp_path / "logs"
    up = node_processes("agv_fleet.bringup", "up", str(EXAMPLE), "--log-dir", str(logs),
                        "--domain-id", os.environ["ROS_DOMAIN_ID"], "--grace", "5")

    def nodes():
        return set(node.get_node_names_and_namespaces()) & EXPECTED_NODES

    assert spin_until(ex, lambda: nodes() == EXPECTED_NODES or up.proc.poll() is not None, 40.0), \
        f"nodes seen: {sorted(nodes())}\n{up.describe()}"
    assert up.proc.poll() is None, up.describe()
    m = re.search(r"started 5 nodes \((.*)\)", up.output())
    assert m, up.describe()
    pids = {label: int(pid) for label, pid in re.findall(r"(\S+) pid (\d+)", m.group(1))}
    assert set(pids) == {"agv_sim", "planner", "agv1/formation", "agv2/formation", "agv3/formation"}
    assert all(pid_alive(p) for p in pids.values())

    os.kill(up.pid, signal.SIGINT)  # what Ctrl-C does to the bring-up process
    assert up.wait(30.0) == 0, up.describe()
    out = up.output()
    assert "SIGINT received" in out, out
    assert not [label for label, p in pids.items() if pid_alive(p)], out
    assert re.search(r"^\[planner\] ", out, re.M), out  # node output is prefixed
    assert (logs / "planner.log").is_file() and (logs / "agv2_formation.params.yaml").is_file()


def test_process_group_prefixes_output_and_reports_a_dead_node():
    def spec(name, code):
        return NodeSpec(name=name, argv=[sys.executable, "-c", code], env=dict(os.environ))

    stream = io.StringIO()
    group = FleetProcessGroup(
        [spec("agv1/sleeper", "import time\nprint('up', flush=True)\ntime.sleep(60)"),
         spec("quitter", "print('bye', flush=True)\nraise SystemExit(3)")],
        stream=stream, grace_s=5.0)
    with group:
        pids = group.pids
        deadline_ok = group.procs["quitter"].wait(timeout=20.0) == 3
        assert deadline_ok
        assert group.poll() == [("quitter", 3)]
        assert not group.running()
        end = time.monotonic() + 20.0  # on a loaded machine the sleeper may not have printed yet
        while "[agv1/sleeper] up" not in stream.getvalue() and time.monotonic() < end:
            time.sleep(0.05)
    codes = group.procs["agv1/sleeper"].returncode, group.procs["quitter"].returncode
    assert codes == (-signal.SIGTERM, 3)
    assert not any(pid_alive(p) for p in pids.values())
    lines = stream.getvalue().splitlines()
    assert "[quitter] bye" in lines and "[agv1/sleeper] up" in lines, lines
