"""``agv-fleet bench heldout``: planner quality on generated maps and pairs that
no parameter was tuned on (issue 12 item 6).

The maps are drawn by :mod:`formation_planner.maps.generate` in the style of
the Moving AI ``random-W-H-P`` and ``room-W-H-R`` families from ``--map-seed``
(default 2026, a seed the planner was never tuned on), the start/goal pairs
by :func:`~formation_planner.maps.generate.scenario_pairs` spread over the
range of optimal lengths, each with its exact 8-connected optimum. Every
pair is planned with ``--seeds`` planner seeds (``rng =
numpy.random.default_rng(seed)``) by :func:`formation_planner.planning.plan`
with ``exact_ends=False`` and no smoothing, so ``grid_length_m /
resolution`` is the cell length the optimum is measured in. The same pair's
A* and scipy csgraph Dijkstra times are measured in the same run.

Targets (issue 12): length / optimum p95 <= 1.05 and worst <= 1.10. A run
that fails counts against both (its ratio is taken as infinite for the
targets; the ratio columns are over the successful runs).

The generated maps and pairs are written to ``--out``/maps as Moving AI
``.map`` / ``.scen`` files, so any run can be repeated with ``agv-fleet
plan --map OUT/maps/NAME.map --start X,Y --goal X,Y --seed S`` (the worst
cases carry that command).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import pathlib
import re
import sys
import time
import zlib
from dataclasses import dataclass, field

import numpy as np

from agv_common.grid import GridMap
from formation_planner import aco, exact
from formation_planner.maps.generate import (
    ScenarioSet,
    pair_connectivity,
    random_map,
    room_map,
    scenario_pairs,
    scenario_text,
    write_movingai_map,
)
from formation_planner.planning import ACO_PLANNERS, PLANNERS, plan

__all__ = ["DEFAULT_MAPS", "P95_TARGET", "WORST_TARGET", "build_map", "main"]

DEFAULT_MAPS = ("random-64-64-10", "random-64-64-20", "room-64-64-8", "random-128-128-10", "room-128-128-16")
P95_TARGET = 1.05
WORST_TARGET = 1.10
#: Relative tolerance of "the run found the optimum".
HIT_RTOL = 1e-9
#: Planner files whose content the results depend on (hashed into the JSON).
_PLANNER_FILES = ("aco.py", "apf.py", "exact.py", "planning.py", "multilevel.py", "geometry.py", "cellplan.py")
_NAME = re.compile(r"^(random|room)-(\d+)-(\d+)-(\d+)$")


def _rng(map_seed: int, name: str, stream: int) -> np.random.Generator:
    """A generator fixed by the map seed, the map's name and a stream number
    (0 the map, 1 its pairs), independent of which other maps are run."""
    return np.random.default_rng(np.random.SeedSequence([int(map_seed), zlib.crc32(name.encode()), stream]))


def build_map(name: str, map_seed: int) -> GridMap:
    """The generated map ``random-W-H-P`` (P percent blocked) or
    ``room-W-H-R`` (wall spacing R) for ``map_seed``.

    Raises
    ------
    ValueError
        For a name of neither form (ParameterError for bad numbers in it).
    """
    m = _NAME.match(name)
    if not m:
        raise ValueError(f"map name {name!r} is not random-W-H-P or room-W-H-R")
    kind, w, h, k = m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4))
    if kind == "random":
        return random_map(w, h, k / 100.0, _rng(map_seed, name, 0))
    return room_map(w, h, k, _rng(map_seed, name, 0))


@dataclass
class MapCase:
    name: str
    grid: GridMap
    scen: ScenarioSet
    connectivity: float
    astar_s: list[float] = field(default_factory=list)
    dijkstra_s: list[float] = field(default_factory=list)
    runs: list[dict] = field(default_factory=list)


def _time_exact(case: MapCase) -> None:
    """Time A* and scipy Dijkstra on every pair (caches warmed first) and
    check both against the pair's optimum."""
    g = case.grid
    _ = g.neighbour_table
    exact.prepare(g)
    for i, p in enumerate(case.scen):
        s, t = int(g.index(*p.start)), int(g.index(*p.goal))
        t0 = time.perf_counter()
        a = exact.astar(g, s, t)
        t1 = time.perf_counter()
        d = exact.dijkstra_path(g, s, t)
        t2 = time.perf_counter()
        case.astar_s.append(t1 - t0)
        case.dijkstra_s.append(t2 - t1)
        for label, cp in (("A*", a), ("Dijkstra", d)):
            got = g.path_length_cells(cp.cells)
            if abs(got - p.optimum) > 1e-9 * max(1.0, p.optimum):
                raise RuntimeError(f"{case.name} pair {i}: {label} length {got!r} != scenario optimum {p.optimum!r}")


