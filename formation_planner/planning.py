"""One entry point for every planner: world-coordinate queries in, a checked
:class:`PlanResult` out, with Nav2's error codes.

:data:`PLANNER_REGISTRY` maps each planner name to a cell-level function::

    fn(grid: GridMap, start: int, goal: int, params, rng) -> CellPlan

that takes flat cell indices of a free start and goal and raises
:class:`~agv_common.errors.PlanningError` with ``NO_VALID_PATH``
when it finds no path (the planner modules return a
:class:`~formation_planner.cellplan.CellPlan`). :func:`plan` does everything
around it: checks the query (codes 203-206), times the call, optionally
shortcuts the path and verifies that the result is collision-free before it
is returned.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import GridMap
from formation_planner import aco, apf, exact
from formation_planner.cellplan import CellPlan, validate_cell_path
from formation_planner.smoothing import shortcut

__all__ = [
    "ACO_PLANNERS",
    "CellPlan",
    "CellPlanner",
    "PLANNER_REGISTRY",
    "PLANNERS",
    "PlanResult",
    "check_query",
    "plan",
    "validate_cell_path",
]

#: A cell-level planner as :func:`plan` calls it: ``fn(grid, start, goal, params, rng)``.
CellPlanner = Callable[[GridMap, int, int, Any, np.random.Generator], CellPlan]


def _run_astar(grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator) -> CellPlan:
    return exact.astar(grid, start, goal)


def _run_apf(grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator) -> CellPlan:
    return apf.apf_plan(grid, start, goal, params=params or apf.ApfParams())


def _run_aco(name: str, grid: GridMap, start: int, goal: int, params: Any, rng: np.random.Generator) -> CellPlan:
    return aco.run(name, grid, start, goal, params=params, rng=rng)


#: Planner name -> the function that runs it (read-only, in :data:`PLANNERS` order).
PLANNER_REGISTRY: Mapping[str, CellPlanner] = MappingProxyType({
    "apf-aco": partial(_run_aco, "apf-aco"),  # paper section 3, Eqs. 16-19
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

    ``path`` is an (k, 2) array of world points in metres from the start
    cell's centre to the goal cell's centre; empty when ``ok`` is False.
    ``length_m`` is the length of ``path`` (after smoothing, if asked);
    ``grid_length_m`` the length of the 8-connected cell path before it.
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
                      rng: np.random.Generator) -> CellPlan:
    runner = PLANNER_REGISTRY.get(name)
    if runner is None:
        raise PlanningError(ErrorCode.INVALID_PLANNER,
                            f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    return runner(grid, start, goal, params, rng)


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
) -> PlanResult:
    """Plan a path between two world points; never raises for bad queries.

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

    Returns
    -------
    PlanResult
        ``ok`` False with a Nav2 error code and message on failure.
    """
    t0 = time.perf_counter()
    try:
        if planner not in PLANNERS:
            raise PlanningError(
                ErrorCode.INVALID_PLANNER,
                f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}",
            )
        start, goal = check_query(grid, start_xy, goal_xy)
        gen = rng if rng is not None else np.random.default_rng(seed)
        cp = _run_cell_planner(planner, grid, start, goal, params, gen)
        validate_cell_path(grid, cp.cells, start, goal)
        pts = grid.cells_to_world(cp.cells)
        grid_len = grid.path_length_cells(cp.cells) * grid.resolution
        length = grid_len
        if smooth:
            pts = shortcut(grid, pts)
            length = float(np.sum(np.hypot(*np.diff(pts, axis=0).T))) if len(pts) > 1 else 0.0
        return PlanResult(
            planner=planner,
            ok=True,
            message=f"path of {length:.4f} m through {len(cp.cells)} cells",
            path=pts,
            length_m=length,
            grid_length_m=grid_len,
            iterations=cp.iterations,
            best_iteration=cp.best_iteration,
            time_s=time.perf_counter() - t0,
            history_m=[h * grid.resolution for h in cp.history],
            smoothed=smooth,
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
