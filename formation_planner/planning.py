"""One entry point for every planner: world-coordinate queries in, a checked
:class:`PlanResult` out, with Nav2's error codes.

:data:`PLANNER_REGISTRY` maps each planner name to a cell-level function::

    fn(grid: GridMap, start: int, goal: int, params, rng) -> CellPlan

that takes flat cell indices of a free start and goal (and an optional
``deadline=`` keyword, a ``time.monotonic()`` value that an anytime planner
stops at) and raises
:class:`~agv_common.errors.PlanningError` with ``NO_VALID_PATH``
when it finds no path (the planner modules return a
:class:`~formation_planner.cellplan.CellPlan`). :func:`plan` does everything
around it: checks the query (codes 203-206), times the call, optionally
shortcuts the path, verifies that the result is collision-free and, as Nav2's
planners do, makes the path start at the exact start and end at the exact
goal rather than at their cells' centres.

:func:`plan_with_fallback` retries a refused query on less inflated grids
(:func:`fallback_radii`), for a formation that fits a narrow aisle only
with a smaller safety margin.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import partial
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from agv_common.angles import wrap_angle
from agv_common.clearance import clearance, planning_grid
from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import GridMap
from formation_planner import aco, apf, exact
from formation_planner.cellplan import CellPlan, validate_cell_path
from formation_planner.smoothing import segment_free, shortcut

__all__ = [
    "ACO_PLANNERS",
    "CellPlan",
    "CellPlanner",
    "FALLBACK_CODES",
    "FallbackPlan",
    "PLANNER_REGISTRY",
    "PLANNERS",
    "PlanResult",
    "attach_exact_ends",
    "check_query",
    "fallback_radii",
    "plan",
    "plan_with_fallback",
    "validate_cell_path",
]

#: A cell-level planner as :func:`plan` calls it: ``fn(grid, start, goal, params, rng, deadline=None)``.
CellPlanner = Callable[..., CellPlan]


def _run_astar(grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator,
               deadline: float | None = None) -> CellPlan:
    # not interruptible: at worst a few Dijkstras over the grid (a new large grid adds its landmarks)
    return exact.astar(grid, start, goal)


def _run_apf(grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator,
             deadline: float | None = None) -> CellPlan:
    return apf.apf_plan(grid, start, goal, params=params or apf.ApfParams())


def _run_aco(name: str, grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator,
             deadline: float | None = None) -> CellPlan:
    return aco.run(name, grid, start, goal, params=params, rng=rng, deadline=deadline)


#: Planner name -> the function that runs it (read-only, in :data:`PLANNERS` order).
PLANNER_REGISTRY: Mapping[str, CellPlanner] = MappingProxyType({
    "apf-aco": partial(_run_aco, "apf-aco"),  # paper section 3, Eqs. 16-19, plus our two additions
    "apf-aco-paper": partial(_run_aco, "apf-aco-paper"),  # Eqs. 12-13, 16-19 as the paper writes them
    "aco": partial(_run_aco, "aco"),  # classical, Eqs. 12-15 with Eq. 13 read literally
    "aco-goal": partial(_run_aco, "aco-goal"),
    "apf": _run_apf,  # paper section 2, Eqs. 1-11
    "astar": _run_astar,
    "geodesic-aco": partial(_run_aco, "geodesic-aco"),
})

#: Names accepted by :func:`plan` (and ``agv-fleet plan --planner``).
PLANNERS = tuple(PLANNER_REGISTRY)

#: Planners whose ``params`` is an :class:`~formation_planner.aco.AcoParams`
#: (``apf`` takes an :class:`~formation_planner.apf.ApfParams`, ``astar`` none).
ACO_PLANNERS = aco.VARIANTS


@dataclass
class PlanResult:
    """A planning answer in world units, ready for JSON or a nav_msgs/Path.

    ``path`` is an (k, 2) array of world points in metres from the exact
    start to the exact goal (from the start cell's centre to the goal cell's
    centre when :func:`plan` was called with ``exact_ends=False``); empty
    when ``ok`` is False. ``length_m`` is the length of ``path`` (after
    smoothing, if asked); ``grid_length_m`` the length of the 8-connected
    cell path, centre to centre, before either. ``coarse_factor`` > 1: the
    route was searched on blocks of that many cells a side
    (:mod:`formation_planner.multilevel`); ``timed_out``: an anytime
    planner stopped at ``time_limit_s`` with its best path so far.
    """

    planner: str
    ok: bool
    error_code: int = 0
    error: str = "NONE"
    message: str = ""
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    length_m: float = float("nan")
    grid_length_m: float = float("nan")
    iterations: int = 0
    best_iteration: int = 0
    time_s: float = 0.0
    history_m: list[float] = field(default_factory=list)
    smoothed: bool = False
    coarse_factor: int = 1
    timed_out: bool = False

    def to_dict(self) -> dict:
        """JSON-ready dict (the ``agv-fleet plan --json`` schema)."""

        def num(v: float):
            return None if not np.isfinite(v) else round(float(v), 6)

        return {
            "planner": self.planner,
            "ok": self.ok,
            "error_code": int(self.error_code),
            "error": self.error,
            "message": self.message,
            "length_m": num(self.length_m),
            "grid_length_m": num(self.grid_length_m),
            "path": [[round(float(x), 6), round(float(y), 6)] for x, y in self.path],
            "iterations": int(self.iterations),
            "best_iteration": int(self.best_iteration),
            "time_s": round(float(self.time_s), 6),
            # null for iterations before the first ant reached the goal
            "history": [num(h) for h in self.history_m],
            "smoothed": self.smoothed,
            "coarse_factor": int(self.coarse_factor),
            "timed_out": bool(self.timed_out),
        }


def check_query(grid: GridMap, start_xy: ArrayLike, goal_xy: ArrayLike) -> tuple[int, int]:
    """Flat cell indices of a start and goal in world metres.

    Raises
    ------
    PlanningError
        START_OUTSIDE_MAP (203) / GOAL_OUTSIDE_MAP (204) for a point off the
        map or not finite; START_OCCUPIED (205) / GOAL_OCCUPIED (206) for a
        point in an occupied cell.
    """
    out = []
    for name, xy, off, occ in (
        ("start", start_xy, ErrorCode.START_OUTSIDE_MAP, ErrorCode.START_OCCUPIED),
        ("goal", goal_xy, ErrorCode.GOAL_OUTSIDE_MAP, ErrorCode.GOAL_OCCUPIED),
    ):
        x, y = (float(v) for v in xy)
        if not (np.isfinite(x) and np.isfinite(y)):
            raise PlanningError(off, f"{name} ({x}, {y}) is not a finite point")
        if not grid.contains_world(x, y):
            x0, x1, y0, y1 = grid.extent
            raise PlanningError(
                off, f"{name} ({x:g}, {y:g}) lies outside the map [{x0:g}, {x1:g}) x [{y0:g}, {y1:g})"
            )
        ix, iy = grid.world_to_cell(x, y)
        if grid.occupied[iy, ix]:
            raise PlanningError(occ, f"{name} ({x:g}, {y:g}) is in occupied cell ({ix}, {iy})")
        out.append(int(grid.index(ix, iy)))
    return out[0], out[1]


def _run_cell_planner(name: str, grid: GridMap, start: int, goal: int, params: Any,
                      rng: np.random.Generator, deadline: float | None = None) -> CellPlan:
    runner = PLANNER_REGISTRY.get(name)
    if runner is None:
        raise PlanningError(ErrorCode.INVALID_PLANNER,
                            f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    cp = runner(grid, start, goal, params, rng, deadline=deadline)
    if deadline is not None and not cp.timed_out and time.monotonic() > deadline:
        raise PlanningError(ErrorCode.TIMEOUT, f"{name} answered after the time limit")
    return cp


def _notes(plan: CellPlan | PlanResult) -> str:
    """What a successful plan's message adds: how the route was searched."""
    notes = []
    if plan.coarse_factor > 1:
        notes.append(f"route searched on blocks of {plan.coarse_factor} x {plan.coarse_factor} cells")
    if plan.timed_out:
        notes.append(f"best of {plan.iterations} iterations: stopped at the time limit")
    return f" ({'; '.join(notes)})" if notes else ""