def _pct(a, q) -> float | None:
    return float(np.percentile(a, q)) if len(a) else None


def summarise(runs: list[dict]) -> dict:
    """Figures of a list of run records (one map or all of them)."""
    ok = [r for r in runs if r["ok"]]
    ratios = [r["ratio"] for r in ok]
    all_r = [r["ratio"] if r["ok"] else float("inf") for r in runs]
    p95_all = float(np.percentile(all_r, 95)) if all_r else float("nan")
    worst_all = max(all_r) if all_r else float("nan")
    return {
        "runs": len(runs),
        "successes": len(ok),
        "ratio_median": _pct(ratios, 50),
        "ratio_p95": _pct(ratios, 95),
        "ratio_worst": max(ratios) if ratios else None,
        "hit_rate": (sum(r["hit"] for r in ok) / len(runs)) if runs else None,
        "time_median_s": _pct([r["time_s"] for r in runs], 50),
        "timed_out": sum(bool(r.get("timed_out")) for r in runs),
        "coarse_runs": sum(r.get("coarse_factor", 1) > 1 for r in runs),
        "p95_met": bool(runs) and p95_all <= P95_TARGET,
        "worst_met": bool(runs) and worst_all <= WORST_TARGET,
    }


def _fmt(v: float | None, spec: str = ".4f") -> str:
    return "-" if v is None else format(v, spec)


def print_table(cases: list[MapCase], overall: dict, rows: list[dict]) -> None:
    hdr = (f"{'map':<20}{'pairs':>6}{'skip':>5}{'runs':>6}{'ok':>5}{'len/opt med':>12}{'p95':>8}{'worst':>8}"
           f"{'hit opt':>8}{'t med ms':>10}{'A* ms':>8}{'Dijk ms':>8}  targets p95<={P95_TARGET} worst<={WORST_TARGET}")
    print(hdr)
    print("-" * len(hdr))
    def line(name: str, pairs: int, skipped: int, r: dict, exact_ms: str) -> None:
        hit = "-" if r["hit_rate"] is None else f"{100 * r['hit_rate']:.0f}%"
        tmed = "-" if r["time_median_s"] is None else f"{1000 * r['time_median_s']:.0f}"
        print(f"{name:<20}{pairs:>6}{skipped:>5}{r['runs']:>6}{r['successes']:>5}"
              f"{_fmt(r['ratio_median']):>12}{_fmt(r['ratio_p95']):>8}{_fmt(r['ratio_worst']):>8}{hit:>8}"
              f"{tmed:>10}{exact_ms:>16}  {'met' if r['p95_met'] else 'MISSED':<7}"
              f"{'met' if r['worst_met'] else 'MISSED'}")

    for c, r in zip(cases, rows, strict=True):
        line(c.name, len(c.scen), c.scen.skipped, r,
             f"{1000 * r['astar_median_s']:>8.2f}{1000 * r['dijkstra_median_s']:>8.2f}")
    line("overall", sum(len(c.scen) for c in cases), sum(c.scen.skipped for c in cases), overall, "")
    for c in cases:
        s = c.scen
        print(f"  {c.name}: {c.grid.occupied.mean():.1%} blocked, largest component {s.component_fraction:.1%} of "
              f"the free cells, random free pair connected with p={c.connectivity:.3f}, optimum "
              f"{min(p.optimum for p in s):.1f}..{max(p.optimum for p in s):.1f} cells (diameter {s.diameter:.1f}); "
              f"{s.skipped} start draws skipped (no path to the main component), {s.relaxed} bands relaxed")


