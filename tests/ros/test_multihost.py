"""Issue 13 item 2: one fleet spread over three hosts (network namespaces on
a bridge stand in for them) gives the result it gives on one host.

Needs root for the namespaces; skipped with the reason where that is
missing. Skip it with ``-m "not slow"`` too (about 40 s).
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest
import yaml

from agv_fleet import demo
from agv_fleet.netns import VirtualHosts, unavailable_reason

SHIPPED = pathlib.Path(demo.__file__).resolve().parent / "fleets" / "warehouse.yaml"


def _short_fleet(tmp_path: pathlib.Path, hosting: dict | None = None) -> pathlib.Path:
    """The shipped fleet to a goal 8 m away, off its cell centre."""
    doc = yaml.safe_load(SHIPPED.read_text())
    doc["map"] = "warehouse"
    doc["agvs"][0]["goal"] = [7.3, 44.4]
    if hosting:
        doc["hosting"] = hosting
    path = tmp_path / ("short_hosted.yaml" if hosting else "short.yaml")
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _summary(out: pathlib.Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _three_hosts(tmp_path: pathlib.Path, common: list[str], label: str, multicast: bool,
                 placement: tuple[str, str]) -> tuple[dict, list]:
    """The demo over three hosts: the monitor and the simulator on host 0, the
    nodes ``placement[0]`` on host 1, ``placement[1]`` on host 2. With
    ``multicast`` False the hosts drop multicast and find each other through
    a discovery server on host 0 (checked by hand: without the server nothing
    is discovered there)."""
    with VirtualHosts(3, tag=f"agv{os.getpid()}{label[0]}", net=78, multicast=multicast) as hosts:
        h1, h2 = (" ".join(hosts.prefix(i)) for i in (1, 2))
        extra = [] if multicast else ["--discovery-server", f"{hosts.addresses[0]}:11811"]
        env = hosts.child_env()  # UDP only: no shared memory between the hosts
        done = subprocess.run(
            [*hosts.prefix(0), sys.executable, "-m", "agv_fleet.cli", "demo", *common, "--out", str(tmp_path / label),
             "--discovery-range", "SUBNET", *extra, "--launch-prefix", f"{placement[0]}={h1}",
             "--launch-prefix", f"{placement[1]}={h2}"],
            env=env, capture_output=True, text=True, timeout=240)
        traffic = [hosts.traffic_bytes(i) for i in range(3)]
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    return _summary(tmp_path / label), traffic


@pytest.mark.slow
def test_the_demo_over_three_hosts_gives_the_one_host_result(tmp_path):
    why = unavailable_reason()
    if why:
        pytest.skip(why)
    fleet = _short_fleet(tmp_path)
    common = ["--timeout", "200", "--wall-timeout", "150", "--progress", "100", "--no-record", "--no-gif",
              "--domain-id", os.environ["ROS_DOMAIN_ID"]]
    assert demo.main(["--fleet", str(fleet), *common, "--out", str(tmp_path / "one")]) == 0
    one = _summary(tmp_path / "one")
    # by multicast, with the followers' two formation nodes in one process (hosting); by a discovery server,
    # every node in its own process
    hosted = _short_fleet(tmp_path, {"agvs_per_process": 2})  # formation_host1: agv1, agv2; formation_host2: agv3
    runs = (("multicast", True, hosted, ("planner,formation_host1", "formation_host2")),
            ("server", False, fleet, ("planner,agv1/formation", "agv2/formation,agv3/formation")))
    for label, multicast, path, placement in runs:
        three, traffic = _three_hosts(tmp_path, ["--fleet", str(path), *common], label, multicast, placement)
        for rx, tx in traffic:  # every host sent and received the fleet's messages over its interface
            assert rx > 100_000 and tx > 100_000, (label, traffic)
        # the same plan, arrival and no collision; the run itself may differ by a step here and there: on a
        # loaded machine a follower that waited neighbour_wait_s answers with the latest odometry it has (a
        # fresh-clone run gave RMS 0.0383 m hosted over three hosts against 0.0280 m on one host)
        assert three["goal_reached"] is True and three["collisions"] == 0, label
        assert abs(three["path_length_m"] - one["path_length_m"]) <= 1e-6, label
        assert abs(three["sim_time_s"] - one["sim_time_s"]) <= 2.0, (label, three["sim_time_s"], one["sim_time_s"])
        assert abs(three["formation_rms_error_m"] - one["formation_rms_error_m"]) <= 0.05, label
    assert (tmp_path / "server" / "logs" / "discovery_server.log").exists()

def test_the_demo_refuses_a_launch_prefix_that_matches_no_node(tmp_path, capsys):
    rc = demo.main(["--out", str(tmp_path / "out"), "--no-record", "--no-gif", "--domain-id",
                    os.environ["ROS_DOMAIN_ID"], "--launch-prefix", "agv7/formation=ip netns exec host2"])
    assert rc == 2
    assert "'agv7/formation' matches no node of this fleet" in capsys.readouterr().err
    assert not (tmp_path / "out" / "summary.json").exists()