def _polyline_length(pts: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0


def attach_exact_ends(grid: GridMap, points: ArrayLike, start_xy: ArrayLike, goal_xy: ArrayLike,
                      visible: Callable[[np.ndarray, np.ndarray], bool] | None = None) -> np.ndarray:
    """A cell-centre polyline made to start at ``start_xy`` and end at ``goal_xy``.

    The first point is replaced by the exact start when the straight segment
    from the exact start to the second point is free on ``grid``
    (:func:`~formation_planner.smoothing.segment_free`); otherwise the exact
    start is put before the first point (the start cell's centre), a segment
    inside the start's own free cell. The last point likewise becomes the
    exact goal when that segment is free and also passes ``visible`` (the
    shortcuts' clearance test: a goal close to a shelf is then reached from
    its cell's centre, not by a long leg along the shelf), or the exact goal
    follows the goal cell's centre. A point
    that already equals its end is left alone, and consecutive equal points
    are merged (start == goal gives one point).

    Parameters
    ----------
    grid : GridMap
        The grid the path was planned on.
    points : array_like, shape (k, 2), k >= 1
        World points from the start cell's centre to the goal cell's centre.
    start_xy, goal_xy : sequence of float
        The exact world start and goal, in the first and last point's cells.
    visible : callable, optional
        ``visible(p0, p1) -> bool``, a further test of the segment that
        would replace the goal cell's centre.

    Returns
    -------
    numpy.ndarray, shape (m, 2)
    """
    pts = [np.asarray(p, dtype=float) for p in np.asarray(points, dtype=float).reshape(-1, 2)]
    if not pts:
        return np.zeros((0, 2))
    s = np.asarray(start_xy, dtype=float).reshape(2)
    g = np.asarray(goal_xy, dtype=float).reshape(2)
    def ok(a: np.ndarray, b: np.ndarray) -> bool:
        return segment_free(grid, a, b) and (visible is None or bool(visible(a, b)))

    if not np.array_equal(pts[0], s):
        if len(pts) >= 2 and segment_free(grid, s, pts[1]):  # the AGV is there: no hop back to the centre
            pts[0] = s
        else:
            pts.insert(0, s)
    if not np.array_equal(pts[-1], g):
        if len(pts) >= 2 and ok(pts[-2], g):
            pts[-1] = g
        else:
            pts.append(g)
    out = [pts[0]]
    for p in pts[1:]:
        if not np.array_equal(p, out[-1]):
            out.append(p)
    return np.array(out, dtype=float)


def plan(
    grid: GridMap,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    planner: str = "apf-aco",
    *,
    params: Any = None,
    seed: int | None = 0,
    rng: np.random.Generator | None = None,
    smooth: bool = False,
    exact_ends: bool = True,
    visible: Callable[[np.ndarray, np.ndarray], bool] | None = None,
    time_limit_s: float | None = None,
) -> PlanResult:
    """Plan a path between two world points; never raises for bad queries.

    The planner works on cells; the path it returns runs through cell
    centres, and after smoothing (when asked) its first point becomes the
    exact ``start_xy`` and its last point the exact ``goal_xy``, as Nav2's
    planners return them: an end point is replaced when the straight
    segment from its neighbour on the path to the exact point is free on
    ``grid``, otherwise the exact point is added beside the cell centre (a
    segment inside the start's or goal's own free cell).
    :attr:`PlanResult.length_m` is the length of the returned points;
    :attr:`PlanResult.grid_length_m` stays the centre-to-centre length of
    the cell path (the figure to compare with an exact grid optimum).

    Parameters
    ----------
    grid : GridMap
        The (already inflated, if wanted) map.
    start_xy, goal_xy : sequence of float
        World (x, y) in metres in the map frame.
    planner : str
        One of :data:`PLANNERS`.
    params : dataclass, optional
        The planner's parameter dataclass; its defaults when None.
    seed : int or None
        Seed for a fresh ``numpy.random.default_rng`` when ``rng`` is None.
    rng : numpy.random.Generator, optional
        Random source for stochastic planners.
    smooth : bool
        Shorten the path by line-of-sight shortcuts (any-angle).
    visible : callable, optional
        ``visible(p0, p1) -> bool``: a further test of every shortcut when
        ``smooth`` (:func:`formation_planner.smoothing.shortcut`).
    exact_ends : bool
        Start and end the path at the exact query points (default); False
        keeps the cell centres (benchmarks against a grid optimum).
    time_limit_s : float, optional
        Planning time budget in seconds (Nav2's ``max_planning_time``). The
        ACO planners stop at it with their best path so far (the message
        says so); a planner that has no path by then, or that answers after
        it (``astar`` and ``apf`` are not interrupted), gives TIMEOUT (207).
        None or 0: no limit.

    Returns
    -------
    PlanResult
        ``ok`` False with a Nav2 error code and message on failure.
    """
    t0 = time.perf_counter()
    deadline = time.monotonic() + float(time_limit_s) if time_limit_s else None
    try:
        if planner not in PLANNERS:
            raise PlanningError(
                ErrorCode.INVALID_PLANNER,
                f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}",
            )
        start, goal = check_query(grid, start_xy, goal_xy)
        gen = rng if rng is not None else np.random.default_rng(seed)
        cp = _run_cell_planner(planner, grid, start, goal, params, gen, deadline)
        validate_cell_path(grid, cp.cells, start, goal)
        pts = grid.cells_to_world(cp.cells)
        grid_len = grid.path_length_cells(cp.cells) * grid.resolution
        length = grid_len
        if smooth:
            pts = shortcut(grid, pts, visible)
            length = _polyline_length(pts)
        if exact_ends:
            ends = attach_exact_ends(grid, pts, start_xy, goal_xy, visible)
            if ends.shape != pts.shape or not np.array_equal(ends, pts):
                pts = ends
                length = _polyline_length(pts)
        return PlanResult(
            planner=planner,
            ok=True,
            message=f"path of {length:.4f} m through {len(cp.cells)} cells{_notes(cp)}",
            path=pts,
            length_m=length,
            grid_length_m=grid_len,
            iterations=cp.iterations,
            best_iteration=cp.best_iteration,
            time_s=time.perf_counter() - t0,
            history_m=[h * grid.resolution * cp.coarse_factor for h in cp.history],  # coarse cells: coarse m
            smoothed=smooth,
            coarse_factor=cp.coarse_factor,
            timed_out=cp.timed_out,
        )
    except PlanningError as exc:
        return PlanResult(
            planner=planner,
            ok=False,
            error_code=int(exc.code),
            error=exc.name,
            message=exc.reason,
            time_s=time.perf_counter() - t0,
        )


