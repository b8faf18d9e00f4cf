"""ROS 2 node ``formation`` (in ``/<agv>``): the leader or follower law of one
AGV. Every decision (hold reasons and their order, the settle rule, the
leader's arrival, lock-step readiness) is made by the pure
:class:`formation_control.controller.FormationController`; this module
converts messages, keeps wall-clock deadlines and publishes. Its parameters
are the rows of :data:`agv_ros.schemas.FORMATION`.

Role ``leader``: tracks the latched ``/leader_path`` (parameter
``path_topic``) with :func:`consensus.leader_command` (Eq. 28) and stops for
good within ``xy_goal_tolerance`` of its last point (until a new path
arrives; a path equal to the one tracked, points and yaws, as a restarted
planner publishes it again, is kept: tracking goes on). Role
``follower``: :func:`consensus.follower_command` (Eqs. 26-27) over its
graph neighbours' odometry only, slots in the leader's body frame,
formation heading from the reference neighbours
(:meth:`CommGraph.heading_weights`, documented in consensus.py). Both
convert the planar request with :func:`unicycle.unicycle_command` inside the
limits.

Safety layer (parameter ``safety``, default on): the command passes through
:class:`formation_control.safety.SafetyFilter` with this AGV's own scan
(``/<agv>/scan``, sensor_msgs/LaserScan, parameter ``scan_topic``) and the
odometry it already hears; what it did goes to /diagnostics (``safety_*``
values), a stall is logged (WARN) and reported, and ``safety_markers``
(MarkerArray) shows the obstacle points it constrained on. A stalled leader
publishes the scan returns it does not know on ``/<agv>/blocked``
(geometry_msgs/PoseArray, frame ``map``): the planner re-plans round them.

The leader's progress, relayed (beyond the paper): every AGV that a
follower two or more hops from the leader reads publishes its estimate of
the leader's arc length on the path on ``/<agv>/leader_arc``
(geometry_msgs/PoseStamped, frame ``leader_path``; the orientation: the
formation's turn round the leader at a goal with a yaw, so far) just before
its command; such a follower subscribes to its reference neighbours' and
uses their estimate, carried forward to its own step
(:meth:`FormationController.neighbour_arc`). Without one (none yet, or
stale, or on another path) it reads the progress from their places as
before.

Lock-step: the node answers exactly one ``cmd_vel`` per simulator step, when
it holds its own odometry for ``t_k``, every neighbour's odometry for
``t_k`` and its scan for ``t_k`` (when one is due, see :meth:`FormationNode.scan_ready`),
or after ``neighbour_wait_s`` wall seconds with the latest it has. The
formation law, which needs no scan, is computed as soon as the odometry is
in, while the simulator still casts the scans (it publishes them after the
odometry).
A non-finite own odometry is answered with a zero command (the step is not
held up). One exception: a leader that has had no path leaves step 0 (t = 0)
unanswered until its path arrives (:meth:`FormationNode.waits_for_path`), so
that a simulator holding time for the paths starts the clock with it.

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

No own odometry at all within ``startup_timeout_s`` wall seconds of the
start (when > 0; ``agv-fleet up`` and the demo set it): the node logs an
ERROR and its process exits with :data:`agv_ros.runtime.EXIT_RETRY` (75),
so that the supervisor starts it again (a hosting process of
:func:`run_many` exits when any of its nodes gives up).

Hosting many nodes in one process: :func:`run_many` (also ``main
--spec-file FILE``) adds several nodes to one executor, with one shared
steady-clock timer for the neighbour deadlines and, optionally, one shared
``/clock`` subscription. Its nodes answer together (:class:`AnswerBatch`):
a node whose inputs of a step are all here waits until the executor has
nothing more to deliver, and then every waiting node is answered by one
:func:`formation_control.controller.answer_many` call (the same commands
as one by one, with their safety layers' array work done for all at once).
"""

from __future__ import annotations

if __name__ == "__main__":  # run as a program: stop signals are caught from here on (agv_ros.signals)
    from agv_ros.signals import install_early

    install_early()

import argparse
import gc
import math
import sys
import time
from collections.abc import Mapping, Sequence

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.type_description_service import START_TYPE_DESCRIPTION_SERVICE_PARAM
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray

