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

__all__ = ["FormationRun", "OfflineRun", "plan_for_fleet", "reference_frame", "run_offline"]


@dataclass
class FormationRun:
    """One formation's part of an :class:`OfflineRun`.

    Attributes
    ----------
    leader : str
    members : ndarray of int
        Indices (into :attr:`OfflineRun.names`) of its AGVs, the leader among them.
    plan : PlanResult
        The planner's first answer for it.
    sigma : ndarray (T,)
        Its shape over the run (2 the user's formation, 0 a column).
    reached : bool
        :func:`formation_control.arrival.formation_arrived` held for it at some step.
    t_reached : float
        Sim time it first held (nan if never).
    replans : list of PlanResult
        The re-plans its stalled leader asked for, in order.
    """

    leader: str
    members: np.ndarray
    plan: PlanResult
    sigma: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reached: bool = False
    t_reached: float = math.nan
    replans: list[PlanResult] = field(default_factory=list)


@dataclass
class OfflineRun:
    """The record of one offline run (arrays over steps ``T`` and AGVs ``N``).

    Attributes
    ----------
    names : list of str
    formations : list of FormationRun
        Each formation's plan, shape and arrival, in the leaders' file order.
    t : ndarray (T,)
        Sim time of each recorded step.
    pose : ndarray (T, N, 3)
    vel : ndarray (T, N, 2)
    desired : ndarray (T, N, 2)
        Every AGV's slot position for its leader's actual pose
        (:func:`formation_control.arrival.desired_positions`).
    collisions : list of Collision
        (``other`` >= N: a parked disc, ``parked[other - N]``.)
    parked : ndarray (M, 2)
        Centres of the parked discs.
    safety_steps : ndarray (N,)
        Per AGV, the steps in which the safety layer changed the command.
    stalls : ndarray (N,)
        Per AGV, the stalls the safety layer reported.
    reached : bool
        Every formation arrived.
    t_reached : float
        Sim time when the last one did (nan if not all did).
    radius_m : float
    """

    names: list[str]
    formations: list[FormationRun]
    t: np.ndarray
    pose: np.ndarray
    vel: np.ndarray
    desired: np.ndarray
    collisions: list[Collision] = field(default_factory=list)
    parked: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    safety_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    stalls: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    reached: bool = False
    t_reached: float = math.nan
    radius_m: float = 0.3

    # the first formation's record, for a fleet of one (most callers)
    @property
    def leader_index(self) -> int:
        """Index of the first formation's leader."""
        return self.names.index(self.formations[0].leader)

    @property
    def leader_indices(self) -> list[int]:
        """Index of every formation's leader."""
        return [self.names.index(f.leader) for f in self.formations]

    @property
    def plan(self) -> PlanResult:
        """The first formation's plan."""
        return self.formations[0].plan

    @property
    def sigma(self) -> np.ndarray:
        """The first formation's shape over the run."""
        return self.formations[0].sigma

    @property
    def replans(self) -> list[PlanResult]:
        """Every formation's re-plans."""
        return [r for f in self.formations for r in f.replans]

    @property
    def errors(self) -> np.ndarray:
        """Slot error (T, N) of every AGV (0 for the leaders)."""
        e = slot_errors(self.pose, self.desired)
        e[:, self.leader_indices] = 0.0
        return e


def reference_frame(fleet: Fleet, path: np.ndarray, start_yaw: float | None, end_yaw: float | None = None):
    """The path frame, shape and slot mode every follower of a formation
    (``fleet`` of one formation, e.g. one of :attr:`Fleet.formations`) builds
    for ``path`` and its first and last poses' yaws (the leader's node's own
    configuration: shape settings, map clearance), for monitors that
    measure formation errors as the followers see them: ``(PathFrame,
    FormationShape, mode)``."""
    lead = fleet.leader.name
    settings = FORMATION.configure({**formation_parameters(fleet, lead), "agent": lead}).controller
    ctl = FormationController(settings)
    ctl.set_path(path, start_yaw, end_yaw)
    return ctl.frame, ctl.shape, settings.frame


