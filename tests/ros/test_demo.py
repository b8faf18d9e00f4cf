"""The whole warehouse case (paper Figs. 8-9): every node in its own process,
lock-step, through ``agv-fleet demo``."""

from __future__ import annotations

import json
import os
import pathlib
import re

import numpy as np
import pytest

from agv_fleet import demo


def test_warehouse_demo_arrives_without_collision(tmp_path):
    out = tmp_path / "demo"
    rc = demo.main(["--out", str(out), "--timeout", "300", "--wall-timeout", "240",
                    "--domain-id", os.environ["ROS_DOMAIN_ID"], "--progress", "60"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 0, summary
    assert summary["goal_reached"] is True
    assert summary["collisions"] == 0
    assert summary["planner"] == "apf-aco"
    assert summary["path_length_m"] > 67.0  # longer than the straight line (67.7 m minus cell offsets)
    assert summary["formation_rms_error_m"] < 0.3
    assert summary["formation_max_error_m"] < 1.5
    assert max(summary["formation_final_error_m"].values()) <= 0.25
    assert summary["min_wall_clearance_m"] > 0.0
    assert all(v is not None for v in summary["arrival_s"].values())
    assert (out / "trajectory.png").stat().st_size > 10_000
    assert (out / "formation_error.png").stat().st_size > 5_000
    _check_recording(out / "run.mcap", summary)
    from PIL import Image

    with Image.open(out / "run.gif") as gif:  # issue 15 item 5: the run as an animation
        assert gif.n_frames == demo.GIF_FRAMES and gif.size[0] >= 300


def _check_recording(path, summary):
    """Issue 15 item 4: the run's MCAP file holds every step's odometry (decoded
    with the schemas written in it, as Foxglove and ros2 bag would) with the
    sim-time stamps of the run, and bag_info agrees with the summary."""
    from mcap_ros2.reader import read_ros2_messages

    from agv_fleet.recording import bag_info

    info = bag_info(path)
    assert summary["recording"]["file"] == str(path) and summary["recording"]["messages"] == info.messages
    assert info.topics["/agv1/odom"][0] == "nav_msgs/msg/Odometry" and info.topics["/map"][1] == 1
    assert info.topics["/leader_path"][1] >= 1 and info.topics["/agv2/scan"][1] > 0
    stamps = {}
    for m in read_ros2_messages(str(path), topics=["/agv1/odom", "/agv2/odom", "/agv3/odom"]):
        t = m.ros_msg.header.stamp
        stamps.setdefault(m.channel.topic, []).append(t.sec + 1e-9 * t.nanosec)
    for topic, ts in stamps.items():
        steps = np.unique(np.round(np.array(ts) / 0.05)).astype(int)  # step 0 is re-sent while the path is planned
        np.testing.assert_array_equal(steps, np.arange(steps[-1] + 1), err_msg=topic)  # no step missing
        assert len(steps) >= summary["steps"], topic
        np.testing.assert_allclose(ts[-1], summary["sim_time_s"], atol=0.051, err_msg=topic)


@pytest.mark.slow
def test_two_formations_head_on_both_arrive(tmp_path):
    """Two formations meet head-on in one aisle: two planners, one simulator,
    the summary per formation (agv_fleet/scenarios/head_on.yaml)."""
    out = tmp_path / "head_on"
    fleet = pathlib.Path(demo.__file__).resolve().parent / "scenarios" / "head_on.yaml"
    rc = demo.main(["--fleet", str(fleet), "--out", str(out), "--timeout", "300", "--wall-timeout", "240",
                    "--domain-id", os.environ["ROS_DOMAIN_ID"], "--progress", "60", "--no-record", "--no-gif"])
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 0, summary
    assert summary["goal_reached"] is True and summary["collisions"] == 0
    per = summary["formations"]
    assert list(per) == ["agv1", "agv4"]
    assert per["agv1"]["agvs"] == ["agv1", "agv2"] and per["agv4"]["path_topic"] == "/agv4/leader_path"
    for f in per.values():
        assert f["goal_reached"] is True and f["collisions"] == 0 and f["planner"] == "apf-aco"
        assert f["arrived_s"] <= summary["sim_time_s"]
    assert summary["min_agv_distance_m"] > 0.6
    assert (out / "logs" / "agv4_planner.log").exists()


@pytest.mark.slow
def test_ctrl_c_stops_the_demo_cleanly(tmp_path):
    """Issue 15 item 2: SIGINT while the formation drives: the demo stops its
    nodes, writes what it recorded, exits 130 (the shell's code for Ctrl-C),
    and neither it nor any node prints a traceback or a FATAL line."""
    import signal


    out = tmp_path / "demo"
    code, text = _demo_process(out, ["--progress", "5"], [(5.0, lambda proc: proc.send_signal(signal.SIGINT))])
    assert code == 130, text
    assert "SIGINT received" in text and "Traceback" not in text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["end_reason"] == "interrupted (SIGINT)" and summary["goal_reached"] is False
    assert summary["steps"] > 0
    for log in (out / "logs").glob("*.log"):
        body = log.read_text(errors="replace")
        assert "FATAL" not in body and "Traceback" not in body, (log.name, body[-2000:])


def _demo_process(out, args: list[str], acts) -> tuple[int, str]:
    """Run ``agv-fleet demo --out OUT ARGS`` as a process; at each ``(t,
    act)`` of ``acts`` (in order) wait for a progress line at sim time >= t,
    then ``act(proc)``. Returns the exit code and the whole output."""
    import subprocess
    import sys

    from agv_fleet.processes import child_env

    proc = subprocess.Popen([sys.executable, "-m", "agv_fleet", "demo", "--out", str(out),
                             "--domain-id", os.environ["ROS_DOMAIN_ID"], *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=child_env())
    lines = []
    try:
        for at, act in acts:
            for line in proc.stdout:
                lines.append(line)
                if line.startswith("[demo] t=") and float(line.split("t=")[1].split()[0]) >= at:
                    break
            else:  # its output ended first: say how, not only that the act found nothing to do
                raise AssertionError(f"the demo exited with code {proc.wait()} before sim time {at} s:\n"
                                     + "".join(lines[-80:]) + _logs_tail(out))
            act(proc)
        rest, _ = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, "".join(lines) + rest


def _logs_tail(out, chars: int = 1500) -> str:
    """The end of every node log of a demo run in ``out`` (for a failure's message)."""
    return "".join(f"\n--- {log.name}:\n{log.read_text(errors='replace')[-chars:]}"
                   for log in sorted((pathlib.Path(out) / "logs").glob("*.log")))


def _node_pid(module: str, namespace: str, domain: str) -> int | None:
    """The pid of the node process running ``module`` in ``namespace`` on ROS domain ``domain``."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            argv = pathlib.Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
            env = pathlib.Path(f"/proc/{d}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if module.encode() in argv and f"__ns:={namespace}".encode() in argv \
                and f"ROS_DOMAIN_ID={domain}".encode() in env:
            return int(d)
    return None


@pytest.mark.slow
def test_killed_nodes_and_simulator_are_respawned_and_the_formation_still_arrives(tmp_path):
    """Issue 14 items 1-3, on the shipped demo:
    SIGKILL agv2's formation node at t >= 20 s, the simulator at t >= 30 s
    and the planner at t >= 40 s while the formation drives: the supervisor
    restarts all three (the default policy). agv2 stood braked meanwhile and
    its restarted node takes up its slot from the latched path and the
    odometry; the restarted simulator goes on from its state file (no jump:
    the clock never goes backwards); the restarted planner publishes its
    saved path again (it does not plan from wherever the leader stands);
    the demo ends arrived with 0 collisions and the three restarts in its
    summary."""
    import signal

    out = tmp_path / "demo"
    domain = os.environ["ROS_DOMAIN_ID"]

    def kill(module: str, ns: str):
        def act(_proc) -> None:
            pid = _node_pid(module, ns, domain)
            assert pid is not None, f"no {module} in {ns}"
            os.kill(pid, signal.SIGKILL)

        return act

    code, text = _demo_process(out, ["--progress", "10", "--no-record", "--no-gif", "--timeout", "400"],
                               [(20.0, kill("agv_ros.formation_node", "/agv2")),
                                (30.0, kill("agv_ros.sim_node", "/")),
                                (40.0, kill("agv_ros.planner_node", "/"))])
    assert code == 0, text
    assert "[supervisor] agv2/formation exited with code -9; restarting in 0.5 s (restart 1 of 5)" in text, text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["goal_reached"] is True and summary["collisions"] == 0
    assert summary["restarts"] == {"agv2/formation": 1, "agv_sim": 1, "planner": 1}
    events = [(e["node"], e["event"], e["exit_code"]) for e in summary["supervision_events"]]
    assert events == [("agv2/formation", "exit", -9), ("agv2/formation", "restart", None),
                      ("agv_sim", "exit", -9), ("agv_sim", "restart", None),
                      ("planner", "exit", -9), ("planner", "restart", None)]
    assert summary["supervision_events"][0]["sim_time_s"] >= 20.0
    assert 30.0 <= summary["supervision_events"][2]["sim_time_s"] < 40.0
    assert summary["supervision_events"][4]["sim_time_s"] >= 40.0
    sim_log = (out / "logs" / "agv_sim.log").read_text()
    m = re.search(r"resumed from \S+ at t=([0-9.]+) s", sim_log)
    assert m and 30.0 <= float(m.group(1)) < 40.0, sim_log[-3000:]
    assert summary["sim_time_s"] > 40.0  # the run went on after the simulator's restart
    planner_log = (out / "logs" / "planner.log").read_text()  # both processes' output: the log is appended
    assert planner_log.count("apf-aco: path of ") == 1, planner_log  # planned once, by the first process
    assert "published again from" in planner_log, planner_log  # the restart published the saved path
    for agv in ("agv1", "agv3"):  # and the formation nodes kept tracking it (no new start on the same path)
        log = (out / "logs" / f"{agv}_formation.log").read_text()
        assert "the same path again on /leader_path: kept" in log, log[-3000:]