def escape_cells(raw_grid: GridMap, grid: GridMap, xy: ArrayLike, max_m: float) -> np.ndarray | None:
    """Cells from the cell of ``xy`` to the nearest cell free on the
    inflated ``grid``, through cells free on ``raw_grid`` (breadth first,
    8-connected, no corner cutting), as flat indices in order; None when no
    such cell lies within ``max_m`` of path. ``[cell]`` when the cell of
    ``xy`` is already free on ``grid``.

    An AGV that starts (or a goal that lies) closer to a shelf than the
    inflation is where it is: the path leaves (enters) the inflated zone by
    the shortest way instead of the query being refused, as Nav2's planners
    plan from a start inside the inflation (a cost there, not a wall).
    """
    x, y = (float(v) for v in np.asarray(xy, dtype=float)[:2])
    if not raw_grid.contains_world(x, y):
        return None
    ix, iy = raw_grid.world_to_cell(x, y)
    start = int(raw_grid.index(ix, iy))
    if raw_grid.occupied[iy, ix]:
        return None
    free = ~grid.occupied.ravel()
    if free[start]:
        return np.array([start])
    table = raw_grid.neighbour_table
    parent = {start: -1}
    frontier = [start]
    steps = int(np.ceil(max_m / raw_grid.resolution)) + 1
    for _ in range(steps):
        nxt = []
        for c in frontier:
            for n in table[c].tolist():
                if n < 0 or n in parent:
                    continue
                parent[n] = c
                if free[n]:
                    out = [n]
                    while parent[out[-1]] >= 0:
                        out.append(parent[out[-1]])
                    return np.array(out[::-1])
                nxt.append(n)
        frontier = nxt
    return None


