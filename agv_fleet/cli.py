"""The ``agv-fleet`` command.

Subcommands::

    agv-fleet plan   --map FILE --start X,Y --goal X,Y [--planner P] [--seed N]
                     [--ants M] [--iterations N] [--smooth] [--inflate R] [--json]
    agv-fleet bench  {table3,formation,sim,planners,fleet,law,ablation,planner-ablation,
                     scenarios,safety} [ARGS]
    agv-fleet up     FLEET.yaml [ARGS]
    agv-fleet demo   [ARGS]
    agv-fleet topic  {list,echo} [ARGS]
    agv-fleet goal   X,Y[,YAW] [--leader NAME] [ARGS]
    agv-fleet bag    info FILE.mcap
    agv-fleet chaos  [FLEET] [--kills N] [--seed S]

Exit status: 0 success, 1 the job ran and failed (no path, goal not
reached), 2 bad usage or bad input files.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from dataclasses import replace

__all__ = ["main"]

_BENCHES = {
    "table3": ("agv_fleet.bench_table3", "paper Table 3 and Table 1: classical ACO vs APF-ACO"),
    "formation": ("agv_fleet.bench_formation", "paper Figs 6-7 and static consensus"),
    "sim": ("agv_fleet.bench_sim", "kinematic step cost for 1..300 AGVs"),
    "planners": ("agv_fleet.bench_planners", "planner quality/speed vs exact optimum on Moving AI maps"),
    "heldout": ("agv_fleet.bench_heldout", "apf-aco quality on generated random/room maps it was never tuned on"),
    "fleet": ("agv_fleet.bench_fleet", "control-loop latency and fleet scale over ROS 2"),
    "law": ("agv_fleet.bench_law", "the formation law's cost per answer, safety layer on/off, without ROS"),
    "ablation": ("agv_fleet.bench_ablation", "fleet files offline with each control addition switched on in turn"),
    "planner-ablation": ("agv_fleet.bench_planner_ablation",
                         "apf-aco vs the paper's apf-aco-paper, each planner addition on/off"),
    "scenarios": ("agv_fleet.bench_scenarios", "random fleets on shipped maps: reached, collisions, errors"),
    "safety": ("agv_fleet.bench_safety", "collision-avoidance scenarios (formations meeting, parked AGV) on/off"),
}


def _point(text: str) -> tuple[float, float]:
    try:
        parts = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}") from None
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected X,Y in metres, got {text!r}")
    return parts[0], parts[1]


def _join_point_values(argv: list[str]) -> list[str]:
    """``--start -1.5,2`` -> ``--start=-1.5,2``: argparse would read a value
    starting with '-' (that is not a plain number) as an option."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        flag, value = argv[i], argv[i + 1] if i + 1 < len(argv) else ""
        if flag in ("--start", "--goal") and value.startswith("-") and "," in value:
            out.append(f"{flag}={value}")
            i += 2
        else:
            out.append(flag)
            i += 1
    return out


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def _plan_parser(sub) -> None:
    from formation_planner.planning import PLANNERS

    p = sub.add_parser("plan", help="plan a path on a map (world coordinates in metres)",
                       description="Plan a global path between two world points on a map.")
    p.add_argument("--map", default="warehouse",
                   help="Nav2 map YAML, Moving AI .map, or a shipped map name (default: warehouse)")
    p.add_argument("--start", type=_point, required=True, metavar="X,Y", help="start in metres, map frame")
    p.add_argument("--goal", type=_point, required=True, metavar="X,Y")
    p.add_argument("--planner", choices=PLANNERS, default="apf-aco")
    p.add_argument("--seed", type=int, default=0, help="random seed of stochastic planners (default 0)")
    p.add_argument("--ants", type=_positive_int, default=None, help="ants per iteration (default 30)")
    p.add_argument("--iterations", type=_positive_int, default=None, help="iterations (default 50)")
    p.add_argument("--smooth", action="store_true", help="shorten the path by line-of-sight shortcuts")
    p.add_argument("--inflate", type=float, default=0.0, metavar="R",
                   help="inflate obstacles by R metres before planning (default 0)")
    p.add_argument("--max-planning-time", type=float, default=None, metavar="S",
                   help="time budget in seconds: ACO stops at it with its best path so far, no path by then "
                        "is TIMEOUT (207) (default: no limit)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _run_plan(args) -> int:
    from agv_common.errors import MapError, ParameterError
    from formation_planner.maps import load_map
    from formation_planner.planning import plan

    try:
        grid = load_map(args.map).grid()
        if args.inflate:
            grid = grid.inflate(args.inflate)
    except MapError as exc:
        print(f"agv-fleet plan: bad map: {exc}", file=sys.stderr)
        return 2
    params = None
    from formation_planner.planning import ACO_PLANNERS

    if args.planner in ACO_PLANNERS:
        from formation_planner.aco import AcoParams

        changes = {}
        if args.ants is not None:
            changes["n_ants"] = args.ants
        if args.iterations is not None:
            changes["n_iterations"] = args.iterations
        try:
            params = replace(AcoParams(), **changes)
        except ParameterError as exc:
            print(f"agv-fleet plan: {exc}", file=sys.stderr)
            return 2
    elif args.ants is not None or args.iterations is not None:
        print(f"agv-fleet plan: --ants/--iterations do not apply to planner {args.planner!r}", file=sys.stderr)
        return 2
    if args.max_planning_time is not None and not args.max_planning_time > 0:
        print(f"agv-fleet plan: --max-planning-time must be > 0 s, got {args.max_planning_time:g}", file=sys.stderr)
        return 2
    res = plan(grid, args.start, args.goal, args.planner, params=params, seed=args.seed, smooth=args.smooth,
               time_limit_s=args.max_planning_time)
    optimum = None
    if res.ok:
        ref = plan(grid, args.start, args.goal, "astar")
        optimum = ref.grid_length_m if ref.ok else None
    if args.json:
        out = res.to_dict()
        out["optimum_m"] = None if optimum is None else round(optimum, 6)
        out["map"] = str(args.map)
        print(json.dumps(out))
    elif res.ok:
        print(f"{res.planner}: path of {res.length_m:.4f} m, {len(res.path)} points, {res.time_s * 1000:.1f} ms")
        line = f"  8-connected length {res.grid_length_m:.4f} m, exact optimum {optimum:.4f} m"
        print(line + f" (ratio {res.grid_length_m / optimum:.4f})" if optimum else line)
        if res.iterations:
            stop = " (stopped at the time limit)" if res.timed_out else ""
            print(f"  best found at iteration {res.best_iteration} of {res.iterations}{stop}")
        if res.coarse_factor > 1:
            print(f"  route searched on blocks of {res.coarse_factor} x {res.coarse_factor} cells, drawn at full "
                  "resolution in their corridor (msgs_doc/algorithms.md)")
    else:
        print(f"{res.planner}: no path: {res.error} ({res.error_code}): {res.message}", file=sys.stderr)
    return 0 if res.ok else 1


#: What ROS 2 brings; a command that needs it says how to get it instead of a traceback.
_ROS_MODULES = ("rclpy", "rosidl", "rcl_interfaces", "builtin_interfaces", "std_msgs", "geometry_msgs", "nav_msgs",
                "sensor_msgs", "diagnostic_msgs", "visualization_msgs", "rosgraph_msgs", "ament_index_python")


def _no_ros(exc: ModuleNotFoundError) -> bool:
    return (exc.name or "").split(".")[0] in _ROS_MODULES


def _delegate(module: str, argv: list[str]) -> int:
    try:
        mod = importlib.import_module(module)
        return int(mod.main(argv) or 0)
    except ModuleNotFoundError as exc:
        if exc.name == module:
            print(f"agv-fleet: {module} is not available in this build", file=sys.stderr)
            return 2
        if _no_ros(exc):
            print(f"agv-fleet: this command needs ROS 2 Jazzy ({exc.name} is missing). On Python 3.11, "
                  f"'pip install .' brings it from PyPI; with a system ROS 2, run 'source /opt/ros/jazzy/setup.bash' "
                  f"first (README: 'With a system ROS 2 Jazzy')", file=sys.stderr)
            return 2
        raise


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``agv-fleet`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="agv-fleet",
        description="AGV formation fleet (ROS 2 Jazzy): plan, benchmark, bring up and demo.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _plan_parser(sub)
    bench = sub.add_parser("bench", help="run a benchmark that prints figures", add_help=False)
    bench.add_argument("which", nargs="?", choices=sorted(_BENCHES))
    sub.add_parser("up", help="bring a fleet up from a fleet YAML file", add_help=False)
    sub.add_parser("demo", help="the warehouse demo (the main job)", add_help=False)
    sub.add_parser("topic", help="list topics or echo one (ros2 topic for the pip world)", add_help=False)
    sub.add_parser("goal", help="send a running fleet a new goal and print the planner's answer", add_help=False)
    sub.add_parser("bag", help="inspect a recorded run (MCAP): agv-fleet bag info FILE", add_help=False)
    sub.add_parser("chaos", help="the demo with nodes killed at random moments (supervision under test)",
                   add_help=False)

    delegated = {"up": "agv_fleet.bringup", "demo": "agv_fleet.demo", "topic": "agv_fleet.topic_tool",
                 "goal": "agv_fleet.goal_tool", "bag": "agv_fleet.recording", "chaos": "agv_fleet.chaos"}
    if argv and argv[0] in delegated:
        module = delegated[argv[0]]
        return _delegate(module, argv[1:])
    if argv and argv[0] == "bench":
        if len(argv) < 2 or argv[1] not in _BENCHES:
            lines = [f"  {k:<16} {v[1]}" for k, v in _BENCHES.items()]
            print("usage: agv-fleet bench {" + ",".join(_BENCHES) + "} [ARGS]\n" + "\n".join(lines),
                  file=sys.stderr)
            return 2
        return _delegate(_BENCHES[argv[1]][0], argv[2:])
    args = parser.parse_args(_join_point_values(argv))
    if args.command == "plan":
        return _run_plan(args)
    parser.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