from agv_common.errors import ParameterError
from agv_ros.cdr import TwistWriter
from agv_ros.conversions import (
    MessageError,
    arc_estimate_msg,
    diagnostic_array,
    formation_markers,
    laser_scan_wire_to_arrays,
    msg_to_arc_estimate,
    odometry_wire_to_arrays,
    path_end_yaw,
    path_start_yaw,
    path_to_array,
    points_to_pose_array,
    safety_markers,
    sec_to_time,
)
from agv_ros.host_specs import HostSpecError, load_host_specs
from agv_ros.params import declare, on_set, overrides, values
from agv_ros.qos import LATCHED, STATE, STATUS
from agv_ros.runtime import EXECUTORS, EXIT_RETRY, make_executor, ros_process, run_node, shutdown_executor, spin
from agv_ros.schemas import FORMATION, FormationConfig, parse_edges
from formation_control.controller import Answer, FormationController, answer_many

__all__ = ["AnswerBatch", "FormationNode", "FormationNodeError", "OdomDispatch", "parse_edges", "read_odometry",
           "run_many", "main"]

class FormationNodeError(ParameterError):
    """The formation node's parameters are invalid (it refuses to start)."""


def read_odometry(buf: bytes) -> tuple:
    """``(pose, vel, t, None)`` of a valid serialized Odometry (a ``raw=True``
    subscription's bytes; see :func:`agv_ros.conversions.odometry_wire_to_arrays`),
    ``(None, None, nan, exc)`` of an invalid one: the arguments of
    :meth:`FormationNode.own_odometry` / :meth:`FormationNode.neighbour_odometry`."""
    try:
        pose, vel, t = odometry_wire_to_arrays(buf)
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
            host.create_subscription(Odometry, topic, self._callback(recv), STATE, raw=True)
        return len(self.receivers)

    @staticmethod
    def _callback(recv: list[tuple[FormationNode, int]]):
        def cb(buf: bytes) -> None:
            data = read_odometry(buf)
            for node, j in recv:
                if j < 0:
                    node.own_odometry(*data)
                else:
                    node.neighbour_odometry(j, *data)

        return cb


class AnswerBatch:
    """The answers of the formation nodes of one process, computed together
    (:func:`run_many`).

    A node whose neighbours' odometry of the step is in hands its inputs to
    :meth:`defer` instead of answering; :meth:`after_spin`, called by the spin
    loop after every ``spin_once``, runs :meth:`flush` as soon as a
    ``spin_once`` delivered no input (the executor has nothing more for now),
    and otherwise asks for the next ``spin_once`` without waiting. A flush
    computes the formation law of every waiting node that has none yet
    (:meth:`FormationController.law`, which needs no scan), then answers in
    one ``answer_many`` the nodes whose scan of the step is in
    (:meth:`FormationNode.scan_ready`) or whose wait ran out; the others keep
    their law and wait for their scan. The simulator publishes the odometry
    before the scans, so the laws are computed while it still computes the
    scans. A node that publishes a hold meanwhile (invalid own odometry, the
    simulator gone) drops its waiting answer.

    Attributes
    ----------
    flushes, answers : int
        :meth:`flush` calls that answered at least one node, and the answers
        they gave.
    """

    def __init__(self, idle_timeout_s: float = 0.1) -> None:
        self.idle_timeout_s = float(idle_timeout_s)
        #: node -> [pose, vel, t, answer without waiting for the scan] (its law: FormationNode.law_of)
        self.pending: dict[FormationNode, list] = {}
        self.heard = False  # an input arrived since the last after_spin
        self.flushes = self.answers = 0

    def defer(self, node: FormationNode, pose: np.ndarray, vel: np.ndarray, t: float, force: bool = False) -> None:
        """Queue ``node``'s answer for own odometry ``(pose, vel, t)`` (again
        for the same step: its law is kept); ``force``: answer at the next
        flush whether its scan is in or not (the neighbour wait ran out)."""
        item = self.pending.get(node)
        if item is not None and item[2] == t:
            item[3] = item[3] or force
        else:
            self.pending[node] = [pose, vel, t, force]
        self.heard = True

    def discard(self, node: FormationNode) -> None:
        """Drop ``node``'s waiting answer (it published a hold instead)."""
        self.pending.pop(node, None)

    def flush(self) -> int:
        """Compute the waiting nodes' laws, answer those whose scan is in (one
        ``answer_many``) and publish the answers in the order the nodes became
        ready; returns how many were answered."""
        if not self.pending:
            return 0
        laws = {node: node.law_of(*item[:3]) for node, item in self.pending.items()}
        due = [(node, item) for node, item in self.pending.items() if item[3] or node.scan_ready(item[2])]
        if not due:
            return 0
        for node, _ in due:
            del self.pending[node]
        t0 = time.thread_time()
        answers = answer_many([node.ctl for node, _ in due], [x[0] for _, x in due], [x[1] for _, x in due],
                              [x[2] for _, x in due], [node.scan for node, _ in due], [laws[node] for node, _ in due])
        share = (time.thread_time() - t0) / len(due)  # one call for all: each node its share of its CPU time
        for (node, (pose, _, t, _)), ans in zip(due, answers, strict=True):
            node.law_cpu_s += share
            node._answered()
            node._deliver(ans, pose, t)
        self.flushes += 1
        self.answers += len(due)
        return len(due)

    def after_spin(self) -> float:
        """Flush when the last ``spin_once`` delivered no input; returns the
        timeout of the next ``spin_once``: 0 while inputs arrive for waiting
        nodes, else the idle timeout (after a flush the nodes left wait for
        their scans, which wake the executor)."""
        heard, self.heard = self.heard, False
        if not self.pending:
            return self.idle_timeout_s
        if heard:
            return 0.0
        self.flush()
        return self.idle_timeout_s