def plan_for_fleet(fleet: Fleet, start_xy=None, obstacles=None) -> PlanResult:
    """The leader's path as the planner node plans it for a formation
    (``fleet`` of one formation, e.g. one of :attr:`Fleet.formations`): from
    the leader's start (or ``start_xy``), round ``obstacles`` (M, 2) when a
    stalled leader reported them (the planner node's ``/<leader>/blocked``)."""
    cfg = PLANNER.configure(planner_parameters(fleet))
    raw = load_map(fleet.map_yaml).grid(allow_unknown=cfg.allow_unknown)
    lead = fleet.leader
    radii = fallback_radii(cfg.inflation_radius, cfg.min_inflation_radius)
    start = lead.start[:2] if start_xy is None else start_xy
    return plan_with_fallback(raw, start, lead.goal[:2], radii, cfg.planner, params=cfg.aco,
                              seed=cfg.seed, smooth=cfg.smooth, obstacles=obstacles,
                              time_limit_s=cfg.max_planning_time or None).result


class _Formation:
    """A formation's controllers and reference during an offline run."""

    def __init__(self, form: Fleet, names: list[str], ctls: list[FormationController], plan: PlanResult) -> None:
        self.fleet = form
        self.members = np.array([names.index(n) for n in form.names], dtype=int)
        self.li = int(np.flatnonzero(self.members == names.index(form.leader.name))[0])  # within members
        self.ctls = [ctls[i] for i in self.members]
        self.goal = form.leader.goal
        self.record = FormationRun(form.leader.name, self.members, plan)
        self.sigmas: list[float] = []
        self.t_lead = math.nan
        self.set_path(plan.path, float(form.leader.start[2]))

    @property
    def lead(self) -> FormationController:
        return self.ctls[self.li]

    def set_path(self, path: np.ndarray, start_yaw: float) -> None:  # as every node on a new latched path
        seg = path[-1] - path[-2] if len(path) > 1 else np.zeros(2)
        end_yaw = float(self.goal[2]) if len(self.goal) == 3 else float(np.arctan2(seg[1], seg[0]))  # the last pose's
        for c in self.ctls:
            c.set_path(path, start_yaw, end_yaw)

    def desired(self, pose: np.ndarray) -> np.ndarray:
        lead = self.lead
        return desired_positions(lead.frame, lead.shape, pose[self.members[self.li]], lead.settings.frame)

    def arrived(self, pose: np.ndarray, vel: np.ndarray, d: np.ndarray) -> bool:
        m = self.members
        lg = self.lead.settings.leader
        return formation_arrived(pose[m], vel[m], d[m], self.li, np.asarray(self.goal, dtype=float),
                                 lg.xy_goal_tolerance, lg.yaw_goal_tolerance)


