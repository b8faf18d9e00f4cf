"""``agv-fleet bench scenarios``: random fleets on the shipped maps, driven to
their goals offline (and optionally over ROS): "any fleet file a user writes
must work".

Scenarios
---------
Scenario ``index`` of a suite with seed ``S`` runs on map
``maps[index % len(maps)]`` and draws everything else from
``numpy.random.default_rng([S, index])`` (:func:`scenario`), so it is
reproducible from ``(S, index)`` and the map alone, whatever ``--count``,
``--jobs`` or the other scenarios. :func:`random_fleet` builds the fleet
file a user would write:

* ``planner`` / ``control`` / ``sim``: the shipped
  ``agv_fleet/fleets/warehouse.yaml`` sections without
  ``planner.inflation_radius`` (the loader derives it from the slots) and
  with ``control.turn_slowdown`` set to ``--turn-slowdown``;
* 3 to 9 AGVs (``agv1`` the leader) in one of :data:`SHAPES` with slot
  spacing uniform in [1.0, 1.6] m (no two slots closer than 1.0 m):
  ``wedge`` (a filled triangle of rows behind the leader on an equilateral
  lattice), ``line`` (line abreast, alternating left/right of the leader),
  ``column`` (in file behind the leader), ``v`` (two hollow arms at 45
  degrees behind the leader), ``square`` (a grid of ``ceil(sqrt(n))``
  columns, the leader in the middle of the front row), ``random`` (slots
  uniform in the box x in [-3, 0] m, y in [-3, 3] m of the leader, at least
  the spacing apart, and close enough to the leader for the start rule
  below);
* a graph from :data:`GRAPHS` (followers in slot order): ``star`` (everyone
  listens to the leader), ``chain`` (each follower to the one before it),
  ``tree`` (each follower to one random earlier AGV), ``denser`` (each
  follower to 1-3 random earlier AGVs, the leader being one of the
  candidates; ``control.epsilon`` times the largest in-degree stays < 1);
* the leader's start: a uniform random point whose clearance
  (:func:`agv_common.clearance.clearance`) is at least the farthest slot +
  AGV radius 0.3 + 0.4 m, yaw uniform; every follower in its slot
  (rotated by the yaw), in half of the scenarios moved by up to 0.2 m in a
  random direction. A formation too large for any such point on the map
  (a column of 9 on ``movingai-room``) is first packed at a smaller spacing
  (down to 1.0 m), then loses followers (down to 3 AGVs);
* the goal: a uniform random point (continuous, not a cell centre) with
  clearance >= 0.7 m and at least 15 m from the start.

Coordinates are rounded to 1e-4 m before validation, so the fleet file
written for a failure (``failures/<index>.yaml``) is exactly the scenario
that ran. A draw the loader refuses (:class:`agv_fleet.fleet.FleetError`)
is drawn again, up to :data:`MAX_TRIES` times.

Each scenario runs with :func:`agv_fleet.offline.run_offline` (a pool of
``--jobs`` processes, 2 by default). A scenario **passes** when the plan
succeeded, the formation arrived (leader at its goal, every follower in its
slot, all stopped) and there was no collision.

Figures per scenario: plan ok/error, reached, collisions (count of
simulator reports: a colliding AGV stops for good, so one per AGV and
contact; and their kinds), the followers' formation error (RMS, max,
oscillation of :func:`formation_control.metrics.error_figures`, against the
slots of the possibly contracted shape), the smallest AGV-AGV centre
distance, the smallest AGV disc-to-shelf distance, time to goal (formation
arrived) and its ratio to plan length / ``control.desired_speed``, the
smallest shape factor sigma (2 the user's formation, 0 a column), and how
far the leader must turn at the start (``start_turn_deg``: its yaw against
the path's direction over the first metre; the yaw is drawn uniformly, so
half the scenarios start facing more than 90 degrees away from the path).

``--first I`` starts at scenario I (``I .. I+COUNT-1``): a suite split into
parts runs the same fleets as in one go. SIGTERM stops a run as Ctrl-C does,
with its worker processes.

``--ros K`` runs the first K scenarios again through the real node processes
(:func:`agv_fleet.demo.run_demo`, lock-step; each fleet written to
``<out>/ros/<index>/fleet.yaml``) and prints both runs side by side:
reached, collisions, path length, formation RMS and max (both sides against
:func:`formation_control.arrival.desired_positions`, the demo's
``ERROR_DEFINITION``), and the times of the leader's and the formation's
arrival (ROS: counted from the sim time the path reached the monitor, the
leader holds until then; offline the path exists at t = 0). A scenario whose
offline plan was refused gets one minute of wall time there (the simulator
holds sim time at 0 until a path exists), enough to see the planner node
refuse too. A ROS run counts as passed like an offline one (arrived, no
collision).

A plan refusal's reason says whether start and goal share an 8-connected
region of free cells of the map itself (``goal_connected``): if they do,
the refusal comes from the planner's clearance (the smallest inflation is
AGV radius + ``control.margin``, and a cell only counts as clear when all of
it is that far from every wall), not from the map.

Output
------
A table (every scenario up to 50, else the failing ones; ``--all-rows``),
summary lines (scenarios, reached %, collisions, plans refused), the
breakdown per map, shape and graph, the worst cases, and each failure's
reason in one line (plan refused: error and message; collision: kind, AGVs,
time and place of the first; not reached: the leader's distance to its goal
and the worst slot error at the end). A progress line goes to stderr every
``--progress`` scenarios. ``--json`` prints one JSON object instead (keys
``scenarios``, ``reached``, ``collisions``, ``passed``, ``per_map``,
``per_shape``, ``per_graph``, ``worst``, ``failures``, ``ros``, ``rows``,
...). ``--out DIR`` writes ``summary.json`` (the same object),
``failures/<index>.yaml`` (the fleet file of every failing scenario, its
reason in a comment) and ``trajectories.png`` (up to 24 panels, failures
first: map, planned path, every AGV's track, collisions as red x).

Exit status: 0 when every scenario (and every ROS run) passed, 1 otherwise,
2 for bad arguments.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import multiprocessing
import pathlib
import signal
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import yaml

__all__ = [
    "GRAPHS",
    "MAPS",
    "MAX_TRIES",
    "SHAPES",
    "Scenario",
    "formation_slots",
    "main",
    "plot_grid",
    "print_report",
    "random_fleet",
    "run_ros",
    "run_scenario",
    "run_suite",
    "scenario",
    "summarise",
]

#: Formation shapes of :func:`formation_slots`.
SHAPES = ("wedge", "line", "column", "v", "square", "random")
#: Communication graphs of :func:`random_fleet`.
GRAPHS = ("star", "chain", "tree", "denser")
#: The shipped maps the suite cycles through by default.
MAPS = ("warehouse", "movingai-warehouse", "movingai-room")
#: Draws of :func:`random_fleet` before it gives up on a map.
MAX_TRIES = 40

BASE_FLEET = pathlib.Path(__file__).resolve().parent / "fleets" / "warehouse.yaml"
N_MIN, N_MAX = 3, 9
SPACING_MIN, SPACING_MAX = 1.0, 1.6
RANDOM_BOX_M = 3.0
AGV_RADIUS_M = 0.3
START_MARGIN_M = 0.4
GOAL_CLEARANCE_M = 0.7
GOAL_MIN_DISTANCE_M = 15.0
PERTURB_M = 0.2


def _shipped_turn_slowdown() -> float:
    import yaml

    from agv_fleet.demo import DEFAULT_FLEET

    return float(yaml.safe_load(DEFAULT_FLEET.read_text(encoding="utf-8"))["control"]["turn_slowdown"])


#: The shipped fleet's control.turn_slowdown (read from agv_fleet/fleets/warehouse.yaml).
DEFAULT_TURN_SLOWDOWN = _shipped_turn_slowdown()


# ------------------------------------------------------------- generator
def formation_slots(shape: str, n: int, spacing: float, rng: np.random.Generator | None = None,
                    max_radius: float = math.inf) -> np.ndarray:
    """Slots of ``n`` AGVs in one of :data:`SHAPES`, leader first at (0, 0).

    Parameters
    ----------
    shape : str
        One of :data:`SHAPES` (see the module docstring).
    n : int
        Number of AGVs, leader included (>= 1).
    spacing : float
        Distance between neighbouring slots, metres; for ``random`` the
        smallest distance between two slots.
    rng : numpy.random.Generator, optional
        Needed for ``random`` only.
    max_radius : float, optional
        ``random`` only: no slot farther than this from the leader (default
        no limit beyond the box).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Slots in the leader's body frame (x forward, y left); row 0 is (0, 0).

    Raises
    ------
    ValueError
        For an unknown shape, ``n < 1``, or ``random`` slots that could not
        be placed (too many for the box at this spacing).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    s = float(spacing)
    pts: list[tuple[float, float]] = [(0.0, 0.0)]
    if shape == "wedge":
        h = s * math.sqrt(3.0) / 2.0
        r = 1
        while len(pts) < n:
            pts += [(-r * h, (j - r / 2.0) * s) for j in range(r + 1)]
            r += 1
    elif shape == "line":
        k = 1
        while len(pts) < n:
            pts += [(0.0, k * s), (0.0, -k * s)]
            k += 1
    elif shape == "column":
        pts += [(-k * s, 0.0) for k in range(1, n)]
    elif shape == "v":
        c = s / math.sqrt(2.0)
        k = 1
        while len(pts) < n:
            pts += [(-k * c, k * c), (-k * c, -k * c)]
            k += 1
    elif shape == "square":
        cols = math.ceil(math.sqrt(n))
        lead = (cols - 1) // 2
        r = 0
        while len(pts) < n:
            pts += [(-r * s, (c - lead) * s) for c in range(cols) if (r, c) != (0, lead)]
            r += 1
    elif shape == "random":
        if rng is None:
            raise ValueError("shape 'random' needs an rng")
        for _ in range(50):  # random sequential placement, restarted when it jams
            pts = [(0.0, 0.0)]
            for _ in range(200 * n):
                if len(pts) == n:
                    break
                p = (float(rng.uniform(-RANDOM_BOX_M, 0.0)), float(rng.uniform(-RANDOM_BOX_M, RANDOM_BOX_M)))
                if math.hypot(*p) <= max_radius and all(math.hypot(p[0] - q[0], p[1] - q[1]) >= s for q in pts):
                    pts.append(p)
            if len(pts) == n:
                break
        else:
            raise ValueError(f"cannot place {n} random slots {s:g} m apart in the box")
    else:
        raise ValueError(f"unknown shape {shape!r}; shapes are {', '.join(SHAPES)}")
    return np.array(pts[:n], dtype=float)


