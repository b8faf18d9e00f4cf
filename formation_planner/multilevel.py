"""Coarse-to-fine planning for grids at real AGV resolution.

AGV maps come at 0.03-0.05 m per cell, so a warehouse is 10^6 cells and
more. An ant colony pays per ant step and per cell of its tables, which is
affordable on a few thousand cells (the paper's maps are 10 x 10 and
20 x 20) and not on a million. This module lets a search run on a coarse
copy of the grid and turns its coarse path into an exact-resolution one:

1. :func:`coarsen`: the grid with ``factor x factor`` blocks of cells as
   one cell, **free when any of its cells is free** (optimistic, so an aisle
   narrower than a block stays open; a block may also join cells that do
   not connect, which step 3 catches).
2. The search (any cell planner) runs on the coarse grid between the blocks
   of the start and the goal.
3. :func:`corridor_path`: the shortest fine path inside the *corridor*, the
   fine cells of the coarse path's blocks and of the blocks within
   ``radius`` of them (scipy Dijkstra on that sub-graph only). The coarse
   search chooses the route, the way around each obstacle; the corridor
   search draws it at full resolution. Among the paths that take the
   colony's route it is the shortest; whether that route is the best one is
   still up to the colony.
4. When the corridor does not join start and goal (a coarse block joined
   cells that do not connect), the corridor widens, then the factor halves,
   down to 1 (the search on the full grid): :func:`plan_coarse_to_fine`
   reports which level answered.

Depends on numpy, scipy and :mod:`agv_common` only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import MOVE_COST, GridMap
from formation_planner.cellplan import CellPlan

__all__ = ["CoarseToFine", "coarse_factor", "coarsen", "corridor_path", "plan_coarse_to_fine"]

#: Corridor radii tried at each factor, in coarse cells (Chebyshev).
CORRIDOR_RADII = (1, 3)


def coarse_factor(n_free: int, above: int, target: int) -> int:
    """The block side for a grid of ``n_free`` free cells: 1 (no coarsening)
    when ``above`` is 0 or ``n_free <= above``, else the smallest integer
    ``k >= 2`` with ``n_free / k**2 <= target``.

    Raises
    ------
    ParameterError
        For ``target < 1`` while coarsening applies.
    """
    if above <= 0 or n_free <= above:
        return 1
    if target < 1:
        raise ParameterError(f"coarse target must be >= 1 cell, got {target!r}")
    return max(2, math.ceil(math.sqrt(n_free / target)))


def coarsen(grid: GridMap, factor: int) -> GridMap:
    """``grid`` with ``factor x factor`` blocks as cells, a block free when
    any of its cells is free; same origin, resolution times ``factor``.

    The grid is padded with occupied cells to a whole number of blocks.

    Raises
    ------
    ParameterError
        For ``factor < 1``.
    """
    k = int(factor)
    if k < 1 or k != factor:
        raise ParameterError(f"coarsening factor must be an integer >= 1, got {factor!r}")
    if k == 1:
        return grid
    h, w = grid.height, grid.width
    hc, wc = -(-h // k), -(-w // k)
    free = np.zeros((hc * k, wc * k), dtype=bool)
    free[:h, :w] = ~grid.occupied
    blocks = free.reshape(hc, k, wc, k).any(axis=(1, 3))
    return GridMap(~blocks, resolution=grid.resolution * k, origin=grid.origin)


def block_of(grid: GridMap, cell: int, factor: int, coarse: GridMap) -> int:
    """Flat index in ``coarse`` of the block holding fine ``cell``."""
    ix, iy = int(cell) % grid.width, int(cell) // grid.width
    return int(coarse.index(ix // factor, iy // factor))


def _corridor_mask(grid: GridMap, coarse: GridMap, coarse_cells: np.ndarray, factor: int,
                   radius: int) -> np.ndarray:
    """Fine cells (bool, shape (height, width)) free and in a block within
    Chebyshev ``radius`` of the coarse path."""
    on = np.zeros(coarse.n_cells, dtype=bool)
    on[np.asarray(coarse_cells, dtype=np.int64)] = True
    on = on.reshape(coarse.height, coarse.width)
    if radius > 0:
        on = ndimage.binary_dilation(on, structure=np.ones((2 * radius + 1, 2 * radius + 1), dtype=bool))
    fine = np.repeat(np.repeat(on, factor, axis=0), factor, axis=1)[: grid.height, : grid.width]
    return fine & ~grid.occupied


def corridor_path(grid: GridMap, start: int, goal: int, mask: np.ndarray) -> CellPlan | None:
    """Shortest 8-connected path from ``start`` to ``goal`` through the cells
    of ``mask`` (bool, shape (height, width)), by the moves of ``grid``
    (cost 1 or sqrt 2, a diagonal needs both orthogonal cells free on
    ``grid``, whether in the mask or not). None when the mask does not join
    them.

    Only the masked cells enter the graph, so the cost follows the corridor's
    size, not the grid's.
    """
    iy, ix = np.nonzero(mask)
    cells = iy * grid.width + ix
    local = np.full(grid.n_cells, -1, dtype=np.int64)
    local[cells] = np.arange(cells.size)
    if local[start] < 0 or local[goal] < 0:
        return None
    nb = grid.neighbour_table[cells]  # the grid's moves (no corner cutting), then kept inside the mask
    ok = nb >= 0
    ok[ok] = mask.ravel()[nb[ok]]
    rows = np.broadcast_to(np.arange(cells.size)[:, None], nb.shape)[ok]
    data = np.broadcast_to(MOVE_COST[None, :], nb.shape)[ok]
    graph = csr_matrix((data, (rows, local[nb[ok]])), shape=(cells.size, cells.size))
    s, g = int(local[start]), int(local[goal])
    dist, pred = dijkstra(graph, directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return None
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return CellPlan(cells=cells[np.array(path[::-1], dtype=np.int64)])


@dataclass(frozen=True)
class CoarseToFine:
    """Which level answered a :func:`plan_coarse_to_fine` call.

    Attributes
    ----------
    factor : int
        Block side of the coarse grid that gave the route (1: full grid).
    radius : int
        Corridor radius in blocks (0 at factor 1).
    coarse_cells : int
        Free cells of that coarse grid.
    corridor_cells : int
        Fine cells of the corridor searched (0 at factor 1).
    tries : int
        Corridors tried, the answering one included.
    """

    factor: int
    radius: int
    coarse_cells: int
    corridor_cells: int
    tries: int


def plan_coarse_to_fine(grid: GridMap, start: int, goal: int, factor: int,
                        coarse_plan: Callable[[GridMap, int, int], CellPlan]) -> tuple[CellPlan, CoarseToFine]:
    """Plan on a grid coarsened by ``factor``, then draw the route at full
    resolution (module doc, steps 1-4).

    Parameters
    ----------
    grid : GridMap
        The fine grid.
    start, goal : int
        Free fine cells.
    factor : int
        First block side to try (1: plan on ``grid`` directly).
    coarse_plan : callable
        ``coarse_plan(coarse_grid, coarse_start, coarse_goal) -> CellPlan``,
        the search to run at each level (raises PlanningError when it finds
        no path).

    Returns
    -------
    (CellPlan, CoarseToFine)
        The fine path, with ``iterations``, ``best_iteration`` and the
        histories of the coarse search that gave its route (histories in
        coarse cells), and which level answered.

    Raises
    ------
    PlanningError
        What ``coarse_plan`` raises on the full grid, where every coarser
        level failed.
    """
    k = int(factor)
    tries = 0
    while k > 1:
        coarse = coarsen(grid, k)
        cs, cg = block_of(grid, start, k, coarse), block_of(grid, goal, k, coarse)
        try:
            cp = coarse_plan(coarse, cs, cg)
        except PlanningError as exc:
            if exc.code != ErrorCode.NO_VALID_PATH:
                raise
            cp = None  # blocks too coarse for any route (a free cell with no free neighbour block)
        if cp is not None:
            for radius in CORRIDOR_RADII:
                tries += 1
                mask = _corridor_mask(grid, coarse, cp.cells, k, radius)
                fine = corridor_path(grid, start, goal, mask)
                if fine is not None:
                    fine = replace(cp, cells=fine.cells)  # the coarse search's record, the fine cells
                    level = CoarseToFine(factor=k, radius=radius, coarse_cells=int(coarse.free_flat.sum()),
                                         corridor_cells=int(mask.sum()), tries=tries)
                    return fine, level
        k //= 2
    cp = coarse_plan(grid, start, goal)
    return cp, CoarseToFine(factor=1, radius=0, coarse_cells=int(grid.free_flat.sum()),
                            corridor_cells=0, tries=tries + 1)
