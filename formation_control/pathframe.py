"""The formation laid along the leader's path: where every slot is, for a
leader at arc length ``s_L``, and how the shape adapts to the aisle.

Why a path frame
----------------
The paper rotates the slots with the leader's yaw (``r_ij = R(theta_f)(p_j -
p_i)``, Eq. 27): in a 90 degree corner a slot 2 m behind the leader swings
across the corner, into the shelf on the inside, and slots on the two sides
sweep through each other's places. Here a slot ``(x, y)`` means: ``x``
metres of path behind (``x < 0``) or ahead of the leader, ``y`` metres to
the left of the path there::

    D_k(s_L) = P(s_L + x_k) + y_k N(s_L + x_k)

with ``P(s)`` the reference curve (the polyline averaged over
``+-heading_window_m``, so a corner is rounded; less where the aisle is
narrow, see :meth:`PathFrame._window_samples`), ``s`` the arc length along
that curve itself (slots 1 m apart stay 1 m apart in a corner), and ``N``
its left normal. A slot whose ``s_L + x_k`` is still behind the
path's start runs on the straight line from the follower's start slot (the
user's formation round the leader's start pose) to where it joins the path,
as the leader covers the first ``|x_k|`` metres; it is not sent along the
path's extension behind the start, where a wall may be. On a straight leg this is the paper's formation
exactly; in a corner every AGV follows the path's own curve. Beyond the
path's ends the path is extended straight along its first and last
headings, so the slots of a formation at the start or at the goal exist.

The shape along the path
------------------------
``sigma`` (:mod:`formation_control.shape`) says how far the formation is
contracted. The **clearance** ``c(s)`` of each path point (distance to the
nearest shelf, :func:`agv_common.clearance.clearance`) bounds the lateral
factor a slot there may have, ``lat * y_max + radius + margin <= c(s)``, and
the path's curvature bounds ``sigma`` too: bent round a circle of that
curvature, every two slots must stay ``2 r + margin / 2`` apart (on the
inside of a turn the gap of slots one behind the other shrinks by ``1 -
kappa y``) and no slot may lie inside ``curvature_factor / kappa`` of the
circle's centre (its own curve would fold back). Each bound gives an allowed
``sigma_a(s)``; the schedule is::

    tau(sigma(s_L)) = min over s of [ tau(sigma_a(s)) + dist(s, [s_L + x_min, s_L + x_max]) ]

with ``tau(sigma)`` the metres of the leader's travel the shape takes to
change from the column to ``sigma``: ``sigma`` changes by ``2 / ramp_m`` per
metre while the slots contract or close, and while they re-order slowly
enough that no slot moves back along the path at more than
``REORDER_RATE`` (half) the leader's speed (the stretch behind the path's
start does not count: the followers start where the fleet file put them).
The whole stretch of path the formation covers must allow ``sigma``, and
the shape changes at most at those rates, before a narrow stretch and after
it (:attr:`PathFrame.ramp_m` is the whole way from full to column).
``sigma`` is a function of ``s_L`` alone, computed from the path and the
map, so every node that has the same path and map computes the same slots.

Slots moved by the leader's offset
----------------------------------
The consensus law moves every slot by the leader's offset from its own slot
(Eq. 27: ``e_i -> e_leader``), so a leader that stopped off the aisle's
centre line (at a goal near a shelf) would push the whole column behind it
into the shelf, where the safety layer holds the followers short of their
slots for good. Beyond the paper, :meth:`PathFrame.shifted` moves a slot only
as far along that offset as keeps ``radius + margin / 2`` from every shelf
(a slot that is closer already moves the whole way). The offset is carried
in the path's own axes (:meth:`PathFrame.carry`): a leader ``a`` metres
ahead of its slot and ``l`` to its left puts every slot ``a`` ahead and
``l`` left of its own place on the path. On a straight leg that is Eq. 27's
shift; in a bend the same world vector would have a component along the
path at the other slots, and a follower that does not hear the leader
(it reads the leader's progress from its neighbours' places on the path)
would take it for progress: in a chain of five round the last bend the
error added up to 0.30 m at the tail. The followers' law, the leader's
formation feedback and the arrival test use the same rule.

Turning to the goal's yaw
-------------------------
At the goal the leader turns in place to the goal's yaw. When the goal gives
a yaw of its own, the slots turn with it, rigidly round the leader's slot
(:meth:`PathFrame.end_slots`), by as much as the leader has turned so far
(:meth:`PathFrame.end_angle`): a line abreast that came up an aisle to a
goal facing across it ends across the goal's yaw, not the aisle's. Before
the path is used the slots' sweep round the goal is checked against the
map (every slot's arc clear by ``radius + margin``); where it is not clear,
only the leader turns and the slots stay as the last leg left them
(:attr:`PathFrame.end_turn_blocked`).

Every error raises :class:`agv_common.errors.ParameterError`.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ParameterError
from formation_control.consensus import LeaderGains
from formation_control.shape import SIGMA_COLUMN_X, SIGMA_FULL, SIGMA_ORDERED, FormationShape

__all__ = ["PathFrame", "shared_frame"]

ClearanceFn = Callable[[np.ndarray], np.ndarray]

#: Averaged over +-w of arc length, a right-angle corner is cut by
#: ``sqrt(2) / 4 * w`` toward its inside (rounded up).
CORNER_CUT = 0.36

#: The least half-width of the rounding: a right angle averaged over +-0.5 m
#: bends at a radius of about 0.6 m, where two column places 1 m apart
#: along the curve are still 0.88 m apart.
MIN_ROUND_M = 0.5

#: While the slots re-order, none moves back along the path faster than this
#: fraction of the leader's advance: every slot's place on the path,
#: ``s_L + x_k(sigma(s_L))``, then grows with ``s_L`` (a follower never backs
#: up the path, and one that does not hear the leader can read ``s_L`` back
#: from a neighbour's place without ambiguity).
REORDER_RATE = 0.5

#: :meth:`PathFrame.shifted` tries this many fractions of the offset (0 to 1).
SHIFT_SAMPLES = 11

#: A follower not yet on the path moves to where it joins it over this much of
#: the leader's travel before its turn (one after the other, not all at once).
JOIN_M = 1.0
#: half-step (m of the leader's travel) of the central difference in :meth:`PathFrame.desired_rate`
RATE_STEP_M = 0.05

#: A last pose's yaw this close to the path's last segment heading is that
#: heading: the goal gave no yaw of its own (the planner's default,
#: :func:`agv_ros.conversions.array_to_path`), and the formation does not turn.
OWN_YAW_RAD = 1e-6
#: The formation turns round the leader at the goal only for a goal yaw more
#: than this from the path's heading there.
END_TURN_MIN_RAD = 0.05
#: ... and only once the leader has turned more than this toward it (a leader
#: that corrects its heading on the last metre does not swing the slots).
END_TURN_START_RAD = 0.05
#: The slots' sweep round the goal is checked for clearance every this many radians.
END_SWEEP_STEP_RAD = 0.05


_SHARED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def shared_frame(path: ArrayLike, shape: FormationShape, clearance: ClearanceFn | None = None, *,
                 start_heading: float | None = None, end_yaw: float | None = None,
                 end_within_m: float | None = None) -> PathFrame:
    """``PathFrame(path, shape, clearance, start_heading=..., end_yaw=...,
    end_within_m=...)``, built once per process for the same path, shape
    (:attr:`FormationShape.key`), clearance function (the same object),
    start heading and end, and shared while someone holds it (a frame is not
    changed after it is built).

    A process that hosts many formation nodes of one formation (``agv-fleet
    up``'s host processes) otherwise builds the same frame once per node
    (about 70 ms each for a 1 km path: 7 s for 100 nodes)."""
    pts = np.ascontiguousarray(path, dtype=float)
    key = (pts.shape, pts.tobytes(), shape.key, clearance, None if start_heading is None else float(start_heading),
           None if end_yaw is None else float(end_yaw), None if end_within_m is None else float(end_within_m))
    frame = _SHARED.get(key)
    if frame is None:
        frame = PathFrame(pts, shape, clearance, start_heading=start_heading, end_yaw=end_yaw,
                          end_within_m=end_within_m)
        _SHARED[key] = frame
    return frame


def _dedupe(path: ArrayLike) -> np.ndarray:
    pts = np.asarray(path, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] == 0 or not np.all(np.isfinite(pts)):
        raise ParameterError(f"path must be a finite, non-empty (K, 2) array, got shape {pts.shape}")
    keep = np.ones(pts.shape[0], dtype=bool)
    keep[1:] = np.any(np.diff(pts, axis=0) != 0.0, axis=1)
    return pts[keep]


class PathFrame:
    """Slots along one path (see the module docstring).

    Parameters
    ----------
    path : array_like, shape (K, 2)
        The leader's path (repeated points are dropped).
    shape : FormationShape
    clearance : callable, optional
        ``points (M, 2) -> (M,)`` distance to the nearest obstacle in metres;
        None: no obstacle (the formation never contracts for width). One
        with a method ``at_least(points, d)`` (``clearance(points) >= d``,
        e.g. :class:`agv_common.clearance.MapClearance`) answers the
        slots' clearance tests through it.
    heading : float, optional
        Heading of a one-point path (default 0).
    start_heading : float, optional
        The leader's yaw when the path was planned (the first pose's
        orientation). Up to ``max_start_kink_rad`` away from the path's first
        heading, the path behind its start goes on along this yaw, so the
        followers that stand in their slots around the leader's start pose
        are on the frame and fall in behind it (the corner at the start
        contracts the formation like any other); beyond it
        (:attr:`rigid_start`) the formation turns rigidly round the leader
        first (:class:`formation_control.controller.FormationController`).
    max_start_kink_rad : float, optional
        See ``start_heading`` (default pi / 2).
    end_yaw : float, optional
        The yaw the leader turns to at the goal (the path's last pose's). A
        yaw of the goal's own (not the last segment's heading: see
        :data:`OWN_YAW_RAD`) more than :data:`END_TURN_MIN_RAD` from the
        path's heading at the goal makes the formation turn round the leader
        with it there (:attr:`end_turn_rad`, :meth:`end_angle`,
        :meth:`end_slots`), when the slots' sweep is clear of the map's
        obstacles by ``radius + margin``; else only the leader turns
        (:attr:`end_turn_blocked`).
    end_within_m : float, optional
        The leader's turn at the goal counts within this arc length of the
        goal (its ``xy_goal_tolerance``; default that of
        :class:`formation_control.consensus.LeaderGains`).
    heading_window_m : float, optional
        Half-length of the chord that gives the path's heading (default:
        ``max(1, y_max)``, so a corner is rounded over about the formation's
        width).
    curvature_factor : float, optional
        A lateral offset at most this fraction of the radius of curvature
        (default 0.8).
    """

    def __init__(self, path: ArrayLike, shape: FormationShape, clearance: ClearanceFn | None = None, *,
                 heading: float = 0.0, start_heading: float | None = None, heading_window_m: float | None = None,
                 curvature_factor: float = 0.8, max_start_kink_rad: float = 0.5 * math.pi,
                 end_yaw: float | None = None, end_within_m: float | None = None) -> None:
        self.shape = shape
        pts = _dedupe(path)
        self.points = pts
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        self._cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        self.length_m = self.polyline_length_m = float(self._cum[-1])
        if pts.shape[0] > 1:
            self._u0 = seg[0] / seg_len[0]
            self._u1 = seg[-1] / seg_len[-1]
        else:
            self._u0 = self._u1 = np.array([math.cos(heading), math.sin(heading)])
        first = math.atan2(self._u0[1], self._u0[0])
        #: turn between the leader's start yaw and the path's first heading
        self.start_kink_rad = 0.0 if start_heading is None else abs(math.remainder(first - start_heading, 2 * math.pi))
        #: the followers turn rigidly round the leader at the start (a turn above max_start_kink_rad)
        self.rigid_start = self.start_kink_rad > max_start_kink_rad
        if start_heading is not None and not self.rigid_start:
            # behind the start the path goes on along the leader's start yaw: the
            # followers stand where the user put them and fall in behind the leader
            self._u0 = np.array([math.cos(start_heading), math.sin(start_heading)])
        self._seg, self._seg_len = seg, seg_len
        h = float(heading_window_m) if heading_window_m is not None else max(1.0, shape.y_max)
        if not (math.isfinite(h) and h > 0.0):
            raise ParameterError(f"heading_window_m must be finite and > 0, got {heading_window_m!r}")
        self.heading_window_m = h
        # samples over the path and its straight extensions
        self.ds = float(np.clip(self.length_m / 2000.0, 0.05, 0.5))
        back = max(0.0, -shape.x_min) + h + 1.0
        front = max(0.0, shape.x_max) + h + 1.0
        s = np.arange(-back, self.length_m + front + 0.5 * self.ds, self.ds)
        self.s = s
        # the reference curve: the polyline averaged over +-h of arc length (a
        # corner is rounded, so the projection of an AGV cutting it moves on
        # continuously instead of jumping from one leg to the next)
        k = max(1, int(round(h / self.ds)))
        raw = self.point(np.arange(-back - k * self.ds, self.length_m + front + (k + 0.5) * self.ds, self.ds))
        raw = raw[: s.size + 2 * k]
        half = self._window_samples(s, raw[k:k + s.size], k, shape, clearance)
        c = np.vstack([np.zeros((1, 2)), np.cumsum(raw, axis=0)])
        mid = np.arange(s.size) + k  # index of sample s[i] in raw
        xy = (c[mid + half + 1] - c[mid - half]) / (2 * half + 1)[:, None]
        # arc length along the rounded curve itself (a rounded corner is shorter
        # than the polyline's): slots 1 m apart along it stay 1 m apart in a
        # corner instead of bunching up where the curve cuts it
        step = np.hypot(*np.diff(xy, axis=0).T)
        arc = np.concatenate([[0.0], np.cumsum(np.maximum(step, 1e-9))])
        arc -= np.interp(0.0, s, arc)
        end = float(np.interp(self.length_m, s, arc))
        s = np.arange(arc[0], arc[-1], self.ds)
        self.s = s
        self.xy = np.column_stack([np.interp(s, arc, xy[:, 0]), np.interp(s, arc, xy[:, 1])])
        self.length_m = end  # the rounded curve's, to the goal (polyline_length_m: the path's)
        d = np.gradient(self.xy, axis=0)
        self.theta = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        self._clearance_fn = clearance
        self.clearance = (np.full(s.size, np.inf) if clearance is None
                          else np.asarray(clearance(self.xy), dtype=float).reshape(s.size))
        self.curvature = np.gradient(self.theta, self.ds)  # signed, 1/m (left turns > 0)
        st = shape.settings
        if shape.y_max > 0.0:
            self.lateral_allowed = (self.clearance - st.radius_m - st.margin_m) / shape.y_max
        else:
            self.lateral_allowed = np.full(s.size, np.inf)
        self.curvature_factor = float(curvature_factor)
        self.sigma_allowed = np.minimum(shape.sigma_for_lateral(self.lateral_allowed),
                                        self._turn_sigma(self.curvature))
        # behind the start the followers stand where the user put them (the
        # fleet file's starts are checked free): that stretch does not contract,
        # unless the formation turns round the leader first: then it turns in
        # the shape that fits the free disc around the start (rotate_sigma)
        self.rotate_sigma = SIGMA_FULL
        if self.rigid_start:
            room = float(self.clearance[np.searchsorted(s, 0.0)]) if clearance is not None else math.inf
            self.rotate_sigma = shape.sigma_for_reach(room)
        self.sigma_allowed[s < 0.0] = self.rotate_sigma
        # beyond the goal no slot ever goes (the leader stops at the end)
        self.sigma_allowed[s > self.length_m + max(shape.x_max, 0.0) + 1e-9] = SIGMA_FULL
        # sigma per metre of the leader's travel: 2 / ramp_m while the slots contract
        # or close; while they re-order, slow enough that no slot moves back along
        # the path faster than REORDER_RATE times the leader's advance
        move = float(np.max(np.abs(shape.column_x - shape.slots[:, 0]), initial=0.0))
        self._rate_shape = 2.0 / st.ramp_m
        self._rate_reorder = self._rate_shape if move == 0.0 else min(self._rate_shape, REORDER_RATE / (2.0 * move))
        #: path length over which the shape goes from full to column
        self.ramp_m = 1.5 / self._rate_shape + 0.5 / self._rate_reorder
        self._sig_k, self._tau_k = self._tau_knots()
        self._schedule_s, self._schedule_tau = self._build_schedule()
        #: every slot of the user's formation round the leader's start (s_L = 0)
        self._start_slots = self._on_curve(shape.slots.copy())
        #: the formation's turn round the leader at the goal, to the goal's own yaw
        #: (signed rad, the way the leader turns; 0: none)
        self.end_turn_rad = 0.0
        #: the goal gives a yaw of its own, but the slots' sweep round the goal is not clear
        self.end_turn_blocked = False
        self.end_within_m = float(LeaderGains.xy_goal_tolerance if end_within_m is None else end_within_m)
        if not (math.isfinite(self.end_within_m) and self.end_within_m >= 0.0):
            raise ParameterError(f"end_within_m must be finite and >= 0, got {end_within_m!r}")
        if end_yaw is not None and pts.shape[0] > 1:
            self._end_turn(float(end_yaw), shape)

    def _end_turn(self, end_yaw: float, shape: FormationShape) -> None:
        """Set :attr:`end_turn_rad` (or :attr:`end_turn_blocked`) for a goal yaw ``end_yaw``."""
        last = math.atan2(self._u1[1], self._u1[0])
        if abs(math.remainder(end_yaw - last, 2.0 * math.pi)) <= OWN_YAW_RAD:
            return  # the last segment's heading: the goal gave no yaw
        end = self.length_m
        turn = math.remainder(end_yaw - float(self.heading(end)), 2.0 * math.pi)
        if abs(turn) <= END_TURN_MIN_RAD:
            return
        if self._clearance_fn is not None:
            # every slot's arc round the goal, as the formation turns rigidly there
            base = self.desired(end)
            c = self.curve(end)[0]
            a = np.linspace(0.0, turn, int(math.ceil(abs(turn) / END_SWEEP_STEP_RAD)) + 1)
            swept = np.stack([self._turned_slots(base, c, float(v)) for v in a]).reshape(-1, 2)
            st = shape.settings
            if not self._clear_of(swept, st.radius_m + st.margin_m).all():
                self.end_turn_blocked = True
                return
        self.end_turn_rad = turn

    @staticmethod
    def _turned_slots(slots: np.ndarray, centre: np.ndarray, angle: float) -> np.ndarray:
        """``slots`` (M, 2) turned by ``angle`` round ``centre`` (2,)."""
        ca, sa = math.cos(angle), math.sin(angle)
        d = slots - centre
        return centre + np.column_stack([ca * d[:, 0] - sa * d[:, 1], sa * d[:, 0] + ca * d[:, 1]])

    def end_turned(self, yaw: float) -> float:
        """How far a yaw ``yaw`` is turned from the path's heading at the goal
        toward :attr:`end_turn_rad` (rad, unwrapped round the turn's middle: 0
        at the path's heading, ``end_turn_rad`` at the goal's yaw)."""
        turn = self.end_turn_rad
        return math.remainder(yaw - float(self.heading(self.length_m)) - 0.5 * turn, 2.0 * math.pi) + 0.5 * turn

    def end_angle(self, s_leader: float, heading_yaw: float) -> float:
        """The formation's turn round the leader at the goal so far (rad,
        signed as :attr:`end_turn_rad`; 0 outside that turn): the leader
        within :attr:`end_within_m` of the goal along the path and its yaw
        ``heading_yaw`` (as the followers estimate it) turned more than
        :data:`END_TURN_START_RAD` toward the goal's yaw; at most the whole turn."""
        turn = self.end_turn_rad
        if turn == 0.0 or s_leader < self.length_m - self.end_within_m:
            return 0.0
        a = self.end_turned(heading_yaw) * math.copysign(1.0, turn)  # along the turn's way
        if a <= END_TURN_START_RAD:
            return 0.0
        return math.copysign(min(a, abs(turn)), turn)

    def end_slots(self, s_leader: float, angle: float, sigma: float | None = None,
                  rows: ArrayLike | None = None) -> np.ndarray:
        """:meth:`desired` turned by ``angle`` round the leader's own slot
        ``P(s_leader)``: the slots while the formation turns round the leader
        at the goal (:meth:`end_angle`)."""
        return self._turned_slots(self.desired(s_leader, sigma, rows), self.curve(s_leader)[0], angle)

    def end_round(self, s_leader: float, leader_xy: ArrayLike, angle: float, sigma: float | None = None) -> np.ndarray:
        """:meth:`end_slots` moved by the leader's offset from its own slot, so
        the leader's row is its position (as :meth:`desired_round` along the
        path): the arrival test's and the leader's view during the turn at the goal."""
        return np.asarray(leader_xy, dtype=float)[:2] + self.end_slots(s_leader, angle, sigma) \
            - self.curve(s_leader)[0]

    def _window_samples(self, s: np.ndarray, on_path: np.ndarray, k: int, shape: FormationShape,
                        clearance: ClearanceFn | None) -> np.ndarray:
        """Half-width (in samples, at most ``k``) of the average that rounds
        the path at each sample ``s``. Averaged over ``+-w``, a right-angle
        corner is cut by ``CORNER_CUT * w`` toward its inside, so ``w`` is
        kept below ``(c - radius - margin / 2) / CORNER_CUT`` with ``c`` the
        path's own clearance there (a narrow aisle's corner is rounded less,
        and the rounded curve stays clear of the shelf it turns round), but
        never below ``MIN_ROUND_M`` (a sharper bend would bring two column
        places closer than two discs and the safety margin), and changes by
        at most one metre per metre of path (the curve stays continuous)."""
        w = np.full(s.size, k * self.ds)
        if clearance is not None:
            c = np.asarray(clearance(on_path), dtype=float).reshape(s.size)
            w = np.minimum(w, np.maximum(c - shape.settings.sight_clearance_m, 0.0) / CORNER_CUT)
        w = np.maximum(w, min(MIN_ROUND_M, k * self.ds))
        # the lower envelope of cones of slope 1 (two passes): |w(s) - w(s')| <= |s - s'|
        w = np.minimum(w, s + np.minimum.accumulate(w - s))
        w = np.minimum(w, np.minimum.accumulate((w + s)[::-1])[::-1] - s)
        return np.clip(np.round(w / self.ds).astype(int), 0, k)

    # ------------------------------------------------------------ geometry
    def curve(self, s: ArrayLike) -> np.ndarray:
        """The rounded reference curve (M, 2) at arc lengths ``s`` (M,)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        return np.column_stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])])

    def point(self, s: ArrayLike) -> np.ndarray:
        """``P(s)`` (M, 2) on the polyline itself, extended straight beyond both ends."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        pts, cum = self.points, self._cum
        out = np.empty((s.size, 2))
        total = self.polyline_length_m
        before, after = s < 0.0, s > total
        inside = ~(before | after)
        out[before] = pts[0] + s[before, None] * self._u0
        out[after] = pts[-1] + (s[after, None] - total) * self._u1
        if pts.shape[0] > 1 and inside.any():
            si = s[inside]
            j = np.clip(np.searchsorted(cum, si, side="right") - 1, 0, pts.shape[0] - 2)
            t = (si - cum[j]) / self._seg_len[j]
            out[inside] = pts[j] + t[:, None] * self._seg[j]
        elif inside.any():
            out[inside] = pts[0]
        return out

    def heading(self, s: ArrayLike) -> np.ndarray:
        """The path's (rounded) heading at ``s`` (unwrapped radians)."""
        return np.interp(s, self.s, self.theta)

    def project(self, xy: ArrayLike, lo: float = -math.inf, hi: float = math.inf) -> float:
        """Arc length of the point of the (extended) path nearest ``xy``,
        searched between ``lo`` and ``hi`` only."""
        p = np.asarray(xy, dtype=float)[:2]
        i0 = max(int(np.searchsorted(self.s, lo, side="left")) - 1, 0)
        i1 = min(int(np.searchsorted(self.s, hi, side="right")) + 1, self.s.size)
        if i1 - i0 < 2:
            i0, i1 = max(min(i0, self.s.size - 2), 0), min(max(i1, 2), self.s.size)
        a, b = self.xy[i0:i1 - 1], self.xy[i0 + 1:i1]
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        t = np.clip(np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        foot = a + t[:, None] * d
        k = int(np.argmin(np.einsum("ij,ij->i", foot - p, foot - p)))
        s = float(self.s[i0 + k] + t[k] * self.ds)
        return min(max(s, lo), hi)

    def rigid_now(self, s_leader: float, heading_yaw: float) -> bool:
        """The formation still turns rigidly round the leader at the start:
        :attr:`rigid_start`, the leader within 0.3 m of the start and the
        formation heading ``heading_yaw`` (the leader's yaw, as the followers
        estimate it) more than 0.15 rad from the path's."""
        return bool(self.rigid_start and s_leader < 0.3
                    and abs(math.remainder(float(self.heading(s_leader)) - heading_yaw, 2 * math.pi)) > 0.15)

    # ------------------------------------------------------------ shape schedule
    def _turn_sigma(self, kappa: np.ndarray) -> np.ndarray:
        """Largest ``sigma`` (on a grid of 0.05) at which the formation bent
        round a circle of curvature ``kappa`` keeps every two slots ``2 r +
        margin / 2`` apart and no slot inside ``curvature_factor / |kappa|``
        of the centre (its own curve would fold back), per sample."""
        sh = self.shape
        out = np.full(kappa.size, SIGMA_FULL)
        bent = np.flatnonzero(np.abs(kappa) > 1e-3)
        if bent.size == 0 or sh.n < 2:
            return out
        st = sh.settings
        keep = 2.0 * st.radius_m + 0.5 * st.margin_m
        grid = np.linspace(0.0, SIGMA_FULL, 41)
        slots = np.stack([sh.slots_at(g) for g in grid])  # (G, N, 2)
        x, y = slots[None, :, :, 0], slots[None, :, :, 1]
        iu, ju = np.triu_indices(sh.n, 1)
        for c0 in range(0, bent.size, 256):
            k = kappa[bent[c0:c0 + 256]][:, None, None]  # (C, 1, 1)
            sk, ck = np.sin(k * x), np.cos(k * x)
            px = sk / k - y * sk  # the slot at arc x, y to the left, on the circle
            py = 2.0 * np.sin(0.5 * k * x) ** 2 / k + y * ck
            d = np.hypot(px[..., iu] - px[..., ju], py[..., iu] - py[..., ju]).min(axis=-1)  # (C, G)
            ok = (d >= keep - 1e-9) & (np.max(k * y, axis=-1) < self.curvature_factor)
            best = np.where(ok, grid[None, :], -1.0).max(axis=1)
            out[bent[c0:c0 + 256]] = np.maximum(best, 0.0)
        return out

    def _tau_knots(self) -> tuple[np.ndarray, np.ndarray]:
        """``sigma`` at 0, 0.5, 1, 2 and the metres of the leader's travel
        ``tau(sigma)`` the shape takes from the column to each (the phases at
        their own rates)."""
        g1, g2 = self._rate_shape, self._rate_reorder
        sig = np.array([0.0, SIGMA_COLUMN_X, SIGMA_ORDERED, SIGMA_FULL])
        tau = np.cumsum([0.0, SIGMA_COLUMN_X / g1, (SIGMA_ORDERED - SIGMA_COLUMN_X) / g2,
                         (SIGMA_FULL - SIGMA_ORDERED) / g1])
        return sig, tau

    def _build_schedule(self) -> tuple[np.ndarray, np.ndarray]:
        """``tau(sigma(s_L))`` on the samples: the lower envelope of the
        allowed shape over the stretch the formation covers, with slope 1 in
        ``tau`` (metres of travel per phase, :meth:`_tau_knots`), so each
        phase changes at its own rate. Kept in ``tau`` (and turned into
        ``sigma`` after interpolating), so a sample that straddles two phases
        does not mix their rates."""
        sh = self.shape
        inside = (self.s >= -1e-9) & (self.s <= self.length_m + 1e-9)
        s_l = self.s[inside]
        out = np.empty(s_l.size)
        ta = np.interp(np.minimum(self.sigma_allowed, SIGMA_FULL), self._sig_k, self._tau_k)
        chunk = max(1, 4_000_000 // max(self.s.size, 1))
        for c0 in range(0, s_l.size, chunk):
            sl = s_l[c0:c0 + chunk, None]
            dist = np.maximum(0.0, np.maximum((sl + sh.x_min) - self.s[None, :], self.s[None, :] - (sl + sh.x_max)))
            out[c0:c0 + chunk] = np.min(ta[None, :] + dist, axis=1)
        return s_l, np.clip(out, 0.0, self._tau_k[-1])

    def sigma(self, s_leader: float) -> float:
        """The shape ``sigma`` for a leader at arc length ``s_leader``."""
        return float(self.sigma_at(s_leader))

    def sigma_at(self, s_leader: ArrayLike) -> np.ndarray:
        """:meth:`sigma` at many arc lengths (element-wise)."""
        return np.interp(np.interp(s_leader, self._schedule_s, self._schedule_tau), self._tau_k, self._sig_k)

    def desired(self, s_leader: float, sigma: float | None = None, rows: ArrayLike | None = None) -> np.ndarray:
        """Every agent's desired position (N, 2) for a leader at ``s_leader``:
        ``D_k = P(s_L + x_k) + y_k N(s_L + x_k)`` with the slots of ``sigma``
        (default: the schedule's); only the agents ``rows`` (in that order)
        when given (each row is computed on its own: the same values)."""
        sg = self.sigma(s_leader) if sigma is None else sigma
        return self.desired_many([s_leader], [sg], rows)[0]

    def desired_many(self, s_leader: ArrayLike, sigma: ArrayLike | None = None,
                     rows: ArrayLike | None = None) -> np.ndarray:
        """:meth:`desired` for K leader arc lengths ``s_leader`` (K,) at once
        (``sigma`` (K,), default the schedule's): shape (K, N, 2), or (K, R, 2)
        for the agents ``rows``; element by element the same values as K calls
        (one set of numpy calls instead of K: the follower law asks for three
        per step, :meth:`desired_rate` and the slots themselves)."""
        s_l = np.asarray(s_leader, dtype=float).reshape(-1)
        sg = self.sigma_at(s_l) if sigma is None else np.asarray(sigma, dtype=float).reshape(-1)
        cols = np.arange(self.shape.n) if rows is None else np.asarray(rows, dtype=int).reshape(-1)
        slots = self.shape.slots_many(sg, cols)  # (K, R, 2)
        x, y = slots[..., 0], slots[..., 1]
        arc = x + s_l[:, None]
        out = self._on_curve(np.column_stack([arc.ravel(), y.ravel()])).reshape(s_l.size, cols.size, 2)
        waiting = (arc < 0.0) & (x < 0.0)
        if not self.rigid_start and waiting.any():
            # a slot not yet on the path (behind its start) runs straight from the
            # follower's start slot to where it joins the path, as the leader drives
            # on (not along the path's extension behind the start: a wall may be there)
            kk, rr = np.nonzero(waiting)
            start = self._start_slots[cols[rr]]
            join = self._on_curve(np.column_stack([np.zeros(kk.size), y[kk, rr]]))
            # each moves only over the last JOIN_M of the leader's travel before its turn,
            # so followers one behind the other join one after the other
            xw = x[kk, rr]
            lead_in = np.minimum(-xw, JOIN_M)
            f = np.clip((s_l[kk] + xw + lead_in) / lead_in, 0.0, 1.0)[:, None]
            out[kk, rr] = start + f * (join - start)
        return out

    def desired_round(self, s_leader: float, leader_xy: ArrayLike, leader_index: int,
                      sigma: float | None = None) -> np.ndarray:
        """:meth:`desired` moved round where the leader is: every slot by the
        leader's offset from its own slot (:meth:`shifted`), the leader's row
        its position (the arrival test's and the leader's view, Eq. 27)."""
        sg = self.sigma(s_leader) if sigma is None else sigma
        d = self.desired(s_leader, sg)
        lp = np.asarray(leader_xy, dtype=float)[:2]
        arcs = self.slot_arcs(s_leader, sg)
        out = self.shifted(d, self.carry(lp - d[leader_index], arcs[leader_index], arcs))
        out[leader_index] = lp
        return out

    def slot_arcs(self, s_leader: float, sigma: float, rows: ArrayLike | None = None) -> np.ndarray:
        """Every slot's arc length ``s_L + x_k`` (N,) in the shape ``sigma``
        (the agents ``rows`` only, in that order, when given)."""
        return s_leader + self.shape.x_at(sigma, rows)

    def carry(self, offset: ArrayLike, from_s: ArrayLike, to_s: ArrayLike) -> np.ndarray:
        """World offsets measured at arc lengths ``from_s``, carried to ``to_s``
        in the path's own axes.

        An offset ``a T(s) + l N(s)`` (``a`` along the path, ``l`` to its left,
        ``T`` and ``N`` the rounded curve's tangent and left normal) becomes
        ``a T(s') + l N(s')``. On a straight leg this is the offset itself (the
        paper's Eq. 27); in a bend a leader 0.3 m left of the path puts every
        slot 0.3 m left of the path, instead of moving the slots round the
        bend by the same world vector, which has a component along the path
        there that a follower reading its neighbours' places would take for
        the leader's progress (see the module docstring).

        Parameters
        ----------
        offset : array_like, shape (2,) or (K, 2)
        from_s : float or array_like, shape (K,)
        to_s : float or array_like, shape (M,) or (K,)
            With one offset, every ``to_s``; else row by row.

        Returns
        -------
        numpy.ndarray, shape (M, 2) or (K, 2)
        """
        off = np.asarray(offset, dtype=float).reshape(-1, 2)
        a = np.atleast_1d(self.heading(np.asarray(from_s, dtype=float)))
        b = np.atleast_1d(self.heading(np.asarray(to_s, dtype=float)))
        turn = b - a  # rotate each offset by the change of the path's heading
        c, sn = np.cos(turn), np.sin(turn)
        return np.column_stack([c * off[:, 0] - sn * off[:, 1], sn * off[:, 0] + c * off[:, 1]])

    def shifted(self, slots: ArrayLike, shift: ArrayLike) -> np.ndarray:
        """Slots moved by an offset, each only as far as keeps clear of the shelves.

        Parameters
        ----------
        slots : array_like, shape (N, 2)
            Slot positions on the path (:meth:`desired`).
        shift : array_like, shape (N, 2) or (2,)
            The offset of each (the leader's, or the mean of a follower's
            neighbours' slot errors).

        Returns
        -------
        numpy.ndarray, shape (N, 2)
            ``slots + f * shift`` with the largest ``f`` of ``SHIFT_SAMPLES``
            fractions in [0, 1] whose whole way from the slot keeps
            ``radius + margin / 2`` from every shelf; ``f = 1`` without a map
            or for a slot that is closer than that already (module docstring).
        """
        base = np.asarray(slots, dtype=float).reshape(-1, 2)
        d = np.broadcast_to(np.asarray(shift, dtype=float), base.shape)
        out = base + d
        if self._clearance_fn is None:
            return out
        need = self.shape.settings.sight_clearance_m
        clear = self._clear_of
        ends = clear(np.vstack([out, base]), need).reshape(2, -1)
        rows = np.flatnonzero(~ends[0] & ends[1])
        if rows.size == 0:
            return out
        f = np.linspace(0.0, 1.0, SHIFT_SAMPLES)
        pts = base[rows, None, :] + f[None, :, None] * d[rows, None, :]  # (R, F, 2)
        ok = clear(pts.reshape(-1, 2), need).reshape(rows.size, f.size)
        last = np.argmin(ok, axis=1) - 1  # the last fraction before the first one too close (f = 0 is clear)
        out[rows] = base[rows] + f[last][:, None] * d[rows]
        return out

    def _clear_of(self, points: np.ndarray, need: float) -> np.ndarray:
        """``clearance(points) >= need`` (bool (K,)): by the clearance's own
        ``at_least`` when it has one (:class:`agv_common.clearance.MapClearance`:
        the same booleans, cheaper)."""
        at_least = getattr(self._clearance_fn, "at_least", None)
        if at_least is not None:
            return np.asarray(at_least(points, need), dtype=bool)
        return np.asarray(self._clearance_fn(points), dtype=float).reshape(-1) >= need

    def _on_curve(self, sk_y: np.ndarray) -> np.ndarray:
        """Points ``P(s) + y N(s)`` for rows ``[s, y]``."""
        th = self.heading(sk_y[:, 0])
        normal = np.column_stack([-np.sin(th), np.cos(th)])
        return self.curve(sk_y[:, 0]) + sk_y[:, 1:2] * normal

    def desired_rate(self, s_leader: float, step_m: float = RATE_STEP_M, rows: ArrayLike | None = None) -> np.ndarray:
        """``dD_k / ds_L`` (N, 2), or of the agents ``rows`` only: multiply by
        the leader's speed along the path for each slot's velocity (the
        feed-forward)."""
        ahead, behind = self.desired_many([s_leader + step_m, s_leader - step_m], rows=rows)
        return (ahead - behind) / (2.0 * step_m)