def _graph(kind: str, names: list[str], rng: np.random.Generator) -> dict[str, list[str]]:
    """``receiver -> senders`` of one of :data:`GRAPHS` (names[0] the leader)."""
    g: dict[str, list[str]] = {}
    for i in range(1, len(names)):
        if kind == "star":
            g[names[i]] = [names[0]]
        elif kind == "chain":
            g[names[i]] = [names[i - 1]]
        elif kind == "tree":
            g[names[i]] = [names[int(rng.integers(0, i))]]
        elif kind == "denser":
            k = int(rng.integers(1, min(3, i) + 1))
            g[names[i]] = [names[j] for j in sorted(rng.choice(i, size=k, replace=False).tolist())]
        else:
            raise ValueError(f"unknown graph {kind!r}; graphs are {', '.join(GRAPHS)}")
    return g


@functools.cache
def _grid(map_name: str):
    from formation_planner.maps import load_map, resolve_map

    return load_map(resolve_map(map_name)).grid()


@functools.cache
def _room_m(map_name: str) -> float:
    """The clearance that 0.2 % of the map's area still has (a fixed sample):
    the largest leader clearance the generator asks for on this map."""
    from agv_common.clearance import clearance

    g = _grid(map_name)
    x0, x1, y0, y1 = g.extent
    pts = np.random.default_rng(0).uniform([x0, y0], [x1, y1], size=(40000, 2))
    return float(np.quantile(clearance(g, pts), 0.998))


