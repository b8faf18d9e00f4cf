"""ROS 2 node ``formation`` (in ``/<agv>``): the leader or follower law of one
AGV (thin layer over :mod:`formation_control.consensus` and
:mod:`formation_control.unicycle`).

Role ``leader``: tracks the latched ``/leader_path`` (parameter
``path_topic``) with :func:`consensus.leader_command` (Eq. 28) and stops for
good within ``xy_goal_tolerance`` of its last point (until a new path
arrives). Role ``follower``: :func:`consensus.follower_command` (Eqs. 26-27)
over its graph neighbours' odometry only, slots in the leader's body frame,
formation heading from the reference neighbours
(:meth:`CommGraph.heading_weights`, documented in consensus.py). Both
convert the planar request with :func:`unicycle.unicycle_command` inside the
limits.

Lock-step: the node answers exactly one ``cmd_vel`` per simulator step, when
it holds its own odometry for ``t_k`` and every neighbour's odometry for
``t_k``, or after ``neighbour_wait_s`` wall seconds with the latest it has.
A non-finite own odometry is answered with a zero command (the step is not
held up).

Hold (zero command, the AGV brakes; reported on /diagnostics, WARN logged
once per episode):

* a neighbour's latest odometry was invalid (NaN/Inf, not unit quaternion,
  wrong frame), until a valid one arrives;
* a neighbour's odometry is older than ``odom_timeout_s`` seconds of sim
  time, or never arrived;
* the leader has no valid path (a NaN, empty or wrongly framed path is
  dropped and counted; the last good path, if any, is kept);
* no own odometry for ``own_odom_wall_timeout_s`` wall seconds after the
  first one (the simulator died or stalls): one zero command is sent and the
  hold is reported; the node answers normally again with the next odometry.

Hosting many nodes in one process: :func:`run_many` (also ``main
--spec-file FILE``) adds several nodes to one executor, with one shared
steady-clock timer for the neighbour deadlines and, optionally, one shared
``/clock`` subscription.
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
from collections.abc import Mapping, Sequence

import numpy as np
import rclpy
import rclpy.logging
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from visualization_msgs.msg import MarkerArray

from agv_common.errors import ParameterError
from agv_common.limits import AgvLimits
from agv_ros.conversions import (
    MessageError,
    diagnostic_array,
    formation_markers,
    odometry_to_arrays,
    path_to_array,
    sec_to_time,
    twist_msg,
)
from agv_ros.qos import LATCHED, STATE, STATUS
from agv_ros.runtime import EXECUTORS, make_executor, param_descriptor, param_value, run_node
from formation_control import consensus
from formation_control.graph import CommGraph
from formation_control.unicycle import UnicycleGains, unicycle_command

__all__ = ["FormationNode", "FormationNodeError", "OdomDispatch", "parse_edges", "read_odometry", "run_many",
           "main"]

ROLES = ("leader", "follower")


class FormationNodeError(ParameterError):
    """The formation node's parameters are invalid (it refuses to start)."""


def parse_edges(edges: Sequence[str]) -> list[tuple[str, str]]:
    """``["receiver<-sender", ...]`` -> ``[(receiver, sender), ...]``.

    Raises
    ------
    FormationNodeError
        For an entry without exactly one ``<-`` or with an empty name.
    """
    out = []
    for e in edges:
        parts = [p.strip() for p in str(e).split("<-")]
        if len(parts) != 2 or not all(parts):
            raise FormationNodeError(f"parameter 'edges': {e!r} is not of the form 'receiver<-sender'")
        out.append((parts[0], parts[1]))
    return out


def _d(text: str, read_only: bool = True) -> ParameterDescriptor:
    return param_descriptor(text, read_only=read_only)


def read_odometry(msg: Odometry) -> tuple:
    """``(pose, vel, t, None)`` of a valid Odometry (see
    :func:`agv_ros.conversions.odometry_to_arrays`), ``(None, None, nan,
    exc)`` of an invalid one: the arguments of
    :meth:`FormationNode.own_odometry` / :meth:`FormationNode.neighbour_odometry`."""
    try:
        pose, vel, t = odometry_to_arrays(msg)
    except MessageError as exc:
        return None, None, math.nan, exc
    return pose, vel, t, None


