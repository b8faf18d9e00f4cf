"""What each part of apf-aco contributes (``agv-fleet bench planner-ablation``).

One table. Rows: the paper's algorithm (``apf-aco-paper``: Eqs. 12-13 and
16-19, with backtracking out of dead ends, the one addition it needs to run
on every map, see :mod:`formation_planner.aco`), each switch of
:class:`~formation_planner.aco.AcoParams` flipped on it alone (an addition
added, or a part of the paper removed), each switch removed from the full
planner (``apf-aco``, every switch on), both APF parts removed together from
each, and the full planner. Columns, per map: share of runs that found a
path (``ok``), share that found the exact optimum (``hit``), mean and 95th
percentile of length / exact optimum, the median iteration at which the
final best path was first found (``it``) and at which the shortest path an
ant walked itself was (``it0``: before any shortening; the same as ``it``
when nothing is shortened), and the median time per run. The exact optimum
(:func:`formation_planner.exact.astar`) heads every map's columns and
divides every length.

Maps: the two paper-style 10 x 10 maps and the classic 20 x 20 (corner to
corner, as :mod:`agv_fleet.bench_table3`), ``--pairs`` scenario pairs of
Moving AI random-32-32-10 spread over its .scen file, and the corner
queries of room-32-32-4 and maze-32-32-2 (as :mod:`agv_fleet.bench_planners`).
Each run gets ``numpy.random.default_rng(seed)``, seeds ``0 .. --seeds - 1``.

``--sweep`` runs, instead of the table, a one-at-a-time sweep of the
parameters the paper leaves open (gamma, epsilon, lambda, tau_0, T,
gamma_rho, rho_min) for ``apf-aco-paper`` on ``--sweep-maps``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agv_common.errors import PlanningError
from agv_common.grid import GridMap
from formation_planner import aco
from formation_planner.exact import astar
from formation_planner.maps import load_map, load_scenarios, package_map
from formation_planner.planning import check_query, validate_cell_path

__all__ = ["MAP_NAMES", "Query", "ablation_rows", "main", "run_cell", "SWEEP"]

_ROOT = "benchmarks/movingai/"
#: Every map the bench knows, in column order.
MAP_NAMES = ("simple-10x10", "complex-10x10", "classic-20x20", "random-32-32-10", "room-32-32-4", "maze-32-32-2")
#: The parameters the paper leaves open and the values tried (one at a time
#: from the AcoParams defaults, which are the first value's neighbours).
SWEEP = (
    ("gamma", (0.0, 1.0, 2.0, 4.0, 6.0)),
    ("epsilon", (0.1, 0.3, 0.5, 0.8, 1.0)),
    ("local_lambda", (0.02, 0.1, 0.3, 0.6)),
    ("tau_0", (0.01, 0.1, 0.5, 1.0)),
    ("stagnation_T", (0, 2, 5, 10)),
    ("gamma_rho", (0.5, 0.7, 0.9, 0.99)),
    ("rho_min", (0.01, 0.03, 0.05, 0.1)),
)
#: Row labels of the switches.
_SHORT = {"goal_heuristic": "goal_heuristic", "improve": "improve (shortening)", "prune": "prune (long walks)",
          "backtrack": "backtrack",
          "apf_heuristic": "apf_heuristic (eta_F)", "apf_seeding": "apf_seeding",
          "adaptive_rho": "adaptive_rho (Eq.18)"}


@dataclass(frozen=True)
class Query:
    """One start/goal pair on a grid, with its exact optimum in cells."""

    grid: GridMap
    start: int
    goal: int
    optimum: float


@dataclass
class Cell:
    """The runs of one row on one map."""

    runs: int = 0
    ratios: list[float] = field(default_factory=list)
    raw_ratios: list[float] = field(default_factory=list)
    hits: int = 0
    its: list[int] = field(default_factory=list)
    raw_its: list[int] = field(default_factory=list)
    times: list[float] = field(default_factory=list)
    arrived: list[float] = field(default_factory=list)  # mean share of ants at the goal per run

    def summary(self) -> dict:
        """JSON-ready figures (None where no run found a path)."""
        ok = len(self.ratios)

        def med(v):
            return float(np.median(v)) if len(v) else None

        return {
            "runs": self.runs, "ok": ok, "ok_rate": ok / self.runs if self.runs else None,
            "hit_rate": self.hits / self.runs if self.runs else None,
            "ratio_mean": float(np.mean(self.ratios)) if ok else None,
            "ratio_p95": float(np.percentile(self.ratios, 95)) if ok else None,
            "raw_ratio_mean": float(np.mean(self.raw_ratios)) if ok else None,
            "it_best_median": med(self.its), "it_raw_best_median": med(self.raw_its),
            "time_median_s": med(self.times),
            "arrived_share_mean": float(np.mean(self.arrived)) if self.arrived else None,
        }


def _query(grid: GridMap, a: int, b: int) -> Query:
    return Query(grid, int(a), int(b), grid.path_length_cells(astar(grid, a, b).cells))


def build_maps(names: list[str], pairs: int) -> dict[str, list[Query]]:
    """The queries of each named map (:data:`MAP_NAMES`)."""
    from agv_fleet.bench_planners import CORNERS
    from agv_fleet.bench_table3 import MAPS as PAPER_MAPS

    out: dict[str, list[Query]] = {}
    paper = {label: (rel, s, g) for label, rel, s, g, *_ in PAPER_MAPS}
    for name in names:
        if name in paper:
            rel, s, g = paper[name]
            grid = load_map(package_map(rel)).grid()
            out[name] = [_query(grid, *check_query(grid, s, g))]
        elif name == "random-32-32-10":
            grid = load_map(package_map(_ROOT + name + ".map")).grid()
            scen = load_scenarios(package_map(_ROOT + "random-32-32-10-random-1.scen"))
            picks = np.linspace(0, len(scen) - 1, max(1, pairs)).round().astype(int)
            out[name] = [_query(grid, *check_query(grid, scen[k].start_xy, scen[k].goal_xy))
                         for k in dict.fromkeys(picks.tolist())]
        else:
            (sc, sr), (gc, gr) = CORNERS[name]
            grid = load_map(package_map(_ROOT + name + ".map")).grid()
            flip = grid.height - 1
            out[name] = [_query(grid, int(grid.index(sc, flip - sr)), int(grid.index(gc, flip - gr)))]
    return out


def ablation_rows() -> list[tuple[str, str, dict]]:
    """(label, planner, switch overrides) of every row, in table order."""
    paper, full = aco.VARIANT_SWITCHES["apf-aco-paper"], aco.VARIANT_SWITCHES["apf-aco"]
    rows = [("paper (apf-aco-paper)", "apf-aco-paper", {})]
    for s in aco.SWITCHES:
        on = getattr(paper, s)
        rows.append((f"paper {'-' if on else '+'}{_SHORT[s]}", "apf-aco-paper", {s: not on}))
    rows.append(("paper -APF (eta_F, seeding)", "apf-aco-paper", {"apf_heuristic": False, "apf_seeding": False}))
    for s in aco.SWITCHES:
        assert getattr(full, s)
        rows.append((f"full -{_SHORT[s]}", "apf-aco", {s: False}))
    rows.append(("full -APF (eta_F, seeding)", "apf-aco", {"apf_heuristic": False, "apf_seeding": False}))
    rows.append(("full (apf-aco)", "apf-aco", {}))
    return rows


def run_cell(planner: str, params: aco.AcoParams, queries: list[Query], seeds: int,
             tick: Callable[[], None] | None = None) -> Cell:
    """Every query of one map, ``seeds`` runs each (``default_rng(seed)``)."""
    cell = Cell()
    for q in queries:
        for seed in range(seeds):
            cell.runs += 1
            t0 = time.perf_counter()
            try:
                cp = aco.run(planner, q.grid, q.start, q.goal, params=params, rng=np.random.default_rng(seed))
                validate_cell_path(q.grid, cp.cells, q.start, q.goal)
            except PlanningError:
                cell.times.append(time.perf_counter() - t0)
                if tick:
                    tick()
                continue
            cell.times.append(time.perf_counter() - t0)
            length = q.grid.path_length_cells(cp.cells)
            cell.ratios.append(length / q.optimum)
            cell.raw_ratios.append(cp.raw_history[-1] / q.optimum)
            cell.hits += int(abs(length - q.optimum) < 1e-6)
            cell.its.append(cp.best_iteration)
            cell.raw_its.append(cp.raw_best_iteration)
            cell.arrived.append(float(np.mean(cp.arrived)) / params.n_ants)
            if tick:
                tick()
    return cell


def _fmt(v, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if v is None else f"{v:>{width}{spec}}"


_COLS = (("ok", "ok_rate", ".2f", 4), ("hit", "hit_rate", ".2f", 4), ("len/opt", "ratio_mean", ".4f", 7),
         ("p95", "ratio_p95", ".4f", 7), ("it", "it_best_median", ".0f", 3), ("it0", "it_raw_best_median", ".0f", 3),
         ("ms", "time_median_s", ".0f", 6))
_GROUP = sum(w + 1 for *_, w in _COLS) + 2  # "| " + the columns joined by " " + " "


def _opt_label(qs: list[Query]) -> str:
    if len(qs) == 1:
        return f"opt {qs[0].optimum:.4f}"
    return f"opt med {np.median([q.optimum for q in qs]):.2f} ({len(qs)} pairs)"


def print_table(title: str, labels: list[str], maps: dict[str, list[Query]], summary: dict, width: int) -> None:
    """One row per label, one column group per map."""
    print(title)
    print(f"{'':<{width}}" + "".join(f"| {m:<{_GROUP - 2}}" for m in maps))
    print(f"{'':<{width}}" + "".join(f"| {_opt_label(qs):<{_GROUP - 2}}" for qs in maps.values()))
    head = " ".join(f"{h:>{w}}" for h, _, _, w in _COLS)
    print(f"{'row':<{width}}" + "".join(f"| {head} " for _ in maps))
    print("-" * (width + _GROUP * len(maps)))
    for label in labels:
        line = f"{label:<{width}}"
        for m in maps:
            s = summary[(label, m)]
            if s["time_median_s"] is not None:
                s = {**s, "time_median_s": 1000.0 * s["time_median_s"]}
            line += "| " + " ".join(_fmt(s[k], spec, w) for _, k, spec, w in _COLS) + " "
        print(line.rstrip())


def _progress_fn(total: int, t_start: float) -> Callable[[str], Callable[[], None]]:
    done = [0]

    def for_label(what: str) -> Callable[[], None]:
        def tick() -> None:
            done[0] += 1
            print(f"\r[bench planner-ablation] {done[0]}/{total} {what:<44.44} {time.perf_counter() - t_start:7.1f} s",
                  end="" if done[0] < total else "\n", file=sys.stderr, flush=True)
        return tick

    return for_label


def main(argv: list[str] | None = None) -> int:
    """Run the planner ablation (or ``--sweep``); returns a process exit code."""
    ap = argparse.ArgumentParser(prog="agv-fleet bench planner-ablation", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per query and row (default 20)")
    ap.add_argument("--maps", default=",".join(MAP_NAMES), help="comma-separated subset of " + ",".join(MAP_NAMES))
    ap.add_argument("--pairs", type=int, default=5, help="random-32-32-10 scenario pairs (default 5)")
    ap.add_argument("--rows", default=None,
                    help="comma-separated row numbers (1-based, table order) to run; default all")
    ap.add_argument("--ants", type=int, default=None, help="ants per iteration M (default Table 2: 30)")
    ap.add_argument("--iterations", type=int, default=None, help="iterations N_max (default Table 2: 50)")
    ap.add_argument("--sweep", action="store_true",
                    help="sweep the parameters the paper leaves open for apf-aco-paper instead of the table")
    ap.add_argument("--sweep-maps", default="simple-10x10,complex-10x10", help="maps of --sweep")
    ap.add_argument("--json", action="store_true", help="print one JSON object on stdout instead of the table")
    args = ap.parse_args(argv)
    if args.seeds < 1 or args.pairs < 1:
        ap.error("--seeds and --pairs must be >= 1")
    names = (args.sweep_maps if args.sweep else args.maps).split(",")
    unknown = sorted(set(names) - set(MAP_NAMES))
    if unknown:
        ap.error(f"unknown maps {unknown}; choose from {', '.join(MAP_NAMES)}")
    base = {}
    if args.ants is not None:
        base["n_ants"] = args.ants
    if args.iterations is not None:
        base["n_iterations"] = args.iterations
    try:
        params0 = aco.AcoParams(**base)
    except ValueError as exc:
        ap.error(str(exc))
    t_start = time.perf_counter()
    maps = build_maps(names, args.pairs)
    n_queries = sum(len(qs) for qs in maps.values())
    if args.sweep:
        cases = [(f"{p}={v:g}", "apf-aco-paper", {p: v}) for p, values in SWEEP for v in values]
        cases.insert(0, ("defaults", "apf-aco-paper", {}))
    else:
        cases = ablation_rows()
        if args.rows:
            try:
                keep = [int(k) - 1 for k in args.rows.split(",")]
                cases = [cases[k] for k in keep if k >= 0]
            except (ValueError, IndexError):
                ap.error(f"--rows takes numbers 1..{len(cases)}")
    progress = _progress_fn(len(cases) * n_queries * args.seeds, t_start)
    summary: dict = {}
    out_rows = []
    for label, planner, overrides in cases:
        try:
            params = dataclasses.replace(params0, **overrides)
        except ValueError as exc:
            ap.error(f"{label}: {exc}")
        sw = aco.switches(planner, params)
        for m, qs in maps.items():
            s = run_cell(planner, params, qs, args.seeds, progress(f"{label} on {m}")).summary()
            summary[(label, m)] = s
            out_rows.append({"row": label, "planner": planner, "overrides": overrides,
                             "switches": dataclasses.asdict(sw), "map": m, **s})
    wall = time.perf_counter() - t_start
    result = {
        "bench": "planner-ablation", "mode": "sweep" if args.sweep else "ablation", "seeds": args.seeds,
        "params": {"n_ants": params0.n_ants, "n_iterations": params0.n_iterations, "alpha": params0.alpha,
                   "beta": params0.beta, "rho": params0.rho},
        "maps": [{"map": m, "queries": len(qs), "optimum": [q.optimum for q in qs]} for m, qs in maps.items()],
        "rows": out_rows, "wall_s": wall,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    p = params0
    what = "apf-aco-paper, one parameter varied from the AcoParams defaults" if args.sweep else "planner ablation"
    title = (f"{what}: M={p.n_ants}, N_max={p.n_iterations}, alpha={p.alpha:g}, beta={p.beta:g}, "
             f"rho={p.rho:g}; {args.seeds} seeds per query; ok/hit = share of runs with a path / the exact "
             f"optimum; len/opt mean and p95; it/it0 = median iteration of the best path / of the best "
             f"ant-walked path; ms = median time per run")
    width = max(len(c[0]) for c in cases) + 1
    print_table(title, [c[0] for c in cases], maps, summary, width)
    print(f"total time {wall:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