def _keeps_clearance(raw_grid: GridMap, radius: float, p0: np.ndarray, p1: np.ndarray) -> bool:
    """Every point of the segment (sampled every quarter cell) is at least
    ``radius`` from the obstacles and the map's edge."""
    n = max(2, int(np.ceil(np.hypot(*(p1 - p0)) / (0.25 * raw_grid.resolution))) + 1)
    pts = p0 + np.linspace(0.0, 1.0, n)[:, None] * (p1 - p0)
    return bool(np.min(clearance(raw_grid, pts)) >= radius - 1e-9)


def _straight_from_end(raw_grid: GridMap, radius: float, pts: np.ndarray, reach: int) -> np.ndarray:
    """``pts`` (from an exact end: the start, or the goal for a path read
    backwards) with a way through the inflated zone round that end that
    turns back (by more than 90 degrees at one of ``pts[1 .. reach - 1]``)
    cut short: straight from the end to the farthest of ``pts[2 .. reach]``
    that the segment reaches through free cells keeping ``radius`` from the
    obstacles (the shortcuts' own test). Only for an end that is itself
    clear of ``radius``: its cell's centre is not (an end on a cell's edge
    near a shelf), and the escape cells lead to the nearest cell whose
    centre is clear, whichever way the path goes on from there; an AGV that
    started at a cell corner next to the inflation drove 0.7 m the wrong
    way and turned 2.7 rad on the spot because of it. An end really inside
    the inflation keeps its escape."""
    head = np.diff(pts[:reach + 1], axis=0)
    if head.shape[0] < 2:
        return pts
    ang = np.arctan2(head[:, 1], head[:, 0])
    if np.max(np.abs(wrap_angle(np.diff(ang)))) <= np.pi / 2:
        return pts  # no turn back: the escape stays as planned
    s = pts[0]
    if float(clearance(raw_grid, s[None, :])[0]) < radius:
        return pts
    for j in range(min(reach, len(pts) - 1), 1, -1):
        if segment_free(raw_grid, s, pts[j]) and _keeps_clearance(raw_grid, radius, s, pts[j]):
            return np.vstack([s[None, :], pts[j:]])
    return pts