class OdomDispatch:
    """One odometry subscription per topic for many formation nodes of one
    process (:func:`run_many`).

    Each message is taken and converted ONCE and handed to every registered
    receiver (its own node, and every node listening to that AGV) in
    registration order. With one subscription per node and topic, a 100-AGV
    fleet costs the host about 2.5 odometry callbacks per AGV and step
    instead of 1 (measured by ``agv-fleet bench fleet``).
    """

    def __init__(self) -> None:
        self.receivers: dict[str, list[tuple[FormationNode, int]]] = {}

    def register(self, topic: str, node: FormationNode, j: int) -> None:
        """Hand ``topic``'s odometry to ``node``: its own (``j = -1``) or neighbour ``j``'s."""
        self.receivers.setdefault(topic, []).append((node, j))

    def subscribe(self, host: Node) -> int:
        """Create the subscriptions on ``host``; returns how many."""
        for topic, recv in self.receivers.items():
            host.create_subscription(Odometry, topic, self._callback(recv), STATE)
        return len(self.receivers)

    @staticmethod
    def _callback(recv: list[tuple[FormationNode, int]]):
        def cb(msg: Odometry) -> None:
            data = read_odometry(msg)
            for node, j in recv:
                if j < 0:
                    node.own_odometry(*data)
                else:
                    node.neighbour_odometry(j, *data)

        return cb