def _point(rng: np.random.Generator, grid, min_clearance: float, far_from=None, min_dist: float = 0.0,
           batches: int = 40, batch: int = 2048) -> np.ndarray | None:
    """A uniform random point of the map with at least ``min_clearance`` (and
    ``min_dist`` from ``far_from``); None if none was found."""
    from agv_common.clearance import clearance

    x0, x1, y0, y1 = grid.extent
    for _ in range(batches):
        pts = rng.uniform([x0, y0], [x1, y1], size=(batch, 2))
        ok = clearance(grid, pts) >= min_clearance
        if far_from is not None:
            ok &= np.hypot(*(pts - np.asarray(far_from)).T) >= min_dist
        hits = np.flatnonzero(ok)
        if hits.size:
            return pts[hits[0]]
    return None


def _base_sections(turn_slowdown: float, safety: bool = True) -> dict:
    doc = yaml.safe_load(BASE_FLEET.read_text(encoding="utf-8"))
    planner = dict(doc.get("planner") or {})
    planner.pop("inflation_radius", None)
    control = dict(doc.get("control") or {})
    control["turn_slowdown"] = float(turn_slowdown)
    if not safety:
        control["safety"] = False
    return {"planner": planner, "control": control, "sim": dict(doc.get("sim") or {})}


def _r(v: float, nd: int = 4) -> float:
    return round(float(v), nd)


def _fits(slots: np.ndarray, room: float) -> bool:
    return float(np.hypot(slots[:, 0], slots[:, 1]).max()) + AGV_RADIUS_M + START_MARGIN_M <= room


def _slots(shape: str, n: int, spacing: float, rng: np.random.Generator, room: float) -> np.ndarray | None:
    """:func:`formation_slots` that fit a leader clearance ``room``; None when
    random slots could not be placed."""
    try:
        return formation_slots(shape, n, spacing, rng, max_radius=room - AGV_RADIUS_M - START_MARGIN_M)
    except ValueError:
        return None


def _draw(rng: np.random.Generator, map_name: str, turn_slowdown: float, shape: str | None,
          n_agvs: int | None, safety: bool = True) -> tuple[dict, dict]:
    """One fleet document and its description (shape, graph, ...), validated."""
    from agv_fleet.fleet import FleetError, parse_fleet

    grid = _grid(map_name)
    room = _room_m(map_name)
    base = _base_sections(turn_slowdown, safety)
    last = ""
    shp = shape if shape is not None else str(rng.choice(SHAPES))
    n = n_agvs if n_agvs is not None else int(rng.integers(N_MIN, N_MAX + 1))
    spacing = _r(rng.uniform(SPACING_MIN, SPACING_MAX), 3)
    for attempt in range(1, MAX_TRIES + 1):
        slots = _slots(shp, n, spacing, rng, room)
        while slots is None or not _fits(slots, room):  # pack tighter, then drop followers
            if spacing > SPACING_MIN:
                far = float(np.hypot(slots[:, 0], slots[:, 1]).max()) if slots is not None else math.inf
                scaled = spacing * (room - AGV_RADIUS_M - START_MARGIN_M) / far - 5e-4
                spacing = max(SPACING_MIN, _r(min(scaled, spacing - 0.1), 3))
            elif n > N_MIN and n_agvs is None:
                n -= 1
            else:
                break
            slots = _slots(shp, n, spacing, rng, room)
        if slots is None or not _fits(slots, room):
            last = f"a {shp} of {n} does not fit on {map_name}"
            continue
        slots = np.round(slots, 4)
        far = float(np.hypot(slots[:, 0], slots[:, 1]).max())
        start = _point(rng, grid, far + AGV_RADIUS_M + START_MARGIN_M)
        if start is None:
            last = "no start point with the clearance"
            continue
        yaw = float(rng.uniform(-math.pi, math.pi))
        perturbed = bool(rng.random() < 0.5)
        c, s = math.cos(yaw), math.sin(yaw)
        starts = start + slots @ np.array([[c, s], [-s, c]])
        if perturbed:
            ang = rng.uniform(-math.pi, math.pi, size=n)
            rad = rng.uniform(0.0, PERTURB_M, size=n)
            rad[0] = 0.0
            starts += np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        goal = _point(rng, grid, GOAL_CLEARANCE_M, far_from=start, min_dist=GOAL_MIN_DISTANCE_M)
        if goal is None:
            last = "no goal point 15 m away"
            continue
        graph_kind = str(rng.choice(GRAPHS))
        names = [f"agv{i + 1}" for i in range(n)]
        agvs: list[dict] = []
        for i, name in enumerate(names):
            entry: dict = {"name": name, "role": "leader" if i == 0 else "follower",
                           "start": [_r(starts[i, 0]), _r(starts[i, 1]), _r(yaw)]}
            if i == 0:
                entry["goal"] = [_r(goal[0]), _r(goal[1])]
            else:
                entry["slot"] = [float(slots[i, 0]), float(slots[i, 1])]
            agvs.append(entry)
        doc = {"map": map_name, **base, "agvs": agvs, "graph": _graph(graph_kind, names, rng)}
        try:
            parse_fleet(doc, source=f"scenario on {map_name}")
        except FleetError as exc:
            last = str(exc)
            continue
        meta = {"map": map_name, "n_agvs": n, "shape": shp, "graph": graph_kind, "spacing_m": spacing,
                "perturbed": perturbed, "farthest_slot_m": round(far, 3), "tries": attempt}
        return doc, meta
    raise RuntimeError(f"random_fleet: no valid fleet on {map_name} in {MAX_TRIES} draws (last: {last})")


