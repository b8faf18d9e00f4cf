"""The in-memory map every loader returns, and the OccupancyGrid values.

:class:`LoadedMap` holds ``nav_msgs/OccupancyGrid`` values (0 free, 100
occupied, -1 unknown, and 1..99 in Nav2's *scale* / *raw* modes) with row 0
the **bottom** row, the :class:`~agv_common.grid.GridMap` convention.
"""

from __future__ import annotations

import pathlib
from dataclasses import dataclass

import numpy as np

from agv_common.errors import MapError
from agv_common.grid import GridMap

__all__ = ["LoadedMap"]

# OccupancyGrid cell values (nav_msgs/OccupancyGrid)
_FREE, _OCCUPIED, _UNKNOWN = 0, 100, -1


@dataclass(frozen=True, eq=False)
class LoadedMap:
    """A map as read from disk.

    Attributes
    ----------
    values : numpy.ndarray of int8, shape (height, width)
        OccupancyGrid values, row 0 the bottom row; read-only.
    resolution : float
        Cell side in metres.
    origin : tuple of float
        World (x, y) in metres of the lower-left corner of cell (0, 0).
    source : str
        Path of the file the map came from (empty for an in-memory map).
    """

    values: np.ndarray
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    source: str = ""

    def __post_init__(self) -> None:
        vals = np.array(self.values, dtype=np.int8, copy=True)
        if vals.ndim != 2 or vals.size == 0:
            raise MapError(f"map values must be a non-empty 2-D array, got shape {vals.shape}")
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", tuple(float(v) for v in self.origin))

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.values.shape[0])

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.values.shape[1])

    def grid(self, allow_unknown: bool = False, lethal_threshold: int = 100) -> GridMap:
        """The occupancy grid planners work on.

        Parameters
        ----------
        allow_unknown : bool
            When False (default) unknown cells (-1) count as occupied, as in
            Nav2 planners with ``allow_unknown: false``.
        lethal_threshold : int
            A known cell is occupied when its value is at least this (default
            100, Nav2's static layer default); values below count as free.

        Returns
        -------
        GridMap
        """
        thr = int(lethal_threshold)
        if not 1 <= thr <= 100:
            raise MapError(f"lethal_threshold must be in 1..100, got {lethal_threshold!r}")
        vals = self.values
        occ = vals >= thr
        if not allow_unknown:
            occ = occ | (vals < 0)
        return GridMap(occ, self.resolution, self.origin)


def _read_text(path: pathlib.Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MapError(f"map file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MapError(f"cannot read map file {str(path)!r}: {exc}") from None