class FormationNode(Node):
    """Leader or follower formation node (see the module docstring).

    Parameters
    ----------
    own_deadline_timer : bool
        Create the node's own steady timer for the neighbour deadline (True
        for a node alone in its process; :func:`run_many` shares one).
    odom_dispatch : OdomDispatch, optional
        When given, the node creates no odometry subscription of its own but
        registers its topics with this dispatcher (:func:`run_many`: one
        subscription per topic for every node of the process).
    **kwargs
        Passed to :class:`rclpy.node.Node` (``namespace``, ``context``,
        ``parameter_overrides``, ...).

    Raises
    ------
    FormationNodeError
        When a parameter or the graph is invalid; the reason is logged first.
    """

    def __init__(self, node_name: str = "formation", *, own_deadline_timer: bool = True,
                 odom_dispatch: OdomDispatch | None = None, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._odom_dispatch = odom_dispatch
        dp = self.declare_parameter
        dp("agent", "", _d("this AGV's name; '' = the last token of the node's namespace"))
        dp("role", "follower", _d("'leader' (tracks path_topic) or 'follower' (consensus law)"))
        dp("agents", Parameter.Type.STRING_ARRAY, _d("every robot's name"))
        dp("edges", Parameter.Type.STRING_ARRAY, _d("graph edges 'receiver<-sender' (receiver listens to sender)"))
        dp("slots", Parameter.Type.DOUBLE_ARRAY,
           _d("flat [x0, y0, x1, y1, ...] slot of each agent (in 'agents' order) in the leader's body frame, m"))
        dp("leader", "agv1", _d("the leader's name"))
        dp("path_topic", "/leader_path", _d("nav_msgs/Path the leader tracks"))
        dp("rate_hz", 20.0, _d("control rate (Hz); the law's step dt = 1/rate_hz, equal to the simulator's dt"))
        dp("epsilon", 0.1, _d("consensus gain per step (Eq. 27); epsilon * max in-degree < 1"))
        dp("feedforward", True, _d("add the reference neighbours' velocity to the follower command"))
        dp("k", 0.2, _d("leader speed gain per metre of remaining path (Eq. 28)"))
        dp("speed_offset", 0.0, _d("leader speed offset m of Eq. 28"))
        dp("desired_speed", 0.6, _d("leader saturation speed u_1d (m/s)"))
        dp("lookahead", 1.5, _d("leader pure-pursuit look-ahead along the path (m)"))
        dp("unicycle_mode", "lookahead", _d("planar->unicycle conversion: 'lookahead' or 'heading'"))
        dp("lookahead_b", 0.2, _d("distance of the controlled point ahead of the axle (m), lookahead mode"))
        dp("max_v", 1.0, _d("max forward speed (m/s)"))
        dp("min_v", -0.3, _d("min (reverse) speed (m/s), <= 0"))
        dp("max_omega", 1.5, _d("max yaw rate (rad/s)"))
        dp("max_accel", 1.0, _d("max linear acceleration (m/s^2)"))
        dp("max_alpha", 3.0, _d("max angular acceleration (rad/s^2)"))
        dp("turn_slowdown", 0.0, _d("leader: divide the Eq. 28 speed by 1 + turn_slowdown * |heading change of "
                                    "the path within turn_preview| (0 = off, the paper's law)"))
        dp("turn_preview", 3.0, _d("leader: how far ahead along the path a turn slows it (m)"))
        dp("xy_goal_tolerance", 0.25, _d("the leader stops within this distance of the path's end (m)"))
        dp("settle_tolerance", 0.05, _d("a follower this close to its slot (m) while its reference neighbours "
                                        "stand still (< 0.02 m/s) stops instead of correcting (no spinning "
                                        "on the spot, so its yaw stays a usable heading reference)"))
        dp("odom_timeout_s", 0.5, _d("neighbour odometry older than this (sim s) -> hold and report"), )
        dp("neighbour_wait_s", 0.05, _d("wall seconds to wait for neighbours' odometry of a step", False))
        dp("own_odom_wall_timeout_s", 2.0, _d("wall seconds without own odometry (after the first) after which "
                                              "the simulator is reported gone and a zero command is sent", False))
        dp("marker_period", 0.5, _d("sim seconds between MarkerArray publications (0 = never)", False))
        dp("diagnostics_period", 1.0, _d("sim seconds between /diagnostics reports (0 = only on events)", False))
        try:
            self._configure()
        except (ParameterError, ValueError) as exc:
            self.get_logger().error(f"refusing to start: {exc}")
            raise FormationNodeError(str(exc)) from None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._deadline_timer = None
        if own_deadline_timer:
            self._deadline_timer = self.create_timer(
                max(self.neighbour_wait_s / 2.0, 0.005), lambda: self.check_deadline(time.monotonic()),
                clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------ set-up
    def _p(self, name: str):
        return param_value(self, name)

    def _configure(self) -> None:
        me = str(self._p("agent")) or self.get_namespace().strip("/").split("/")[-1]
        if not me:
            raise FormationNodeError("no agent name: set parameter 'agent' or run in namespace /<agv>")
        role = self._p("role")
        if role not in ROLES:
            raise FormationNodeError(f"parameter 'role' must be one of {ROLES}, got {role!r}")
        agents = list(self._p("agents") or [])
        if me not in agents:
            raise FormationNodeError(f"this AGV {me!r} is not in parameter 'agents' {agents}")
        leader = str(self._p("leader"))
        if (role == "leader") != (me == leader):
            raise FormationNodeError(f"role {role!r} contradicts parameter 'leader' = {leader!r} for AGV {me!r}")
        slots = np.asarray(list(self._p("slots") or []), dtype=float)
        if slots.size != 2 * len(agents) or not np.all(np.isfinite(slots)):
            raise FormationNodeError(f"parameter 'slots' must hold 2 finite numbers per agent "
                                     f"({2 * len(agents)}), got {slots.size}")
        slots = slots.reshape(-1, 2)
        self.graph = CommGraph(tuple(agents), tuple(parse_edges(self._p("edges") or [])), leader)
        rate = float(self._p("rate_hz"))
        if not (math.isfinite(rate) and rate > 0):
            raise FormationNodeError(f"parameter 'rate_hz' must be > 0, got {rate}")
        self.dt = 1.0 / rate
        self.fgains = consensus.FollowerGains(epsilon=float(self._p("epsilon")),
                                              feedforward=bool(self._p("feedforward")))
        self.graph.check_gain(self.fgains.epsilon)
        self.lgains = consensus.LeaderGains(
            desired_speed_mps=float(self._p("desired_speed")), speed_gain_per_m=float(self._p("k")),
            speed_offset=float(self._p("speed_offset")), lookahead_m=float(self._p("lookahead")),
            xy_goal_tolerance=float(self._p("xy_goal_tolerance")),
            turn_slowdown=float(self._p("turn_slowdown")), turn_preview_m=float(self._p("turn_preview")))
        self.ugains = UnicycleGains(mode=str(self._p("unicycle_mode")), lookahead_b_m=float(self._p("lookahead_b")))
        self.limits = AgvLimits(max_v_mps=float(self._p("max_v")), min_v_mps=float(self._p("min_v")),
                                max_omega_radps=float(self._p("max_omega")),
                                max_accel_mps2=float(self._p("max_accel")),
                                max_alpha_radps2=float(self._p("max_alpha")))
        self.odom_timeout = float(self._p("odom_timeout_s"))
        self.settle_tol = float(self._p("settle_tolerance"))
        if not (math.isfinite(self.settle_tol) and self.settle_tol >= 0):
            raise FormationNodeError(f"parameter 'settle_tolerance' must be finite and >= 0, got {self.settle_tol}")
        if not (self.odom_timeout > 0):
            raise FormationNodeError(f"parameter 'odom_timeout_s' must be > 0, got {self.odom_timeout}")
        self.neighbour_wait_s = float(self._p("neighbour_wait_s"))
        self.marker_period = float(self._p("marker_period"))
        self.diag_period = float(self._p("diagnostics_period"))
        self.own_wall_timeout = float(self._p("own_odom_wall_timeout_s"))
        for name in ("neighbour_wait_s", "marker_period", "diagnostics_period", "own_odom_wall_timeout_s"):
            v = float(self._p(name))
            if not (math.isfinite(v) and v >= 0):
                raise FormationNodeError(f"parameter '{name}' must be finite and >= 0, got {v}")

        self.agent = me
        self.role = role
        self.leader = leader
        idx = self.graph.index
        self.own_slot = slots[idx[me]]
        self.nbrs = self.graph.neighbours(me)
        self.nbr_slots = np.array([slots[idx[n]] for n in self.nbrs]).reshape(-1, 2)
        self.heading_w = self.graph.heading_weights(me)
        m = len(self.nbrs)
        if role == "follower" and m == 0:
            raise FormationNodeError(f"follower {me!r} listens to nobody (no edge '{me}<-...')")
        # state
        self.own = None  # (pose (3,), vel (2,), t)
        self.nb_odom = np.full((m, 5), np.nan)
        self.nb_t = np.full(m, -math.inf)
        self.nb_bad = np.zeros(m, dtype=bool)
        self.pending = False
        self._pending_wall = 0.0
        self._own_wall = 0.0
        self.sim_stale = False
        self.path = None
        self.progress = 0
        self.arrived = False
        self.last_cmd = np.zeros(2)
        self.hold_reason = ""
        self.error_m = math.nan
        self.distance_to_goal = math.nan
        self.desired_xy = None
        # counters
        self.n_answers = 0
        self.n_bad_odom = 0
        self.n_bad_path = 0
        self.n_holds = 0
        self._next_marker_t = -math.inf
        self._next_diag_t = -math.inf
        self._last_log = {}

        # subscriptions first, then the publisher the simulator waits for
        if self._odom_dispatch is None:
            self.create_subscription(Odometry, "odom", self._on_own_odom, STATE)
            self._nb_subs = [self.create_subscription(Odometry, f"/{n}/odom", self._nb_callback(j), STATE)
                             for j, n in enumerate(self.nbrs)]
        else:  # run_many: the host subscribes once per topic and hands the arrays to every receiver
            self._odom_dispatch.register(self.resolve_topic_name("odom"), self, -1)
            for j, n in enumerate(self.nbrs):
                self._odom_dispatch.register(f"/{n}/odom", self, j)
            self._nb_subs = []
        self._cmd_msg = twist_msg(0.0, 0.0)  # filled in place for every answer (no per-step allocation)
        if role == "leader":
            self.create_subscription(Path, str(self._p("path_topic")), self._on_path, LATCHED)
        self._markers_pub = self.create_publisher(MarkerArray, "formation_markers", 1)
        self._diag_pub = self.create_publisher(type(diagnostic_array("x", "OK", "")), "/diagnostics", STATUS)
        self._cmd_pub = self.create_publisher(Twist, "cmd_vel", STATE)
        self.get_logger().info(
            f"{role} {me}: listens to {list(self.nbrs) or '(nobody)'}, slot {self.own_slot.tolist()}, "
            f"dt {self.dt:g} s, epsilon {self.fgains.epsilon:g}")

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name in ("neighbour_wait_s", "marker_period", "diagnostics_period", "own_odom_wall_timeout_s"):
                try:
                    v = float(p.value)
                except (TypeError, ValueError):
                    return SetParametersResult(successful=False, reason=f"{p.name} must be a number")
                if not (math.isfinite(v) and v >= 0):
                    return SetParametersResult(successful=False, reason=f"{p.name} must be finite and >= 0, got {v}")
        for p in params:
            if p.name == "neighbour_wait_s":
                self.neighbour_wait_s = float(p.value)
            elif p.name == "marker_period":
                self.marker_period = float(p.value)
            elif p.name == "diagnostics_period":
                self.diag_period = float(p.value)
            elif p.name == "own_odom_wall_timeout_s":
                self.own_wall_timeout = float(p.value)
        return SetParametersResult(successful=True)

    def _warn_once(self, key: str, text: str, period_s: float = 2.0) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= period_s:
            self._last_log[key] = now
            self.get_logger().warning(text)

    # ------------------------------------------------------------ callbacks
    def _on_own_odom(self, msg: Odometry) -> None:
        self.own_odometry(*read_odometry(msg))

    def own_odometry(self, pose, vel, t: float, exc: MessageError | None = None) -> None:
        """Handle own odometry already converted by :func:`read_odometry`
        (``exc`` set: it was invalid)."""
        if exc is not None:
            self.n_bad_odom += 1
            self._warn_once("own", f"dropped own odometry: {exc} [{self.n_bad_odom} bad so far]; holding")
            self.pending = False
            self._publish_cmd(np.zeros(2), "own odometry invalid")
            return
        self.own = (pose, vel, t)
        self.pending = True
        self._pending_wall = self._own_wall = time.monotonic()
        self.sim_stale = False
        self._try_answer()

    def _nb_callback(self, j: int):
        def cb(msg: Odometry) -> None:
            self.neighbour_odometry(j, *read_odometry(msg))

        return cb

    def neighbour_odometry(self, j: int, pose, vel, t: float, exc: MessageError | None = None) -> None:
        """Handle neighbour ``j``'s odometry already converted by
        :func:`read_odometry` (``exc`` set: it was invalid)."""
        if exc is not None:
            self.n_bad_odom += 1
            self.nb_bad[j] = True
            self._warn_once(f"nb{j}", f"dropped odometry of {self.nbrs[j]}: {exc} "
                            f"[{self.n_bad_odom} bad so far]; holding")
            return
        self.nb_bad[j] = False
        self.nb_odom[j, :3] = pose
        self.nb_odom[j, 3:] = vel
        self.nb_t[j] = t
        if self.pending:
            self._try_answer()

    def _on_path(self, msg: Path) -> None:
        try:
            pts = path_to_array(msg)
        except MessageError as exc:
            self.n_bad_path += 1
            self._warn_once("path", f"dropped path on {self._p('path_topic')}: {exc} [{self.n_bad_path} bad]; "
                            + ("keeping the last good path" if self.path is not None else "holding"), 0.0)
            return
        self.path = pts
        self.progress = 0
        self.arrived = False
        self.get_logger().info(f"new path: {len(pts)} points to ({pts[-1, 0]:.2f}, {pts[-1, 1]:.2f})")

    def _try_answer(self) -> None:
        if self.own is None:
            return
        lo = self.own[2] - 1e-6
        if all(tj >= lo for tj in self.nb_t.tolist()):  # plain Python: cheaper than np.all on 1-2 values
            self._answer()

    def check_deadline(self, now_wall: float) -> None:
        """Answer with the latest neighbour data if a step waited longer than
        ``neighbour_wait_s`` wall seconds (called by a steady timer)."""
        if self.pending and now_wall - self._pending_wall > self.neighbour_wait_s:
            self._answer()
        elif (self.own is not None and not self.sim_stale and self.own_wall_timeout > 0
              and now_wall - self._own_wall > self.own_wall_timeout):
            # no own odometry for a while: the simulator died or stalls; stop commanding motion
            self.sim_stale = True
            self._publish_cmd(np.zeros(2), f"no own odometry for {now_wall - self._own_wall:.1f} s (wall): "
                              "simulator gone or stalled")

    # ------------------------------------------------------------ the law
    def _answer(self) -> None:
        self.pending = False
        pose, vel, t = self.own
        reason = ""
        desired = np.zeros(2)
        if self.role == "leader":
            if self.path is None:
                reason = "no valid path yet"
            elif self.arrived:
                self.distance_to_goal = float(np.hypot(*(pose[:2] - self.path[-1])))
            else:
                lc = consensus.leader_command(pose, self.path, self.progress, self.lgains)
                self.progress = lc.progress_index
                self.distance_to_goal = lc.distance_to_goal_m
                if lc.done:
                    self.arrived = True
                    self.get_logger().info(f"goal reached at t={t:.2f} s ({self.distance_to_goal:.3f} m)")
                else:
                    desired = lc.velocity
            self.desired_xy = pose[:2]
            self.error_m = 0.0
        else:
            # plain Python over the 1-3 neighbours (numpy reductions cost more than they save here)
            stale = [n for n, tj in zip(self.nbrs, self.nb_t.tolist(), strict=True) if not t - tj <= self.odom_timeout]
            bad = [n for n, b in zip(self.nbrs, self.nb_bad.tolist(), strict=True) if b]
            if bad:
                reason = f"invalid odometry from {bad}"
            elif stale:
                reason = f"stale odometry from {stale} (older than {self.odom_timeout:g} s)"
            else:
                fc = consensus.follower_command(pose[:2], self.own_slot, self.nb_odom, self.nbr_slots,
                                                self.fgains, self.dt, heading_weights=self.heading_w)
                desired = fc.velocity
                self.error_m = float(np.hypot(*fc.error))
                ref = self.heading_w > 0
                if self.error_m < self.settle_tol and np.all(np.abs(self.nb_odom[ref, 3]) < 0.02):
                    desired = np.zeros(2)  # settled beside standing neighbours: stop
                self.desired_xy = pose[:2] + fc.error
        if reason:
            cmd = np.zeros(2)
        elif self.role == "leader" and self.arrived:
            cmd = np.zeros(2)
        else:
            cmd = unicycle_command(desired, pose[2], vel, self.dt, self.limits, self.ugains)
        self._publish_cmd(cmd, reason)
        self._periodic(t, pose)

    def _publish_cmd(self, cmd: np.ndarray, reason: str) -> None:
        t = self.own[2] if self.own is not None else 0.0
        if reason:
            self.n_holds += 1
            if reason != self.hold_reason:
                self.get_logger().warning(f"holding at t={t:.2f} s: {reason}")
                self._diag("WARN", f"holding: {reason}", t)
        elif self.hold_reason:
            self.get_logger().info(f"resuming at t={t:.2f} s")
        self.hold_reason = reason
        self.last_cmd = cmd
        msg = self._cmd_msg
        msg.linear.x = float(cmd[0])
        msg.angular.z = float(cmd[1])
        self._cmd_pub.publish(msg)
        self.n_answers += 1

    def _periodic(self, t: float, pose: np.ndarray) -> None:
        if self.marker_period > 0 and t >= self._next_marker_t:
            self._next_marker_t = t + self.marker_period
            if self._markers_pub.get_subscription_count() == 0:
                self._periodic_diag(t)  # nobody visualises: the markers are not built
                return
            pos = np.vstack([pose[:2], self.nb_odom[:, :2]]) if len(self.nbrs) else pose[None, :2]
            pos = np.nan_to_num(pos)
            links = [(0, j + 1) for j in range(len(self.nbrs)) if np.isfinite(self.nb_t[j])]
            slots = self.desired_xy[None, :] if self.desired_xy is not None else np.zeros((0, 2))
            self._markers_pub.publish(formation_markers(pos, slots, links, sec_to_time(t), ns=self.agent))
        self._periodic_diag(t)

    def _periodic_diag(self, t: float) -> None:
        if self.diag_period > 0 and t >= self._next_diag_t:
            self._next_diag_t = t + self.diag_period
            level = "WARN" if self.hold_reason else "OK"
            text = f"holding: {self.hold_reason}" if self.hold_reason else (
                "arrived" if self.arrived else "tracking")
            self._diag(level, text, t)

    def _diag(self, level: str, text: str, t: float) -> None:
        values = {"role": self.role, "t": f"{t:.3f}", "answers": self.n_answers,
                  "bad_odometry": self.n_bad_odom, "holds": self.n_holds,
                  "cmd_v": f"{self.last_cmd[0]:.3f}", "cmd_omega": f"{self.last_cmd[1]:.3f}"}
        if self.role == "leader":
            values.update({"arrived": self.arrived, "distance_to_goal_m": f"{self.distance_to_goal:.3f}",
                           "bad_paths": self.n_bad_path})
        else:
            values["slot_error_m"] = f"{self.error_m:.3f}"
        self._diag_pub.publish(diagnostic_array(f"formation: {self.agent}", level, text, values,
                                                stamp=sec_to_time(t), hardware_id=self.agent))


# ------------------------------------------------------------------ hosting
def _overrides(params: Mapping[str, object]) -> list[Parameter]:
    return [Parameter(k, value=v) for k, v in params.items()]


def run_many(specs: Sequence[Mapping], *, context=None, executor: str = "events",
             shared_clock: bool = True, shared_odom: bool = True, stop=None) -> int:
    """Host several formation nodes in one process and spin them.

    Parameters
    ----------
    specs : sequence of mapping
        One per node: ``{"namespace": "/agv2", "parameters": {...}}``
        (parameters as in a ``--params-file``; ``use_sim_time`` may be given).
    context : rclpy.context.Context, optional
        An initialised context (default: the global one, which must be
        initialised).
    executor : {"events", "single"}
        Executor kind (see :func:`agv_ros.runtime.make_executor`).
    shared_clock : bool
        When True, the nodes are created with ``use_sim_time`` false and their
        clocks are driven by ONE ``/clock`` subscription of a host node
        (instead of one per node); their clocks still follow sim time.
    shared_odom : bool
        When True (default), the host subscribes ONCE to each odometry topic
        any hosted node needs and dispatches the converted message to every
        node using it (:class:`OdomDispatch`); False: every node has its own
        subscriptions (as when it runs alone). Same behaviour, fewer
        callbacks: a simulator counting ``odom`` subscribers sees one per topic.
    stop : callable, optional
        Returns True to end spinning (for tests); default: until shutdown.

    Returns
    -------
    int
        0, or 1 if a node refused to start.
    """

    host = rclpy.create_node("formation_host", context=context,
                             parameter_overrides=[Parameter("use_sim_time", value=shared_clock)])
    nodes: list[FormationNode] = []
    dispatch = OdomDispatch() if shared_odom else None
    ex = None
    try:
        for s in specs:
            params = dict(s.get("parameters", {}))
            if shared_clock:
                params["use_sim_time"] = False
            try:
                node = FormationNode(namespace=s["namespace"], context=context, own_deadline_timer=False,
                                     odom_dispatch=dispatch, parameter_overrides=_overrides(params))
            except FormationNodeError:
                return 1
            if shared_clock:
                host._time_source.attach_clock(node.get_clock())
            nodes.append(node)
        if dispatch is not None:
            dispatch.subscribe(host)
        # the many nodes' long-lived objects leave the collector's generations: full collections stay cheap
        gc.collect()
        gc.freeze()

        def deadlines() -> None:
            now = time.monotonic()
            for n in nodes:
                n.check_deadline(now)

        wait = min((n.neighbour_wait_s for n in nodes), default=0.05)
        host.create_timer(max(wait / 2.0, 0.005), deadlines, clock=Clock(clock_type=ClockType.STEADY_TIME))
        ex = make_executor(executor, context=context)
        ex.add_node(host)
        for n in nodes:
            ex.add_node(n)
        while rclpy.ok(context=context) and not (stop is not None and stop()):
            ex.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        gc.unfreeze()
        if ex is not None:
            ex.shutdown()
        for n in nodes:
            n.destroy_node()
        host.destroy_node()
    return 0


def main(args: list[str] | None = None) -> int:
    """Run one formation node (or, with ``--spec-file FILE``, every node
    listed in a YAML file ``[{namespace: /agv2, parameters: {...}}, ...]``
    in this one process). Returns the exit code (1: refused to start).

    Non-ROS options (before ``--ros-args``): ``--executor {events,single}``
    (default events), ``--spec-file FILE``, ``--odom-dispatch
    {shared,per-node}`` (with ``--spec-file``: one odometry subscription per
    topic for all hosted nodes, the default, or one per node; see
    :func:`run_many`).
    """
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog="agv-formation-node")
    parser.add_argument("--executor", choices=EXECUTORS, default="events")
    parser.add_argument("--spec-file", default=None)
    parser.add_argument("--odom-dispatch", choices=("shared", "per-node"), default="shared")
    opts, _ = parser.parse_known_args(remove_ros_args(argv))
    if not opts.spec_file:
        return run_node(argv, FormationNode, logger_name="formation", logged=(FormationNodeError,),
                        executor=opts.executor)
    import yaml

    with open(opts.spec_file, encoding="utf-8") as f:
        specs = yaml.safe_load(f)
    rclpy.init(args=argv)
    try:
        return run_many(specs, executor=opts.executor, shared_odom=opts.odom_dispatch == "shared")
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
