"""The exact reference planners: 8-connected A* and scipy Dijkstra.

Both use the moves of :attr:`GridMap.neighbour_table` (straight cost 1,
diagonal sqrt(2), no corner cutting), so their lengths are the true optima
that the heuristic planners (APF, ACO) are measured against. Lengths are in
cells; multiply by ``grid.resolution`` for metres.
"""

from __future__ import annotations

import heapq
import weakref

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import MOVE_COST, SQRT2, GridMap
from formation_planner.cellplan import CellPlan

__all__ = ["astar", "distance_field", "dijkstra_path", "grid_graph"]

# Per-grid caches (GridMap is immutable, so they never go stale).
_ADJ_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_GRAPH_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_COSTS = [float(c) for c in MOVE_COST]


def _check_cell(grid: GridMap, cell, which: str) -> int:
    off = ErrorCode.START_OUTSIDE_MAP if which == "start" else ErrorCode.GOAL_OUTSIDE_MAP
    occ = ErrorCode.START_OCCUPIED if which == "start" else ErrorCode.GOAL_OCCUPIED
    try:
        c = int(cell)
    except (TypeError, ValueError):
        raise PlanningError(off, f"{which} cell {cell!r} is not a flat cell index") from None
    if c != cell or not 0 <= c < grid.n_cells:
        raise PlanningError(off, f"{which} cell {cell!r} is not on the {grid.width} x {grid.height} map")
    if grid.occupied.flat[c]:
        ix, iy = c % grid.width, c // grid.width
        raise PlanningError(occ, f"{which} cell ({ix}, {iy}) is occupied")
    return c


def _table_lists(grid: GridMap) -> list[list[int]]:
    """The neighbour table as nested lists of plain ints, for a fast Python A*."""
    rows = _ADJ_CACHE.get(grid)
    if rows is None:
        rows = grid.neighbour_table.tolist()
        _ADJ_CACHE[grid] = rows
    return rows


def _walled_off(grid: GridMap, start: int, goal: int) -> PlanningError:
    w = grid.width
    return PlanningError(
        ErrorCode.NO_VALID_PATH,
        f"goal cell ({goal % w}, {goal // w}) is walled off from start cell "
        f"({start % w}, {start // w}): no 8-connected path without corner cutting",
    )


def astar(grid: GridMap, start: int, goal: int) -> CellPlan:
    """Optimal 8-connected A* with the octile heuristic.

    Parameters
    ----------
    grid : GridMap
        The map (inflate it first for a robot of nonzero size).
    start, goal : int
        Flat cell indices of free cells.

    Returns
    -------
    CellPlan
        ``cells`` from start to goal inclusive; its length
        (:meth:`GridMap.path_length_cells`) is the optimum. Ties in ``f``
        are broken by smaller heuristic, then smaller cell index, so the
        result is deterministic.

    Raises
    ------
    PlanningError
        NO_VALID_PATH (208) when the goal is walled off; START/GOAL_OUTSIDE_MAP
        or START/GOAL_OCCUPIED for a bad start or goal index.
    """
    s = _check_cell(grid, start, "start")
    g = _check_cell(grid, goal, "goal")
    if s == g:
        return CellPlan(cells=np.array([s], dtype=np.int64))
    table = _table_lists(grid)
    costs = _COSTS
    w = grid.width
    gx, gy = g % w, g // w
    k_diag = SQRT2 - 2.0  # octile: dx + dy + (sqrt2 - 2) * min(dx, dy)

    def h(c: int) -> float:
        dx = abs(c % w - gx)
        dy = abs(c // w - gy)
        return dx + dy + k_diag * (dx if dx < dy else dy)

    inf = float("inf")
    n_cells = grid.n_cells
    best_g = [inf] * n_cells
    parent = [-1] * n_cells
    closed = bytearray(n_cells)
    best_g[s] = 0.0
    h0 = h(s)
    heap = [(h0, h0, s)]
    push, pop = heapq.heappush, heapq.heappop
    while heap:
        _, _, c = pop(heap)
        if closed[c]:
            continue
        if c == g:
            break
        closed[c] = 1
        gc = best_g[c]
        row = table[c]
        for k in range(8):
            n = row[k]
            if n < 0 or closed[n]:
                continue
            ng = gc + costs[k]
            if ng < best_g[n] - 1e-12:
                best_g[n] = ng
                parent[n] = c
                hn = h(n)
                push(heap, (ng + hn, hn, n))
    else:
        raise _walled_off(grid, s, g)
    path = [g]
    while path[-1] != s:
        path.append(parent[path[-1]])
    return CellPlan(cells=np.array(path[::-1], dtype=np.int64))


def grid_graph(grid: GridMap) -> csr_matrix:
    """The move graph of ``grid`` as a sparse (n_cells, n_cells) matrix.

    Entry (i, j) is the cost in cells (1 or sqrt(2)) of the allowed move
    i -> j. The graph is symmetric because every allowed move is allowed
    backwards. Cached per grid.
    """
    graph = _GRAPH_CACHE.get(grid)
    if graph is None:
        table = grid.neighbour_table
        n = grid.n_cells
        ok = table >= 0
        rows = np.broadcast_to(np.arange(n, dtype=np.int64)[:, None], table.shape)[ok]
        cols = table[ok]
        data = np.broadcast_to(MOVE_COST[None, :], table.shape)[ok]
        graph = csr_matrix((data, (rows, cols)), shape=(n, n))
        _GRAPH_CACHE[grid] = graph
    return graph


def distance_field(grid: GridMap, goal: int) -> np.ndarray:
    """Geodesic distance in cells from every cell to ``goal``.

    Dijkstra (scipy.sparse.csgraph) from the goal over :func:`grid_graph`;
    the graph is symmetric, so distance from the goal equals distance to it.

    Returns
    -------
    numpy.ndarray of float, shape (n_cells,)
        ``inf`` at occupied cells and cells that cannot reach the goal.

    Raises
    ------
    PlanningError
        GOAL_OUTSIDE_MAP / GOAL_OCCUPIED for a bad goal index.
    """
    g = _check_cell(grid, goal, "goal")
    dist = dijkstra(grid_graph(grid), directed=True, indices=g)
    return np.asarray(dist, dtype=float)


def dijkstra_path(grid: GridMap, start: int, goal: int) -> CellPlan:
    """Shortest path by scipy's Dijkstra with predecessors (the baseline a
    scipy user would reach for). Same moves and optimum as :func:`astar`.

    Raises
    ------
    PlanningError
        As :func:`astar`.
    """
    s = _check_cell(grid, start, "start")
    g = _check_cell(grid, goal, "goal")
    if s == g:
        return CellPlan(cells=np.array([s], dtype=np.int64))
    dist, pred = dijkstra(grid_graph(grid), directed=True, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        raise _walled_off(grid, s, g)
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return CellPlan(cells=np.array(path[::-1], dtype=np.int64))
