"""One AGV's formation controller as a pure state machine: odometry and path
in; command, hold reason and arrival out.

The formation node (:mod:`agv_ros.formation_node`) and the offline runner
(:mod:`agv_fleet.offline`) only feed this class; every decision of the
control loop lives here and is unit-tested with numbers. The whole pipeline
of one step, in order:

1. **Where the slots are.** With ``frame="path"`` (default) the slots lie
   along the leader's path and contract where the aisle is narrow
   (:class:`formation_control.pathframe.PathFrame`): every node builds the
   same frame from the latched path and the map. With ``frame="leader"``
   they turn rigidly with the leader's yaw (the paper's Eq. 27).
2. **Leader** (Eq. 28, :func:`consensus.leader_command`): holds until a path
   exists; **turns in place** first when the path's heading differs from its
   yaw by more than ``rotate_min_angle_rad`` (at a yaw rate its farthest
   follower can follow, so the formation turns round rigidly instead of its
   slots crossing); then tracks the path at the Eq. 28 speed times the
   **formation feedback** factor ``1 / (1 + feedback_gain * max(0, e_max -
   feedback_deadband))``, ``e_max`` the largest distance of a follower from
   its slot (the leader hears every follower's odometry for this, beyond
   the paper's graph), so it waits for a lagging formation. At the path's
   end (the path ends at the user's goal) it turns in place to the last
   pose's yaw (within ``yaw_goal_tolerance``) and stops for good:
   :func:`formation_control.arrival.leader_arrived`, the one arrival rule.
   A goal yaw of the goal's own turns the slots round it too
   (:meth:`PathFrame.end_slots`), where their sweep is clear: the leader
   then turns the frame's way round, slowed by the formation feedback.
3. **Follower** (Eqs. 26-27): the consensus law on the slot errors ``e_k =
   x_k - D_k`` of itself and its graph neighbours, ``u_i = eps sum_j a_ij
   (e_j - e_i)``, as a velocity ``u_i / dt`` plus the feed-forward (the
   velocity of its own slot). The leader's arc length ``s_L`` comes from the
   leader's odometry when the follower hears the leader, else from its
   reference neighbours' positions on the path minus their slots. While the
   leader turns round at the start, and while the follower has no path, the
   slots turn rigidly with the leader's yaw (Eq. 27 as the paper writes it);
   while the leader turns to a goal's yaw, they turn round the leader's
   slot as far as the leader has turned (:meth:`PathFrame.end_angle`).
   **Line of sight**: when the straight way to where the law pulls it
   crosses a shelf (a follower lagging round a corner), it drives toward
   the farthest point of the path it can reach straight instead ("straight"
   keeps ``radius + margin / 2`` from the shelves, or no nearer than the
   AGV is already or than the path itself comes there: one that is nearer a
   wall may still drive along it).
   Holds, in this order, while a neighbour's latest odometry was invalid or
   older than ``odom_timeout_s`` (sim time). **Settle rule**: within
   ``settle_tolerance_m`` of its slot while every reference neighbour stands
   still, it stops instead of correcting (no spinning on the spot); one that
   does not hear the leader must also be within ``SETTLE_ALONG`` of that
   along the path (shortfalls there add up down a chain).
4. Both convert the planar request to ``(v, omega)`` inside the limits with
   :func:`unicycle.unicycle_command`.
5. **Safety layer** (not in the paper): the command passes through
   :class:`formation_control.safety.SafetyFilter`, the nearest command that
   keeps a margin from this AGV's scan returns and from the neighbours it
   hears (a control barrier function; it changes nothing where nothing is
   near). :attr:`Answer.safety` says what it did.

:func:`answer_many` answers several controllers at once (a process hosting
many formation nodes): the same answers as one call each, with the safety
layers' array work done for all of them together
(:func:`formation_control.safety.filter_many`).

Lock-step readiness: :meth:`FormationController.ready` tells whether every
neighbour's odometry of the current step has arrived.
"""

from __future__ import annotations

import functools
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from agv_common.angles import wrap_angle
from agv_common.errors import ParameterError, check_nonnegative
from agv_common.limits import AgvLimits
from formation_control import consensus
from formation_control.arrival import STOP_OMEGA_RADPS
from formation_control.graph import CommGraph
from formation_control.pathframe import RATE_STEP_M, PathFrame, shared_frame
from formation_control.safety import (
    SafetyFilter,
    SafetyReport,
    SafetySettings,
    Scan,
    filter_many,
    scan_points_many,
)
from formation_control.shape import SIGMA_ORDERED, FormationShape, ShapeSettings
from formation_control.unicycle import UnicycleGains, limit_command, unicycle_command

__all__ = ["FRAMES", "ROLES", "Answer", "ArcEstimate", "ControllerError", "ControllerSettings", "FormationController",
           "LeaderExtras", "SafetySettings", "answer_many", "clear_shared_shapes", "path_key"]

ROLES = ("leader", "follower")

#: A follower nearer its law's target than this never re-routes (line of sight).
SIGHT_MIN_ERROR_M = 0.3
#: Sampling of a straight way (m) and of the path's candidate points (m).
SIGHT_STEP_M = 0.1
SIGHT_STEP_PATH_M = 0.5
#: A way counts as getting no nearer a shelf than its start within this (m).
SIGHT_TOLERANCE_M = 0.02
#: Grid step (m) on which a follower that does not hear the leader solves for the leader's arc length.
ARC_STEP_M = 0.05
#: The leader drives on until it is within this fraction of ``xy_goal_tolerance``
#: (arrival is still the whole tolerance): stopped on the tolerance's edge, a
#: nudge of its safety layer afterwards would undo the arrival (suite scenario 174).
#: Inside the tolerance it drives straight on (no turn), at least at
#: ``LEADER_CREEP_MPS`` (Eq. 28's speed falls to zero at the goal, and a leader
#: slower than ``arrival.STOP_V_MPS`` would count as standing), and stops once
#: the goal is no longer ahead of it.
LEADER_CREEP_MPS = 0.05
LEADER_STOP_FRACTION = 0.5
#: No progress: a distance that has not fallen by ``PROGRESS_M`` in ``NO_PROGRESS_S``
#: of sim time. A leader within the tolerance then stops where it is; a
#: follower within the tolerance of its slot, beside standing reference
#: neighbours, stops too when its safety layer's rows changed one of its
#: commands in that time (held off its slot by the layer: suite scenario 174
#: turned on the spot for good). Not otherwise: slow on its own way in
#: (turning toward its slot after a give-way) it was stopped 0.23 m off, and
#: the followers behind it in the chain copied the offset (suite scenario 169).
PROGRESS_M = 0.01
NO_PROGRESS_S = 2.0
#: A scan return farther than this from every obstacle of the map is one the
#: map does not show (a parked AGV, a pallet); nearer, it is the map's own.
UNKNOWN_M = 0.1
#: Make room: a follower in front of all its references in the column moves up
#: while an unknown return (``UNKNOWN_M``) behind it is nearer than the column
#: spacing less ``ROOM_SLACK_M``, at ``ROOM_GAIN_PER_S`` times the shortfall.
ROOM_SLACK_M = 0.1
ROOM_GAIN_PER_S = 1.0
#: The settle rule asks a follower that does not hear the leader for this
#: fraction of ``settle_tolerance_m`` along the path (the whole of it across).
#: Reading the leader's progress from a neighbour's place, it inherits that
#: neighbour's shortfall along the path; followers that each stop the
#: tolerance short, approaching from behind, add it up down a chain (suite
#: scenario 96: 0.05 m a hop, 0.34 m at the ninth AGV). Along the path an
#: AGV corrects by driving, without turning on the spot.
SETTLE_ALONG = 0.2
#: A follower that does not hear the leader counts the turn round the start
#: as over once its references are this much farther from the start than their slots.
TURN_LEFT_M = 1.0


