"""Which addition does what: fleet files run offline with the control
additions beyond the paper switched on one by one
(``agv-fleet bench ablation``).

Every fleet is planned once and every configuration drives that same path
(:func:`agv_fleet.offline.run_offline` with ``path_plan``), so the rows
differ only in the control law. Configurations, each adding one thing to
the row above (control-section overrides of the fleet file):

* ``paper``: Eq. 27 as written (``normalize_by_degree: false``), rigid slots
  turning with the leader's yaw (``frame: leader``), clipped saturation, no
  formation feedback, no turn in place, ``turn_slowdown: 0``;
* ``paper+slowdown``: the same with ``turn_slowdown: 4`` (the demo before
  issue 10);
* ``+normalised``: Eq. 27 divided by the in-degree;
* ``+scaled``: saturation scaled as a whole;
* ``+path frame``: slots along the path, contracting where narrow, the
  turn round at the start;
* ``+feedback`` (the defaults): formation feedback;
* ``defaults+slowdown``: the defaults with ``turn_slowdown: 4``.

Figures per run: reached (:func:`formation_control.arrival.formation_arrived`),
collisions, formation RMS / max / oscillation
(:mod:`formation_control.metrics`) with the slots as that configuration's
followers aim at them, the same RMS against the paper's rigid slots round
the leader's actual pose (comparable across rows), minimum AGV distance and
disc-to-shelf clearance, and sim time.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

__all__ = ["CONFIGS", "main", "run_config"]

_PAPER = {"normalize_by_degree": False, "frame": "leader", "scale_saturation": False, "formation_feedback": 0.0,
          "rotate_min_angle": 4.0, "turn_slowdown": 0.0}
#: (name, control overrides) in the order of the table.
CONFIGS: tuple[tuple[str, dict], ...] = (
    ("paper", dict(_PAPER)),
    ("paper+slowdown", {**_PAPER, "turn_slowdown": 4.0}),
    ("+normalised", {**_PAPER, "normalize_by_degree": True}),
    ("+scaled", {**_PAPER, "normalize_by_degree": True, "scale_saturation": True}),
    ("+path frame", {**_PAPER, "normalize_by_degree": True, "scale_saturation": True, "frame": "path",
                     "rotate_min_angle": 0.6}),
    ("+feedback", {"turn_slowdown": 0.0}),
    ("defaults+slowdown", {"turn_slowdown": 4.0}),
)


def _load(path: pathlib.Path, control: dict):
    import yaml

    from agv_fleet.fleet import parse_fleet

    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    base = dict(doc.get("control") or {})
    for k in ("normalize_by_degree", "frame", "scale_saturation", "formation_feedback", "rotate_min_angle"):
        base.pop(k, None)
    doc["control"] = {**base, **control}
    return parse_fleet(doc, path.parent, str(path))


def run_config(job: tuple[str, str, dict]) -> dict:
    """One (fleet file, configuration) run; returns its figures."""
    from agv_fleet.fleet import FleetError
    from agv_fleet.offline import agv_distance, plan_for_fleet, run_offline, wall_clearance
    from formation_control.arrival import desired_positions
    from formation_control.metrics import error_figures
    from formation_planner.maps import load_map

    path, name, control = job
    p = pathlib.Path(path)
    try:
        fleet = _load(p, control)
    except FleetError as exc:
        return {"fleet": p.stem, "config": name, "plan_ok": False, "reached": False, "collisions": 0,
                "collision_kinds": [], "sim_time_s": 0.0, "refused": str(exc)}
    res = plan_for_fleet(_load(p, {}))  # one plan per fleet: the defaults' (the same for every row)
    run = run_offline(fleet, path_plan=res)
    row = {"fleet": p.stem, "config": name, "plan_ok": res.ok, "reached": run.reached,
           "collisions": len(run.collisions),
           "collision_kinds": sorted({c.kind for c in run.collisions}),
           "sim_time_s": float(run.t[-1]) if len(run.t) else 0.0}
    if not res.ok or not len(run.t):
        return row
    fig = error_figures(run.t, run.pose, run.desired, run.leader_index)
    from agv_fleet.offline import reference_frame

    frame, shape, _ = reference_frame(fleet, res.path, float(fleet.leader.start[2]))
    rigid = np.array([desired_positions(frame, shape, p3, "leader") for p3 in run.pose[:, run.leader_index]])
    rig = error_figures(run.t, run.pose, rigid, run.leader_index)
    grid = load_map(fleet.map_yaml).grid()
    row.update({"rms_m": fig["rms_m"], "max_m": fig["max_m"], "oscillation_m": fig["oscillation_m"],
                "rms_rigid_m": rig["rms_m"], "min_agv_distance_m": agv_distance(run),
                "min_wall_clearance_m": wall_clearance(run, grid)})
    return row


def _parser() -> argparse.ArgumentParser:
    from agv_fleet.demo import DEFAULT_FLEET

    ap = argparse.ArgumentParser(prog="agv-fleet bench ablation", description=__doc__.split("\n\n")[0])
    ap.add_argument("--fleets", nargs="+", default=[str(DEFAULT_FLEET)],
                    help="fleet files (default: the shipped warehouse.yaml); e.g. tests/fleets/*.yaml")
    ap.add_argument("--configs", nargs="+", default=[c for c, _ in CONFIGS], choices=[c for c, _ in CONFIGS],
                    metavar="NAME", help="configurations (default: all)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    return ap


def _f(v, nd=3) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet bench ablation``: prints one row per (fleet, configuration); exit 0."""
    args = _parser().parse_args(argv)
    configs = dict(CONFIGS)
    jobs = [(f, c, configs[c]) for f in args.fleets for c in args.configs]
    rows = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for k, row in enumerate(pool.map(run_config, jobs), 1):
            rows.append(row)
            print(f"[ablation] {k}/{len(jobs)} {row['fleet']} {row['config']}: reached {row['reached']}, "  # noqa: T201
                  f"collisions {row['collisions']}", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"rows": rows}, indent=2))  # noqa: T201
        return 0
    head = ("fleet", "config", "reached", "coll", "rms", "max", "osc", "rms rigid", "min agv", "min wall", "sim s")
    print(" | ".join(head))  # noqa: T201
    for r in rows:
        if "refused" in r:
            print(f"{r['fleet']} | {r['config']} | refused: {r['refused']}")  # noqa: T201
            continue
        print(" | ".join([r["fleet"], r["config"], "yes" if r["reached"] else "no",  # noqa: T201
                          f"{r['collisions']}{' ' + ','.join(r['collision_kinds']) if r['collisions'] else ''}",
                          _f(r.get("rms_m")), _f(r.get("max_m")), _f(r.get("oscillation_m")),
                          _f(r.get("rms_rigid_m")), _f(r.get("min_agv_distance_m")),
                          _f(r.get("min_wall_clearance_m")), _f(r.get("sim_time_s"), 1)]))
    for c in args.configs:
        sel = [r for r in rows if r["config"] == c and "refused" not in r]
        ok = sum(1 for r in sel if r["reached"] and r["collisions"] == 0)
        print(f"{c}: {ok}/{len(sel)} fleets reached with 0 collisions")  # noqa: T201
    return 0


if __name__ == "__main__":
    sys.exit(main())