def _plan_escaping(raw_grid: GridMap, grid: GridMap, start_xy: ArrayLike, goal_xy: ArrayLike, radius: float,
                   planner: str, **kw: Any) -> PlanResult:
    """:func:`plan` on ``grid``, leaving (entering) the inflated zone around a
    start (goal) that lies in it by :func:`escape_cells` (within ``radius`` +
    one cell); refusals as :func:`plan`'s."""
    if radius > 0.0:  # a shortcut keeps the clearance all along, not only at cell centres
        kw["visible"] = functools.partial(_keeps_clearance, raw_grid, radius)
    limit = radius + raw_grid.resolution
    out = escape_cells(raw_grid, grid, start_xy, limit)
    back = escape_cells(raw_grid, grid, goal_xy, limit)
    if out is None or back is None or (len(out) == 1 and len(back) == 1):
        return plan(grid, start_xy, goal_xy, planner, **kw)  # nothing to escape (or no escape): plain
    a = grid.cells_to_world(out[-1:])[0]
    b = grid.cells_to_world(back[-1:])[0]
    exact = kw.pop("exact_ends", True)
    inner = plan(grid, a, b, planner, exact_ends=False, **kw)
    if not inner.ok:
        return inner
    pts = np.vstack([raw_grid.cells_to_world(out[:-1]), inner.path, raw_grid.cells_to_world(back[:-1][::-1])])
    if exact:
        pts = attach_exact_ends(raw_grid, pts, start_xy, goal_xy, kw.get("visible"))
        if len(out) > 1:
            pts = _straight_from_end(raw_grid, radius, pts, len(out) + 1)
        if len(back) > 1:  # the same at the goal, the path read backwards
            pts = np.ascontiguousarray(_straight_from_end(raw_grid, radius, pts[::-1], len(back) + 1)[::-1])
    length = _polyline_length(pts)
    note = f"{len(out) - 1} + {len(back) - 1} cells to leave/enter the {radius:g} m inflation at the start/goal"
    return replace(inner, path=pts, length_m=length, message=f"path of {length:.4f} m ({note}){_notes(inner)}")


#: The refusals :func:`plan_with_fallback` retries at a smaller inflation.
FALLBACK_CODES = frozenset({ErrorCode.START_OCCUPIED, ErrorCode.GOAL_OCCUPIED, ErrorCode.NO_VALID_PATH})


class FallbackPlan(NamedTuple):
    """What :func:`plan_with_fallback` returns.

    ``result`` is the first successful :class:`PlanResult` (or the last
    try's refusal), ``inflation_m`` the inflation radius it was planned at,
    ``attempts`` every ``(radius, result)`` tried, in order.
    """

    result: PlanResult
    inflation_m: float
    attempts: tuple[tuple[float, PlanResult], ...]