@dataclass(frozen=True)
class ArcEstimate:
    """An AGV's estimate of the leader's progress on the current path, which
    it passes to the AGVs that hear it (the leader's own: exact).

    Attributes
    ----------
    s_m : float
        The leader's arc length on the path (m).
    rate_mps : float
        Its rate along the path (m/s).
    t : float
        Sim time (s) the estimate is for.
    path_key : int
        :func:`path_key` of the path it is on (estimates on another path are ignored).
    turn_rad : float
        How far the formation has turned round the leader at the goal
        (:meth:`~formation_control.pathframe.PathFrame.end_angle`; 0 before
        that turn or without one): the leader's yaw tells it, so it is
        relayed with the progress to the followers that do not hear the leader.
    """

    s_m: float
    rate_mps: float
    t: float
    path_key: int
    turn_rad: float = 0.0


def path_key(points: np.ndarray) -> int:
    """A 32-bit checksum of a path's points (P, 2): AGVs that hold the same
    path compute the same key, so an estimate tells which path it is on."""
    return zlib.crc32(np.ascontiguousarray(points, dtype=np.float64).tobytes())


class _Progress:
    """Whether a distance has stopped falling (``PROGRESS_M`` in ``NO_PROGRESS_S``)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.best, self.since = math.inf, math.nan

    def stalled(self, d: float, t: float) -> bool:
        """Record distance ``d`` at sim time ``t``; True when it has not fallen
        by ``PROGRESS_M`` for ``NO_PROGRESS_S``."""
        if math.isnan(self.since) or d < self.best - PROGRESS_M:
            self.best, self.since = d, t
        return t - self.since >= NO_PROGRESS_S


def _root_nearest(s: np.ndarray, r: np.ndarray, near: float) -> float:
    """The root of the sampled function ``r(s)`` nearest ``near`` (linear
    between samples); the sample of smallest ``|r|`` when ``r`` never
    changes sign."""
    a, b = r[:-1], r[1:]
    i = np.flatnonzero((a <= 0.0) & (b >= 0.0) | (a >= 0.0) & (b <= 0.0))
    if i.size == 0:
        return float(s[int(np.argmin(np.abs(r)))])
    den = np.where(b[i] != a[i], b[i] - a[i], 1.0)
    roots = s[i] - a[i] * (s[i + 1] - s[i]) / den
    return float(roots[int(np.argmin(np.abs(roots - near)))])


FRAMES = ("path", "leader")


class ControllerError(ParameterError):
    """The controller's settings are inconsistent (a ``ValueError``)."""


def _check(name: str, value: float, *, positive: bool = False) -> float:
    return check_nonnegative(name, value, positive=positive, error=ControllerError)


@dataclass(frozen=True)
class LeaderExtras:
    """The leader's behaviour beyond Eq. 28 (all documented in the module docstring).

    Parameters
    ----------
    feedback_gain_per_m : float, optional
        Formation feedback gain (default 2.0 1/m; 0 = off: the leader hears
        no follower and drives as the paper's).
    feedback_deadband_m : float, optional
        Slot errors below this do not slow the leader (default 0.1 m).
    rotate_min_angle_rad : float, optional
        Turn in place first when the path's heading differs from the yaw by
        more than this (default 0.6 rad; ``pi`` or more = never).
    rotate_gain_per_s : float, optional
        Yaw-rate gain of the turn in place (default 1.5 1/s).
    replan_on_stall : bool, optional
        When the leader's safety layer reports a stall, ask for a new path
        round what its scan sees (:attr:`Answer.blocked`; default True).
    """

    feedback_gain_per_m: float = 2.0
    feedback_deadband_m: float = 0.1
    rotate_min_angle_rad: float = 0.6
    rotate_gain_per_s: float = 1.5
    replan_on_stall: bool = True

    def __post_init__(self) -> None:
        for name in ("feedback_gain_per_m", "feedback_deadband_m", "rotate_min_angle_rad"):
            object.__setattr__(self, name, _check(name, getattr(self, name)))
        object.__setattr__(self, "rotate_gain_per_s", _check("rotate_gain_per_s", self.rotate_gain_per_s,
                                                             positive=True))


@dataclass(frozen=True, eq=False)
class ControllerSettings:
    """Everything one AGV's controller needs, validated.

    Parameters
    ----------
    agent : str
        This AGV's name (one of ``graph.names``).
    role : {"leader", "follower"}
        Must agree with ``graph.leader``.
    graph : CommGraph
        The communication graph (receiver listens to sender).
    slots : array_like, shape (N, 2)
        Every agent's slot in the leader's frame (metres), ``graph.names`` order.
    dt_s : float
        Control period (s); the simulator's step.
    follower : FollowerGains
    leader : LeaderGains
    unicycle : UnicycleGains
    limits : AgvLimits
    odom_timeout_s : float
        Neighbour odometry older than this (sim s) makes a follower hold (> 0).
    settle_tolerance_m : float
        See the settle rule in the module docstring (>= 0).
    settle_speed_mps : float, optional
        A reference neighbour slower than this stands still (default 0.02).
    frame : {"path", "leader"}, optional
        Where the slots are (default "path"; "leader": the paper's rigid
        formation turning with the leader's yaw).
    shape : ShapeSettings, optional
        Radius and margins of the aisle adaptation (path frame).
    clearance : callable, optional
        ``points (M, 2) -> distance to the nearest obstacle (M,)``; None: no
        map (the formation never contracts for width).
    extras : LeaderExtras, optional
        Formation feedback and the turn in place.
    safety : SafetySettings, optional
        The safety layer under the command (default on).

    Attributes
    ----------
    formation_shape : FormationShape
        The shape of ``slots`` over the graph's hops and references, built
        (and so checked: leader slot (0, 0), discs that overlap) once here.

    Raises
    ------
    ControllerError
        For an agent not in the graph, a role that contradicts the graph's
        leader, slots of the wrong shape, a follower that listens to nobody,
        or a bad number.
    """

    agent: str
    role: str
    graph: CommGraph
    slots: np.ndarray
    dt_s: float
    follower: consensus.FollowerGains = field(default_factory=consensus.FollowerGains)
    leader: consensus.LeaderGains = field(default_factory=consensus.LeaderGains)
    unicycle: UnicycleGains = field(default_factory=UnicycleGains)
    limits: AgvLimits = field(default_factory=AgvLimits)
    odom_timeout_s: float = 0.5
    settle_tolerance_m: float = 0.05
    settle_speed_mps: float = 0.02
    frame: str = "path"
    shape: ShapeSettings = field(default_factory=ShapeSettings)
    clearance: Callable[[np.ndarray], np.ndarray] | None = None
    extras: LeaderExtras = field(default_factory=LeaderExtras)
    safety: SafetySettings = field(default_factory=SafetySettings)
    formation_shape: FormationShape = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ControllerError(f"role must be one of {ROLES}, got {self.role!r}")
        if self.frame not in FRAMES:
            raise ControllerError(f"frame must be one of {FRAMES}, got {self.frame!r}")
        agents = self.graph.names
        if self.agent not in agents:
            raise ControllerError(f"this AGV {self.agent!r} is not in the agents {list(agents)}")
        if (self.role == "leader") != (self.agent == self.graph.leader):
            raise ControllerError(f"role {self.role!r} contradicts the leader {self.graph.leader!r} "
                                  f"for AGV {self.agent!r}")
        slots = np.asarray(self.slots, dtype=float)
        if slots.shape != (len(agents), 2) or not np.all(np.isfinite(slots)):
            raise ControllerError(f"slots must hold 2 finite numbers per agent ({2 * len(agents)}), "
                                  f"got {slots.size}")
        object.__setattr__(self, "slots", slots)
        object.__setattr__(self, "dt_s", _check("dt_s", self.dt_s, positive=True))
        object.__setattr__(self, "odom_timeout_s", _check("odom_timeout_s", self.odom_timeout_s, positive=True))
        object.__setattr__(self, "settle_tolerance_m", _check("settle_tolerance_m", self.settle_tolerance_m))
        object.__setattr__(self, "settle_speed_mps", _check("settle_speed_mps", self.settle_speed_mps))
        if self.role == "follower" and not self.graph.neighbours(self.agent):
            raise ControllerError(f"follower {self.agent!r} listens to nobody (no edge '{self.agent}<-...')")
        self.graph.check_gain(self.follower.epsilon)
        try:  # the shape's own checks (leader slot (0, 0), discs that overlap)
            shape = _shared_shape(self.graph, slots.shape, slots.tobytes(), self.shape)
        except ParameterError as exc:
            raise ControllerError(str(exc)) from None
        object.__setattr__(self, "formation_shape", shape)


