"""Formation laws of paper section 4.2: the consensus follower law with
rotating formation offsets (Eqs. 26-27) and the leader's path-tracking speed
law (Eq. 28 with the saturation of section 4.3).

Formation geometry
------------------
Each robot ``i`` has a *slot* ``p_i`` in the **leader's body frame** (x
forward, y left; the leader's slot is (0, 0); the paper's follower "D = (-20,
-30) in the coordinate system of the leader robot" is a slot). With the
formation heading ``theta_f`` the desired position of ``j`` relative to ``i``
is ``r_ij = R(theta_f) (p_j - p_i)``, so the formation turns a corner with
the leader instead of sliding sideways.

How a follower learns theta_f (the heading decision)
----------------------------------------------------
A follower sees only its own odometry and its neighbours'. The formation
heading is the leader's yaw. Each follower takes the circular mean of the
yaws (from odometry) of its *reference neighbours*: the neighbours one hop
closer to the leader (:meth:`formation_control.graph.CommGraph.heading_weights`).
A direct listener of the leader therefore uses the leader's yaw exactly; a
robot two hops away uses its one-hop neighbours' yaws, which equal the
leader's yaw whenever the formation moves straight and settled. Reference
information flows down a tree rooted at the leader, with no loops, so it
cannot drift; the price is a lag at turns that grows with the hop count.
The same reference neighbours supply the optional velocity feed-forward.

Discrete law and velocity command
---------------------------------
Eq. 27 gives a displacement per step ``u_i(k) = eps sum_j a_ij (x_j - x_i -
r_ij)``; the node's velocity command is ``u_i / dt`` (so ``eps / dt`` is a
feedback gain in 1/s) plus, optionally, the feed-forward

``v_ff = sum_j w_j [ v_j (cos psi_j, sin psi_j) + omega_f J R(theta_f) (p_i - p_j) ] / sum_j w_j``

over the reference neighbours (``w_j`` their heading weights, ``v_j, psi_j``
their speed and yaw, ``omega_f`` the weighted mean of their yaw rates, ``J``
the 90 degree rotation): the velocity of slot ``i`` if the formation moved
as a rigid body with that neighbour. Without it a moving formation lags its
leader by ``v dt / eps`` per hop.

Every error raises :class:`agv_common.errors.ParameterError` (a
``ValueError``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agv_common.angles import wrap_angle
from agv_common.errors import ParameterError
from formation_control.arrival import leader_arrived
from formation_control.graph import CommGraph

__all__ = [
    "FollowerCommand",
    "FollowerGains",
    "LeaderCommand",
    "LeaderGains",
    "consensus_displacements",
    "follower_command",
    "formation_error",
    "formation_heading",
    "leader_command",
    "leader_speed",
    "rotation",
    "slot_offsets",
]

_J = np.array([[0.0, -1.0], [1.0, 0.0]])  # rotation by +90 degrees


def _positive(name: str, value: float, allow_inf: bool = False) -> float:
    v = float(value)
    if np.isnan(v) or v <= 0.0 or (np.isinf(v) and not allow_inf):
        raise ParameterError(f"{name} must be a {'' if allow_inf else 'finite '}number > 0, "
                             f"got {value!r}")
    return v


def _array(name: str, value, shape: tuple[int | None, ...]) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    ok = a.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, a.shape,
                                                                           strict=True))
    if not ok:
        want = "(" + ", ".join("M" if s is None else str(s) for s in shape) + ")"
        raise ParameterError(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite, got {a.tolist()}")
    return a


def rotation(theta_rad: float) -> np.ndarray:
    """2-D rotation matrix ``R(theta)``, shape (2, 2)."""
    c, s = np.cos(theta_rad), np.sin(theta_rad)
    return np.array([[c, -s], [s, c]])


def slot_offsets(own_slot, neighbour_slots, theta_rad: float) -> np.ndarray:
    """Desired relative positions ``r_ij = R(theta_f) (p_j - p_i)`` (Eq. 27).

    Parameters
    ----------
    own_slot : array_like, shape (2,)
        ``p_i`` in the leader's body frame, metres.
    neighbour_slots : array_like, shape (M, 2)
        ``p_j`` of the neighbours.
    theta_rad : float
        Formation heading in the map frame.

    Returns
    -------
    numpy.ndarray, shape (M, 2)
        ``r_ij`` in the map frame.
    """
    p_i = _array("own_slot", own_slot, (2,))
    p_j = _array("neighbour_slots", neighbour_slots, (None, 2))
    return (p_j - p_i) @ rotation(theta_rad).T


def formation_heading(yaws_rad, weights=None) -> float:
    """Weighted circular mean of neighbours' yaws: the formation heading estimate.

    Parameters
    ----------
    yaws_rad : array_like, shape (M,)
        Neighbours' yaws from odometry.
    weights : array_like, shape (M,), optional
        Non-negative weights (default all 1); use
        :meth:`CommGraph.heading_weights`.

    Returns
    -------
    float
        Heading in (-pi, pi].

    Raises
    ------
    ParameterError
        If no weight is positive or shapes disagree.
    """
    yaw = _array("yaws_rad", yaws_rad, (None,))
    w = np.ones_like(yaw) if weights is None else _array("weights", weights, (yaw.size,))
    if np.any(w < 0.0) or not np.any(w > 0.0):
        raise ParameterError(f"heading weights must be >= 0 with at least one > 0, "
                             f"got {w.tolist()}")
    return float(wrap_angle(np.arctan2(w @ np.sin(yaw), w @ np.cos(yaw))))


# ---------------------------------------------------------------- followers
@dataclass(frozen=True)
class FollowerGains:
    """Gains of the follower law (Eqs. 26-27).

    Parameters
    ----------
    epsilon : float, optional
        Consensus gain per control step (default 0.05: at dt = 0.05 s a
        feedback gain eps/dt = 1 /s). Check it with
        :meth:`CommGraph.check_gain`: ``epsilon * max in-degree < 1``.
    feedforward : bool, optional
        Add the reference neighbours' velocity (default True).
    feedforward_rotation : bool, optional
        Include the rigid-body rotation term ``omega_f J R(theta_f)(p_i - p_j)``
        in the feed-forward (default True).
    max_speed_mps : float, optional
        Cap on the magnitude of the planar velocity command, direction kept
        (default inf; the unicycle limits clip anyway).
    normalized : bool, optional
        Divide the Eq. 27 sum by the follower's in-degree ``d_i`` (default
        True, beyond the paper; False: Eq. 27 as written). With the sum, a
        follower hearing ``d_i`` neighbours corrects ``d_i`` times faster
        than one hearing one: at 2 neighbours and ``eps / dt = 2 /s`` its
        look-ahead point asks for yaw rates beyond the AGV's limit and the
        yaw-acceleration limit turns that into a 0.5 Hz weave of +-0.4 m
        (measured offline on the shipped fleet). Normalised, every
        follower's error decays at ``eps / dt``; the fixed point (every
        follower in its slot) is the same.
    """

    epsilon: float = 0.05
    feedforward: bool = True
    feedforward_rotation: bool = True
    max_speed_mps: float = np.inf
    normalized: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "epsilon", _positive("epsilon", self.epsilon))
        object.__setattr__(self, "max_speed_mps",
                           _positive("max_speed_mps", self.max_speed_mps, allow_inf=True))


@dataclass(frozen=True)
class FollowerCommand:
    """Output of :func:`follower_command`.

    Attributes
    ----------
    velocity : numpy.ndarray, shape (2,)
        Desired planar velocity (vx, vy) in the map frame, m/s.
    heading_rad : float
        Formation heading estimate ``theta_f`` used.
    error : numpy.ndarray, shape (2,)
        Mean slot error seen by the robot, ``sum_j a_ij (x_j - x_i - r_ij) / d_i``
        in metres (zero when it sits in its slot relative to its neighbours).
    feedforward : numpy.ndarray, shape (2,)
        The feed-forward part of ``velocity`` (zero when disabled).
    """

    velocity: np.ndarray
    heading_rad: float
    error: np.ndarray
    feedforward: np.ndarray


def follower_command(own_xy, own_slot, neighbour_odom, neighbour_slots, gains: FollowerGains,
                     dt_s: float, *, heading_weights=None,
                     adjacency_weights=None) -> FollowerCommand:
    """Velocity command of one follower from its neighbours' odometry (Eqs. 26-27).

    Parameters
    ----------
    own_xy : array_like, shape (2,)
        The follower's position (x, y) in the map frame, metres.
    own_slot : array_like, shape (2,)
        Its slot ``p_i`` in the leader's body frame.
    neighbour_odom : array_like, shape (M, 5)
        One row per neighbour ``j`` (whom ``i`` listens to, in the order of
        :meth:`CommGraph.neighbours`): ``[x_m, y_m, yaw_rad, v_mps,
        omega_radps]``, pose in the map frame and body twist, as in odometry.
    neighbour_slots : array_like, shape (M, 2)
        The neighbours' slots ``p_j``.
    gains : FollowerGains
        Law parameters.
    dt_s : float
        Control period in seconds (the law's step; 0.05 at 20 Hz).
    heading_weights : array_like, shape (M,), optional
        Reference weights (:meth:`CommGraph.heading_weights`) for the
        heading estimate and the feed-forward; default all 1.
    adjacency_weights : array_like, shape (M,), optional
        ``a_ij`` (default all 1).

    Returns
    -------
    FollowerCommand

    Raises
    ------
    ParameterError
        On empty neighbour lists, shapes that disagree, non-finite input or
        a bad ``dt_s``.
    """
    dt = _positive("dt_s", dt_s)
    x_i = _array("own_xy", own_xy, (2,))
    odom = _array("neighbour_odom", neighbour_odom, (None, 5))
    m = odom.shape[0]
    if m == 0:
        raise ParameterError("a follower needs at least one neighbour")
    p_j = _array("neighbour_slots", neighbour_slots, (m, 2))
    p_i = _array("own_slot", own_slot, (2,))
    a = np.ones(m) if adjacency_weights is None else _array("adjacency_weights",
                                                            adjacency_weights, (m,))
    w = np.ones(m) if heading_weights is None else _array("heading_weights",
                                                          heading_weights, (m,))
    if np.any(a < 0.0) or a.sum() <= 0.0:
        raise ParameterError(f"adjacency weights must be >= 0, not all 0, got {a.tolist()}")
    gain = gains.epsilon / a.sum() if gains.normalized else gains.epsilon
    theta = formation_heading(odom[:, 2], w)
    rot = rotation(theta)
    r_ij = (p_j - p_i) @ rot.T
    disagreement = a @ (odom[:, :2] - x_i - r_ij)  # Eq. 27 sum, metres
    u = gain * disagreement  # Eq. 27: displacement per step (divided by d_i when normalized)
    vel = u / dt  # Eq. 26 as a velocity: x(k+1) = x(k) + u(k) over dt
    ff = np.zeros(2)
    if gains.feedforward:
        ws = w / w.sum()
        ff = ws @ (odom[:, 3:4] * np.column_stack([np.cos(odom[:, 2]), np.sin(odom[:, 2])]))
        if gains.feedforward_rotation:
            omega_f = float(ws @ odom[:, 4])
            ff = ff + omega_f * (ws @ ((p_i - p_j) @ rot.T)) @ _J.T
        vel = vel + ff
    speed = float(np.hypot(*vel))
    if speed > gains.max_speed_mps:
        vel = vel * (gains.max_speed_mps / speed)
    return FollowerCommand(vel, theta, disagreement / a.sum(), ff)


def consensus_displacements(graph: CommGraph, positions, slots, theta_rad: float,
                            epsilon: float, grounded: bool = True) -> np.ndarray:
    """Eq. 27 for the whole fleet at once (point model, one shared heading).

    ``u = -eps (L e)`` with ``e_i = x_i - R(theta) p_i``, which equals
    ``eps sum_j a_ij (x_j - x_i - r_ij)`` row by row.

    Parameters
    ----------
    graph : CommGraph
    positions : array_like, shape (N, 2)
        Robot positions in ``graph.names`` order.
    slots : array_like, shape (N, 2)
        Slots in the leader's body frame, same order.
    theta_rad : float
        Formation heading.
    epsilon : float
        Gain per step.
    grounded : bool, optional
        True (default): the leader's row is zero (it does not follow).

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        Displacement per step of every robot.
    """
    n = graph.n
    x = _array("positions", positions, (n, 2))
    p = _array("slots", slots, (n, 2))
    e = x - p @ rotation(theta_rad).T
    u = -float(epsilon) * (graph.laplacian @ e)  # Eq. 27 stacked: -eps L (x - r)
    if grounded:
        u[graph.leader_index] = 0.0
    return u


def formation_error(leader_pose, positions, slots) -> np.ndarray:
    """Each robot's offset from its slot around the leader's actual pose.

    Parameters
    ----------
    leader_pose : array_like, shape (3,)
        Leader ``[x, y, yaw]``; its yaw is the formation heading.
    positions : array_like, shape (N, 2)
    slots : array_like, shape (N, 2)

    Returns
    -------
    numpy.ndarray, shape (N, 2)
        ``x_i - (x_leader + R(yaw_leader) p_i)`` in metres.
    """
    lp = _array("leader_pose", leader_pose, (3,))
    x = _array("positions", positions, (None, 2))
    p = _array("slots", slots, (x.shape[0], 2))
    return x - (lp[:2] + p @ rotation(lp[2]).T)


# ---------------------------------------------------------------- leader
@dataclass(frozen=True)
class LeaderGains:
    """Parameters of the leader's path-tracking law (Eq. 28, section 4.3).

    Speed ``u = chi(m + k D)`` with ``chi(s) = (2 u_1d / pi) arctan(s)``,
    which is the paper's ``(3/pi) arctan(s)`` for ``u_1d = 1.5``: it grows with
    the remaining distance ``D`` and saturates at ``u_1d``.

    Parameters
    ----------
    desired_speed_mps : float, optional
        ``u_1d``, the saturation speed (default 1.5, section 4.3).
    speed_gain_per_m : float, optional
        ``k`` in 1/m (default 0.2, Fig. 7).
    speed_offset : float, optional
        ``m``, dimensionless (default 0.0, so the speed falls to zero at the
        goal; with ``m > 0`` the leader arrives at speed ``chi(m)`` and the
        goal tolerance stops it).
    lookahead_m : float, optional
        Pure-pursuit look-ahead distance along the path (default 10.0, the
        paper's Delta = 10 read as a look-ahead; use about 1 m on a warehouse
        map with 1 m cells).
    xy_goal_tolerance : float, optional
        Goal reached when the leader is this close to the path's last point
        (metres, Nav2's name; default 0.25).
    yaw_goal_tolerance : float, optional
        At the goal the leader turns in place until its yaw is this close to
        the path's last pose (radians, Nav2's name; default 0.25); used by
        :class:`formation_control.controller.FormationController`.
    search_window_m : float, optional
        How far past the current progress (arc length) the projection onto
        the path may jump in one call (default inf; a finite window keeps a
        path that passes near itself from being short-cut).
    turn_slowdown : float, optional
        Curvature regulation, beyond the paper (default 0.0: off, Eq. 28 as
        written). The Eq. 28 speed is divided by ``1 + turn_slowdown *
        |dtheta|``, dtheta (rad) the largest heading change of the path
        between the leader's projection and ``turn_preview_m`` ahead, so the
        leader slows into a corner and the followers, whose slots swing
        around it, keep up (as Nav2's regulated pure pursuit slows on
        curvature).
    turn_preview_m : float, optional
        How far ahead along the path a turn slows the leader (default 3.0 m).
    """

    desired_speed_mps: float = 1.5
    speed_gain_per_m: float = 0.2
    speed_offset: float = 0.0
    lookahead_m: float = 10.0
    xy_goal_tolerance: float = 0.25
    yaw_goal_tolerance: float = 0.25
    search_window_m: float = np.inf
    turn_slowdown: float = 0.0
    turn_preview_m: float = 3.0

    def __post_init__(self) -> None:
        for name in ("desired_speed_mps", "speed_gain_per_m", "lookahead_m",
                     "xy_goal_tolerance", "yaw_goal_tolerance"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        m = float(self.speed_offset)
        if not np.isfinite(m):
            raise ParameterError(f"speed_offset must be finite, got {self.speed_offset!r}")
        object.__setattr__(self, "speed_offset", m)
        ts = float(self.turn_slowdown)
        if not (np.isfinite(ts) and ts >= 0.0):
            raise ParameterError(f"turn_slowdown must be finite and >= 0, got {self.turn_slowdown!r}")
        object.__setattr__(self, "turn_slowdown", ts)
        object.__setattr__(self, "turn_preview_m", _positive("turn_preview_m", self.turn_preview_m))
        object.__setattr__(self, "search_window_m",
                           _positive("search_window_m", self.search_window_m, allow_inf=True))


@dataclass(frozen=True)
class LeaderCommand:
    """Output of :func:`leader_command`.

    Attributes
    ----------
    velocity : numpy.ndarray, shape (2,)
        Desired planar velocity (vx, vy) in the map frame, m/s; zero when done.
    speed_mps : float
        Its magnitude, from Eq. 28.
    progress_index : int
        Index (into the path as given) of the first point of the segment the
        leader is on; pass it to the next call.
    done : bool
        Within ``xy_goal_tolerance`` of the last point (and on the last look-ahead
        stretch of the path).
    distance_to_goal_m : float
        ``D``: remaining arc length from the projection plus the distance to it.
    lookahead_point : numpy.ndarray, shape (2,)
        The point steered at.
    """

    velocity: np.ndarray
    speed_mps: float
    progress_index: int
    done: bool
    distance_to_goal_m: float
    lookahead_point: np.ndarray


def leader_speed(distance_m, gains: LeaderGains):
    """Eq. 28 with the section 4.3 saturation: ``(2 u_1d / pi) arctan(m + k D)``,
    clipped at 0 (works element-wise on arrays)."""
    s = gains.speed_offset + gains.speed_gain_per_m * np.asarray(distance_m, dtype=float)
    u = (2.0 * gains.desired_speed_mps / np.pi) * np.arctan(s)  # Eq. 28, chi(m + k D)
    u = np.maximum(u, 0.0)
    return float(u) if u.ndim == 0 else u


def leader_command(position, path, progress_index: int, gains: LeaderGains,
                   stop_within_m: float | None = None) -> LeaderCommand:
    """Leader velocity toward a look-ahead point on the path, speed from Eq. 28.

    Parameters
    ----------
    position : array_like, shape (2,) or (3,)
        Leader (x, y[, yaw]) in the path's frame; yaw is ignored.
    path : array_like, shape (K, 2)
        Path points (K >= 1), e.g. from a nav_msgs/Path; repeated points are
        ignored.
    progress_index : int
        Segment index from the previous call (0 for a new path). The
        projection only moves forward from it.
    gains : LeaderGains
    stop_within_m : float, optional
        ``done`` (and a zero velocity) within this distance of the goal
        (default ``gains.xy_goal_tolerance``, the arrival rule); the
        controller passes less, so the leader stops inside the tolerance
        rather than on its edge.

    Returns
    -------
    LeaderCommand

    Raises
    ------
    ParameterError
        Empty or non-finite path, bad position or progress index.
    """
    pos = np.asarray(position, dtype=float)
    if pos.shape not in ((2,), (3,)) or not np.all(np.isfinite(pos)):
        raise ParameterError(f"position must be finite with shape (2,) or (3,), got {pos!r}")
    pos = pos[:2]
    pts = _array("path", path, (None, 2))
    if pts.shape[0] == 0:
        raise ParameterError("path is empty")
    # drop repeated points so every segment has a length
    keep = np.ones(pts.shape[0], dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0.0, axis=1)
    orig = np.flatnonzero(keep)  # index in the caller's path of each kept point
    pts = pts[keep]
    k = int(progress_index)
    if k < 0:
        raise ParameterError(f"progress_index must be >= 0, got {progress_index!r}")
    k = int(np.searchsorted(orig, k, side="right") - 1)
    goal = pts[-1]
    n_seg = pts.shape[0] - 1
    if n_seg == 0:
        proj, s_proj, total, k = goal, 0.0, 0.0, 0
    else:
        k = min(k, n_seg - 1)
        seg = np.diff(pts, axis=0)  # (K-1, 2)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        total = float(cum[-1])
        cand = np.arange(k, n_seg)
        cand = cand[cum[cand] <= cum[k] + gains.search_window_m]
        t = np.clip(np.einsum("ij,ij->i", pos - pts[cand], seg[cand]) / seg_len[cand] ** 2,
                    0.0, 1.0)
        foot = pts[cand] + t[:, None] * seg[cand]
        d2 = np.sum((foot - pos) ** 2, axis=1)
        best = int(np.argmin(d2))
        k = int(cand[best])
        proj = foot[best]
        s_proj = float(cum[k] + t[best] * seg_len[k])
    off_path = float(np.hypot(*(pos - proj)))
    distance = (total - s_proj) + off_path  # D(k) of Eq. 28
    if n_seg == 0 or s_proj + gains.lookahead_m >= total:
        target = goal
    else:
        s_t = s_proj + gains.lookahead_m
        j = int(np.searchsorted(cum, s_t, side="right") - 1)
        j = min(j, n_seg - 1)
        target = pts[j] + (s_t - cum[j]) / seg_len[j] * seg[j]
    stop = gains.xy_goal_tolerance if stop_within_m is None else float(stop_within_m)
    done = leader_arrived(pos, goal, stop) and (total - s_proj) <= gains.lookahead_m
    direction = target - pos
    dist_t = float(np.hypot(*direction))
    if done or dist_t < 1e-12:
        return LeaderCommand(np.zeros(2), 0.0, int(orig[k]), bool(done), distance,
                             np.array(target, dtype=float))
    speed = leader_speed(distance, gains)
    if gains.turn_slowdown > 0.0 and n_seg > 1:
        # largest heading change between the current segment and the path
        # up to turn_preview_m ahead (curvature regulation, see LeaderGains)
        last = int(np.searchsorted(cum, s_proj + gains.turn_preview_m, side="left"))
        last = min(max(last, k + 1), n_seg)
        heading = np.arctan2(seg[k:last, 1], seg[k:last, 0])
        turn = float(np.max(np.abs(np.angle(np.exp(1j * (heading - heading[0]))))))
        speed /= 1.0 + gains.turn_slowdown * turn
    return LeaderCommand(direction / dist_t * speed, speed, int(orig[k]), bool(done), distance,
                         np.array(target, dtype=float))
