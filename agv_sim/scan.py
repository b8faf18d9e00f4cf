"""Simulated 2-D range sensor (a planar lidar at every AGV's centre).

Each scanner sits at its AGV's centre, facing the AGV's yaw, and casts
``ScanConfig.n_beams`` rays in the body frame (x forward, counter-clockwise
positive), with ``sensor_msgs/LaserScan`` semantics:

* **Beam angles.** Beam ``k`` points at ``angle_min + k * angle_increment``
  (body frame), ``k = 0 .. n_beams - 1``, with ``angle_min = -fov / 2``.
  For a full circle (``fov_rad == 2 pi``) the increment is ``fov / n_beams``:
  the beams split the circle evenly, so that the last one
  (``angle_max = pi - increment``) does not repeat the first at ``-pi``. For
  a partial field of view the increment is ``fov / (n_beams - 1)``, so that
  the first and last beams lie on the edges (``angle_max = +fov / 2``).
* **What a ray hits.** The first of: an occupied cell of the map (its exact
  square: the range is where the ray enters the first occupied cell), the
  map's edge (leaving the map is a wall in this simulator, as in
  :mod:`agv_sim.kinematics`), or the circle of any *other* disc (every AGV's
  and every parked obstacle's disc, the scanner's own disc excluded).
* **Ranges (REP 117).** The distance in metres from the scanner to the hit.
  No hit within ``range_max_m`` gives ``+inf``; a hit closer than
  ``range_min_m`` gives ``-inf`` (too close to measure; it cannot happen in
  a valid simulator state while ``range_min_m`` is below the disc radius,
  because nothing may be closer to an AGV's centre than its radius). A
  scanner whose centre is off the map, in an occupied cell or inside another
  disc sees its obstacle at distance 0.
* **Noise.** With a ``numpy.random.Generator``, each finite range gets
  Gaussian noise of standard deviation ``noise_std_m`` and is clipped to
  ``[range_min_m, range_max_m]`` (an infinite range stays infinite). One
  normal draw of shape ``(N, n_beams)`` is taken per scan whatever the scene,
  so a seeded generator gives the same noise for the same sequence of
  scans. Without a generator the ranges are exact.
* **When.** ``period_s`` (sim seconds between scans) is applied by
  :class:`ScanSchedule`: 0 scans at every step; a positive period scans at
  the first step of each period ``[t0 + k period, t0 + (k + 1) period)`` (so
  on average once per period, without drift, on the steps' grid of times).

Method: the walls (the map padded with one ring of occupied cells, which is
the map edge) are traversed with a vectorised grid walk accelerated by a
chessboard distance field (:class:`ScanMap`). A ray in a free cell whose
chessboard distance to the nearest occupied cell is ``d`` crosses the whole
free square of ``2 d - 1`` cells centred on that cell in one iteration: the
exit through that square's faces is computed exactly, so the range to a wall
is the exact ray parameter of a cell face, not a sampled approximation
(rounding only: within 1e-11 m of a brute-force ray-square reference in the
tests, about 1e-13 m measured, at any resolution; a ray that passes within
rounding of a cell corner may be counted in either neighbouring cell).
Iterations run over all rays at once; finished rays drop out. The discs are exact ray-circle intersections
over only the beams inside each disc's angular interval, for the pairs
closer than ``range_max_m + radius`` (a dense distance matrix, or a KD-tree
for large fleets).

Pure numpy and scipy; no randomness except from the generator passed in.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import ndimage
from scipy.spatial import cKDTree

from agv_common.grid import GridMap
from agv_sim.errors import SimParameterError, finite

__all__ = ["ScanConfig", "ScanMap", "ScanSchedule", "scan_map_for", "scan_ranges"]

TWO_PI = 2.0 * math.pi
#: Largest number of beams a scan may have.
MAX_BEAMS = 100_000


@dataclass(frozen=True)
class ScanConfig:
    """Range sensor parameters (see the module docstring for the semantics).

    Parameters
    ----------
    n_beams : int, optional
        Number of beams (default 180); ``2 <= n_beams <= 100000``.
    fov_rad : float, optional
        Field of view in radians (default ``2 pi``, a full circle);
        ``0 < fov_rad <= 2 pi``. A value within 1e-12 of ``2 pi`` counts as a
        full circle.
    range_min_m : float, optional
        Shortest measurable range in metres (default 0.05); ``>= 0``.
    range_max_m : float, optional
        Longest range in metres (default 8.0); ``> range_min_m``.
    noise_std_m : float, optional
        Standard deviation of the Gaussian range noise in metres (default
        0.01); ``>= 0``, 0 for none.
    period_s : float, optional
        Sim seconds between scans (default 0.0: every step); ``>= 0``.

    Raises
    ------
    SimParameterError
        If a value is not finite or out of range (the message names it).
    """

    n_beams: int = 180
    fov_rad: float = TWO_PI
    range_min_m: float = 0.05
    range_max_m: float = 8.0
    noise_std_m: float = 0.01
    period_s: float = 0.0

    def __post_init__(self) -> None:
        n = self.n_beams
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise SimParameterError(f"n_beams must be an int, got {type(n).__name__} {n!r}")
        if not 2 <= int(n) <= MAX_BEAMS:
            raise SimParameterError(f"n_beams must be >= 2 and <= {MAX_BEAMS}, got {n!r}")
        object.__setattr__(self, "n_beams", int(n))
        fov = finite("fov_rad", self.fov_rad)
        if not 0.0 < fov <= TWO_PI + 1e-12:
            raise SimParameterError(f"fov_rad must be > 0 and <= 2 pi, got {self.fov_rad!r}")
        object.__setattr__(self, "fov_rad", TWO_PI if abs(fov - TWO_PI) <= 1e-12 else fov)
        for name in ("range_min_m", "range_max_m", "noise_std_m", "period_s"):
            v = finite(name, getattr(self, name))
            if v < 0.0:
                raise SimParameterError(f"{name} must be >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if not self.range_max_m > self.range_min_m:
            raise SimParameterError(f"range_max_m must be > range_min_m = {self.range_min_m}, "
                                    f"got {self.range_max_m!r}")

    @property
    def full_circle(self) -> bool:
        """The beams cover the whole circle (``fov_rad == 2 pi``)."""
        return self.fov_rad == TWO_PI

    @property
    def angle_min_rad(self) -> float:
        """Body-frame angle of beam 0, ``-fov / 2`` (LaserScan ``angle_min``)."""
        return -0.5 * self.fov_rad

    @property
    def angle_increment_rad(self) -> float:
        """Angle between beams: ``fov / n_beams`` for a full circle, else
        ``fov / (n_beams - 1)`` (LaserScan ``angle_increment``)."""
        return self.fov_rad / (self.n_beams if self.full_circle else self.n_beams - 1)

    @property
    def angle_max_rad(self) -> float:
        """Body-frame angle of the last beam (LaserScan ``angle_max``)."""
        return self.angle_min_rad + (self.n_beams - 1) * self.angle_increment_rad

    def beam_angles(self) -> np.ndarray:
        """Body-frame angle of every beam, shape (n_beams,)."""
        return self.angle_min_rad + np.arange(self.n_beams) * self.angle_increment_rad

    def scan_time_s(self, dt_s: float) -> float:
        """Sim seconds between scans in a run with step ``dt_s``
        (LaserScan ``scan_time``): ``period_s``, or ``dt_s`` for every step."""
        return self.period_s if self.period_s > 0.0 else float(dt_s)


class ScanSchedule:
    """Which steps take a scan, for a scan period (see the module docstring).

    Parameters
    ----------
    period_s : float
        Sim seconds between scans; 0 means every step.
    t0_s : float, optional
        Sim time of the first step (default 0); its step always scans.

    Raises
    ------
    SimParameterError
        If ``period_s`` is negative or not finite.
    """

    #: Tolerance on step times (they are ``t0 + k dt`` in floating point).
    EPS_S = 1e-9

    def __init__(self, period_s: float, t0_s: float = 0.0) -> None:
        p = finite("period_s", period_s)
        if p < 0.0:
            raise SimParameterError(f"period_s must be >= 0, got {period_s!r}")
        self.period_s = p
        self.t0_s = finite("t0_s", t0_s)
        self._next_s = -math.inf

    def due(self, t_s: float) -> bool:
        """Whether the step at sim time ``t_s`` takes a scan; a True answer
        books the scan (asking again for the same ``t_s`` answers False)."""
        if self.period_s == 0.0:
            if t_s <= self._next_s:
                return False
            self._next_s = t_s
            return True
        if t_s < self._next_s - self.EPS_S:
            return False
        k = math.floor((t_s - self.t0_s) / self.period_s + self.EPS_S)
        self._next_s = self.t0_s + (k + 1) * self.period_s
        return True


class ScanMap:
    """The walls of one grid as the ray caster needs them; built once per grid.

    Holds the occupancy padded with one ring of occupied cells (the map
    edge) and its chessboard distance transform: for a free cell, the
    chessboard distance ``d`` in cells to the nearest occupied cell, so that
    the ``(2 d - 1) x (2 d - 1)`` square of cells centred on it is free
    (stored as uint16, capped at 65535: a smaller square is still free; 2
    bytes per cell). :func:`scan_map_for` caches one per grid.

    Parameters
    ----------
    grid : GridMap
        The map; occupied cells are walls, the map rectangle is the world.
    """

    def __init__(self, grid: GridMap) -> None:
        if not isinstance(grid, GridMap):
            raise SimParameterError(f"grid must be a GridMap, got {type(grid)!r}")
        self.grid = grid
        self.resolution = grid.resolution
        self.origin = grid.origin
        occ = np.pad(grid.occupied, 1, constant_values=True)
        dist = ndimage.distance_transform_cdt(~occ, metric="chessboard")
        self.shape = occ.shape  # (H + 2, W + 2)
        self.chessboard = np.minimum(dist, np.iinfo(np.uint16).max).astype(np.uint16)  # 0 on occupied cells
        self.chessboard.setflags(write=False)
        self._flat = self.chessboard.ravel()

    def cast(self, origin_xy: np.ndarray, dir_xy: np.ndarray, t_max_m: float) -> np.ndarray:
        """Distance from each ray's origin to the first occupied cell or the
        map edge, for unit directions; ``inf`` when it is beyond ``t_max_m``.

        Parameters
        ----------
        origin_xy : ndarray, shape (R, 2)
            Ray origins in world metres.
        dir_xy : ndarray, shape (R, 2)
            Unit directions.
        t_max_m : float
            Rays are followed this far (metres).

        Returns
        -------
        ndarray, shape (R,)
            Exact entry distance into the first occupied cell (metres), 0 for
            an origin off the map or in an occupied cell, ``inf`` for none
            within ``t_max_m``.
        """
        res = self.resolution
        n = origin_xy.shape[0]
        out = np.full(n, np.inf)
        if n == 0:
            return out
        h, w = self.shape
        # cell coordinates of the padded grid: cell (i, j) covers [i, i + 1) x [j, j + 1)
        ox = (origin_xy[:, 0] - self.origin[0]) / res + 1.0
        oy = (origin_xy[:, 1] - self.origin[1]) / res + 1.0
        dx = dir_xy[:, 0] + 0.0  # + 0.0 turns -0.0 into +0.0 (copysign below)
        dy = dir_xy[:, 1] + 0.0
        with np.errstate(divide="ignore"):
            ivx = 1.0 / dx
            ivy = 1.0 / dy
        ivx[dx == 0.0] = np.inf
        ivy[dy == 0.0] = np.inf
        # the face a ray leaves a box by is at cell index + (1 if the ray moves +, else 0);
        # stored as that offset minus the origin so that t = (new cell + oc) / d
        ocx = (dx < 0.0) - ox
        ocy = (dy < 0.0) - oy
        ix = np.floor(ox)
        iy = np.floor(oy)
        off = ~((ix >= 1.0) & (ix <= w - 2.0) & (iy >= 1.0) & (iy <= h - 2.0))  # also NaN
        ix[off] = 0.0  # a corner of the occupied border: hit at t = 0
        iy[off] = 0.0
        t = np.zeros(n)
        t_max = float(t_max_m) / res
        idx = np.arange(n)
        alive = np.ones(n, dtype=bool)
        n_alive = n
        flat = self._flat
        # a ray crosses at most w + h cells; every iteration enters at least one new cell
        for _ in range(2 * (w + h) + 8):
            d = flat[(iy * w + ix).astype(np.intp)]
            done = ((d == 0) | (t > t_max)) & alive
            nd = int(np.count_nonzero(done))
            if nd:
                di = np.flatnonzero(done)
                hit = di[(d[di] == 0) & (t[di] <= t_max)]
                out[idx[hit]] = t[hit] * res
                n_alive -= nd
                if n_alive == 0:
                    break
                if n_alive < 0.6 * idx.shape[0]:  # compact: drop finished rays
                    keep = np.flatnonzero(alive & ~done)
                    idx, d, ix, iy, ox, oy = idx[keep], d[keep], ix[keep], iy[keep], ox[keep], oy[keep]
                    dx, dy, ivx, ivy, ocx, ocy = dx[keep], dy[keep], ivx[keep], ivy[keep], ocx[keep], ocy[keep]
                    alive = np.ones(idx.shape[0], dtype=bool)
                else:  # freeze: parked in the occupied corner cell (0, 0), t stays 0
                    alive[di] = False
                    ix[di] = iy[di] = 0.0
                    dx[di] = dy[di] = ivx[di] = ivy[di] = 0.0
                    d[di] = 0
            # leave the free square of half-size d - 1 around the current cell
            nx = ix + np.copysign(d, dx)
            ny = iy + np.copysign(d, dy)
            tx = (nx + ocx) * ivx
            ty = (ny + ocy) * ivy
            t = np.minimum(tx, ty)
            ix = np.where(tx <= ty, nx, np.floor(ox + t * dx))
            iy = np.where(ty <= tx, ny, np.floor(oy + t * dy))
        return out


_SCAN_MAP_CACHE: weakref.WeakKeyDictionary[GridMap, ScanMap] = weakref.WeakKeyDictionary()


def scan_map_for(grid: GridMap) -> ScanMap:
    """The :class:`ScanMap` of ``grid``, built once and cached (weakly, per
    grid object; a GridMap is immutable)."""
    smap = _SCAN_MAP_CACHE.get(grid)
    if smap is None:
        smap = ScanMap(grid)
        _SCAN_MAP_CACHE[grid] = smap
    return smap


#: Scanner x disc pairs up to which candidates come from a dense matrix, above from KD-trees.
_DENSE_PAIRS = 250_000


def _disc_pairs(o: np.ndarray, c: np.ndarray, reach: float, own: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Scanner/disc pairs with centre distance < ``reach`` (own discs dropped):
    (scanner index, disc index, offset disc - scanner (P, 2), distance^2)."""
    if o.shape[0] * c.shape[0] <= _DENSE_PAIRS:
        dx = c[None, :, 0] - o[:, None, 0]
        dy = c[None, :, 1] - o[:, None, 1]
        d2 = dx * dx + dy * dy
        near = d2 < reach * reach
        rows = np.flatnonzero(own >= 0)
        near[rows, own[rows]] = False
        pi, pj = np.nonzero(near)
        return pi, pj, np.column_stack([dx[pi, pj], dy[pi, pj]]), d2[pi, pj]
    sdm = cKDTree(o).sparse_distance_matrix(cKDTree(c), reach, output_type="ndarray")
    pi, pj = sdm["i"].astype(np.intp), sdm["j"].astype(np.intp)
    keep = pj != own[pi]
    pi, pj = pi[keep], pj[keep]
    off = c[pj] - o[pi]
    d2 = (off * off).sum(axis=1)
    keep = d2 < reach * reach
    return pi[keep], pj[keep], off[keep], d2[keep]


