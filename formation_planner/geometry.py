"""Grid-path geometry: straight runs on the 8-connected grid and the
geometric shortening of a cell path (no search over the map).

:func:`shorten_path` is the path improvement of the improved ACO
(:mod:`formation_planner.aco`, ``AcoParams.improve``): it looks only at the
path's own cells and at straight octile runs between them, whose freeness is
read in O(1) from :func:`ray_table`.
"""

from __future__ import annotations

import weakref

import numpy as np
from numpy.typing import ArrayLike

from agv_common.grid import MOVES, GridMap

__all__ = ["ray_table", "shorten_path"]

#: Column of :data:`~agv_common.grid.MOVES` of the move (dx, dy), at [dx + 1, dy + 1]; -1 for (0, 0).
_MOVE_INDEX = np.full((3, 3), -1, dtype=np.int64)
for _k, (_dx, _dy) in enumerate(MOVES):
    _MOVE_INDEX[_dx + 1, _dy + 1] = _k
_RAYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SHORTEN_MAX_CELLS = 4000  # longer paths skip the octile step (its arrays are n^2)


def ray_table(grid: GridMap) -> np.ndarray:
    """Number of consecutive allowed moves from each cell in each of the 8
    directions (cached per grid).

    Parameters
    ----------
    grid : GridMap

    Returns
    -------
    numpy.ndarray of int64, shape (n_cells, 8)
        Read-only; column k counts repeated moves ``MOVES[k]``.
    """
    rays = _RAYS.get(grid)
    if rays is not None:
        return rays
    table = grid.neighbour_table
    valid = table >= 0
    tgt = np.where(valid, table, 0)
    cols = np.arange(8)[None, :]
    rays = np.zeros(table.shape, dtype=np.int64)
    for _ in range(max(grid.width, grid.height) + 1):
        nxt = np.where(valid, 1 + rays[tgt, cols], 0)
        if np.array_equal(nxt, rays):
            break
        rays = nxt
    rays.setflags(write=False)
    _RAYS[grid] = rays
    return rays


def _run_cells(grid: GridMap, a: int, b: int, diagonal_first: bool) -> np.ndarray:
    """Cells after ``a`` of the octile run a -> b (assumed free)."""
    w = grid.width
    ax, ay, bx, by = a % w, a // w, b % w, b // w
    dx, dy = bx - ax, by - ay
    sx, sy = int(np.sign(dx)), int(np.sign(dy))
    nd = min(abs(dx), abs(dy))
    ns = max(abs(dx), abs(dy)) - nd
    st = sy * w + sx
    ss = sx if abs(dx) > abs(dy) else sy * w
    if diagonal_first:
        steps = [st] * nd + [ss] * ns
    else:
        steps = [ss] * ns + [st] * nd
    return a + np.cumsum(np.asarray(steps, dtype=np.int64))


def shorten_path(grid: GridMap, path: ArrayLike) -> np.ndarray:
    """Shorten a cell path using only its own cells and straight runs.

    1. Cut: from each cell jump to the farthest later path cell that is an
       allowed neighbour (removes detours and loops).
    2. Octile runs: from each anchor, replace the sub-path to the farthest
       later path cell whose obstacle-free octile run (diagonal-first or
       straight-first, no corner cutting) is shorter than the sub-path.
       Freeness is read in O(1) from :func:`ray_table`, for all pairs of
       path cells at once. Paths of more than 4000 cells (after step 1)
       skip this step.

    Parameters
    ----------
    grid : GridMap
    path : array_like of int
        Valid flat cell path (consecutive cells allowed neighbours).

    Returns
    -------
    numpy.ndarray of int64
        A valid path with the same end cells, never longer than the input.
    """
    p = np.asarray(path, dtype=np.int64)
    if p.size < 3:
        return p
    table = grid.neighbour_table
    # 1. neighbour cuts
    pos = {int(c): i for i, c in enumerate(p)}
    out = [int(p[0])]
    i = 0
    while i < p.size - 1:
        j = max([pos.get(c, -1) for c in table[p[i]].tolist()] + [i + 1])
        out.append(int(p[j]))
        i = j
    p = np.asarray(out, dtype=np.int64)
    n = p.size
    if n < 3 or n > _SHORTEN_MAX_CELLS:
        return p
    # 2. octile runs, all pairs (a, b) of path positions
    w = grid.width
    rays = ray_table(grid)
    ix, iy = p % w, p // w
    step = np.where((np.abs(np.diff(ix)) == 1) & (np.abs(np.diff(iy)) == 1), np.sqrt(2.0), 1.0)
    cum = np.concatenate([[0.0], np.cumsum(step)])
    dx = ix[None, :] - ix[:, None]
    dy = iy[None, :] - iy[:, None]
    adx, ady = np.abs(dx), np.abs(dy)
    sx, sy = np.sign(dx), np.sign(dy)
    nd = np.minimum(adx, ady)
    ns = np.maximum(adx, ady) - nd
    wide = adx > ady
    kd = _MOVE_INDEX[sx + 1, sy + 1]
    ks = np.where(wide, _MOVE_INDEX[sx + 1, 1], _MOVE_INDEX[1, sy + 1])
    kd0, ks0 = np.maximum(kd, 0), np.maximum(ks, 0)
    pa = np.broadcast_to(p[:, None], dx.shape)
    st_d = sy * w + sx
    st_s = np.where(wide, sx, sy * w)
    corner_d = np.clip(pa + nd * st_d, 0, grid.n_cells - 1)
    corner_s = np.clip(pa + ns * st_s, 0, grid.n_cells - 1)
    d_ok_a = (nd == 0) | (rays[pa, kd0] >= nd)
    s_ok_a = (ns == 0) | (rays[pa, ks0] >= ns)
    ok_diag_first = d_ok_a & ((ns == 0) | (rays[corner_d, ks0] >= ns))
    ok_straight_first = s_ok_a & ((nd == 0) | (rays[corner_s, kd0] >= nd))
    gain = (cum[None, :] - cum[:, None]) - (ns + np.sqrt(2.0) * nd)
    later = np.arange(n)[None, :] > np.arange(n)[:, None] + 1
    valid = later & (gain > 1e-9) & (ok_diag_first | ok_straight_first)
    far = n - 1 - np.argmax(valid[:, ::-1], axis=1)
    has = valid.any(axis=1)
    res = [p[:1]]
    a = 0
    while a < n - 1:
        if has[a]:
            b = int(far[a])
            res.append(_run_cells(grid, int(p[a]), int(p[b]), bool(ok_diag_first[a, b])))
            a = b
        else:
            res.append(p[a + 1 : a + 2])
            a += 1
    return np.concatenate(res)