def random_fleet(rng: np.random.Generator, map_name: str, *, turn_slowdown: float = DEFAULT_TURN_SLOWDOWN,
                 shape: str | None = None, n_agvs: int | None = None) -> dict:
    """A random fleet-file document (see the module docstring) that loads.

    Parameters
    ----------
    rng : numpy.random.Generator
        The only source of randomness.
    map_name : str
        A shipped map name (``"warehouse"``, ``"movingai-warehouse"``,
        ``"movingai-room"``) or a map file path.
    turn_slowdown : float, optional
        ``control.turn_slowdown`` of the fleet (default: the shipped fleet's).
    shape : str, optional
        Force one of :data:`SHAPES` (default: drawn).
    n_agvs : int, optional
        Force the number of AGVs (default: drawn in 3..9). A formation too
        large for the map is then only packed tighter (spacing down to
        1.0 m), never given fewer AGVs; RuntimeError if it still does not fit.

    Returns
    -------
    dict
        Keys ``map``, ``planner``, ``control``, ``sim``, ``agvs``, ``graph``
        (plain Python values, ready for ``yaml.safe_dump``) that
        :func:`agv_fleet.fleet.parse_fleet` accepts.

    Raises
    ------
    RuntimeError
        When :data:`MAX_TRIES` draws gave no valid fleet.
    """
    return _draw(rng, map_name, turn_slowdown, shape, n_agvs)[0]


@dataclass
class Scenario:
    """One scenario of a suite.

    Attributes
    ----------
    index : int
    seed : int
    doc : dict
        The fleet-file document.
    meta : dict
        ``map``, ``n_agvs``, ``shape``, ``graph``, ``spacing_m``,
        ``perturbed``, ``farthest_slot_m``, ``tries``.
    """

    index: int
    seed: int
    doc: dict
    meta: dict = field(default_factory=dict)


def scenario(seed: int, index: int, map_name: str, turn_slowdown: float = DEFAULT_TURN_SLOWDOWN,
             safety: bool = True) -> Scenario:
    """Scenario ``index`` of the suite with ``seed`` on ``map_name``
    (``numpy.random.default_rng([seed, index])``); ``safety`` False sets
    ``control.safety: false`` (the same fleet otherwise)."""
    doc, meta = _draw(np.random.default_rng([seed, index]), map_name, turn_slowdown, None, None, safety)
    return Scenario(index, seed, doc, meta)


# ---------------------------------------------------------------- running
def _num(v) -> float | None:
    """JSON-ready float (None for nan/inf/None)."""
    if v is None:
        return None
    f = float(v)
    return round(f, 4) if math.isfinite(f) else None


def _start_turn(path: np.ndarray, yaw: float, ahead_m: float = 1.0) -> float:
    """|angle| between the leader's start yaw and the path's direction over its first ``ahead_m``."""
    p = np.asarray(path, dtype=float)
    if len(p) < 2:
        return math.nan
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    d = p[min(int(np.searchsorted(s, ahead_m)), len(p) - 1)] - p[0]
    return abs(math.remainder(math.atan2(d[1], d[0]) - yaw, math.tau))


def _reason(row: dict) -> str:
    """One line: why a scenario failed ("" when it passed)."""
    if row.get("crash"):
        return f"crashed: {row['crash']}"
    if not row["plan_ok"]:
        conn = {True: " (start and goal share a free region of the map)",
                False: " (the goal is walled off on the map itself)"}.get(row.get("goal_connected"), "")
        return f"plan refused: {row['plan_error']}: {row['plan_message']}{conn}"
    if row["collisions"]:
        c = row["first_collision"]
        who = c["agv"] + (f"/{c['other']}" if c["other"] else "")
        more = f" (+{row['collisions'] - 1} more: {', '.join(row['collision_kinds'])})" if row["collisions"] > 1 else ""
        return f"collision: {c['kind']} {who} at t={c['t_s']:.1f} s, ({c['x_m']:.2f}, {c['y_m']:.2f}){more}"
    if not row["reached"]:
        t_lead = row.get("t_leader_s")
        when = (f"leader arrived at t={t_lead:.1f} s, followers not in their slots within the settle time"
                if t_lead is not None else "sim-time limit")
        return (f"not reached ({when}): leader {row['final_goal_distance_m']:.2f} m from goal, worst slot "
                f"error {row['final_worst_error_m']:.2f} m ({row['final_worst_agv']}) at t={row['t_end_s']:.1f} s")
    return ""