def _planner_hashes() -> dict[str, str]:
    root = pathlib.Path(exact.__file__).parent
    out = {}
    for f in _PLANNER_FILES:
        p = root / f
        if p.exists():
            out[f] = hashlib.sha256(p.read_bytes()).hexdigest()[:16]
    return out


def plot_case(case: MapCase, run: dict, path: pathlib.Path) -> pathlib.Path:
    """Map, optimum (A*) path and the planner's path of one run, to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = case.grid
    p = case.scen[run["pair"]]
    opt = exact.astar(g, int(g.index(*p.start)), int(g.index(*p.goal)))
    fig, ax = plt.subplots(figsize=(7, 7))
    ax.imshow(g.occupied, origin="lower", extent=g.extent, cmap="Greys", vmin=0, vmax=1.6, interpolation="nearest")
    o = g.cells_to_world(opt.cells)
    ax.plot(o[:, 0], o[:, 1], "-", color="tab:green", lw=2.5, label=f"optimum (A*) {p.optimum:.2f}")
    c = g.cells_to_world(np.asarray(run["cells"], dtype=np.int64))
    ax.plot(c[:, 0], c[:, 1], "-", color="tab:red", lw=1.4,
            label=f"{run['planner']} seed {run['seed']}: {run['length_cells']:.2f} (x{run['ratio']:.4f})")
    ax.plot(*p.start_xy, "o", color="tab:blue", ms=8, label="start")
    ax.plot(*p.goal_xy, "*", color="tab:orange", ms=12, label="goal")
    ax.set_title(f"{case.name} pair {run['pair']} seed {run['seed']}: length / optimum {run['ratio']:.4f}")
    ax.legend(loc="upper left", fontsize=8, framealpha=0.9)
    ax.set_aspect("equal")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet bench heldout``."""
    p = argparse.ArgumentParser(prog="agv-fleet bench heldout", description=__doc__.splitlines()[0])
    p.add_argument("--maps", default=",".join(DEFAULT_MAPS),
                   help="comma-separated random-W-H-P / room-W-H-R names (default: " + ",".join(DEFAULT_MAPS) + ")")
    p.add_argument("--pairs", type=int, default=20, help="start/goal pairs per map (default 20)")
    p.add_argument("--seeds", type=int, default=3, help="planner seeds 0..K-1 per pair (default 3)")
    p.add_argument("--map-seed", type=int, default=2026, help="seed of the maps and pairs (default 2026)")
    p.add_argument("--min-dist", type=float, default=8.0, help="shortest pair optimum in cells (default 8)")
    p.add_argument("--planner", choices=PLANNERS, default="apf-aco")
    p.add_argument("--map-budget", type=float, default=0.0, metavar="S",
                   help="start no new run on a map after S seconds on it (default 0: no limit); "
                        "runs go seed by seed, the pairs of a seed in a fixed random order, so a cut map keeps "
                        "whole seeds first and pairs of every length")
    p.add_argument("--off", action="append", default=[], metavar="SWITCH", choices=aco.SWITCHES,
                   help="switch an ACO addition off (repeatable; formation_planner.aco.SWITCHES), "
                        "e.g. --off prune for the ablation")
    p.add_argument("--prune-ratio", type=float, default=None, metavar="R",
                   help=f"AcoParams.prune_ratio (default {aco.AcoParams().prune_ratio:g}; the choice of it is in "
                        "BENCHMARKS.md section 2b)")
    p.add_argument("--worst", type=int, default=5, help="worst runs to list (default 5)")
    p.add_argument("--plot-worst", type=int, default=0, metavar="N",
                   help="plot the N worst runs to OUT/worst-*.png (needs matplotlib; default 0)")
    p.add_argument("--out", type=pathlib.Path, default=pathlib.Path("out/bench/heldout"))
    args = p.parse_args(argv)
    names = [n.strip() for n in args.maps.split(",") if n.strip()]
    bad = [n for n in names if not _NAME.match(n)]
    if bad or not names:
        p.error(f"bad map names {bad}: expected random-W-H-P or room-W-H-R")
    if args.pairs < 1 or args.seeds < 1:
        p.error("--pairs and --seeds must be >= 1")
    overrides: dict = {name: False for name in args.off}
    if args.prune_ratio is not None:
        overrides["prune_ratio"] = args.prune_ratio
    params = None
    if args.planner in ACO_PLANNERS:
        try:
            params = aco.AcoParams(**overrides)
            aco.switches(args.planner, params)
        except ValueError as exc:
            p.error(str(exc))
    elif overrides:
        p.error(f"--off and --prune-ratio apply to the ACO planners ({', '.join(ACO_PLANNERS)}), "
                f"not {args.planner!r}")
    maps_dir = args.out / "maps"
    maps_dir.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    hashes = _planner_hashes()

    def say(text: str) -> None:
        print(f"[bench heldout {time.perf_counter() - t_start:7.1f} s] {text}", file=sys.stderr, flush=True)

    cases: list[MapCase] = []
    for name in names:
        grid = build_map(name, args.map_seed)
        scen = scenario_pairs(grid, args.pairs, _rng(args.map_seed, name, 1), min_dist=args.min_dist)
        case = MapCase(name, grid, scen, pair_connectivity(grid))
        _time_exact(case)
        write_movingai_map(grid, maps_dir / f"{name}.map")
        (maps_dir / f"{name}.scen").write_text(scenario_text(scen, grid, f"{name}.map"))
        cases.append(case)
        say(f"{name}: {len(scen)} pairs, optimum {min(q.optimum for q in scen):.1f}..{max(q.optimum for q in scen):.1f}"
            f" cells, {scen.skipped} skipped start draws")

    log = (args.out / "runs.jsonl").open("w")
    seeds = list(range(args.seeds))
    total = sum(len(c.scen) for c in cases) * len(seeds)
    done = 0
    for case in cases:
        g = case.grid
        t_map = time.perf_counter()
        cut = False
        order = _rng(args.map_seed, case.name, 2).permutation(len(case.scen))  # a cut map keeps all lengths
        for seed in seeds:
            for i in order.tolist():
                q = case.scen[i]
                if args.map_budget and time.perf_counter() - t_map > args.map_budget:
                    cut = True
                    break
                res = plan(g, q.start_xy, q.goal_xy, planner=args.planner, rng=np.random.default_rng(seed),
                           smooth=False, exact_ends=False, params=params)
                length = res.grid_length_m / g.resolution if res.ok else None
                ratio = length / q.optimum if res.ok else None
                cells = []
                if res.ok:
                    pts = np.asarray(res.path)  # exact_ends=False: the cell centres
                    cix = np.floor((pts[:, 0] - g.origin[0]) / g.resolution).astype(np.int64)
                    ciy = np.floor((pts[:, 1] - g.origin[1]) / g.resolution).astype(np.int64)
                    cells = (ciy * g.width + cix).tolist()
                rec = {
                    "map": case.name, "pair": i, "bucket": q.bucket, "seed": seed, "planner": args.planner,
                    "start": list(q.start), "goal": list(q.goal), "optimum": q.optimum, "ok": res.ok,
                    "error": res.error, "length_cells": length, "ratio": ratio,
                    "hit": bool(res.ok and abs(ratio - 1.0) <= HIT_RTOL),
                    "time_s": res.time_s, "coarse_factor": int(getattr(res, "coarse_factor", 1)),
                    "timed_out": bool(getattr(res, "timed_out", False)),
                }
                log.write(json.dumps(rec) + "\n")
                log.flush()
                rec["cells"] = cells
                case.runs.append(rec)
                done += 1
                ratio_s = f"{ratio:.4f}" if res.ok else res.error
                say(f"{done}/{total} {case.name} pair {i} (opt {q.optimum:.1f}) seed {seed}: {ratio_s} "
                    f"in {res.time_s:.2f} s")
            if cut:
                say(f"{case.name}: --map-budget {args.map_budget:g} s reached after {len(case.runs)} runs")
                break
    log.close()

    rows = []
    for c in cases:
        r = {"map": c.name, "width": c.grid.width, "height": c.grid.height,
             "blocked_fraction": float(c.grid.occupied.mean()), "pairs": len(c.scen),
             "skipped": c.scen.skipped, "relaxed": c.scen.relaxed,
             "component_fraction": c.scen.component_fraction, "pair_connectivity": c.connectivity,
             "diameter": c.scen.diameter, "optimum_min": min(q.optimum for q in c.scen),
             "optimum_max": max(q.optimum for q in c.scen),
             "astar_median_s": float(np.median(c.astar_s)), "dijkstra_median_s": float(np.median(c.dijkstra_s)),
             "seeds_complete": len(c.runs) // len(c.scen)}
        r.update(summarise(c.runs))
        rows.append(r)
    all_runs = [r for c in cases for r in c.runs]
    overall = summarise(all_runs)
    overall["all_maps_met"] = all(r["p95_met"] and r["worst_met"] for r in rows)
    print_table(cases, overall, rows)

    def badness(r: dict) -> float:
        return r["ratio"] if r["ok"] else float("inf")

    worst = sorted(all_runs, key=badness, reverse=True)[: args.worst]
    worst_out = []
    print(f"\nworst {len(worst)} runs (re-run: agv-fleet plan --map {maps_dir}/MAP.map --start X,Y --goal X,Y "
          f"--seed S --planner {args.planner}):")
    for r in worst:
        c = next(c for c in cases if c.name == r["map"])
        q = c.scen[r["pair"]]
        cmd = (f"agv-fleet plan --map {maps_dir / (r['map'] + '.map')} --start {q.start_xy[0]:g},{q.start_xy[1]:g} "
               f"--goal {q.goal_xy[0]:g},{q.goal_xy[1]:g} --seed {r['seed']} --planner {args.planner}")
        w = {k: r[k] for k in ("map", "pair", "bucket", "seed", "ok", "error", "ratio", "optimum", "length_cells",
                               "start", "goal", "time_s")}
        w.update({"start_xy": list(q.start_xy), "goal_xy": list(q.goal_xy), "command": cmd, "cells": r["cells"]})
        worst_out.append(w)
        ratio_s = f"{r['ratio']:.4f}" if r["ok"] else r["error"]
        print(f"  {r['map']:<20} pair {r['pair']:>3} seed {r['seed']}: {ratio_s} (optimum {q.optimum:.3f}, "
              f"start cell {tuple(q.start)}, goal cell {tuple(q.goal)})")
    plots = []
    for k, r in enumerate([r for r in worst if r["ok"]][: args.plot_worst]):
        c = next(c for c in cases if c.name == r["map"])
        plots.append(str(plot_case(c, r, args.out / f"worst-{k + 1}-{r['map']}-p{r['pair']}-s{r['seed']}.png")))
        print(f"  plot: {plots[-1]}")
    result = {
        "command": "agv-fleet bench heldout " + " ".join(sys.argv[1:] if argv is None else argv),
        "config": {"maps": names, "pairs": args.pairs, "seeds": seeds, "map_seed": args.map_seed,
                   "min_dist": args.min_dist, "planner": args.planner, "map_budget_s": args.map_budget,
                   "switches_off": list(args.off), "prune_ratio": args.prune_ratio,
                   "exact_ends": False, "smooth": False},
        "targets": {"ratio_p95": P95_TARGET, "ratio_worst": WORST_TARGET, "hit_rtol": HIT_RTOL},
        "planner_file_sha256_16": hashes,
        "maps": rows, "overall": overall, "worst_cases": worst_out, "plots": plots,
        "maps_dir": str(maps_dir), "elapsed_s": time.perf_counter() - t_start,
    }
    (args.out / "heldout.json").write_text(json.dumps(result, indent=1))
    print(f"  results: {args.out / 'heldout.json'}  ({time.perf_counter() - t_start:.0f} s)")
    return 0
