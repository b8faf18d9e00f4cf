"""Print what apf-aco's ``prune`` switch changes outside the held-out bench.

The figures of BENCHMARKS.md section 2b, "Where it hurts" and "The same
seeds elsewhere":

1. room-32-32-4 from its first free cell to its last, seeds 0-4: length /
   optimum with ``prune`` (ratio 1.5), with ratio 3.0 and without it;
2. the leader paths of the shipped fleet, the test fleets and the scenario
   files with and without ``prune`` (the same or not) and their planning
   times;
3. five room-64-64-8 pairs of ``agv-fleet bench heldout --map-seed 2027``
   (written by that bench to OUT/maps): planning time with and without
   ``prune``, per pair in the same run.

Usage: python tools/prune_check.py [--heldout-maps OUT/maps]
"""

from __future__ import annotations

import argparse
import pathlib
import sys
from dataclasses import replace
from types import MappingProxyType

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agv_fleet.fleet import FleetError, load_fleet  # noqa: E402
from agv_fleet.offline import plan_for_fleet  # noqa: E402
from formation_planner import aco, exact  # noqa: E402
from formation_planner.maps import load_map, load_movingai_map, load_scenarios, package_map  # noqa: E402
from formation_planner.planning import plan  # noqa: E402

OFF = aco.AcoParams(prune=False)


def room_query() -> None:
    g = load_map(package_map("benchmarks/movingai/room-32-32-4.map")).grid()
    free = np.flatnonzero(g.free_flat)
    si, ti = int(free[0]), int(free[-1])
    opt = g.path_length_cells(exact.astar(g, si, ti).cells) * g.resolution
    s, t = g.cells_to_world([si])[0], g.cells_to_world([ti])[0]
    print(f"room-32-32-4, first free cell to last, optimum {opt:.4f} m; length / optimum for seeds 0-4:")
    for label, params in (("prune 1.5", None), ("prune 3.0", aco.AcoParams(prune_ratio=3.0)), ("no prune", OFF)):
        r = [plan(g, s, t, "apf-aco", seed=sd, exact_ends=False, params=params) for sd in range(5)]
        print(f"  {label:<10}", " ".join(f"{x.grid_length_m / opt:.4f}" for x in r))


def fleet_paths() -> None:
    files = [ROOT / "agv_fleet/fleets/warehouse.yaml", *sorted((ROOT / "tests/fleets").glob("*.yaml")),
             *sorted((ROOT / "agv_fleet/scenarios").glob("*.yaml"))]
    print("leader paths with / without prune (planning time s):")
    for f in files:
        try:
            fleet = load_fleet(f)
        except FleetError as exc:
            print(f"  {f.name}: refused by the loader ({str(exc)[:60]}...)")
            continue
        parts = []
        for form in fleet.formations:
            on = plan_for_fleet(form)
            # the fleet file's planner settings stay; only apf-aco's own prune switch goes off
            saved = aco.VARIANT_SWITCHES
            try:
                aco.VARIANT_SWITCHES = MappingProxyType({**saved, "apf-aco": replace(saved["apf-aco"], prune=False)})
                off = plan_for_fleet(form)
            finally:
                aco.VARIANT_SWITCHES = saved
            same = on.ok == off.ok and (not on.ok or np.array_equal(on.path, off.path))
            parts.append(f"{'same' if same else 'DIFFERENT'} {on.time_s:.2f}/{off.time_s:.2f}")
        print(f"  {f.name}: {', '.join(parts)}")


def heldout_pairs(maps_dir: pathlib.Path) -> None:
    g = load_movingai_map(maps_dir / "room-64-64-8.map").grid()
    pairs = load_scenarios(maps_dir / "room-64-64-8.scen")[:5]
    ratios = []
    print("room-64-64-8 (bench heldout --map-seed 2027), seed 0, time with / without prune:")
    for i, p in enumerate(pairs):
        s, t = g.cell_to_world(*p.start_cell), g.cell_to_world(*p.goal_cell)
        a = plan(g, s, t, "apf-aco", seed=0, exact_ends=False)
        b = plan(g, s, t, "apf-aco", seed=0, exact_ends=False, params=OFF)
        ratios.append(b.time_s / a.time_s)
        print(f"  pair {i}: {a.time_s:.2f} s / {b.time_s:.2f} s")
    print(f"  without / with, per pair: median {np.median(ratios):.1f}, range {min(ratios):.1f}-{max(ratios):.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--heldout-maps", type=pathlib.Path, default=None,
                    help="OUT/maps of an `agv-fleet bench heldout --map-seed 2027` run (part 3 needs it)")
    args = ap.parse_args()
    room_query()
    fleet_paths()
    if args.heldout_maps is not None:
        heldout_pairs(args.heldout_maps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