def run_scenario(seed: int, index: int, map_name: str, turn_slowdown: float = DEFAULT_TURN_SLOWDOWN,
                 t_max_s: float = 600.0, keep_track: bool = True, safety: bool = True) -> dict:
    """Generate and run one scenario offline; never raises.

    Parameters
    ----------
    seed, index : int
        The scenario's identity (:func:`scenario`).
    map_name : str
    turn_slowdown : float, optional
    t_max_s : float, optional
        Sim-time limit of the run (default 600 s, the demo's).
    keep_track : bool, optional
        Add the plot data under ``"_plot"`` (tracks every 0.5 s, the path,
        collision points).
    safety : bool, optional
        The AGVs' safety layer on (default) or off.

    Returns
    -------
    dict
        One row of the suite (JSON-ready apart from ``"_plot"``); ``passed``
        and ``reason`` say whether and why not it passed.
    """
    from agv_fleet.fleet import parse_fleet
    from agv_fleet.offline import agv_distance, run_offline, wall_clearance
    from formation_control.metrics import error_figures

    t0 = time.perf_counter()
    row: dict = {"index": index, "seed": seed, "map": map_name}
    try:
        sc = scenario(seed, index, map_name, turn_slowdown, safety)
    except Exception as exc:  # noqa: BLE001 - a generator failure is a result too
        row.update(crash=f"generator: {type(exc).__name__}: {exc}", passed=False,
                   wall_s=round(time.perf_counter() - t0, 2))
        row["reason"] = _reason(row)
        return row
    row.update(sc.meta)
    row["fleet"] = sc.doc
    try:
        fleet = parse_fleet(sc.doc, source=f"scenario {index}")
        run = run_offline(fleet, t_max_s=t_max_s)
    except Exception as exc:  # noqa: BLE001 - a crash of the code under test is a result
        tb = traceback.extract_tb(exc.__traceback__)[-1]
        row.update(crash=f"{type(exc).__name__}: {exc} ({pathlib.Path(tb.filename).name}:{tb.lineno})",
                   passed=False, plan_ok=False, wall_s=round(time.perf_counter() - t0, 2))
        row["reason"] = _reason(row)
        return row
    li = run.leader_index
    names = run.names
    plan = run.plan
    speed = float(fleet.setting("control", "desired_speed"))
    tol = float(fleet.setting("control", "xy_goal_tolerance"))
    goal = np.asarray(fleet.leader.goal[:2], dtype=float)
    row["goal_connected"] = _connected(fleet.map_yaml, fleet.leader.start[:2], goal)
    row.update(plan_ok=bool(plan.ok), plan_error=plan.error, plan_message=plan.message,
               path_length_m=_num(plan.length_m) if plan.ok else None,
               reached=bool(run.reached), collisions=len(run.collisions),
               collision_kinds=sorted({c.kind for c in run.collisions}),
               safety_steps=int(run.safety_steps.sum()) if run.safety_steps.size else 0,
               stalls=int(run.stalls.sum()) if run.stalls.size else 0)
    row["start_turn_deg"] = _num(math.degrees(_start_turn(plan.path, fleet.leader.start[2]))) if plan.ok else None
    row["first_collision"] = None
    if run.collisions:
        c = min(run.collisions, key=lambda c: c.t_s)
        row["first_collision"] = {"kind": c.kind, "agv": names[c.agv],
                                  "other": (names + [a.name for a in fleet.parked])[c.other]
                                  if c.other is not None else None,
                                  "t_s": round(c.t_s, 2), "x_m": round(c.x_m, 3), "y_m": round(c.y_m, 3)}
    if run.t.size:
        fig = error_figures(run.t, run.pose, run.desired, li)
        d_goal = np.hypot(*(run.pose[:, li, :2] - goal).T)
        at = np.flatnonzero(d_goal <= tol)
        final = run.errors[-1]
        worst = int(np.argmax(final))
        row.update(
            rms_m=_num(fig["rms_m"]), max_m=_num(fig["max_m"]), oscillation_m=_num(fig["oscillation_m"]),
            min_agv_distance_m=_num(agv_distance(run)),
            min_wall_clearance_m=_num(wall_clearance(run, _grid_of(fleet.map_yaml))),
            sigma_min=_num(np.min(run.sigma)),
            t_reached_s=_num(run.t_reached),
            t_leader_s=_num(run.t[at[0]]) if at.size else None,
            t_end_s=_num(run.t[-1]),
            final_goal_distance_m=_num(d_goal[-1]),
            final_worst_error_m=_num(final[worst]),
            final_worst_agv=names[worst],
        )
        nominal = plan.length_m / speed if plan.ok and speed > 0 else math.nan
        row["t_ratio"] = _num(run.t_reached / nominal) if run.reached else None
    row["passed"] = bool(plan.ok and run.reached and not run.collisions)
    row["reason"] = _reason(row)
    row["wall_s"] = round(time.perf_counter() - t0, 2)
    if keep_track and run.t.size:
        k = max(1, int(round(0.5 / max(float(np.median(np.diff(run.t))) if run.t.size > 1 else 0.05, 1e-6))))
        row["_plot"] = {"track": run.pose[::k, :, :2].astype(np.float32), "path": np.asarray(plan.path),
                        "collisions": np.array([[c.x_m, c.y_m] for c in run.collisions]).reshape(-1, 2),
                        "goal": goal, "map_yaml": fleet.map_yaml}
    elif keep_track:  # nothing driven: show the starts
        starts = np.array([a.start[:2] for a in fleet.agvs], dtype=np.float32)[None]
        row["_plot"] = {"track": starts, "path": np.zeros((0, 2)),
                        "collisions": np.zeros((0, 2)), "goal": goal, "map_yaml": fleet.map_yaml}
    return row


def _connected(map_yaml: str, a, b) -> bool:
    """Whether points ``a`` and ``b`` lie in one 8-connected region of free
    cells of the map (no inflation): a plan refusal between them is then the
    planner's clearance rule, not the map."""
    from scipy import ndimage

    g = _grid_of(map_yaml)
    lab, _ = ndimage.label(~g.occupied, structure=np.ones((3, 3), dtype=bool))
    (ax, ay), (bx, by) = g.world_to_cell(*a), g.world_to_cell(*b)
    return bool(lab[ay, ax] and lab[ay, ax] == lab[by, bx])


@functools.cache
def _grid_of(map_yaml: str):
    from formation_planner.maps import load_map

    return load_map(map_yaml).grid()


def _job(args: tuple) -> dict:
    return run_scenario(*args)


