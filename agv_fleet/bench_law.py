"""The formation law's own cost per answer, without ROS (``agv-fleet bench law``).

``agv-fleet bench fleet`` measures a lock-step loop over DDS, where the
law's cost hides among messages, executors and other processes. This bench
runs the same controllers (:class:`formation_control.controller.FormationController`,
configured from the same parameters as the bench fleet's formation nodes)
on the same generated fleets (:func:`agv_fleet.bench_fleetgen.make_fleet`: a
leader on a 1 km straight path, followers on a grid behind it, each hearing
the one or two AGVs nearest it that are closer to the leader), closed
through :func:`agv_sim.kinematics.step` and the simulator's scans
(:func:`agv_sim.scan.scan_ranges`, the simulator's default sensor) in one
process, each follower given what its node hears (its neighbours' odometry
of the step, their ``leader_arc`` estimates of the step before), and times
every ``answer`` call with ``time.perf_counter``.

For each fleet size it runs with the safety layer (and the scans) on and
off, alternating, ``--repeat`` times, and prints the median per answer
(leader and followers apart), the law's time per step (the sum over the
AGVs: what one host process of that many formation nodes spends on the
law alone per lock-step step), and the layer's share of it (on against off,
medians of the same run). The fleets drive 40 warm-up steps before the
timed ones. The trajectory's digest is printed so that a change meant to
leave the behaviour unchanged can be checked (the same digest).

"settings ms/node" is the time to build every AGV's controller settings from
its parameters (``FORMATION.configure``, the part of a formation node's
start-up that is not ROS), from a cold start (the shared graphs and shapes
forgotten first), divided by the fleet size.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import time

import numpy as np

from agv_fleet.bench_fleetgen import DT, formation_params, make_fleet
from agv_ros.schemas import FORMATION, SIM, clear_shared_formations
from agv_sim.kinematics import make_state, step
from agv_sim.scan import scan_ranges
from formation_control.controller import FormationController, answer_many
from formation_control.safety import Scan

__all__ = ["main", "run_law"]


def _say(text: str) -> None:
    print(f"[bench law] {text}", flush=True)  # noqa: T201 - a CLI progress line


def run_law(n: int, steps: int, warmup: int, safety: bool, together: bool = False) -> dict:
    """One run of ``n`` AGVs: ``warmup`` untimed steps, then ``steps`` timed ones.

    ``together``: every step's answers in one :func:`formation_control.controller.answer_many`
    call (as a host of many formation nodes answers them), timed as a whole;
    ``leader_us`` and ``follower_us`` are then nan.

    Returns
    -------
    dict
        ``leader_us`` and ``follower_us`` (median per answer), ``step_ms``
        (median over the timed steps of the sum of every AGV's answer),
        ``digest`` (of the poses over the whole run), ``collisions``.
    """
    fleet = make_fleet(n)
    names = fleet["agents"]
    ctls = []
    clear_shared_formations()
    t_set = 0.0
    for name in names:
        params = {**formation_params(fleet, name, safety), "agent": name}
        params.pop("use_sim_time")
        t0 = time.perf_counter()
        settings = FORMATION.configure(FORMATION.resolve(params)).controller
        t_set += time.perf_counter() - t0
        ctls.append(FormationController(settings))
    x0, y0 = fleet["start"][0, :2]
    path = np.column_stack([np.linspace(x0, x0 + 1000.0, 1001), np.full(1001, y0)])
    for c in ctls:
        c.set_path(path, 0.0, 0.0)
    sim = SIM.configure(SIM.resolve({"map_yaml": "none", "agents": names, "dt": DT, "scan_enabled": safety,
                                     "start_poses": [float(v) for v in fleet["start"].ravel()]}))
    cfg, sc = sim.config, sim.scan
    state = make_state(sim.start_poses, cfg=cfg)
    rng = np.random.default_rng(sim.scan_seed)
    nb_idx = [[names.index(m) for m in c.neighbours] for c in ctls]
    cmd = np.zeros((n, 2))
    age = np.zeros(n)
    lead_t, foll_t, step_t = [], [], []
    digest = hashlib.sha1()
    collisions = 0
    arcs: list = [None] * n  # every controller's ArcEstimate of the step before (its leader_arc topic)
    for k in range(warmup + steps):
        t = state.t_s
        pose, vel = state.pose, state.vel
        ranges = scan_ranges(pose, pose[:, :2], cfg.radius_m, None, sc, rng=rng) if safety else None
        total = 0.0
        scans = []
        for i, c in enumerate(ctls):
            for j, m in enumerate(nb_idx[i]):
                c.neighbour_odometry(j, pose[m], vel[m], t)
            for j in c.arc_sources:
                if arcs[nb_idx[i][j]] is not None:
                    c.neighbour_arc(j, arcs[nb_idx[i][j]])
            scan = None if ranges is None else \
                Scan(ranges[i], sc.angle_min_rad, sc.angle_increment_rad, sc.range_min_m, sc.range_max_m, t)
            if together:
                scans.append(scan)
                continue
            t0 = time.perf_counter()
            ans = c.answer(pose[i], vel[i], t, scan)
            dt = time.perf_counter() - t0
            cmd[i] = ans.cmd
            if k >= warmup:
                total += dt
                (lead_t if i == 0 else foll_t).append(dt)
        if together:
            t0 = time.perf_counter()
            answers = answer_many(ctls, list(pose), list(vel), [t] * n, scans)
            total = time.perf_counter() - t0
            cmd[:] = [a.cmd for a in answers]
        arcs = [c.arc for c in ctls]
        if k >= warmup:
            step_t.append(total)
        digest.update(np.ascontiguousarray(pose).tobytes())
        state, cols = step(state, cmd, age, None, cfg)
        collisions += len(cols)
    return {"n": n, "safety": safety, "steps": steps,
            "leader_us": float(np.median(lead_t)) * 1e6 if lead_t else math.nan,
            "follower_us": float(np.median(foll_t)) * 1e6 if foll_t else math.nan,
            "step_ms": float(np.median(step_t)) * 1e3, "settings_ms": t_set / n * 1e3,
            "digest": digest.hexdigest()[:16],
            "collisions": collisions, "leader_x_m": float(state.pose[0, 0] - x0)}


def _us(value: float, width: int = 9) -> str:
    return f"{'-':>{width}s}" if math.isnan(value) else f"{value:{width}.0f}"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="agv-fleet bench law", description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="3,25,100", help="comma list of fleet sizes (default 3,25,100)")
    p.add_argument("--steps", type=int, default=100, help="timed steps per run (default 100)")
    p.add_argument("--warmup", type=int, default=40, help="untimed steps before them (default 40)")
    p.add_argument("--repeat", type=int, default=3, help="runs of each size and layer setting (default 3)")
    return p


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet bench law`` entry point; returns the exit code."""
    args = _parser().parse_args(argv)
    try:
        sizes = [int(v) for v in args.sizes.split(",") if v.strip()]
    except ValueError:
        _parser().error(f"--sizes must be a comma list of integers, got {args.sizes!r}")
    if not sizes or min(sizes) < 1 or args.steps < 1 or args.warmup < 0 or args.repeat < 1:
        _parser().error("sizes and --steps, --repeat must be >= 1, --warmup >= 0")
    modes = (("on", True, False), ("on, together", True, True), ("off", False, False))
    lines = ["   N layer         leader us  follower us  law ms/step  layer share  settings ms/node  digest            "
             "collisions"]
    for n in sizes:
        runs: dict[str, list[dict]] = {m[0]: [] for m in modes}
        for r in range(args.repeat):
            for name, on, together in modes:
                _say(f"N={n} layer {name}: run {r + 1} of {args.repeat}")
                runs[name].append(run_law(n, args.steps, args.warmup, on, together))
        med = {name: {key: float(np.median([x[key] for x in rs]))
                      for key in ("leader_us", "follower_us", "step_ms", "settings_ms")}
               for name, rs in runs.items()}
        for name, on, _ in modes:
            m, rs = med[name], runs[name]
            share = (1.0 - med["off"]["step_ms"] / m["step_ms"]) if on else math.nan
            digests = sorted({x["digest"] for x in rs})
            lines.append(f"{n:4d} {name:12s}  {_us(m['leader_us'])}  {_us(m['follower_us'], 11)}  "
                         f"{m['step_ms']:11.2f}  {'' if math.isnan(share) else f'{100 * share:10.0f}%'}"
                         f"{'' if not math.isnan(share) else ' ' * 11}  {m['settings_ms']:16.2f}  "
                         f"{','.join(digests):16s}  "
                         f"{max(x['collisions'] for x in rs)}")
    print(f"$ agv-fleet bench law --sizes {args.sizes} --steps {args.steps} --warmup {args.warmup} "  # noqa: T201
          f"--repeat {args.repeat}")
    print("\n".join(lines))  # noqa: T201
    print("medians over the runs; per answer: FormationController.answer (law, safety layer, unicycle mapping), "  # noqa: T201
          "wall us; law ms/step: the sum over the fleet's AGVs (together: one answer_many call for all, as a host "
          "answers them); layer share: 1 - off / on of law ms/step")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
