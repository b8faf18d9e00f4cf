"""Kinematic core of the simulator: N unicycle (differential-drive) AGVs on a
grid map, advanced in lock-step.

One call of :func:`step` advances every AGV by ``SimConfig.dt_s``:

1. **Command.** Each AGV's requested ``[v, omega]`` is the command unless it
   is stale (``cmd_age_s > cmd_timeout_s``, like diff_drive_controller's
   ``cmd_vel_timeout``) or not finite (NaN/inf, flagged in
   ``FleetState.cmd_invalid``); then the request is ``[0, 0]`` (brake).
2. **Limits.** The request is clipped to the velocity box
   ``[min_v, max_v] x [-max_omega, max_omega]``; the change from the current
   velocity is clipped to ``+-max_accel*dt`` and ``+-max_alpha*dt``. Braking
   toward zero therefore runs at full deceleration and never reverses.
3. **Integration.** The new velocity is held constant over the step
   (zero-order hold) and the unicycle ``x' = v cos(yaw), y' = v sin(yaw),
   yaw' = omega`` is integrated exactly: a circular arc, whose chord has
   length ``v dt sinc(omega dt / 2)`` in direction ``yaw + omega dt / 2``;
   the form is exact for every omega, including 0 (a straight line).
4. **Collisions.** Every AGV is a disc of ``radius_m``. At its new pose it
   collides with a wall when the distance from its centre to the nearest
   point of an occupied cell's square is ``< radius_m``; with the map's edge
   when the disc is not inside the map rectangle (leaving the map is a wall);
   with another AGV when the centre distance is ``< 2 radius_m``. A colliding
   AGV keeps its previous pose, its velocity becomes zero and it is marked
   ``stopped`` for good; both AGVs of an AGV-AGV contact stop. Reverting an
   AGV can make a neighbour collide with it; this is resolved to a fixed
   point, so no AGV ever ends a step inside a wall, off the map, or
   overlapping another AGV (given a valid start, see :func:`make_state`).
   An AGV may also start stopped (``make_state(..., stopped=...)``): a
   parked obstacle is a disc that never moves but stops whatever touches it.

Only end poses are checked. :class:`SimConfig` therefore requires the step
length ``max(|max_v|, |min_v|) * dt <= radius_m / 2`` (the *no-tunnelling
rule*): passing through a wall one cell thick needs a step longer than
``2 radius + resolution``, and through another AGV head-on a relative step
longer than ``4 radius``, both impossible under the rule; the deepest a
disc can graze a corner unseen between two checked poses is
about ``r - sqrt(r^2 - L^2 / 4) <= 0.032 r`` for a step of length ``L <= r/2``.

The paper (Liang et al. 2022) models AGVs as points with no vehicle model,
so no equation of it is implemented here; the unicycle is the project's.

Pure numpy and scipy (a KD-tree for AGV pairs); deterministic (no
randomness, bit-identical results for identical inputs).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from agv_common.angles import wrap_angle, yaw_to_quaternion
from agv_common.grid import GridMap
from agv_common.limits import AgvLimits, apply_limits
from agv_sim.collisions import Collision, CollisionMap, agv_overlaps, as_collision_map, resolve_agv_contacts
from agv_sim.errors import SimParameterError, finite

__all__ = [
    "FleetState",
    "OdometryArrays",
    "SimConfig",
    "make_state",
    "odometry_arrays",
    "step",
]


@dataclass(frozen=True)
class SimConfig:
    """Simulator parameters.

    Parameters
    ----------
    dt_s : float, optional
        Step length in seconds (default 0.05, i.e. 20 Hz); must be > 0.
    radius_m : float, optional
        Radius of every AGV's collision disc in metres (default 0.3); > 0.
    cmd_timeout_s : float, optional
        An AGV whose last command is older than this many seconds brakes to a
        stop at full deceleration (default 0.5); must be > 0, ``inf`` disables
        the time-out.
    limits : AgvLimits, optional
        Velocity and acceleration limits (default ``AgvLimits()``).

    Raises
    ------
    SimParameterError
        If a value is out of range, or the no-tunnelling rule
        ``limits.max_speed_mps * dt_s <= radius_m / 2`` is broken (the
        collision check only looks at end poses, see the module docstring).
    """

    dt_s: float = 0.05
    radius_m: float = 0.3
    cmd_timeout_s: float = 0.5
    limits: AgvLimits = field(default_factory=AgvLimits)

    def __post_init__(self) -> None:
        for name in ("dt_s", "radius_m"):
            v = finite(name, getattr(self, name))
            if v <= 0.0:
                raise SimParameterError(f"{name} must be > 0, got {v!r}")
            object.__setattr__(self, name, v)
        timeout = float(self.cmd_timeout_s)
        if np.isnan(timeout) or timeout <= 0.0:
            raise SimParameterError(f"cmd_timeout_s must be > 0 (inf disables it), "
                                    f"got {self.cmd_timeout_s!r}")
        object.__setattr__(self, "cmd_timeout_s", timeout)
        if not isinstance(self.limits, AgvLimits):
            raise SimParameterError(f"limits must be an AgvLimits, got {type(self.limits)!r}")
        step_m = self.limits.max_speed_mps * self.dt_s
        if step_m > 0.5 * self.radius_m:
            raise SimParameterError(
                f"no-tunnelling rule broken: max speed {self.limits.max_speed_mps} m/s * dt "
                f"{self.dt_s} s = {step_m:.4g} m per step exceeds radius_m / 2 = "
                f"{0.5 * self.radius_m:.4g} m; lower dt_s or the speed limits")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FleetState:
    """State of the fleet at sim time ``t_s`` (arrays are read-only).

    Attributes
    ----------
    t_s : float
        Sim time in seconds.
    pose : ndarray, shape (N, 3)
        ``[x_m, y_m, yaw_rad]`` in the map frame, yaw wrapped to (-pi, pi].
    vel : ndarray, shape (N, 2)
        Actual ``[v_mps, omega_radps]`` held during the step that ended at
        ``t_s`` (body frame: what odometry's twist reports).
    stopped : ndarray of bool, shape (N,)
        True for an AGV frozen by a collision; it never moves again.
    cmd_invalid : ndarray of bool, shape (N,)
        True where the last step's command was not finite (and was braked).
    timed_out : ndarray of bool, shape (N,)
        True where the last step's command was older than the time-out.
    n_steps : int
        Number of steps taken since :func:`make_state`.
    t0_s : float
        Sim time at :func:`make_state`; ``t_s = t0_s + n_steps * dt`` is
        recomputed every step, so the clock does not drift by summing dt.
    """

    t_s: float
    pose: np.ndarray
    vel: np.ndarray
    stopped: np.ndarray
    cmd_invalid: np.ndarray
    timed_out: np.ndarray
    n_steps: int = 0
    t0_s: float = 0.0

    @property
    def n_agvs(self) -> int:
        """Number of AGVs."""
        return int(self.pose.shape[0])


def make_state(poses: ArrayLike, *, t_s: float = 0.0, vel: ArrayLike | None = None,
               check: GridMap | CollisionMap | None = None,
               cfg: SimConfig | None = None, stopped: ArrayLike | None = None) -> FleetState:
    """Initial fleet state.

    Parameters
    ----------
    poses : array_like, shape (N, 3) or (N, 2)
        ``[x_m, y_m, yaw_rad]`` per AGV (yaw 0 if omitted); yaw is wrapped.
    t_s : float, optional
        Start sim time in seconds (default 0).
    vel : array_like, shape (N, 2), optional
        Initial ``[v_mps, omega_radps]`` (default zero).
    check : GridMap or CollisionMap, optional
        When given (with ``cfg``, default ``SimConfig()``), the start poses
        are checked: none may touch a wall, leave the map, or overlap another
        AGV (the invariant :func:`step` keeps); stopped AGVs are checked too.
    stopped : array_like of bool, shape (N,), optional
        AGVs that start stopped (default none). A stopped AGV never moves
        and its velocity is zero (a given ``vel`` row is ignored), but it is
        an obstacle like any other AGV: an AGV that touches it stops, and
        the :class:`~agv_sim.collisions.Collision` names it as ``other``. A
        parked obstacle is such a pre-stopped AGV (the simulator node appends
        them after its AGVs).

    Returns
    -------
    FleetState
        ``stopped`` as given, flags clear, ``n_steps = 0``.

    Raises
    ------
    SimParameterError
        If shapes are wrong, values not finite, or the check fails (the
        message names the first offending AGV).
    """
    p = np.array(poses, dtype=float, copy=True)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise SimParameterError(f"poses must have shape (N, 3) or (N, 2), got {p.shape}")
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(p.shape[0])])
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        raise SimParameterError(f"pose of AGV {bad} is not finite: {p[bad].tolist()}")
    p[:, 2] = wrap_angle(p[:, 2])
    n = p.shape[0]
    if vel is None:
        v = np.zeros((n, 2))
    else:
        v = np.array(vel, dtype=float, copy=True)
        if v.shape != (n, 2) or not np.all(np.isfinite(v)):
            raise SimParameterError(f"vel must be finite with shape ({n}, 2), got {v.shape}")
    if stopped is None:
        stop = np.zeros(n, dtype=bool)
    else:
        stop = np.asarray(stopped)
        if stop.shape != (n,) or stop.dtype != bool:
            raise SimParameterError(f"stopped must be {n} bools, got {stop.dtype} shape {stop.shape}")
        stop = stop.copy()
        v[stop] = 0.0
    if check is not None:
        cfg = SimConfig() if cfg is None else cfg
        cmap = as_collision_map(check, cfg.radius_m)
        wall, edge = cmap.check(p[:, :2])
        for name, mask in (("touches a wall", wall), ("is not inside the map", edge)):
            if mask.any():
                i = int(np.flatnonzero(mask)[0])
                raise SimParameterError(f"AGV {i} at ({p[i, 0]:.3f}, {p[i, 1]:.3f}) {name} "
                                        f"(radius {cfg.radius_m} m)")
        ov = agv_overlaps(p[:, :2], cfg.radius_m)
        if ov.any():
            i, j = (int(a) for a in np.argwhere(ov)[0])
            raise SimParameterError(f"AGVs {i} and {j} overlap: centre distance "
                                    f"{np.hypot(*(p[i, :2] - p[j, :2])):.3f} m < "
                                    f"2 * radius = {2 * cfg.radius_m} m")
    z = np.zeros(n, dtype=bool)
    return FleetState(float(t_s), _readonly(p), _readonly(v), _readonly(stop),
                      _readonly(z.copy()), _readonly(z.copy()), 0, float(t_s))


def step(state: FleetState, cmd: ArrayLike, cmd_age_s: ArrayLike,
         grid: GridMap | CollisionMap | None,
         cfg: SimConfig) -> tuple[FleetState, list[Collision]]:
    """Advance the fleet by one step of ``cfg.dt_s`` (pure: inputs untouched).

    Parameters
    ----------
    state : FleetState
        Current state (N AGVs).
    cmd : array_like, shape (N, 2)
        Requested ``[v_mps, omega_radps]`` per AGV. A row with any non-finite
        entry counts as no command: the AGV brakes and ``cmd_invalid`` is set.
    cmd_age_s : float or array_like, shape (N,)
        Age in seconds of each AGV's command at this step (time since it was
        received). ``> cfg.cmd_timeout_s`` (or NaN, or inf for "never") makes
        the AGV brake; ``timed_out`` is set.
    grid : GridMap, CollisionMap or None
        The walls. A GridMap's CollisionMap is built on first use and cached;
        None means no walls on an unbounded plane.
    cfg : SimConfig
        Step length, radius, time-out and limits.

    Returns
    -------
    new_state : FleetState
        State one step later, ``t_s = t0_s + (n_steps + 1) * dt``.
    collisions : list of Collision
        One entry per AGV newly stopped in this step, sorted by AGV index.

    Raises
    ------
    SimParameterError
        If ``cmd`` or ``cmd_age_s`` have the wrong shape.
    """
    n = state.pose.shape[0]
    c = np.asarray(cmd, dtype=float)
    if c.shape != (n, 2):
        raise SimParameterError(f"cmd must have shape ({n}, 2), got {c.shape}")
    age = np.broadcast_to(np.asarray(cmd_age_s, dtype=float), (n,)) if np.ndim(cmd_age_s) == 0 \
        else np.asarray(cmd_age_s, dtype=float)
    if age.shape != (n,):
        raise SimParameterError(f"cmd_age_s must be a scalar or shape ({n},), got {age.shape}")
    lim = cfg.limits
    dt = cfg.dt_s
    t_new = state.t0_s + (state.n_steps + 1) * dt

    # 1. which command applies
    invalid = ~np.isfinite(c).all(axis=1)
    timed_out = ~(age <= cfg.cmd_timeout_s)  # NaN age -> timed out
    brake = invalid | timed_out | state.stopped
    target = np.where(brake[:, None], 0.0, c)  # (N, 2)

    # 2. velocity box, then acceleration limits (the one apply_limits the controllers use too)
    vw = apply_limits(target, state.vel, dt, lim)
    vw[state.stopped] = 0.0
    v, w = vw[:, 0], vw[:, 1]

    # 3. exact unicycle arc over dt: chord = v dt sinc(w dt / 2) at yaw + w dt / 2
    x, y, yaw = state.pose[:, 0], state.pose[:, 1], state.pose[:, 2]
    half = 0.5 * w * dt
    sinc = np.divide(np.sin(half), half, out=np.ones_like(half), where=half != 0.0)
    chord = v * dt * sinc
    mid = yaw + half
    new_pose = np.empty_like(state.pose)
    new_pose[:, 0] = x + chord * np.cos(mid)
    new_pose[:, 1] = y + chord * np.sin(mid)
    new_pose[:, 2] = wrap_angle(yaw + 2.0 * half)

    # 4. collisions: walls and edge first, then AGV-AGV to a fixed point
    moving = ~state.stopped
    newly = np.zeros(n, dtype=bool)
    kind: list[str | None] = [None] * n
    other: list[int | None] = [None] * n
    cmap = as_collision_map(grid, cfg.radius_m)
    if cmap is not None and n:
        wall, edge = cmap.check(new_pose[:, :2])
        hit = moving & (wall | edge)
        for i in np.flatnonzero(hit):
            kind[i] = "wall" if wall[i] else "map_edge"
        newly |= hit
    revert = newly.copy()
    if n > 1:
        resolve_agv_contacts(state.pose[:, :2], new_pose[:, :2], revert | state.stopped,
                              moving, cfg.radius_m, kind, other)
        revert = np.array([k is not None for k in kind]) & moving
        newly = revert.copy()
    final_pose = np.where((revert | state.stopped)[:, None], state.pose, new_pose)
    stopped = state.stopped | newly
    vel = vw
    vel[newly] = 0.0
    collisions = [
        Collision(t_new, int(i), other[i], kind[i], float(final_pose[i, 0]),
                  float(final_pose[i, 1]))
        for i in np.flatnonzero(newly)
    ]
    new_state = FleetState(t_new, _readonly(final_pose), _readonly(vel), _readonly(stopped),
                           _readonly(invalid), _readonly(np.array(timed_out)),
                           state.n_steps + 1, state.t0_s)
    return new_state, collisions


class OdometryArrays(NamedTuple):
    """Per-AGV arrays that fill ``nav_msgs/Odometry`` (pose in the map frame,
    twist in the body frame).

    Attributes
    ----------
    position : ndarray, shape (N, 3)
        ``[x_m, y_m, 0]``.
    orientation_xyzw : ndarray, shape (N, 4)
        Yaw as a quaternion ``[x, y, z, w]``.
    linear_x_mps : ndarray, shape (N,)
        Forward speed.
    angular_z_radps : ndarray, shape (N,)
        Yaw rate.
    """

    position: np.ndarray
    orientation_xyzw: np.ndarray
    linear_x_mps: np.ndarray
    angular_z_radps: np.ndarray


def odometry_arrays(state: FleetState) -> OdometryArrays:
    """The fleet's odometry as arrays (one row per AGV), see
    :class:`OdometryArrays`."""
    n = state.pose.shape[0]
    pos = np.column_stack([state.pose[:, 0], state.pose[:, 1], np.zeros(n)])
    return OdometryArrays(pos, yaw_to_quaternion(state.pose[:, 2]),
                          state.vel[:, 0].copy(), state.vel[:, 1].copy())
