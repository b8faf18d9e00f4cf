"""ROS 2 node ``agv_sim``: the fleet simulator (wiring of
:mod:`agv_sim.kinematics` and the lock-step bookkeeping
:class:`agv_sim.lockstep.LockstepBarrier`; parameters are the rows of
:data:`agv_ros.schemas.SIM`).

Publishes ``/clock`` (rosgraph_msgs/Clock), ``/<agv>/odom``
(nav_msgs/Odometry, frame ``map``, child ``<agv>/base_link``) and
``/diagnostics``; subscribes ``/<agv>/cmd_vel`` (geometry_msgs/Twist).
Every step calls :func:`agv_sim.kinematics.step` once; that is the only
algorithm here.

Modes
-----
``lockstep`` (default)
    At step k the node publishes ``/clock = t_k`` and then every AGV's
    odometry stamped ``t_k``, then waits for one ``cmd_vel`` from every live
    AGV. The step is advanced *inside the callback of the last command that
    completes the step* (no thread, no sleep, no timer tick between the last
    answer and the next publish), so the fleet runs as fast as the nodes
    answer. A steady-clock watchdog timer advances the step anyway when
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
publish, so that no node misses step 0. With ``hold_until_path`` set to a
latched nav_msgs/Path topic (the demo uses ``/leader_path``), time then stands
still at t = 0 (step 0 re-published every ``hold_republish`` wall seconds, so
the planner can read the leader's start) until a path arrives: a lock-step
run is much faster than real time, and the planner's wall time would
otherwise pass as tens of seconds of sim time with the leader waiting.
"""

from __future__ import annotations

import argparse
import math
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

from agv_common.errors import MapError, ParameterError
from agv_common.schema import ParamError
from agv_ros.conversions import MessageError, diagnostic_array, odometry_msg, sec_to_time, twist_to_array
from agv_ros.params import declare, on_set, values
from agv_ros.qos import CLOCK, LATCHED, STATE, STATUS
from agv_ros.runtime import EXECUTORS, run_node
from agv_ros.schemas import SIM, SimSettings
from agv_sim import kinematics
from agv_sim.collisions import Collision, collision_map_for
from agv_sim.errors import SimParameterError
from agv_sim.lockstep import LockstepBarrier
from formation_planner.maps import load_map

__all__ = ["SimNode", "SimNodeError", "main"]


class SimNodeError(ParameterError):
    """The simulator's parameters are invalid (the node refuses to start)."""


