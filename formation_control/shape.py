"""The formation's shape as one number: from the user's slots (the paper's
formation) through a laterally contracted formation to a column on the path.

Where an aisle is narrower than the formation, the slots change with one
scalar ``sigma`` in ``[0, 2]`` (:class:`FormationShape`), in three phases
chosen so that no two slots ever come closer than ``pair_distance_m``
(both discs plus a margin) while ``sigma`` moves:

* ``sigma`` in ``[1, 2]`` -- **contract**: every slot keeps its ``x``; the
  lateral offsets shrink, ``y = lat * p_y`` with ``lat`` from 1 (``sigma =
  2``, the user's formation) down to ``lat_safe``: the smallest factor at
  which every pair of slots is still ``pair_distance_m`` apart (pairs whose
  ``x`` differ by at least that distance never limit it).
* ``sigma`` in ``[0.5, 1]`` -- **re-order**: at ``lat_safe``, the ``x`` of
  every slot moves linearly to its place in the column. Column places keep
  the order of the slots' ``x`` (ties broken by the hops from the leader in
  the graph, then by ``y``, the leader first), so no two ``x``
  swap and every pair stays apart (its ``x`` gap never changes sign and its
  ``y`` gap stays at least ``lat_safe`` times the original).
* ``sigma`` in ``[0, 0.5]`` -- **close**: the ``x`` are the column's
  (spaced ``column_spacing_m``), the lateral offsets shrink to 0.

The leader's slot is (0, 0) in every phase: slots ahead of the leader (``x >
0``) stay ahead of it in the column, so nobody has to pass the leader; slots
beside it (``x = 0``) fall in behind it (they keep their lateral offset, at
least the pair distance from the leader, while they drop back).

A fleet whose slots need no re-ordering (every pair already ``x``-separated)
has ``lat_safe = 0`` and goes straight from contract to a column of its own
``x``.

:meth:`FormationShape.sigma_for_lateral` is the inverse the schedule along
the path needs (:mod:`formation_control.pathframe`): the largest ``sigma``
whose lateral extent fits a given width.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from agv_common.errors import ParameterError, check_nonnegative

__all__ = ["FormationShape", "ShapeSettings", "footprint_radius"]

SIGMA_FULL = 2.0
SIGMA_ORDERED = 1.0
SIGMA_COLUMN_X = 0.5


@dataclass(frozen=True)
class ShapeSettings:
    """Sizes that decide how the formation fits the aisles.

    Parameters
    ----------
    radius_m : float, optional
        AGV disc radius (default 0.3, the simulator's).
    margin_m : float, optional
        Free distance kept between a disc and a shelf, and added to two
        discs between slots (default 0.3).
    column_gap_m : float, optional
        Free gap between two discs in the column (default 0.4): column
        spacing ``2 radius + column_gap``.
    ramp_m : float, optional
        Path length over which the shape goes from the full formation to
        the column (default 4.0); the change starts this far before a narrow
        stretch and ends this far after it. A re-ordering into the column
        takes longer where its slots move far along the path
        (:data:`formation_control.pathframe.REORDER_RATE`).
    """

    radius_m: float = 0.3
    margin_m: float = 0.4
    column_gap_m: float = 0.4
    ramp_m: float = 4.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius_m", check_nonnegative("radius_m", self.radius_m, positive=True))
        object.__setattr__(self, "margin_m", check_nonnegative("margin_m", self.margin_m))
        object.__setattr__(self, "column_gap_m", check_nonnegative("column_gap_m", self.column_gap_m))
        object.__setattr__(self, "ramp_m", check_nonnegative("ramp_m", self.ramp_m, positive=True))

    @property
    def pair_distance_m(self) -> float:
        """Smallest centre distance kept between two slots: ``2 r + margin``."""
        return 2.0 * self.radius_m + self.margin_m

    @property
    def sight_clearance_m(self) -> float:
        """Clearance a straight way or a rounded corner keeps from the shelves: ``r + margin / 2``."""
        return self.radius_m + 0.5 * self.margin_m

    @property
    def column_spacing_m(self) -> float:
        """Centre distance of neighbours in the column: ``2 r + column_gap``."""
        return 2.0 * self.radius_m + self.column_gap_m


def footprint_radius(slots: ArrayLike, radius_m: float, margin_m: float) -> float:
    """Radius of the disc around the leader that holds the whole formation:
    farthest slot + AGV radius + margin (the planner's preferred inflation)."""
    p = np.asarray(slots, dtype=float).reshape(-1, 2)
    return float(np.max(np.hypot(p[:, 0], p[:, 1]), initial=0.0)) + float(radius_m) + float(margin_m)


def _information_order(order: np.ndarray, p: np.ndarray, li: int, refs: list[np.ndarray],
                       need: float) -> np.ndarray:
    """The column order (front first) with no follower in front of all its
    reference neighbours, where that is possible.

    A follower that does not hear the leader estimates the leader's progress
    from its reference neighbours' places on the path (Eq. 27's slot errors).
    In front of all of them in a column it waits for AGVs that it blocks
    itself, and the column knots (suite scenarios 56, 74, 125, 175, 194). Such
    a follower moves back to just behind the nearest of its references, if
    every pair whose order that swaps is at least ``need`` apart laterally
    (they pass each other during the re-order) and it stays behind the
    leader; else it keeps its place. Repeated until nothing moves (each move
    is backwards, so at most ``N^2`` moves)."""
    n = len(order)
    pos = [int(k) for k in order]
    front = pos[: pos.index(li) + 1]  # the leader and the slots ahead of it keep their places
    dy = np.abs(p[:, None, 1] - p[None, :, 1])
    x_rank = {k: r for r, k in enumerate(pos)}
    for _ in range(n * n):
        rank = {k: r for r, k in enumerate(pos)}
        for k in pos:
            ref = refs[k]
            if k in front or ref.size == 0 or any(rank[int(j)] < rank[k] for j in ref):
                continue
            r = min(rank[int(j)] for j in ref)
            cand = pos[:rank[k]] + pos[rank[k] + 1: r + 1] + [k] + pos[r + 1:]
            c_rank = {m: i for i, m in enumerate(cand)}
            ok = all(dy[a, b] >= need for a in range(n) for b in range(a + 1, n)
                     if (c_rank[a] < c_rank[b]) != (x_rank[a] < x_rank[b]))
            if ok:
                pos = cand
                break
        else:
            break
    return np.array(pos, dtype=int)


class FormationShape:
    """The slots as a function of ``sigma`` (see the module docstring).

    Parameters
    ----------
    slots : array_like, shape (N, 2)
        Every agent's slot in the leader's frame (x forward, y left), metres.
    leader_index : int
        Row of the leader (its slot must be (0, 0)).
    settings : ShapeSettings
    hops : array_like of int, shape (N,), optional
        Each agent's hop count from the leader in the communication graph
        (:attr:`formation_control.graph.CommGraph.hops`): among slots of
        equal ``x`` the one nearer the leader in the graph takes the column
        place in front, so a follower in the column trails the AGV it hears
        rather than blocking it (default: none, ties by ``y`` only).
    references : sequence of array_like of int, optional
        Per agent, the indices of its reference neighbours
        (:meth:`formation_control.graph.CommGraph.references`). A follower
        whose references would all be behind it in the column is moved back
        to just behind the nearest of them, where the pair can pass each
        other at the re-order's lateral factor (see :meth:`_information_order`).

    Raises
    ------
    ParameterError
        For slots that are not finite, a leader slot other than (0, 0), or
        two slots closer than ``2 radius``.
    """

    def __init__(self, slots: ArrayLike, leader_index: int, settings: ShapeSettings | None = None,
                 hops: ArrayLike | None = None, references: Sequence[ArrayLike] | None = None) -> None:
        self.settings = s = settings or ShapeSettings()
        p = np.asarray(slots, dtype=float)
        if p.ndim != 2 or p.shape[1] != 2 or not np.all(np.isfinite(p)):
            raise ParameterError(f"slots must be a finite (N, 2) array, got shape {p.shape}")
        n = p.shape[0]
        if not 0 <= int(leader_index) < n:
            raise ParameterError(f"leader_index {leader_index} outside 0..{n - 1}")
        self.leader_index = li = int(leader_index)
        if np.any(p[li] != 0.0):
            raise ParameterError(f"the leader's slot must be (0, 0), got {p[li].tolist()}")
        self.slots = p
        #: the inputs, hashable: two shapes of one key are the same shape
        #: (:func:`formation_control.pathframe.shared_frame` shares frames by it)
        self.key = (p.shape, p.tobytes(), li, s, None if hops is None else np.asarray(hops, dtype=float).tobytes(),
                    None if references is None else tuple(tuple(np.asarray(r, dtype=int).ravel().tolist())
                                                          for r in references))
        d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        if n > 1 and d.min() < 2.0 * s.radius_m - 1e-9:
            i, j = np.unravel_index(int(np.argmin(d)), d.shape)
            raise ParameterError(f"slots {i} and {j} are {d[i, j]:.3f} m apart: the discs overlap "
                                 f"(2 x radius {s.radius_m:g} m)")
        self.y_max = float(np.max(np.abs(p[:, 1]))) if n else 0.0
        # lat_safe: smallest lateral factor keeping every pair pair_distance apart
        need = s.pair_distance_m
        dx = np.abs(p[:, None, 0] - p[None, :, 0])
        dy = np.abs(p[:, None, 1] - p[None, :, 1])
        tight = (dx < need) & (dy > 0.0)
        np.fill_diagonal(tight, False)
        lat = np.sqrt(np.maximum(need ** 2 - dx ** 2, 0.0)) / np.where(dy > 0.0, dy, 1.0)
        self.lat_safe = float(min(1.0, np.max(np.where(tight, lat, 0.0), initial=0.0)))
        # column places: the order of x (ties by y), leader at 0, spacing column_spacing
        not_leader = np.ones(n)
        not_leader[li] = 0.0
        h = np.zeros(n) if hops is None else np.asarray(hops, dtype=float).reshape(n)
        # x descending; at the leader's x the leader first; then fewer hops from the leader first
        order = np.lexsort((-p[:, 1], h, not_leader, -p[:, 0]))
        by_x = order
        if references is not None:
            order = _information_order(order, p, li, [np.asarray(r, dtype=int) for r in references], need)
        rank = np.empty(n, dtype=int)
        rank[order] = np.arange(n)
        rank_x = np.empty(n, dtype=int)
        rank_x[by_x] = np.arange(n)
        # pairs that swap places pass each other in the re-order phase: they need
        # the lateral room to (|dy| lat >= pair distance while their x cross)
        swapped = np.sign(rank[:, None] - rank[None, :]) != np.sign(rank_x[:, None] - rank_x[None, :])
        if swapped.any():
            self.lat_safe = float(max(self.lat_safe, np.max(need / dy[swapped])))
        self.column_x = -(rank - rank[li]).astype(float) * s.column_spacing_m
        if self.lat_safe == 0.0:  # no pair needs re-ordering: the column keeps the slots' x
            self.column_x = p[:, 0].copy()
        xs = np.concatenate([p[:, 0], self.column_x])
        self.x_min = float(xs.min())
        self.x_max = float(xs.max())

    @property
    def n(self) -> int:
        """Number of agents."""
        return int(self.slots.shape[0])

    def lateral(self, sigma: float) -> float:
        """Lateral factor ``lat`` (0..1) of the shape ``sigma``."""
        sg = min(max(float(sigma), 0.0), SIGMA_FULL)
        ls = self.lat_safe
        if sg >= SIGMA_ORDERED:
            return ls + (sg - SIGMA_ORDERED) * (1.0 - ls)
        if sg >= SIGMA_COLUMN_X:
            return ls
        return ls * sg / SIGMA_COLUMN_X

    def x_at(self, sigma: ArrayLike, cols: ArrayLike | None = None) -> np.ndarray:
        """Every slot's ``x`` at the shapes ``sigma`` (shape (...,)): (..., N),
        or the slots ``cols`` only: (..., len(cols)). The user's ``x`` down to
        ``sigma = 1``, then linearly to the column's place by ``sigma = 0.5``
        (the re-order phase), then the column's."""
        sg = np.clip(np.asarray(sigma, dtype=float), 0.0, SIGMA_FULL)[..., None]
        w = np.clip((SIGMA_ORDERED - sg) / (SIGMA_ORDERED - SIGMA_COLUMN_X), 0.0, 1.0)
        p, c = self.slots[:, 0], self.column_x
        if cols is not None:
            p, c = p[cols], c[cols]
        return p + w * (c - p)

    def slots_at(self, sigma: float) -> np.ndarray:
        """Slots (N, 2) of the shape ``sigma`` (2: the user's, 0: the column)."""
        sg = min(max(float(sigma), 0.0), SIGMA_FULL)
        return np.column_stack([self.x_at(sg), self.lateral(sg) * self.slots[:, 1]])

    def slots_many(self, sigma: ArrayLike, cols: ArrayLike | None = None) -> np.ndarray:
        """:meth:`slots_at` for K shapes ``sigma`` (K,) at once: (K, N, 2), or
        the slots ``cols`` only: (K, len(cols), 2); the same values."""
        sg = np.minimum(np.maximum(np.asarray(sigma, dtype=float).reshape(-1), 0.0), SIGMA_FULL)
        y = self.slots[:, 1] if cols is None else self.slots[cols, 1]
        lat = np.array([self.lateral(g) for g in sg.tolist()])
        return np.stack([self.x_at(sg, cols), lat[:, None] * y[None, :]], axis=-1)

    def reach(self, sigma: float) -> float:
        """Distance of the farthest slot of the shape ``sigma`` from the leader."""
        p = self.slots_at(sigma)
        return float(np.max(np.hypot(p[:, 0], p[:, 1])))

    def sigma_for_reach(self, room_m: float) -> float:
        """Largest ``sigma`` (on a grid of 0.05) whose farthest disc, plus the
        margin, stays within ``room_m`` of the leader: the shape that can turn
        round the leader in a free disc of that radius (0 if none does)."""
        extra = self.settings.radius_m + self.settings.margin_m
        for sg in np.arange(SIGMA_FULL, -1e-9, -0.05):
            if self.reach(float(sg)) + extra <= room_m:
                return float(sg)
        return 0.0

    def sigma_for_lateral(self, lat_allowed: ArrayLike) -> np.ndarray:
        """Largest ``sigma`` whose lateral factor is at most ``lat_allowed``
        (element-wise; never inside the re-order phase, see the module docstring)."""
        a = np.clip(np.asarray(lat_allowed, dtype=float), 0.0, 1.0)
        if self.y_max == 0.0:
            return np.full(a.shape, SIGMA_FULL)
        ls = self.lat_safe
        if ls >= 1.0:
            contract = np.full(a.shape, SIGMA_ORDERED)
        else:
            contract = SIGMA_ORDERED + (a - ls) / (1.0 - ls)
        close = SIGMA_COLUMN_X * a / ls if ls > 0.0 else np.full(a.shape, SIGMA_ORDERED)
        out = np.where(a >= ls, np.maximum(contract, SIGMA_ORDERED), close)
        return np.where(a >= 1.0, SIGMA_FULL, out)
