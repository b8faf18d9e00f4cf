"""The collision-avoidance scenarios, offline, with the safety layer on and
off (``agv-fleet bench safety``).

The scenarios are shipped fleet files (:data:`SCENARIOS_DIR`, each file's
comment says what it sets up): two formations whose paths cross at an aisle
junction (``crossing``), two formations head-on in one aisle
(``head_on``), a column meeting a parked AGV the map does not show
(``parked_aisle``), a line abreast that must end facing the other way
(``uturn``: a 180 degree turn at the goal).
Each runs with :func:`agv_fleet.offline.run_offline` (the nodes' cores, the
simulator's step and scans) once per ``--safety`` setting
(``control.safety`` overridden); the tests in ``tests/test_formations.py``
and ``tests/test_collision_avoidance.py`` assert on the same files.

Figures per run: every formation reached its goal, its arrival sim time,
collisions (simulator reports: one per AGV that hit something) and the
first one, stalls the safety layers reported, re-plans the stalled leaders
asked for, the smallest gap between two AGV discs (centre distance minus
two radii, parked AGVs included), steps in which a safety layer changed a
command, and wall time.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

__all__ = ["SCENARIOS_DIR", "main", "run_one", "scenario_files"]

#: The shipped scenario fleet files.
SCENARIOS_DIR = pathlib.Path(__file__).resolve().parent / "scenarios"


def scenario_files() -> list[pathlib.Path]:
    """Every shipped scenario, by name."""
    return sorted(SCENARIOS_DIR.glob("*.yaml"))


def _min_gap(run) -> float:
    """Smallest disc-to-disc gap over the run (parked discs included)."""
    p = run.pose[:, :, :2]
    if p.shape[0] == 0:
        return math.nan
    pts = np.concatenate([p, np.broadcast_to(run.parked, (p.shape[0], *run.parked.shape))], axis=1)
    d = np.hypot(*(pts[:, :, None, :] - pts[:, None, :, :]).transpose(3, 0, 1, 2))
    n = p.shape[1]
    iu = np.triu_indices(pts.shape[1], 1)
    keep = iu[0] < n  # pairs with at least one driven AGV
    return float(d[:, iu[0][keep], iu[1][keep]].min()) - 2.0 * run.radius_m


def run_one(job: tuple[str, bool, float]) -> dict:
    """One scenario file with the safety layer on or off: its row."""
    import yaml

    from agv_fleet.fleet import FleetError, parse_fleet
    from agv_fleet.offline import run_offline

    path, safety, t_max_s = job
    p = pathlib.Path(path)
    row: dict = {"scenario": p.stem, "safety": safety}
    doc = yaml.safe_load(p.read_text(encoding="utf-8"))
    doc.setdefault("control", {})["safety"] = safety
    t0 = time.perf_counter()
    try:
        fleet = parse_fleet(doc, p.parent, str(p))
    except FleetError as exc:
        row["refused"] = str(exc)
        return row
    run = run_offline(fleet, t_max_s=t_max_s)
    names = run.names + [a.name for a in fleet.parked]
    first = min(run.collisions, key=lambda c: c.t_s) if run.collisions else None
    row.update(
        formations={f.leader: {"reached": f.reached, "t_reached_s": None if math.isnan(f.t_reached)
                               else round(f.t_reached, 2), "plan_ok": bool(f.plan.ok)} for f in run.formations},
        reached=bool(run.reached),
        collisions=len(run.collisions),
        first_collision=None if first is None else {
            "t_s": round(first.t_s, 2), "agv": names[first.agv], "kind": first.kind,
            "other": names[first.other] if first.other is not None else None},
        stalls=int(run.stalls.sum()), replans=len(run.replans),
        safety_steps=int(run.safety_steps.sum()),
        min_gap_m=round(_min_gap(run), 3),
        sim_time_s=round(float(run.t[-1]), 2) if run.t.size else 0.0,
        wall_s=round(time.perf_counter() - t0, 2),
    )
    return row


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agv-fleet bench safety", description=__doc__.split("\n\n")[0])
    p.add_argument("fleets", nargs="*", type=pathlib.Path,
                   help="fleet files (default: every shipped scenario in agv_fleet/scenarios)")
    p.add_argument("--safety", nargs="+", choices=("on", "off"), default=["on", "off"],
                   help="runs per scenario (default: on off)")
    p.add_argument("--t-max", type=float, default=600.0, metavar="SIM_SECONDS", help="sim-time limit (default 600)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    return p


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet bench safety``: one row per (scenario, safety setting); exit 0."""
    args = _parser().parse_args(argv)
    files = args.fleets or scenario_files()
    missing = [str(f) for f in files if not f.is_file()]
    if missing:
        print(f"agv-fleet bench safety: no such fleet file: {', '.join(missing)}", file=sys.stderr)  # noqa: T201
        return 2
    jobs = [(str(f), s == "on", args.t_max) for f in files for s in args.safety]
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for k, row in enumerate(pool.map(run_one, jobs), 1):
            rows.append(row)
            print(f"[safety] {k}/{len(jobs)} {row['scenario']} safety {'on' if row['safety'] else 'off'}: "  # noqa: T201
                  f"reached {row.get('reached')}, collisions {row.get('collisions')}", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"rows": rows}, indent=2))  # noqa: T201
        return 0
    print("scenario | safety | reached (per formation, sim s) | coll | first collision | stalls | "  # noqa: T201
          "replans | min gap m | modified steps | wall s")
    for r in rows:
        on = "on" if r["safety"] else "off"
        if "refused" in r:
            print(f"{r['scenario']} | {on} | refused: {r['refused']}")  # noqa: T201
            continue
        per = ", ".join(f"{k} {v['t_reached_s'] if v['reached'] else 'no'}" for k, v in r["formations"].items())
        fc = r["first_collision"]
        first = "-" if fc is None else f"{fc['agv']} hit {fc['other'] or fc['kind']} at {fc['t_s']} s"
        print(" | ".join([r["scenario"], on, per, str(r["collisions"]), first, str(r["stalls"]),  # noqa: T201
                          str(r["replans"]), f"{r['min_gap_m']:.3f}", str(r["safety_steps"]), f"{r['wall_s']:.1f}"]))
    for s in args.safety:
        sel = [r for r in rows if r["safety"] == (s == "on") and "refused" not in r]
        ok = sum(1 for r in sel if r["reached"] and r["collisions"] == 0)
        print(f"safety {s}: {ok}/{len(sel)} scenarios: every formation arrived with 0 collisions")  # noqa: T201
    return 0


if __name__ == "__main__":
    sys.exit(main())