def run_suite(count: int, seed: int, maps: Sequence[str], turn_slowdown: float, jobs: int = 2,
              progress_every: int = 5, stream=sys.stderr, t_max_s: float = 600.0,
              safety: bool = True, first: int = 0) -> list[dict]:
    """Run scenarios ``first .. first+count-1`` offline; rows sorted by index.

    A progress line goes to ``stream`` every ``progress_every`` scenarios and
    after the last (None: silent).
    """
    tasks = [(seed, i, maps[i % len(maps)], turn_slowdown, t_max_s, True, safety) for i in range(first, first + count)]
    t0 = time.monotonic()
    rows: list[dict] = []

    def tick(row: dict) -> None:
        rows.append(row)
        done = len(rows)
        if stream is not None and (done % max(1, progress_every) == 0 or done == count):
            reached = sum(1 for r in rows if r.get("reached"))
            cols = sum(r.get("collisions", 0) for r in rows)
            print(f"scenario {done}/{count}: {reached} reached, {cols} collisions, "
                  f"{(time.monotonic() - t0) / 60:.1f} min elapsed", file=stream, flush=True)

    if jobs <= 1:
        for t in tasks:
            tick(_job(t))
    else:
        with multiprocessing.get_context("spawn").Pool(jobs) as pool:
            for row in pool.imap_unordered(_job, tasks):
                tick(row)
    return sorted(rows, key=lambda r: r["index"])


# ------------------------------------------------------------------- ROS
def run_ros(rows: list[dict], k: int, out: pathlib.Path, stream=sys.stderr) -> list[dict]:
    """Run the first ``k`` scenarios through the node processes
    (:func:`agv_fleet.demo.run_demo`) and compare with their offline rows."""
    from agv_fleet.demo import run_demo

    result = []
    for row in rows[:k]:
        if "fleet" not in row:
            continue
        d = out / "ros" / str(row["index"])
        d.mkdir(parents=True, exist_ok=True)
        path = d / "fleet.yaml"
        path.write_text(yaml.safe_dump(row["fleet"], sort_keys=False, default_flow_style=None), encoding="utf-8")
        if stream is not None:
            print(f"ros: scenario {row['index']} ({row['map']}, {row['shape']} of {row['n_agvs']}) ...",
                  file=stream, flush=True)
        t0 = time.monotonic()
        # a refused plan holds sim time at 0 (hold_until_path): a minute of wall time shows it
        wall = 900.0 if row.get("plan_ok") else 60.0
        try:
            s = run_demo(path, d, timeout_s=600.0, wall_timeout_s=wall, stream=None)
            err = None
        except Exception as exc:  # noqa: BLE001 - reported in the comparison
            s, err = {}, f"{type(exc).__name__}: {exc}"
        path_t = s.get("path_received_sim_s")
        driven = path_t is not None  # before a path the monitor's error is the distance to the leader
        formation_t = (s["sim_time_s"] - path_t) if driven and s.get("goal_reached") else None
        cmp = {
            "index": row["index"],
            "offline": {"reached": row.get("reached"), "collisions": row.get("collisions"),
                        "path_length_m": row.get("path_length_m"), "rms_m": row.get("rms_m"),
                        "max_m": row.get("max_m"), "leader_time_s": row.get("t_leader_s"),
                        "formation_time_s": row.get("t_reached_s")},
            "ros": {"reached": s.get("goal_reached"), "collisions": s.get("collisions"),
                    "path_length_m": s.get("path_length_m"),
                    "rms_m": s.get("formation_rms_error_m") if driven else None,
                    "max_m": s.get("formation_max_error_m") if driven else None,
                    "leader_time_s": s.get("time_to_goal_after_path_s"),
                    "formation_time_s": _num(formation_t),
                    "end_reason": s.get("end_reason", err), "wall_s": round(time.monotonic() - t0, 1)},
        }
        cmp["passed"] = bool(s.get("goal_reached") and s.get("collisions") == 0)
        cmp["differences"] = _differences(cmp["offline"], cmp["ros"])
        result.append(cmp)
    return result


def _differences(off: dict, ros: dict) -> list[str]:
    out = []
    if bool(off["reached"]) != bool(ros["reached"]):
        out.append(f"reached offline {off['reached']} vs ROS {ros['reached']} ({ros['end_reason']})")
    if off["collisions"] != ros["collisions"]:
        out.append(f"collisions offline {off['collisions']} vs ROS {ros['collisions']}")
    for key, what, tol in (("path_length_m", "path length", 0.01), ("rms_m", "rms", 0.02), ("max_m", "max", 0.05),
                           ("leader_time_s", "leader time", 0.5), ("formation_time_s", "formation time", 0.5)):
        a, b = off[key], ros[key]
        if a is None or b is None:
            if (a is None) != (b is None):
                out.append(f"{what} offline {a} vs ROS {b}")
        elif abs(a - b) > tol:
            out.append(f"{what} offline {a:.3f} vs ROS {b:.3f} ({b - a:+.3f})")
    return out


# ---------------------------------------------------------------- output
def _group(rows: list[dict], key: str) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for r in rows:
        g = out.setdefault(str(r.get(key)), {"scenarios": 0, "reached": 0, "collisions": 0, "failed": 0})
        g["scenarios"] += 1
        g["reached"] += int(bool(r.get("reached")))
        g["collisions"] += int(r.get("collisions") or 0)
        g["failed"] += int(not r.get("passed"))
    return out


def _worst(rows: list[dict], key: str, largest: bool, k: int = 3) -> list[dict]:
    vals = [r for r in rows if r.get(key) is not None]
    vals.sort(key=lambda r: r[key], reverse=largest)
    return [{"index": r["index"], key: r[key]} for r in vals[:k]]


