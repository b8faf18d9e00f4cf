"""``agv-fleet demo``: the warehouse case of the paper (Figs. 8-9), headless.

Brings the fleet up with :class:`agv_fleet.bringup.FleetProcessGroup` (every
node its own process: simulator, planner, one formation node per AGV) in
lock-step, runs a monitor node in this process (every ``/<agv>/odom``,
``/leader_path``, ``/diagnostics``) until the formation has arrived or a
sim-time timeout, stops everything and writes to ``--out``:

* ``summary.json`` (keys documented in :data:`SUMMARY_KEYS`);
* ``trajectory.png``: map, planned path, every AGV's trajectory, formation
  snapshots;
* ``formation_error.png``: each follower's formation error over time;
* ``run.gif``: the run as an animation (``--no-gif``: not);
* ``run.mcap`` (``--record FILE`` elsewhere, ``--no-record`` none): every
  topic of the run (:mod:`agv_fleet.recording`), for Foxglove, ``ros2 bag``
  and ``agv-fleet bag info``.

Formation error of a follower at a step: the distance between its position
and its slot position for the leader's actual pose, as the followers aim at
it (:data:`ERROR_DEFINITION`); its oscillation figure in
:mod:`formation_control.metrics`.

Arrival: :func:`formation_control.arrival.formation_arrived` (the leader
within ``xy_goal_tolerance`` of its goal and ``yaw_goal_tolerance`` of a
goal's yaw, every follower within the same tolerance of its slot, every AGV
stopped), the rule the leader's node and
every benchmark use. Exit status 0 only if the formation arrived with no
collision; 1 otherwise; 2 for a bad fleet file; 130 when stopped by Ctrl-C
or SIGTERM (the nodes are stopped and what was recorded is written, with
``end_reason`` "interrupted (SIGINT)").
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import pathlib
import shutil
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np

__all__ = ["main", "run_demo", "SUMMARY_KEYS", "DEFAULT_FLEET", "ERROR_DEFINITION"]

#: The shipped fleet file of the paper's AGV case.
DEFAULT_FLEET = pathlib.Path(__file__).resolve().parent / "fleets" / "warehouse.yaml"
#: After the run, how long (wall s) the recording may take to receive the last step's messages.
DRAIN_S = 10.0
#: Wall seconds between two looks at the node processes (exits, restarts due) during the run.
SUPERVISE_EVERY_S = 0.05

#: What each key of summary.json means.
SUMMARY_KEYS = {
    "goal_reached": "formation_control.arrival.formation_arrived held for every formation: each leader at its goal "
                    "(and its yaw, when the goal gives one) and every follower at its slot (within "
                    "xy_goal_tolerance), all stopped",
    "collisions": "collisions reported by the simulator on /diagnostics (one report per AGV that hit something)",
    "formations": "per formation, by leader: agvs, goal_reached, arrived_s, collisions (reports naming its AGVs), "
                  "planner, path_topic, path_length_m, planning_time_s, path_received_sim_s, "
                  "time_to_goal_after_path_s, formation_rms_error_m, formation_max_error_m",
    "planner": "planner name reported by the (first formation's) planner node",
    "path_length_m": "length of the published leader path (with several formations, the sum of theirs)",
    "planning_time_s": "planner's own time for the plan, from its /diagnostics (several formations: the longest)",
    "formation_rms_error_m": "RMS over followers and steps of |x_i - D_i| (see error_definition)",
    "formation_max_error_m": "max over followers and steps of the same error",
    "formation_rms_error_after_10s_m": "the same RMS, steps after t = 10 s (start transient excluded)",
    "formation_final_error_m": "each follower's error at the last step",
    "formation_oscillation_m": "the error's part above 0.3 Hz, as a peak-to-peak amplitude (formation_control.metrics)",
    "sim_time_s": "sim time at the end",
    "path_received_sim_s": "sim time when the path reached the monitor (the leader holds until then; several "
                           "formations: the latest)",
    "time_to_goal_after_path_s": "the leader's arrival time minus path_received_sim_s (several formations: the "
                                 "longest)",
    "wall_time_s": "wall time of the whole demo, process start-up included",
    "wall_run_s": "wall time from the first odometry to the end",
    "steps": "simulator steps observed (leader odometry messages)",
    "steps_per_s": "steps / wall_run_s",
    "real_time_factor": "sim_time_s / wall_run_s",
    "arrival_s": "per AGV: first sim time at which it met its arrival tolerance",
    "min_wall_clearance_m": "smallest distance from any AGV's disc to an occupied cell",
    "min_agv_distance_m": "smallest centre distance between two AGVs (parked ones included)",
    "safety_modified_steps": "per AGV: steps in which its safety layer changed the formation law's command "
                             "(its last /diagnostics report)",
    "stalls": "stalls reported by the safety layers (a command held back for stall_time)",
    "restarts": "per node label: how often the supervisor restarted it (agv_fleet.supervision)",
    "supervision_events": "every exit, restart and give-up of a node: node, event, exit_code, sim_time_s, wall_s",
    "recording": "the MCAP file every topic was recorded to, with its message and topic counts (null: none)",
    "error_definition": "text of the formation error definition",
}

#: The formation error the demo reports (the offline runner and the bench use the same).
ERROR_DEFINITION = ("for each follower i: |x_i - D_i|, D_i its slot position for the leader's actual pose as the "
                    "followers aim at it (formation_control.arrival.desired_positions: along the leader's path with "
                    "control.frame 'path', turned with the leader's yaw with 'leader'); RMS/max over followers and "
                    "monitor steps")


def _parser() -> argparse.ArgumentParser:
    from agv_fleet.placement import add_placement_arguments

    p = argparse.ArgumentParser(prog="agv-fleet demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--fleet", default=str(DEFAULT_FLEET), help="fleet YAML (default: the shipped warehouse case)")
    p.add_argument("--out", default="out/demo", help="output directory (default out/demo)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="SIM_SECONDS",
                   help="give up after this much sim time (default 600)")
    p.add_argument("--wall-timeout", type=float, default=600.0, metavar="SECONDS",
                   help="give up after this much wall time (default 600)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else the first id in 1..101 that no other "
                        "run on this machine holds, see agv_fleet.processes.claim_domain_id)")
    p.add_argument("--progress", type=float, default=10.0, metavar="SIM_SECONDS",
                   help="sim seconds between progress lines (default 10)")
    p.add_argument("--verbose", action="store_true", help="echo the nodes' output")
    p.add_argument("--record", default=None, metavar="FILE.mcap",
                   help="record every topic to this MCAP file (default: OUT/run.mcap; read it with "
                        "agv-fleet bag info, Foxglove or ros2 bag)")
    p.add_argument("--no-record", action="store_true", help="do not record")
    p.add_argument("--no-gif", action="store_true", help="do not write the animation run.gif")
    p.add_argument("--discovery-range", default=None, choices=("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT"),
                   help="ROS_AUTOMATIC_DISCOVERY_RANGE of the monitor and every node (default: inherited, else "
                        "LOCALHOST)")
    add_placement_arguments(p, clients="the monitor and every node")
    return p


class _View:
    """What the monitor knows of one formation: its path, reference and planner report."""

    def __init__(self, form, names: list[str]) -> None:
        self.fleet = form
        self.leader_name = form.leader.name
        self.members = np.array([names.index(n) for n in form.names], dtype=int)
        self.leader = names.index(self.leader_name)  # index among every AGV
        self.li = int(np.flatnonzero(self.members == self.leader)[0])  # within members
        self.goal_pose = np.array(form.leader.goal, dtype=float)  # with the goal's yaw, when it gives one
        self.goal = self.goal_pose[:2]
        self.topic = form.path_topic
        self.frame = self.shape = None
        self.mode = "path"
        self.path = None
        self.path_t = None  # sim time of the last complete step when the path arrived
        self.planner = None
        self.path_length = None
        self.planning_time = None
        self.arrived_t = None  # first sim time formation_arrived held
        self.before_path: list[int] = []  # monitor rows recorded before its first path (time holds at 0)

    def desired(self, row: np.ndarray) -> np.ndarray:
        """Its AGVs' slot positions (k, 2) for its leader's pose in ``row``
        (the leader's own position before a path)."""
        from formation_control.arrival import desired_positions

        if self.frame is None:
            return np.repeat(row[self.leader:self.leader + 1, :2], len(self.members), axis=0)
        return desired_positions(self.frame, self.shape, row[self.leader, :3], self.mode)


class _Monitor:
    """Subscriptions and recorded data of the demo's monitor node."""

    def __init__(self, node, fleet) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from visualization_msgs.msg import MarkerArray

        from agv_ros.qos import LATCHED, STATUS

        # deep queue: the monitor must not drop a step while it computes
        deep = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)

        self.node = node
        self.fleet = fleet
        self.names = fleet.names
        self.n = len(self.names)
        self.views = [_View(f, self.names) for f in fleet.formations]
        self.view_of = {n: v for v in self.views for n in v.fleet.names}
        self.leaders = [v.leader for v in self.views]

        self.tol = float(fleet.setting("control", "xy_goal_tolerance"))
        self.yaw_tol = float(fleet.setting("control", "yaw_goal_tolerance"))
        self._partial: dict[int, np.ndarray] = {}
        self.t_rows: list[float] = []
        self.rows: list[np.ndarray] = []  # (n, 5) per complete step
        self.desired_rows: list[np.ndarray] = []  # (n, 2) per complete step, for the path of that step
        self._status: tuple[int, tuple] | None = None  # (rows, status()) of the last answer
        self.frozen = False  # set when the run ends: later odometry is not a step of it
        self.collisions: list[dict] = []
        self.arrival = {n: None for n in self.names}
        self.first_wall = None
        self.parked = np.array([a.start[:2] for a in fleet.parked], dtype=float).reshape(-1, 2)
        self.safety_points: list[tuple[float, float]] = []  # active safety constraints seen in the markers
        self.safety: dict[str, dict] = {}  # the latest safety values of each formation node's diagnostics
        for i, name in enumerate(self.names):
            node.create_subscription(Odometry, f"/{name}/odom", self._odom_cb(i), deep, raw=True)
            node.create_subscription(MarkerArray, f"/{name}/safety_markers", self._on_safety, 10)
        for v in self.views:
            node.create_subscription(Path, v.topic, self._path_cb(v), LATCHED)
        node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, STATUS)

    def _odom_cb(self, i: int):
        from agv_ros.conversions import MessageError, odometry_wire_to_arrays

        def cb(buf: bytes) -> None:  # bytes: read without rclpy's message objects (agv_ros.cdr)
            if self.frozen:
                return
            try:
                pose, vel, t = odometry_wire_to_arrays(buf)
            except MessageError:
                return
            if self.first_wall is None:
                self.first_wall = time.monotonic()
            key = round(t * 1e6)  # the stamp in microseconds identifies the step
            row = self._partial.get(key)
            if row is None:
                row = self._partial[key] = np.full((self.n, 5), np.nan)
            row[i, :3] = pose
            row[i, 3:] = vel
            if not np.isnan(row[:, 0]).any():  # every AGV's odometry of this step is in
                del self._partial[key]
                if not self.t_rows or t > self.t_rows[-1] + 1e-9:
                    self.t_rows.append(t)
                    self.rows.append(row)
                    self._check_arrival(t)
                for old in [k for k in self._partial if k < key]:  # incomplete older steps: drop
                    del self._partial[old]

        return cb

    def _path_cb(self, view: _View):
        from agv_fleet.offline import reference_frame
        from agv_ros.conversions import MessageError, path_end_yaw, path_start_yaw, path_to_array

        def cb(msg) -> None:
            try:
                view.path = path_to_array(msg)
                start_yaw, end_yaw = path_start_yaw(msg), path_end_yaw(msg)
            except MessageError:
                return
            view.frame, view.shape, view.mode = reference_frame(view.fleet, view.path, start_yaw, end_yaw)
            if view.path_t is None:
                view.path_t = self.t_rows[-1] if self.t_rows else 0.0
                for k in view.before_path:  # the followers aim at the first path's slots from the start
                    self.desired_rows[k][view.members] = view.desired(self.rows[k])
                view.before_path.clear()

        return cb

    def _on_safety(self, msg) -> None:
        for m in msg.markers:
            if m.id == 1:  # the active constraints' obstacle points
                self.safety_points.extend((p.x, p.y) for p in m.points)

    def _on_diag(self, msg) -> None:
        for st in msg.status:
            vals = {kv.key: kv.value for kv in st.values}
            if st.name.startswith("formation: ") and "stalls" in vals:
                self.safety[st.name.split(": ", 1)[1]] = vals
            if st.name == "agv_sim: collision":
                self.collisions.append({"message": st.message, **vals})
            elif st.name.endswith(": global path") and st.level in (0, b"\x00"):
                node = st.name[: -len(": global path")]  # /planner or /<leader>/planner
                view = next((v for v in self.views
                             if node == (f"/{v.fleet.namespace}/planner" if v.fleet.namespace else "/planner")),
                            self.views[0])
                view.planner = vals.get("planner")
                view.path_length = float(vals["length_m"]) if "length_m" in vals else None
                view.planning_time = float(vals["time_s"]) if "time_s" in vals else None

    def desired(self, row: np.ndarray) -> np.ndarray:
        """Every AGV's slot position (n, 2) for its leader's pose in ``row``."""
        d = np.zeros((self.n, 2))
        for v in self.views:
            d[v.members] = v.desired(row)
        return d

    def errors(self, rows: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Every follower's distance from its slot position ``desired`` (0 for
        the leaders): rows (n, 5) of one step or (steps, n, 5), desired (..., n, 2)."""
        from formation_control.arrival import slot_errors

        e = slot_errors(rows, desired)
        e[..., self.leaders] = 0.0
        return e

    def _check_arrival(self, t: float) -> None:
        from formation_control.arrival import formation_arrived, leader_arrived

        row = self.rows[-1]
        desired = self.desired(row)
        self.desired_rows.append(desired)
        for v in self.views:
            if v.frame is None:
                v.before_path.append(len(self.rows) - 1)
        err = self.errors(row, desired)
        for v in self.views:
            if self.arrival[v.leader_name] is None and leader_arrived(row[v.leader, :3], v.goal_pose, self.tol,
                                                                      self.yaw_tol):
                self.arrival[v.leader_name] = t
            if self.arrival[v.leader_name] is not None:
                for i in v.members:
                    if i != v.leader and self.arrival[self.names[i]] is None and err[i] <= self.tol:
                        self.arrival[self.names[i]] = t
            m = v.members
            if v.arrived_t is None and formation_arrived(row[m, :3], row[m, 3:], desired[m], v.li, v.goal_pose,
                                                         self.tol, self.yaw_tol):
                v.arrived_t = t

    def status(self) -> tuple[float, float, float, bool]:
        """(sim time, largest leader distance to its goal, max follower error,
        every formation has arrived), computed once per new step (the loop
        asks after every callback)."""
        if not self.rows:
            return 0.0, math.nan, math.nan, False
        if self._status is not None and self._status[0] == len(self.rows):
            return self._status[1]
        row = self.rows[-1]
        err = self.errors(row, self.desired_rows[-1])
        dist = max(float(np.hypot(*(row[v.leader, :2] - v.goal))) for v in self.views)
        out = (self.t_rows[-1], dist, float(err.max()), all(v.arrived_t is not None for v in self.views))
        self._status = (len(self.rows), out)
        return out


def _clearances(grid, traj: np.ndarray, radius: float, parked: np.ndarray) -> tuple[float, float]:
    """(min disc-to-obstacle-or-map-edge distance, min AGV centre distance,
    parked discs (M, 2) included) over a trajectory array (steps, n, 2)."""
    from agv_common.clearance import clearance

    wall = float(np.min(clearance(grid, traj.reshape(-1, 2)))) - radius
    n = traj.shape[1]
    agv = math.inf
    for i in range(n):
        for j in range(i + 1, n):
            agv = min(agv, float(np.hypot(*(traj[:, i] - traj[:, j]).T).min()))
        for p in parked:
            agv = min(agv, float(np.hypot(*(traj[:, i] - p).T).min()))
    return wall, agv


#: Frames of the run's animation (run.gif) and their rate: about 8 s whatever the run's length.
GIF_FRAMES = 80
GIF_FPS = 10


def _animation(path: pathlib.Path, grid, names: list[str], paths: list, times: np.ndarray,
               traj: np.ndarray, radius: float, parked: np.ndarray) -> None:
    """The run as a GIF (matplotlib's PillowWriter): map, planned paths, every
    AGV as a disc of its radius with the last 20 s of its track, the sim time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.collections import EllipseCollection

    fig, ax = plt.subplots(figsize=(5.0, 5.0), dpi=80)
    ext = grid.extent
    ax.imshow(grid.occupied, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
    for p in paths:
        if p is not None:
            ax.plot(p[:, 0], p[:, 1], "k--", lw=0.8)
    cmap = plt.get_cmap("tab10" if len(names) <= 10 else "tab20")
    colours = [cmap(k % cmap.N) for k in range(len(names))]
    trails = [ax.plot([], [], "-", color=c, lw=1.0)[0] for c in colours]
    d = 2.0 * radius
    discs = EllipseCollection([d] * len(names), [d] * len(names), 0.0, units="x", offsets=traj[0, :, :2],
                              offset_transform=ax.transData, facecolors=colours, edgecolors="k", linewidths=0.5)
    ax.add_collection(discs)
    for x, y in parked:
        ax.add_patch(plt.Circle((x, y), radius, facecolor="gold", edgecolor="k", lw=0.5))
    label = ax.text(0.02, 0.97, "", transform=ax.transAxes, va="top", fontsize=9,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.tight_layout()
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.05
    keep = max(1, int(round(20.0 / max(dt, 1e-6))))  # 20 s of track

    def draw(k: int):
        lo = max(0, k - keep)
        for i, line in enumerate(trails):
            line.set_data(traj[lo:k + 1, i, 0], traj[lo:k + 1, i, 1])
        discs.set_offsets(traj[k, :, :2])
        label.set_text(f"t = {times[k]:6.1f} s")
        return [*trails, discs, label]

    frames = np.unique(np.linspace(0, len(times) - 1, min(GIF_FRAMES, len(times))).astype(int))
    FuncAnimation(fig, draw, frames=frames.tolist(), blit=False).save(path, writer=PillowWriter(fps=GIF_FPS))
    plt.close(fig)


def _plots(out: pathlib.Path, grid, mon: _Monitor, times: np.ndarray, traj: np.ndarray, err: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10.5, 8))  # the legend beside the map, not over it
    ext = grid.extent
    ax.imshow(grid.occupied, origin="lower", extent=ext, cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
    several = len(mon.views) > 1
    for v in mon.views:
        if v.path is not None:
            ax.plot(v.path[:, 0], v.path[:, 1], "k--", lw=1.2,
                    label=f"planned path ({v.leader_name})" if several else "planned path (leader)")
    cmap = plt.get_cmap("tab10" if mon.n <= 10 else "tab20")
    colours = [cmap(k % cmap.N) for k in range(mon.n)]
    for i, name in enumerate(mon.names):
        c = colours[i % len(colours)]
        role = "leader" if i in mon.leaders else "follower"
        ax.plot(traj[:, i, 0], traj[:, i, 1], "-", color=c, lw=1.2, label=f"{name} ({role})")
        ax.plot(traj[0, i, 0], traj[0, i, 1], "o", color=c, ms=5)
        ax.plot(traj[-1, i, 0], traj[-1, i, 1], "s", color=c, ms=5)
    if len(times):
        for k in np.linspace(0, len(times) - 1, 8).astype(int):
            for v in mon.views:  # each formation's outline
                ax.plot(traj[k, v.members, 0], traj[k, v.members, 1], "-", color="0.4", lw=0.6)
    for j, v in enumerate(mon.views):
        ax.plot(*v.goal, "k*", ms=12, label="goal" if j == 0 else None)
        if several:
            ax.annotate(v.leader_name, v.goal, textcoords="offset points", xytext=(6, 6), fontsize=8)
    radius = float(mon.fleet.setting("sim", "radius"))
    for k, (x, y) in enumerate(mon.parked):
        ax.add_patch(plt.Circle((x, y), radius, facecolor="gold", edgecolor="k", lw=1.0, zorder=5,
                                label="parked AGV (not in the map)" if k == 0 else None))
    if mon.safety_points:
        sp = np.array(mon.safety_points)
        ax.plot(sp[:, 0], sp[:, 1], "x", color="crimson", ms=4, mew=1.0,
                label="safety layer acted (obstacle point)")
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Planned paths and AGV trajectories" if several else "Planned path and AGV trajectories")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(out / "trajectory.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(8, 3.5))
    for i, name in enumerate(mon.names):
        if i not in mon.leaders:
            ax.plot(times, err[:, i], label=name)
    ax.axhline(mon.tol, color="k", ls=":", lw=0.8, label="arrival tolerance")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("formation error (m)")
    ax.set_title("Follower distance to its slot (as the followers aim at it)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "formation_error.png", dpi=110)
    plt.close(fig)


def _planner_from_log(path: pathlib.Path) -> tuple[str | None, float | None]:
    """(planner name, planning time s) from the planner's log line, a
    fallback when its /diagnostics report was published before the monitor
    was matched."""
    import re

    try:
        text = path.read_text(errors="replace")
    except OSError:
        return None, None
    m = re.search(r"\]: (\S+): path of [\d.]+ m .* in ([\d.]+) ms", text)
    return (m.group(1), float(m.group(2)) / 1000.0) if m else (None, None)


def run_demo(fleet_path, out, *, timeout_s: float = 600.0, wall_timeout_s: float = 600.0,
             domain_id: int | None = None, progress_s: float = 10.0, verbose: bool = False,
             stream=sys.stdout, record: str | os.PathLike | None = None, gif: bool = True,
             on_step=None, discovery_range: str | None = None, launch_prefixes: Sequence[str] = (),
             discovery_server: str | None = None) -> dict:
    """Run the demo and write its outputs; returns the summary dict.
    ``record``: an MCAP file to record every topic to (None: no recording);
    ``gif``: also write the animation ``run.gif``; ``on_step(t, group,
    supervisor)``: called in the loop with the latest sim time (the chaos
    run kills nodes from it); ``discovery_range``:
    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` of the monitor and the nodes (None:
    inherited, else ``LOCALHOST``); ``launch_prefixes``: ``'PATTERNS=COMMAND'``
    rules that run nodes elsewhere (:mod:`agv_fleet.placement`);
    ``discovery_server``: ``'ADDRESS[:PORT]'``, the monitor and every node
    clients of that Fast DDS discovery server, started here when ADDRESS
    is this host's (:mod:`agv_fleet.discovery`).

    Raises
    ------
    agv_fleet.fleet.FleetError
        For an invalid fleet file (nothing is started).
    agv_fleet.placement.PlacementError
        For a launch prefix that cannot be applied (nothing is started).
    agv_fleet.discovery.DiscoveryError
        For a discovery server that cannot be used or started (no node is
        started).
    """
    import tempfile

    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from agv_fleet.bringup import FleetProcessGroup
    from agv_fleet.discovery import DiscoveryError, fleet_discovery
    from agv_fleet.fleet import load_fleet, node_commands
    from agv_fleet.placement import PlacementError, apply_launch_prefixes
    from agv_fleet.processes import child_env, claim_domain_id
    from agv_fleet.recording import fleet_recorder
    from agv_fleet.shm import clean_zombie_segments
    from agv_fleet.supervision import Supervisor
    from agv_ros.runtime import make_executor, shutdown_executor
    from agv_ros.shm_ports import guard_zombie_ports
    from agv_ros.signals import StopSignals
    from formation_control.metrics import error_figures
    from formation_planner.maps import load_map

    wall0 = time.monotonic()
    fleet = load_fleet(fleet_path)
    out = pathlib.Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if domain_id is None:  # a claimed id stays held by this process until it exits
        domain_id = int(os.environ.get("ROS_DOMAIN_ID") or claim_domain_id())
    env = child_env(domain_id=domain_id, discovery_range=discovery_range)
    say = (lambda s: print(s, file=stream, flush=True)) if stream is not None else (lambda s: None)  # noqa: T201
    workdir = tempfile.mkdtemp(prefix="agv-demo-")
    server = None
    try:
        if discovery_server is not None:
            (out / "logs").mkdir(parents=True, exist_ok=True)
            extra, server = fleet_discovery(discovery_server, out / "logs" / "discovery_server.log", say)
            env.update(extra)
        # the simulator waits for the monitor (and the recorder) too: no step goes unrecorded
        specs = node_commands(fleet, workdir, env=env, odom_watchers=2 if record is not None else 1)
        specs = apply_launch_prefixes(specs, launch_prefixes)
        if server is not None:  # before the first client
            server.start()
    except (PlacementError, DiscoveryError):
        shutil.rmtree(workdir, ignore_errors=True)
        raise
    ctx = Context()
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = env["ROS_AUTOMATIC_DISCOVERY_RANGE"]
    before = os.environ.get("ROS_DISCOVERY_SERVER")
    if "ROS_DISCOVERY_SERVER" in env:  # read when the first node makes the participant, and only then
        os.environ["ROS_DISCOVERY_SERVER"] = env["ROS_DISCOVERY_SERVER"]
    ports = guard_zombie_ports()  # before the participant (agv_ros.shm_ports)
    try:
        rclpy.init(context=ctx, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("demo_monitor", context=ctx,
                                 parameter_overrides=[Parameter("use_sim_time", value=True)])
    except BaseException:
        ports.close()
        if server is not None:
            server.stop()
        raise
    finally:
        if before is None:
            os.environ.pop("ROS_DISCOVERY_SERVER", None)
        else:
            os.environ["ROS_DISCOVERY_SERVER"] = before
    mon = _Monitor(node, fleet)
    rec = fleet_recorder(node, fleet, record) if record is not None else None
    ex = make_executor("events", context=ctx)  # far cheaper per callback than SingleThreadedExecutor
    ex.add_node(node)
    group = FleetProcessGroup(specs, stream=stream if verbose else None, log_dir=out / "logs", grace_s=5.0)
    say(f"[demo] {len(specs)} node processes, domain {domain_id}, fleet {fleet_path}")
    reason = "timeout"
    supervisor = Supervisor(group, fleet.supervision, say, lambda: mon.t_rows[-1] if mon.t_rows else None)
    # Ctrl-C / SIGTERM: stop the loop, stop the nodes, write what was recorded (no traceback)
    signals = StopSignals()
    guard = signals if threading.current_thread() is threading.main_thread() else contextlib.nullcontext()
    with guard:
        try:
            removed = clean_zombie_segments()
            if removed:
                say(f"[demo] removed {removed} Fast DDS shared-memory segment(s) left by killed processes")
            if ports.ports:
                say(f"[demo] {ports.describe()}")
            group.start()
            next_print = next_check = 0.0
            lead_label = "leader to goal" if len(mon.views) == 1 else "farthest leader to goal"
            while True:
                ex.spin_once(timeout_sec=0.05)
                if rec is not None:
                    rec.poll()
                t, dist, emax, arrived = mon.status()
                if t >= next_print and mon.rows:
                    next_print = t + progress_s
                    say(f"[demo] t={t:6.1f} s  {lead_label} {dist:6.2f} m  max formation error {emax:5.2f} m  "
                        f"(wall {time.monotonic() - wall0:5.1f} s)")
                if arrived:
                    reason = "arrived"
                    break
                if on_step is not None and mon.rows:
                    on_step(t, group, supervisor)
                if signals.requested():
                    reason = f"interrupted ({signals.received})"
                    say(f"[demo] {signals.received} received: stopping the fleet and writing what was recorded")
                    break
                if t >= timeout_s:
                    reason = f"sim-time timeout ({timeout_s:g} s)"
                    break
                if time.monotonic() - wall0 > wall_timeout_s:
                    reason = f"wall-time timeout ({wall_timeout_s:g} s)"
                    break
                if time.monotonic() >= next_check:  # the processes' exits: a waitpid each, not at every message
                    next_check = time.monotonic() + SUPERVISE_EVERY_S
                    if server is not None:
                        server.check()
                    why = supervisor.check()
                    if why:
                        reason = f"node process exited: {why}"
                        break
            mon.frozen = True  # the run's figures end here
            if rec is not None and mon.t_rows:
                # the recording ends at the same step; on a loaded machine its
                # messages arrive late: spin until they are in (at most DRAIN_S)
                rec.finish_at(mon.t_rows[-1])
                drain_until = time.monotonic() + DRAIN_S
                while not rec.caught_up() and time.monotonic() < drain_until:
                    ex.spin_once(timeout_sec=0.02)
            for _ in range(5):  # collect in-flight diagnostics
                ex.spin_once(timeout_sec=0.02)
        finally:
            wall_end_run = time.monotonic()
            group.stop()
            if rec is not None:
                rec.close()
            shutdown_executor(ex, [node])
            ctx.try_shutdown()
            ports.close()
            if server is not None:
                server.stop()
            shutil.rmtree(workdir, ignore_errors=True)  # the nodes' parameter files and the simulator's state
    wall_total = time.monotonic() - wall0

    times = np.array(mon.t_rows)
    rows = np.array(mon.rows).reshape(-1, mon.n, 5)
    desired = np.array(mon.desired_rows).reshape(-1, mon.n, 2)  # each step's, for the path of that step
    err = mon.errors(rows, desired) if len(rows) else np.zeros((0, mon.n))
    figures = error_figures(times, rows[:, :, :2], desired, mon.leaders)
    foll = [i for i in range(mon.n) if i not in mon.leaders]
    ef = err[:, foll]
    late = ef[times > 10.0] if len(times) else ef
    grid = load_map(fleet.map_yaml).grid()
    radius = float(fleet.setting("sim", "radius"))
    wall_c, agv_c = _clearances(grid, rows[:, :, :2], radius, mon.parked) if len(rows) else (math.nan, math.nan)
    t_end = float(times[-1]) if len(times) else 0.0
    run_s = wall_end_run - mon.first_wall if mon.first_wall is not None else math.nan
    n_steps = len(times)

    for v in mon.views:
        if v.planner is None:
            log = f"{v.fleet.namespace}_planner.log" if v.fleet.namespace else "planner.log"
            v.planner, v.planning_time = _planner_from_log(out / "logs" / log)
        if v.path_length is None and v.path is not None and len(v.path) > 1:
            v.path_length = float(np.sum(np.hypot(*np.diff(v.path, axis=0).T)))

    def r6(v):
        return None if v is None or not np.isfinite(v) else round(float(v), 4)

    def after_path(v: _View):
        t = mon.arrival.get(v.leader_name)
        return None if v.path_t is None or t is None else t - v.path_t

    def rms(e):
        return r6(float(np.sqrt(np.mean(e ** 2)))) if e.size else None

    per = {}
    for v in mon.views:
        own = [i for i in v.members.tolist() if i != v.leader]
        names = set(v.fleet.names)
        per[v.leader_name] = {
            "agvs": v.fleet.names,
            "goal_reached": v.arrived_t is not None,
            "arrived_s": r6(v.arrived_t),
            "collisions": sum(1 for c in mon.collisions if c.get("agent") in names),
            "planner": v.planner,
            "path_topic": v.topic,
            "path_length_m": r6(v.path_length),
            "planning_time_s": r6(v.planning_time),
            "path_received_sim_s": r6(v.path_t),
            "time_to_goal_after_path_s": r6(after_path(v)),
            "formation_rms_error_m": rms(err[:, own]),
            "formation_max_error_m": r6(float(err[:, own].max())) if err[:, own].size else None,
        }
    lengths = [v.path_length for v in mon.views]
    times_p = [v.planning_time for v in mon.views]
    received = [v.path_t for v in mon.views]
    to_goal = [after_path(v) for v in mon.views]
    summary = {
        "goal_reached": reason == "arrived",
        "end_reason": reason,
        "collisions": len(mon.collisions),
        "collision_reports": mon.collisions,
        "formations": per,
        "planner": mon.views[0].planner,
        "path_length_m": r6(sum(lengths)) if None not in lengths else None,
        "planning_time_s": r6(max(times_p)) if None not in times_p else None,
        "formation_rms_error_m": r6(float(np.sqrt(np.mean(ef ** 2)))) if ef.size else None,
        "formation_max_error_m": r6(float(ef.max())) if ef.size else None,
        "formation_rms_error_after_10s_m": r6(float(np.sqrt(np.mean(late ** 2)))) if late.size else None,
        "formation_oscillation_m": r6(figures["oscillation_m"]),
        "formation_final_error_m": {mon.names[i]: r6(float(err[-1, i])) for i in foll} if len(err) else {},
        "sim_time_s": r6(t_end),
        # lock-step runs faster than real time, so the leader's wait for its
        # path (planning_time_s of wall time) shows as this much sim time
        "path_received_sim_s": r6(max(received)) if None not in received else None,
        "time_to_goal_after_path_s": r6(max(to_goal)) if None not in to_goal else None,
        "wall_time_s": r6(wall_total),
        "wall_run_s": r6(run_s),
        "steps": n_steps,
        "steps_per_s": r6(n_steps / run_s) if run_s and np.isfinite(run_s) else None,
        "real_time_factor": r6(t_end / run_s) if run_s and np.isfinite(run_s) else None,
        "arrival_s": {k: r6(v) for k, v in mon.arrival.items()},
        "final_poses": {n: [r6(v) for v in rows[-1, i, :3]] for i, n in enumerate(mon.names)} if len(rows) else {},
        "min_wall_clearance_m": r6(wall_c),
        "min_agv_distance_m": r6(agv_c),
        "safety_modified_steps": {n: int(v.get("safety_modified_steps", 0)) for n, v in sorted(mon.safety.items())},
        "stalls": sum(int(v.get("stalls", 0)) for v in mon.safety.values()),
        "fleet": str(fleet_path),
        "restarts": dict(supervisor.restarts),
        "supervision_events": supervisor.events,
        "recording": None if rec is None else {"file": str(rec.path), "messages": sum(rec.counts.values()),
                                                "topics": len(rec.counts)},
        "domain_id": domain_id,
        "error_definition": ERROR_DEFINITION,
        "keys": SUMMARY_KEYS,
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    np.savez_compressed(out / "trajectory.npz", t=times, odom=rows, names=np.array(mon.names))
    if len(rows):
        _plots(out, grid, mon, times, rows, err)
        if gif:
            _animation(out / "run.gif", grid, mon.names, [v.path for v in mon.views], times, rows, radius,
                       mon.parked)
    ok = summary["goal_reached"] and summary["collisions"] == 0
    say(f"[demo] {'ARRIVED' if ok else 'FAILED'} ({reason}): sim {t_end:.1f} s in {wall_total:.1f} s wall "
        f"({summary['steps_per_s']} steps/s from the first odometry on), collisions {summary['collisions']}, path "
        f"{summary['path_length_m']} m by {summary['planner']}, formation error rms "
        f"{summary['formation_rms_error_m']} m / max {summary['formation_max_error_m']} m; outputs in {out}")
    return summary


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet demo`` entry point; returns the exit code."""
    from agv_fleet.discovery import DiscoveryError
    from agv_fleet.fleet import FleetError
    from agv_fleet.placement import PlacementError

    args = _parser().parse_args(argv)
    try:
        record = None if args.no_record else (args.record or pathlib.Path(args.out) / "run.mcap")
        summary = run_demo(args.fleet, args.out, timeout_s=args.timeout, wall_timeout_s=args.wall_timeout,
                           domain_id=args.domain_id, progress_s=args.progress, verbose=args.verbose,
                           record=record, gif=not args.no_gif, discovery_range=args.discovery_range,
                           launch_prefixes=args.launch_prefix, discovery_server=args.discovery_server)
    except (FleetError, PlacementError, DiscoveryError) as exc:
        print(f"agv-fleet demo: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    if summary["end_reason"].startswith("interrupted"):
        return 130  # 128 + SIGINT, the shell's convention for a run stopped by Ctrl-C
    return 0 if summary["goal_reached"] and summary["collisions"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
