"""Benchmark reproducing the paper's Table 3 (and its Table 1 sweeps).

``agv-fleet bench table3 [--seeds N] [--out DIR] [--quick] [--planners P,...]``
runs the classical ACO (``aco``, Eq. 13 read literally), the goal-heuristic
ACO (``aco-goal``), the paper's improved algorithm as written
(``apf-aco-paper``) and ours (``apf-aco``) with Table 2 parameters on the
two 10 x 10 paper-style maps and the classic 20 x 20 map, prints a Table 3
style summary beside the exact optimum (A*) and the paper's figure, then the
one-at-a-time sweeps of Table 1 for the ``--planners`` (default ``aco``,
``apf-aco-paper`` and ``apf-aco``), and writes PNGs of the paths and
convergence curves into ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import numpy as np

from formation_planner.aco import AcoParams
from formation_planner.exact import astar
from formation_planner.maps import load_map, package_map
from formation_planner.planning import ACO_PLANNERS, check_query, plan

__all__ = ["main", "MAPS", "PLANNERS"]

#: (label, package map, start, goal, paper's ACO figure, paper's APF-ACO figure)
MAPS = (
    ("simple-10x10", "benchmarks/paper/paper-simple-10x10.map", (0.5, 0.5), (9.5, 9.5),
     "14.5721 @27", "12.7280 @13"),
    ("complex-10x10", "benchmarks/paper/paper-complex-10x10.map", (0.5, 0.5), (9.5, 9.5),
     "14.7286 @29", "14.4854 @14"),
    ("classic-20x20", "benchmarks/paper/classic-20x20.map", (0.5, 19.5), (19.5, 0.5), "-", "-"),
)
#: (row label, planner, AcoParams overrides). "apf-aco-paper" is the paper's
#: Eqs. 12-13 and 16-19 as written; "apf-aco-rules" is apf-aco with the
#: geometric shortening of ant paths and the pruning of long walks switched
#: off (the paper's algorithm plus our goal-distance heuristic), so that what
#: they add is measured, not assumed. ``agv-fleet bench planner-ablation`` flips every
#: switch.
PLANNERS = (
    ("aco", "aco", {}),
    ("aco-goal", "aco-goal", {}),
    ("apf-aco-paper", "apf-aco-paper", {}),
    ("apf-aco", "apf-aco", {}),
    ("apf-aco-rules", "apf-aco", {"improve": False, "prune": False}),
)
#: Planners of the Table 1 sweeps by default.
TABLE1_PLANNERS = ("aco", "apf-aco-paper", "apf-aco")
SWEEPS = (("alpha", (0.0, 0.5, 1.0, 2.0, 4.0)), ("beta", (0.0, 3.0, 6.0, 7.0, 10.0)),
          ("rho", (0.1, 0.3, 0.5, 0.7, 0.9)))


def _progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _table3(seeds: int, out: pathlib.Path) -> dict:
    rows = []
    runs: dict = {}
    hdr = (f"{'map':14s} {'planner':13s} {'optimum':>8s} {'best':>8s} {'mean':>8s} {'std':>7s} "
           f"{'hit opt':>8s} {'med it':>6s} {'med t/s':>8s}  paper")
    print("Table 3 (Table 2 parameters: M=30, N_max=50, alpha=1, beta=6, rho=0.1, Q=10)")
    print(hdr)
    print("-" * len(hdr))
    for label, rel, s, g, paper_aco, paper_apf in MAPS:
        grid = load_map(package_map(rel)).grid()
        a, b = check_query(grid, s, g)
        opt = grid.path_length_cells(astar(grid, a, b).cells) * grid.resolution
        for name, planner, overrides in PLANNERS:
            _progress(f"table3: {label} {name} ({seeds} seeds)")
            params = dataclasses.replace(AcoParams(), **overrides)
            res = [plan(grid, s, g, planner, params=params, seed=k) for k in range(seeds)]
            bad = [r for r in res if not r.ok]
            if bad:
                print(f"{label:14s} {name:13s} {len(bad)} failures: {bad[0].message}")
            ok = [r for r in res if r.ok]
            lens = np.array([r.length_m for r in ok])
            its = np.array([r.best_iteration for r in ok])
            ts = np.array([r.time_s for r in res])
            hit = int(np.sum(np.abs(lens - opt) < 1e-6))
            paper = {"aco": paper_aco, "apf-aco": paper_apf, "apf-aco-rules": paper_apf,
                     "apf-aco-paper": paper_apf}.get(name, "-")
            print(f"{label:14s} {name:13s} {opt:8.4f} {lens.min():8.4f} {lens.mean():8.4f} "
                  f"{lens.std():7.4f} {hit:>3d}/{seeds:<4d} {np.median(its):6.1f} "
                  f"{np.median(ts):8.4f}  {paper}")
            runs[(label, name)] = (grid, ok)
            rows.append((label, name, opt, lens, its, ts))
    return runs


def _speed(seeds: int) -> None:
    """Median APF-ACO time (Table 2 parameters) on the 10 x 10 maps and the
    shipped 50 x 50 warehouse, with A*'s time on the same query beside it."""
    print()
    print(f"Speed: apf-aco with Table 2 parameters, median over {seeds} seeds, A* (exact) in the same run")
    print(f"{'map':22s} {'cells':>6s} {'apf-aco med s':>14s} {'p90 s':>7s} {'A* med s':>9s} {'ratio':>7s} "
          f"{'len/opt med':>11s}")
    cases = [(label, rel, s, g) for label, rel, s, g, *_ in MAPS[:2]]
    cases.append(("warehouse-50x50", "warehouse", (1.8, 48.5), (49.5, 0.5)))
    for label, rel, s, g in cases:
        _progress(f"speed: {label}")
        grid = load_map(package_map(rel)).grid()
        ref = [plan(grid, s, g, "astar") for _ in range(max(seeds, 5))]
        res = [plan(grid, s, g, "apf-aco", seed=k) for k in range(seeds)]
        t = np.array([r.time_s for r in res])
        t_ref = float(np.median([r.time_s for r in ref]))
        ratio = np.median([r.length_m / ref[0].length_m for r in res if r.ok])
        print(f"{label:22s} {grid.n_cells:6d} {np.median(t):14.4f} {np.percentile(t, 90):7.4f} {t_ref:9.5f} "
              f"{np.median(t) / t_ref:7.0f} {ratio:11.4f}")