class FormationNode(Node):
    """Leader or follower formation node (see the module docstring): wiring of
    one :class:`formation_control.controller.FormationController`.

    Parameters
    ----------
    own_deadline_timer : bool
        Create the node's own steady timer for the neighbour deadline (True
        for a node alone in its process; :func:`run_many` shares one).
    odom_dispatch : OdomDispatch, optional
        When given, the node creates no odometry subscription of its own but
        registers its topics with this dispatcher (:func:`run_many`: one
        subscription per topic for every node of the process).
    batch : AnswerBatch, optional
        When given, the node's answers are computed together with the other
        nodes' of the batch (:func:`run_many`); None: each when it is ready.
    **kwargs
        Passed to :class:`rclpy.node.Node` (``namespace``, ``context``,
        ``parameter_overrides``, ...).

    Raises
    ------
    FormationNodeError
        When a parameter or the graph is invalid; the reason is logged first.
    """

    def __init__(self, node_name: str = "formation", *, own_deadline_timer: bool = True,
                 odom_dispatch: OdomDispatch | None = None, batch: AnswerBatch | None = None, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self._odom_dispatch = odom_dispatch
        self._batch = batch
        try:
            declare(self, FORMATION)
            given = values(self, FORMATION)
            given["agent"] = given["agent"] or self.get_namespace().strip("/").split("/")[-1]
            cfg: FormationConfig = FORMATION.configure(given)
        except ParameterError as exc:
            self.get_logger().error(f"refusing to start: {exc}")
            raise FormationNodeError(str(exc)) from None
        self.add_on_set_parameters_callback(on_set(FORMATION, self._apply))
        self._setup(cfg)
        self._deadline_timer = None
        if own_deadline_timer:
            self._deadline_timer = self.create_timer(
                max(self.neighbour_wait_s / 2.0, 0.005), lambda: self.check_deadline(time.monotonic()),
                clock=Clock(clock_type=ClockType.STEADY_TIME))

    # ------------------------------------------------------------ set-up
    def _setup(self, cfg: FormationConfig) -> None:
        s = cfg.controller
        self.ctl = FormationController(s)
        self.agent, self.role, self.leader, self.dt = s.agent, s.role, s.graph.leader, s.dt_s
        self.nbrs = self.ctl.neighbours
        self.path_topic = cfg.path_topic
        self.neighbour_wait_s = cfg.neighbour_wait_s
        self.own_wall_timeout = cfg.own_odom_wall_timeout_s
        self.startup_timeout = cfg.startup_timeout_s
        self._start_wall = time.monotonic()
        #: Set when the node gives up (no own odometry within startup_timeout_s): the process exits with it.
        self.exit_code: int | None = None
        self.marker_period = cfg.marker_period
        self.diag_period = cfg.diagnostics_period
        # wiring state (the control state lives in self.ctl)
        self.own = None  # (pose (3,), vel (2,), t)
        self.pending = False  # own odometry waits for its answer
        self._law: tuple[float, Answer] | None = None  # (t, the law of step t) computed before its scan came
        self._pending_wall = 0.0
        self._own_wall = 0.0
        self.sim_stale = False
        self.last_cmd = np.zeros(2)
        self.hold_reason = ""
        # counters
        #: CPU seconds (this thread's) the law took so far: FormationController.law and .answer, the
        #: safety layer and the unicycle mapping included (a host's answer_many shared out evenly)
        self.law_cpu_s = 0.0
        self.n_answers = 0
        self.n_bad_odom = 0
        self.n_bad_path = 0
        self._path_msg_key: tuple | None = None  # (points bytes, start yaw, end yaw) of the path tracked
        self.n_holds = 0
        self.n_bad_scan = 0
        self.scan = None  # the latest valid scan (formation_control.safety.Scan)
        self.safety_report = None
        self._next_marker_t = -math.inf
        self._next_diag_t = -math.inf
        self._last_log = {}

        # subscriptions first, then the publisher the simulator waits for
        if self._odom_dispatch is None:
            self.create_subscription(Odometry, "odom", self._on_own_odom, STATE, raw=True)
            self._nb_subs = [self.create_subscription(Odometry, f"/{n}/odom", self._nb_callback(j), STATE, raw=True)
                             for j, n in enumerate(self.nbrs)]
        else:  # run_many: the host subscribes once per topic and hands the arrays to every receiver
            self._odom_dispatch.register(self.resolve_topic_name("odom"), self, -1)
            for j, n in enumerate(self.nbrs):
                self._odom_dispatch.register(f"/{n}/odom", self, j)
            self._nb_subs = []
        self._cmd_wire = TwistWriter()  # every answer sent as bytes (agv_ros.cdr: no message objects)
        if self.role == "leader" or s.frame == "path":  # path-frame followers lay their slots along it
            self.create_subscription(Path, self.path_topic, self._on_path, LATCHED)
        self._use_scan = s.safety.enabled and bool(cfg.scan_topic)
        self._scan_sub = None
        if self._use_scan:
            self._scan_sub = self.create_subscription(LaserScan, cfg.scan_topic, self._on_scan, STATE, raw=True)
        self._markers_pub = self.create_publisher(MarkerArray, "formation_markers", 1)
        self._safety_pub = self.create_publisher(MarkerArray, "safety_markers", 1)
        self._blocked_pub = self.create_publisher(PoseArray, "blocked", 10) if self.role == "leader" else None
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATUS)
        # the leader's progress, relayed hop by hop (FormationController.arc): read from the
        # references by a follower that does not hear the leader, published by the AGVs read
        for j in self.ctl.arc_sources:
            self.create_subscription(PoseStamped, f"/{self.nbrs[j]}/leader_arc", self._arc_callback(j), STATE)
        self._arc_pub = self.create_publisher(PoseStamped, "leader_arc", STATE) if self.ctl.arc_wanted else None
        self.n_bad_arc = 0
        self._cmd_pub = self.create_publisher(Twist, "cmd_vel", STATE)
        self.get_logger().info(
            f"{self.role} {self.agent}: listens to {list(self.nbrs) or '(nobody)'}, slot {self.ctl.own_slot.tolist()}, "
            f"dt {self.dt:g} s, epsilon {s.follower.epsilon:g}")

    def _apply(self, changes: dict) -> None:
        """Run-time changes of the settable parameters (already checked by the schema)."""
        for name, attr in (("neighbour_wait_s", "neighbour_wait_s"), ("marker_period", "marker_period"),
                           ("diagnostics_period", "diag_period"), ("own_odom_wall_timeout_s", "own_wall_timeout")):
            if name in changes:
                setattr(self, attr, float(changes[name]))

    @property
    def path(self) -> np.ndarray | None:
        """The leader's current path (P, 2), or None."""
        return self.ctl.path

    @property
    def arrived(self) -> bool:
        """The leader stopped at the end of its path."""
        return self.ctl.arrived

    @property
    def nb_bad(self) -> np.ndarray:
        """Per neighbour: its latest odometry was invalid."""
        return self.ctl.nb_bad

    def _warn_once(self, key: str, text: str, period_s: float = 2.0) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -math.inf) >= period_s:
            self._last_log[key] = now
            self.get_logger().warning(text)

    # ------------------------------------------------------------ callbacks
    def _on_own_odom(self, buf: bytes) -> None:
        self.own_odometry(*read_odometry(buf))

    def own_odometry(self, pose, vel, t: float, exc: MessageError | None = None) -> None:
        """Handle own odometry already converted by :func:`read_odometry`
        (``exc`` set: it was invalid)."""
        if exc is not None:
            self.n_bad_odom += 1
            self._warn_once("own", f"dropped own odometry: {exc} [{self.n_bad_odom} bad so far]; holding")
            self.pending = False
            self._publish_cmd(np.zeros(2), "own odometry invalid")
            return
        self._heard()
        self.own = (pose, vel, t)
        self.pending = True
        self._pending_wall = self._own_wall = time.monotonic()
        self.sim_stale = False
        self._progress()

    def _progress(self) -> None:
        """Lock-step: go as far as the inputs of the waiting step allow. Once
        every neighbour's odometry of step ``t`` is in, the formation law
        (which needs no scan); once the scan is in too (:meth:`scan_ready`),
        the answer. In a batch (:class:`AnswerBatch`) both happen at its next
        flush."""
        if not self.pending:
            return
        pose, vel, t = self.own
        if not self.ctl.ready(t) or self.waits_for_path(t):
            return
        if self._batch is not None:
            self._batch.defer(self, pose, vel, t)
            return
        self.law_of(pose, vel, t)
        if self.scan_ready(t):
            self._answer()

    def waits_for_path(self, t: float) -> bool:
        """A leader that has had no path leaves step 0 (``t = 0``) unanswered
        until its path is in: a lock-step simulator holding time for the paths
        (``hold_until_path``) starts the clock only once every AGV answered
        step 0, so no sim time passes while this leader's path is still on
        its way (its planner's publisher matched late, say)."""
        return self.role == "leader" and self.ctl.path is None and t <= 0.0

    def law_of(self, pose: np.ndarray, vel: np.ndarray, t: float) -> Answer:
        """The formation law of the waiting step ``t``, computed once
        (:meth:`FormationController.law`) and kept until the step is answered."""
        if self._law is None or self._law[0] != t:
            t0 = time.thread_time()
            self._law = (t, self.ctl.law(pose, vel, t))
            self.law_cpu_s += time.thread_time() - t0
        return self._law[1]

    def _answered(self) -> None:
        """The waiting step is answered: nothing waits, no law is kept."""
        self.pending = False
        self._law = None

    def scan_ready(self, t: float) -> bool:
        """The scan of step ``t`` is in, or none is due: the next one comes
        ``scan_time`` after the last. Before the first scan: ready unless a
        simulator publishes scans (its publisher is matched), so a node whose
        simulator sends none is not held up."""
        sc = self.scan
        if sc is None:
            return self._scan_sub is None or self._scan_sub.get_publisher_count() == 0
        return sc.t >= t - 1e-6 or sc.t + sc.scan_time > t + 1e-6

    def _heard(self) -> None:
        """An input arrived: a batch waits for the executor's next one before answering."""
        if self._batch is not None:
            self._batch.heard = True

    def _on_scan(self, buf: bytes) -> None:
        self._heard()
        try:
            self.scan = laser_scan_wire_to_arrays(buf)
        except MessageError as exc:
            self.n_bad_scan += 1
            self._warn_once("scan", f"dropped scan: {exc} [{self.n_bad_scan} bad so far]")
            return
        self._progress()

    def _nb_callback(self, j: int):
        def cb(buf: bytes) -> None:
            self.neighbour_odometry(j, *read_odometry(buf))

        return cb

    def _arc_callback(self, j: int):
        def cb(msg: PoseStamped) -> None:
            self._heard()
            try:
                est = msg_to_arc_estimate(msg)
            except MessageError as exc:
                self.n_bad_arc += 1
                self._warn_once(f"arc{j}", f"dropped leader_arc of {self.nbrs[j]}: {exc} "
                                f"[{self.n_bad_arc} bad so far]; reading the leader's progress from its place")
                return
            self.ctl.neighbour_arc(j, est)

        return cb

    def neighbour_odometry(self, j: int, pose, vel, t: float, exc: MessageError | None = None) -> None:
        """Handle neighbour ``j``'s odometry already converted by
        :func:`read_odometry` (``exc`` set: it was invalid)."""
        if exc is not None:
            self.n_bad_odom += 1
            self.ctl.neighbour_invalid(j)
            self._warn_once(f"nb{j}", f"dropped odometry of {self.nbrs[j]}: {exc} "
                            f"[{self.n_bad_odom} bad so far]; holding")
            return
        self._heard()
        self.ctl.neighbour_odometry(j, pose, vel, t)
        self._progress()

    def _on_path(self, msg: Path) -> None:
        try:
            pts = path_to_array(msg)
            start_yaw, end_yaw = path_start_yaw(msg), path_end_yaw(msg)
        except MessageError as exc:
            self.n_bad_path += 1
            self._warn_once("path", f"dropped path on {self.path_topic}: {exc} [{self.n_bad_path} bad]; "
                            + ("keeping the last good path" if self.ctl.path is not None else "holding"), 0.0)
            return
        key = (pts.tobytes(), start_yaw, end_yaw)
        if key == self._path_msg_key:  # a restarted planner publishing its saved path again
            self.get_logger().info(f"the same path again on {self.path_topic}: kept, tracking goes on")
            return
        self._path_msg_key = key
        self.ctl.set_path(pts, start_yaw, end_yaw)
        fr = self.ctl.frame
        self.get_logger().info(f"new path: {len(pts)} points to ({pts[-1, 0]:.2f}, {pts[-1, 1]:.2f}); "
                               f"formation shape from {fr.sigma_allowed.min():.2f} to 2 along it"
                               + ("; the formation turns round the leader first" if fr.rigid_start else "")
                               + (f"; at the goal the formation turns {math.degrees(fr.end_turn_rad):.0f} deg "
                                  "round the leader to the goal's yaw" if fr.end_turn_rad else ""))
        if fr.end_turn_blocked and self.role == "leader":
            self.get_logger().warn("the goal's yaw cannot be turned to by the whole formation there (a slot's "
                                   "sweep round the goal is not clear of the map by radius + margin): only the "
                                   "leader turns, the followers keep the last leg's slots")
        self._progress()  # a step 0 left waiting for the path (waits_for_path) is answered now

    def check_deadline(self, now_wall: float) -> None:
        """Answer with the latest neighbour data if a step waited longer than
        ``neighbour_wait_s`` wall seconds (called by a steady timer)."""
        if self.pending and now_wall - self._pending_wall > self.neighbour_wait_s:
            if not self.waits_for_path(self.own[2]):
                self._answer(force=True)
        elif (self.own is None and self.startup_timeout > 0 and self.exit_code is None
              and now_wall - self._start_wall > self.startup_timeout):
            # never heard its own odometry: a process that hears nothing is started again by its supervisor
            self.get_logger().error(
                f"no own odometry in the {self.startup_timeout:g} s (wall) since this node started (path "
                f"{'heard' if self.ctl.path is not None else 'not heard either'}): exiting with code "
                f"{EXIT_RETRY} to be started again")
            self.exit_code = EXIT_RETRY
        elif (self.own is not None and not self.sim_stale and self.own_wall_timeout > 0
              and now_wall - self._own_wall > self.own_wall_timeout):
            # no own odometry for a while: the simulator died or stalls; stop commanding motion
            self.sim_stale = True
            self._publish_cmd(np.zeros(2), f"no own odometry for {now_wall - self._own_wall:.1f} s (wall): "
                              "simulator gone or stalled")

    # ------------------------------------------------------------ the law
    def _answer(self, force: bool = False) -> None:
        """Answer the waiting step now (``force``: in a batch, at its next
        flush, whether the scan is in or not)."""
        pose, vel, t = self.own
        if self._batch is not None:
            self._batch.defer(self, pose, vel, t, force=force)  # answered with the others (AnswerBatch.flush)
            return
        law = self.law_of(pose, vel, t)
        self._answered()
        t0 = time.thread_time()
        ans = self.ctl.answer(pose, vel, t, self.scan, law)
        self.law_cpu_s += time.thread_time() - t0
        self._deliver(ans, pose, t)

    def _deliver(self, ans: Answer, pose: np.ndarray, t: float) -> None:
        """Log, report and publish the answer ``ans`` to own odometry ``pose`` of step ``t``."""
        if ans.arrived_now:
            self.get_logger().info(f"goal reached at t={t:.2f} s ({self.ctl.distance_to_goal_m:.3f} m)")
        was_stalled = self.safety_report is not None and self.safety_report.stalled
        rep = self.safety_report = ans.safety
        if rep is not None:
            if rep.stall_started:
                self.get_logger().warning(
                    f"stalled at t={t:.2f} s: the safety layer has held a command of "
                    f"{rep.nominal[0]:.2f} m/s for {self.ctl.settings.safety.stall_s:g} s "
                    f"(closest obstacle {rep.min_gap_m:.2f} m from the disc)")
                self._diag("WARN", "stalled: the safety layer holds the command", t)
            if ans.blocked is not None and self._blocked_pub is not None:
                self._blocked_pub.publish(points_to_pose_array(ans.blocked, sec_to_time(t)))
                self.get_logger().warning(f"asking the planner for a way round {len(ans.blocked)} scan returns "
                                          f"(/{self.agent}/blocked)")
            elif was_stalled and not rep.stalled:
                self.get_logger().info(f"stall resolved at t={t:.2f} s")
        if self._arc_pub is not None and self.ctl.arc is not None:  # before the command: read at the next step
            self._arc_pub.publish(arc_estimate_msg(self.ctl.arc))
        self._publish_cmd(ans.cmd, ans.hold_reason)
        self._periodic(t, pose)

    def _publish_cmd(self, cmd: np.ndarray, reason: str) -> None:
        if self._batch is not None:
            self._batch.discard(self)  # a hold published now replaces an answer still waiting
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
        self._cmd_pub.publish(self._cmd_wire.write(float(cmd[0]), float(cmd[1])))
        self.n_answers += 1

    def _periodic(self, t: float, pose: np.ndarray) -> None:
        if self.marker_period > 0 and t >= self._next_marker_t:
            self._next_marker_t = t + self.marker_period
            if self._markers_pub.get_subscription_count():  # nobody visualises: the markers are not built
                nb = self.ctl.nb_odom
                pos = np.vstack([pose[:2], nb[:, :2]]) if len(self.nbrs) else pose[None, :2]
                pos = np.nan_to_num(pos)
                links = [(0, j + 1) for j in range(len(self.nbrs)) if np.isfinite(self.ctl.nb_t[j])]
                desired = self.ctl.desired_xy
                slots = desired[None, :] if desired is not None else np.zeros((0, 2))
                self._markers_pub.publish(formation_markers(pos, slots, links, sec_to_time(t), ns=self.agent))
            rep = self.safety_report
            if rep is not None and self._safety_pub.get_subscription_count():
                self._safety_pub.publish(safety_markers(pose[:2], rep.points, rep.active_points, sec_to_time(t),
                                                        rep.slowdown, ns=f"{self.agent}/safety"))
        self._periodic_diag(t)

    def _periodic_diag(self, t: float) -> None:
        if self.diag_period > 0 and t >= self._next_diag_t:
            self._next_diag_t = t + self.diag_period
            level = "WARN" if self.hold_reason else "OK"
            text = f"holding: {self.hold_reason}" if self.hold_reason else (
                "arrived" if self.ctl.arrived else "tracking")
            self._diag(level, text, t)

    def _diag(self, level: str, text: str, t: float) -> None:
        values = {"role": self.role, "t": f"{t:.3f}", "answers": self.n_answers, "law_cpu_s": f"{self.law_cpu_s:.6f}",
                  "bad_odometry": self.n_bad_odom, "holds": self.n_holds,
                  "cmd_v": f"{self.last_cmd[0]:.3f}", "cmd_omega": f"{self.last_cmd[1]:.3f}"}
        if self.role == "leader":
            values.update({"arrived": self.ctl.arrived, "distance_to_goal_m": f"{self.ctl.distance_to_goal_m:.3f}",
                           "bad_paths": self.n_bad_path})
        else:
            values["slot_error_m"] = f"{self.ctl.error_m:.3f}"
            arc = self.ctl.arc
            values["leader_arc_m"] = "none" if arc is None else f"{arc.s_m:.3f}"
            if self.ctl.arc_sources:
                values["bad_leader_arc"] = self.n_bad_arc
        rep = self.safety_report
        if rep is not None:
            values.update({"safety_active": rep.active, "safety_slowdown": f"{rep.slowdown:.3f}",
                           "safety_min_gap_m": f"{rep.min_gap_m:.3f}", "safety_relaxed": rep.relaxed or "none",
                           "safety_modified_steps": self.ctl.safety.modified_steps,
                           "stalls": self.ctl.safety.stalls,
                           "bad_scans": self.n_bad_scan})
        self._diag_pub.publish(diagnostic_array(f"formation: {self.agent}", level, text, values,
                                                stamp=sec_to_time(t), hardware_id=self.agent))