def fallback_radii(preferred: float, minimum: float = 0.0, tries: int = 3) -> tuple[float, ...]:
    """The inflation radii to try, preferred first.

    With ``0 < minimum < preferred``: ``preferred``, then ``tries`` smaller
    radii that halve the excess over ``minimum`` (``minimum + e / 2``,
    ``minimum + e / 4``, ...), the last exactly ``minimum``. Otherwise (no
    fallback: ``minimum`` 0, or not below ``preferred``, or ``tries`` < 1)
    just ``(preferred,)``.
    """
    p, m = float(preferred), float(minimum)
    if not (0.0 < m < p) or tries < 1:
        return (p,)
    excess = p - m
    return (p, *(m + excess / 2.0 ** k for k in range(1, tries)), m)


def plan_with_fallback(
    raw_grid: GridMap,
    start_xy: ArrayLike,
    goal_xy: ArrayLike,
    radii: ArrayLike,
    planner: str = "apf-aco",
    *,
    inflate: Callable[[float], GridMap] | None = None,
    params: Any = None,
    seed: int | None = 0,
    smooth: bool = False,
    exact_ends: bool = True,
    obstacles: ArrayLike | None = None,
    time_limit_s: float | None = None,
) -> FallbackPlan:
    """:func:`plan` at each inflation radius in turn until one succeeds.

    A try is followed by the next (smaller) radius only when it fails with
    one of :data:`FALLBACK_CODES` (START_OCCUPIED, GOAL_OCCUPIED,
    NO_VALID_PATH); any other refusal, and a refusal at the last radius, is
    returned as it is. A radius whose inflated grid equals the previous
    try's is not planned again: its answer is the previous one (the same
    grid and seed give the same result).

    Parameters
    ----------
    raw_grid : GridMap
        The uninflated map.
    start_xy, goal_xy : sequence of float
        World (x, y) in metres.
    radii : sequence of float
        Inflation radii in metres, preferred first (:func:`fallback_radii`).
    planner, params, seed, smooth, exact_ends
        As for :func:`plan` (each try gets a fresh generator from ``seed``).
    inflate : callable, optional
        ``inflate(radius) -> GridMap``, e.g. a cache of inflated grids;
        default :func:`agv_common.clearance.planning_grid` (a free cell's centre at least
        the radius from the obstacles and the map's edge).
    obstacles : array_like (M, 2), optional
        World points the map does not show (a stalled leader's scan
        returns); every try keeps the radius from them too
        (:func:`~agv_common.clearance.planning_grid`; ``inflate`` is not
        used then, its grids do not know the points).
    time_limit_s : float, optional
        One budget in seconds for all the tries together (:func:`plan`);
        None or 0: no limit.

    Returns
    -------
    FallbackPlan
        The result, the radius it was planned at, and every try.

    Raises
    ------
    MapError
        For a negative or non-finite radius (from :meth:`GridMap.inflate`).
    ValueError
        When ``radii`` is empty.
    """
    rs = [float(r) for r in np.asarray(radii, dtype=float).reshape(-1)]
    if not rs:
        raise ValueError("radii must name at least one inflation radius")
    extra = None if obstacles is None else np.asarray(obstacles, dtype=float).reshape(-1, 2)
    if extra is not None and extra.size:
        grow = lambda r: planning_grid(raw_grid, r, extra)  # noqa: E731 - one line, used below
    else:
        grow = inflate if inflate is not None else (lambda r: planning_grid(raw_grid, r))
    attempts: list[tuple[float, PlanResult]] = []
    prev_grid: GridMap | None = None
    res: PlanResult | None = None
    deadline = time.monotonic() + float(time_limit_s) if time_limit_s else None
    for r in rs:
        grid = grow(r)
        if res is not None and prev_grid is not None and np.array_equal(grid.occupied, prev_grid.occupied):
            pass  # the same grid again: the same answer
        elif deadline is not None and time.monotonic() >= deadline:
            res = PlanResult(planner=planner, ok=False, error_code=int(ErrorCode.TIMEOUT), error="TIMEOUT",
                             message=f"the {time_limit_s:g} s time limit passed before inflation {r:g} m was tried")
        else:
            left = None if deadline is None else max(deadline - time.monotonic(), 1e-9)
            res = _plan_escaping(raw_grid, grid, start_xy, goal_xy, r, planner, params=params, seed=seed,
                                 smooth=smooth, exact_ends=exact_ends, time_limit_s=left)
        prev_grid = grid
        attempts.append((r, res))
        if res.ok or res.error_code not in FALLBACK_CODES:
            break
    assert res is not None
    return FallbackPlan(result=res, inflation_m=attempts[-1][0], attempts=tuple(attempts))
