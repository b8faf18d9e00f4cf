"""Path post-processing: line-of-sight checks and greedy shortcutting.

The checks treat the path as a **point** moving along straight segments.
For a robot (or a formation) of nonzero size, inflate the grid first
(:meth:`GridMap.inflate` by the footprint radius) and shortcut on the
inflated grid; shortcutting on the raw grid would let the body clip shelf
corners.
"""

from __future__ import annotations

import numpy as np

from agv_common.errors import ParameterError
from agv_common.grid import GridMap

__all__ = ["segment_cells", "segment_free", "shortcut"]

#: Slack in cell units: a segment passing within this of a cell counts as
#: touching it (guards the corner cases against rounding).
_EPS = 1e-9


def _to_cells(grid: GridMap, p) -> np.ndarray:
    q = np.asarray(p, dtype=float).reshape(-1)
    if q.shape != (2,) or not np.all(np.isfinite(q)):
        raise ParameterError(f"a segment end must be a finite (x, y) point, got {p!r}")
    return (q - np.asarray(grid.origin)) / grid.resolution


def segment_cells(grid: GridMap, p0, p1) -> tuple[np.ndarray, np.ndarray]:
    """Every cell ``(ix, iy)`` whose closed square the closed segment
    ``p0 -> p1`` (world metres) touches: the conservative supercover.

    A segment through a cell corner touches all four cells at that corner,
    and one running along a grid line touches the cells on both sides. The
    cells may lie off the map. Returns two int64 arrays (ix, iy), not sorted
    and possibly with repeats.
    """
    a = _to_cells(grid, p0)
    b = _to_cells(grid, p1)
    d = b - a
    # Walk along the major axis so that each column spans at most three cells.
    major = 0 if abs(d[0]) >= abs(d[1]) else 1
    minor = 1 - major
    am, bm = a[major], b[major]
    lo_m, hi_m = min(am, bm), max(am, bm)
    cols = np.arange(int(np.ceil(lo_m - _EPS)) - 1, int(np.floor(hi_m + _EPS)) + 1, dtype=np.int64)
    # Part of the segment inside each column strip [c, c + 1] on the major axis.
    s0 = np.maximum(cols.astype(float), lo_m)
    s1 = np.minimum(cols + 1.0, hi_m)
    if d[major] == 0.0:  # a single point
        y0 = np.full(cols.shape, a[minor])
        y1 = y0
    else:
        slope = d[minor] / d[major]
        y0 = a[minor] + (s0 - am) * slope
        y1 = a[minor] + (s1 - am) * slope
    ylo = np.minimum(y0, y1) - _EPS
    yhi = np.maximum(y0, y1) + _EPS
    first = np.ceil(ylo).astype(np.int64) - 1
    last = np.floor(yhi).astype(np.int64)
    span = int((last - first).max()) + 1
    offs = np.arange(span, dtype=np.int64)
    rows = first[:, None] + offs[None, :]
    keep = rows <= last[:, None]
    c_all = np.broadcast_to(cols[:, None], rows.shape)[keep]
    r_all = rows[keep]
    if major == 0:
        return c_all, r_all
    return r_all, c_all


def segment_free(grid: GridMap, p0, p1) -> bool:
    """Whether the straight world segment ``p0 -> p1`` stays in free cells.

    Every cell the segment touches (:func:`segment_cells`, supercover
    including corner contacts) must be on the map and free, so a segment
    never slips between two diagonally adjacent obstacles. The robot is a
    point: inflate the grid first for a robot of nonzero size.

    Raises
    ------
    ParameterError
        If an end point is not a finite (x, y).
    """
    ix, iy = segment_cells(grid, p0, p1)
    if ix.size == 0:
        return False
    if (ix.min() < 0) or (iy.min() < 0) or (ix.max() >= grid.width) or (iy.max() >= grid.height):
        return False
    return not bool(grid.occupied[iy, ix].any())


def shortcut(grid: GridMap, points, visible=None) -> np.ndarray:
    """Greedy line-of-sight shortcutting of a world polyline.

    From each kept point, jump to the farthest later point that the
    straight segment reaches through free cells (:func:`segment_free`).
    The first and last points are kept exactly; the result never has more
    points than the input and is never longer. When not even the next point
    is visible (a segment of the input that was not free to begin with) the
    next point is kept, so the input's own segments are the fallback.

    The robot is a point here: for a robot of nonzero size pass the grid
    inflated by its radius (:meth:`GridMap.inflate`).

    Parameters
    ----------
    grid : GridMap
        The (inflated) map.
    points : array_like, shape (k, 2)
        World points in metres, e.g. ``grid.cells_to_world(plan.cells)``.
    visible : callable, optional
        ``visible(p0, p1) -> bool``, a further test every shortcut must pass
        (e.g. a clearance kept along the segment, not only at cell centres).

    Returns
    -------
    numpy.ndarray, shape (m, 2), m <= k
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ParameterError(f"points must have shape (k, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ParameterError("points must be finite")
    k = len(pts)
    if k <= 2:
        return pts.copy()
    keep = [0]
    i = 0
    while i < k - 1:
        nxt = i + 1
        for j in range(k - 1, i + 1, -1):
            if segment_free(grid, pts[i], pts[j]) and (visible is None or visible(pts[i], pts[j])):
                nxt = j
                break
        keep.append(nxt)
        i = nxt
    return pts[keep].copy()
