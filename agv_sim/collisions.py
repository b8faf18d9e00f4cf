"""Collision tests of the simulator: discs against the grid's walls and the
map edge (:class:`CollisionMap`, built once per grid and radius), and AGV
against AGV resolved to a fixed point (:func:`resolve_agv_contacts`).

The rules (what counts as a contact, why only end poses are checked) are in
:mod:`agv_sim.kinematics`. Pure numpy and scipy (a KD-tree for AGV pairs).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from agv_common.grid import GridMap
from agv_sim.errors import SimParameterError, finite

__all__ = ["Collision", "CollisionKind", "CollisionMap", "agv_overlaps", "as_collision_map",
           "collision_map_for", "resolve_agv_contacts"]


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
        Index of the other AGV for ``kind == "agv"`` (it may be a stopped
        one, e.g. a parked obstacle, see :func:`agv_sim.kinematics.make_state`),
        else None.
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
        r = finite("radius_m", radius_m)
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
        self.x0, self.x1, self.y0, self.y1 = grid.extent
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


def as_collision_map(grid: GridMap | CollisionMap | None, radius_m: float) -> CollisionMap | None:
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


def agv_overlaps(xy: np.ndarray, radius_m: float, rows: np.ndarray | None = None) -> np.ndarray:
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


def resolve_agv_contacts(old_xy: np.ndarray, new_xy: np.ndarray, at_old: np.ndarray,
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