def _expand(start: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For runs ``start[p] .. start[p] + count[p] - 1``: (run index, value) of every element."""
    count = np.maximum(count, 0)
    run = np.repeat(np.arange(start.shape[0]), count)
    first = np.cumsum(count) - count
    return run, start[run] + (np.arange(run.shape[0]) - first[run])


def _disc_ranges(o: np.ndarray, yaw: np.ndarray, dirs: np.ndarray, c: np.ndarray, r: float,
                 own: np.ndarray, cfg: ScanConfig, out: np.ndarray) -> None:
    """Lower ``out`` (N * n_beams, flat) to the exact ray-circle distances."""
    n = cfg.n_beams
    pi, _, off, d2 = _disc_pairs(o, c, cfg.range_max_m + r, own)
    if pi.shape[0] == 0:
        return
    dist = np.sqrt(d2)
    inside = dist <= r
    if inside.any():  # the scanner is inside that disc: every beam is blocked at 0
        out.reshape(-1, n)[pi[inside]] = 0.0
        pi, off, d2, dist = pi[~inside], off[~inside], d2[~inside], dist[~inside]
    inc = cfg.angle_increment_rad
    half = np.arcsin(np.minimum(r / dist, 1.0)) + 1e-9  # candidates only; the circle test decides
    bearing = np.arctan2(off[:, 1], off[:, 0]) - yaw[pi] - cfg.angle_min_rad
    lo = np.mod(bearing - half, TWO_PI)  # interval [lo, lo + 2 half] past beam 0, lo in [0, 2 pi)
    k0 = np.ceil(lo / inc).astype(np.int64)
    k1 = np.floor((lo + 2.0 * half) / inc).astype(np.int64)
    if cfg.full_circle:
        run, k = _expand(k0, k1 - k0 + 1)
        k %= n
    else:
        wrap_end = np.floor((lo + 2.0 * half - TWO_PI) / inc).astype(np.int64)
        run_a, k_a = _expand(k0, np.minimum(k1, n - 1) - k0 + 1)
        run_b, k_b = _expand(np.zeros_like(k0), np.minimum(wrap_end, n - 1) + 1)
        run, k = np.concatenate([run_a, run_b]), np.concatenate([k_a, k_b])
    if run.shape[0] == 0:
        return
    flat = pi[run] * n + k
    dvec = dirs[flat]
    ov = off[run]
    b = dvec[:, 0] * ov[:, 0] + dvec[:, 1] * ov[:, 1]  # distance along the ray to the closest point
    disc = r * r - (d2[run] - b * b)
    hit = (disc >= 0.0) & (b > 0.0)
    t = b[hit] - np.sqrt(disc[hit])
    np.minimum.at(out, flat[hit], t)


def scan_ranges(poses: ArrayLike, discs: ArrayLike, disc_radius: float, scan_map: ScanMap | GridMap | None,
                cfg: ScanConfig, rng: np.random.Generator | None = None,
                self_index: ArrayLike | None = None) -> np.ndarray:
    """One scan of every scanner (vectorised over scanners and beams).

    Parameters
    ----------
    poses : array_like, shape (N, 3)
        ``[x_m, y_m, yaw_rad]`` of each scanner (an AGV's centre and heading)
        in the map frame.
    discs : array_like, shape (M, 2)
        Centres of every disc that blocks beams (AGVs and parked obstacles),
        metres; may include the scanners' own discs (see ``self_index``).
    disc_radius : float
        Radius of every disc in metres (> 0).
    scan_map : ScanMap, GridMap or None
        The walls; a GridMap's ScanMap is built on first use and cached
        (:func:`scan_map_for`). None: no walls, an unbounded plane.
    cfg : ScanConfig
        Beams, ranges, noise.
    rng : numpy.random.Generator, optional
        Source of the range noise; None (default) gives exact ranges.
    self_index : array_like of int, shape (N,), optional
        Index in ``discs`` of scanner ``i``'s own disc, which it does not see;
        -1 for none. Default: scanner ``i`` owns ``discs[i]`` (the
        simulator's layout: the scanning AGVs are the first N rows of the
        fleet state), which needs ``M >= N``.

    Returns
    -------
    ndarray, shape (N, n_beams)
        Ranges in metres, beam ``k`` at body angle
        ``cfg.angle_min_rad + k * cfg.angle_increment_rad``: ``+inf`` for no
        hit within ``range_max_m``, ``-inf`` for a hit closer than
        ``range_min_m`` (REP 117), else the distance (with noise and clipped
        to ``[range_min_m, range_max_m]`` when ``rng`` is given).

    Raises
    ------
    SimParameterError
        For wrong shapes, non-finite poses or discs, a bad radius or
        ``self_index``.
    """
    if not isinstance(cfg, ScanConfig):
        raise SimParameterError(f"cfg must be a ScanConfig, got {type(cfg)!r}")
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3:
        raise SimParameterError(f"poses must have shape (N, 3), got {p.shape}")
    c = np.asarray(discs, dtype=float)
    if c.size == 0:
        c = c.reshape(0, 2)
    if c.ndim != 2 or c.shape[1] != 2:
        raise SimParameterError(f"discs must have shape (M, 2), got {c.shape}")
    if not (np.isfinite(p).all() and np.isfinite(c).all()):
        raise SimParameterError("poses and discs must be finite")
    r = finite("disc_radius", disc_radius)
    if r <= 0.0:
        raise SimParameterError(f"disc_radius must be > 0, got {disc_radius!r}")
    n_scan, m = p.shape[0], c.shape[0]
    if self_index is None:
        if m < n_scan:
            raise SimParameterError(f"without self_index, discs must hold each scanner's own disc first "
                                    f"(M >= N), got M = {m} < N = {n_scan}")
        own = np.arange(n_scan)
    else:
        own = np.asarray(self_index)
        if own.shape != (n_scan,) or not np.issubdtype(own.dtype, np.integer):
            raise SimParameterError(f"self_index must be {n_scan} ints, got {own.dtype} shape {own.shape}")
        if np.any((own < -1) | (own >= m)):
            raise SimParameterError(f"self_index must be in -1 .. {m - 1}, got {own.tolist()}")
        own = own.astype(np.intp)
    if isinstance(scan_map, GridMap):
        scan_map = scan_map_for(scan_map)
    elif scan_map is not None and not isinstance(scan_map, ScanMap):
        raise SimParameterError(f"scan_map must be a ScanMap, GridMap or None, got {type(scan_map)!r}")
    n = cfg.n_beams
    out = np.full(n_scan * n, np.inf)
    if n_scan == 0:
        return out.reshape(0, n)

    # world direction of every beam: yaw + beam angle, from the two sets of cosines
    a = cfg.beam_angles()
    cb, sb = np.cos(a), np.sin(a)
    cy, sy = np.cos(p[:, 2]), np.sin(p[:, 2])
    dirs = np.empty((n_scan, n, 2))
    dirs[:, :, 0] = cy[:, None] * cb[None, :] - sy[:, None] * sb[None, :]
    dirs[:, :, 1] = sy[:, None] * cb[None, :] + cy[:, None] * sb[None, :]
    dirs = dirs.reshape(-1, 2)
    if scan_map is not None:
        out = scan_map.cast(np.repeat(p[:, :2], n, axis=0), dirs, cfg.range_max_m)
    if m:
        _disc_ranges(p[:, :2], p[:, 2], dirs, c, r, own, cfg, out)

    out[out > cfg.range_max_m] = np.inf
    out[out < cfg.range_min_m] = -np.inf
    out = out.reshape(n_scan, n)
    if rng is not None and cfg.noise_std_m > 0.0:
        noise = rng.normal(0.0, cfg.noise_std_m, size=out.shape)
        fin = np.isfinite(out)
        out[fin] = np.clip(out[fin] + noise[fin], cfg.range_min_m, cfg.range_max_m)
    return out