def summarise(rows: list[dict], ros: list[dict] | None = None) -> dict:
    """The suite's summary: counts, breakdowns, worst cases, failures."""
    n = len(rows)
    reached = sum(1 for r in rows if r.get("reached"))
    return {
        "scenarios": n,
        "reached": reached,
        "reached_pct": round(100.0 * reached / n, 1) if n else None,
        "passed": sum(1 for r in rows if r.get("passed")),
        "collisions": sum(int(r.get("collisions") or 0) for r in rows),
        "scenarios_with_collisions": sum(1 for r in rows if r.get("collisions")),
        "plans_refused": sum(1 for r in rows if not r.get("plan_ok", False)),
        "per_map": _group(rows, "map"),
        "per_shape": _group(rows, "shape"),
        "per_graph": _group(rows, "graph"),
        "worst": {
            "max_m": _worst(rows, "max_m", True),
            "oscillation_m": _worst(rows, "oscillation_m", True),
            "min_wall_clearance_m": _worst(rows, "min_wall_clearance_m", False),
            "min_agv_distance_m": _worst(rows, "min_agv_distance_m", False),
            "t_ratio": _worst(rows, "t_ratio", True),
        },
        "failures": [{"index": r["index"], "reason": r["reason"]} for r in rows if not r.get("passed")],
        "ros": ros or [],
    }


def _fmt(v, spec: str = ".2f", width: int = 6) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:>{width}{spec}}"


def print_report(rows: list[dict], summary: dict, all_rows: bool) -> None:
    """The printed tables (bench output)."""
    hdr = (f"{'idx':>4} {'map':<18} {'n':>2} {'shape':<7} {'graph':<6} {'pert':<4} {'plan':<5} {'reach':<5} "
           f"{'coll':>4} {'rms':>6} {'max':>6} {'osc':>6} {'agv_d':>6} {'wall_d':>6} {'sig_mn':>6} "
           f"{'t_goal':>7} {'ratio':>5} {'turn0':>5}")
    shown = rows if all_rows else [r for r in rows if not r.get("passed")]
    print(hdr)
    print("-" * len(hdr))
    for r in shown:
        print(f"{r['index']:>4} {r['map']:<18} {r.get('n_agvs', 0):>2} {str(r.get('shape', '?')):<7} "
              f"{str(r.get('graph', '?')):<6} {'yes' if r.get('perturbed') else 'no':<4} "
              f"{'ok' if r.get('plan_ok') else 'FAIL':<5} {'yes' if r.get('reached') else 'NO':<5} "
              f"{r.get('collisions', 0):>4} {_fmt(r.get('rms_m'))} {_fmt(r.get('max_m'))} "
              f"{_fmt(r.get('oscillation_m'))} {_fmt(r.get('min_agv_distance_m'))} "
              f"{_fmt(r.get('min_wall_clearance_m'))} {_fmt(r.get('sigma_min'))} "
              f"{_fmt(r.get('t_reached_s'), '.1f', 7)} {_fmt(r.get('t_ratio'), '.2f', 5)} "
              f"{_fmt(r.get('start_turn_deg'), '.0f', 5)}")
    s = summary
    print(f"\nscenarios {s['scenarios']}: reached {s['reached']} ({s['reached_pct']} %), passed {s['passed']}, "
          f"collisions {s['collisions']} (in {s['scenarios_with_collisions']} scenarios), "
          f"plans refused {s['plans_refused']}")
    for title, key in (("map", "per_map"), ("shape", "per_shape"), ("graph", "per_graph")):
        print(f"per {title}:")
        for name, g in sorted(s[key].items()):
            print(f"  {name:<20} {g['reached']:>3}/{g['scenarios']:<3} reached, {g['collisions']:>3} collisions, "
                  f"{g['failed']:>3} failed")
    print("worst cases:")
    for key, lst in s["worst"].items():
        print(f"  {key:<22} " + ", ".join(f"#{w['index']} {w[key]:.3f}" for w in lst))
    if s["failures"]:
        print("failures:")
        for f in s["failures"]:
            print(f"  #{f['index']}: {f['reason']}")
    if s["ros"]:
        print("\noffline / ROS (lock-step node processes; times after the path; ROS end reason last):")
        print(f"{'idx':>4} {'reached':>13} {'collisions':>11} {'rms_m':>13} {'max_m':>13} {'t_leader_s':>15} "
              f"{'t_formation_s':>15}  end")
        for c in s["ros"]:
            o, q = c["offline"], c["ros"]
            print(f"{c['index']:>4} {str(o['reached']):>6}/{str(q['reached']):<6} {str(o['collisions']):>5}/"
                  f"{str(q['collisions']):<5} {_fmt(o['rms_m'], '.3f')}/{_fmt(q['rms_m'], '.3f')} "
                  f"{_fmt(o['max_m'], '.3f')}/{_fmt(q['max_m'], '.3f')} "
                  f"{_fmt(o['leader_time_s'], '.1f', 7)}/{_fmt(q['leader_time_s'], '.1f', 7)} "
                  f"{_fmt(o['formation_time_s'], '.1f', 7)}/{_fmt(q['formation_time_s'], '.1f', 7)}  {q['end_reason']}")
            for d in c["differences"] or ["no difference beyond rounding"]:
                print(f"       {d}")


