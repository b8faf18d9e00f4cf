"""The occupancy grid every planner works on.

Conventions (REP-103, and Nav2's ``nav_msgs/OccupancyGrid``):

* ``occupied[iy, ix]`` with ``iy = 0`` the **bottom** row, the one whose lower
  edge lies at ``origin[1]``; ``ix = 0`` the left column at ``origin[0]``.
  (Moving AI files have row 0 at the *top*; :mod:`formation_planner.maps`
  flips them on load.)
* A cell's world point is its centre: ``x = origin_x + (ix + 0.5) * res``.
* A flat cell index is ``iy * width + ix`` (row-major, as in OccupancyGrid).
* Moves are 8-connected: straight cost 1 cell, diagonal sqrt(2), and a
  diagonal move needs both orthogonal neighbours free (no corner cutting).
  Every path length is therefore ``(a + b*sqrt(2)) * resolution``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import ndimage

from agv_common.errors import MapError, check_nonnegative

__all__ = ["GridMap", "MOVES", "MOVE_COST", "SQRT2"]

SQRT2 = float(np.sqrt(2.0))

#: The eight moves as (dx, dy) in cells; straight moves first.
MOVES = np.array(
    [(1, 0), (0, 1), (-1, 0), (0, -1), (1, 1), (-1, 1), (-1, -1), (1, -1)],
    dtype=np.int64,
)
#: Cost of each move in cells.
MOVE_COST = np.array([1.0, 1.0, 1.0, 1.0, SQRT2, SQRT2, SQRT2, SQRT2])


@dataclass(frozen=True, eq=False)
class GridMap:
    """A 2-D occupancy grid with world <-> cell transforms.

    Parameters
    ----------
    occupied : array_like of bool, shape (height, width)
        True where a cell is blocked. Row 0 is the bottom row.
    resolution : float, optional
        Cell side in metres (default 1.0).
    origin : tuple of float, optional
        World (x, y) in metres of the lower-left corner of cell (0, 0)
        (default (0.0, 0.0)).

    Raises
    ------
    MapError
        If the array is not 2-D and non-empty, or resolution/origin are not
        finite and positive.
    """

    occupied: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        occ = np.array(self.occupied, dtype=bool, copy=True)
        if occ.ndim != 2 or occ.size == 0:
            raise MapError(f"occupancy must be a non-empty 2-D array, got shape {occ.shape}")
        occ.setflags(write=False)
        res = float(self.resolution)
        if not np.isfinite(res) or res <= 0.0:
            raise MapError(f"resolution must be a finite number > 0, got {self.resolution!r}")
        org = tuple(float(v) for v in self.origin)
        if len(org) != 2 or not all(np.isfinite(org)):
            raise MapError(f"origin must be two finite numbers (x, y), got {self.origin!r}")
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "origin", org)

    # ------------------------------------------------------------------ sizes
    @property
    def height(self) -> int:
        """Number of rows (cells along y)."""
        return int(self.occupied.shape[0])

    @property
    def width(self) -> int:
        """Number of columns (cells along x)."""
        return int(self.occupied.shape[1])

    @property
    def n_cells(self) -> int:
        """Total number of cells."""
        return int(self.occupied.size)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """The map rectangle in world metres as ``(x0, x1, y0, y1)``.

        ``(x0, y0)`` is :attr:`origin` (the lower-left corner of cell (0, 0))
        and ``x1 = x0 + width * resolution``, ``y1 = y0 + height * resolution``
        the far edges; a world point is on the map when ``x0 <= x < x1`` and
        ``y0 <= y < y1`` (see :meth:`contains_world`). The order is the one
        matplotlib's ``imshow(..., origin="lower", extent=grid.extent)``
        expects (left, right, bottom, top).
        """
        x0, y0 = self.origin
        return x0, x0 + self.width * self.resolution, y0, y0 + self.height * self.resolution

    @property
    def free_flat(self) -> np.ndarray:
        """Boolean free mask over flat indices, shape (n_cells,)."""
        return ~self.occupied.ravel()

    # ------------------------------------------------------------- transforms
    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """Cell ``(ix, iy)`` containing world point (x, y); may be off the map."""
        ix = int(np.floor((float(x) - self.origin[0]) / self.resolution))
        iy = int(np.floor((float(y) - self.origin[1]) / self.resolution))
        return ix, iy

    def cell_to_world(self, ix, iy) -> tuple:
        """World centre of cell(s) ``(ix, iy)``; works on scalars and arrays."""
        x = self.origin[0] + (np.asarray(ix, dtype=float) + 0.5) * self.resolution
        y = self.origin[1] + (np.asarray(iy, dtype=float) + 0.5) * self.resolution
        if np.ndim(x) == 0:
            return float(x), float(y)
        return x, y

    def in_bounds(self, ix: int, iy: int) -> bool:
        """Whether cell (ix, iy) lies on the map."""
        return 0 <= ix < self.width and 0 <= iy < self.height

    def contains_world(self, x: float, y: float) -> bool:
        """Whether world point (x, y) lies on the map (finite and inside)."""
        if not (np.isfinite(x) and np.isfinite(y)):
            return False
        return self.in_bounds(*self.world_to_cell(x, y))

    def is_free(self, ix: int, iy: int) -> bool:
        """Whether cell (ix, iy) is on the map and not occupied."""
        return self.in_bounds(ix, iy) and not bool(self.occupied[iy, ix])

    def index(self, ix, iy):
        """Flat index of cell(s) (ix, iy)."""
        return np.asarray(iy) * self.width + np.asarray(ix)

    def unravel(self, idx) -> tuple[np.ndarray, np.ndarray]:
        """Cell (ix, iy) arrays of flat index/indices ``idx``."""
        idx = np.asarray(idx)
        return idx % self.width, idx // self.width

    def cells_to_world(self, idx) -> np.ndarray:
        """World centres, shape (k, 2), of the flat indices ``idx``."""
        ix, iy = self.unravel(np.asarray(idx, dtype=np.int64).ravel())
        x, y = self.cell_to_world(ix, iy)
        return np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])

    # ------------------------------------------------------------ structure
    @cached_property
    def neighbour_table(self) -> np.ndarray:
        """Allowed successors of every cell, shape (n_cells, 8), int64.

        Column k holds the flat index reached by ``MOVES[k]`` from the cell,
        or -1 when the move leaves the map, enters an occupied cell or cuts a
        corner. Rows of occupied cells are all -1.
        """
        h, w = self.occupied.shape
        free = np.pad(~self.occupied, 1, constant_values=False)
        iy, ix = np.mgrid[0:h, 0:w]
        table = np.full((h * w, 8), -1, dtype=np.int64)
        here = free[1:-1, 1:-1].ravel()
        for k, (dx, dy) in enumerate(MOVES):
            ok = here & free[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w].ravel()
            if dx != 0 and dy != 0:  # no corner cutting
                ok &= free[1 : 1 + h, 1 + dx : 1 + dx + w].ravel()
                ok &= free[1 + dy : 1 + dy + h, 1 : 1 + w].ravel()
            target = ((iy + dy) * w + (ix + dx)).ravel()
            table[ok, k] = target[ok]
        table.setflags(write=False)
        return table

    @cached_property
    def components(self) -> np.ndarray:
        """Label of the connected free region of every cell, flat (n_cells,),
        int64; 0 at occupied cells, 1, 2, ... for the regions.

        Two free cells have a path between them (by the moves of
        :attr:`neighbour_table`) exactly when their labels are equal. With no
        corner cutting, a diagonal move needs both orthogonal neighbours free,
        so it joins only cells that are already 4-connected: the regions are
        the 4-connected components of the free cells
        (:func:`scipy.ndimage.label` with its default cross structure).
        """
        labels, _ = ndimage.label(~self.occupied)
        flat = labels.ravel().astype(np.int64)
        flat.setflags(write=False)
        return flat

    def connected(self, a: int, b: int) -> bool:
        """True when free cells ``a`` and ``b`` (flat indices) have a path
        between them (:attr:`components`); False when either is occupied."""
        la, lb = int(self.components[int(a)]), int(self.components[int(b)])
        return la != 0 and la == lb

    @cached_property
    def obstacle_distance(self) -> np.ndarray:
        """Distance in metres from each cell centre to the nearest occupied
        cell centre, shape (height, width); ``inf`` on a map with no obstacle.
        Occupied cells hold 0."""
        if not self.occupied.any():
            return np.full(self.occupied.shape, np.inf)
        return ndimage.distance_transform_edt(~self.occupied) * self.resolution

    def inflate(self, radius_m: float) -> GridMap:
        """A new grid whose obstacles grow by ``radius_m`` metres.

        A free cell becomes occupied when its centre lies within ``radius_m``
        of an occupied cell's centre. ``radius_m = 0`` returns a copy.

        Raises
        ------
        MapError
            If ``radius_m`` is negative or not finite.
        """
        r = check_nonnegative("inflation radius", radius_m, error=MapError)
        if r == 0.0 or not self.occupied.any():
            return GridMap(self.occupied, self.resolution, self.origin)
        grown = self.obstacle_distance <= r + 1e-9
        return GridMap(grown, self.resolution, self.origin)

    def path_length_cells(self, idx) -> float:
        """Length in cells of a path given as flat indices (consecutive cells
        must be 8-neighbours)."""
        idx = np.asarray(idx, dtype=np.int64)
        if idx.size < 2:
            return 0.0
        ix, iy = self.unravel(idx)
        dx = np.abs(np.diff(ix))
        dy = np.abs(np.diff(iy))
        return float(np.sum(np.where((dx == 1) & (dy == 1), SQRT2, dx + dy)))

    @classmethod
    def from_rows(cls, rows: list[str], resolution: float = 1.0,
                  origin: tuple[float, float] = (0.0, 0.0), blocked: str = "@OTW#") -> GridMap:
        """Build a grid from text rows written top row first (as a map is
        drawn); characters in ``blocked`` are occupied. Handy in tests."""
        if not rows or len({len(r) for r in rows}) != 1:
            raise MapError("rows must be non-empty and of equal length")
        occ = np.array([[c in blocked for c in r] for r in rows], dtype=bool)[::-1]
        return cls(occ, resolution, origin)
