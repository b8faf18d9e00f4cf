"""The safety layer under every AGV's command: a control-barrier-function
(CBF) filter that returns the command closest to the formation law's one
that keeps a minimum separation from everything the AGV's own scan sees and
from the neighbours it hears.

Only what one AGV can know enters: its scan (returns in its body frame), its
own odometry, and the odometry of the AGVs it already listens to.

The barrier (per obstacle point)
--------------------------------
The unicycle's centre ``c`` cannot move sideways, so the filter works on the
point ``p = c + l e(yaw)`` a distance ``l`` (``lookahead_m``) ahead of it,
whose velocity reaches every direction: ``p' = e v + l n omega`` with
``e = (cos yaw, sin yaw)``, ``n = (-sin yaw, cos yaw)`` (the same map as the
Robotarium's unicycle barrier certificates use). For an obstacle point ``o``
moving with velocity ``u_o`` (zero unless the point lies on a heard
neighbour's disc, which then moves with the neighbour's odometry):

* ``h = |p - o| - D`` with ``D = radius + margin + l``; ``h >= 0`` keeps
  the disc ``margin`` clear of ``o`` (``|c - o| >= |p - o| - l``);
* the barrier condition ``dh/dt >= -alpha(h)`` is linear in ``(v, omega)``::

      g . (e v + l n omega) >= -alpha(h) + g . u_o,   g = (p - o) / |p - o|

  with ``alpha(h) = min(gamma h, sqrt(2 a_b h))`` (``gamma_per_s``,
  ``decel_mps2``): an AGV closes on a point at most as fast as it can still
  stop before the margin braking at ``a_b`` (the square root, the braking
  distance ``v^2 / (2 a_b)``), and near the margin at most at ``gamma h``
  (a finite slope, so a discrete step never jumps the margin). ``alpha`` is
  a class-K function, so this is a control barrier function; braking along
  it never needs more than ``max(a_b, 2 a_b)`` where the branches meet
  (``h = 2 a_b / gamma^2``).

If every AGV keeps its own constraints against the points it sees as
static, two AGVs closing on each other each take their share: their
distance closes at most at ``2 alpha(h)``, which both braking at ``a_b``
can still stop (so the default ``a_b`` is half the acceleration limit;
the decentralised argument of Wang, Ames and Egerstedt, "Safety barrier
certificates for collisions-free multirobot systems", IEEE T-RO 2017). A
heard neighbour's velocity is used where it is known, so a follower is not
held back by a leader driving away from it.

The command
-----------
The filter solves the quadratic programme::

    minimise  (v - v_nom)^2 + l^2 (omega - omega_nom)^2      (|p' - p'_nom|^2)
    subject to  one barrier row per selected obstacle point,
                the velocity box and the change one step's acceleration allows.

With two unknowns the optimum is exact by enumeration
(:func:`solve_qp_2d`: the unconstrained point, the projection on each row,
the vertex of each pair of rows; the feasible one nearest the nominal);
the tests check it against quadprog. When no command satisfies every row
(something already inside the margin, or closing faster than the AGV can
brake) the rows are relaxed in order: the acceleration change first, then,
when the AGV is inside the margin already (``h < 0`` for some point), the
margin becomes the present worst gap (``D + min h``): the AGV may move, along
a wall or past a neighbour, but never closer to anything than it is, instead
of braking for good where it cannot move out (two AGVs pressed side by side
in a narrow aisle). Then the disc's centre, too, may not close on the
nearest point or on a heard neighbour it is inside the margin of
(:func:`centre_rows`: the look-ahead point's rows alone let the centre
drift nearer while the AGV turns). Only if that
fails too the command is the strongest brake. Last, a command that barely
moves forward (``TURN_ESCAPE_V_MPS``) while the rows cut the nominal turn
becomes a turn on the spot at the nominal yaw rate: the rows hold the
look-ahead point, which a turn swings sideways, so an AGV facing into a
corner could turn neither way, while a turn on the spot moves no part of
the disc.

Points are the scan's returns within ``range_m``, the nearest of each of
``sectors`` equal angular sectors round the AGV (a wall seen by 40 beams
gives a few rows, not 40), plus the nearest point of each heard neighbour's
disc (so neighbours count even where the scan is off or occluded).

Stalls
------
:class:`SafetyFilter` also watches for a stall: the nominal command asks to
move (``|v_nom| > stall_speed_mps``) but the barrier rows change it, for
``stall_s`` seconds of sim time without moving ``STALL_DISTANCE_M``. While
stalled and ``yield_s`` after, the filter itself gives way, to the right
first and to the left after each further ``yield_s`` of the stall
(the nominal command turned by ``yield_turn_rad`` before the QP),
so two AGVs that block each other head-on both turn right and pass; what
else resolves it is the caller's choice (the leader asks for a new path,
see msgs_doc/algorithms.md).

Several AGVs at once
--------------------
:func:`filter_many` filters the commands of several AGVs in one call (a
process hosting many formation nodes): the sector selection, the
neighbours' points and the barrier rows of all of them in one set of array
operations, each AGV's QP and stall watch on its own; every report is the
one its own :meth:`SafetyFilter.filter` call gives, bit for bit
(:meth:`SafetyFilter.filter` is :func:`filter_many` of one). Likewise
:func:`scan_points_many` for :func:`scan_points`.

Pure numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ParameterError, check_nonnegative
from agv_common.limits import AgvLimits

__all__ = ["Scan", "SafetyError", "SafetyFilter", "SafetyReport", "SafetySettings", "barrier_gap", "barrier_rate",
           "barrier_rows", "centre_rows", "filter_many", "scan_points", "scan_points_many", "select_points",
           "solve_qp_2d"]


#: :func:`centre_rows` holds the points this close (m) to the smallest gap.
CENTRE_BAND_M = 0.002

#: A stall is reported only while the AGV stays within this distance (m) of where it was ``stall_s`` ago.
STALL_DISTANCE_M = 0.2

#: Turn on the spot: a filtered command slower than this (m/s, forward) whose
#: turn the rows cut becomes a pure turn at the nominal yaw rate.
TURN_ESCAPE_V_MPS = 0.02


class SafetyError(ParameterError):
    """Safety-layer settings are invalid (a ``ValueError``)."""


@dataclass(frozen=True)
class SafetySettings:
    """Parameters of the safety layer.

    Parameters
    ----------
    enabled : bool, optional
        False: the nominal command passes unchanged (default True).
    radius_m : float, optional
        This AGV's disc radius (default 0.3 m).
    margin_m : float, optional
        Free gap kept between the disc and anything seen (default 0.1 m).
    gamma_per_s : float, optional
        Barrier slope near the margin: the AGV closes on a point at most at
        ``gamma * h`` (default 5.0 1/s; ``gamma * dt <= 1`` keeps a step
        from jumping the margin).
    decel_mps2 : float, optional
        Braking deceleration the barrier plans with: far from the margin the
        AGV closes at most at ``sqrt(2 decel h)`` (default 0.5 m/s^2, half
        the default acceleration limit: two AGVs closing share the braking).
    lookahead_m : float, optional
        Distance ``l`` of the filtered point ahead of the centre (default
        0.05 m; > 0). The keep-out distance includes it, so the filter is
        conservative by up to ``2 l`` for a point straight ahead.
    range_m : float, optional
        Scan returns farther than this from the centre are ignored (default
        2.0 m).
    sectors : int, optional
        Angular sectors round the AGV; the nearest return of each is kept
        (default 24, i.e. 15 degrees).
    neighbour_radius_m : float, optional
        Disc radius of the AGVs it hears (default 0.3 m).
    stall_s : float, optional
        Sim seconds of a blocked command before a stall is reported
        (default 3.0 s).
    stall_speed_mps : float, optional
        A command slower than this does not ask to move (default 0.02 m/s).
    yield_turn_rad : float, optional
        While stalled and ``yield_s`` after, the AGV gives way: its nominal
        command's controlled-point velocity turns this far before the filter,
        clockwise (to the right) for the first ``yield_s`` of the stall, then
        the other way for the next ``yield_s``, and so on (default 0.8 rad;
        0 = off). Two AGVs that block each other head-on both turn right and
        pass; one with a wall on its right tries its left next.
    yield_s : float, optional
        Sim seconds each side of the give-way holds during a stall, and the
        give-way after the stall (default 3.0 s).
    """

    enabled: bool = True
    radius_m: float = 0.3
    margin_m: float = 0.1
    gamma_per_s: float = 5.0
    decel_mps2: float = 0.5
    lookahead_m: float = 0.05
    range_m: float = 2.0
    sectors: int = 24
    neighbour_radius_m: float = 0.3
    stall_s: float = 3.0
    stall_speed_mps: float = 0.02
    yield_turn_rad: float = 0.8
    yield_s: float = 3.0

    def __post_init__(self) -> None:
        for name in ("radius_m", "gamma_per_s", "decel_mps2", "lookahead_m", "range_m", "neighbour_radius_m", "stall_s",
                     "stall_speed_mps"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name), positive=True,
                                                             error=SafetyError))
        for name in ("margin_m", "yield_turn_rad", "yield_s"):
            object.__setattr__(self, name, check_nonnegative(name, getattr(self, name), error=SafetyError))
        if self.yield_turn_rad > 0.5 * math.pi:
            raise SafetyError(f"yield_turn_rad must be at most pi/2 (a quarter turn), got {self.yield_turn_rad!r}")
        if int(self.sectors) != self.sectors or self.sectors < 1:
            raise SafetyError(f"sectors must be an integer >= 1, got {self.sectors!r}")
        object.__setattr__(self, "sectors", int(self.sectors))

    @property
    def keep_out_m(self) -> float:
        """``D``: the distance kept between the filtered point and an obstacle point."""
        return self.radius_m + self.margin_m + self.lookahead_m


@dataclass(frozen=True)
class SafetyReport:
    """What the filter did in one step.

    Attributes
    ----------
    cmd : ndarray (2,)
        The filtered ``[v_mps, omega_radps]``.
    nominal : ndarray (2,)
        The formation law's command.
    constraints : int
        Barrier rows considered.
    active : int
        Barrier rows holding with equality at the answer (the ones that
        changed it).
    slowdown : float
        ``1 - |v| / |v_nom|`` in [0, 1] (0: not slowed; 0 when ``v_nom`` is 0).
    min_gap_m : float
        Smallest distance from the disc to an obstacle point (inf: none).
    relaxed : str
        ``""``: every row held; ``"acceleration"``: the one-step acceleration
        box was dropped; ``"inside"``: inside the margin, the margin was the
        present worst gap (see the module docstring); ``"turn"``: nearly
        stopped with its turn cut by the rows, the AGV turns on the spot at
        the nominal yaw rate (a turn moves no part of the disc); ``"brake"``:
        no command satisfied the rows.
    stalled : bool
        A stall is reported (see the module docstring).
    stall_started : bool
        The stall began in this step.
    points : ndarray (K, 2)
        The obstacle points of the barrier rows (map frame).
    active_points : ndarray (A, 2)
        Those of the active rows.
    obstacle_points : ndarray (S, 2)
        The selected scan returns that lie on no heard neighbour's disc:
        what the AGV sees but does not know (a parked AGV, a pallet, a shelf).
    """

    cmd: np.ndarray
    nominal: np.ndarray
    constraints: int = 0
    active: int = 0
    slowdown: float = 0.0
    min_gap_m: float = math.inf
    relaxed: str = ""
    stalled: bool = False
    stall_started: bool = False
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    active_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    obstacle_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def modified(self) -> bool:
        """The filter changed the command."""
        (v, w), (v0, w0) = self.cmd.tolist(), self.nominal.tolist()
        return abs(v - v0) > 1e-9 or abs(w - w0) > 1e-9


class Scan(NamedTuple):
    """One planar scan in the scanner's frame (sensor_msgs/LaserScan's numbers).

    Attributes
    ----------
    ranges : ndarray (B,)
        Beam ``k`` at ``angle_min + k * angle_increment``; REP 117 infinities.
    angle_min, angle_increment : float
        Radians, counter-clockwise from the scanner's x axis (the AGV's yaw).
    range_min, range_max : float
        The sensor's valid interval (m).
    t : float
        Sim time of the scan.
    scan_time : float
        Sim seconds to the next scan (0: unknown).
    """

    ranges: np.ndarray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    t: float
    scan_time: float = 0.0


def scan_points(pose: ArrayLike, ranges: ArrayLike, angle_min: float, angle_increment: float,
                range_min: float = 0.0, range_max: float = math.inf) -> np.ndarray:
    """World-frame points (K, 2) of a scan's valid returns.

    Parameters
    ----------
    pose : array_like (3,)
        ``[x, y, yaw]`` of the scanner (the AGV's centre, facing its yaw).
    ranges : array_like (B,)
        Ranges in metres; returns outside ``[range_min, range_max]``, NaN and
        +inf (REP 117: no return) are dropped; -inf (a hit closer than
        ``range_min``) counts as a point at ``range_min``.
    angle_min, angle_increment : float
        Beam ``k`` points at ``yaw + angle_min + k * angle_increment``.
    range_min, range_max : float, optional
        The sensor's valid interval.
    """
    return scan_points_many([pose], [ranges], [angle_min], [angle_increment], [range_min], [range_max])[0]


def scan_points_many(pose: Sequence[ArrayLike], ranges: Sequence[ArrayLike], angle_min: Sequence[float],
                     angle_increment: Sequence[float], range_min: Sequence[float],
                     range_max: Sequence[float]) -> list[np.ndarray]:
    """:func:`scan_points` of several scans (one entry per scan in every
    argument) in one set of array operations; the same points, bit for bit."""
    n = len(pose)
    if n == 0:
        return []
    rs = [np.asarray(r, dtype=float).reshape(-1) for r in ranges]
    if n == 1:  # the one scan's numbers as they are (no index arrays)
        p = np.asarray(pose[0], dtype=float)
        x, y, yaw = p[0], p[1], p[2]
        r, owner, beam = rs[0], None, None
    else:
        p = np.array([np.asarray(q, dtype=float)[:3] for q in pose])
        x, y, yaw = p[:, 0], p[:, 1], p[:, 2]
        sizes = [q.size for q in rs]
        owner = np.repeat(np.arange(n), sizes)
        r = np.concatenate(rs)
        beam = np.arange(r.size) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    lo = _column(range_min, owner)
    r = np.where(r == -np.inf, lo, r)  # REP 117: -inf is a hit too close to measure
    k = np.flatnonzero(np.isfinite(r) & (r >= lo) & (r <= _column(range_max, owner)))
    who = None if owner is None else owner[k]
    # the angles of the kept beams only: yaw + angle_min + angle_increment * beam
    step = k if who is None else beam[k]
    ang = (_rows_of(yaw, who) + _column(angle_min, who)) + _column(angle_increment, who) * step
    r = r[k]
    pts = np.column_stack([_rows_of(x, who) + r * np.cos(ang), _rows_of(y, who) + r * np.sin(ang)])
    if who is None:
        return [pts]
    ends = np.cumsum(np.bincount(who, minlength=n)).tolist()
    return [pts[lo_:hi_] for lo_, hi_ in zip([0, *ends[:-1]], ends, strict=True)]


def _column(values: Sequence[float], owner: np.ndarray | None):
    """Per-scan ``values`` per row of scan ``owner``; None: the one scan's
    value as a float (the same number, no array)."""
    return float(values[0]) if owner is None else np.asarray(values, dtype=float)[owner]


def select_points(centre: ArrayLike, points: ArrayLike, range_m: float, sectors: int) -> np.ndarray:
    """The nearest of ``points`` (K, 2) within ``range_m`` of ``centre`` in each
    of ``sectors`` equal angular sectors; shape (<= sectors, 2)."""
    c = np.asarray(centre, dtype=float)[:2].reshape(1, 2)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    sel, _ = _select_many(c, pts, None, np.array([float(range_m)]), np.array([int(sectors)]))
    return sel


def _rows_of(values, owner: np.ndarray | None):
    """Per-AGV ``values`` (N, ...) per row of AGV ``owner``; ``owner`` None:
    one AGV, whose values broadcast (``values`` itself when it is a scalar:
    the same numbers without an index array)."""
    if owner is None:
        return values if np.ndim(values) == 0 else values[0]
    return values[owner]


def _select_many(centres: np.ndarray, pts: np.ndarray, owner: np.ndarray | None, range_m: np.ndarray,
                 sectors: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """:func:`select_points` for several AGVs at once: ``pts`` (P, 2) of AGV
    ``owner`` (P,) (non-decreasing; None: all of one AGV), ``centres`` (N, 2),
    ``range_m`` and ``sectors`` (N,) per AGV. Returns the selected points and
    their owners, each AGV's in :func:`select_points`' order (by sector, then
    distance)."""
    d = pts - _rows_of(centres, owner)
    dist = np.hypot(d[:, 0], d[:, 1])
    near = dist <= _rows_of(range_m, owner)
    if not near.all():  # (the scan's own returns come cut at range_m already)
        if not near.any():
            return np.zeros((0, 2)), None if owner is None else np.zeros(0, dtype=np.intp)
        pts, d, dist = pts[near], d[near], dist[near]
        owner = None if owner is None else owner[near]
    per = _rows_of(sectors, owner)
    sector = np.floor((np.arctan2(d[:, 1], d[:, 0]) + math.pi) / (2 * math.pi) * per).astype(int) % per
    if owner is None:
        return pts[_nearest_of_each(sector, dist)], None  # by sector, nearest first
    k = _nearest_of_each(owner * int(per.max(initial=1)) + sector, dist)  # by AGV, then sector
    return pts[k], owner[k]


#: Below this many points :func:`_nearest_of_each` uses one ``lexsort`` (cheaper on small arrays; the
#: crossover measured here with timeit on random keys, 2026-12-21: about 1,000 points)
_GROUPED_FROM = 1000


def _nearest_of_each(key: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Indices of the nearest point (``dist``) of each value of the integer
    ``key``, ordered by key; of equals the first: ``np.lexsort((dist,
    key))`` cut to each key's first. From :data:`_GROUPED_FROM` points an
    integer sort (stable) and each group's minimum give the same indices in
    a fraction of the time (a third at 8,000 points, 100 AGVs)."""
    if key.size < _GROUPED_FROM:
        order = np.lexsort((dist, key))
        first = np.ones(order.size, dtype=bool)
        first[1:] = key[order[1:]] != key[order[:-1]]
        return order[first]
    grp = np.argsort(key, kind="stable")
    k, d = key[grp], dist[grp]
    head = np.ones(grp.size, dtype=bool)
    head[1:] = k[1:] != k[:-1]
    gid = np.cumsum(head) - 1
    cand = np.flatnonzero(d == np.minimum.reduceat(d, np.flatnonzero(head))[gid])  # each group's nearest
    keep = np.ones(cand.size, dtype=bool)
    keep[1:] = gid[cand[1:]] != gid[cand[:-1]]  # of equals the first (the sort is stable)
    return grp[cand[keep]]


def barrier_rate(h: ArrayLike, settings: SafetySettings) -> np.ndarray:
    """``alpha(h) = min(gamma h, sqrt(2 a_b h))`` (``gamma h`` for ``h < 0``:
    inside the margin the AGV must move out at that rate)."""
    return _rate(np.asarray(h, dtype=float), settings.gamma_per_s, settings.decel_mps2)


def _rate(h: np.ndarray, gamma, decel) -> np.ndarray:
    """:func:`barrier_rate` with ``gamma`` and ``decel`` scalars or arrays like ``h``."""
    brake = np.sqrt(2.0 * decel * np.maximum(h, 0.0))
    return np.where(h > 0.0, np.minimum(gamma * h, brake), gamma * h)


def _ahead(pose: ArrayLike, points: ArrayLike, settings: SafetySettings
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The centre ``c`` (2,), the controlled point ``p = c + l e(yaw)`` (2,),
    ``e`` (2,) and the points (K, 2)."""
    x, y, yaw = (float(a) for a in np.asarray(pose, dtype=float)[:3])
    e = np.array([math.cos(yaw), math.sin(yaw)])
    c = np.array([x, y])
    return c, c + settings.lookahead_m * e, e, np.asarray(points, dtype=float).reshape(-1, 2)


def _row_terms(centre: np.ndarray, ahead: np.ndarray, pts: np.ndarray, point_vel: np.ndarray | None, keep,
               gamma, decel, radius) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit vectors ``g`` (K, 2) from the points ``pts`` to the controlled
    point, the barrier rows' ``b`` (K,) and the disc's gaps (K,)
    (:func:`barrier_rows`); ``centre``, ``ahead`` and the settings either one
    AGV's or one per point (:func:`filter_many`)."""
    d = ahead - pts
    dist = np.hypot(d[:, 0], d[:, 1])
    g = d / np.maximum(dist, 1e-9)[:, None]
    b = -_rate(dist - keep, gamma, decel)
    if point_vel is not None:
        b = b + np.sum(g * point_vel, axis=1)
    gap = np.hypot(pts[:, 0] - centre[..., 0], pts[:, 1] - centre[..., 1]) - radius
    return g, b, gap


def _row_matrix(g: np.ndarray, e: np.ndarray, look) -> np.ndarray:
    """The rows' ``A = [g . e, l (g . n)]`` (K, 2) of one AGV, ``n`` its
    heading ``e`` turned by +90 degrees."""
    return np.column_stack([g @ e, look * (g @ np.array([-e[1], e[0]]))])


def barrier_gap(pose: ArrayLike, points: ArrayLike, settings: SafetySettings) -> np.ndarray:
    """``h = |p - o| - keep_out_m`` of every obstacle point (module docstring;
    negative: inside the margin)."""
    _, ahead, _, pts = _ahead(pose, points, settings)
    d = ahead - pts
    return np.hypot(d[:, 0], d[:, 1]) - settings.keep_out_m


def barrier_rows(pose: ArrayLike, points: ArrayLike, point_vel: ArrayLike | None,
                 settings: SafetySettings, keep_out_m: float | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The barrier rows ``A [v, omega] >= b`` for obstacle points (see the
    module docstring); ``keep_out_m`` replaces ``settings.keep_out_m`` (the
    filter's fallback when the AGV is inside the margin already).

    Returns
    -------
    A : ndarray (K, 2)
    b : ndarray (K,)
    gap : ndarray (K,)
        Distance from the disc (centre minus radius) to each point.
    """
    c, ahead, e, pts = _ahead(pose, points, settings)
    pv = None if point_vel is None else np.asarray(point_vel, dtype=float).reshape(-1, 2)
    g, b, gap = _row_terms(c, ahead, pts, pv, settings.keep_out_m if keep_out_m is None else keep_out_m,
                           settings.gamma_per_s, settings.decel_mps2, settings.radius_m)
    return _row_matrix(g, e, settings.lookahead_m), b, gap


def centre_rows(pose: ArrayLike, points: ArrayLike, point_vel: ArrayLike, gap: ArrayLike,
                margin_m: float, own: ArrayLike | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``A [v, omega] >= b`` that keep the disc's centre from closing on
    the nearest obstacle while it is inside the margin: ``g . (e v - u_o) >=
    0`` with ``g = (c - o) / |c - o|`` (``omega`` does not move the centre)
    for the point of smallest ``gap`` (disc to point; within
    ``CENTRE_BAND_M``) and for every point flagged ``own`` (a heard
    neighbour's nearest surface point: an obstacle of its own), each only
    when its gap is below ``margin_m``. Only nearest points: along a wall the
    points ahead come nearer while the distance to the wall does not change.
    Used inside the margin, where the look-ahead rows alone let the centre
    drift nearer while the AGV turns."""
    pose = np.asarray(pose, dtype=float)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    gap = np.asarray(gap, dtype=float).reshape(-1)
    mine = np.zeros(gap.size, dtype=bool) if own is None else np.asarray(own, dtype=bool).reshape(-1)
    near = (gap < margin_m) & ((gap <= float(np.min(gap, initial=math.inf)) + CENTRE_BAND_M) | mine)
    d = pose[:2] - pts[near]
    g = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
    e = np.array([math.cos(pose[2]), math.sin(pose[2])])
    a = np.column_stack([g @ e, np.zeros(g.shape[0])])
    b = np.sum(g * np.asarray(point_vel, dtype=float).reshape(-1, 2)[near], axis=1)
    return a, b


def solve_qp_2d(u0: ArrayLike, weight: ArrayLike, a: ArrayLike, b: ArrayLike,
                tol: float = 1e-9) -> np.ndarray | None:
    """Exact minimiser of ``sum(weight * (u - u0)^2)`` subject to ``a u >= b``
    for two unknowns (None when the rows admit no ``u``).

    In the scaled variable ``z = sqrt(weight) (u - u0)`` the answer is the
    point of the feasible polygon nearest the origin: the origin itself, the
    foot of the perpendicular on one row's line, or the vertex of two rows;
    every candidate is tested against every row and the nearest feasible one
    wins (``tol`` absolute slack on each row).
    """
    u0 = np.asarray(u0, dtype=float)
    s = np.sqrt(np.asarray(weight, dtype=float))
    rows = np.asarray(a, dtype=float).reshape(-1, 2)
    c = np.asarray(b, dtype=float).reshape(-1) - rows @ u0  # a.(u0 + z/s) >= b  <=>  (a/s).z >= c
    a = rows / s  # rows in z
    if c.size == 0 or np.all(c <= tol):
        return u0.copy()
    norm2 = np.sum(a * a, axis=1)
    cands = [np.zeros((1, 2))]
    ok = norm2 > 1e-18
    cands.append((c[ok] / norm2[ok])[:, None] * a[ok])  # foot on each line a.z = c
    i, j = np.triu_indices(a.shape[0], 1)
    det = a[i, 0] * a[j, 1] - a[i, 1] * a[j, 0]
    good = np.abs(det) > 1e-12
    i, j, det = i[good], j[good], det[good]
    zx = (c[i] * a[j, 1] - c[j] * a[i, 1]) / det
    zy = (a[i, 0] * c[j] - a[j, 0] * c[i]) / det
    cands.append(np.column_stack([zx, zy]))
    z = np.concatenate(cands)
    feasible = np.all(z @ a.T >= c - tol, axis=1)
    if not feasible.any():
        return None
    z = z[feasible]
    best = z[np.argmin(np.sum(z * z, axis=1))]
    return u0 + best / s


def _box_rows(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``lo <= u <= hi`` as ``A u >= b``."""
    eye = np.eye(2)
    return np.vstack([eye, -eye]), np.concatenate([lo, -hi])


class _Rows(NamedTuple):
    """One AGV's obstacle points and barrier rows (:func:`filter_many`)."""

    points: np.ndarray  # (K, 2): the selected scan returns, then the heard neighbours' nearest points
    point_vel: np.ndarray  # (K, 2)
    own: np.ndarray  # (K,) bool: a heard neighbour's nearest point
    unknown: np.ndarray  # (S, 2): the selected returns on no heard neighbour's disc
    a: np.ndarray  # (K, 2)
    b: np.ndarray  # (K,)
    gap: np.ndarray  # (K,)


class SafetyFilter:
    """One AGV's safety layer: a stateless CBF filter plus a stall watch.

    Parameters
    ----------
    settings : SafetySettings
    limits : AgvLimits
        The AGV's velocity and acceleration limits.
    dt_s : float
        Control period (s): the acceleration box is one step's change.

    Attributes
    ----------
    last : SafetyReport or None
        The latest answer.
    modified_steps : int
        Answers in which the filter changed the command, since construction.
    stalls : int
        Stalls reported since construction (each counted once, when it began).
    """

    def __init__(self, settings: SafetySettings, limits: AgvLimits, dt_s: float) -> None:
        self.settings = settings
        self.limits = limits
        self.dt_s = float(dt_s)
        lim = limits
        self._vbox_lo = np.array([lim.min_v_mps, -lim.max_omega_radps])
        self._vbox_hi = np.array([lim.max_v_mps, lim.max_omega_radps])
        self._step = np.array([lim.max_accel_mps2, lim.max_alpha_radps2]) * self.dt_s
        self._weight = np.array([1.0, settings.lookahead_m ** 2])
        self._box_f = (tuple(self._vbox_lo.tolist()), tuple(self._vbox_hi.tolist()), tuple(self._step.tolist()))
        s = settings  # the numbers filter_many reads, one row per filter (see _gather)
        self._row = (s.radius_m, s.neighbour_radius_m, s.range_m, s.sectors, s.lookahead_m, s.keep_out_m,
                     s.gamma_per_s, s.decel_mps2)
        self.last: SafetyReport | None = None
        self.modified_steps = 0
        self.stalls = 0
        self.reset()

    def reset(self) -> None:
        """Forget the stall watch (a new path); the counters stay."""
        self._anchor: tuple[float, float] | None = None
        self._t_anchor = 0.0
        self._n = self._n_blocked = 0
        self._stalled = False
        self._yield_until = -math.inf
        self._yield_from = 0.0
        self._yield_side = -1.0  # -1: clockwise (to the right)

    def filter(self, nominal: ArrayLike, pose: ArrayLike, vel: ArrayLike, t: float,
               points: ArrayLike | None = None, neighbours: ArrayLike | None = None) -> SafetyReport:
        """The safe command nearest ``nominal``.

        Parameters
        ----------
        nominal : array_like (2,)
            The formation law's ``[v, omega]``.
        pose : array_like (3,)
            Own ``[x, y, yaw]`` (map frame).
        vel : array_like (2,)
            Own current ``[v, omega]``.
        t : float
            Sim time (for the stall watch).
        points : array_like (K, 2), optional
            Scan returns in the map frame (:func:`scan_points`).
        neighbours : array_like (M, 5), optional
            Heard AGVs' ``[x, y, yaw, v, omega]`` (rows with NaN are skipped).

        Returns
        -------
        SafetyReport
        """
        return filter_many([self], [nominal], [pose], [vel], [t], [points], [neighbours])[0]

    def _decide(self, u0: np.ndarray, pose: np.ndarray, vel: np.ndarray, t: float, rows: _Rows) -> SafetyReport:
        """The command and the report from this AGV's gathered points and barrier rows."""
        s = self.settings
        c = pose[:2]
        pts, pvel, own, unknown, a, b, gap = rows
        # the boxes in Python floats (min/max of floats: the values np.clip gives, at
        # a fraction of the cost for two numbers)
        (vlo, wlo), (vhi, whi), (dv, dw) = self._box_f
        v1, w1 = float(vel[0]), float(vel[1])
        hv, hw = min(vhi, v1 + dv), min(whi, w1 + dw)
        lv, lw = min(max(vlo, v1 - dv), hv), min(max(wlo, w1 - dw), hw)  # outside the box: its edge
        lo, hi = np.array([lv, lw]), np.array([hv, hw])
        g0, g1 = self._give_way(u0, t)
        nv, nw = min(max(g0, vlo), vhi), min(max(g1, wlo), whi)
        u_nom = np.array([nv, nw])
        asked = np.array([min(max(nv, lv), hv), min(max(nw, lw), hw)])  # u_nom within one step's change
        u, relaxed = self._solve(u_nom, self._weight, a, b, lo, hi, self._vbox_lo, self._vbox_hi, asked)
        if relaxed == "brake":
            # inside the margin already: the margin becomes the present worst gap, so
            # the AGV may move (along a wall, past a neighbour) but never closer
            inside = float(np.min(barrier_gap(pose, pts, s)))
            if inside < 0.0:
                a2, b2, _ = barrier_rows(pose, pts, pvel, s, keep_out_m=s.keep_out_m + inside)
                # and the disc itself closes on no point it is inside the margin of: the
                # rows above hold the look-ahead point, and while the AGV turns that point
                # keeps its distance as the centre drifts nearer (a wall collision seen in
                # the random suite, #74). The centre moves along its yaw only: d|c - o|/dt
                # = (c - o) / |c - o| . e v.
                ac, bc = centre_rows(pose, pts, pvel, gap, s.margin_m, own)
                a2, b2 = np.vstack([a2, ac]), np.concatenate([b2, bc])
                u2, r2 = self._solve(u_nom, self._weight, a2, b2, lo, hi, self._vbox_lo, self._vbox_hi, asked)
                if r2 != "brake":
                    u, relaxed = u2, "inside"
        turn = float(asked[1])  # the nominal turn within one step's change
        if 0.0 <= u[0] < TURN_ESCAPE_V_MPS and abs(turn - u[1]) > 1e-3 and pts.size:
            # the rows hold the look-ahead point, which swings sideways as the AGV
            # turns; facing into a corner, every turn brings it nearer one face and
            # the AGV stands for good (suite scenario 175: a follower wedged at a
            # shelf's corner knotted a column). A turn on the spot moves no part
            # of the disc, so it is safe whatever the rows say.
            u, relaxed = np.array([0.0, turn]), "turn"
        on = np.abs(a @ u - b) <= 1e-6 if a.size else np.zeros(0, dtype=bool)
        uv, v0 = float(u[0]), float(u0[0])
        slowdown = 0.0 if abs(v0) < 1e-9 else min(max(1.0 - abs(uv) / abs(v0), 0.0), 1.0)
        stalled = self._watch(u0, u, asked, c, t)
        started = stalled and not self._stalled
        self._stalled = stalled
        if started:
            self._yield_from = t
        if stalled and s.yield_turn_rad > 0.0:
            self._yield_until = t + s.yield_s  # while stalled, and yield_s after
            # right first; still stalled after yield_s (a wall on the right): the other way, and so on
            self._yield_side = -1.0 if int((t - self._yield_from) // s.yield_s) % 2 == 0 else 1.0
        self.stalls += started
        self.last = SafetyReport(u, u0.copy(), int(a.shape[0]), int(on.sum()), slowdown,
                                 float(gap.min()) if gap.size else math.inf, relaxed, stalled, started, pts,
                                 pts[on], unknown)
        self.modified_steps += self.last.modified
        return self.last

    def _give_way(self, u0: np.ndarray, t: float) -> tuple[float, float]:
        """The nominal command ``(v, omega)`` in floats, turned while a stall's
        give-way holds: the controlled point's body velocity ``(v, l omega)``
        rotated by ``yield_turn_rad``, clockwise or (every other ``yield_s``)
        counter-clockwise."""
        v, w = float(u0[0]), float(u0[1])
        if t >= self._yield_until:
            return v, w
        s = self.settings
        c, sn = math.cos(s.yield_turn_rad), -self._yield_side * math.sin(s.yield_turn_rad)
        lat = s.lookahead_m * w
        return c * v + sn * lat, (c * lat - sn * v) / s.lookahead_m

    @staticmethod
    def _solve(u_nom, weight, a, b, lo, hi, vbox_lo, vbox_hi, u_box=None) -> tuple[np.ndarray, str]:
        """The QP with the acceleration box, else without it, else the strongest brake.

        The weights are separable, so over the box alone the optimum is the
        nominal clipped to it (``u_box``, computed when not given); when that
        point keeps every barrier row it is the optimum of the whole QP (the
        common case: nothing near), and the enumeration is skipped."""
        u_box = np.clip(u_nom, lo, hi) if u_box is None else u_box
        if a.size == 0 or bool((a @ u_box >= b - 1e-9).all()):
            (x, y), (xlo, ylo), (xhi, yhi) = u_box.tolist(), vbox_lo.tolist(), vbox_hi.tolist()
            return np.array([_clip(x, xlo, xhi), _clip(y, ylo, yhi)]), ""
        ba, bb = _box_rows(lo, hi)
        u = solve_qp_2d(u_nom, weight, np.vstack([a, ba]), np.concatenate([b, bb]))
        if u is not None:
            return np.clip(u, vbox_lo, vbox_hi), ""
        ba, bb = _box_rows(vbox_lo, vbox_hi)
        u = solve_qp_2d(u_nom, weight, np.vstack([a, ba]), np.concatenate([b, bb]))
        if u is not None:
            return np.clip(u, vbox_lo, vbox_hi), "acceleration"
        return np.array([np.clip(0.0, lo[0], hi[0]), np.clip(0.0, lo[1], hi[1])]), "brake"

    def _watch(self, u0: np.ndarray, u: np.ndarray, asked: np.ndarray, xy: np.ndarray, t: float) -> bool:
        """A stall: in the last ``stall_s`` the AGV moved less than
        ``STALL_DISTANCE_M`` while the layer changed a command that asked to
        move in at least half of the steps (it holds until the AGV moves).

        "Changed" compares ``u`` with ``asked``, the command the barrier rows
        were given (the give-way's turn included, within one step's change):
        the give-way itself is not a block. Counted as one, it kept a stall
        going by itself: an AGV beside a wall with a free way ahead swung
        from side to side for good (suite scenario 47, ``turn_slowdown`` 4).
        """
        s = self.settings
        blocked = abs(u0[0]) > s.stall_speed_mps and (abs(float(u[0]) - float(asked[0])) > 1e-6
                                                        or abs(float(u[1]) - float(asked[1])) > 1e-6)
        x, y = float(xy[0]), float(xy[1])
        if self._anchor is None or math.hypot(x - self._anchor[0], y - self._anchor[1]) > STALL_DISTANCE_M:
            self._anchor, self._t_anchor, self._n, self._n_blocked = (x, y), t, 0, 0
        self._n += 1
        self._n_blocked += blocked
        return t - self._t_anchor >= s.stall_s and 2 * self._n_blocked >= self._n


def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float, the same value to the bit (NaN stays NaN; a
    tie or a signed zero gives what numpy gives), at a fraction of its cost."""
    if x != x:
        return x
    x = x if x > lo else lo
    return x if x < hi else hi


def filter_many(filters: Sequence[SafetyFilter], nominal: Sequence[ArrayLike], pose: Sequence[ArrayLike],
                vel: Sequence[ArrayLike], t: Sequence[float], points: Sequence[ArrayLike | None],
                neighbours: Sequence[ArrayLike | None]) -> list[SafetyReport]:
    """:meth:`SafetyFilter.filter` of several AGVs at once (one entry per filter
    in every argument), with the same reports, bit for bit, as one call each:
    the per-point work (the sector selection, the neighbours' points, the
    barrier rows) is done for all AGVs in one set of array operations, the
    rest (the boxes, the QP when a row binds, the stall watch) per AGV.

    A host of many formation nodes answers them together through this
    (:func:`formation_control.controller.answer_many`): at 100 AGVs the
    per-AGV calls were about 0.3 ms each, mostly numpy's per-call cost.
    """
    n = len(filters)
    if not all(len(x) == n for x in (nominal, pose, vel, t, points, neighbours)):
        raise ValueError("filter_many: every argument needs one entry per filter")
    out: list[SafetyReport | None] = [None] * n
    u0 = [np.asarray(x, dtype=float).reshape(2) for x in nominal]
    live = []
    for i, f in enumerate(filters):
        if f.settings.enabled:
            live.append(i)
        else:
            out[i] = f.last = SafetyReport(u0[i].copy(), u0[i].copy())
    if live:
        poses = [np.asarray(pose[i], dtype=float) for i in live]
        rows = _gather(np.array([filters[i]._row for i in live]), np.array([p[:3] for p in poses]),
                       [points[i] for i in live], [neighbours[i] for i in live])
        for k, i in enumerate(live):
            out[i] = filters[i]._decide(u0[i], poses[k], np.asarray(vel[i], dtype=float).reshape(2), t[i], rows[k])
    return out


def _gather(settings: np.ndarray, pose: np.ndarray, points: Sequence[ArrayLike | None],
            neighbours: Sequence[ArrayLike | None]) -> list[_Rows]:
    """Every AGV's obstacle points and barrier rows (:class:`_Rows`), computed
    for all AGVs together; ``settings`` (N, 8): each filter's ``_row``
    (radius, neighbour radius, range, sectors, look-ahead, keep-out, gamma,
    braking deceleration), ``pose`` (N, 3). Each value is the one the
    single-AGV functions give (:func:`select_points`, :func:`barrier_rows`):
    the same element-wise operations in the same order, the two products with
    the heading vectors taken per AGV (a matrix product's rounding depends on
    its operands' shapes)."""
    n = len(settings)
    one = n == 1  # no index arrays: the one AGV's values broadcast
    c = pose[:, :2]
    radius, nb_r, reach, sectors, look, keep, gamma, decel = settings.T
    # the scan returns: the nearest of each sector
    raw = [np.zeros((0, 2)) if p is None else np.asarray(p, dtype=float).reshape(-1, 2) for p in points]
    owner = None if one else np.repeat(np.arange(n), [r.shape[0] for r in raw])
    sel, sel_owner = _select_many(c, raw[0] if one else np.concatenate(raw), owner, reach, sectors.astype(np.intp))
    # the heard neighbours (rows with NaN skipped)
    nbs = [np.zeros((0, 5)) if x is None else np.asarray(x, dtype=float).reshape(-1, 5) for x in neighbours]
    nb = nbs[0] if one else np.concatenate(nbs)
    nb_owner = None if one else np.repeat(np.arange(n), [x.shape[0] for x in nbs])
    finite = np.isfinite(nb).all(axis=1)
    if not finite.all():
        nb = nb[finite]
        nb_owner = None if one else nb_owner[finite]
    counts = np.array([nb.shape[0]]) if one else np.bincount(nb_owner, minlength=n)
    uj = np.column_stack([nb[:, 3] * np.cos(nb[:, 2]), nb[:, 3] * np.sin(nb[:, 2])])
    sel_vel = np.zeros_like(sel)
    heard = np.zeros(sel.shape[0], dtype=bool)
    if counts.max(initial=0) and sel.size:  # scan points on a heard neighbour's disc move with it
        if one:
            rel = sel[:, None, :] - nb[None, :, :2]
            dd = np.hypot(rel[..., 0], rel[..., 1])
            heard = dd.min(axis=1) <= nb_r[0] + 0.1
            if heard.any():
                sel_vel[heard] = uj[dd[heard].argmin(axis=1)]
        else:  # every (selected point, neighbour of its AGV) pair
            per = counts[sel_owner]
            pair_sel = np.repeat(np.arange(sel.shape[0]), per)
            first_nb = (np.cumsum(counts) - counts)[sel_owner]
            pair_nb = np.repeat(first_nb, per) + np.arange(pair_sel.size) - np.repeat(np.cumsum(per) - per, per)
            rel = sel[pair_sel] - nb[pair_nb, :2]
            dd = np.hypot(rel[:, 0], rel[:, 1])
            best = _nearest_of_each(pair_sel, dd)  # each point's nearest neighbour (the first of equals, as argmin)
            nearest = np.full(sel.shape[0], np.inf)
            nearest[pair_sel[best]] = dd[best]
            heard = nearest <= (nb_r + 0.1)[sel_owner]
            if heard.any():
                which = np.zeros(sel.shape[0], dtype=np.intp)
                which[pair_sel[best]] = pair_nb[best]
                sel_vel[heard] = uj[which[heard]]
    # each heard neighbour's nearest surface point within range: an obstacle of its own
    d = _rows_of(c, nb_owner) - nb[:, :2]
    dist = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
    near = dist - _rows_of(nb_r, nb_owner) <= _rows_of(reach, nb_owner)
    r_near = nb_r[0] if one else nb_r[nb_owner[near], None]
    surf = nb[near, :2] + r_near * d[near] / dist[near, None]
    # every AGV's points together: its selected returns, then its neighbours' points
    q = np.concatenate([sel, surf])
    q_vel = np.concatenate([sel_vel, uj[near]])
    q_own = np.concatenate([np.zeros(sel.shape[0], dtype=bool), np.ones(surf.shape[0], dtype=bool)])
    q_owner = None
    if not one:
        q_owner = np.concatenate([sel_owner, nb_owner[near]])
        order = np.argsort(q_owner, kind="stable")
        q, q_vel, q_own, q_owner = q[order], q_vel[order], q_own[order], q_owner[order]
    # the barrier rows (barrier_rows)
    e = np.array([[math.cos(y), math.sin(y)] for y in pose[:, 2].tolist()])
    g, b, gap = _row_terms(_rows_of(c, q_owner), _rows_of(c + look[:, None] * e, q_owner), q, q_vel,
                           _rows_of(keep, q_owner), _rows_of(gamma, q_owner), _rows_of(decel, q_owner),
                           _rows_of(radius, q_owner))
    unknown = sel[~heard] if heard.any() else sel
    if one:
        return [_Rows(q, q_vel, q_own, unknown, _row_matrix(g, e[0], look[0]), b, gap)]
    # each AGV's slices; the matrix products per AGV (their rounding depends on the operands' shapes)
    ends = np.cumsum(np.bincount(q_owner, minlength=n)).tolist()
    u_ends = np.cumsum(np.bincount(sel_owner[~heard], minlength=n)).tolist()
    return [_Rows(q[lo:hi], q_vel[lo:hi], q_own[lo:hi], unknown[ulo:uhi], _row_matrix(g[lo:hi], e[i], look[i]),
                  b[lo:hi], gap[lo:hi])
            for i, (lo, hi, ulo, uhi) in enumerate(zip([0, *ends[:-1]], ends, [0, *u_ends[:-1]], u_ends,
                                                       strict=True))]