def plot_grid(rows: list[dict], path: pathlib.Path, max_panels: int = 24) -> pathlib.Path | None:
    """PNG grid of trajectories, failing scenarios first (map, planned path,
    every AGV's track, collision points as red x)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = sorted([r for r in rows if "_plot" in r], key=lambda r: (bool(r.get("passed")), r["index"]))[:max_panels]
    if not chosen:
        return None
    cols = min(6, len(chosen))
    nrows = math.ceil(len(chosen) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(3.2 * cols, 3.4 * nrows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, r in zip(axes.ravel(), chosen, strict=False):
        p = r["_plot"]
        g = _grid_of(p["map_yaml"])
        ax.imshow(g.occupied, origin="lower", extent=g.extent, cmap="Greys", vmin=0, vmax=1.5,
                  interpolation="nearest")
        if len(p["path"]):
            ax.plot(p["path"][:, 0], p["path"][:, 1], "k--", lw=0.7)
        tr = p["track"]
        for i in range(tr.shape[1]):
            ax.plot(tr[:, i, 0], tr[:, i, 1], "-", lw=0.8 if i else 1.2)
            if len(tr):
                ax.plot(tr[0, i, 0], tr[0, i, 1], "o", ms=2, color="0.2")
        ax.plot(*p["goal"], "k*", ms=7)
        if len(p["collisions"]):
            ax.plot(p["collisions"][:, 0], p["collisions"][:, 1], "rx", ms=7, mew=1.5)
        status = "ok" if r.get("passed") else ("plan refused" if not r.get("plan_ok") else
                                                "collision" if r.get("collisions") else "not reached")
        ax.set_title(f"#{r['index']} {r['map']}\n{r.get('shape')} x{r.get('n_agvs')} {r.get('graph')}: {status}",
                     fontsize=7, color="k" if r.get("passed") else "tab:red")
        ax.set_aspect("equal")
        ax.set_axis_on()
        ax.tick_params(labelsize=5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _clean(row: dict) -> dict:
    return {k: v for k, v in row.items() if not k.startswith("_")}


def _terminate(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet bench scenarios``; the exit status (see the module docstring)."""
    p = argparse.ArgumentParser(prog="agv-fleet bench scenarios", description=__doc__.splitlines()[0],
                                epilog="exit status: 0 every scenario passed, 1 otherwise, 2 bad arguments")
    p.add_argument("--count", type=int, default=200, help="number of scenarios (default 200)")
    p.add_argument("--seed", type=int, default=0, help="suite seed; scenario i uses default_rng([seed, i])")
    p.add_argument("--first", type=int, default=0, metavar="I",
                   help="index of the first scenario (default 0): runs I .. I+COUNT-1, so a suite splits "
                        "into parts with the same scenarios")
    p.add_argument("--maps", nargs="+", default=list(MAPS),
                   help=f"maps scenario i cycles through (maps[i %% len]; default {' '.join(MAPS)})")
    p.add_argument("--turn-slowdown", type=float, default=DEFAULT_TURN_SLOWDOWN,
                   help=f"control.turn_slowdown of every fleet (default {DEFAULT_TURN_SLOWDOWN:g}, the shipped one)")
    p.add_argument("--safety", choices=("on", "off"), default="on",
                   help="the AGVs' safety layer (control.safety; default on)")
    p.add_argument("--t-max", type=float, default=600.0, metavar="SIM_SECONDS",
                   help="sim-time limit of each offline run (default 600, the demo's)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2; 1 runs in this process)")
    p.add_argument("--ros", type=int, default=0, metavar="K",
                   help="also run the first K scenarios through the ROS node processes (~30 s or more each)")
    p.add_argument("--out", type=pathlib.Path, default=None,
                   help="write summary.json, failures/<index>.yaml and trajectories.png here")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the tables")
    p.add_argument("--all-rows", action="store_true",
                   help="print every scenario's row (default: every row up to 50 scenarios, else failures)")
    p.add_argument("--progress", type=int, default=5, metavar="N", help="progress line every N scenarios")
    args = p.parse_args(argv)
    if args.count < 1:
        p.error("--count must be >= 1")
    if args.first < 0:
        p.error("--first must be >= 0")
    if args.ros < 0 or args.ros > args.count:
        p.error("--ros K needs 0 <= K <= --count")
    for m in args.maps:
        try:
            _grid(m)
        except Exception as exc:  # noqa: BLE001 - any map problem is a bad argument
            p.error(f"--maps {m}: {exc}")
    t0 = time.monotonic()
    # SIGTERM ends the run like Ctrl-C: the worker pool is terminated on the way
    # out instead of its processes running on as orphans
    before = signal.signal(signal.SIGTERM, _terminate)
    try:
        rows = run_suite(args.count, args.seed, args.maps, args.turn_slowdown, jobs=args.jobs,
                         progress_every=args.progress, t_max_s=args.t_max, safety=args.safety == "on",
                         first=args.first)
    finally:
        signal.signal(signal.SIGTERM, before)
    ros = run_ros(rows, args.ros, args.out or pathlib.Path("out/bench/scenarios")) if args.ros else []
    summary = summarise(rows, ros)
    ok = summary["passed"] == summary["scenarios"] and all(c["passed"] for c in ros)
    result = {"seed": args.seed, "first": args.first, "count": args.count, "maps": args.maps,
              "turn_slowdown": args.turn_slowdown, "safety": args.safety,
              **summary, "wall_time_s": round(time.monotonic() - t0, 1), "exit_code": 0 if ok else 1,
              "rows": [_clean(r) for r in rows]}
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "summary.json").write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
        fails = args.out / "failures"
        for r in rows:
            if not r.get("passed") and "fleet" in r:
                fails.mkdir(exist_ok=True)
                head = f"# scenario {r['index']} of seed {r['seed']}: {r['reason']}\n"
                (fails / f"{r['index']}.yaml").write_text(
                    head + yaml.safe_dump(r["fleet"], sort_keys=False, default_flow_style=None), encoding="utf-8")
        png = plot_grid(rows, args.out / "trajectories.png")
    if args.json:
        print(json.dumps(result))
    else:
        print_report(rows, summary, args.all_rows or args.count <= 50)
        print(f"\n{args.count} scenarios in {result['wall_time_s']:.0f} s wall ({args.jobs} jobs)")
        if args.out is not None:
            print(f"results: {args.out / 'summary.json'}" + (f", plot: {png}" if png else ""))
    return result["exit_code"]


if __name__ == "__main__":
    raise SystemExit(main())
