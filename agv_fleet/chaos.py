"""``agv-fleet chaos [FLEET] [--kills N] [--seed S]``: the demo with nodes
killed at random moments, to see the fleet survive its own processes.

The kills: ``N`` moments drawn uniformly (``numpy.random.default_rng(S)``)
between 5 s of sim time and 80 % of the sim time the same fleet needs
without faults (a baseline run first; ``--no-baseline``: 80 % of
``--horizon``), each killing one node drawn among the formation nodes and
the planners and the simulator, with SIGKILL or SIGTERM (one of two). A
node that is down (waiting for its restart) when its moment comes is
killed at the next moment it runs. The supervisor restarts the killed
nodes by the fleet's policy (a restarted simulator goes on from its state
file, :mod:`agv_sim.checkpoint`, a restarted planner publishes its saved
path again, :mod:`formation_planner.plan_state`). ``--kill-at
NODE=T[:SIGNAL]`` (repeated) names the kills instead, to replay one.

Printed, and written to ``OUT/chaos.json``: goal reached, collisions, the
kills done, restarts, the sim time to the goal against the baseline's
(time lost), node processes of the run still alive after it (orphans:
processes on the run's ROS domain running a node module), and the Fast DDS
shared-memory segments left as zombies among those the killed processes
had mapped (:mod:`agv_fleet.shm`; removed after they are counted). Exit 0 when the goal was reached with no
collision and no orphan.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import signal
import sys

import numpy as np

__all__ = ["main", "parse_kill_at", "plan_kills"]


def plan_kills(rng: np.random.Generator, kills: int, t_end_s: float, labels: list[str]) -> list[tuple[float, str, str]]:
    """``kills`` (sim time, node label, signal name), sorted by time, times
    uniform in [5 s, ``t_end_s``], nodes uniform among ``labels``."""
    times = np.sort(rng.uniform(5.0, max(5.0, t_end_s), kills))
    who = rng.integers(0, len(labels), kills)
    how = rng.integers(0, 2, kills)
    sigs = ("SIGKILL", "SIGTERM")
    return [(float(t), labels[int(k)], sigs[int(h)]) for t, k, h in zip(times, who, how, strict=True)]


def _orphans(domain: int) -> list[int]:
    """Node processes on ROS domain ``domain`` still alive."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit() or int(d) == os.getpid():
            continue
        try:
            argv = pathlib.Path(f"/proc/{d}/cmdline").read_bytes()
            env = pathlib.Path(f"/proc/{d}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"agv_ros." in argv and f"ROS_DOMAIN_ID={domain}".encode() in env:
            out.append(int(d))
    return out


def _parser() -> argparse.ArgumentParser:
    from agv_fleet.demo import DEFAULT_FLEET

    p = argparse.ArgumentParser(prog="agv-fleet chaos", description=__doc__.split("\n\n")[0])
    p.add_argument("fleet", nargs="?", default=str(DEFAULT_FLEET), help="fleet YAML (default: the shipped demo)")
    p.add_argument("--kills", type=int, default=10, help="nodes to kill (default 10)")
    p.add_argument("--seed", type=int, default=0, help="seed of the kill plan (default 0)")
    p.add_argument("--out", default="out/chaos", help="output directory (default out/chaos)")
    p.add_argument("--no-baseline", action="store_true", help="skip the run without faults (no time-lost figure)")
    p.add_argument("--baseline", type=float, default=None, metavar="SIM_SECONDS",
                   help="the sim time of a run without faults, measured before: no baseline run")
    p.add_argument("--horizon", type=float, default=120.0, metavar="SIM_SECONDS",
                   help="with --no-baseline: the kills fall before 80 %% of this (default 120)")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: as the demo)")
    p.add_argument("--kill-at", action="append", default=[], metavar="NODE=T[:SIGNAL]",
                   help="kill NODE (a label: agv_sim, planner, agv2/formation, ...) at sim time T with SIGNAL "
                        "(SIGKILL, the default, or SIGTERM); repeat for more; replaces the random plan "
                        "(--kills, --seed)")
    return p


def parse_kill_at(specs: list[str], labels: list[str]) -> list[tuple[float, str, str]]:
    """``["planner=112", "agv2/formation=30:SIGTERM"]`` -> the kill plan,
    sorted by time.

    Raises
    ------
    ValueError
        For a spec not of the form ``NODE=T[:SIGNAL]``, a node not among
        ``labels``, a negative or non-finite time, or another signal.
    """
    plan = []
    for spec in specs:
        label, eq, rest = spec.partition("=")
        when, _, sig = rest.partition(":")
        sig = sig or "SIGKILL"
        if not eq or not label:
            raise ValueError(f"--kill-at {spec!r}: expected NODE=T[:SIGNAL]")
        if label not in labels:
            raise ValueError(f"--kill-at {spec!r}: no node {label!r} in this fleet (its nodes: {', '.join(labels)})")
        try:
            t = float(when)
        except ValueError:
            raise ValueError(f"--kill-at {spec!r}: the time {when!r} is not a number of seconds") from None
        if not (math.isfinite(t) and t >= 0.0):
            raise ValueError(f"--kill-at {spec!r}: the time must be >= 0 s and finite")
        if sig not in ("SIGKILL", "SIGTERM"):
            raise ValueError(f"--kill-at {spec!r}: the signal must be SIGKILL or SIGTERM")
        plan.append((t, label, sig))
    return sorted(plan)


