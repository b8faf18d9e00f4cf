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

import weakref
from dataclasses import dataclass, field
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from formation_planner.errors import ParameterError
from formation_planner.grid import GridMap

__all__ = [
    "AgvLimits",
    "Collision",
    "CollisionKind",
    "CollisionMap",
    "FleetState",
    "OdometryArrays",
    "SimConfig",
    "SimParameterError",
    "collision_map_for",
    "make_state",
    "odometry_arrays",
    "step",
    "wrap_angle",
    "yaw_to_quaternion",
]

_TWO_PI = 2.0 * np.pi


class SimParameterError(ParameterError):
    """A simulator parameter or input array is invalid (a ``ValueError``)."""


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v):
        raise SimParameterError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class AgvLimits:
    """Velocity and acceleration limits shared by every AGV.

    Parameters
    ----------
    max_v_mps : float, optional
        Highest forward speed in m/s (default 1.0); must be > 0.
    min_v_mps : float, optional
        Lowest (most negative) speed in m/s (default -0.3: reverse is allowed
        but slower); must be <= 0. Use 0 to forbid reversing.
    max_omega_radps : float, optional
        Highest yaw rate magnitude in rad/s (default 1.5); must be > 0.
    max_accel_mps2 : float, optional
        Highest linear acceleration magnitude in m/s^2 (default 1.0), used for
        speeding up and braking alike; must be > 0.
    max_alpha_radps2 : float, optional
        Highest angular acceleration magnitude in rad/s^2 (default 3.0);
        must be > 0.

    Raises
    ------
    SimParameterError
        If a value is not finite or has the wrong sign.
    """

    max_v_mps: float = 1.0
    min_v_mps: float = -0.3
    max_omega_radps: float = 1.5
    max_accel_mps2: float = 1.0
    max_alpha_radps2: float = 3.0

    def __post_init__(self) -> None:
        for name in ("max_v_mps", "max_omega_radps", "max_accel_mps2", "max_alpha_radps2"):
            v = _finite(name, getattr(self, name))
            if v <= 0.0:
                raise SimParameterError(f"{name} must be > 0, got {v!r}")
            object.__setattr__(self, name, v)
        vmin = _finite("min_v_mps", self.min_v_mps)
        if vmin > 0.0:
            raise SimParameterError(f"min_v_mps must be <= 0 (it is the reverse limit), "
                                    f"got {vmin!r}")
        object.__setattr__(self, "min_v_mps", vmin)

    @property
    def max_speed_mps(self) -> float:
        """Largest speed magnitude, ``max(max_v, -min_v)`` in m/s."""
        return max(self.max_v_mps, -self.min_v_mps)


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
            v = _finite(name, getattr(self, name))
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


CollisionKind = Literal["wall", "map_edge", "agv"]


@dataclass(frozen=True)
class Collision:
    """One AGV stopped by a collision during a step.

    Attributes
    ----------
    t_s : float
        Sim time in seconds at the end of the step that detected it.
    agv : int
        Index of the AGV that stopped.
    other : int or None
        Index of the other AGV for ``kind == "agv"``, else None.
    kind : {"wall", "map_edge", "agv"}
        What it hit. A pose touching both a wall and the edge is ``"wall"``.
    x_m, y_m : float
        Centre of the AGV where it stopped (its kept, previous pose), metres.
    """

    t_s: float
    agv: int
    other: int | None
    kind: CollisionKind
    x_m: float
    y_m: float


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


