"""``agv-fleet bench planners``: planner quality and speed against the exact
optimum on public Moving AI maps, and how the cost grows with map size.

Every figure is measured in this run: lengths are divided by the exact
8-connected optimum (the .scen file's for the random map, A*'s elsewhere),
times by the A* time of the same query, and scipy.sparse.csgraph's Dijkstra
(the baseline a user would reach for) is timed on the same grids.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from agv_common.grid import GridMap
from formation_planner.maps import load_map, load_scenarios, package_map
from formation_planner.planning import ACO_PLANNERS, plan

__all__ = ["main"]

#: Planner rows of the quality table: (label, planner name, smooth).
ROWS = [
    ("astar", "astar", False),
    ("apf", "apf", False),
    ("aco", "aco", False),
    ("aco-goal", "aco-goal", False),
    ("apf-aco-paper", "apf-aco-paper", False),
    ("apf-aco", "apf-aco", False),
    ("apf-aco+smooth", "apf-aco", True),
    ("geodesic-aco", "geodesic-aco", False),
]
STOCHASTIC = set(ACO_PLANNERS)
#: Rows too slow for every pair: classical ACO and the paper's APF-ACO with
#: the literal Eq. 13 heuristic wander (each ant may take up to 4 x
#: free-cells steps), so they run on the first ``--slow-pairs`` scenario
#: pairs only (the table says so).
SLOW = {"aco", "apf-aco-paper"}

#: Corner-to-corner queries in Moving AI (column, row), row 0 at the top, with
#: the optimum quoted in the shared data README (checked against A* here).
CORNERS = {
    "room-32-32-4": ((3, 0), (31, 31)),
    "maze-32-32-2": ((1, 1), (31, 31)),
    "warehouse-10-20-10-2-1": ((1, 1), (159, 61)),
}


@dataclass
class Query:
    map_name: str
    grid: GridMap
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    optimum: float
    astar_s: float = float("nan")
    scipy_s: float = float("nan")


@dataclass
class Tally:
    ratios: list[float] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    time_ratios: list[float] = field(default_factory=list)
    runs: int = 0
    ok: int = 0


def _mai_xy(grid: GridMap, col: int, row: int) -> tuple[float, float]:
    return grid.cell_to_world(col, grid.height - 1 - row)


def _time_astar_and_scipy(q: Query) -> None:
    from formation_planner.exact import dijkstra_path

    res = plan(q.grid, q.start_xy, q.goal_xy, "astar")
    q.astar_s = res.time_s
    s = q.grid.index(*q.grid.world_to_cell(*q.start_xy))
    g = q.grid.index(*q.grid.world_to_cell(*q.goal_xy))
    t0 = time.perf_counter()
    dijkstra_path(q.grid, int(s), int(g))
    q.scipy_s = time.perf_counter() - t0


def build_queries(n_pairs: int | None) -> list[Query]:
    """The random-32-32-10 scenario pairs (all, or the first ``n_pairs``)
    and the three corner-to-corner queries."""
    root = "benchmarks/movingai/"
    queries = []
    grid = load_map(package_map(root + "random-32-32-10.map")).grid()
    scen = load_scenarios(package_map(root + "random-32-32-10-random-1.scen"))
    for sc in scen[: n_pairs or None]:
        queries.append(Query("random-32-32-10", grid, tuple(sc.start_xy), tuple(sc.goal_xy), sc.optimal_length))
    for name, (s, g) in CORNERS.items():
        grid = load_map(package_map(root + name + ".map")).grid()
        q = Query(name, grid, _mai_xy(grid, *s), _mai_xy(grid, *g), float("nan"))
        q.optimum = plan(grid, q.start_xy, q.goal_xy, "astar").grid_length_m
        queries.append(q)
    for q in queries:
        _time_astar_and_scipy(q)
    return queries


def _pct(a, p) -> float:
    return float(np.percentile(a, p)) if len(a) else float("nan")


def run_quality(queries: list[Query], seeds: list[int], rows, progress, slow_pairs: int) -> dict:
    """Run every planner row on every query (rows in :data:`SLOW` on the first
    ``slow_pairs`` scenario pairs and the corner queries); returns
    {(map group, label): Tally}."""
    out: dict[tuple[str, str], Tally] = {}
    scen = [q for q in queries if q.map_name == "random-32-32-10"]
    corners = [q for q in queries if q.map_name != "random-32-32-10"]
    todo = [(row, scen[:slow_pairs] + corners if row[0] in SLOW else queries) for row in rows]
    total = sum(len(qs) for _, qs in todo)
    done = 0
    for (label, name, smooth), qs in todo:
        for q in qs:
            group = q.map_name
            t = out.setdefault((group, label), Tally())
            for seed in seeds if name in STOCHASTIC else [0]:
                res = plan(q.grid, q.start_xy, q.goal_xy, name, seed=seed, smooth=smooth)
                t.runs += 1
                if res.ok:
                    t.ok += 1
                    t.ratios.append(res.length_m / q.optimum)
                    t.times.append(res.time_s)
                    t.time_ratios.append(res.time_s / q.astar_s)
            done += 1
            progress(done, total, label)
    return out


def print_quality(table: dict, queries: list[Query]) -> list[dict]:
    rows = []
    groups = list(dict.fromkeys(q.map_name for q in queries))
    hdr = (f"{'map':<24}{'planner':<16}{'success':>10}{'len/opt med':>12}{'p95':>8}{'worst':>8}"
           f"{'time med ms':>12}{'t/astar':>9}")
    print(hdr)
    print("-" * len(hdr))
    for g in groups:
        qs = [q for q in queries if q.map_name == g]
        astar_ms = 1000 * float(np.median([q.astar_s for q in qs]))
        scipy_ms = 1000 * float(np.median([q.scipy_s for q in qs]))
        opt = np.median([q.optimum for q in qs])
        for (grp, label), t in table.items():
            if grp != g:
                continue
            r = {
                "map": g, "planner": label, "runs": t.runs, "success": t.ok,
                "ratio_median": float(np.median(t.ratios)) if t.ratios else None,
                "ratio_p95": _pct(t.ratios, 95) if t.ratios else None,
                "ratio_worst": max(t.ratios) if t.ratios else None,
                "time_median_s": float(np.median(t.times)) if t.times else None,
                "time_over_astar_median": float(np.median(t.time_ratios)) if t.time_ratios else None,
            }
            rows.append(r)
            if t.ratios:
                print(f"{g:<24}{label:<16}{t.ok:>5}/{t.runs:<4}{r['ratio_median']:>12.4f}{r['ratio_p95']:>8.4f}"
                      f"{r['ratio_worst']:>8.4f}{1000 * r['time_median_s']:>12.2f}{r['time_over_astar_median']:>9.1f}")
            else:
                print(f"{g:<24}{label:<16}{t.ok:>5}/{t.runs:<4}{'-':>12}")
        print(f"{'':<24}(exact optimum median {opt:.4f} m over {len(qs)} queries; A* median {astar_ms:.2f} ms, "
              f"scipy csgraph Dijkstra median {scipy_ms:.2f} ms)")
    return rows


def upscale(grid: GridMap, size: int) -> GridMap:
    """Nearest-neighbour resampling of a square grid to ``size`` x ``size``
    cells over the same floor (resolution scaled to match)."""
    idx = (np.arange(size) * grid.height) // size
    jdx = (np.arange(size) * grid.width) // size
    return GridMap(grid.occupied[np.ix_(idx, jdx)], grid.resolution * grid.width / size, grid.origin)


#: Scaling queries on the shipped 50 m x 50 m warehouse floor, world metres:
#: the demo's corner-to-corner route, the reverse diagonal, and south to north
#: through the centre bank.
SCALING_QUERIES = (((2.5, 47.5), (47.0, 2.0)), ((5.3, 44.1), (45.2, 3.7)), ((24.6, 2.2), (25.1, 47.3)))
#: Inflation of the scaling grids: an AGV of radius 0.3 m with a 0.3 m margin.
SCALING_INFLATION_M = 0.6
SCALING_PLANNERS = ("apf-aco", "astar")


def run_scaling(sizes: list[int], seeds: list[int], progress) -> list[dict]:
    """Planning cost against map size: the shipped warehouse floor resampled
    to ``size`` x ``size`` cells (1000 is the shipped ``warehouse-5cm``, 0.05 m
    per cell), inflated by :data:`SCALING_INFLATION_M`, the three
    :data:`SCALING_QUERIES`. Per size: median time of ``apf-aco`` (every
    seed), ``astar`` and scipy's Dijkstra, and the medians of the per-query
    ratios to Dijkstra of the same query in the same run. The grid's move
    tables (its neighbour table and sparse graph) are built before any timing,
    once per grid, as the planner node builds them once per map."""
    from formation_planner.exact import dijkstra_path, prepare

    base = load_map(package_map("warehouse")).grid()
    rows = []
    for k, n in enumerate(sizes):
        g = upscale(base, n).inflate(SCALING_INFLATION_M)
        t0 = time.perf_counter()
        prepare(g)  # the move tables and A*'s landmarks, outside every timing (reported as "tables s")
        t_prepare = time.perf_counter() - t0
        times: dict[str, list[float]] = {name: [] for name in ("dijkstra", *SCALING_PLANNERS)}
        over: dict[str, list[float]] = {name: [] for name in SCALING_PLANNERS}
        ratios: list[float] = []
        factors: set[int] = set()
        fails = 0
        for start, goal in SCALING_QUERIES:
            s = int(g.index(*g.world_to_cell(*start)))
            t = int(g.index(*g.world_to_cell(*goal)))
            t0 = time.perf_counter()
            opt = g.path_length_cells(dijkstra_path(g, s, t).cells) * g.resolution
            t_dij = time.perf_counter() - t0
            times["dijkstra"].append(t_dij)
            for name in SCALING_PLANNERS:
                for sd in seeds if name in STOCHASTIC else [0]:
                    r = plan(g, start, goal, name, seed=sd, exact_ends=False)
                    if not r.ok:
                        fails += 1
                        continue
                    times[name].append(r.time_s)
                    over[name].append(r.time_s / t_dij)
                    if name == "apf-aco":
                        ratios.append(r.grid_length_m / opt)
                        factors.add(r.coarse_factor)
        rows.append({
            "size": n, "cells": n * n, "resolution_m": g.resolution, "free_cells": int(g.free_flat.sum()),
            "queries": len(SCALING_QUERIES), "failures": fails, "tables_time_s": t_prepare,
            "dijkstra_time_median_s": float(np.median(times["dijkstra"])),
            **{f"{name.replace('-', '_')}_time_median_s": float(np.median(times[name])) if times[name] else None
               for name in SCALING_PLANNERS},
            **{f"{name.replace('-', '_')}_over_dijkstra_median": float(np.median(over[name])) if over[name] else None
               for name in SCALING_PLANNERS},
            "apf_aco_over_dijkstra_worst": max(over["apf-aco"]) if over["apf-aco"] else None,
            "astar_over_dijkstra_worst": max(over["astar"]) if over["astar"] else None,
            "apf_aco_ratio_median": float(np.median(ratios)) if ratios else None,
            "apf_aco_ratio_worst": max(ratios) if ratios else None,
            "apf_aco_coarse_factors": sorted(factors),
        })
        progress(k + 1, len(sizes), f"scaling {n}x{n}")
    print(f"\nWarehouse floor resampled, inflated {SCALING_INFLATION_M:g} m, {len(SCALING_QUERIES)} queries, "
          f"{len(seeds)} apf-aco seeds each; ratios are per query against scipy Dijkstra in the same run")
    hdr = (f"{'size':>10}{'m/cell':>8}{'Dijkstra s':>11}{'A* s':>9}{'A*/Dij':>8}{'worst':>7}"
           f"{'apf-aco s':>10}{'aco/Dij':>9}{'worst':>9}{'len/opt':>9}{'worst':>8}{'factor':>8}{'tables s':>9}")
    print(hdr)
    for r in rows:
        print(f"{r['size']:>5}x{r['size']:<4}{r['resolution_m']:>8.4f}{r['dijkstra_time_median_s']:>11.4f}"
              f"{_num(r['astar_time_median_s'], 9, 4)}{_num(r['astar_over_dijkstra_median'], 8, 2)}"
              f"{_num(r['astar_over_dijkstra_worst'], 7, 2)}{_num(r['apf_aco_time_median_s'], 10, 3)}"
              f"{_num(r['apf_aco_over_dijkstra_median'], 9, 1)}{_num(r['apf_aco_over_dijkstra_worst'], 9, 1)}"
              f"{_num(r['apf_aco_ratio_median'], 9, 4)}{_num(r['apf_aco_ratio_worst'], 8, 4)}"
              f"{','.join(map(str, r['apf_aco_coarse_factors'])):>8}{r['tables_time_s']:>9.3f}"
              + (f"  ({r['failures']} failed)" if r["failures"] else ""))
    print("  factor: the block side apf-aco searched on (1 = the full grid; formation_planner.multilevel)")
    print("  tables s: building the grid's move graph and A*'s landmarks once per grid (exact.prepare), "
          "outside every timing; a first query on a new grid pays it")
    print("  targets at real resolution (>= 1000 x 1000): apf-aco <= 10 x Dijkstra with len/opt <= 1.02, "
          "A* <= 2 x Dijkstra")
    if len(rows) >= 2:
        c = np.log([r["cells"] for r in rows])
        for key, label in (("apf_aco_time_median_s", "apf-aco"), ("astar_time_median_s", "A*"),
                           ("dijkstra_time_median_s", "scipy Dijkstra")):
            if all(r[key] for r in rows):
                slope = np.polyfit(c, np.log([r[key] for r in rows]), 1)[0]
                print(f"  log-log slope of {label} time vs cells: {slope:.2f}")
    return rows


def _num(v: float | None, width: int, digits: int) -> str:
    return f"{v:>{width}.{digits}f}" if v is not None else f"{'-':>{width}}"


def plot_scaling(rows: list[dict], out: pathlib.Path) -> pathlib.Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from formation_planner.aco import AcoParams
    from formation_planner.exact import LANDMARK_MIN_CELLS

    cells = [r["cells"] for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    aco_label = f"APF-ACO (coarse-to-fine above {AcoParams().coarse_above} free cells)"
    astar_label = f"A* (landmark-bounded scipy Dijkstra above {LANDMARK_MIN_CELLS} cells)"
    for key, style, label in (("apf_aco_time_median_s", "o-", aco_label),
                              ("astar_time_median_s", "s-", astar_label),
                              ("dijkstra_time_median_s", "^-", "scipy csgraph Dijkstra")):
        ax.loglog(cells, [r[key] if r[key] else np.nan for r in rows], style, label=label)
    ax.set_xlabel("map cells")
    ax.set_ylabel("planning time per query, median [s]")
    ax.set_title("Planning cost vs map size (warehouse floor, 50 m x 50 m)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = out / "scaling.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet bench planners``."""
    p = argparse.ArgumentParser(prog="agv-fleet bench planners", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=3, help="seeds per stochastic planner (default 3)")
    p.add_argument("--slow-pairs", type=int, default=50,
                   help="scenario pairs for the slow rows aco and apf-aco-paper (default 50)")
    p.add_argument("--pairs", type=int, default=None, help="use only the first N scenario pairs (default all 461)")
    p.add_argument("--sizes", default="64,128,256,512,1000,2000",
                   help="map sizes (cells a side) of the scaling run (default 64,128,256,512,1000,2000)")
    p.add_argument("--scaling-seeds", type=int, default=3)
    p.add_argument("--skip-quality", action="store_true")
    p.add_argument("--skip-scaling", action="store_true")
    p.add_argument("--planners", default=",".join(r[0] for r in ROWS),
                   help="comma-separated subset of rows: " + ",".join(r[0] for r in ROWS))
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/bench/planners"))
    args = p.parse_args(argv)
    wanted = args.planners.split(",")
    unknown = sorted(set(wanted) - {r[0] for r in ROWS})
    if unknown:
        p.error(f"unknown planner rows {unknown}")
    rows = [r for r in ROWS if r[0] in wanted]
    args.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    def progress(done: int, total: int, what: str) -> None:
        print(f"\r[bench planners] {done}/{total} {what:<24} {time.perf_counter() - t_start:7.1f} s",
              end="" if done < total else "\n", file=sys.stderr, flush=True)

    result: dict = {"seeds": list(range(args.seeds))}
    if not args.skip_quality:
        queries = build_queries(args.pairs)
        table = run_quality(queries, list(range(args.seeds)), rows, progress, args.slow_pairs)
        result["quality"] = print_quality(table, queries)
    if not args.skip_scaling:
        sizes = [int(s) for s in args.sizes.split(",")]
        result["scaling"] = run_scaling(sizes, list(range(args.scaling_seeds)), progress)
        print(f"  plot: {plot_scaling(result['scaling'], args.out)}")
    (args.out / "planners.json").write_text(json.dumps(result, indent=1))
    print(f"  results: {args.out / 'planners.json'}  ({time.perf_counter() - t_start:.0f} s)")
    return 0