def _table1(runs_per: int, planners: tuple[str, ...] = TABLE1_PLANNERS) -> None:
    print()
    print(f"Table 1 sweeps on simple-10x10, {runs_per} runs each, one parameter varied from "
          "Table 2 (mean path length; the paper's Table 1 is for its classical ACO; "
          "exact optimum 12.7279)")
    label, rel, s, g, *_ = MAPS[0]
    grid = load_map(package_map(rel)).grid()
    width = max(len(n) for n in planners)
    for pname, values in SWEEPS:
        for name in planners:
            cells = []
            for v in values:
                _progress(f"table1: {name} {pname}={v:g}")
                params = dataclasses.replace(AcoParams(), **{pname: v})
                res = [plan(grid, s, g, name, params=params, seed=k) for k in range(runs_per)]
                lens = [r.length_m for r in res if r.ok]
                cells.append(f"{pname}={v:g}: {np.mean(lens):7.4f}" if lens else f"{pname}={v:g}: fail")
            print(f"  {name:{width}s} " + "  ".join(cells))


def _figures(runs: dict, out: pathlib.Path) -> list[pathlib.Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    labels = sorted({k[0] for k in runs}, key=[m[0] for m in MAPS].index)
    colours = {"aco": "tab:red", "aco-goal": "tab:orange", "apf-aco": "tab:blue", "apf-aco-rules": "tab:green",
               "apf-aco-paper": "tab:purple"}
    for label in labels:
        fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(10, 4.5))
        grid = None
        for name, *_ in PLANNERS:
            grid, ok = runs[(label, name)]
            if not ok:
                continue
            best = min(ok, key=lambda r: r.length_m)
            ax0.plot(best.path[:, 0], best.path[:, 1], "-o", ms=3, color=colours[name],
                     label=f"{name} {best.length_m:.4f}")
            hist = np.array([r.history_m for r in ok if len(r.history_m) == len(ok[0].history_m)])
            ax1.plot(np.arange(1, hist.shape[1] + 1), np.mean(hist, axis=0),
                     color=colours[name], label=f"{name} (mean of {hist.shape[0]} seeds)")
        if grid is not None:
            ax0.imshow(grid.occupied, origin="lower", cmap="Greys", extent=grid.extent, alpha=0.8)
        ax0.set_title(f"{label}: best path per planner")
        ax0.set_aspect("equal")
        ax0.legend(fontsize=7)
        ax1.set_title("convergence: best length per iteration")
        ax1.set_xlabel("iteration")
        ax1.set_ylabel("length / m")
        ax1.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"table3-{label}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    """Run the Table 3 / Table 1 benchmark; returns a process exit code."""
    ap = argparse.ArgumentParser(prog="agv-fleet bench table3", description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per map and planner (default 20)")
    ap.add_argument("--out", default="out/bench/table3", help="directory for the PNGs")
    ap.add_argument("--quick", action="store_true",
                    help="3 seeds and 3 runs per Table 1 setting (a smoke run)")
    ap.add_argument("--planners", default=",".join(TABLE1_PLANNERS),
                    help="comma-separated ACO planners of the Table 1 sweeps (default "
                         f"{','.join(TABLE1_PLANNERS)})")
    args = ap.parse_args(argv)
    if args.seeds < 1:
        ap.error("--seeds must be >= 1")
    table1 = tuple(args.planners.split(","))
    unknown = sorted(set(table1) - set(ACO_PLANNERS))
    if unknown:
        ap.error(f"--planners: unknown {unknown}; choose from {', '.join(ACO_PLANNERS)}")
    seeds = 3 if args.quick else args.seeds
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    runs = _table3(seeds, out)
    _speed(seeds)
    _table1(3 if args.quick else 10, table1)
    for p in _figures(runs, out):
        print(f"wrote {p}")
    print(f"total time {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