# ------------------------------------------------------------------ hosting
def run_many(specs: Sequence[Mapping], *, context=None, executor: str = "events",
             shared_clock: bool = True, shared_odom: bool = True, stop=None, host_name: str = "formation_host",
             parameter_services: bool = True) -> int:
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
        Returns True to end spinning (a stop signal, a test); default: until shutdown.
    host_name : str
        Name of the process's own node (``/formation_host`` by default; each
        process of a fleet gets its own, ``/formation_host1`` ...).
    parameter_services : bool
        When False, the hosted nodes start without rclpy's parameter and
        type-description services (7 services, 14 DDS endpoints of a hosted
        node's 23; the host node keeps its own): their parameters are then
        read and set only through the spec file, not at run time.

    Returns
    -------
    int
        0, 1 if a node refused to start, or the exit code of the first node
        that gave up (:data:`agv_ros.runtime.EXIT_RETRY`).
    """

    host = rclpy.create_node(host_name, context=context,
                             parameter_overrides=[Parameter("use_sim_time", value=shared_clock)])
    nodes: list[FormationNode] = []
    dispatch = OdomDispatch() if shared_odom else None
    batch = AnswerBatch()
    gave_up: list[FormationNode] = []  # filled by the deadline timer: no scan of every node per callback
    ex = None
    try:
        for s in specs:
            params = dict(s.get("parameters", {}))
            if shared_clock:
                params["use_sim_time"] = False
            extra = [] if parameter_services else [Parameter(START_TYPE_DESCRIPTION_SERVICE_PARAM, value=False)]
            try:
                node = FormationNode(namespace=s["namespace"], context=context, own_deadline_timer=False,
                                     odom_dispatch=dispatch, batch=batch,
                                     parameter_overrides=overrides(params) + extra,
                                     start_parameter_services=parameter_services)
            except FormationNodeError:
                return 1
            if shared_clock:
                host._time_source.attach_clock(node.get_clock())
            nodes.append(node)
        if dispatch is not None:
            dispatch.subscribe(host)
        names = [n.agent for n in nodes]
        host.get_logger().info(f"hosting {len(nodes)} formation node(s): "
                               + (", ".join(names) if len(names) <= 6 else f"{names[0]} ... {names[-1]}"))
        if nodes and not parameter_services:
            host.get_logger().info("the hosted nodes have no parameter services (their parameters come from the "
                                   "spec file only); this host node has its own")
        # the many nodes' long-lived objects leave the collector's generations: full collections stay cheap
        gc.collect()
        gc.freeze()

        def deadlines() -> None:
            now = time.monotonic()
            for n in nodes:
                n.check_deadline(now)
                if n.exit_code is not None and not gave_up:
                    gave_up.append(n)

        def done() -> bool:
            return bool(gave_up) or (stop is not None and stop())

        wait = min((n.neighbour_wait_s for n in nodes), default=0.05)
        host.create_timer(max(wait / 2.0, 0.005), deadlines, clock=Clock(clock_type=ClockType.STEADY_TIME))
        ex = make_executor(executor, context=context)
        ex.add_node(host)
        for n in nodes:
            ex.add_node(n)
        spin(ex, context, stop=done, between=batch.after_spin)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        gc.unfreeze()
        if batch.flushes:
            host.get_logger().info(f"answered {batch.answers} step(s) of the hosted nodes in {batch.flushes} "
                                   f"batch(es), {batch.answers / batch.flushes:.1f} a batch")
        shutdown_executor(ex, [*nodes, host])
    return gave_up[0].exit_code if gave_up else 0


def main(args: list[str] | None = None) -> int:
    """Run one formation node (or, with ``--spec-file FILE``, every node
    listed in a YAML file (:mod:`agv_ros.host_specs`: ``[{namespace: /agv2,
    parameters: {...}}, ...]``, or ``{common: {...}, nodes: [...]}``) in this
    one process). Returns the exit code (1: refused to start).

    Non-ROS options (before ``--ros-args``): ``--executor {events,single}``
    (default events), ``--spec-file FILE``, ``--odom-dispatch
    {shared,per-node}`` (with ``--spec-file``: one odometry subscription per
    topic for all hosted nodes, the default, or one per node; see
    :func:`run_many`), ``--host-name NAME`` (with ``--spec-file``: the
    process's own node), ``--parameter-services {on,off}`` (with
    ``--spec-file``: the hosted nodes' parameter services, default on; see
    :func:`run_many`).
    """
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(prog="agv-formation-node")
    parser.add_argument("--executor", choices=EXECUTORS, default="events")
    parser.add_argument("--spec-file", default=None)
    parser.add_argument("--odom-dispatch", choices=("shared", "per-node"), default="shared")
    parser.add_argument("--host-name", default="formation_host")
    parser.add_argument("--parameter-services", choices=("on", "off"), default="on")
    opts, _ = parser.parse_known_args(remove_ros_args(argv))
    if not opts.spec_file:
        return run_node(argv, FormationNode, logger_name="formation", logged=(FormationNodeError,),
                        executor=opts.executor)
    try:
        with open(opts.spec_file, encoding="utf-8") as f:
            specs = load_host_specs(f.read(), opts.spec_file)
    except (OSError, HostSpecError) as exc:
        sys.stderr.write(f"agv-formation-node: {exc}\n")
        return 1
    with ros_process(argv, label="formation", logger_name=opts.host_name) as signals:  # as run_node
        if signals is None:
            return 0
        return run_many(specs, executor=opts.executor, shared_odom=opts.odom_dispatch == "shared",
                        stop=signals.requested, host_name=opts.host_name,
                        parameter_services=opts.parameter_services == "on")


if __name__ == "__main__":
    sys.exit(main())
