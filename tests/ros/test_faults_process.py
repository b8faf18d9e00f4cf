"""A node process dies mid-run (real processes, lock-step, sim time).

One fleet run (simulator, planner, three formation nodes, each its own
process, started from a fleet file with :func:`agv_fleet.fleet.node_commands`)
goes through three faults in turn:

1. case 9: the planner is killed; the formation keeps its last path; the
   restarted planner plans again from the leader's pose and republishes;
   a late joiner gets the latched map and path;
2. case 8: a follower's formation node is SIGKILLed; the simulator marks it
   dead after ``dead_after_steps`` unanswered steps, brakes that AGV to a
   stop and reports it on /diagnostics; the others keep going; restarted,
   the node rejoins (the simulator waits for it again, it closes the gap,
   its command starts from standstill and changes by at most one step of
   acceleration);
3. case 10: the simulator is SIGKILLed; every formation node reports that
   its own odometry stopped and sends a zero command.

A second test checks that ``agv-fleet up`` names the process that died and
stops the others.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.qos import QoSProfile, ReliabilityPolicy

from agv_common.grid import GridMap
from agv_fleet.fleet import load_fleet, node_commands
from agv_ros.conversions import odometry_to_arrays, path_to_array, twist_to_array
from agv_ros.qos import LATCHED, STATUS
from formation_control.consensus import formation_error
from formation_planner.maps import write_nav2_map

from .helpers import pid_alive, spin_until

DT = 0.05
MAX_ACCEL = 2.0
DEAD_AFTER = 5
LEADER_SPEED = 0.3


def open_map(n: int = 40) -> GridMap:
    return GridMap.from_rows(["." * n] * n)


def fleet_doc(map_name: str, *, goal=(36.5, 36.5), speed: float = LEADER_SPEED, **sim) -> dict:
    """A three-AGV star fleet whose followers start in their slots (leader
    at (3, 3) facing +45 deg, slots (-1, +-1) in its body frame)."""
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)

    def place(sx, sy):
        return [round(3.0 + c * sx - s * sy, 4), round(3.0 + s * sx + c * sy, 4), math.pi / 4]

    return {
        "map": map_name,
        "planner": {"planner": "astar", "smooth": True, "inflation_radius": 1.5},
        "control": {"epsilon": 0.3, "desired_speed": speed, "odom_timeout_s": 0.5},
        "sim": {"mode": "lockstep", "dt": DT, "radius": 0.3, "max_accel": MAX_ACCEL, "cmd_timeout": 0.5,
                "lockstep_timeout": 0.5, "dead_after_steps": DEAD_AFTER, "wait_for_agents": 30.0,
                "diagnostics_period": 0.5, **sim},
        "agvs": [
            {"name": "agv1", "role": "leader", "start": [3.0, 3.0, math.pi / 4], "goal": list(goal)},
            {"name": "agv2", "role": "follower", "start": place(-1.0, 1.0), "slot": [-1.0, 1.0]},
            {"name": "agv3", "role": "follower", "start": place(-1.0, -1.0), "slot": [-1.0, -1.0]},
        ],
    }


def write_fleet(tmp_path, grid: GridMap | None = None, **kw) -> pathlib_like:
    write_nav2_map(grid if grid is not None else open_map(), tmp_path / "open.yaml")
    p = tmp_path / "fleet.yaml"
    p.write_text(yaml.safe_dump(fleet_doc("open.yaml", **kw)))
    return p


pathlib_like = object  # annotation helper (a pathlib.Path)


class Watch:
    """Records odometry, commands and /diagnostics of the fleet."""

    def __init__(self, node, names) -> None:
        deep = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.names = list(names)
        self.odom = {n: [] for n in names}  # (t, pose, vel)
        self.cmds = {n: [] for n in names}
        self.cmd_seq = {n: [] for n in names}  # the publisher's sequence number: 1 = a new publisher's first
        self.cmd_sent_ns = {n: [] for n in names}  # the publisher's source timestamp (system clock, ns)
        self.diags: list[DiagnosticStatus] = []
        for n in names:
            node.create_subscription(Odometry, f"/{n}/odom", self._odom_cb(n), deep)
            node.create_subscription(Twist, f"/{n}/cmd_vel", self._cmd_cb(n), deep)
        node.create_subscription(DiagnosticArray, "/diagnostics", lambda a: self.diags.extend(a.status), STATUS)

    def _cmd_cb(self, name):
        def cb(msg, info) -> None:
            self.cmds[name].append(twist_to_array(msg))
            self.cmd_seq[name].append(info["publication_sequence_number"])
            self.cmd_sent_ns[name].append(info["source_timestamp"])

        return cb

    def _odom_cb(self, name):
        def cb(msg):
            pose, vel, t = odometry_to_arrays(msg)
            self.odom[name].append((t, pose, vel))
        return cb

    def t(self, name="agv1") -> float:
        return self.odom[name][-1][0] if self.odom[name] else -1.0

    def diag(self, name_prefix: str, text: str) -> list[DiagnosticStatus]:
        return [s for s in self.diags if s.name.startswith(name_prefix) and text in s.message]

    def slot_error(self, name: str, slot) -> float:
        """Distance of ``name`` from its slot around the leader, at the latest common step."""
        lead = {round(t * 1e6): p for t, p, _ in self.odom["agv1"][-200:]}
        for t, p, _ in reversed(self.odom[name]):
            q = lead.get(round(t * 1e6))
            if q is not None:
                return float(np.hypot(*formation_error(q, p[None, :2], np.asarray(slot, float)[None])[0]))
        return math.inf


def _start(node_processes, specs, label):
    spec = next(s for s in specs if s.name == label)
    return node_processes(spec.argv[2], *spec.argv[3:])


def _fleet_running(ros_node, node_processes, tmp_path):
    """Start the test fleet (every node its own process) and wait until the
    leader drives; returns what the fault tests need."""
    node, ex = ros_node
    fleet = load_fleet(write_fleet(tmp_path))
    specs = node_commands(fleet, tmp_path / "params")
    watch = Watch(node, fleet.names)
    paths: list[Path] = []
    node.create_subscription(Path, "/leader_path", paths.append, LATCHED)
    procs = {s.name: _start(node_processes, specs, s.name) for s in specs}

    def why():
        return f"wall {time.time():.3f}, test saw t={watch.t():.2f}\n" + "\n".join(
            f"--- {label} (exit {p.proc.poll()}):\n{p.output()[-1200:]}" for label, p in procs.items())

    assert spin_until(ex, lambda: paths and watch.odom["agv1"] and watch.odom["agv1"][-1][2][0] > 0.2, 60.0), why()
    return node, ex, fleet, specs, watch, paths, procs, why


def test_node_deaths_mid_run(ros_node, node_processes, tmp_path):
    node, ex, fleet, specs, watch, paths, procs, why = _fleet_running(ros_node, node_processes, tmp_path)

    # ---- case 9: planner killed, the formation keeps its last path; restarted, it republishes
    procs["planner"].signal(signal.SIGKILL)
    procs["planner"].wait(10.0)
    t_kill, n_diags = watch.t(), len(watch.diags)
    assert spin_until(ex, lambda: watch.t() > t_kill + 3.0, 30.0), why()
    assert watch.odom["agv1"][-1][2][0] > 0.2  # still driving on the old path
    # no hold for want of a path (a hold for want of its own odometry is the wall-clock watchdog of
    # case 10: once seen when both cores were starved for 4 s by other work, not from the planner)
    assert not [s for s in watch.diags[n_diags:] if s.name == "formation: agv1" and "holding" in s.message
                and "no own odometry" not in s.message]
    n_paths = len(paths)
    procs["planner"] = _start(node_processes, specs, "planner")
    assert spin_until(ex, lambda: len(paths) > n_paths, 30.0), why()
    new = path_to_array(paths[-1])
    # planned from where the leader was after the kill (not from its start): the leader's track since the kill passes
    # through the new path's start (the watcher's view of the track lags the planner's: wait for it;
    # a polyline, as a loaded watcher may skip samples of its depth)
    def track_distance() -> float:
        since = np.array([p[:2] for t, p, _ in watch.odom["agv1"] if t >= t_kill])
        return _polyline_distance(new[0], since) if len(since) else math.inf

    assert spin_until(ex, lambda: track_distance() < 0.75, 30.0), (new[0], track_distance(), why())
    assert np.hypot(*(new[0] - fleet.leader.start[:2])) > 2.0
    np.testing.assert_allclose(new[-1], fleet.leader.goal[:2], atol=1e-9)
    late_map: list[OccupancyGrid] = []
    late_path: list[Path] = []
    node.create_subscription(OccupancyGrid, "/map", late_map.append, LATCHED)
    node.create_subscription(Path, "/leader_path", late_path.append, LATCHED)
    assert spin_until(ex, lambda: late_map and late_path, 10.0), why()
    np.testing.assert_allclose(path_to_array(late_path[0]), new)
    assert (late_map[0].info.width, late_map[0].info.height) == (40, 40)

    # ---- case 8: a follower's formation node is SIGKILLed
    assert spin_until(ex, lambda: watch.odom["agv3"][-1][2][0] > 0.2, 30.0), why()
    procs["agv3/formation"].signal(signal.SIGKILL)
    procs["agv3/formation"].wait(10.0)
    assert spin_until(ex, lambda: watch.diag("agv_sim: agent", "agv3 did not answer"), 30.0), why()
    dead_msg = watch.diag("agv_sim: agent", "agv3 did not answer")[0].message
    # the simulator counts unanswered steps: the last step agv3 answered is DEAD_AFTER steps before
    # it was declared dead (the test's own view of sim time lags, so it cannot time the kill itself)
    t_last = float(re.search(r"\(t=([0-9.]+) s\)", dead_msg).group(1)) - DEAD_AFTER * DT
    assert spin_until(ex, lambda: watch.t("agv3") > t_last + 2.0, 30.0), why()
    v_kill = max(abs(v[0]) for t, _, v in watch.odom["agv3"] if abs(t - t_last) < 1e-6)
    stop_t = next(t for t, _, v in watch.odom["agv3"] if t > t_last and v[0] == 0.0 and v[1] == 0.0)
    # braked to a stop within 0.5 s of sim time of its last command: DEAD_AFTER steps to be
    # declared dead, then braking from v_kill at MAX_ACCEL
    assert v_kill <= 0.5 and stop_t - t_last <= 0.5 + 1e-6, (dead_msg, t_last, v_kill, stop_t)
    assert all(v[0] == 0.0 for t, _, v in watch.odom["agv3"] if t >= stop_t)  # and stays stopped
    # the periodic status lists it as dead
    assert spin_until(ex, lambda: any(s.name == "agv_sim" and _kv(s, "dead") == "agv3" for s in watch.diags), 10.0)
    t_dead = watch.t()
    assert spin_until(ex, lambda: watch.t() > t_dead + 2.0, 10.0)  # the others are not held up
    # the lock-step holds nobody up (sim time went on); the leader only slows down for the
    # formation it waits for (formation feedback: agv3 stands still, ever farther from its slot)
    assert 0.0 < watch.odom["agv1"][-1][2][0] < 0.5 and watch.odom["agv2"][-1][2][0] > 0.0
    # restarted: the simulator waits for it again and it closes the gap to its slot
    restart_ns = time.time_ns()
    procs["agv3/formation"] = _start(node_processes, specs, "agv3/formation")
    assert spin_until(ex, lambda: watch.diag("agv_sim: agent", "agv3 answers again"), 60.0), why()
    gap = watch.slot_error("agv3", (-1.0, -1.0))
    assert gap > 1.0, gap  # it really fell behind
    assert spin_until(ex, lambda: watch.slot_error("agv3", (-1.0, -1.0)) < 0.5, 60.0), \
        (watch.slot_error("agv3", (-1.0, -1.0)), why())
    assert watch.odom["agv1"][-1][2][0] > 0.1, "the leader arrived too early for the test to mean anything"
    # the watcher hears the restarted node itself too (a live subscriber of a SIGKILLed and restarted
    # publisher: the pattern of issue 14 item 4's lost message)
    n3 = len(watch.cmds["agv3"])
    assert spin_until(ex, lambda: len(watch.cmds["agv3"]) > n3 + 20, 30.0), why()
    # no jump in the restarted node's command: it starts from the standing AGV and each command
    # changes by at most one step of the simulator's acceleration limit. The restarted publisher's
    # messages are those sent after the restart (source timestamp; the watcher may still have been
    # draining the old ones), and volatile, the watcher may miss its first few while discovering
    # it: the publisher's sequence number of the first one heard bounds how far it could have ramped
    first = next(i for i, t_ns in enumerate(watch.cmd_sent_ns["agv3"]) if t_ns >= restart_ns)
    seq = watch.cmd_seq["agv3"][first]
    rejoin = np.array(watch.cmds["agv3"][first:])
    assert abs(rejoin[0, 0]) <= seq * MAX_ACCEL * DT + 1e-9, (seq, rejoin[:3])
    assert np.max(np.abs(np.diff(rejoin[:, 0]))) <= MAX_ACCEL * DT + 1e-9, rejoin[:10]

    # ---- case 10: the simulator dies: every formation node, the restarted one included, stops
    # commanding motion (one zero command) and says so; nothing else dies
    n_cmds = {n: len(watch.cmds[n]) for n in fleet.names}
    procs["agv_sim"].signal(signal.SIGKILL)
    procs["agv_sim"].wait(10.0)

    def all_report():
        return all(watch.diag(f"formation: {n}", "no own odometry") for n in fleet.names)

    def all_zero():  # the test drains a backlog of commands first: wait for the last one
        return all(len(watch.cmds[n]) > n_cmds[n] and np.array_equal(watch.cmds[n][-1], [0.0, 0.0])
                   for n in fleet.names)

    # the watcher records every message (depth 1000), so on a loaded machine it may
    # still be draining thousands of older odometry/command messages: a generous bound
    assert spin_until(ex, lambda: all_report() and all_zero(), 60.0), \
        ({n: watch.cmds[n][-1] for n in fleet.names}, why())
    for n in fleet.names:
        assert "simulator gone" in procs[f"{n}/formation"].output()
    for label in ("planner", "agv1/formation", "agv2/formation", "agv3/formation"):
        assert procs[label].proc.poll() is None, procs[label].describe()  # still alive, waiting

    for p in procs.values():
        assert "Traceback" not in p.output(), p.describe()
    # nothing collided
    assert not [s for s in watch.diags if s.name == "agv_sim: collision"]


def _polyline_distance(p: np.ndarray, pts: np.ndarray) -> float:
    """Distance from point ``p`` to the polyline through ``pts`` (k, 2)."""
    if len(pts) == 1:
        return float(np.hypot(*(pts[0] - p)))
    a, b = pts[:-1], pts[1:]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    return float(np.min(np.hypot(*(a + u[:, None] * ab - p).T)))


def _kv(status: DiagnosticStatus, key: str) -> str | None:
    return next((kv.value for kv in status.values if kv.key == key), None)


def test_up_reports_the_dead_simulator_and_stops_the_rest(node_processes, tmp_path):
    """Case 10, bring-up side: with the simulator's policy ``stop-fleet``,
    ``agv-fleet up`` names the process that died, stops every other node and
    returns 1 (the default, respawn, is tested on the demo)."""
    fleet_file = write_fleet(tmp_path)
    doc = yaml.safe_load(fleet_file.read_text())
    doc["supervision"] = {"sim": {"policy": "stop-fleet"}}
    fleet_file.write_text(yaml.safe_dump(doc))
    up = node_processes("agv_fleet.bringup", "up", str(fleet_file), "--domain-id", os.environ["ROS_DOMAIN_ID"],
                        "--grace", "5")
    pids: dict[str, int] = {}

    def started():
        m = re.search(r"started 5 nodes \((.*)\)", up.output())
        if m:
            pids.update({lab: int(pid) for lab, pid in re.findall(r"(\S+) pid (\d+)", m.group(1))})
        return bool(pids) and "[agv1/formation]" in up.output() and "every AGV is connected" in up.output()

    deadline = time.monotonic() + 60.0
    while not started() and time.monotonic() < deadline and up.proc.poll() is None:
        try:
            up.wait(0.2)
        except Exception:  # noqa: BLE001 - TimeoutExpired: still running, as expected
            pass
    assert started(), up.describe()
    os.kill(pids["agv_sim"], signal.SIGKILL)
    assert up.wait(30.0) == 1, up.describe()
    out = up.output()
    assert "agv_sim exited with code -9 (policy stop-fleet); stopping the fleet" in out, out
    assert "stopped (" in out
    assert not [lab for lab, p in pids.items() if pid_alive(p)], out
    assert "Traceback" not in out
