"""The exact reference planners: 8-connected A* and scipy Dijkstra.

Both use the moves of :attr:`GridMap.neighbour_table` (straight cost 1,
diagonal sqrt(2), no corner cutting), so their lengths are the true optima
that the heuristic planners (APF, ACO) are measured against. Lengths are in
cells; multiply by ``grid.resolution`` for metres.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agv_common.errors import ErrorCode, PlanningError
from agv_common.grid import MOVE_COST, SQRT2, GridMap
from formation_planner.cellplan import CellPlan
from formation_planner.multilevel import block_of, coarsen, corridor_path

__all__ = ["astar", "dijkstra_path", "distance_field", "grid_graph", "landmarks", "octile", "prepare"]

# Per-grid caches (GridMap is immutable, so they never go stale).
_ROWS_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_GRAPH_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_LANDMARK_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

#: Grids with more cells than this are searched by :func:`_landmark_search`
#: (the octile heuristic alone opens about half of a warehouse floor).
LANDMARK_MIN_CELLS = 1 << 13
#: Landmarks per grid: their distance fields cost 4 bytes per cell each.
N_LANDMARKS = 8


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


def _walled_off(grid: GridMap, start: int, goal: int) -> PlanningError:
    w = grid.width
    return PlanningError(
        ErrorCode.NO_VALID_PATH,
        f"goal cell ({goal % w}, {goal // w}) is walled off from start cell "
        f"({start % w}, {start // w}): no 8-connected path without corner cutting",
    )


def octile(grid: GridMap, goal: int) -> np.ndarray:
    """Octile distance in cells from every cell to ``goal``, shape (n_cells,):
    ``max(dx, dy) + (sqrt(2) - 1) * min(dx, dy)``, the exact length on an
    empty 8-connected grid and so a consistent A* heuristic on any."""
    ix, iy = grid.unravel(np.arange(grid.n_cells))
    gx, gy = grid.unravel(goal)
    dx, dy = np.abs(ix - gx), np.abs(iy - gy)
    return np.maximum(dx, dy) + (SQRT2 - 1.0) * np.minimum(dx, dy)


#: Largest reduced cost of one move: its cost (<= sqrt 2) plus the most the
#: octile heuristic changes across it (<= sqrt 2).
_MAX_REDUCED_STEP = 2.0 * SQRT2


def astar(grid: GridMap, start: int, goal: int) -> CellPlan:
    """Optimal 8-connected A* with the octile heuristic, in compiled code.

    A* with a consistent heuristic ``h`` settles cells in the order in which
    Dijkstra's algorithm settles them on the *reduced* costs
    ``w(u, v) + h(v) - h(u) >= 0``, and a cell's reduced distance is its
    true distance plus ``h(cell) - h(start)`` (the standard equivalence,
    e.g. Edelkamp & Schroedl, *Heuristic Search*, 2012, sec. 2.2). So this
    runs scipy's Dijkstra on the reduced costs of :func:`grid_graph` with a
    distance ``limit``: only cells whose reduced distance is within it (the
    cells A* would open with ``f`` below the limit plus ``h(start)``) are
    searched. The first limit comes from the exact distance on a coarse copy
    of the grid (:func:`_first_limit`); it doubles until the goal is reached,
    each try costing at most one Dijkstra over the cells it opens. A goal in
    another free region than the start (:attr:`GridMap.components`) is
    refused before any search.

    On grids of more than :data:`LANDMARK_MIN_CELLS` cells the search is
    :func:`_landmark_search` instead: the octile heuristic is weak in aisles
    (it opens about half of a warehouse floor), and the lower bounds of
    :func:`landmarks` (the ALT heuristic, Goldberg & Harrelson, SODA 2005)
    bound the search to a band round the optimal routes. The first query
    on such a grid pays for the landmarks' distance fields (:func:`prepare`
    builds them ahead).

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
        (:meth:`GridMap.path_length_cells`) is the optimum. Among several
        optimal paths the one scipy's predecessors give is returned
        (deterministic for a given grid and query).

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
    if not grid.connected(s, g):
        raise _walled_off(grid, s, g)
    if grid.n_cells > LANDMARK_MIN_CELLS:
        return _landmark_search(grid, s, g)
    graph = grid_graph(grid)
    h = octile(grid, g)
    reduced = graph.data + h[graph.indices] - h[_edge_sources(grid)]
    np.maximum(reduced, 0.0, out=reduced)  # >= 0 in exact arithmetic (h is consistent)
    # explicit zeros stay edges in scipy.sparse.csgraph (a move straight at the goal costs 0 here)
    rgraph = csr_matrix((reduced, graph.indices, graph.indptr), shape=graph.shape)
    limit = _first_limit(grid, s, g, float(h[s]))
    while True:  # ends: the goal is reachable (checked above), and the limit doubles
        dist, pred = dijkstra(rgraph, directed=True, indices=s, return_predecessors=True, limit=limit)
        if np.isfinite(dist[g]):
            break
        limit *= 2.0
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    return CellPlan(cells=np.array(path[::-1], dtype=np.int64))