def main(argv: list[str] | None = None) -> int:
    """``agv-fleet chaos``; returns the exit code."""
    from agv_fleet.demo import run_demo
    from agv_fleet.fleet import FleetError, load_fleet
    from agv_fleet.processes import claim_domain_id
    from agv_fleet.shm import clean_zombie_segments, segments_of, zombie_segments

    args = _parser().parse_args(argv)
    if args.kills < 0:
        print("agv-fleet chaos: --kills must be >= 0", file=sys.stderr)  # noqa: T201
        return 2
    try:
        fleet = load_fleet(args.fleet)
    except FleetError as exc:
        print(f"agv-fleet chaos: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    try:
        named = parse_kill_at(args.kill_at, fleet.node_labels)  # checked before any run
    except ValueError as exc:
        print(f"agv-fleet chaos: {exc}", file=sys.stderr)  # noqa: T201
        return 2
    out = pathlib.Path(args.out)
    domain = args.domain_id if args.domain_id is not None else int(os.environ.get("ROS_DOMAIN_ID") or
                                                                      claim_domain_id())
    say = print  # noqa: T201
    base = None
    if args.baseline is not None:
        base = {"sim_time_s": float(args.baseline)}
    elif not args.no_baseline:
        say("[chaos] baseline run without faults")
        base = run_demo(args.fleet, out / "baseline", domain_id=domain, progress_s=1e9, gif=False, stream=None)
    t_end = 0.8 * (base["sim_time_s"] if base and base.get("sim_time_s") else args.horizon)
    plan = named or plan_kills(np.random.default_rng(args.seed), args.kills, t_end, fleet.node_labels)
    say("[chaos] kill plan: " + ", ".join(f"{lab} {sig} at t={t:.1f} s" for t, lab, sig in plan))
    todo = list(plan)
    done: list[dict] = []
    mapped: set[str] = set()

    def on_step(t: float, group, supervisor) -> None:
        while todo and t >= todo[0][0]:
            _t, label, sig = todo[0]
            child = group.children.get(label)
            if child is None or child.poll() is not None:
                return  # down, waiting for its restart: kill it once it runs again
            todo.pop(0)
            mapped.update(segments_of(child.pid))  # its own segment among them: is it left after the kill?
            os.killpg(child.pid, getattr(signal, sig))
            done.append({"node": label, "signal": sig, "sim_time_s": round(t, 2)})
            say(f"[chaos] {sig} {label} at t={t:.2f} s")

    summary = run_demo(args.fleet, out / "chaos", domain_id=domain, progress_s=20.0, gif=False, on_step=on_step)
    orphans = _orphans(domain)
    # segments the killed processes had mapped that are zombies now (a live one belongs to a node
    # that still runs: the segments of the processes a node talked to are mapped by it too)
    shm_left = sorted(mapped & set(zombie_segments()))
    clean_zombie_segments()
    lost = (summary["sim_time_s"] - base["sim_time_s"]) if base and summary["goal_reached"] else None
    report = {"fleet": args.fleet, "seed": args.seed, "kills_planned": len(plan), "kills": done,
              "goal_reached": summary["goal_reached"], "collisions": summary["collisions"],
              "restarts": summary["restarts"], "sim_time_s": summary["sim_time_s"],
              "baseline_sim_time_s": base["sim_time_s"] if base else None,
              "time_lost_s": None if lost is None else round(lost, 2), "orphans": orphans,
              "shm_segments_left": len(shm_left), "end_reason": summary["end_reason"]}
    (out / "chaos.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    ok = summary["goal_reached"] and not summary["collisions"] and not orphans
    say(f"[chaos] {'OK' if ok else 'FAILED'}: "
        f"goal reached {summary['goal_reached']}, collisions {summary['collisions']}, "
        f"{len(done)} kill{'' if len(done) == 1 else 's'}, "
        f"restarts {sum(summary['restarts'].values())}, time lost "
        f"{'-' if lost is None else f'{lost:.1f} s'}, orphans {len(orphans)}, shared-memory segments left "
        f"{len(shm_left)} (removed) ({summary['end_reason']})")
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
