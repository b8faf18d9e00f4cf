"""Seeded generators of Moving AI style benchmark maps and scenario pairs.

Held-out test material for the planners: maps and start/goal pairs that no
parameter was tuned on. The two map families follow the Moving AI
benchmark set (Sturtevant 2012, https://movingai.com/benchmarks/grids.html):

* :func:`random_map`, the ``random-W-H-P`` maps: every cell blocked
  independently with probability ``P`` percent;
* :func:`room_map`, the ``room-W-H-R`` maps: square rooms on an ``R``-cell
  lattice (``R - 1`` free cells across, 1-cell walls between them, the wall
  crossings always blocked) with a one-cell door knocked through each wall
  segment at random. The shipped ``benchmarks/movingai/room-32-32-4.map``
  has a door in 106 of its 128 wall segments (83 %), never two in one
  segment, and no blocked cell inside a room; :data:`ROOM_DOOR_PROBABILITY`
  copies that.

:func:`scenario_pairs` draws start/goal pairs as a Moving AI ``.scen`` file
holds them: starts uniform over the free cells, pairs spread over the range
of optimal lengths (one length band per pair) and each pair carrying its
exact 8-connected optimum (:func:`formation_planner.exact.distance_field`,
the moves of :attr:`GridMap.neighbour_table`: no corner cutting).

Every generator takes a :class:`numpy.random.Generator` and nothing else
random, so a map is fixed by the generator's seed; nothing here touches the
global numpy seed. Pure numpy/scipy: no ROS import.
"""

from __future__ import annotations

import pathlib
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from agv_common.errors import ParameterError
from agv_common.grid import GridMap
from formation_planner.exact import distance_field

__all__ = [
    "ROOM_DOOR_PROBABILITY",
    "ScenarioPair",
    "ScenarioSet",
    "components",
    "largest_component",
    "movingai_text",
    "pair_connectivity",
    "random_map",
    "room_map",
    "scenario_pairs",
    "scenario_text",
    "write_movingai_map",
]

#: Probability that a wall segment between two rooms gets a door (the
#: fraction measured on Moving AI's room-32-32-4).
ROOM_DOOR_PROBABILITY = 106 / 128