class CollisionMap:
    """Wall and map-edge collision test for discs of one radius on one grid.

    Built once per (grid, radius) and reused every step: it holds the
    occupancy padded by a free border and the stencil of cell offsets that a
    disc centred anywhere in a cell can reach. :func:`collision_map_for`
    caches one per grid.

    Parameters
    ----------
    grid : GridMap
        The map; occupied cells are walls, the map rectangle is the world.
    radius_m : float
        Disc radius in metres (> 0).
    """

    def __init__(self, grid: GridMap, radius_m: float) -> None:
        r = _finite("radius_m", radius_m)
        if r <= 0.0:
            raise SimParameterError(f"radius_m must be > 0, got {radius_m!r}")
        self.grid = grid
        self.radius_m = r
        res = grid.resolution
        k = int(np.ceil(r / res))
        off = np.arange(-k, k + 1)
        dx, dy = np.meshgrid(off, off, indexing="xy")
        dx, dy = dx.ravel(), dy.ravel()
        # a cell (dx, dy) away is at least res*max(|d|-1, 0) away per axis
        gx = np.maximum(np.abs(dx) - 1, 0) * res
        gy = np.maximum(np.abs(dy) - 1, 0) * res
        keep = gx * gx + gy * gy < r * r
        self.k = k
        self.offsets = np.column_stack([dx[keep], dy[keep]]).astype(np.int64)  # (S, 2)
        self.padded = np.pad(grid.occupied, k, constant_values=False)
        self._flat = self.padded.ravel()
        self._flat_off = self.offsets[:, 1] * self.padded.shape[1] + self.offsets[:, 0]
        self.x0, self.y0 = grid.origin
        self.x1 = self.x0 + grid.width * res
        self.y1 = self.y0 + grid.height * res
        # the disc is inside the map iff its centre is in this box
        self._box = (self.x0 + r, self.x1 - r, self.y0 + r, self.y1 - r)
        self.resolution = res

    def check(self, xy: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Wall and edge hits of discs centred at ``xy``.

        Parameters
        ----------
        xy : ndarray, shape (M, 2)
            Disc centres in metres.

        Returns
        -------
        wall, edge : ndarray of bool, shape (M,)
            ``wall``: the centre is on the map and some occupied cell's square
            is closer to it than the radius (nearest point of the square).
            ``edge``: the disc is not inside the map rectangle, i.e. the
            centre is not in ``[x0 + r, x1 - r] x [y0 + r, y1 - r]`` (or is
            not finite). Both may be True.
        """
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if not np.isfinite(xy).all():
            xy = np.where(np.isfinite(xy), xy, np.inf)  # inf fails the box test below
        r, res = self.radius_m, self.resolution
        x, y = xy[:, 0], xy[:, 1]
        bx0, bx1, by0, by1 = self._box
        edge = ~((x >= bx0) & (x <= bx1) & (y >= by0) & (y <= by1))
        on_map = (x >= self.x0) & (x < self.x1) & (y >= self.y0) & (y < self.y1)
        w, h = self.grid.width, self.grid.height
        # centre cell; off-map centres are clamped and their result masked out
        ix = np.minimum(np.maximum(np.floor((np.where(on_map, x, self.x0) - self.x0) / res),
                                   0), w - 1).astype(np.int64)
        iy = np.minimum(np.maximum(np.floor((np.where(on_map, y, self.y0) - self.y0) / res),
                                   0), h - 1).astype(np.int64)
        base = (iy + self.k) * self.padded.shape[1] + (ix + self.k)
        occ = self._flat[base[:, None] + self._flat_off[None, :]]  # (M, S)
        if not occ.any():
            return np.zeros(xy.shape[0], dtype=bool), edge
        # nearest point of each stencil cell's square [lo, lo + res] to the centre
        lo_x = self.x0 + (ix[:, None] + self.offsets[None, :, 0]) * res
        lo_y = self.y0 + (iy[:, None] + self.offsets[None, :, 1]) * res
        ddx = np.maximum(np.maximum(lo_x - x[:, None], x[:, None] - (lo_x + res)), 0.0)
        ddy = np.maximum(np.maximum(lo_y - y[:, None], y[:, None] - (lo_y + res)), 0.0)
        wall = (occ & (ddx * ddx + ddy * ddy < r * r)).any(axis=1) & on_map
        return wall, edge


_CMAP_CACHE: weakref.WeakKeyDictionary[GridMap, dict[float, CollisionMap]] = (
    weakref.WeakKeyDictionary())


def collision_map_for(grid: GridMap, radius_m: float) -> CollisionMap:
    """The :class:`CollisionMap` of ``grid`` and ``radius_m``, built once and
    cached (weakly, per grid object; a GridMap is immutable)."""
    per_grid = _CMAP_CACHE.setdefault(grid, {})
    key = float(radius_m)
    cmap = per_grid.get(key)
    if cmap is None:
        cmap = CollisionMap(grid, key)
        per_grid[key] = cmap
    return cmap


def _as_cmap(grid: GridMap | CollisionMap | None, radius_m: float) -> CollisionMap | None:
    if grid is None:
        return None
    if isinstance(grid, CollisionMap):
        if grid.radius_m != radius_m:
            raise SimParameterError(f"CollisionMap built for radius {grid.radius_m} m, "
                                    f"config radius is {radius_m} m")
        return grid
    if isinstance(grid, GridMap):
        return collision_map_for(grid, radius_m)
    raise SimParameterError(f"grid must be a GridMap, CollisionMap or None, got {type(grid)!r}")


def wrap_angle(angle_rad: ArrayLike) -> float | np.ndarray:
    """Wrap angle(s) in radians to the interval (-pi, pi].

    Parameters
    ----------
    angle_rad : float or array_like
        Angle(s) in radians.

    Returns
    -------
    float or ndarray
        Same shape; a float for a scalar input.
    """
    a = np.asarray(angle_rad, dtype=float)
    w = np.pi - np.mod(np.pi - a, _TWO_PI)
    w = np.where(w <= -np.pi, w + _TWO_PI, w)
    a = np.where((a > -np.pi) & (a <= np.pi), a, w)  # in range: returned unchanged
    return float(a) if a.ndim == 0 else a


def yaw_to_quaternion(yaw_rad: ArrayLike) -> np.ndarray:
    """Quaternion(s) ``[x, y, z, w]`` of a rotation by ``yaw_rad`` about z,
    shape ``(..., 4)``."""
    h = 0.5 * np.asarray(yaw_rad, dtype=float)
    z = np.zeros_like(h)
    return np.stack([z, z, np.sin(h), np.cos(h)], axis=-1)


def _agv_overlaps(xy: np.ndarray, radius_m: float, rows: np.ndarray | None = None) -> np.ndarray:
    """Bool matrix: centre distance ``< 2 radius`` between AGVs ``rows``
    (default all) and every AGV, shape (len(rows), N); self-pairs False."""
    if rows is None:
        rows = np.arange(xy.shape[0])
    dx = xy[rows, 0, None] - xy[None, :, 0]
    dy = xy[rows, 1, None] - xy[None, :, 1]
    ov = dx * dx + dy * dy < (2.0 * radius_m) ** 2
    ov[np.arange(rows.shape[0]), rows] = False
    return ov


#: Fleet size up to which AGV pairs come from a dense matrix, above from a KD-tree.
_SMALL_FLEET = 32


def _resolve_agv_contacts(old_xy: np.ndarray, new_xy: np.ndarray, at_old: np.ndarray,
                          moving: np.ndarray, radius_m: float, kind: list, other: list) -> None:
    """Revert AGVs in contact to a fixed point; fills ``kind``/``other`` in place.

    Each AGV sits at its old or its new centre. One KD-tree (a dense matrix
    for up to ``_SMALL_FLEET`` AGVs) over all 2N candidate centres gives every
    pair of centres closer than ``2 radius`` (pairs of the same AGV dropped);
    an iteration keeps the pairs whose two centres are both current. An AGV
    still at its new centre that is in such a pair moves back to its old
    centre and stops. Both AGVs of a contact stop: the partner is either also
    at its new centre (so also flagged) or already stopped or reverted. Old
    centres never overlap each other (the invariant), so the loop ends after
    at most N rounds.
    """
    n = old_xy.shape[0]
    pts = np.concatenate([new_xy, old_xy])  # point k < n: new centre of AGV k
    reach = 2.0 * radius_m
    if n <= _SMALL_FLEET:  # a dense matrix is cheaper than a tree for a few AGVs
        dx = pts[:, 0, None] - pts[None, :, 0]
        dy = pts[:, 1, None] - pts[None, :, 1]
        pa, pb = np.nonzero(np.triu(dx * dx + dy * dy < reach * reach, 1))
    else:
        pairs = cKDTree(pts).query_pairs(reach * (1.0 + 1e-9), output_type="ndarray")
        pa, pb = pairs[:, 0], pairs[:, 1]
    if pa.shape[0] == 0:
        return
    d = pts[pa] - pts[pb]
    keep = ((pa % n) != (pb % n)) & (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] < reach * reach)
    pa, pb = pa[keep], pb[keep]
    if pa.shape[0] == 0:
        return
    # both directions, sorted by (agv, partner) so the first partner is the lowest index
    pa, pb = np.concatenate([pa, pb]), np.concatenate([pb, pa])
    order = np.lexsort((pb % n, pa % n))
    pa, pb = pa[order], pb[order]
    ia, ib = pa % n, pb % n
    at_old = at_old.copy()
    while True:
        current = np.concatenate([~at_old, at_old])  # is point k where its AGV is now?
        act = current[pa] & current[pb] & ~at_old[ia] & moving[ia]
        if not act.any():
            return
        ai, aj = ia[act], ib[act]
        first = np.ones(ai.shape[0], dtype=bool)
        first[1:] = ai[1:] != ai[:-1]
        for i, j in zip(ai[first].tolist(), aj[first].tolist(), strict=True):
            kind[i], other[i] = "agv", j
        at_old[ai] = True


def make_state(poses: ArrayLike, *, t_s: float = 0.0, vel: ArrayLike | None = None,
               check: GridMap | CollisionMap | None = None,
               cfg: SimConfig | None = None) -> FleetState:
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
        AGV (the invariant :func:`step` keeps).

    Returns
    -------
    FleetState
        Nothing stopped, flags clear, ``n_steps = 0``.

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
    if check is not None:
        cfg = SimConfig() if cfg is None else cfg
        cmap = _as_cmap(check, cfg.radius_m)
        wall, edge = cmap.check(p[:, :2])
        for name, mask in (("touches a wall", wall), ("is not inside the map", edge)):
            if mask.any():
                i = int(np.flatnonzero(mask)[0])
                raise SimParameterError(f"AGV {i} at ({p[i, 0]:.3f}, {p[i, 1]:.3f}) {name} "
                                        f"(radius {cfg.radius_m} m)")
        ov = _agv_overlaps(p[:, :2], cfg.radius_m)
        if ov.any():
            i, j = (int(a) for a in np.argwhere(ov)[0])
            raise SimParameterError(f"AGVs {i} and {j} overlap: centre distance "
                                    f"{np.hypot(*(p[i, :2] - p[j, :2])):.3f} m < "
                                    f"2 * radius = {2 * cfg.radius_m} m")
    z = np.zeros(n, dtype=bool)
    return FleetState(float(t_s), _readonly(p), _readonly(v), _readonly(z.copy()),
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

    # 2. velocity box, then acceleration limits (columns [v, omega] together)
    lo = np.array([lim.min_v_mps, -lim.max_omega_radps])
    hi = np.array([lim.max_v_mps, lim.max_omega_radps])
    dmax = np.array([lim.max_accel_mps2, lim.max_alpha_radps2]) * dt
    tgt = np.minimum(np.maximum(target, lo), hi)
    vw = state.vel + np.minimum(np.maximum(tgt - state.vel, -dmax), dmax)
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
    cmap = _as_cmap(grid, cfg.radius_m)
    if cmap is not None and n:
        wall, edge = cmap.check(new_pose[:, :2])
        hit = moving & (wall | edge)
        for i in np.flatnonzero(hit):
            kind[i] = "wall" if wall[i] else "map_edge"
        newly |= hit
    revert = newly.copy()
    if n > 1:
        _resolve_agv_contacts(state.pose[:, :2], new_pose[:, :2], revert | state.stopped,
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