@functools.lru_cache(maxsize=16)
def _shared_shape(graph: CommGraph, shape: tuple[int, ...], slots: bytes, settings: ShapeSettings) -> FormationShape:
    """One :class:`FormationShape` per graph, slots and shape settings in a
    process (the settings of the nodes of one formation share it; the graph
    keys by identity, and the cache keeps it alive). Its arrays are read-only."""
    out = FormationShape(np.frombuffer(slots, dtype=float).reshape(shape).copy(), graph.leader_index, settings,
                         graph.hops, graph.references())
    for a in vars(out).values():
        if isinstance(a, np.ndarray):
            a.flags.writeable = False
    return out


def clear_shared_shapes() -> None:
    """Forget the shapes :class:`ControllerSettings` share (a benchmark's cold start)."""
    _shared_shape.cache_clear()


@dataclass(frozen=True)
class Answer:
    """What the controller answers for one step.

    Attributes
    ----------
    cmd : ndarray, shape (2,)
        ``[v_mps, omega_radps]`` to publish (zero while holding or arrived).
    hold_reason : str
        Why the AGV holds ("" when it does not).
    arrived_now : bool
        The leader reached the end of its path in this step.
    safety : SafetyReport or None
        What the safety layer did (None: it did not run).
    nominal : ndarray (2,) or None
        The formation law's command before the safety layer.
    blocked : ndarray (M, 2) or None
        Set when the leader's way is blocked (a stall with
        ``replan_on_stall``, at most once per path): the scan returns it does
        not know, in the map frame, for a new path that keeps clear of them.
    """

    cmd: np.ndarray
    hold_reason: str = ""
    arrived_now: bool = False
    safety: SafetyReport | None = None
    nominal: np.ndarray | None = None
    blocked: np.ndarray | None = None


