"""Exact clearance: how far a world point is from the nearest obstacle.

Every occupied cell of a :class:`~agv_common.grid.GridMap` is the *closed*
square ``[x0 + ix*res, x0 + (ix+1)*res] x [y0 + iy*res, y0 + (iy+1)*res]``,
and :func:`clearance` returns the exact Euclidean distance from a point to
the union of those squares (and, optionally, to the map's outer edge) --
unlike :attr:`GridMap.obstacle_distance`, which measures between cell
*centres* and only at cell centres.

Method
------
The nearest point of the occupied set always lies on a square of a
*boundary* cell: an occupied cell with a free 4-neighbour (of the (up to)
four cells around the nearest point, one is free and one occupied, and going
round them some occupied cell has a free 4-neighbour). Their centres go into
a :class:`scipy.spatial.cKDTree`. For a point ``p`` let ``c`` be the nearest
boundary centre and ``s`` the distance from ``p`` to the square of ``c``.
Every square is within ``h*sqrt(2)`` (``h = res/2``) of its centre, so a
square nearer than ``s`` has its centre within ``s + h*sqrt(2)`` of ``p``:
the exact distance is the minimum of the point-to-square distance over the
centres in that ball. The tree of a grid is built once and cached while the
grid lives (a GridMap's occupancy is read-only).

numpy and scipy only.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from agv_common.errors import MapError, check_nonnegative
from agv_common.grid import GridMap

__all__ = ["MapClearance", "clearance", "planning_grid"]

#: grid -> (tree of boundary-cell centres or None, centres (n, 2)); weak so a
#: dropped grid frees its tree.
_TREES: weakref.WeakKeyDictionary[GridMap, tuple[cKDTree | None, np.ndarray]] = weakref.WeakKeyDictionary()


#: Nearest boundary centres looked at first (:func:`clearance`); the ball
#: query runs only for the points whose ball holds more.
_NEAREST_K = 8


def _boundary_tree(grid: GridMap) -> tuple[cKDTree | None, np.ndarray]:
    """KD-tree over the world centres of the occupied cells that have a free
    4-neighbour (cells off the map do not count as free); ``None`` when there
    are none."""
    hit = _TREES.get(grid)
    if hit is not None:
        return hit
    occ = grid.occupied
    free = np.pad(~occ, 1, constant_values=False)
    near_free = free[:-2, 1:-1] | free[2:, 1:-1] | free[1:-1, :-2] | free[1:-1, 2:]
    iy, ix = np.nonzero(occ & near_free)
    x, y = grid.cell_to_world(ix, iy)
    centres = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)]).astype(float)
    tree = cKDTree(centres) if len(centres) else None
    _TREES[grid] = (tree, centres)
    return tree, centres


def _square_distance(p: np.ndarray, c: np.ndarray, half: float) -> np.ndarray:
    """Distance from points ``p`` (n, 2) to the closed axis-aligned squares of
    half-side ``half`` centred at ``c`` (n, 2), pairwise by row."""
    gap = np.maximum(np.abs(p - c) - half, 0.0)
    return np.hypot(gap[:, 0], gap[:, 1])


def _checked(grid: GridMap, points: ArrayLike) -> np.ndarray:
    """``points`` as a finite float array (K, 2), or a MapError."""
    if not isinstance(grid, GridMap):
        raise MapError(f"grid must be a GridMap, got {type(grid).__name__}")
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise MapError(f"points must be a numeric array of shape (K, 2): {exc}") from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise MapError(f"points must have shape (K, 2), got {pts.shape}")
    if not np.isfinite(pts).all():
        bad = int(np.argmax(~np.isfinite(pts).all(axis=1)))
        raise MapError(f"points must be finite; point {bad} is {pts[bad].tolist()}")
    return pts


def _in_free_cell(grid: GridMap, pts: np.ndarray) -> np.ndarray:
    """Per point (K, 2): on the map (``x0 <= x < x1``, ``y0 <= y < y1``) and
    in a free cell; :func:`clearance` is 0 for every other point."""
    x0, x1, y0, y1 = grid.extent
    x, y = pts[:, 0], pts[:, 1]
    on_map = (x >= x0) & (x < x1) & (y >= y0) & (y < y1)
    ix = np.clip(np.floor((x - x0) / grid.resolution).astype(np.int64), 0, grid.width - 1)
    iy = np.clip(np.floor((y - y0) / grid.resolution).astype(np.int64), 0, grid.height - 1)
    return on_map & ~grid.occupied[iy, ix]


def clearance(grid: GridMap, points: ArrayLike, *, border_is_wall: bool = True) -> np.ndarray:
    """Exact distance from world points to the nearest obstacle of a grid.

    Parameters
    ----------
    grid : GridMap
        The map; each occupied cell counts as a closed square of side
        ``grid.resolution``.
    points : array_like of float, shape (K, 2)
        World points ``(x, y)`` in metres (K may be 0).
    border_is_wall : bool, optional
        When True (default) the map's outer edge (the rectangle
        :attr:`GridMap.extent`) is an obstacle too.

    Returns
    -------
    numpy.ndarray of float, shape (K,)
        Distance in metres from each point to the nearest occupied square
        and, when ``border_is_wall``, to the map edge. 0 for a point inside
        (or on the edge of) an occupied cell and for a point off the map
        (``x0 <= x < x1`` and ``y0 <= y < y1`` is on the map, as in
        :meth:`GridMap.contains_world`); ``inf`` on a map with no occupied
        cell when ``border_is_wall`` is False.

    Raises
    ------
    MapError
        If ``grid`` is not a GridMap, ``points`` is not a numeric array of
        shape (K, 2), or a coordinate is not finite.

    Notes
    -----
    Vectorised over the points with a KD-tree of the occupied cells that
    border free space (see the module docstring); a 1000 x 1000 map with
    10,000 points takes a fraction of a second.

    Examples
    --------
    >>> g = GridMap.from_rows(["...", ".#.", "..."])
    >>> clearance(g, [[0.5, 0.5], [1.5, 1.5], [0.0, 1.5]], border_is_wall=False).round(4).tolist()
    [0.7071, 0.0, 1.0]
    """
    pts = _checked(grid, points)
    k = len(pts)
    out = np.zeros(k, dtype=float)
    if k == 0:
        return out
    res = grid.resolution
    x0, x1, y0, y1 = grid.extent
    todo = _in_free_cell(grid, pts)
    if not todo.any():
        return out
    p = pts[todo]

    best = np.full(len(p), np.inf)  # no obstacle: inf
    tree, centres = _boundary_tree(grid)
    if tree is not None:
        half = 0.5 * res
        reach = half * np.sqrt(2.0) * (1.0 + 1e-12) + 1e-12 * res
        # the few nearest centres first: exact wherever the k-th of them lies outside the ball
        k = min(_NEAREST_K, len(centres))
        d_c, near = tree.query(p, k=k)
        near = near.reshape(len(p), k)
        d_c = d_c.reshape(len(p), k)
        gap = np.maximum(np.abs(p[:, None, :] - centres[near]) - half, 0.0)
        sq = np.hypot(gap[..., 0], gap[..., 1])  # (n, k) point-to-square distances
        best = sq.min(axis=1)
        # every square nearer than the nearest centre's has its centre inside this ball
        radius = sq[:, 0] + reach
        rest = np.flatnonzero(d_c[:, -1] <= radius) if k < len(centres) else np.zeros(0, dtype=np.int64)
        if rest.size:  # the ball may hold more centres than the k nearest: all of them
            q = p[rest]
            balls = tree.query_ball_point(q, radius[rest])
            counts = np.fromiter((len(b) for b in balls), dtype=np.int64, count=len(balls))
            cand = np.fromiter((j for b in balls for j in b), dtype=np.int64, count=int(counts.sum()))
            owner = np.repeat(np.arange(len(q)), counts)
            dist = _square_distance(q[owner], centres[cand], half)
            starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
            best[rest] = np.minimum(np.minimum.reduceat(dist, starts), best[rest])
    if border_is_wall:
        edge = np.minimum.reduce([p[:, 0] - x0, x1 - p[:, 0], p[:, 1] - y0, y1 - p[:, 1]])
        best = np.minimum(best, edge)
    out[todo] = best
    return out


class MapClearance:
    """The clearance of one grid as a function of points, with a fast test.

    ``MapClearance(grid)(points)`` is ``clearance(grid, points)``;
    :meth:`at_least` answers ``clearance(grid, points) >= distance`` with
    the same booleans, mostly from a cache.

    Parameters
    ----------
    grid : GridMap
        The map.
    border_is_wall : bool, optional
        As in :func:`clearance` (default True).

    Notes
    -----
    The clearance is 1-Lipschitz (a point moved by ``e`` is at most ``e``
    nearer an obstacle). Each cell is cut into ``k x k`` sub-cells of side
    ``s = resolution / k`` (``k`` the largest of 1..4 that keeps ``s`` at
    0.1 m or more; 1 for cells smaller than that), and the exact clearance of a sub-cell's
    centre, computed the first time a point falls in it, bounds that of
    every point of the sub-cell within ``s / sqrt 2``. Only the points whose
    bounds straddle ``distance`` go through :func:`clearance` themselves. The
    cache (8 bytes per sub-cell: 8 MB for a 1000 x 1000 map) is made at
    the first call.
    """

    def __init__(self, grid: GridMap, *, border_is_wall: bool = True) -> None:
        if not isinstance(grid, GridMap):
            raise MapError(f"grid must be a GridMap, got {type(grid).__name__}")
        self.grid = grid
        self.border_is_wall = bool(border_is_wall)
        self.k = int(min(4, max(1, math.floor(grid.resolution / 0.1 + 1e-9))))
        self.side = grid.resolution / self.k
        # a point's distance to its sub-cell's centre, and the rounding of the exact distances
        self._reach = self.side * np.sqrt(0.5) * (1.0 + 1e-12) + 1e-9 * max(1.0, grid.resolution)
        self._cache: np.ndarray | None = None  # (k * height, k * width) centre clearances, NaN: not yet

    def __call__(self, points: ArrayLike) -> np.ndarray:
        """:func:`clearance` of the grid at ``points`` (K, 2)."""
        return clearance(self.grid, points, border_is_wall=self.border_is_wall)

    def at_least(self, points: ArrayLike, distance: float) -> np.ndarray:
        """``self(points) >= distance``, element by element (bool, (K,)).

        Raises
        ------
        MapError
            As :func:`clearance`, or if ``distance`` is not finite.
        """
        g = self.grid
        pts = _checked(g, points)
        need = float(distance)
        if not np.isfinite(need):
            raise MapError(f"distance must be finite, got {distance!r}")
        if need <= 0.0:
            return np.ones(len(pts), dtype=bool)  # every clearance is >= 0
        x0, _, y0, _ = g.extent
        x, y = pts[:, 0], pts[:, 1]
        k = self.k
        sx = np.clip(np.floor((x - x0) / self.side).astype(np.int64), 0, k * g.width - 1)
        sy = np.clip(np.floor((y - y0) / self.side).astype(np.int64), 0, k * g.height - 1)
        free = _in_free_cell(g, pts)  # else the clearance is 0 < need
        if self._cache is None:
            self._cache = np.full((k * g.height, k * g.width), np.nan)
        c = self._cache[sy, sx]
        todo = free & np.isnan(c)
        if todo.any():
            cells = np.unique(sy[todo] * (k * g.width) + sx[todo])
            cy, cx = np.divmod(cells, k * g.width)
            centres = np.column_stack([x0 + (cx + 0.5) * self.side, y0 + (cy + 0.5) * self.side])
            self._cache[cy, cx] = self(centres)
            c = self._cache[sy, sx]
        out = free & (c - self._reach >= need)
        unsure = free & ~out & (c + self._reach >= need)
        if unsure.any():
            out[unsure] = self(pts[unsure]) >= need
        return out


def planning_grid(grid: GridMap, radius_m: float, obstacles: ArrayLike | None = None) -> GridMap:
    """The planner's grid for a clearance ``radius_m``: a free cell stays free
    when its centre lies at least ``radius_m`` from every occupied cell (as a
    square), from the map's edge (exact, :func:`clearance` at every free
    cell's centre) and from every point of ``obstacles`` (M, 2) (world
    points the map does not show, e.g. scan returns; a cell holding one is
    blocked at any radius).

    Paths run through cell centres, so a path of moves between neighbouring
    free cells keeps ``radius_m`` at its vertices; on a map whose cells are
    as wide as the aisle (a 2 m door of one 2 m cell) the door stays open
    for an AGV that fits through its middle, which a whole-cell rule (every
    point of the cell at least ``radius_m`` away) would close.

    Raises
    ------
    MapError
        If ``radius_m`` is negative or not finite.
    """
    r = check_nonnegative("clearance radius", radius_m, error=MapError)
    obs = np.zeros((0, 2)) if obstacles is None else np.asarray(obstacles, dtype=float).reshape(-1, 2)
    if not np.isfinite(obs).all():
        raise MapError("obstacle points must be finite")
    blocked = grid.occupied.copy()
    if obs.size:  # the cells the points lie in
        ix = np.floor((obs[:, 0] - grid.origin[0]) / grid.resolution).astype(np.int64)
        iy = np.floor((obs[:, 1] - grid.origin[1]) / grid.resolution).astype(np.int64)
        on = (ix >= 0) & (ix < grid.width) & (iy >= 0) & (iy < grid.height)
        blocked[iy[on], ix[on]] = True
    if r == 0.0:
        return GridMap(blocked, grid.resolution, grid.origin)
    free = np.flatnonzero(~blocked.ravel())
    if free.size:
        centres = grid.cells_to_world(free)
        c = _centre_clearance(grid, free, centres, r)
        if obs.size:
            c = np.minimum(c, cKDTree(obs).query(centres)[0])
        blocked.ravel()[free[c < r - 1e-9]] = True
    return GridMap(blocked, grid.resolution, grid.origin)


def _centre_clearance(grid: GridMap, free: np.ndarray, centres: np.ndarray, r: float) -> np.ndarray:
    """:func:`clearance` at the centres of the free cells ``free`` (flat), as
    far as the test ``>= r`` needs it: exact wherever it decides the test.

    The Euclidean distance transform gives each centre's distance ``d`` to
    the nearest occupied cell's *centre*; the nearest occupied *square* lies
    between ``d - half sqrt 2`` and ``d - half`` away (``half`` the half
    cell). Only the centres whose bounds straddle ``r`` go through the exact
    KD-tree query, a thin band along the obstacles: on a 1000 x 1000 map
    this is seconds faster than querying every cell."""
    half = 0.5 * grid.resolution
    d = grid.obstacle_distance.ravel()[free]
    x0, x1, y0, y1 = grid.extent
    edge = np.minimum.reduce([centres[:, 0] - x0, x1 - centres[:, 0], centres[:, 1] - y0, y1 - centres[:, 1]])
    c = np.minimum(d - half, edge)  # an upper bound, exact where it is below r ...
    unsure = (d - half * np.sqrt(2.0) < r + 1e-9) & (c >= r - 1e-9)  # ... or where the lower bound clears r
    if unsure.any():
        c[unsure] = clearance(grid, centres[unsure])
    return c
