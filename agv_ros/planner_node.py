"""The global planner node: map in, the leader's path out.

Node ``planner`` (namespace ``/``). At start-up it loads ``map_yaml`` (a
file, or a shipped map name such as ``warehouse``) and publishes it on
``map`` (latched), inflates it by ``inflation_radius`` and waits for the
leader's odometry on ``/<leader>/odom``. It plans from the leader's latest
pose to the goal given by the ``goal`` parameter (at start-up or when the
parameter is set) or by a ``goal_pose`` message, with
:func:`formation_planner.planning.plan_with_fallback` (that is
:func:`~formation_planner.planning.plan`, at each inflation it tries), and
publishes ``leader_path`` (nav_msgs/Path in frame ``map``, latched). The
path starts at the leader's exact position and ends at the exact goal (not
at their cells' centres);
its poses face along the path, and the last one has the goal's yaw when the
goal gives one (``goal`` [x, y, yaw], or a ``goal_pose`` whose orientation
is not the identity). Every answer is reported on ``/diagnostics``: OK with
length, time, iterations and the inflation used, or ERROR with the Nav2
error name and code; a failed plan publishes no path, so the last good one
stays latched.

Clearance fallback: with ``0 < min_inflation_radius < inflation_radius``, a
query refused on the grid inflated by ``inflation_radius`` with
START_OCCUPIED, GOAL_OCCUPIED or NO_VALID_PATH is retried at smaller
inflations down to ``min_inflation_radius``
(:func:`formation_planner.planning.fallback_radii`); the first path found is
published and the log says which inflation it used. Inflated grids are
computed once per radius (the map is static).

A stalled leader publishes the scan returns in its way on
``/<leader>/blocked`` (geometry_msgs/PoseArray, frame ``map``): the node
re-plans from the leader's latest pose to the current goal keeping its
clearance from those points as well (``obstacles`` of
:func:`~formation_planner.planning.plan_with_fallback`; only for that plan:
the next goal plans on the map alone). The diagnostics say ``source:
blocked`` and how many points.

With ``state_file`` set, every path is saved there before it is published
(:mod:`formation_planner.plan_state`); started with ``resume:=true`` (a
restarted planner: ``agv-fleet up`` and the demo restart it so), the node
publishes the saved path again, the same points, yaws and stamp, instead of
planning for ``goal`` from wherever the leader stands (a path from the
leader's pose in mid-run can start inside the inflation and detour to leave
it; the formation nodes would start a new path for nothing). Its goal is
the current goal again (a later ``goal_pose`` is remembered so), and the
diagnostics say ``source: resume``. No file, an unreadable one (logged) or
one written for another map or leader: it plans for ``goal``.

Planning runs in a worker thread (an ACO run may take seconds), so the node
keeps taking odometry, goals and parameter requests meanwhile; a goal that
arrives while a plan runs replaces any goal still waiting (latest wins).
Every plan has the budget ``max_planning_time``: an ACO planner stops at it
with its best path so far (diagnostics ``timed_out: True``); no path by
then gives TIMEOUT (207). Maps at real resolution (10^6 cells) are planned
coarse-to-fine by the ACO planners (:mod:`formation_planner.multilevel`;
diagnostics ``coarse_factor``).
"""

from __future__ import annotations

if __name__ == "__main__":  # run as a program: stop signals are caught from here on (agv_ros.signals)
    from agv_ros.signals import install_early

    install_early()

import contextlib
import math
import os
import sys
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray, PoseStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.node import Node

from agv_common.clearance import planning_grid
from agv_common.errors import ErrorCode, MapError, ParameterError, PlanningError
from agv_common.grid import GridMap
from agv_ros.conversions import (
    MessageError,
    array_to_path,
    diagnostic_array,
    grid_to_occupancy,
    odometry_wire_to_arrays,
    pose_array_to_points,
    pose_stamped_to_xy_yaw,
    sec_to_time,
    time_to_sec,
)
from agv_ros.params import declare, on_set, values
from agv_ros.qos import LATCHED, STATE, STATUS
from agv_ros.runtime import run_node
from agv_ros.schemas import PLANNER, PlannerConfig
from formation_planner.maps import load_map
from formation_planner.plan_state import PlanStateError, SavedPlan, load_plan, save_plan
from formation_planner.planning import FallbackPlan, PlanResult, fallback_radii, plan_with_fallback

__all__ = ["PlannerNode", "main"]

