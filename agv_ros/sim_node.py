"""ROS 2 node ``agv_sim``: the fleet simulator (wiring of
:mod:`agv_sim.kinematics` and the lock-step bookkeeping
:class:`agv_sim.lockstep.LockstepBarrier`; parameters are the rows of
:data:`agv_ros.schemas.SIM`).

Publishes ``/clock`` (rosgraph_msgs/Clock), ``/<agv>/scan``
(sensor_msgs/LaserScan, frame ``<agv>/base_link``, unless
``scan_enabled`` is false), ``/<agv>/odom`` (nav_msgs/Odometry, frame
``map``, child ``<agv>/base_link``) and ``/diagnostics``; subscribes
``/<agv>/cmd_vel`` (geometry_msgs/Twist). Every step calls
:func:`agv_sim.kinematics.step` once and, when a scan is due,
:func:`agv_sim.scan.scan_ranges` once for every AGV; those are the only
algorithms here.

Parked obstacles (``parked_names`` / ``parked_poses``) are discs of the AGV
radius appended after the AGVs in the fleet state, pre-stopped
(:func:`agv_sim.kinematics.make_state`): they never move, an AGV touching
one stops (logged and reported naming the parked obstacle), every scan
sees them, and they have no topics and are never waited for.

Modes
-----
``lockstep`` (default)
    At step k the node publishes ``/clock = t_k``, then every AGV's
    odometry, then (when a scan is due) it casts and publishes every AGV's
    scan, all stamped ``t_k``, then waits for one ``cmd_vel`` from every live
    AGV. The odometry goes first so that the formation nodes compute their
    laws (which need their neighbours' odometry, not the scans) while the
    scans are cast; a node answers once its scan of step k is in
    (:meth:`agv_ros.formation_node.FormationNode.scan_ready`). The
    step is advanced *inside the callback of the last command that completes
    the step* (no thread, no sleep, no timer tick between the last answer
    and the next publish), so the fleet runs as fast as the nodes answer. A
    steady-clock watchdog timer advances the step anyway when
    ``lockstep_timeout`` wall seconds pass without every answer; the missing
    AGVs keep their last command, which ages and brakes them once it is
    older than ``cmd_timeout`` seconds of sim time. An AGV that misses
    ``dead_after_steps`` consecutive steps is marked dead (no longer waited
    for, braked, reported on /diagnostics); its next command revives it.
``realtime``
    A steady-clock timer steps every ``dt / real_time_factor`` wall seconds
    with whatever commands have arrived.

A command that is not finite (NaN/Inf in any Twist field) is dropped: it
counts as the AGV's answer for the step but the AGV brakes
(``kinematics.step`` treats the NaN row as no command). Collisions are logged
(WARN: which AGV, what it hit, where, when) and reported on /diagnostics.

Start-up waits up to ``wait_for_agents`` wall seconds for every AGV's
``cmd_vel`` publisher and ``odom`` subscriber to be matched before the first
publish, so that no node misses step 0. With ``hold_until_path`` naming
latched nav_msgs/Path topics (the demo uses ``/leader_path``; a fleet of
several formations one per leader), time then stands still at t = 0 (step 0
re-published every ``hold_republish`` wall seconds, so the planners can read
the leaders' starts) until a path has arrived on each and, in lock-step,
every AGV has answered step 0 (a leader answers it only once it has its own
path, which may come later than the simulator's copy; after
``wait_for_agents`` wall seconds time runs without the missing answers): a
lock-step run is much faster than real time, and the planner's wall time
would otherwise pass as tens of seconds of sim time with the leader waiting.
"""

from __future__ import annotations

if __name__ == "__main__":  # run as a program: stop signals are caught from here on (agv_ros.signals)
    from agv_ros.signals import install_early

    install_early()

import argparse
import math
import os
import re
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import LaserScan

from agv_common.errors import MapError, ParameterError
from agv_common.schema import ParamError
from agv_ros.cdr import LaserScanWriter, OdometryWriter
from agv_ros.conversions import (
    MessageError,
    diagnostic_array,
    laser_scan_msg,
    odometry_msg,
    sec_to_time,
    twist_wire_to_array,
)
from agv_ros.params import declare, on_set, values
from agv_ros.qos import CLOCK, LATCHED, STATE, STATE_WRITER, STATUS
from agv_ros.runtime import EXECUTORS, run_node
from agv_ros.schemas import SIM, SimSettings
from agv_sim import kinematics
from agv_sim.checkpoint import StateWriter, read_state
from agv_sim.collisions import Collision, agv_overlaps, collision_map_for
from agv_sim.errors import SimParameterError
from agv_sim.lockstep import LockstepBarrier
from agv_sim.scan import ScanSchedule, scan_map_for, scan_ranges
from formation_planner.maps import load_map