def run_offline(fleet: Fleet, *, t_max_s: float = 600.0, settle_s: float = 30.0,
                path_plan: PlanResult | None = None) -> OfflineRun:
    """Drive every formation of ``fleet`` to its goal offline (see the module docstring).

    Parameters
    ----------
    fleet : Fleet
        A loaded fleet (:func:`agv_fleet.fleet.load_fleet` / ``parse_fleet``).
    t_max_s : float, optional
        Sim-time limit (default 600 s, the demo's).
    settle_s : float, optional
        After a leader has arrived, how long its followers may take to reach
        their slots before the run ends unreached (default 30 s).
    path_plan : PlanResult, optional
        Use this plan instead of planning (e.g. one plan for several runs);
        a fleet of one formation only.

    Returns
    -------
    OfflineRun
        The run ends when every formation has arrived (each stays where it
        arrived meanwhile), at ``t_max_s``, or ``settle_s`` after a leader's
        arrival without its formation's.
    """
    forms = fleet.formations
    if path_plan is not None and len(forms) > 1:
        raise ValueError("path_plan is for a fleet of one formation")
    plans = [plan_for_fleet(f) for f in forms] if path_plan is None else [path_plan]
    names = fleet.names
    n = len(names)
    sim = SIM.configure(sim_parameters(fleet))
    cfg = sim.config
    grid = load_map(fleet.map_yaml).grid() if sim.map_yaml not in ("", "none") else None
    cmap = collision_map_for(grid, cfg.radius_m) if grid is not None else None
    parked = sim.parked_poses.reshape(-1, 3)
    m = parked.shape[0]
    stopped = np.r_[np.zeros(n, dtype=bool), np.ones(m, dtype=bool)]
    state = make_state(np.vstack([sim.start_poses, parked]), check=cmap, cfg=cfg, stopped=stopped)
    if not all(p.ok for p in plans):
        records = [FormationRun(f.leader.name, np.array([names.index(x) for x in f.names]), p)
                   for f, p in zip(forms, plans, strict=True)]
        return OfflineRun(names, records, np.zeros(0), np.zeros((0, n, 3)), np.zeros((0, n, 2)),
                          np.zeros((0, n, 2)), radius_m=cfg.radius_m, parked=parked[:, :2])
    ctls = []
    for name in names:
        values = {**formation_parameters(fleet, name), "agent": name}
        ctls.append(FormationController(FORMATION.configure(FORMATION.resolve(values)).controller))
    groups = [_Formation(f, names, ctls, p) for f, p in zip(forms, plans, strict=True)]
    group_of = {int(i): g for g in groups for i in g.members}
    nb_idx = [np.array([names.index(m) for m in c.neighbours], dtype=int) for c in ctls]
    ts, poses, vels, des = [], [], [], []
    collisions: list[Collision] = []
    cmd = np.zeros((n + m, 2))
    zero_age = np.zeros(n + m)
    scan_cfg = sim.scan
    scanning = sim.scan_enabled and any(c.settings.safety.enabled for c in ctls)
    smap = scan_map_for(grid) if scanning and grid is not None else None
    schedule = ScanSchedule(scan_cfg.period_s, state.t_s)
    rng = np.random.default_rng(sim.scan_seed)
    ranges, t_scan = None, math.nan  # the latest scan of every AGV and its time
    amin, inc = scan_cfg.angle_min_rad, scan_cfg.angle_increment_rad
    arcs: list = [None] * n  # every controller's ArcEstimate of the step before
    while True:
        t = state.t_s
        pose, vel = state.pose[:n], state.vel[:n]
        if scanning and schedule.due(t):
            ranges = scan_ranges(pose, state.pose[:, :2], cfg.radius_m, smap, scan_cfg, rng=rng)
            t_scan = t
        for i, c in enumerate(ctls):
            for j, k in enumerate(nb_idx[i].tolist()):
                c.neighbour_odometry(j, pose[k], vel[k], t)
            for j in c.arc_sources:  # the estimates published with the commands of the step before
                est = arcs[nb_idx[i][j]]
                if est is not None:
                    c.neighbour_arc(j, est)
            scan = None if ranges is None else \
                Scan(ranges[i], amin, inc, scan_cfg.range_min_m, scan_cfg.range_max_m, t_scan)
            ans = c.answer(pose[i], vel[i], t, scan)  # as the node: the latest scan
            cmd[i] = ans.cmd
            if ans.blocked is not None:  # the planner node's answer to /<leader>/blocked
                g = group_of[i]
                again = plan_for_fleet(g.fleet, pose[i, :2], ans.blocked)
                g.record.replans.append(again)
                if again.ok:
                    g.set_path(again.path, float(pose[i, 2]))
        arcs = [c.arc for c in ctls]
        d = np.zeros((n, 2))
        for g in groups:
            d[g.members] = g.desired(pose)
            lead = g.lead
            g.sigmas.append(lead.frame.sigma(lead.frame.project(pose[g.members[g.li], :2])))
        ts.append(t)
        poses.append(pose.copy())
        vels.append(vel.copy())
        des.append(d)
        for g in groups:
            if not g.record.reached and g.arrived(pose, vel, d):
                g.record.reached, g.record.t_reached = True, t
            if g.lead.arrived and math.isnan(g.t_lead):
                g.t_lead = t
        if all(g.record.reached for g in groups):
            break
        late = any(not g.record.reached and not math.isnan(g.t_lead) and t - g.t_lead > settle_s for g in groups)
        if t >= t_max_s or late:
            break
        state, cols = step(state, cmd, zero_age, cmap, cfg)
        collisions.extend(cols)
    for g in groups:
        g.record.sigma = np.array(g.sigmas)
    reached = all(g.record.reached for g in groups)
    return OfflineRun(names, [g.record for g in groups], np.array(ts), np.array(poses), np.array(vels),
                      np.array(des), collisions, parked[:, :2],
                      np.array([c.safety.modified_steps for c in ctls]), np.array([c.safety.stalls for c in ctls]),
                      reached, max(g.record.t_reached for g in groups) if reached else math.nan, cfg.radius_m)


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