def _check_rng(rng: object) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ParameterError(f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {rng!r}")
    return rng


def _check_size(name: str, value: object, minimum: int = 2) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{name} must be a whole number >= {minimum}, got {value!r}")
    v = int(value)
    if v < minimum:
        raise ParameterError(f"{name} must be a whole number >= {minimum}, got {v}")
    return v


def _check_probability(name: str, value: object, *, closed: bool) -> float:
    try:
        p = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a number in [0, 1{']' if closed else ')'}, got {value!r}") from None
    if not np.isfinite(p) or p < 0.0 or p > 1.0 or (p == 1.0 and not closed):
        raise ParameterError(f"{name} must be a number in [0, 1{']' if closed else ')'}, got {value!r}")
    return p


def random_map(width: int, height: int, density: float, rng: np.random.Generator) -> GridMap:
    """A Moving AI ``random-W-H-P`` style map.

    Parameters
    ----------
    width, height : int
        Size in cells, each >= 2.
    density : float
        Probability in [0, 1) that a cell is blocked (Moving AI's maps use
        0.10, 0.20, 0.25, 0.30, 0.35 and 0.40).
    rng : numpy.random.Generator
        The only random source.

    Returns
    -------
    GridMap
        Resolution 1 m, origin (0, 0); cells blocked independently, so the
        blocked fraction is ``density`` up to sampling noise
        (``sqrt(density (1 - density) / (width height))``).

    Raises
    ------
    ParameterError
        For a size below 2, a density outside [0, 1) or an ``rng`` that is
        not a Generator.
    """
    w = _check_size("width", width)
    h = _check_size("height", height)
    p = _check_probability("density", density, closed=False)
    gen = _check_rng(rng)
    return GridMap(gen.random((h, w)) < p)


def room_map(width: int, height: int, room: int, rng: np.random.Generator,
             door_probability: float = ROOM_DOOR_PROBABILITY) -> GridMap:
    """A Moving AI ``room-W-H-R`` style map.

    Drawn as Moving AI draws it, top row first: the file rows and columns
    ``0, room, 2 room, ...`` are walls, so each room has ``room - 1`` free
    cells across and the map's top and left edges are walls (the bottom and
    right edges are open unless the size is a multiple of ``room`` plus
    one). Each wall segment between two wall crossings (``room - 1`` cells;
    fewer where the map edge cuts it) gets one door, a single free cell at a
    uniformly random place along it, with probability ``door_probability``.
    Wall crossings stay blocked. The result is flipped to the
    :class:`GridMap` convention (row 0 at the bottom), so file row ``r`` is
    grid row ``height - 1 - r``.

    Parameters
    ----------
    width, height : int
        Size in cells, each >= 2.
    room : int
        Wall spacing in cells, >= 2 (Moving AI's ``room-64-64-8`` has 8:
        rooms of 7 x 7 free cells).
    rng : numpy.random.Generator
        The only random source.
    door_probability : float, optional
        Probability in [0, 1] of a door in each wall segment (default
        :data:`ROOM_DOOR_PROBABILITY`, as in room-32-32-4).

    Returns
    -------
    GridMap
        Resolution 1 m, origin (0, 0).

    Raises
    ------
    ParameterError
        For a size or room below 2, a door probability outside [0, 1] or an
        ``rng`` that is not a Generator.
    """
    w = _check_size("width", width)
    h = _check_size("height", height)
    r = _check_size("room", room)
    p = _check_probability("door_probability", door_probability, closed=True)
    gen = _check_rng(rng)
    occ = np.zeros((h, w), dtype=bool)  # file orientation: row 0 at the top
    walls_r = np.arange(0, h, r)
    walls_c = np.arange(0, w, r)
    occ[walls_r, :] = True
    occ[:, walls_c] = True
    # Horizontal wall segments (on wall rows, between wall columns), then
    # vertical ones (on wall columns, between wall rows), in a fixed order so
    # that the same generator state gives the same map.
    for wr in walls_r:
        for c0 in walls_c:
            c1 = min(c0 + r, w)
            if c1 - c0 > 1 and gen.random() < p:
                occ[wr, c0 + 1 + gen.integers(c1 - c0 - 1)] = False
    for wc in walls_c:
        for r0 in walls_r:
            r1 = min(r0 + r, h)
            if r1 - r0 > 1 and gen.random() < p:
                occ[r0 + 1 + gen.integers(r1 - r0 - 1), wc] = False
    return GridMap(occ[::-1])


def components(grid: GridMap) -> np.ndarray:
    """Label of the connected component of every cell by the grid's moves
    (:attr:`GridMap.components`), shape (n_cells,); -1 at occupied cells,
    0 the largest component, 1 the next largest, and so on (ties by smaller
    first cell)."""
    free = grid.free_flat
    labels = np.full(grid.n_cells, -1, dtype=np.int64)
    if not free.any():
        return labels
    raw = grid.components[free]
    uniq, first, counts = np.unique(raw, return_index=True, return_counts=True)
    order = np.lexsort((first, -counts))  # largest first, then by first cell
    rank = np.empty(len(uniq), dtype=np.int64)
    rank[order] = np.arange(len(uniq))
    labels[free] = rank[np.searchsorted(uniq, raw)]
    return labels


def largest_component(grid: GridMap) -> np.ndarray:
    """Boolean mask (n_cells,) of the largest 8-connected free component."""
    return components(grid) == 0


def pair_connectivity(grid: GridMap) -> float:
    """Probability that two free cells drawn uniformly (independently) have a
    path between them: ``sum(size_c ** 2) / n_free ** 2`` over the
    components; nan on a map without a free cell."""
    lab = components(grid)
    lab = lab[lab >= 0]
    if lab.size == 0:
        return float("nan")
    sizes = np.bincount(lab).astype(float)
    return float(np.sum(sizes**2) / lab.size**2)


@dataclass(frozen=True)
class ScenarioPair:
    """One start/goal pair with its exact optimum.

    ``start`` / ``goal`` are GridMap cells ``(ix, iy)`` (row 0 at the
    bottom), ``start_xy`` / ``goal_xy`` their world centres, ``optimum`` the
    exact 8-connected shortest length in cells, ``bucket`` the index of the
    length band the pair was drawn for (0 the shortest).
    """

    bucket: int
    start: tuple[int, int]
    goal: tuple[int, int]
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    optimum: float


@dataclass(frozen=True)
class ScenarioSet:
    """What :func:`scenario_pairs` returns: the pairs (a sequence; iterate or
    index it) and how the draw went.

    Attributes
    ----------
    pairs : tuple of ScenarioPair
        In band order, shortest band first (as a ``.scen`` file is sorted).
    skipped : int
        Start cells drawn (uniformly over all free cells) outside the largest
        component, and so thrown away: a pair with such a start and a goal in
        the largest component has no path.
    relaxed : int
        Pairs whose band had no reachable goal from any start tried; they
        took the goal whose optimum is nearest the band.
    component_fraction : float
        Fraction of the free cells in the largest component.
    diameter : float
        The estimated largest optimum between two cells of the component
        (double-sweep lower bound), the top of the length bands.
    """

    pairs: tuple[ScenarioPair, ...]
    skipped: int
    relaxed: int
    component_fraction: float
    diameter: float

    def __len__(self) -> int:
        return len(self.pairs)

    def __iter__(self) -> Iterator[ScenarioPair]:
        return iter(self.pairs)

    def __getitem__(self, i: int) -> ScenarioPair:
        return self.pairs[i]


def scenario_pairs(grid: GridMap, n: int, rng: np.random.Generator, min_dist: float = 8.0,
                   max_tries: int = 50) -> ScenarioSet:
    """``n`` random start/goal pairs with their exact optima, spread over the
    range of optimal lengths.

    The lengths ``[min_dist, D]`` (``D`` the component's diameter, estimated
    by a double sweep of Dijkstra) are cut into ``n`` equal bands and pair
    ``k`` is drawn for band ``k``, as a Moving AI ``.scen`` file fills its
    length buckets: a start is drawn uniformly over the free cells (one
    outside the largest 8-connected component is skipped and counted), its
    distance field computed (:func:`formation_planner.exact.distance_field`)
    and the goal drawn uniformly among the cells whose optimum falls in the
    band; a start with no such cell is redrawn, up to ``max_tries`` times,
    after which the goal with the optimum nearest the band is taken (counted
    in ``relaxed``). Start and goal always differ and have a path.

    Parameters
    ----------
    grid : GridMap
        The map.
    n : int
        Number of pairs, >= 1.
    rng : numpy.random.Generator
        The only random source.
    min_dist : float, optional
        Shortest optimum in cells (default 8), >= 1 and below ``D``.
    max_tries : int, optional
        Starts tried per pair before its band is relaxed (default 50).

    Returns
    -------
    ScenarioSet
        The pairs in band order and the draw's counters.

    Raises
    ------
    ParameterError
        For ``n`` or ``max_tries`` below 1, ``min_dist`` below 1 or not
        finite, an ``rng`` that is not a Generator, a map whose largest
        component has fewer than 2 cells, or one in which no two cells are
        ``min_dist`` apart.
    """
    count = _check_size("n", n, minimum=1)
    tries = _check_size("max_tries", max_tries, minimum=1)
    try:
        lo = float(min_dist)
    except (TypeError, ValueError):
        raise ParameterError(f"min_dist must be a finite number >= 1, got {min_dist!r}") from None
    if not np.isfinite(lo) or lo < 1.0:
        raise ParameterError(f"min_dist must be a finite number >= 1, got {min_dist!r}")
    gen = _check_rng(rng)
    main = largest_component(grid)
    free_idx = np.flatnonzero(grid.free_flat)
    main_idx = np.flatnonzero(main)
    if main_idx.size < 2:
        raise ParameterError(f"the map's largest free component has {main_idx.size} cell(s); need 2")
    # Double sweep: the farthest cell from a random one, then the farthest
    # from that: a lower bound of the diameter, exact on trees, close here.
    d0 = distance_field(grid, int(main_idx[gen.integers(main_idx.size)]))
    far = int(np.argmax(np.where(np.isfinite(d0), d0, -1.0)))
    d1 = distance_field(grid, far)
    diameter = float(np.max(d1[np.isfinite(d1)]))
    if diameter < lo:
        raise ParameterError(f"no two cells are min_dist={lo:g} apart: the component's diameter is {diameter:.3f}")
    edges = np.linspace(lo, diameter, count + 1)
    pairs: list[ScenarioPair] = []
    skipped = relaxed = 0
    for k in range(count):
        band_lo, band_hi = edges[k], edges[k + 1]
        best: tuple[float, int, int, float] | None = None  # (miss, start, goal, optimum)
        chosen: tuple[int, int, float] | None = None
        for _ in range(tries):
            s = int(free_idx[gen.integers(free_idx.size)])
            while not main[s]:
                skipped += 1
                s = int(free_idx[gen.integers(free_idx.size)])
            d = distance_field(grid, s)
            upper = d <= band_hi if k == count - 1 else d < band_hi
            cand = np.flatnonzero((d >= band_lo) & upper & np.isfinite(d))
            if cand.size:
                g = int(cand[gen.integers(cand.size)])
                chosen = (s, g, float(d[g]))
                break
            reach = np.flatnonzero(np.isfinite(d) & (d > 0))
            miss = np.maximum(band_lo - d[reach], d[reach] - band_hi)
            j = int(np.argmin(miss))
            if best is None or miss[j] < best[0]:
                best = (float(miss[j]), s, int(reach[j]), float(d[reach[j]]))
        if chosen is None:
            assert best is not None
            relaxed += 1
            chosen = best[1:]
        s, g, opt = chosen
        sc = (int(s % grid.width), int(s // grid.width))
        gc = (int(g % grid.width), int(g // grid.width))
        pairs.append(ScenarioPair(
            bucket=k, start=sc, goal=gc,
            start_xy=tuple(float(v) for v in grid.cell_to_world(*sc)),
            goal_xy=tuple(float(v) for v in grid.cell_to_world(*gc)),
            optimum=opt,
        ))
    return ScenarioSet(
        pairs=tuple(pairs), skipped=skipped, relaxed=relaxed,
        component_fraction=float(main_idx.size / free_idx.size), diameter=diameter,
    )


def movingai_text(grid: GridMap) -> str:
    """The grid as a Moving AI ``.map`` file (``type octile``; ``@`` blocked,
    ``.`` free; top row first, so
    :func:`formation_planner.maps.load_movingai_map` reads the same grid
    back)."""
    rows = ["".join("@" if b else "." for b in row) for row in grid.occupied[::-1]]
    return f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n" + "\n".join(rows) + "\n"


def write_movingai_map(grid: GridMap, path: str | pathlib.Path) -> pathlib.Path:
    """Write :func:`movingai_text` of ``grid`` to ``path``; returns the path."""
    out = pathlib.Path(path)
    out.write_text(movingai_text(grid))
    return out


def scenario_text(pairs: ScenarioSet | list[ScenarioPair], grid: GridMap, map_name: str) -> str:
    """``pairs`` as a Moving AI ``.scen`` file for the map file ``map_name``
    (``version 1``, then tab-separated ``bucket map width height sx sy gx gy
    optimal_length`` with row 0 the top), which
    :func:`formation_planner.maps.load_scenarios` reads back."""
    lines = ["version 1"]
    for p in pairs:
        sx, sy = p.start[0], grid.height - 1 - p.start[1]
        gx, gy = p.goal[0], grid.height - 1 - p.goal[1]
        lines.append(f"{p.bucket}\t{map_name}\t{grid.width}\t{grid.height}\t{sx}\t{sy}\t{gx}\t{gy}\t{p.optimum:.8f}")
    return "\n".join(lines) + "\n"