__all__ = ["SimNode", "SimNodeError", "main"]


class SimNodeError(ParameterError):
    """The simulator's parameters are invalid (the node refuses to start)."""


def _named_start_error(msg: str, agents: list[str], parked: list[str], resumed: bool = False) -> ParamError:
    """The start check's error (:func:`agv_sim.kinematics.make_state`) with
    fleet state indices replaced by names, blamed on ``state_file`` for a
    resumed state, else on ``parked_poses`` when it names a parked obstacle,
    else on ``start_poses``."""
    n = len(agents)
    blame = "start_poses"

    def label(i: int) -> str:
        nonlocal blame
        if i < n:
            return f"AGV {agents[i]}"
        blame = "parked_poses"
        return f"parked obstacle {parked[i - n]}"

    def sub(m: re.Match) -> str:
        first = label(int(m.group(1)))
        return first if m.group(2) is None else f"{first} and {label(int(m.group(2)))}"

    named = re.sub(r"\bAGVs? (\d+)(?: and (\d+))?", sub, msg)
    return ParamError("state_file", f"the saved state does not fit the map: {named}") if resumed \
        else ParamError(blame, named)


class SimNode(Node):
    """The simulator node (see the module docstring).

    Parameters
    ----------
    **kwargs
        Passed to :class:`rclpy.node.Node` (``context``,
        ``parameter_overrides``, ``namespace``...).

    Raises
    ------
    SimNodeError
        When a parameter is invalid; the reason is logged first.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("agv_sim", **kwargs)
        try:
            declare(self, SIM)
            self._configure(SIM.configure(values(self, SIM)))
        except (ParameterError, MapError) as exc:
            self.get_logger().error(f"refusing to start: {exc}")
            raise SimNodeError(str(exc)) from None
        self.add_on_set_parameters_callback(on_set(SIM, self._apply))

    # ------------------------------------------------------------ set-up
    def _configure(self, cfg: SimSettings) -> None:
        self.cfg = cfg.config
        map_yaml = cfg.map_yaml.strip()
        self.grid = None if map_yaml.lower() in ("", "none") else load_map(map_yaml).grid()
        self.cmap = collision_map_for(self.grid, self.cfg.radius_m) if self.grid is not None else None
        agents = list(cfg.agents)
        parked = list(cfg.parked_names)
        n = len(agents)
        # the fleet state: the AGVs, then the parked obstacles (pre-stopped AGVs)
        poses = np.vstack([cfg.start_poses, cfg.parked_poses])
        stopped = np.arange(poses.shape[0]) >= n
        t0, vel, saved = 0.0, None, None
        self.state_file = cfg.state_file
        if cfg.resume and not self.state_file:
            raise ParamError("resume", "needs a state_file to resume from")
        if cfg.resume and os.path.exists(self.state_file):
            # a restarted simulator: go on from the last state published (agv_sim.checkpoint)
            saved = read_state(self.state_file, agents, parked)
            if saved is not None:
                poses, vel, stopped, t0 = saved.pose, saved.vel, saved.stopped | stopped, saved.t_s
        if cfg.resume and saved is None:
            self.get_logger().warning(f"resume: {self.state_file} holds no state yet (the run had not stepped): "
                                      f"starting from the start poses")
        try:
            self.state = kinematics.make_state(poses, t_s=t0, vel=vel, check=self.cmap, cfg=self.cfg,
                                               stopped=stopped)
            if self.cmap is None and saved is None and stopped.any():  # no map, no check: keep parked discs clear
                ov = agv_overlaps(poses[:, :2], self.cfg.radius_m, np.flatnonzero(stopped))
                if ov.any():
                    k, j = (int(v) for v in np.argwhere(ov)[0])
                    i = n + k
                    raise SimParameterError(f"AGVs {min(i, j)} and {max(i, j)} overlap: centre distance "
                                            f"{np.hypot(*(poses[i, :2] - poses[j, :2])):.3f} m < 2 * radius = "
                                            f"{2 * self.cfg.radius_m} m")
        except SimParameterError as exc:
            raise _named_start_error(str(exc), agents, parked, resumed=saved is not None) from None

        self.agents = agents
        self.parked = parked
        self.mode = cfg.mode
        self.n = n
        self.n_total = poses.shape[0]
        self.lockstep_timeout = cfg.lockstep_timeout
        self.rtf = cfg.real_time_factor
        self.diag_period = cfg.diagnostics_period
        self.wait_for_agents = cfg.wait_for_agents
        self.min_odom_subs = list(cfg.odom_subscribers)

        # command buffers: last command and the sim time it was received; the lock-step bookkeeping
        self._cmd = np.zeros((self.n_total, 2))
        self._cmd_t = np.full(self.n_total, -math.inf)  # the parked ones never get a command
        self.barrier = LockstepBarrier(n, cfg.dead_after_steps)
        self._running = False
        self._stepping = False
        self._published_wall = 0.0
        # counters
        self.n_collisions = saved.n_collisions if saved else 0
        self.n_invalid_cmds = 0
        self.n_lockstep_timeouts = 0
        self.n_steps = saved.n_steps if saved else 0
        self._written_step = -1  # the step last written to state_file
        self._state_writer = None
        if self.state_file:
            try:
                self._state_writer = StateWriter(self.state_file, agents, parked)
            except OSError as exc:
                raise ParamError("state_file", f"{self.state_file} cannot be written ({exc})") from None
            self._save_state()  # at once: a resumed state is never without a copy on disk
        self.collisions: list[Collision] = []
        self._last_invalid_log = -math.inf
        self._wall_start = 0.0
        self._next_diag_t = 0.0

        # one publisher / subscription per AGV, pre-built messages
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATUS)
        self._odom_pubs = [self.create_publisher(Odometry, f"/{a}/odom", STATE_WRITER) for a in agents]
        # every odometry sent as bytes (agv_ros.cdr): a template per AGV, stamp, pose and twist filled
        self._odom_wire = [OdometryWriter(odometry_msg(0.0, 0.0, 0.0, 0.0, 0.0, sec_to_time(0.0), f"{a}/base_link"))
                           for a in agents]
        self._clock_msg = ClockMsg()
        self._setup_scan(cfg)
        self._cmd_subs = [
            self.create_subscription(Twist, f"/{a}/cmd_vel", self._cmd_callback(i), STATE, raw=True)
            for i, a in enumerate(agents)
        ]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "realtime":
            period = self.cfg.dt_s / self.rtf
        else:
            period = min(0.02, self.lockstep_timeout / 4.0)
        self._timer = self.create_timer(period, self._on_timer, clock=steady)
        self._init_wall = time.monotonic()
        self._waiting_paths = set(cfg.hold_until_path)  # topics with no path yet
        self._holding = bool(self._waiting_paths)
        self._paths_in_wall = math.inf  # when the last of them came in (wall)
        self._hold_republish = cfg.hold_republish
        self._path_subs = [self.create_subscription(Path, topic, self._on_hold_path(topic), LATCHED)
                           for topic in cfg.hold_until_path]
        if saved is not None:
            self.get_logger().warning(
                f"resumed from {self.state_file} at t={saved.t_s:.3f} s (step {saved.n_steps}, "
                f"{int(saved.stopped[:n].sum())} AGVs stopped by collisions, {saved.n_collisions} collisions "
                f"so far); lost: the commands in flight (every AGV brakes until its node answers), the "
                f"collision list, the dead marks of lock-step")
        self.get_logger().info(
            f"{n} AGVs, {len(parked)} parked, dt {self.cfg.dt_s} s, mode {self.mode}, map {map_yaml or '(none)'}, "
            f"scans {self._scan_summary()}; waiting up to "
            f"{self.wait_for_agents} s for every AGV's cmd_vel publisher and odom subscriber")

    def _setup_scan(self, cfg: SimSettings) -> None:
        """Scan publishers and pre-built messages (one per AGV, none for parked)."""
        self.scan_enabled = cfg.scan_enabled
        self.scan_cfg = cfg.scan
        self.n_scans = 0
        self._scan_pubs: list = []
        if not self.scan_enabled:
            return
        sc = self.scan_cfg
        self.smap = scan_map_for(self.grid) if self.grid is not None else None
        self._scan_rng = np.random.default_rng(cfg.scan_seed)
        self._scan_schedule = ScanSchedule(sc.period_s, self.state.t_s)
        self._scan_self = np.arange(self.n)
        self._scan_pubs = [self.create_publisher(LaserScan, f"/{a}/scan", STATE) for a in self.agents]
        # every scan sent as bytes (agv_ros.cdr): a template per AGV, its stamp and ranges filled
        self._scan_writers = [
            LaserScanWriter(laser_scan_msg(np.full(sc.n_beams, np.inf), sec_to_time(0.0), f"{a}/base_link",
                                           sc.angle_min_rad, sc.angle_increment_rad, sc.range_min_m, sc.range_max_m,
                                           scan_time=sc.scan_time_s(self.cfg.dt_s)))
            for a in self.agents]
        self._scan_stamp: tuple[int, int] | None = None  # (sec, nanosec) of the scans in _scan_wire
        self._scan_wire: list[bytes] = []

    def _scan_summary(self) -> str:
        if not self.scan_enabled:
            return "off"
        sc = self.scan_cfg
        every = f"every {sc.period_s:g} s" if sc.period_s > 0 else "every step"
        return (f"{sc.n_beams} beams over {math.degrees(sc.fov_rad):.0f} deg, {sc.range_min_m:g}-{sc.range_max_m:g} m, "
                f"noise {sc.noise_std_m:g} m, {every}")

    def _publish_scans(self, st: kinematics.FleetState, stamp: Time) -> None:
        """Every AGV's scan of the state ``st`` when one is due (a re-published
        step re-sends the same scans; see :class:`agv_sim.scan.ScanSchedule`)."""
        if self._scan_schedule.due(st.t_s):
            ranges = scan_ranges(st.pose[:self.n], st.pose[:, :2], self.cfg.radius_m, self.smap, self.scan_cfg,
                                 rng=self._scan_rng, self_index=self._scan_self)
            self.n_scans += 1
            self._scan_stamp = (stamp.sec, stamp.nanosec)
            self._scan_wire = [w.write(stamp.sec, stamp.nanosec, row)
                               for w, row in zip(self._scan_writers, ranges, strict=True)]
        elif self._scan_stamp != (stamp.sec, stamp.nanosec):
            return  # not due, and not a re-publication of the last scanned step
        for pub, buf in zip(self._scan_pubs, self._scan_wire, strict=True):
            pub.publish(buf)

    def _apply(self, changes: dict) -> None:
        """Run-time changes of the settable parameters (already checked by the schema)."""
        if "real_time_factor" in changes:
            self.rtf = float(changes["real_time_factor"])
            if self.mode == "realtime":
                self._timer.timer_period_ns = int(self.cfg.dt_s / self.rtf * 1e9)
        if "lockstep_timeout" in changes:
            self.lockstep_timeout = float(changes["lockstep_timeout"])
        if "diagnostics_period" in changes:
            self.diag_period = float(changes["diagnostics_period"])
        if "dead_after_steps" in changes:
            self.barrier.dead_after_steps = int(changes["dead_after_steps"])

    @property
    def dead_after(self) -> int:
        """Consecutive unanswered steps after which an AGV is no longer waited for."""
        return self.barrier.dead_after_steps

    # ------------------------------------------------------------ callbacks
    def _cmd_callback(self, i: int):
        def cb(buf: bytes) -> None:
            self._on_cmd(i, buf)

        return cb

    def _on_cmd(self, i: int, buf: bytes) -> None:
        try:
            self._cmd[i] = twist_wire_to_array(buf)
        except MessageError as exc:
            self._cmd[i] = math.nan  # kinematics.step brakes a non-finite command
            self.n_invalid_cmds += 1
            now = time.monotonic()
            if now - self._last_invalid_log > 1.0:
                self._last_invalid_log = now
                self.get_logger().warning(
                    f"dropped a non-finite cmd_vel from {self.agents[i]} ({exc}); it brakes "
                    f"[{self.n_invalid_cmds} dropped so far]")
        self._cmd_t[i] = self.state.t_s
        ans = self.barrier.answer(i)
        if ans.revived:
            self.get_logger().info(f"{self.agents[i]} answers again: waiting for it from the next step")
            self._publish_diag("agv_sim: agent", "OK", f"{self.agents[i]} answers again",
                               {"agent": self.agents[i]})
        if ans.completes and self._running and self.mode == "lockstep" and not self._stepping:
            if not self._holding:
                self._advance()
            elif not self._waiting_paths:  # the paths were in; this was the last answer to step 0
                self._end_hold(f"every AGV answered step 0 {time.monotonic() - self._paths_in_wall:.2f} s after "
                               "the last path")

    def _on_hold_path(self, topic: str):
        def cb(msg: Path) -> None:
            if not self._holding or topic not in self._waiting_paths:
                return
            self._waiting_paths.discard(topic)
            if self._waiting_paths:
                self.get_logger().info(f"path on {topic} received ({len(msg.poses)} poses); still waiting for "
                                       f"{', '.join(sorted(self._waiting_paths))}")
                return
            self._paths_in_wall = time.monotonic()
            got = (f"path on {topic} received ({len(msg.poses)} poses) after "
                   f"{self._paths_in_wall - self._init_wall:.2f} s wall")
            if self.mode != "lockstep" or (self._running and self.barrier.complete):
                self._end_hold(got)
            else:  # a leader answers step 0 once it has its own path (FormationNode.waits_for_path)
                self.get_logger().info(f"{got}; time stands still until every AGV has answered step 0")

        return cb

    def _end_hold(self, why: str) -> None:
        """Let time run from t = 0 (a lock-step simulator steps at once)."""
        self._holding = False
        self.get_logger().info(f"{why}: time runs from t = 0")
        if self._running and self.mode == "lockstep" and not self._stepping:
            self._advance()

    def _on_timer(self) -> None:
        now = time.monotonic()
        if not self._running:
            self._try_start(now)
            return
        if self._holding:
            if not self._waiting_paths and now - max(self._paths_in_wall, self._wall_start) > self.wait_for_agents:
                missing = [self.agents[i] for i in self.barrier.missing()]
                self.get_logger().warning(f"{missing} did not answer step 0 in the {self.wait_for_agents:g} s "
                                          "(wall, wait_for_agents) since the last path")
                self._end_hold(f"not waiting for {missing} any longer")
            elif now - self._published_wall > self._hold_republish:
                self._publish_state()  # step 0 again, for late subscribers (the planner)
            return
        if self.mode == "realtime":
            self._advance()
        elif now - self._published_wall > self.lockstep_timeout and not self._stepping:
            missing = [self.agents[i] for i in self.barrier.missing()]
            self.n_lockstep_timeouts += 1
            self.get_logger().debug(f"t={self.state.t_s:.3f}: lock-step timeout, missing {missing}")
            self._advance()

    def _try_start(self, now: float) -> None:
        missing = [a for a, s, p, k in zip(self.agents, self._cmd_subs, self._odom_pubs, self.min_odom_subs,
                                           strict=True)
                   if s.get_publisher_count() == 0 or p.get_subscription_count() < k]
        waited = now - self._init_wall
        if missing and waited < self.wait_for_agents:
            return
        if missing:
            self.get_logger().warning(f"starting after {waited:.1f} s without {missing} (no cmd_vel publisher "
                                      f"or odom subscriber)")
        else:
            self.get_logger().info(f"every AGV is connected after {waited:.2f} s; starting")
        self._running = True
        self._wall_start = time.monotonic()
        self._publish_state()

    # ------------------------------------------------------------ stepping
    def _advance(self) -> None:
        """Step the kinematics once with the buffered commands and publish."""
        self._stepping = True
        try:
            if self.mode == "lockstep":
                for i in self.barrier.close():
                    self._cmd_t[i] = -math.inf  # brake it
                    msg = (f"{self.agents[i]} did not answer {self.barrier.missed[i]} consecutive steps: "
                           f"no longer waited for, braked (t={self.state.t_s:.2f} s)")
                    self.get_logger().warning(msg)
                    self._publish_diag("agv_sim: agent", "WARN", msg, {"agent": self.agents[i], "dead": True})
            age = self.state.t_s - self._cmd_t
            self.state, cols = kinematics.step(self.state, self._cmd, age, self.cmap, self.cfg)
            self.n_steps += 1
            for c in cols:
                self._report_collision(c)
            self._publish_state()
        finally:
            self._stepping = False

    def _save_state(self) -> None:
        """Write the state about to be published to ``state_file`` (before
        publishing it: a restart never sends the clock backwards)."""
        if self._state_writer is None or self._written_step == self.n_steps:
            return
        st = self.state
        self._state_writer.write(st.t_s, self.n_steps, st.pose, st.vel, st.stopped, self.n_collisions)
        self._written_step = self.n_steps

    def _publish_state(self) -> None:
        self._save_state()
        st = self.state
        t = st.t_s
        stamp = sec_to_time(t)
        self._clock_msg.clock = stamp
        self._clock_pub.publish(self._clock_msg)
        odo = kinematics.odometry_arrays(st)
        pos, quat = odo.position.tolist(), odo.orientation_xyzw.tolist()
        v, w = odo.linear_x_mps.tolist(), odo.angular_z_radps.tolist()
        sec, nanosec = stamp.sec, stamp.nanosec
        for i in range(self.n):
            self._odom_pubs[i].publish(self._odom_wire[i].write(sec, nanosec, pos[i][0], pos[i][1], quat[i][2],
                                                                quat[i][3], v[i], w[i]))
        if self.scan_enabled:
            self._publish_scans(st, stamp)  # after the odometry: see the module docstring
        self.barrier.open()
        self._published_wall = time.monotonic()
        if t >= self._next_diag_t - 1e-9:
            self._next_diag_t = t + (self.diag_period if self.diag_period > 0 else math.inf)
            self._periodic_diag()

    def _report_collision(self, c: Collision) -> None:
        self.n_collisions += 1
        self.collisions.append(c)
        who = self.agents[c.agv]  # a parked obstacle never moves, so it is never the one that stopped
        kind, other = c.kind, ""
        if c.other is not None and c.other >= self.n:
            kind, other = "parked", self.parked[c.other - self.n]
            what = f"parked obstacle {other}"
        elif c.other is not None:
            other = self.agents[c.other]
            what = f"AGV {other}"
        else:
            what = c.kind.replace("_", " ")
        msg = f"collision at t={c.t_s:.2f} s: {who} hit {what} at ({c.x_m:.2f}, {c.y_m:.2f}); it is stopped"
        self.get_logger().warning(msg)
        self._publish_diag("agv_sim: collision", "ERROR", msg, {
            "agent": who, "kind": kind, "other": other,
            "x": f"{c.x_m:.3f}", "y": f"{c.y_m:.3f}", "t": f"{c.t_s:.3f}"})

    def steps_per_second(self) -> float:
        """Steps per wall second since the first publish."""
        el = time.monotonic() - self._wall_start
        return self.n_steps / el if self._running and el > 0 else 0.0

    def _periodic_diag(self) -> None:
        st = self.state
        level = "ERROR" if self.n_collisions else ("WARN" if self.barrier.dead.any() else "OK")
        dead = [self.agents[i] for i in np.flatnonzero(self.barrier.dead)]
        stale = [self.agents[i] for i in np.flatnonzero(st.timed_out[:self.n])]
        self._publish_diag("agv_sim", level, f"t={st.t_s:.2f} s, {self.n_steps} steps, "
                           f"{self.n_collisions} collisions", {
                               "t": f"{st.t_s:.3f}", "steps": self.n_steps,
                               "steps_per_s": f"{self.steps_per_second():.1f}",
                               "collisions": self.n_collisions, "invalid_cmds": self.n_invalid_cmds,
                               "lockstep_timeouts": self.n_lockstep_timeouts,
                               "dead": ",".join(dead), "stale_cmd": ",".join(stale),
                               "stopped": ",".join(self.agents[i] for i in np.flatnonzero(st.stopped[:self.n])),
                               "parked": ",".join(self.parked), "scans": self.n_scans})

    def _publish_diag(self, name: str, level: str, message: str, values: dict) -> None:
        self._diag_pub.publish(diagnostic_array(name, level, message, values,
                                                stamp=sec_to_time(self.state.t_s), hardware_id="agv_sim"))


def main(args: list[str] | None = None) -> int:
    """Run the simulator node; returns the exit code (1 for bad parameters).

    Non-ROS options (before ``--ros-args``): ``--executor {events,single}``
    (default events).
    """
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog="agv-sim-node")
    parser.add_argument("--executor", choices=EXECUTORS, default="events")
    opts, _ = parser.parse_known_args(remove_ros_args(argv))
    return run_node(argv, SimNode, logger_name="agv_sim", logged=(SimNodeError,), executor=opts.executor)


if __name__ == "__main__":
    sys.exit(main())