class PlannerNode(Node):
    """Plans the leader's path; see the module docstring.

    Raises
    ------
    MapError
        When the map cannot be loaded or inflated.
    ParameterError
        When a parameter is invalid at start-up.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("planner", **kwargs)
        declare(self, PLANNER)
        self._lock = threading.Condition()
        self._cfg: PlannerConfig = PLANNER.configure(values(self, PLANNER))  # raises ParamError
        self.add_on_set_parameters_callback(on_set(PLANNER, self._apply, self._validate))

        self._loaded = load_map(self._cfg.map_yaml)
        radius = self._cfg.inflation_radius
        self._raw_grid = self._loaded.grid(allow_unknown=self._cfg.allow_unknown)
        self._inflated: dict[float, GridMap] = {}
        # inflation_radius and min_inflation_radius are read-only: the radii are fixed
        self._radii = fallback_radii(radius, self._cfg.min_inflation_radius)
        self._grid = self._inflate(radius)
        self._leader = self._cfg.leader

        self._map_pub = self.create_publisher(OccupancyGrid, "map", LATCHED)
        self._path_pub = self.create_publisher(Path, "leader_path", LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", STATUS)
        self._map_pub.publish(grid_to_occupancy(self._loaded.values, self._loaded.resolution,
                                                self._loaded.origin, self.get_clock().now().to_msg()))
        # bytes (agv_ros.cdr): the planner reads the leader's pose at every step and uses it only to plan
        self.create_subscription(Odometry, f"/{self._leader}/odom", self._on_odom, STATE, raw=True)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal_pose, 10)
        self.create_subscription(PoseArray, f"/{self._leader}/blocked", self._on_blocked, 10)

        self._odom: tuple[float, float, float] | None = None
        self._pending: tuple[tuple[float, ...], str, np.ndarray | None] | None = None
        self._goal: tuple[float, ...] | None = None  # the latest goal asked for
        self._closing = False
        self.plans_published = 0
        self._worker = threading.Thread(target=self._work, name="planner-worker", daemon=True)
        self._worker.start()
        self.get_logger().info(
            f"map {self._loaded.source} ({self._grid.width} x {self._grid.height} cells "
            f"of {self._grid.resolution:g} m, "
            f"inflated by {radius:g} m{self._fallback_note()}); planner {self._cfg.planner}; "
            f"leader odometry /{self._leader}/odom")
        if self._cfg.resume and self._resume():
            pass  # the saved path is out again; the goal parameter is that path's goal or an older one
        elif self._cfg.goal is not None:
            self._request(self._cfg.goal, "goal parameter")

    def _resume(self) -> bool:
        """Publish ``state_file``'s path again (a restarted planner); False
        when there is none to publish (then the goal parameter is planned)."""
        cfg, log = self._cfg, self.get_logger()
        try:
            saved = load_plan(cfg.state_file)
        except PlanStateError as exc:
            log.warn(f"resume: {exc}; planning for the goal parameter instead")
            return False
        if saved is None:
            log.info(f"resume: {cfg.state_file} holds no path yet; planning for the goal parameter")
            return False
        if (saved.map_yaml, saved.leader) != (cfg.map_yaml, cfg.leader):
            log.warn(f"resume: {cfg.state_file} was written for map {saved.map_yaml!r} and leader "
                     f"{saved.leader!r}, not {cfg.map_yaml!r} and {cfg.leader!r}; planning for the goal parameter")
            return False
        stamp = sec_to_time(saved.stamp_s)
        self._path_pub.publish(array_to_path(saved.points, stamp, "map", end_yaw=saved.end_yaw,
                                             start_yaw=saved.start_yaw))
        self.plans_published += 1
        with self._lock:
            self._goal = saved.goal
        message = (f"path of {saved.length_m:.6g} m ({len(saved.points)} poses) to {_fmt(saved.goal)} "
                   f"published again from {cfg.state_file} (planned at t={saved.stamp_s:.3f} s, {saved.source})")
        log.info(f"resume: {message}")
        values = {"planner": cfg.planner, "length_m": f"{saved.length_m:.6f}", "poses": len(saved.points),
                  "start": _fmt(saved.points[0]), "goal": _fmt(saved.goal), "source": "resume",
                  "planned_source": saved.source, "planned_stamp_s": f"{saved.stamp_s:.6f}"}
        self._diag_pub.publish(diagnostic_array(self._diag_name(), "OK", message, values, stamp))
        return True

    def _inflate(self, radius: float) -> GridMap:
        """The map inflated by ``radius`` m, computed once per radius."""
        grid = self._inflated.get(radius)
        if grid is None:
            grid = self._inflated[radius] = planning_grid(self._raw_grid, radius)
        return grid

    def _fallback_note(self) -> str:
        if len(self._radii) == 1:
            return ""
        return ", falling back to " + ", ".join(f"{r:g}" for r in self._radii[1:]) + " m"

    # ------------------------------------------------------------ parameters
    def _merged(self, changes: dict) -> PlannerConfig:
        with self._lock:
            current = values(self, PLANNER)
        return PLANNER.configure({**current, **changes})

    def _validate(self, changes: dict) -> None:
        self._merged(changes)  # raises ParamError for a refused combination

    def _apply(self, changes: dict) -> None:
        cfg = self._merged(changes)
        with self._lock:
            self._cfg = cfg
        if "goal" in changes and cfg.goal is not None:
            self._request(cfg.goal, "goal parameter")

    # ------------------------------------------------------------ inputs
    def _on_odom(self, buf: bytes) -> None:
        try:
            pose, _vel, _t = odometry_wire_to_arrays(buf, "map")
        except MessageError as exc:
            self.get_logger().warn(f"ignoring leader odometry: {exc}", throttle_duration_sec=5.0)
            return
        with self._lock:
            first = self._odom is None
            self._odom = (float(pose[0]), float(pose[1]), float(pose[2]))
            if first and self._pending is not None:  # the worker waits for a goal and a pose, not for every pose
                self._lock.notify_all()

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        if msg.header.frame_id != "map":
            self._report_failure(ErrorCode.TF_ERROR, f"goal_pose is in frame {msg.header.frame_id!r}; "
                                 "only 'map' is supported (no tf in this system)", None)
            return
        p = msg.pose.position
        try:
            x, y, yaw = pose_stamped_to_xy_yaw(msg, "map")
        except MessageError as exc:
            finite = all(math.isfinite(v) for v in (p.x, p.y, p.z))
            code = ErrorCode.UNKNOWN if finite else ErrorCode.GOAL_OUTSIDE_MAP
            self._report_failure(code, f"invalid goal_pose: {exc}", None)
            return
        q = msg.pose.orientation
        identity = q.x == 0.0 and q.y == 0.0 and q.z == 0.0 and abs(q.w) == 1.0
        # an identity orientation says no yaw: the path's last pose keeps the last segment's heading
        self._request((x, y) if identity else (x, y, yaw), "goal_pose")

    def _on_blocked(self, msg: PoseArray) -> None:
        try:
            pts = pose_array_to_points(msg, "map")
        except MessageError as exc:
            self.get_logger().warn(f"ignoring /{self._leader}/blocked: {exc}")
            return
        with self._lock:
            goal = self._goal
        if goal is None:
            self.get_logger().warn(f"/{self._leader}/blocked before any goal: nothing to re-plan")
            return
        self.get_logger().info(f"the leader is blocked: re-planning round {len(pts)} scan returns")
        self._request(goal, "blocked", pts)

    def _request(self, goal: tuple[float, ...], origin: str, obstacles: np.ndarray | None = None) -> None:
        with self._lock:
            self._goal = tuple(goal)
            self._pending = (tuple(goal), origin, obstacles)
            waiting = self._odom is None
            self._lock.notify_all()
        if waiting:
            self.get_logger().info(f"goal {list(goal)} from {origin}: waiting for /{self._leader}/odom")

    # ------------------------------------------------------------ planning
    def _work(self) -> None:
        while True:
            with self._lock:
                self._lock.wait_for(lambda: self._closing or (self._pending is not None and self._odom is not None))
                if self._closing:
                    return
                (goal, origin, obstacles), self._pending = self._pending, None
                start, cfg = self._odom, self._cfg
            try:
                self._plan_once(start, goal, origin, cfg, obstacles)
            except Exception as exc:  # noqa: BLE001 - keep the worker alive; shutdown races end here
                if self._closing:
                    return
                self.get_logger().error(f"planning crashed: {type(exc).__name__}: {exc}")

    def _plan_once(self, start, goal, origin: str, cfg: PlannerConfig, obstacles: np.ndarray | None = None) -> None:
        fb: FallbackPlan = plan_with_fallback(self._raw_grid, start[:2], goal[:2], self._radii, cfg.planner,
                                              inflate=self._inflate, params=cfg.aco, seed=cfg.seed,
                                              smooth=cfg.smooth, obstacles=obstacles,
                                              time_limit_s=cfg.max_planning_time or None)
        res: PlanResult = fb.result
        if self._closing:
            return
        time_s = sum(r.time_s for r in {id(r): r for _, r in fb.attempts}.values())  # a reused answer once
        if not res.ok:
            message = res.message
            if len(fb.attempts) > 1:
                message += f" (at inflation {fb.inflation_m:g} m; {_tries(fb)})"
            self._report_failure(ErrorCode(res.error_code), message, goal, start, res,
                                 {"inflation_m": f"{fb.inflation_m:g}", "time_s": f"{time_s:.6f}"})
            return
        stamp = self.get_clock().now().to_msg()
        end_yaw, start_yaw = goal[2] if len(goal) == 3 else None, start[2] if len(start) > 2 else None
        msg = array_to_path(res.path, stamp, "map", end_yaw=end_yaw, start_yaw=start_yaw)
        if cfg.state_file:  # saved before it is published: a restart never re-publishes an older path
            try:
                save_plan(cfg.state_file, SavedPlan(cfg.map_yaml, cfg.leader, tuple(goal), origin,
                                                    np.asarray(res.path, dtype=float), start_yaw, end_yaw,
                                                    time_to_sec(stamp), res.length_m))
            except OSError as exc:
                with contextlib.suppress(OSError):  # an older path left there must not be published again
                    os.unlink(cfg.state_file)
                self.get_logger().error(f"cannot save the path to state_file {cfg.state_file} ({exc}): "
                                        "a restart will plan again instead of publishing it",
                                        throttle_duration_sec=60.0)
        self._path_pub.publish(msg)
        self.plans_published += 1
        values = {"planner": res.planner, "length_m": f"{res.length_m:.6f}", "timed_out": res.timed_out,
                  "coarse_factor": res.coarse_factor,
                  "grid_length_m": f"{res.grid_length_m:.6f}", "poses": len(res.path),
                  "time_s": f"{res.time_s:.6f}", "iterations": res.iterations,
                  "best_iteration": res.best_iteration, "seed": cfg.seed,
                  "start": _fmt(start[:2]), "goal": _fmt(goal), "source": origin,
                  "inflation_m": f"{fb.inflation_m:g}", "preferred_inflation_m": f"{self._radii[0]:g}"}
        if obstacles is not None:
            values["blocked_points"] = len(obstacles)
        if len(fb.attempts) > 1:
            first = fb.attempts[0][1]
            self.get_logger().warn(f"planned with inflation {fb.inflation_m:g} m (preferred {self._radii[0]:g} m "
                                   f"failed: {first.error}); {_tries(fb)}")
        self.get_logger().info(f"{res.planner}: {res.message} from {_fmt(start[:2])} to {_fmt(goal)} "
                               f"at inflation {fb.inflation_m:g} m in {time_s * 1000:.1f} ms ({origin})")
        self._diag_pub.publish(diagnostic_array(self._diag_name(), "OK", res.message, values, stamp))

    def _diag_name(self) -> str:
        return f"{self.get_fully_qualified_name()}: global path"

    def _report_failure(self, code: ErrorCode, message: str, goal, start=None, res: PlanResult | None = None,
                        extra: dict | None = None) -> None:
        code = ErrorCode(code)
        with self._lock:
            planner = self._cfg.planner
        values = {"error_code": int(code), "error": code.name, "planner": planner, "message": message}
        if goal is not None:
            values["goal"] = _fmt(goal)
        if start is not None:
            values["start"] = _fmt(start[:2])
        if res is not None:
            values["time_s"] = f"{res.time_s:.6f}"
        values.update(extra or {})
        self.get_logger().error(f"planning failed: {code.name} ({int(code)}): {message}; "
                                "no path published (the last good path stays latched)")
        self._diag_pub.publish(diagnostic_array(self._diag_name(), "ERROR", f"{code.name}: {message}", values,
                                                self.get_clock().now().to_msg()))

    def close(self) -> None:
        """Stop the worker thread (waits up to 2 s for a running plan)."""
        with self._lock:
            self._closing = True
            self._lock.notify_all()
        self._worker.join(timeout=2.0)


def _fmt(values) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in values) + "]"


def _tries(fb: FallbackPlan) -> str:
    """``"tried 3.1 m: NO_VALID_PATH, 1.2 m: OK"``: every inflation a fallback plan tried."""
    return "tried " + ", ".join(f"{r:g} m: {res.error}" if not res.ok else f"{r:g} m: OK"
                                for r, res in fb.attempts)


def _refusal(exc: BaseException) -> str:
    return f"{'bad map' if isinstance(exc, MapError) else 'bad parameter'}: {exc}"


def main(args=None) -> int:
    """Run the planner node until Ctrl-C / SIGTERM; returns the exit code
    (1 when the map or a parameter is invalid at start-up)."""
    argv = list(sys.argv if args is None else args)
    return run_node(argv, PlannerNode, logger_name="planner", refuse=(MapError, ParameterError, PlanningError),
                    describe=_refusal)


if __name__ == "__main__":
    sys.exit(main())