def _fill_odometry(msg: Odometry, stamp: Time, x: float, y: float, qz: float, qw: float,
                   v: float, omega: float) -> None:
    """Update a pre-built Odometry in place (pose in ``map``, body twist) from
    one row of :func:`agv_sim.kinematics.odometry_arrays`, so that a step
    allocates no messages (:func:`agv_ros.conversions.odometry_msg` builds
    them once at start-up)."""
    msg.header.stamp = stamp
    p = msg.pose.pose
    p.position.x = x
    p.position.y = y
    p.orientation.z = qz
    p.orientation.w = qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega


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
        try:
            self.state = kinematics.make_state(cfg.start_poses, check=self.cmap, cfg=self.cfg)
        except SimParameterError as exc:
            msg = str(exc)
            for i, a in enumerate(agents):  # name the AGVs instead of indices
                msg = re.sub(rf"\bAGVs? {i}\b", f"AGV {a}", msg).replace(f"and {i} ", f"and {a} ")
            raise ParamError("start_poses", msg) from None

        self.agents = agents
        self.mode = cfg.mode
        n = len(agents)
        self.n = n
        self.lockstep_timeout = cfg.lockstep_timeout
        self.rtf = cfg.real_time_factor
        self.diag_period = cfg.diagnostics_period
        self.wait_for_agents = cfg.wait_for_agents
        self.min_odom_subs = list(cfg.odom_subscribers)

        # command buffers: last command and the sim time it was received; the lock-step bookkeeping
        self._cmd = np.zeros((n, 2))
        self._cmd_t = np.full(n, -math.inf)
        self.barrier = LockstepBarrier(n, cfg.dead_after_steps)
        self._running = False
        self._stepping = False
        self._published_wall = 0.0
        # counters
        self.n_collisions = 0
        self.n_invalid_cmds = 0
        self.n_lockstep_timeouts = 0
        self.n_steps = 0
        self.collisions: list[Collision] = []
        self._last_invalid_log = -math.inf
        self._wall_start = 0.0
        self._next_diag_t = 0.0

        # one publisher / subscription per AGV, pre-built messages
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", CLOCK)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATUS)
        self._odom_pubs = [self.create_publisher(Odometry, f"/{a}/odom", STATE) for a in agents]
        self._odom_msgs = [odometry_msg(0.0, 0.0, 0.0, 0.0, 0.0, sec_to_time(0.0), f"{a}/base_link")
                           for a in agents]
        self._clock_msg = ClockMsg()
        self._cmd_subs = [
            self.create_subscription(Twist, f"/{a}/cmd_vel", self._cmd_callback(i), STATE)
            for i, a in enumerate(agents)
        ]
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "realtime":
            period = self.cfg.dt_s / self.rtf
        else:
            period = min(0.02, self.lockstep_timeout / 4.0)
        self._timer = self.create_timer(period, self._on_timer, clock=steady)
        self._init_wall = time.monotonic()
        hold_topic = cfg.hold_until_path
        self._holding = bool(hold_topic)
        self._hold_republish = cfg.hold_republish
        if hold_topic:
            self._path_sub = self.create_subscription(Path, hold_topic, self._on_hold_path, LATCHED)
        self.get_logger().info(
            f"{n} AGVs, dt {self.cfg.dt_s} s, mode {self.mode}, map {map_yaml or '(none)'}; waiting up to "
            f"{self.wait_for_agents} s for every AGV's cmd_vel publisher and odom subscriber")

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
        def cb(msg: Twist) -> None:
            self._on_cmd(i, msg)

        return cb

    def _on_cmd(self, i: int, msg: Twist) -> None:
        try:
            self._cmd[i] = twist_to_array(msg)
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
        if (ans.completes and self._running and self.mode == "lockstep" and not self._stepping
                and not self._holding):
            self._advance()

    def _on_hold_path(self, msg: Path) -> None:
        if not self._holding:
            return
        self._holding = False
        self.get_logger().info(f"path received ({len(msg.poses)} poses) after "
                               f"{time.monotonic() - self._init_wall:.2f} s wall: time runs from t = 0")
        if self._running and self.mode == "lockstep" and self.barrier.complete and not self._stepping:
            self._advance()

    def _on_timer(self) -> None:
        now = time.monotonic()
        if not self._running:
            self._try_start(now)
            return
        if self._holding:
            if now - self._published_wall > self._hold_republish:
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

    def _publish_state(self) -> None:
        st = self.state
        t = st.t_s
        stamp = sec_to_time(t)
        self._clock_msg.clock = stamp
        self._clock_pub.publish(self._clock_msg)
        odo = kinematics.odometry_arrays(st)
        pos, quat = odo.position.tolist(), odo.orientation_xyzw.tolist()
        v, w = odo.linear_x_mps.tolist(), odo.angular_z_radps.tolist()
        for i in range(self.n):
            msg = self._odom_msgs[i]
            _fill_odometry(msg, stamp, pos[i][0], pos[i][1], quat[i][2], quat[i][3], v[i], w[i])
            self._odom_pubs[i].publish(msg)
        self.barrier.open()
        self._published_wall = time.monotonic()
        if t >= self._next_diag_t - 1e-9:
            self._next_diag_t = t + (self.diag_period if self.diag_period > 0 else math.inf)
            self._periodic_diag()

    def _report_collision(self, c: Collision) -> None:
        self.n_collisions += 1
        self.collisions.append(c)
        who = self.agents[c.agv]
        what = f"AGV {self.agents[c.other]}" if c.other is not None else c.kind.replace("_", " ")
        msg = f"collision at t={c.t_s:.2f} s: {who} hit {what} at ({c.x_m:.2f}, {c.y_m:.2f}); it is stopped"
        self.get_logger().warning(msg)
        self._publish_diag("agv_sim: collision", "ERROR", msg, {
            "agent": who, "kind": c.kind, "other": self.agents[c.other] if c.other is not None else "",
            "x": f"{c.x_m:.3f}", "y": f"{c.y_m:.3f}", "t": f"{c.t_s:.3f}"})

    def steps_per_second(self) -> float:
        """Steps per wall second since the first publish."""
        el = time.monotonic() - self._wall_start
        return self.n_steps / el if self._running and el > 0 else 0.0

    def _periodic_diag(self) -> None:
        st = self.state
        level = "ERROR" if self.n_collisions else ("WARN" if self.barrier.dead.any() else "OK")
        dead = [self.agents[i] for i in np.flatnonzero(self.barrier.dead)]
        stale = [self.agents[i] for i in np.flatnonzero(st.timed_out)]
        self._publish_diag("agv_sim", level, f"t={st.t_s:.2f} s, {self.n_steps} steps, "
                           f"{self.n_collisions} collisions", {
                               "t": f"{st.t_s:.3f}", "steps": self.n_steps,
                               "steps_per_s": f"{self.steps_per_second():.1f}",
                               "collisions": self.n_collisions, "invalid_cmds": self.n_invalid_cmds,
                               "lockstep_timeouts": self.n_lockstep_timeouts,
                               "dead": ",".join(dead), "stale_cmd": ",".join(stale),
                               "stopped": ",".join(self.agents[i] for i in np.flatnonzero(st.stopped))})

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
