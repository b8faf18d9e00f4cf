"""One AGV's formation controller as a pure state machine: odometry and path
in; command, hold reason and arrival out.

The formation node (:mod:`agv_ros.formation_node`) only converts messages
and calls this class; every decision of the control loop lives here and is
unit-tested with numbers:

* **Leader** (Eq. 28, :func:`consensus.leader_command`): tracks the latest
  valid path; holds (zero command, reason ``"no valid path yet"``) until
  one exists; stops for good within ``xy_goal_tolerance`` of its end (until
  a new path arrives). This is the one arrival definition of the control
  loop.
* **Follower** (Eqs. 26-27, :func:`consensus.follower_command`): the
  consensus law over its graph neighbours' odometry, slots in the leader's
  body frame, formation heading from the reference neighbours. Holds, in
  this order of precedence, while a neighbour's latest odometry was invalid,
  or while a neighbour's odometry is older than ``odom_timeout_s`` of sim
  time (or never arrived). **Settle rule**: within ``settle_tolerance_m`` of
  its slot while every reference neighbour stands still (``|v| <
  settle_speed_mps``), it stops instead of correcting, so it does not spin
  on the spot and its yaw stays a usable heading reference.
* Both convert the planar request to ``(v, omega)`` inside the limits with
  :func:`unicycle.unicycle_command`.

Lock-step readiness: :meth:`FormationController.ready` tells whether every
neighbour's odometry of the current step has arrived.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_common.errors import ParameterError
from agv_common.limits import AgvLimits
from formation_control import consensus
from formation_control.graph import CommGraph
from formation_control.unicycle import UnicycleGains, unicycle_command

__all__ = ["ROLES", "ControllerError", "ControllerSettings", "FormationController", "Answer"]

ROLES = ("leader", "follower")


class ControllerError(ParameterError):
    """The controller's settings are inconsistent (a ``ValueError``)."""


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
        Every agent's slot in the leader's body frame, in ``graph.names``
        order (metres).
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

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ControllerError(f"role must be one of {ROLES}, got {self.role!r}")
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
        for name, lo_open in (("dt_s", True), ("odom_timeout_s", True), ("settle_tolerance_m", False),
                              ("settle_speed_mps", False)):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and (v > 0 if lo_open else v >= 0)):
                raise ControllerError(f"{name} must be finite and {'>' if lo_open else '>='} 0, got {v!r}")
            object.__setattr__(self, name, v)
        if self.role == "follower" and not self.graph.neighbours(self.agent):
            raise ControllerError(f"follower {self.agent!r} listens to nobody (no edge '{self.agent}<-...')")
        self.graph.check_gain(self.follower.epsilon)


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
    """

    cmd: np.ndarray
    hold_reason: str = ""
    arrived_now: bool = False


class FormationController:
    """The control loop of one AGV (see the module docstring).

    Parameters
    ----------
    settings : ControllerSettings

    Attributes
    ----------
    neighbours : tuple of str
        The AGVs it listens to, in the order of the ``j`` arguments.
    path : ndarray (P, 2) or None
        The leader's current path.
    arrived : bool
        The leader stopped at the end of its path.
    error_m : float
        A follower's distance from its slot at the last answer (nan before).
    distance_to_goal_m : float
        The leader's remaining distance at the last answer (nan before).
    desired_xy : ndarray (2,) or None
        Where the AGV should be (its slot; the leader: where it is).
    """

    def __init__(self, settings: ControllerSettings) -> None:
        s = settings
        self.settings = s
        idx = s.graph.index
        self.neighbours: tuple[str, ...] = tuple(s.graph.neighbours(s.agent))
        self.own_slot = s.slots[idx[s.agent]]
        self.neighbour_slots = np.array([s.slots[idx[n]] for n in self.neighbours]).reshape(-1, 2)
        self.heading_weights = s.graph.heading_weights(s.agent)
        self._reference = self.heading_weights > 0
        m = len(self.neighbours)
        self.nb_odom = np.full((m, 5), np.nan)  # [x, y, yaw, v, omega] per neighbour
        self.nb_t = np.full(m, -math.inf)
        self.nb_bad = np.zeros(m, dtype=bool)
        self.path: np.ndarray | None = None
        self.progress = 0
        self.arrived = False
        self.error_m = math.nan
        self.distance_to_goal_m = math.nan
        self.desired_xy: np.ndarray | None = None

    # ------------------------------------------------------------ inputs
    def set_path(self, points: np.ndarray) -> None:
        """A new valid path (P, 2) for the leader: tracking starts again from its beginning."""
        self.path = np.asarray(points, dtype=float)
        self.progress = 0
        self.arrived = False

    def neighbour_odometry(self, j: int, pose: np.ndarray, vel: np.ndarray, t: float) -> None:
        """Neighbour ``j``'s valid odometry: pose (3,), body twist (2,), stamp (sim s)."""
        self.nb_bad[j] = False
        self.nb_odom[j, :3] = pose
        self.nb_odom[j, 3:] = vel
        self.nb_t[j] = t

    def neighbour_invalid(self, j: int) -> None:
        """Neighbour ``j``'s latest odometry was invalid: hold until a valid one arrives."""
        self.nb_bad[j] = True

    def ready(self, t: float) -> bool:
        """Every neighbour's odometry of step ``t`` (or later) has arrived (lock-step)."""
        lo = t - 1e-6
        return all(tj >= lo for tj in self.nb_t.tolist())  # plain Python: cheaper than np.all on 1-2 values

    # ------------------------------------------------------------ the law
    def answer(self, pose: np.ndarray, vel: np.ndarray, t: float) -> Answer:
        """The command for own odometry ``pose`` (3,), ``vel`` (2,) at sim time ``t``."""
        s = self.settings
        reason = ""
        arrived_now = False
        desired = np.zeros(2)
        if s.role == "leader":
            if self.path is None:
                reason = "no valid path yet"
            elif self.arrived:
                self.distance_to_goal_m = float(np.hypot(*(pose[:2] - self.path[-1])))
            else:
                lc = consensus.leader_command(pose, self.path, self.progress, s.leader)  # Eq. 28
                self.progress = lc.progress_index
                self.distance_to_goal_m = lc.distance_to_goal_m
                if lc.done:
                    self.arrived = arrived_now = True
                else:
                    desired = lc.velocity
            self.desired_xy = pose[:2]
            self.error_m = 0.0
        else:
            reason = self._follower_hold(t)
            if not reason:
                fc = consensus.follower_command(pose[:2], self.own_slot, self.nb_odom, self.neighbour_slots,
                                                s.follower, s.dt_s, heading_weights=self.heading_weights)  # Eqs. 26-27
                desired = fc.velocity
                self.error_m = float(np.hypot(*fc.error))
                if self.error_m < s.settle_tolerance_m and np.all(
                        np.abs(self.nb_odom[self._reference, 3]) < s.settle_speed_mps):
                    desired = np.zeros(2)  # settled beside standing neighbours: stop
                self.desired_xy = pose[:2] + fc.error
        if reason or (s.role == "leader" and self.arrived):
            cmd = np.zeros(2)
        else:
            cmd = unicycle_command(desired, pose[2], vel, s.dt_s, s.limits, s.unicycle)
        return Answer(cmd, reason, arrived_now)

    def _follower_hold(self, t: float) -> str:
        """Why a follower must hold at sim time ``t`` ("" if it need not): invalid first, then stale."""
        # plain Python over the 1-3 neighbours (numpy reductions cost more than they save here)
        bad = [n for n, b in zip(self.neighbours, self.nb_bad.tolist(), strict=True) if b]
        if bad:
            return f"invalid odometry from {bad}"
        timeout = self.settings.odom_timeout_s
        stale = [n for n, tj in zip(self.neighbours, self.nb_t.tolist(), strict=True) if not t - tj <= timeout]
        if stale:
            return f"stale odometry from {stale} (older than {timeout:g} s)"
        return ""