class FormationController:
    """The control loop of one AGV (see the module docstring).

    Parameters
    ----------
    settings : ControllerSettings

    Attributes
    ----------
    neighbours : tuple of str
        The AGVs it listens to, in the order of the ``j`` arguments: a
        follower's graph neighbours; the leader's followers when formation
        feedback is on (else none).
    path : ndarray (P, 2) or None
        The leader's current path.
    frame : PathFrame or None
        The slots along that path.
    arrived : bool
        The leader stopped at the end of its path.
    error_m : float
        A follower's distance from its slot at the last answer (nan before);
        the leader's: the largest follower error it saw.
    distance_to_goal_m : float
        The leader's remaining distance at the last answer (nan before).
    desired_xy : ndarray (2,) or None
        Where the AGV should be (its slot; the leader: where it is).
    sigma : float
        The shape at the last answer (2: the user's formation, 0: a column).
    speed_factor : float
        The leader's formation-feedback factor at the last answer (1: none).
    rotating : bool
        The leader turns in place toward the path's heading.
    arc : ArcEstimate or None
        Its estimate of the leader's progress at the last answer, for the AGVs
        that read it (the leader's own; None before a path, and for a
        follower that has no relayed estimate to pass on).
    arc_sources : tuple of int
        The neighbours (rows of the ``j`` arguments) whose :attr:`arc` it
        reads through :meth:`neighbour_arc`: its references, for a follower
        that does not hear the leader (else none).
    arc_wanted : bool
        Some AGV reads this one's :attr:`arc`.
    """

    def __init__(self, settings: ControllerSettings) -> None:
        s = settings
        self.settings = s
        g = s.graph
        idx = g.index
        self.me = idx[s.agent]
        self.leader_i = g.leader_index
        refs_all = g.references()
        self.shape = s.formation_shape
        if s.role == "leader":
            fb = s.extras.feedback_gain_per_m > 0.0
            self.neighbours: tuple[str, ...] = tuple(n for n in g.names if n != s.agent) if fb else ()
            self.heading_weights = np.zeros(len(self.neighbours))
        else:
            self.neighbours = tuple(g.neighbours(s.agent))
            self.heading_weights = g.heading_weights(s.agent)
        self.nb_index = np.array([idx[n] for n in self.neighbours], dtype=int)
        self._own_rows = np.r_[self.me, self.nb_index].astype(int)  # the slots the follower law reads
        self.own_slot = s.slots[self.me]
        self._reference = self.heading_weights > 0
        # in front of every reference in the column: it cannot learn the leader's
        # progress from them while it blocks them (see _make_room)
        refs = self.nb_index[self._reference]
        self._ahead_of_refs = s.role == "follower" and refs.size > 0 and \
            bool(np.all(self.shape.column_x[refs] < self.shape.column_x[self.me]))
        self._hears_leader = s.role == "follower" and g.leader in self.neighbours
        self._leader_j = self.neighbours.index(g.leader) if self._hears_leader else -1
        m = len(self.neighbours)
        self.nb_odom = np.full((m, 5), np.nan)  # [x, y, yaw, v, omega] per neighbour
        self.nb_t = np.full(m, -math.inf)
        self.nb_bad = np.zeros(m, dtype=bool)
        self.nb_arc: list[ArcEstimate | None] = [None] * m  # each neighbour's latest ArcEstimate
        # the relay of the leader's progress (_relayed_arc): the neighbours whose
        # estimates it reads (its references, unless it hears the leader), and
        # whether an AGV reads its own (one of whose references it is, two or more hops out)
        self.arc_sources: tuple[int, ...] = tuple(np.flatnonzero(self._reference).tolist()) \
            if s.role == "follower" and not self._hears_leader else ()
        self.arc_wanted = any(int(g.hops[i]) >= 2 and self.me in r.tolist() for i, r in enumerate(refs_all))
        self.arc: ArcEstimate | None = None  # own estimate of the leader's progress, at the last answer
        self.path_key = 0
        self.path: np.ndarray | None = None
        self.end_yaw: float | None = None
        self.frame: PathFrame | None = None
        self.progress = 0
        self.arrived = False
        self.rotating = False
        self.error_m = math.nan
        self.distance_to_goal_m = math.nan
        self.desired_xy: np.ndarray | None = None
        self.sigma = 2.0
        self.speed_factor = 1.0
        self._s_leader: float | None = None
        self._rotation_checked = False
        self._turned = False
        r_far = float(np.max(np.hypot(s.slots[:, 0], s.slots[:, 1])))
        # the turn in place: the farthest slot moves at most half the top speed
        self._rotate_omega = min(s.limits.max_omega_radps,
                                 0.5 * s.limits.max_speed_mps / r_far if r_far > 0 else math.inf)
        self.safety = SafetyFilter(s.safety, s.limits, s.dt_s)
        self._asked = False  # the leader asked for a way round (this path)
        self._progress = _Progress()  # the leader's distance to the goal, a follower's slot error
        self._t_layer = -math.inf  # sim time the safety layer's rows last changed a command of this AGV
        self._held = False  # a follower held off its slot (see _follower)
        self._poses: dict[float, np.ndarray] = {}  # own recent poses by sim time (a scan's pose)
        self._scan_t = math.nan  # stamp of the scan whose points are cached
        self._scan_pts: np.ndarray | None = None  # its returns in the map frame

    # ------------------------------------------------------------ inputs
    def set_path(self, points: np.ndarray, start_yaw: float | None = None, end_yaw: float | None = None) -> None:
        """A new valid path (P, 2): tracking starts again from its beginning.
        ``start_yaw``: the leader's yaw when it was planned (the first pose's
        orientation; see :class:`PathFrame`); ``end_yaw``: the yaw the leader
        turns to at the end (the last pose's orientation, the goal's yaw)."""
        self.path = np.asarray(points, dtype=float)
        self.end_yaw = None if end_yaw is None else float(end_yaw)
        self.frame = shared_frame(self.path, self.shape, self.settings.clearance, start_heading=start_yaw,
                                  end_yaw=self.end_yaw, end_within_m=self.settings.leader.xy_goal_tolerance)
        self.path_key = path_key(self.path)
        self.arc = None
        self.progress = 0
        self.arrived = False
        self.rotating = False
        self._s_leader = None
        self._rotation_checked = False
        self._turned = False
        self._asked = False
        self._progress.reset()
        self.safety.reset()

    def neighbour_odometry(self, j: int, pose: np.ndarray, vel: np.ndarray, t: float) -> None:
        """Neighbour ``j``'s valid odometry: pose (3,), body twist (2,), stamp (sim s)."""
        self.nb_bad[j] = False
        self.nb_odom[j, :3] = pose
        self.nb_odom[j, 3:] = vel
        self.nb_t[j] = t

    def neighbour_arc(self, j: int, estimate: ArcEstimate) -> None:
        """Neighbour ``j``'s latest estimate of the leader's progress (its :attr:`arc`)."""
        self.nb_arc[j] = estimate

    def neighbour_invalid(self, j: int) -> None:
        """Neighbour ``j``'s latest odometry was invalid: hold until a valid one arrives."""
        self.nb_bad[j] = True

    def ready(self, t: float) -> bool:
        """Every neighbour's odometry of step ``t`` (or later) has arrived (lock-step)."""
        lo = t - 1e-6
        return all(tj >= lo for tj in self.nb_t.tolist())  # plain Python: cheaper than np.all on 1-8 values

    # ------------------------------------------------------------ the law
    def answer(self, pose: np.ndarray, vel: np.ndarray, t: float, scan: Scan | None = None,
               law: Answer | None = None) -> Answer:
        """The command for own odometry ``pose`` (3,), ``vel`` (2,) at sim time
        ``t``; ``scan``: this AGV's latest scan, for the safety layer, which
        ignores a scan more than ``odom_timeout_s`` away from ``t`` (as it
        ignores stale odometry) and returns beyond its ``range_m``.

        A scan's returns are placed in the map frame once, from the own pose
        of the scan's stamp (the scan of step ``t`` and the odometry of step
        ``t`` come from the same state; an older scan, with a scan period
        longer than a step, from the pose of its own step, kept for
        ``odom_timeout_s``), and reused until the next scan. ``law``: this
        step's :meth:`law`, when already computed for these inputs."""
        return answer_many([self], [pose], [vel], [t], [scan], [law])[0]

    def law(self, pose: np.ndarray, vel: np.ndarray, t: float) -> Answer:
        """The formation law's answer, before the safety layer: the first half
        of :meth:`answer`, which needs no scan (a node computes it once its
        neighbours' odometry of the step is in, while the scan may still be
        on its way; :func:`answer_many`'s ``laws`` take it back)."""
        return self._leader(pose, vel, t) if self.settings.role == "leader" else self._follower(pose, vel, t)

    def _finish(self, law: Answer, rep: SafetyReport, t: float) -> Answer:
        """The answer after the safety layer's report ``rep`` on ``law``."""
        s = self.settings
        if rep.active or rep.relaxed:  # its barrier rows changed the command (not the give-way's turn)
            self._t_layer = t
        blocked = None
        if rep.stall_started and s.role == "leader" and s.extras.replan_on_stall and not self._asked \
                and not self.arrived:
            # only what the map does not show: a stall against shelves (or against its
            # own followers, which it hears) would get the same path, started anew
            # with a turn round its start (suite scenario 96: four such re-plans 1 m
            # before the goal, each swinging the column's slots into a shelf)
            unknown = rep.obstacle_points[self._unknown(rep.obstacle_points)]
            if len(unknown):
                blocked = unknown
                self._asked = True  # once per path: the planner answers with a new path (or reports why not)
        return Answer(rep.cmd, law.hold_reason, law.arrived_now, rep, law.cmd, blocked)

    def _unknown(self, points: np.ndarray) -> np.ndarray:
        """Per point (K, 2): farther than ``UNKNOWN_M`` from the map's obstacles
        (every point without a map)."""
        if self.settings.clearance is None or not len(points):
            return np.ones(len(points), dtype=bool)
        return np.asarray(self.settings.clearance(points), dtype=float) > UNKNOWN_M

    def _scan_due(self, pose: np.ndarray, t: float, scan: Scan | None) -> tuple | None:
        """Which scan returns the safety layer uses at ``t`` (see :meth:`answer`):
        None (no scan, or a stale one), ``()`` (the cached returns of the
        latest scan) or, for a new scan, the arguments of
        :func:`formation_control.safety.scan_points` (its pose: the own pose
        of the scan's stamp)."""
        s = self.settings
        key = round(t, 6)
        self._poses[key] = np.array(pose[:3], dtype=float)
        for old in [k for k in self._poses if k < t - s.odom_timeout_s - 1e-9]:
            del self._poses[old]
        if scan is None or abs(t - scan.t) > s.odom_timeout_s:
            return None
        if scan.t == self._scan_t:
            return ()
        return (self._poses.get(round(scan.t, 6), pose), scan.ranges, scan.angle_min, scan.angle_increment,
                scan.range_min, min(scan.range_max, s.safety.range_m))

    def _leader(self, pose: np.ndarray, vel: np.ndarray, t: float) -> Answer:
        s = self.settings
        self.desired_xy = pose[:2]
        if self.path is None:
            return Answer(np.zeros(2), "no valid path yet")
        if self.arrived:
            self.distance_to_goal_m = float(np.hypot(*(pose[:2] - self.path[-1])))
            return Answer(np.zeros(2))
        fr = self.frame
        s_l = fr.project(pose[:2], *self._window())
        self._s_leader = s_l
        self.arc = ArcEstimate(s_l, float(vel[0]) * math.cos(pose[2] - fr.heading(s_l)), t, self.path_key,
                               fr.end_angle(s_l, float(pose[2])))
        self.sigma = fr.sigma(s_l)
        if not self._rotation_checked:  # a new path: turn in place first if it points elsewhere
            self._rotation_checked = True
            self.rotating = abs(wrap_angle(fr.heading(s_l) - pose[2])) > s.extras.rotate_min_angle_rad
        self.speed_factor = factor = self._feedback(pose, s_l, t)
        if self.rotating:
            err = float(wrap_angle(fr.heading(s_l) - pose[2]))
            if abs(err) < 0.1:
                self.rotating = False
            else:
                w = float(np.clip(s.extras.rotate_gain_per_s * err, -self._rotate_omega, self._rotate_omega))
                cmd = limit_command(np.array([0.0, w * factor]), vel, s.dt_s, s.limits)
                return Answer(cmd)
        tol = s.leader.xy_goal_tolerance
        to_goal = self.path[-1] - pose[:2]
        d_goal = float(np.hypot(*to_goal))
        inside = d_goal <= tol and fr.length_m - s_l <= s.leader.lookahead_m  # at the path's end, not a pass by it
        ahead = float(to_goal @ np.array([math.cos(pose[2]), math.sin(pose[2])]))
        # inside the tolerance it stops when held, or when the goal is no longer ahead
        stop = tol if inside and (self._progress.stalled(d_goal, t) or ahead <= PROGRESS_M) \
            else LEADER_STOP_FRACTION * tol
        lc = consensus.leader_command(pose, self.path, self.progress, s.leader, stop)  # Eq. 28
        self.progress = lc.progress_index
        self.distance_to_goal_m = lc.distance_to_goal_m
        if lc.done:
            err = 0.0 if self.end_yaw is None else float(wrap_angle(self.end_yaw - pose[2]))
            if abs(err) > s.leader.yaw_goal_tolerance:  # at the goal: turn to its yaw (Nav2's last step)
                if fr.end_turn_rad:  # the slots turn round it too: the frame's way round, waiting for them
                    err = fr.end_turn_rad - fr.end_turned(float(pose[2]))
                w = float(np.clip(s.extras.rotate_gain_per_s * err, -self._rotate_omega, self._rotate_omega))
                return Answer(limit_command(np.array([0.0, w * factor if fr.end_turn_rad else w]), vel, s.dt_s,
                                            s.limits))
            self.arrived = True
            return Answer(np.zeros(2), "", True)
        if inside:  # the last centimetres straight on: turning onto a goal beside it would swing the yaw round
            v = max(lc.speed_mps * factor, LEADER_CREEP_MPS) * ahead / d_goal
            return Answer(limit_command(np.array([v, 0.0]), vel, s.dt_s, s.limits))
        cmd = unicycle_command(lc.velocity * factor, pose[2], vel, s.dt_s, s.limits, s.unicycle)
        return Answer(cmd)

    def _feedback(self, pose: np.ndarray, s_l: float, t: float) -> float:
        """The leader's formation-feedback speed factor (1 without feedback)."""
        ex = self.settings.extras
        if not self.neighbours:
            self.error_m = 0.0
            return 1.0
        fresh = self._fresh(t)
        if not fresh.any():
            self.error_m = 0.0
            return 1.0
        desired = self._desired_all(pose, s_l)
        err = np.hypot(*(self.nb_odom[fresh, :2] - desired[self.nb_index[fresh]]).T)
        self.error_m = e_max = float(err.max())
        return 1.0 / (1.0 + ex.feedback_gain_per_m * max(0.0, e_max - ex.feedback_deadband_m))

    def _fresh(self, t: float) -> np.ndarray:
        """Per neighbour: its latest odometry is valid and within ``odom_timeout_s`` of ``t``."""
        return np.array([t - tj <= self.settings.odom_timeout_s for tj in self.nb_t.tolist()],
                        dtype=bool) & ~self.nb_bad

    def _desired_all(self, leader_pose: np.ndarray, s_l: float) -> np.ndarray:
        """Every agent's desired position for the leader's pose (leader's view)."""
        rigid = self.frame.rigid_now(s_l, float(leader_pose[2]))
        if self.settings.frame == "path" and not rigid:
            end = self.frame.end_angle(s_l, float(leader_pose[2]))
            if end:  # turning round the leader at the goal (as arrival.desired_positions)
                return self.frame.end_round(s_l, leader_pose, end, self.sigma)
            return self.frame.desired_round(s_l, leader_pose, self.leader_i, self.sigma)  # as arrival.desired_positions
        slots = self.shape.slots_at(self.frame.rotate_sigma if rigid else self.sigma)
        return leader_pose[:2] + slots @ consensus.rotation(leader_pose[2]).T

    def _window(self) -> tuple[float, float]:
        """Search window for the leader's arc length (global on the first call),
        never past the path's end: the leader stops there, and the path's
        straight extension beyond the goal may run back past the leader (a path
        that ends with a hook to an exact goal behind its last cell centre:
        suite scenario 96, where the leader's arc length jumped 3.8 m ahead
        onto the extension and every slot with it)."""
        end = self.frame.length_m
        if self._s_leader is None:
            return -math.inf, end
        return min(self._s_leader - 1.0, end), min(self._s_leader + 3.0, end)

    def _follower(self, pose: np.ndarray, vel: np.ndarray, t: float) -> Answer:
        s = self.settings
        reason = self._follower_hold(t)
        if reason:
            return Answer(np.zeros(2), reason)
        rigid = s.frame == "leader" or self.frame is None  # no path (yet): the slots turn with the leader
        turning = False
        if not rigid:
            s_l = self._leader_arc(t)
            self.sigma = self.frame.sigma(s_l)
            if not self._turned:  # the leader turns round at the start (once per path)
                heading = self._start_heading()
                if self._hears_leader:
                    s_turn = s_l
                else:  # the references' places tell the turn only while they turn round the start
                    s_turn = math.inf if self._references_left_start() else 0.0
                turning = self.frame.rigid_now(s_turn, heading)
                self._turned = not turning
        ending = self._end_angle(s_l) if not rigid and not turning and self.frame.end_turn_rad else 0.0
        if rigid:
            slots = self.shape.slots_at(self.sigma)
            fc = consensus.follower_command(pose[:2], slots[self.me], self.nb_odom, slots[self.nb_index],
                                            s.follower, s.dt_s, heading_weights=self.heading_weights)  # Eqs. 26-27
            desired, error = fc.velocity, fc.error
        elif turning:
            self.sigma = self.frame.rotate_sigma
            slots = self.shape.slots_at(self.sigma)
            around = self.frame.points[0] + slots @ consensus.rotation(heading).T  # round the leader's start
            desired, error = self._consensus(pose, around[self._own_rows], np.zeros(2))
        elif ending:  # the leader turns to the goal's yaw: the slots turn round it (PathFrame.end_slots)
            desired, error = self._consensus(pose, self.frame.end_slots(s_l, ending, self.sigma, self._own_rows),
                                             np.zeros(2))
        else:
            desired, error = self._path_law(pose, s_l)
        self.error_m = float(np.hypot(*error))
        ref = self.nb_odom[self._reference]
        still = bool(np.all(np.abs(ref[:, 3]) < s.settle_speed_mps))
        # held off its slot: within the tolerance, no progress, and the reference
        # neighbours neither drive nor turn (not while the leader turns round)
        calm = still and bool(np.all(np.abs(ref[:, 4]) < STOP_OMEGA_RADPS))
        if not calm or self.error_m > s.leader.xy_goal_tolerance:
            self._progress.reset()
        # held by the layer (it changed a command in the window), not slow on its own way in; then it stays
        held = self._held = calm and self.error_m <= s.leader.xy_goal_tolerance \
            and self._progress.stalled(self.error_m, t) and (self._held or t - self._t_layer <= NO_PROGRESS_S)
        settled = self.error_m < s.settle_tolerance_m
        if settled and not rigid and not turning and not ending and not self._hears_leader:  # along the path: a fifth
            th = float(self.frame.heading(s_l + float(self.shape.x_at(self.sigma, [self.me])[0])))
            settled = abs(error[0] * math.cos(th) + error[1] * math.sin(th)) < SETTLE_ALONG * s.settle_tolerance_m
        if still and (settled or held):
            desired = np.zeros(2)  # settled (or as near as it gets) beside standing neighbours: stop
        if not rigid and not turning and not ending:
            desired = self._make_room(pose, desired, s_l)  # even when settled: it blocks them
        self.desired_xy = pose[:2] + error
        return Answer(unicycle_command(desired, pose[2], vel, s.dt_s, s.limits, s.unicycle))

    def _end_angle(self, s_l: float) -> float:
        """How far the formation has turned round the leader at the goal
        (:meth:`PathFrame.end_angle`): from the leader's yaw when this
        follower hears the leader; else the leader's own figure as its
        references relay it (:attr:`ArcEstimate.turn_rad`, set by
        :meth:`_leader_arc` this step); without a fresh relay, from its
        reference neighbours' places round the leader's slot against their
        unturned slots (their circular mean; references within 0.3 m of the
        leader's slot tell nothing). That last estimate is off by as much as
        the references stand off their slots: in a chain it turned the tail
        of a column by the whole of a 0.09 rad turn the leader never made."""
        fr = self.frame
        if s_l < fr.length_m - fr.end_within_m:
            return 0.0
        if self._hears_leader:
            return fr.end_angle(s_l, float(self.nb_odom[self._leader_j, 2]))
        if self.arc is not None:  # relayed: within this frame's own turn (0 .. end_turn_rad), whoever sent it
            turn = fr.end_turn_rad
            return min(max(self.arc.turn_rad, min(turn, 0.0)), max(turn, 0.0))
        pairs = self._reference_pairs()
        base = fr.desired(s_l, self.sigma, [k for _j, k in pairs])
        c = fr.curve(s_l)[0]
        ang = []
        for (j, _k), b in zip(pairs, base, strict=True):
            d0, d = b - c, self.nb_odom[j, :2] - c
            if math.hypot(d0[0], d0[1]) > 0.3:
                ang.append(math.atan2(d[1], d[0]) - math.atan2(d0[1], d0[0]))
        if not ang:
            return 0.0
        turned = consensus.formation_heading(np.array(ang), np.ones(len(ang)))
        return fr.end_angle(s_l, float(fr.heading(fr.length_m)) + turned)

    def _leader_arc(self, t: float) -> float:
        """The leader's arc length on the path, from what this follower hears;
        sets :attr:`arc`."""
        fr = self.frame
        lo, hi = self._window()
        relayed = None if self._hears_leader else self._relayed_arc(t)
        if self._hears_leader:
            s_l = fr.project(self.nb_odom[self._leader_j, :2], lo, hi)
            odo = self.nb_odom[self._leader_j]
            self.arc = ArcEstimate(s_l, float(odo[3]) * math.cos(odo[2] - fr.heading(s_l)), t, self.path_key,
                                   fr.end_angle(s_l, float(odo[2])))
        elif relayed is not None:
            s_l = min(max(relayed.s_m, lo), hi)
            self.arc = ArcEstimate(s_l, relayed.rate_mps, t, self.path_key, relayed.turn_rad)
        elif self._s_leader is None:  # the first call: from the shape of now
            slots = self.shape.slots_at(self.sigma)
            est = [fr.project(self.nb_odom[j, :2], lo + slots[k, 0], hi + slots[k, 0]) - slots[k, 0]
                   for j, k in self._reference_pairs()]
            s_l = float(np.mean(est))
        else:
            # neighbour k on the path at p_k: the leader's s_L solves s_L + x_k(sigma(s_L)) = p_k.
            # Solved on a grid over the window, not by s_L = p_k - x_k(sigma of the last
            # estimate): that iteration alternated between two values for good while the
            # shape re-ordered (a follower that never settled: suite scenario 120). The
            # schedule keeps s_L + x_k increasing (pathframe.REORDER_RATE): one root
            grid = np.arange(lo, hi + 0.5 * ARC_STEP_M, ARC_STEP_M)
            pairs = self._reference_pairs()
            xs = self.shape.x_at(fr.sigma_at(grid), [k for _j, k in pairs])  # (G, references)
            est = []
            for c, (j, _k) in enumerate(pairs):
                xk = xs[:, c]
                p_k = fr.project(self.nb_odom[j, :2], lo + float(xk.min()), hi + float(xk.max()))
                est.append(_root_nearest(grid, grid + xk - p_k, self._s_leader))
            s_l = float(np.mean(est))
        if not self._hears_leader and relayed is None:
            self.arc = None  # nothing to pass on: its neighbours read their references' places too
        self._s_leader = s_l
        return s_l

    def _relayed_arc(self, t: float) -> ArcEstimate | None:
        """Beyond the paper: the leader's progress as the reference neighbours
        (one hop nearer the leader) estimate it, carried forward to ``t`` at
        their rate; their mean. None when none of them has a fresh estimate
        (within ``odom_timeout_s``) on this path.

        A follower that reads the leader's progress from its references'
        places inherits their lag, hop by hop, and one in front of them in the
        column waits for AGVs that it blocks itself (suite scenarios 125 and
        194: a chain of 9 whose column knotted at the start for minutes). The
        relayed estimate is the leader's own, one step old per hop."""
        fresh = []
        for j in self.arc_sources:
            e = self.nb_arc[j]
            if e is not None and e.path_key == self.path_key and 0.0 <= t - e.t <= self.settings.odom_timeout_s:
                fresh.append(e)
        if not fresh:
            return None
        s = float(np.mean([e.s_m + e.rate_mps * (t - e.t) for e in fresh]))
        rate = float(np.mean([e.rate_mps for e in fresh]))
        turn = float(np.mean([e.turn_rad for e in fresh]))
        return ArcEstimate(s, rate, t, self.path_key, turn)

    def _reference_pairs(self) -> list[tuple[int, int]]:
        """``(j, k)``: neighbour ``j`` (its row in ``nb_odom``) and its agent index ``k``, for the
        neighbours whose places tell the leader's progress (heading weight > 0)."""
        w = self.heading_weights
        return [(j, k) for j, k in enumerate(self.nb_index.tolist()) if w[j] > 0]

    def _references_left_start(self) -> bool:
        """A follower that does not hear the leader: every reference neighbour
        is more than ``TURN_LEFT_M`` farther from the path's start than its
        slot in the turning shape (it drives along the path: the turn round the
        start is over). Without this, the bearing :meth:`_start_heading` reads
        from references far down the path can differ from the path's heading
        for good, and the follower kept its slot round the start while the
        formation drove on (suite scenario 131)."""
        slots = self.shape.slots_at(self.frame.rotate_sigma)
        p0 = self.frame.points[0]
        pairs = self._reference_pairs()
        return bool(pairs) and all(
            math.hypot(*(self.nb_odom[j, :2] - p0)) > math.hypot(*slots[k]) + TURN_LEFT_M for j, k in pairs)

    def _start_heading(self) -> float:
        """The formation heading while it may still turn round the leader at
        the start: the leader's yaw when this follower hears the leader; else
        the bearing of its reference neighbours from the path's start (where
        the leader turns) minus their slots' bearing (their own yaws point
        along their arcs, not the formation's heading)."""
        if self._hears_leader:
            return float(self.nb_odom[self._leader_j, 2])
        slots = self.shape.slots_at(self.frame.rotate_sigma)
        p0 = self.frame.points[0]
        ang, w = [], []
        for j, k in enumerate(self.nb_index.tolist()):
            if self.heading_weights[j] > 0 and np.hypot(*slots[k]) > 0.3:
                d = self.nb_odom[j, :2] - p0
                ang.append(math.atan2(d[1], d[0]) - math.atan2(slots[k, 1], slots[k, 0]))
                w.append(1.0)
        if not ang:
            return consensus.formation_heading(self.nb_odom[:, 2], self.heading_weights)
        return consensus.formation_heading(np.array(ang), np.array(w))

    def _consensus(self, pose: np.ndarray, desired: np.ndarray, feedforward: np.ndarray,
                   frame: PathFrame | None = None, arcs: np.ndarray | None = None,
                   alone: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. 26-27 on the slot errors ``x_k - D_k`` of itself and its
        neighbours (``desired`` (1 + M, 2): the own slot position, then each
        neighbour's, in ``nb_odom`` order); returns (velocity, mean
        disagreement). With ``frame`` (and ``arcs`` (1 + M,), the same slots'
        arc lengths on it), the neighbours' errors are carried to the own
        slot in the path's axes (:meth:`~formation_control.pathframe.PathFrame.carry`)
        and their mean moves the own slot only as far as keeps clear of the
        shelves (:meth:`~formation_control.pathframe.PathFrame.shifted`).
        ``alone`` (with ``frame``): only the part of their mean across the
        path at the own slot (see :meth:`_path_law`)."""
        s = self.settings
        e_i = pose[:2] - desired[0]
        e_j = self.nb_odom[:, :2] - desired[1:]
        if frame is not None:
            mine = desired[:1]
            mean = np.mean(frame.carry(e_j, arcs[1:], arcs[0]), axis=0)
            if alone:  # across the path only: along it they wait behind it
                th = float(frame.heading(arcs[0]))
                tangent = np.array([math.cos(th), math.sin(th)])
                mean = mean - float(mean @ tangent) * tangent
                e_j = e_j[:1]
            e_j = np.broadcast_to(frame.shifted(mine, mean)[0] - mine[0], e_j.shape)
        disagreement = np.sum(e_j - e_i, axis=0)  # Eq. 27 sum with a_ij = 1: x_j - x_i - (D_j - D_i)
        gain = s.follower.epsilon / len(e_j) if s.follower.normalized else s.follower.epsilon
        vel = gain * disagreement / s.dt_s + feedforward  # Eq. 26 as a velocity (Eq. 27 sum / d_i when normalized)
        speed = float(np.hypot(*vel))
        if speed > s.follower.max_speed_mps:
            vel = vel * (s.follower.max_speed_mps / speed)
        return vel, disagreement / len(e_j)

    def _path_law(self, pose: np.ndarray, s_l: float) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. 26-27 on the path-frame slot errors; returns (velocity, mean disagreement).

        Beyond the paper: a follower in front of all its references in the
        column (``sigma <= 1``) with a relayed estimate of the leader's
        progress (:meth:`_relayed_arc`) drives to its slot at that progress,
        matching its references' errors across the path only, not along it.
        Matching them along it, it waits for AGVs that wait behind it (suite
        scenarios 74, 125, 194: columns that knotted for minutes). Across it
        they carry the leader's own offset from the path, which the slots
        share (suite scenario 33: the leader stopped 0.35 m beside the path at
        its goal, and a follower that ignored that stood 0.42 m from its slot
        in the leader's view)."""
        s = self.settings
        fr = self.frame
        # the own slot and the neighbours' at s_L, and the own slot a step either side
        # (the feed-forward dD/ds_L, as PathFrame.desired_rate): one call
        step = RATE_STEP_M
        d = fr.desired_many([s_l + step, s_l - step, s_l], rows=self._own_rows)  # sigma(s_l) is self.sigma
        rate = (d[0, 0] - d[1, 0]) / (2.0 * step)
        ff = np.zeros(2)
        if s.follower.feedforward:
            odo = self.nb_odom[self._reference]
            along = odo[:, 3] * np.cos(odo[:, 2] - fr.heading(s_l))  # reference speed along the path
            ff = rate * float(np.mean(along))
        # in front of all its references in the column: its slot at the relayed progress,
        # their errors across the path only (along it, it would wait for AGVs it blocks itself)
        # (for a follower that does not hear the leader, self.arc is this step's relayed estimate or None)
        alone = not self._hears_leader and self.arc is not None and self._ahead_of_refs \
            and self.sigma <= SIGMA_ORDERED
        if alone and s.follower.feedforward:
            ff = rate * self.arc.rate_mps
        arcs = fr.slot_arcs(s_l, self.sigma, self._own_rows)
        vel, error = self._consensus(pose, d[2], ff, fr, arcs, alone=alone)
        return self._line_of_sight(pose, vel, error, s_l), error

    def _make_room(self, pose: np.ndarray, vel: np.ndarray, s_l: float) -> np.ndarray:
        """Beyond the paper: a follower in front of all its reference
        neighbours in the column (the user's graph and slots can make one) reads
        the leader's progress from AGVs it blocks itself: they wait behind it
        and it waits for them, and the column knots (suite scenario 175). While
        the slots are in their column order (``sigma <= 1``) and its own scan shows
        something that is not a shelf behind it, nearer than the column
        spacing less ``ROOM_SLACK_M``, it moves up along the path at least at
        ``ROOM_GAIN_PER_S`` times the shortfall (the safety layer keeps it off
        the AGV ahead)."""
        pts = self._scan_pts
        if not self._ahead_of_refs or self.sigma > SIGMA_ORDERED or pts is None or not len(pts) \
                or self.settings.clearance is None:
            return vel
        spacing = self.shape.settings.column_spacing_m
        r = self.shape.settings.radius_m
        fr = self.frame
        xy = np.asarray(pose[:2], dtype=float)
        s_me = fr.project(xy, s_l + self.shape.x_min - 3.0, s_l + max(self.shape.x_max, 0.0) + 3.0)
        tangent = np.array([math.cos(float(fr.heading(s_me))), math.sin(float(fr.heading(s_me)))])
        rel = pts - xy
        dist = np.hypot(rel[:, 0], rel[:, 1])
        near = (dist < spacing - r - ROOM_SLACK_M) & (rel @ tangent < 0.0)
        if not near.any():
            return vel
        cand = pts[near]
        unknown = self._unknown(cand)
        if not unknown.any():
            return vel
        shortfall = spacing - ROOM_SLACK_M - (float(np.min(dist[near][unknown])) + r)
        want = min(ROOM_GAIN_PER_S * shortfall, self.settings.follower.max_speed_mps)
        along = float(vel @ tangent)
        return vel + tangent * max(0.0, want - along)

    def _clear(self, a: np.ndarray, b: np.ndarray, a_clearance: float = math.inf) -> np.ndarray:
        """Per row: the straight way from ``a`` (2,) to ``b`` (K, 2) keeps
        ``radius + margin / 2`` from every shelf, or ``a_clearance`` (the
        clearance at ``a``) when that is less: an AGV already nearer a shelf
        than the sight clearance may go where it gets no nearer (samples
        every 0.1 m)."""
        need = min(self.shape.settings.sight_clearance_m, a_clearance - SIGHT_TOLERANCE_M)
        n = max(2, int(math.ceil(float(np.max(np.hypot(*(b - a).T), initial=0.0)) / SIGHT_STEP_M)) + 1)
        f = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = a[None, None, :] + f * (b[:, None, :] - a[None, None, :])  # (K, n, 2)
        c = np.asarray(self.settings.clearance(pts.reshape(-1, 2)), dtype=float).reshape(b.shape[0], n)
        return np.all(c >= need, axis=1)

    def _line_of_sight(self, pose: np.ndarray, vel: np.ndarray, error: np.ndarray, s_l: float) -> np.ndarray:
        """Beyond the paper: a follower whose law pulls it toward a point
        (``pose + error``) it cannot reach in a straight line (a shelf's
        corner in between: a follower lagging round a corner) drives toward
        the farthest point of the path's rounded curve, between its own place
        on it and that point's, that it can reach straight, at the law's speed.
        It goes round the corner the way its slot went instead of pressing
        into the shelf, where the safety layer would hold it for good."""
        clearance = self.settings.clearance
        if clearance is None:
            return vel
        err = float(np.hypot(*error))
        if err < SIGHT_MIN_ERROR_M:
            return vel
        xy = np.asarray(pose[:2], dtype=float)
        target = xy + error
        here = float(clearance(xy[None, :])[0])
        if here >= err + self.shape.settings.sight_clearance_m:
            return vel  # the free disc round the AGV holds the whole straight way
        if self._clear(xy, target[None, :], here)[0]:
            return vel
        fr = self.frame
        lo = s_l + self.shape.x_min - err - 2.0
        hi = s_l + max(self.shape.x_max, 0.0) + 2.0
        s_me, s_to = fr.project(xy, lo, hi), fr.project(target, lo, hi)
        n = max(2, int(math.ceil(abs(s_to - s_me) / SIGHT_STEP_PATH_M)) + 1)
        cand = fr.curve(np.linspace(s_to, s_me, n))  # the farthest first
        # a way may come as near a shelf as the path itself does there (a path
        # planned at a small inflation passes a corner closer than the sight
        # clearance: else no way round that corner would count as straight)
        on = (fr.s >= min(s_me, s_to)) & (fr.s <= max(s_me, s_to))
        floor = min(here, float(np.min(fr.clearance[on], initial=here)))
        ok = self._clear(xy, cand, floor)
        way = cand[int(np.argmax(ok))] if ok.any() else cand[-1]
        d = way - xy
        dist = float(np.hypot(*d))
        if dist < 1e-6:
            return vel
        speed = min(float(np.hypot(*vel)), self.settings.follower.max_speed_mps)
        return d * (speed / dist)

    def _follower_hold(self, t: float) -> str:
        """Why a follower must hold at sim time ``t`` ("" if it need not): invalid first, then stale."""
        bad = [n for n, b in zip(self.neighbours, self.nb_bad.tolist(), strict=True) if b]
        if bad:
            return f"invalid odometry from {bad}"
        timeout = self.settings.odom_timeout_s
        stale = [n for n, tj in zip(self.neighbours, self.nb_t.tolist(), strict=True) if not t - tj <= timeout]
        if stale:
            return f"stale odometry from {stale} (older than {timeout:g} s)"
        return ""


def answer_many(controllers: Sequence[FormationController], pose: Sequence[np.ndarray],
                vel: Sequence[np.ndarray], t: Sequence[float], scan: Sequence[Scan | None],
                laws: Sequence[Answer | None] | None = None) -> list[Answer]:
    """:meth:`FormationController.answer` of several controllers (one entry per
    controller in every argument), the same answers, bit for bit, as one call
    each: every law first, then their safety layers together
    (:func:`formation_control.safety.filter_many`, the per-point work of all
    filters in one set of array operations). A host of many formation nodes
    answers one step's ready nodes through this. ``laws``: entries already
    computed by :meth:`FormationController.law` for these very inputs (None:
    computed here)."""
    n = len(controllers)
    if laws is None:
        laws = [None] * n
    if not all(len(x) == n for x in (pose, vel, t, scan, laws)):
        raise ValueError("answer_many: every argument needs one entry per controller")
    laws = [c.law(pose[i], vel[i], t[i]) if laws[i] is None else laws[i] for i, c in enumerate(controllers)]
    live = [i for i, c in enumerate(controllers) if c.settings.safety.enabled]
    if not live:
        return laws
    due = [controllers[i]._scan_due(pose[i], t[i], scan[i]) for i in live]
    new = [k for k, d in enumerate(due) if d]
    if new:  # the new scans' returns in the map frame, all at once, kept until the next scan
        placed = scan_points_many(*zip(*[due[k] for k in new], strict=True))
        for k, pts in zip(new, placed, strict=True):
            c = controllers[live[k]]
            c._scan_pts, c._scan_t = pts, scan[live[k]].t
    reps = filter_many([controllers[i].safety for i in live], [laws[i].cmd for i in live],
                       [pose[i] for i in live], [vel[i] for i in live], [t[i] for i in live],
                       [None if d is None else controllers[i]._scan_pts for i, d in zip(live, due, strict=True)],
                       [controllers[i].nb_odom[controllers[i]._fresh(t[i])] for i in live])
    for k, i in enumerate(live):
        laws[i] = controllers[i]._finish(laws[i], reps[k], t[i])
    return laws
