"""Case 11: the whole fleet over lossy UDP.

Fast DDS is forced onto UDP (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: its
default shared-memory transport would bypass the network) and the whole
fleet, monitor included (``agv-fleet demo`` on a small fleet), runs inside a
network namespace made by the test (``ip netns add``, loopback up) where
iptables drops a random ``LOSS`` fraction of every incoming UDP packet
(``-m statistic --mode random``; this kernel has no netem). The formation
must still reach the goal with a bounded formation error and no collision;
the iptables counters prove packets were really dropped.

Discovery range: inside the namespace ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is
``SUBNET`` (the namespace's only network is its own loopback, so this stays
as isolated as LOCALHOST). With ``LOCALHOST``, rmw_fastrtps configures its
own transports (shared memory + UDP on 127.0.0.1) and ignores
``FASTDDS_BUILTIN_TRANSPORTS``: measured, the nodes mapped
``/dev/shm/fastrtps_*`` segments and only ~4 000 UDP packets (discovery)
crossed iptables in a whole run, against ~28 000 with SUBNET and no
shared-memory segment at all. Multicast discovery needs ``lo`` multicast on
and a 224.0.0.0/4 route, which the fixture adds.

Reliable delivery over a lossy link: Fast DDS repairs a lost sample when the
writer's next heartbeat prompts a NACK, and its default heartbeat period is
3 s. Lock-step then stalls on almost every step (until the simulator's
``lockstep_timeout``): measured 2.1-3.2 steps/s at 5-20 % loss, the fleet
covered 8-12 s of sim time in 80 s of wall time and never arrived. The test
therefore gives the nodes a Fast DDS XML profile (``FASTRTPS_DEFAULT_
PROFILES_FILE``, :data:`LOSSY_LINK_PROFILE`: 20 ms heartbeat, immediate NACK
response) as a deployment on a lossy network would; rmw_fastrtps still
applies the ROS QoS of every topic on top of it. Measured with it: 10 % loss,
62.6 steps/s, arrived in 25.8 s wall; 20 % loss, 22.8 steps/s, 63.4 s wall;
formation error rms 0.168 m / max 0.507 m in both, the same as without loss
(lock-step waits for every message, so loss costs time, not accuracy).

Skipped, with the reason, without root, ``ip`` or ``iptables``. Marked
``slow`` (runs by default). ``AGV_PACKET_LOSS`` overrides the drop
probability (default 0.1).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys

import pytest
import yaml

from agv_common.grid import GridMap
from agv_fleet.processes import ChildProcess
from formation_planner.maps import write_nav2_map

from .helpers import REPO_ROOT, subprocess_env
from .test_faults_process import fleet_doc

#: Fast DDS profile for a lossy link: fast heartbeats so lost samples are repaired in ~20 ms.
LOSSY_LINK_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="lossy_link_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>20000000</nanosec></heartbeatPeriod>
        <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
      </times>
    </data_writer>
    <data_reader profile_name="lossy_link_reader" is_default_profile="true">
      <times>
        <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
      </times>
    </data_reader>
  </profiles>
</dds>
"""
LOSS = float(os.environ.get("AGV_PACKET_LOSS", "0.1"))
WALL_TIMEOUT_S = 80.0

pytestmark = pytest.mark.slow


def _why_not() -> str | None:
    if os.geteuid() != 0:
        return "needs root for ip netns / iptables"
    for tool in ("ip", "iptables"):
        if shutil.which(tool) is None:
            return f"{tool} not found (Debian: apt-get install iproute2 iptables)"
    return None


def _run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True, timeout=30, check=check)


@pytest.fixture
def lossy_netns():
    why = _why_not()
    if why:
        pytest.skip(why)
    name = f"agvloss{os.getpid()}"
    r = _run("ip", "netns", "add", name, check=False)
    if r.returncode != 0:
        pytest.skip(f"cannot create a network namespace: {r.stderr.strip()}")
    try:
        _run("ip", "netns", "exec", name, "ip", "link", "set", "lo", "up", "multicast", "on")
        _run("ip", "netns", "exec", name, "ip", "route", "add", "224.0.0.0/4", "dev", "lo")
        r = _run("ip", "netns", "exec", name, "iptables", "-A", "INPUT", "-p", "udp", "-m", "statistic",
                 "--mode", "random", "--probability", str(LOSS), "-j", "DROP", check=False)
        if r.returncode != 0:
            pytest.skip(f"iptables statistic match unavailable: {r.stderr.strip()}")
        # counts what got through (the DROP rule counts what did not)
        _run("ip", "netns", "exec", name, "iptables", "-A", "INPUT", "-p", "udp", "-j", "ACCEPT")
        yield name
    finally:
        _run("ip", "netns", "del", name, check=False)


def _counters(ns: str) -> dict[str, int]:
    out = _run("ip", "netns", "exec", ns, "iptables", "-L", "INPUT", "-v", "-n", "-x").stdout
    counts = {}
    for line in out.splitlines():
        m = re.match(r"\s*(\d+)\s+\d+\s+(DROP|ACCEPT)\s", line)
        if m:
            counts[m.group(2)] = int(m.group(1))
    return counts


def _fleet(tmp_path):
    rows = ["." * 16 for _ in range(16)]
    for iy in range(6, 9):  # a 3 x 3 block in the middle: the path must go round it
        rows[iy] = rows[iy][:6] + "###" + rows[iy][9:]
    write_nav2_map(GridMap.from_rows(rows), tmp_path / "block.yaml")
    doc = fleet_doc("block.yaml", goal=(12.5, 12.5), speed=0.6, wait_for_agents=40.0)
    doc["control"]["xy_goal_tolerance"] = 0.25
    p = tmp_path / "lossy_fleet.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_fleet_reaches_goal_over_lossy_udp(lossy_netns, tmp_path):
    fleet = _fleet(tmp_path)
    out = tmp_path / "demo"
    profile = tmp_path / "lossy_link.xml"
    profile.write_text(LOSSY_LINK_PROFILE)
    env = subprocess_env({"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET",
                          "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)})
    cmd = ["ip", "netns", "exec", lossy_netns, sys.executable, "-m", "agv_fleet.demo", "--fleet", str(fleet),
           "--out", str(out), "--timeout", "120", "--wall-timeout", str(WALL_TIMEOUT_S),
           "--domain-id", os.environ["ROS_DOMAIN_ID"], "--progress", "20"]
    log = tmp_path / "demo.log"
    proc = ChildProcess(cmd, env=env, cwd=REPO_ROOT, log_path=log).start()
    try:
        rc = proc.wait(WALL_TIMEOUT_S + 40.0)
    finally:
        if proc.poll() is None:
            proc.kill(10.0)  # SIGKILL of its whole process group
        proc.close()
    text = log.read_text(errors="replace")
    counts = _counters(lossy_netns)
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    info = f"rc {rc}, iptables {counts}\nsummary {summary}\n{text[-3000:]}"
    dropped, passed = counts.get("DROP", 0), counts.get("ACCEPT", 0)
    # every message really went over UDP through the lossy namespace (> 10 packets per step)
    assert passed > 10 * summary.get("steps", 1000) and dropped > 0, info
    frac = dropped / (dropped + passed)
    assert 0.5 * LOSS < frac < 1.5 * LOSS, info
    assert rc == 0, info
    assert summary["goal_reached"] is True and summary["collisions"] == 0, info
    assert summary["formation_max_error_m"] < 1.0, info
    assert summary["formation_rms_error_m"] < 0.5, info
    assert max(summary["formation_final_error_m"].values()) <= 0.3, info
    assert summary["min_wall_clearance_m"] > 0.0, info
