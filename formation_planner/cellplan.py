"""What every cell-level planner returns, and the check applied to it.

Kept apart from :mod:`formation_planner.planning` so that the planner modules
(:mod:`~formation_planner.aco`, :mod:`~formation_planner.apf`,
:mod:`~formation_planner.exact`) can return a :class:`CellPlan` without
importing the entry point that dispatches to them. Depends on numpy and
:mod:`agv_common` only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import GridMap

__all__ = ["CellPlan", "validate_cell_path"]


@dataclass
class CellPlan:
    """What a cell-level planner returns.

    Attributes
    ----------
    cells : numpy.ndarray of int64
        Flat cell indices from start to goal inclusive; consecutive cells are
        8-neighbours with no corner cut.
    iterations : int
        Iterations run (0 for a deterministic planner).
    best_iteration : int
        1-based iteration at which the final best path was first found
        (0 for a deterministic planner).
    history : list of float
        Best path length in cells after each iteration.
    raw_best_iteration : int
        ACO only: 1-based iteration at which the shortest path an ant walked
        itself (before any shortening) was first found; 0 otherwise.
    raw_history : list of float
        ACO only: the shortest ant-walked length in cells so far after each
        iteration (``inf`` before the first arrival); equals ``history``
        when no path is shortened.
    arrived : list of int
        ACO only: how many ants reached the goal in each iteration.
    coarse_factor : int
        Block side of the coarse grid the route was searched on (1: the
        grid itself; :mod:`formation_planner.multilevel`).
    timed_out : bool
        An anytime planner stopped at its time limit; ``cells`` is the best
        path it had found by then.
    """

    cells: np.ndarray
    iterations: int = 0
    best_iteration: int = 0
    history: list[float] = field(default_factory=list)
    raw_best_iteration: int = 0
    raw_history: list[float] = field(default_factory=list)
    arrived: list[int] = field(default_factory=list)
    coarse_factor: int = 1
    timed_out: bool = False


def validate_cell_path(grid: GridMap, cells: ArrayLike, start: int, goal: int) -> None:
    """Check that a cell path is one a robot may follow.

    A planner bug must never reach a robot as a path, so this raises a
    :class:`~agv_common.errors.PlanningError` (not an ``AssertionError``)
    unless ``cells`` runs from ``start`` to ``goal`` through free cells by
    allowed 8-connected moves (no corner cutting).

    Parameters
    ----------
    grid : GridMap
        The map the path was planned on.
    cells : array_like of int
        Flat cell indices, start first.
    start, goal : int
        Flat indices the path must begin and end at.

    Raises
    ------
    PlanningError
        UNKNOWN when the path does not join start and goal or makes a move
        that :attr:`GridMap.neighbour_table` does not allow.
    """
    cells = np.asarray(cells, dtype=np.int64)
    if cells.size == 0 or cells[0] != start or cells[-1] != goal:
        raise PlanningError(ErrorCode.UNKNOWN, "planner returned a path that does not join start and goal")
    if cells.size > 1:
        table = grid.neighbour_table
        ok = (table[cells[:-1]] == cells[1:, None]).any(axis=1)
        if not ok.all():
            k = int(np.argmin(ok))
            raise PlanningError(
                ErrorCode.UNKNOWN,
                f"planner returned an invalid move at step {k} ({cells[k]} -> {cells[k + 1]})",
            )