def landmarks(grid: GridMap) -> np.ndarray:
    """Distance fields of :data:`N_LANDMARKS` landmark cells, cached per grid.

    The landmarks are spread by farthest-point selection over the largest
    free region: the first is the cell farthest from that region's first
    cell, each next one the cell farthest from that cell and all landmarks
    chosen so far (the largest distance to the nearest of them). By the
    triangle inequality ``|d(L, u) - d(L, v)|`` is a lower bound of
    ``d(u, v)`` for every landmark ``L`` (the ALT bound).

    Returns
    -------
    numpy.ndarray of float32, shape (N_LANDMARKS, n_cells)
        Distance in cells from each landmark; ``inf`` outside its region
        and at occupied cells. float32 halves the memory; :func:`_landmark_search`
        allows for its rounding.
    """
    fields = _LANDMARK_CACHE.get(grid)
    if fields is not None:
        return fields
    graph = grid_graph(grid)
    free = np.flatnonzero(grid.free_flat)
    fields = np.full((N_LANDMARKS, grid.n_cells), np.inf, dtype=np.float32)
    if free.size:
        comp = grid.components[free]
        region = int(np.bincount(comp).argmax())
        d = dijkstra(graph, directed=True, indices=int(free[comp == region][0]))
        nearest = np.where(np.isfinite(d), d, -1.0)  # distance to the nearest chosen cell (-1: unreachable)
        for k in range(N_LANDMARKS):
            cell = int(np.argmax(nearest))
            d = dijkstra(graph, directed=True, indices=cell)
            fields[k] = d
            np.minimum(nearest, np.where(np.isfinite(d), d, -1.0), out=nearest)
    _LANDMARK_CACHE[grid] = fields
    return fields


def _lower_bound(grid: GridMap, cell: int, fields: np.ndarray) -> np.ndarray:
    """A lower bound of the distance from ``cell`` to every cell, flat float32:
    the larger of the octile distance and the landmarks' ALT bound; ``inf``
    at cells no landmark that reaches ``cell`` reaches (other regions)."""
    cx, cy = cell % grid.width, cell // grid.width
    dx = np.abs(np.arange(grid.width, dtype=np.float32) - cx)[None, :]
    dy = np.abs(np.arange(grid.height, dtype=np.float32) - cy)[:, None]
    bound = (np.maximum(dx, dy) + np.float32(SQRT2 - 1.0) * np.minimum(dx, dy)).ravel()
    here = fields[:, cell]
    use = fields[np.isfinite(here)]
    if use.shape[0]:
        np.maximum(bound, np.abs(use - here[np.isfinite(here), None]).max(axis=0), out=bound)
    return bound


def _landmark_search(grid: GridMap, s: int, g: int) -> CellPlan:
    """Exact shortest path by Dijkstra on the cells that could lie on a route
    of length at most ``U``: those whose lower bound ``lb(s, v) + lb(v, g)``
    (:func:`_lower_bound`) is within ``U``.

    Why it is exact: every cell of an optimal route of length ``L* <= U``
    passes that test, so if the search finds a route of length ``<= U`` it
    is optimal. ``U`` starts two cells above ``lb(s, g)``; a route longer
    than ``U`` is an upper bound of ``L*`` and becomes the next ``U`` (then
    the optimum is inside), and a band that does not join start and goal
    widens fourfold. The caller has checked that the goal is reachable.
    """
    fields = landmarks(grid)
    f = _lower_bound(grid, s, fields)
    f += _lower_bound(grid, g, fields)
    free = grid.free_flat
    limit = float(f[s]) + 2.0
    while True:  # ends: the band grows to the whole region, where the route is found
        slack = 1e-3 + 1e-6 * limit  # f is float32: allow for its rounding
        band = (f <= limit + slack) & free
        route = corridor_path(grid, s, g, band.reshape(grid.height, grid.width))
        if route is None:
            limit = float(f[s]) + 4.0 * (limit - float(f[s]))
            continue
        length = grid.path_length_cells(route.cells)
        if length <= limit:
            return route
        limit = length


#: Cells of the coarse copy that :func:`_first_limit` estimates the optimum on.
_GUESS_CELLS = 4096


def _first_limit(grid: GridMap, s: int, g: int, h_s: float) -> float:
    """A first distance limit for :func:`astar`: the detour ``opt - h(start)``
    estimated on the grid coarsened to about :data:`_GUESS_CELLS` cells
    (:func:`formation_planner.multilevel.coarsen`, a block free when any
    of its cells is; the coarse optimum times the block side estimates
    ``opt`` to about a block per turn), plus a fifth and two blocks; an
    eighth of ``h(start)`` on small grids, or where the coarse copy finds no
    path."""
    floor = 4.0 * _MAX_REDUCED_STEP
    k = math.ceil(math.sqrt(grid.n_cells / _GUESS_CELLS))
    if k < 4:
        return max(floor, h_s / 8.0)
    coarse = coarsen(grid, k)
    cs, cg = block_of(grid, s, k, coarse), block_of(grid, g, k, coarse)
    d = float(dijkstra(grid_graph(coarse), directed=True, indices=cs)[cg])
    if not np.isfinite(d):
        return max(floor, h_s / 8.0)
    return max(floor, 1.2 * (d * k - h_s) + 2.0 * k)


def _edge_sources(grid: GridMap) -> np.ndarray:
    """The source cell of every stored entry of :func:`grid_graph`, cached per grid."""
    rows = _ROWS_CACHE.get(grid)
    if rows is None:
        graph = grid_graph(grid)
        rows = np.repeat(np.arange(graph.shape[0], dtype=np.int64), np.diff(graph.indptr))
        _ROWS_CACHE[grid] = rows
    return rows


def prepare(grid: GridMap) -> None:
    """Build the per-grid tables :func:`astar` and :func:`dijkstra_path` use,
    so that the first query on a map does not pay for them: the move graph,
    and on grids of more than :data:`LANDMARK_MIN_CELLS` cells the
    :func:`landmarks`, else the graph's edge sources (the reduced-cost
    search's). They are cached per grid and freed with it."""
    if grid.n_cells > LANDMARK_MIN_CELLS:
        landmarks(grid)  # builds the move graph first
    else:
        _edge_sources(grid)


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
