"""A fleet run without ROS: the same configurations, cores and step as the
nodes, in one loop (``agv-fleet bench scenarios`` runs hundreds of these).

What is the same as a ROS run in lock-step
------------------------------------------
* every node's configuration comes from the fleet file through the nodes'
  own schemas (:mod:`agv_ros.schemas`: the planner's, every formation
  node's, the simulator's), so a value a node would refuse is refused here;
* the planner core call of the planner node (:func:`plan_for_fleet`);
* each AGV's :class:`formation_control.controller.FormationController`,
  fed with its neighbours' state of the same step, as the lock-step
  simulator guarantees (every node answers step ``k`` with the odometry of
  step ``k``);
* :func:`agv_sim.kinematics.step` with the simulator's collision map, its
  parked discs, and its scans (:func:`agv_sim.scan.scan_ranges` with the
  simulator's scan settings and noise seed), handed to each AGV's safety
  layer as the formation node hands its ``/<agv>/scan``.

What differs: no message conversion (odometry carries yaw as a quaternion
in float64, so the numbers agree to rounding), no lost or late messages,
and the followers receive the path at t = 0 like the leader (in ROS the
latched path arrives while the simulator holds time at 0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from agv_common.clearance import clearance
from agv_fleet.fleet import Fleet, formation_parameters, planner_parameters, sim_parameters
from agv_ros.schemas import FORMATION, PLANNER, SIM
from agv_sim.collisions import Collision, collision_map_for
from agv_sim.kinematics import make_state, step
from agv_sim.scan import ScanSchedule, scan_map_for, scan_ranges
from formation_control.arrival import desired_positions, formation_arrived, slot_errors
from formation_control.controller import FormationController
from formation_control.safety import Scan
from formation_planner.maps import load_map
from formation_planner.planning import PlanResult, fallback_radii, plan_with_fallback

__all__ = ["OfflineRun", "plan_for_fleet", "reference_frame", "run_offline"]


@dataclass
class OfflineRun:
    """The record of one offline run (arrays over steps ``T`` and AGVs ``N``).

    Attributes
    ----------
    names : list of str
    leader_index : int
    plan : PlanResult
        The planner's answer (``ok`` False: nothing was driven).
    t : ndarray (T,)
        Sim time of each recorded step.
    pose : ndarray (T, N, 3)
    vel : ndarray (T, N, 2)
    desired : ndarray (T, N, 2)
        Every AGV's slot position for the leader's actual pose
        (:func:`formation_control.arrival.desired_positions`).
    sigma : ndarray (T,)
        The shape (2 the user's formation, 0 a column).
    collisions : list of Collision
        (``other`` >= N: a parked disc, ``parked[other - N]``.)
    parked : ndarray (M, 2)
        Centres of the parked discs.
    safety_steps : ndarray (N,)
        Per AGV, the steps in which the safety layer changed the command.
    stalls : ndarray (N,)
        Per AGV, the stalls the safety layer reported.
    reached : bool
        :func:`formation_control.arrival.formation_arrived` held at the end.
    t_reached : float
        Sim time of arrival (nan if never).
    radius_m : float
    replans : list of PlanResult
        The re-plans a stalled leader asked for, in order.
    """

    names: list[str]
    leader_index: int
    plan: PlanResult
    t: np.ndarray
    pose: np.ndarray
    vel: np.ndarray
    desired: np.ndarray
    sigma: np.ndarray
    collisions: list[Collision] = field(default_factory=list)
    parked: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    safety_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    stalls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    reached: bool = False
    t_reached: float = math.nan
    radius_m: float = 0.3
    replans: list[PlanResult] = field(default_factory=list)

    @property
    def errors(self) -> np.ndarray:
        """Slot error (T, N) of every AGV (0 for the leader)."""
        e = np.hypot(*(self.pose[:, :, :2] - self.desired).transpose(2, 0, 1))
        e[:, self.leader_index] = 0.0
        return e


def reference_frame(fleet: Fleet, path: np.ndarray, start_yaw: float | None):
    """The path frame, shape and slot mode every follower of ``fleet`` builds
    for ``path`` (the leader's node's own configuration: shape settings, map
    clearance), for monitors that measure formation errors as the followers
    see them: ``(PathFrame, FormationShape, mode)``."""
    lead = fleet.leader.name
    settings = FORMATION.configure({**formation_parameters(fleet, lead), "agent": lead}).controller
    ctl = FormationController(settings)
    ctl.set_path(path, start_yaw)
    return ctl.frame, ctl.shape, settings.frame


def plan_for_fleet(fleet: Fleet, start_xy=None, obstacles=None) -> PlanResult:
    """The leader's path as the planner node plans it for this fleet: from
    the leader's start (or ``start_xy``), round ``obstacles`` (M, 2) when a
    stalled leader reported them (the planner node's ``/<leader>/blocked``)."""
    cfg = PLANNER.configure(planner_parameters(fleet))
    raw = load_map(fleet.map_yaml).grid(allow_unknown=cfg.allow_unknown)
    lead = fleet.leader
    radii = fallback_radii(cfg.inflation_radius, cfg.min_inflation_radius)
    start = lead.start[:2] if start_xy is None else start_xy
    return plan_with_fallback(raw, start, lead.goal[:2], radii, cfg.planner, params=cfg.aco,
                              seed=cfg.seed, smooth=cfg.smooth, obstacles=obstacles).result


def run_offline(fleet: Fleet, *, t_max_s: float = 600.0, settle_s: float = 30.0,
                path_plan: PlanResult | None = None) -> OfflineRun:
    """Drive ``fleet`` to its goal offline (see the module docstring).

    Parameters
    ----------
    fleet : Fleet
        A loaded fleet (:func:`agv_fleet.fleet.load_fleet` / ``parse_fleet``).
    t_max_s : float, optional
        Sim-time limit (default 600 s, the demo's).
    settle_s : float, optional
        After the leader has arrived, how long the followers may take to
        reach their slots before the run ends unreached (default 30 s).
    path_plan : PlanResult, optional
        Use this plan instead of planning (e.g. one plan for several runs).

    Returns
    -------
    OfflineRun
    """
    res = plan_for_fleet(fleet) if path_plan is None else path_plan
    names = fleet.names
    n = len(names)
    li = names.index(fleet.leader.name)
    sim = SIM.configure(sim_parameters(fleet))
    cfg = sim.config
    grid = load_map(fleet.map_yaml).grid() if sim.map_yaml not in ("", "none") else None
    cmap = collision_map_for(grid, cfg.radius_m) if grid is not None else None
    parked = sim.parked_poses.reshape(-1, 3)
    m = parked.shape[0]
    stopped = np.r_[np.zeros(n, dtype=bool), np.ones(m, dtype=bool)]
    state = make_state(np.vstack([sim.start_poses, parked]), check=cmap, cfg=cfg, stopped=stopped)
    empty = OfflineRun(names, li, res, np.zeros(0), np.zeros((0, n, 3)), np.zeros((0, n, 2)),
                       np.zeros((0, n, 2)), np.zeros(0), radius_m=cfg.radius_m, parked=parked[:, :2])
    if not res.ok:
        return empty
    ctls = []
    for name in names:
        values = {**formation_parameters(fleet, name), "agent": name}
        ctls.append(FormationController(FORMATION.configure(FORMATION.resolve(values)).controller))
    def set_path(path: np.ndarray, start_yaw: float) -> None:  # as every node on a new latched path
        goal = fleet.leader.goal
        seg = path[-1] - path[-2] if len(path) > 1 else np.zeros(2)
        end_yaw = float(goal[2]) if len(goal) == 3 else float(np.arctan2(seg[1], seg[0]))  # the last pose's
        for c in ctls:
            c.set_path(path, start_yaw, end_yaw)

    set_path(res.path, float(fleet.leader.start[2]))
    replans: list[PlanResult] = []
    lead = ctls[li]
    frame, shape, mode = lead.frame, lead.shape, lead.settings.frame
    nb_idx = [np.array([names.index(m) for m in c.neighbours], dtype=int) for c in ctls]
    goal = np.asarray(fleet.leader.goal[:2], dtype=float)
    tol = lead.settings.leader.xy_goal_tolerance
    ts, poses, vels, des, sig = [], [], [], [], []
    collisions: list[Collision] = []
    cmd = np.zeros((n + m, 2))
    zero_age = np.zeros(n + m)
    t_lead = math.nan
    reached = False
    scan_cfg = sim.scan
    scanning = sim.scan_enabled and any(c.settings.safety.enabled for c in ctls)
    smap = scan_map_for(grid) if scanning and grid is not None else None
    schedule = ScanSchedule(scan_cfg.period_s, state.t_s)
    rng = np.random.default_rng(sim.scan_seed)
    ranges, t_scan = None, math.nan  # the latest scan of every AGV and its time
    amin, inc = scan_cfg.angle_min_rad, scan_cfg.angle_increment_rad
    while True:
        t = state.t_s
        pose, vel = state.pose[:n], state.vel[:n]
        if scanning and schedule.due(t):
            ranges = scan_ranges(pose, state.pose[:, :2], cfg.radius_m, smap, scan_cfg, rng=rng)
            t_scan = t
        for i, c in enumerate(ctls):
            for j, k in enumerate(nb_idx[i].tolist()):
                c.neighbour_odometry(j, pose[k], vel[k], t)
            scan = None if ranges is None else \
                Scan(ranges[i], amin, inc, scan_cfg.range_min_m, scan_cfg.range_max_m, t_scan)
            ans = c.answer(pose[i], vel[i], t, scan)  # as the node: the latest scan
            cmd[i] = ans.cmd
            if ans.blocked is not None:  # the planner node's answer to /<leader>/blocked
                again = plan_for_fleet(fleet, pose[i, :2], ans.blocked)
                replans.append(again)
                if again.ok:
                    set_path(again.path, float(pose[i, 2]))
                    frame, shape = lead.frame, lead.shape
        d = desired_positions(frame, shape, pose[li], mode)
        ts.append(t)
        poses.append(pose.copy())
        vels.append(vel.copy())
        des.append(d)
        sig.append(frame.sigma(frame.project(pose[li, :2])))
        if formation_arrived(pose, vel, d, li, goal, tol):
            reached = True
            break
        if lead.arrived and math.isnan(t_lead):
            t_lead = t
        if t >= t_max_s or (not math.isnan(t_lead) and t - t_lead > settle_s):
            break
        state, cols = step(state, cmd, zero_age, cmap, cfg)
        collisions.extend(cols)
    return OfflineRun(names, li, res, np.array(ts), np.array(poses), np.array(vels), np.array(des),
                      np.array(sig), collisions, parked[:, :2],
                      np.array([c.safety.modified_steps for c in ctls]), np.array([c.safety.stalls for c in ctls]),
                      reached,
                      ts[-1] if reached else math.nan, cfg.radius_m, replans)


def wall_clearance(run: OfflineRun, grid) -> float:
    """Smallest distance from any AGV's disc to an obstacle or the map edge over the run."""
    if run.pose.shape[0] == 0:
        return math.nan
    return float(np.min(clearance(grid, run.pose[:, :, :2].reshape(-1, 2)))) - run.radius_m


def agv_distance(run: OfflineRun) -> float:
    """Smallest centre distance between two AGVs over the run."""
    p = run.pose[:, :, :2]
    if p.shape[1] < 2 or p.shape[0] == 0:
        return math.nan
    d = np.hypot(*(p[:, :, None, :] - p[:, None, :, :]).transpose(3, 0, 1, 2))
    iu = np.triu_indices(p.shape[1], 1)
    return float(d[:, iu[0], iu[1]].min())


__all__ += ["agv_distance", "slot_errors", "wall_clearance"]
