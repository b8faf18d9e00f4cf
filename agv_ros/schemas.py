"""The parameter schema of every node: one row per parameter, and the pure
function that turns a node's parameter values into its core configuration.

Used by the nodes (declaration with ranges, start-up and run-time
validation, :mod:`agv_ros.params`), by the fleet loader
(:mod:`agv_fleet.fleet`: a fleet file is refused before any process starts
for every value a node would refuse) and by ``tools/gen_msgs_doc.py``
(msgs_doc/reference.md). No rclpy here: the fleet loader imports this
module without starting ROS.

Defaults come from the cores' frozen dataclasses (:func:`core_default`)
where the node uses the core's default; a row that gives its own default
says why in its doc (the paper's values suit its 1 m grid, the nodes'
defaults a warehouse).
"""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agv_common.clearance import MapClearance
from agv_common.errors import MapError, ParameterError
from agv_common.limits import AgvLimits
from agv_common.schema import Param, ParamError, Schema, core_default
from agv_sim.kinematics import SimConfig
from agv_sim.scan import ScanConfig
from formation_control.consensus import FollowerGains, LeaderGains
from formation_control.controller import FRAMES, ROLES, ControllerSettings, LeaderExtras, clear_shared_shapes
from formation_control.graph import CommGraph
from formation_control.safety import SafetySettings
from formation_control.shape import ShapeSettings
from formation_control.unicycle import UnicycleGains
from formation_planner.aco import AcoParams
from formation_planner.maps import load_map, resolve_map
from formation_planner.planning import ACO_PLANNERS, PLANNERS

__all__ = [
    "FORMATION",
    "PLANNER",
    "SIM",
    "SCHEMAS",
    "FormationConfig",
    "clear_shared_formations",
    "PlannerConfig",
    "SimSettings",
    "RESERVED_NAMES",
    "agv_name_problem",
    "parse_edges",
]

_INT_MAX = 2**31 - 1
#: Names an AGV may not have: the namespaces of the fleet's shared nodes and topics.
RESERVED_NAMES = frozenset({"planner", "agv_sim", "map", "clock", "diagnostics"})
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def agv_name_problem(name: object) -> str:
    """Why ``name`` cannot name an AGV (its ROS namespace), "" if it can.

    An AGV name is a ROS name token that starts with a letter, has letters,
    digits and single ``_`` only, does not end in ``_`` and is not one of
    :data:`RESERVED_NAMES`.
    """
    if not isinstance(name, str) or not _NAME_RE.match(name):
        return (f"{name!r} is not a valid AGV name (a ROS namespace token: letters, digits and '_', "
                "starting with a letter)")
    if "__" in name or name.endswith("_"):
        return f"{name!r} is not a valid AGV name (no '__', no trailing '_')"
    if name in RESERVED_NAMES:
        return f"{name!r} is reserved (not one of {', '.join(sorted(RESERVED_NAMES))})"
    return ""


def _core(build: Callable[[], Any], core_names: dict[str, str], fallback: str) -> Any:
    """Call a core constructor; its ParameterError is blamed on the node parameter
    whose core name (``core_names``: core field -> parameter) the message names."""
    try:
        return build()
    except ParamError:
        raise
    except ParameterError as exc:
        text = str(exc)
        for core, param in core_names.items():
            if re.search(rf"\b{re.escape(core)}\b", text):
                raise ParamError(param, f"refused: {text}") from None
        raise ParamError(fallback, f"refused: {text}") from None


def _limits(v: dict[str, Any]) -> AgvLimits:
    return _core(lambda: AgvLimits(max_v_mps=v["max_v"], min_v_mps=v["min_v"], max_omega_radps=v["max_omega"],
                                   max_accel_mps2=v["max_accel"], max_alpha_radps2=v["max_alpha"]),
                 {"max_v_mps": "max_v", "min_v_mps": "min_v", "max_omega_radps": "max_omega",
                  "max_accel_mps2": "max_accel", "max_alpha_radps2": "max_alpha"}, "max_v")


def _limit_rows(fleet: str, for_what: str) -> list[Param]:
    d = AgvLimits
    return [
        Param("max_v", "double", core_default(d, "max_v_mps"), f"max forward speed{for_what}", "m/s",
              min=0.0, max=100.0, min_open=True, fleet=fleet, feeds="AgvLimits.max_v_mps"),
        Param("min_v", "double", core_default(d, "min_v_mps"), f"min (reverse) speed{for_what}", "m/s",
              min=-100.0, max=0.0, fleet=fleet, feeds="AgvLimits.min_v_mps"),
        Param("max_omega", "double", core_default(d, "max_omega_radps"), f"max yaw rate{for_what}", "rad/s",
              min=0.0, max=100.0, min_open=True, fleet=fleet, feeds="AgvLimits.max_omega_radps"),
        Param("max_accel", "double", core_default(d, "max_accel_mps2"), f"max linear acceleration{for_what}",
              "m/s^2", min=0.0, max=1000.0, min_open=True, fleet=fleet, feeds="AgvLimits.max_accel_mps2"),
        Param("max_alpha", "double", core_default(d, "max_alpha_radps2"), f"max angular acceleration{for_what}",
              "rad/s^2", min=0.0, max=1000.0, min_open=True, fleet=fleet, feeds="AgvLimits.max_alpha_radps2"),
    ]


# ------------------------------------------------------------------ planner
@dataclass(frozen=True)
class PlannerConfig:
    """The planner node's validated settings (see :data:`PLANNER`).

    ``aco`` is the :class:`AcoParams` of an ACO planner, None for the others
    (the ACO values are validated whatever the planner, so switching the
    planner at run time cannot fail). ``goal`` is None when empty.
    ``min_inflation_radius`` 0 means no clearance fallback; otherwise it is
    at most ``inflation_radius``.
    """

    map_yaml: str
    leader: str
    planner: str
    seed: int
    smooth: bool
    inflation_radius: float
    allow_unknown: bool
    aco: AcoParams | None
    goal: tuple[float, ...] | None
    min_inflation_radius: float = 0.0
    max_planning_time: float = 0.0
    state_file: str = ""
    resume: bool = False


def _planner_config(v: dict[str, Any]) -> PlannerConfig:
    aco = _core(lambda: AcoParams(n_ants=v["ants"], n_iterations=v["iterations"], alpha=v["alpha"],
                                  beta=v["beta"], rho=v["rho"], q=v["q"]),
                {"n_ants": "ants", "n_iterations": "iterations", "alpha": "alpha", "beta": "beta",
                 "rho_min": "rho", "rho": "rho", "q": "q"}, "rho")
    goal = tuple(v["goal"]) or None
    if goal is not None and len(goal) not in (2, 3):
        raise ParamError("goal", f"must be [x, y] or [x, y, yaw], got {len(goal)} values")
    if v["min_inflation_radius"] > v["inflation_radius"]:
        raise ParamError("min_inflation_radius", f"must be <= inflation_radius ({v['inflation_radius']:g} m), "
                         f"got {v['min_inflation_radius']:g}")
    if v["resume"] and not v["state_file"].strip():
        raise ParamError("resume", "needs a state_file to resume from")
    return PlannerConfig(map_yaml=v["map_yaml"], leader=v["leader"], planner=v["planner"], seed=v["seed"],
                         smooth=v["smooth"], inflation_radius=v["inflation_radius"],
                         allow_unknown=v["allow_unknown"], aco=aco if v["planner"] in ACO_PLANNERS else None,
                         goal=goal, min_inflation_radius=v["min_inflation_radius"],
                         max_planning_time=v["max_planning_time"], state_file=v["state_file"].strip(),
                         resume=v["resume"])


_A = AcoParams
PLANNER = Schema("planner", [
    Param("map_yaml", "string", "warehouse", "Nav2 map YAML or Moving AI .map file, or a shipped map name"),
    Param("leader", "string", "agv1", "name (namespace) of the leader AGV; its odometry /<leader>/odom is the start"),
    Param("planner", "string", "apf-aco", "the planning algorithm", choices=PLANNERS, settable=True,
          fleet="planner"),
    Param("seed", "int", 0, "seed of the stochastic planners (one fresh generator per plan)", min=0, max=_INT_MAX,
          settable=True, fleet="planner"),
    Param("ants", "int", core_default(_A, "n_ants"), "ACO ants per iteration M", min=1, max=100000,
          settable=True, fleet="planner", feeds="AcoParams.n_ants"),
    Param("iterations", "int", core_default(_A, "n_iterations"), "ACO iterations N_max", min=1, max=100000,
          settable=True, fleet="planner", feeds="AcoParams.n_iterations"),
    Param("alpha", "double", core_default(_A, "alpha"), "ACO pheromone exponent (Eq. 13)", min=0.0, max=100.0,
          settable=True, fleet="planner", feeds="AcoParams.alpha"),
    Param("beta", "double", core_default(_A, "beta"), "ACO heuristic exponent (Eq. 13)", min=0.0, max=100.0,
          settable=True, fleet="planner", feeds="AcoParams.beta"),
    Param("rho", "double", core_default(_A, "rho"), "ACO evaporation rate (Eqs. 14, 17)", min=0.0, max=1.0,
          min_open=True, max_open=True, settable=True, fleet="planner", feeds="AcoParams.rho"),
    Param("q", "double", core_default(_A, "q"), "ACO pheromone intensity Q (Eq. 15: aco, aco-goal only; the APF "
          "variants deposit Eq. 17's epsilon L_worst / L_best, which has no Q)", min=0.0, max=1e9,
          min_open=True, settable=True, fleet="planner", feeds="AcoParams.q"),
    Param("smooth", "bool", True, "shorten the grid path by line-of-sight shortcuts", settable=True,
          fleet="planner"),
    Param("inflation_radius", "double", 0.0, "obstacles grow by this before planning (formation footprint "
          "radius + AGV radius)", "m", min=0.0, max=1000.0, fleet="planner"),
    Param("min_inflation_radius", "double", 0.0, "clearance fallback: a plan refused at inflation_radius "
          "(START_OCCUPIED, GOAL_OCCUPIED, NO_VALID_PATH) is retried at smaller inflations down to this "
          "(0: no fallback; at most inflation_radius)", "m", min=0.0, max=1000.0, fleet="planner"),
    Param("allow_unknown", "bool", False, "plan through unknown (-1) cells", fleet="planner"),
    Param("max_planning_time", "double", 20.0, "time budget of one plan, all inflations tried included (Nav2 "
          "Smac's name): an ACO planner stops at it with its best path so far; no path by then, or an answer "
          "after it, gives TIMEOUT (207); 0: no limit", "s", min=0.0, max=1e6, settable=True,
          fleet="planner"),
    Param("goal", "double[]", None, "goal [x, y] or [x, y, yaw] in the map frame; empty: wait for goal_pose",
          "m, m, rad", settable=True),
    Param("state_file", "string", "", "file every published path is saved to, for a restart "
          "(formation_planner.plan_state: JSON, replaced atomically; agv-fleet up and the demo set one per "
          "planner and run); '' = none"),
    Param("resume", "bool", False, "start by publishing state_file's path again (the same points, yaws and "
          "stamp) instead of planning for goal, when the file was written for this map_yaml and leader: a "
          "restarted planner (agv-fleet up and the demo restart it so). No file, or one for another map or "
          "leader, plans for goal as at a first start"),
], _planner_config)


# ------------------------------------------------------------------ formation
def parse_edges(edges: Sequence[str]) -> list[tuple[str, str]]:
    """``["receiver<-sender", ...]`` -> ``[(receiver, sender), ...]``.

    Raises
    ------
    ParamError
        On parameter ``edges`` for an entry without exactly one ``<-`` or
        with an empty name.
    """
    out = []
    for e in edges:
        parts = [p.strip() for p in str(e).split("<-")]
        if len(parts) != 2 or not all(parts):
            raise ParamError("edges", f"{e!r} is not of the form 'receiver<-sender'")
        out.append((parts[0], parts[1]))
    return out


@dataclass(frozen=True)
class FormationConfig:
    """The formation node's validated settings (see :data:`FORMATION`):
    the controller's core settings plus the node's own timing."""

    controller: ControllerSettings
    path_topic: str
    scan_topic: str
    neighbour_wait_s: float
    own_odom_wall_timeout_s: float
    marker_period: float
    diagnostics_period: float
    startup_timeout_s: float = 0.0


@functools.lru_cache(maxsize=8)
def _clearance_of(path: str) -> Callable[[np.ndarray], np.ndarray]:
    return MapClearance(load_map(path).grid())


def _map_clearance(map_yaml: str) -> Callable[[np.ndarray], np.ndarray] | None:
    """The clearance function of a map (loaded once per file), None for ''."""
    if not map_yaml or map_yaml.lower() == "none":
        return None
    try:
        return _clearance_of(str(resolve_map(map_yaml)))
    except MapError as exc:
        raise ParamError("map_yaml", str(exc)) from None


@functools.lru_cache(maxsize=16)
def _shared_graph(agents: tuple[str, ...], edges: tuple[str, ...], leader: str) -> CommGraph:
    """One :class:`CommGraph` per formation in a process: the formation nodes a
    process hosts share it, its spectrum and its reference lists (computed once,
    not once per node: 300 nodes of one formation each built the 300-AGV graph)."""
    return CommGraph(agents, tuple(parse_edges(edges)), leader)


def clear_shared_formations() -> None:
    """Forget the graphs and shapes the formation nodes of a process share
    (a benchmark's cold start: the next configure builds them again)."""
    _shared_graph.cache_clear()
    clear_shared_shapes()


def _formation_config(v: dict[str, Any]) -> FormationConfig:
    me, role, agents, leader = v["agent"], v["role"], list(v["agents"]), v["leader"]
    if not me:
        raise ParamError("agent", "is empty: set parameter 'agent' or run in namespace /<agv>")
    if me not in agents:
        raise ParamError("agents", f"does not name this AGV {me!r}: {agents}")
    if (role == "leader") != (me == leader):
        raise ParamError("role", f"{role!r} contradicts parameter 'leader' = {leader!r} for AGV {me!r}")
    slots = np.asarray(v["slots"], dtype=float)
    if slots.size != 2 * len(agents):
        raise ParamError("slots", f"must hold 2 finite numbers per agent ({2 * len(agents)}), got {slots.size}")
    graph = _core(lambda: _shared_graph(tuple(agents), tuple(v["edges"]), leader), {}, "edges")
    fgains = _core(lambda: FollowerGains(epsilon=v["epsilon"], feedforward=v["feedforward"],
                                         normalized=v["normalize_by_degree"]), {}, "epsilon")
    lgains = _core(lambda: LeaderGains(desired_speed_mps=v["desired_speed"], speed_gain_per_m=v["k"],
                                       speed_offset=v["speed_offset"], lookahead_m=v["lookahead"],
                                       xy_goal_tolerance=v["xy_goal_tolerance"],
                                       yaw_goal_tolerance=v["yaw_goal_tolerance"], turn_slowdown=v["turn_slowdown"],
                                       turn_preview_m=v["turn_preview"]),
                   {"desired_speed_mps": "desired_speed", "speed_gain_per_m": "k", "speed_offset": "speed_offset",
                    "lookahead_m": "lookahead", "xy_goal_tolerance": "xy_goal_tolerance",
                    "yaw_goal_tolerance": "yaw_goal_tolerance",
                    "turn_slowdown": "turn_slowdown", "turn_preview_m": "turn_preview"}, "desired_speed")
    ugains = _core(lambda: UnicycleGains(mode=v["unicycle_mode"], lookahead_b_m=v["lookahead_b"],
                                         scale_saturation=v["scale_saturation"]),
                   {"mode": "unicycle_mode", "lookahead_b_m": "lookahead_b"}, "unicycle_mode")
    shape = _core(lambda: ShapeSettings(radius_m=v["radius"], margin_m=v["margin"], column_gap_m=v["column_gap"],
                                        ramp_m=v["ramp"]),
                  {"radius_m": "radius", "margin_m": "margin", "column_gap_m": "column_gap", "ramp_m": "ramp"},
                  "margin")
    extras = _core(lambda: LeaderExtras(feedback_gain_per_m=v["formation_feedback"],
                                        feedback_deadband_m=v["feedback_deadband"],
                                        rotate_min_angle_rad=v["rotate_min_angle"],
                                        replan_on_stall=v["replan_on_stall"]),
                   {"feedback_gain_per_m": "formation_feedback", "feedback_deadband_m": "feedback_deadband",
                    "rotate_min_angle_rad": "rotate_min_angle"}, "formation_feedback")
    safety = _core(lambda: SafetySettings(enabled=v["safety"], radius_m=v["radius"], margin_m=v["safety_margin"],
                                          gamma_per_s=v["safety_gamma"], decel_mps2=v["safety_decel"],
                                          lookahead_m=v["safety_lookahead"],
                                          range_m=v["safety_range"], neighbour_radius_m=v["radius"],
                                          stall_s=v["stall_time"], yield_turn_rad=v["yield_turn"],
                                          yield_s=v["yield_time"]),
                   {"margin_m": "safety_margin", "gamma_per_s": "safety_gamma", "decel_mps2": "safety_decel",
                    "lookahead_m": "safety_lookahead",
                    "range_m": "safety_range", "stall_s": "stall_time", "yield_turn_rad": "yield_turn",
                    "yield_s": "yield_time"}, "safety_margin")
    clearance_fn = _map_clearance(v["map_yaml"]) if v["frame"] == "path" else None
    settings = _core(lambda: ControllerSettings(
        agent=me, role=role, graph=graph, slots=slots.reshape(-1, 2), dt_s=1.0 / v["rate_hz"], follower=fgains,
        leader=lgains, unicycle=ugains, limits=_limits(v), odom_timeout_s=v["odom_timeout_s"],
        settle_tolerance_m=v["settle_tolerance"], frame=v["frame"], shape=shape, clearance=clearance_fn,
        extras=extras, safety=safety),
        {"epsilon": "epsilon", "odom_timeout_s": "odom_timeout_s", "settle_tolerance_m": "settle_tolerance",
         "listens to nobody": "edges", "dt_s": "rate_hz", "slots": "slots", "overlap": "slots",
         "leader's slot": "slots"}, "edges")
    return FormationConfig(controller=settings, path_topic=v["path_topic"], scan_topic=v["scan_topic"],
                           neighbour_wait_s=v["neighbour_wait_s"],
                           own_odom_wall_timeout_s=v["own_odom_wall_timeout_s"], marker_period=v["marker_period"],
                           diagnostics_period=v["diagnostics_period"], startup_timeout_s=v["startup_timeout_s"])


_L, _F, _U, _C = LeaderGains, FollowerGains, UnicycleGains, ControllerSettings
_SH, _X, _SF = ShapeSettings, LeaderExtras, SafetySettings
FORMATION = Schema("formation", [
    Param("agent", "string", "", "this AGV's name; '' = the last token of the node's namespace"),
    Param("role", "string", "follower", "'leader' (tracks path_topic) or 'follower' (consensus law)",
          choices=ROLES),
    Param("agents", "string[]", None, "every robot's name"),
    Param("edges", "string[]", None, "graph edges 'receiver<-sender' (receiver listens to sender)"),
    Param("slots", "double[]", None, "flat [x0, y0, x1, y1, ...] slot of each agent (in 'agents' order) in the "
          "leader's body frame", "m"),
    Param("leader", "string", "agv1", "the leader's name"),
    Param("path_topic", "string", "/leader_path", "nav_msgs/Path the leader tracks"),
    Param("rate_hz", "double", 20.0, "control rate; the law's step dt = 1/rate_hz, equal to the simulator's dt",
          "Hz", min=0.0, min_open=True, fleet="control", feeds="ControllerSettings.dt_s (1/rate_hz)"),
    Param("epsilon", "double", 0.1, "consensus gain per step (Eq. 27); epsilon * max in-degree < 1 (the core's "
          "default 0.05 is the paper's; the node's suits 20 Hz)", min=0.0, max=1.0, min_open=True,
          fleet="control", feeds="FollowerGains.epsilon"),
    Param("normalize_by_degree", "bool", core_default(_F, "normalized"), "divide the Eq. 27 sum by the "
          "follower's in-degree (every follower corrects at epsilon/dt; false: Eq. 27 as written)",
          fleet="control", feeds="FollowerGains.normalized"),
    Param("feedforward", "bool", core_default(_F, "feedforward"), "add the reference neighbours' velocity to the "
          "follower command", fleet="control", feeds="FollowerGains.feedforward"),
    Param("k", "double", core_default(_L, "speed_gain_per_m"), "leader speed gain per metre of remaining path "
          "(Eq. 28)", "1/m", min=0.0, min_open=True, fleet="control", feeds="LeaderGains.speed_gain_per_m"),
    Param("speed_offset", "double", core_default(_L, "speed_offset"), "leader speed offset m of Eq. 28",
          fleet="control", feeds="LeaderGains.speed_offset"),
    Param("desired_speed", "double", 0.6, "leader saturation speed u_1d (Eq. 28; the paper's 1.5 m/s is the "
          "core's default, the node's suits a warehouse)", "m/s", min=0.0, min_open=True, fleet="control",
          feeds="LeaderGains.desired_speed_mps"),
    Param("lookahead", "double", 1.5, "leader pure-pursuit look-ahead along the path (the core's default 10 is "
          "the paper's Delta on its 1 m grid)", "m", min=0.0, min_open=True, fleet="control",
          feeds="LeaderGains.lookahead_m"),
    Param("unicycle_mode", "string", core_default(_U, "mode"), "planar->unicycle conversion",
          choices=("lookahead", "heading"), fleet="control", feeds="UnicycleGains.mode"),
    Param("lookahead_b", "double", core_default(_U, "lookahead_b_m"), "distance of the controlled point ahead of "
          "the axle, lookahead mode", "m", min=0.0, min_open=True, fleet="control",
          feeds="UnicycleGains.lookahead_b_m"),
    Param("scale_saturation", "bool", core_default(_U, "scale_saturation"), "scale a (v, omega) request outside "
          "the velocity box down as a whole instead of clipping each (the look-ahead point keeps its direction)",
          fleet="control", feeds="UnicycleGains.scale_saturation"),
    *_limit_rows("control", " the formation law commands"),
    Param("turn_slowdown", "double", core_default(_L, "turn_slowdown"), "leader: divide the Eq. 28 speed by 1 + "
          "turn_slowdown * |heading change of the path within turn_preview| (0 = off, the paper's law)",
          min=0.0, fleet="control", feeds="LeaderGains.turn_slowdown"),
    Param("turn_preview", "double", core_default(_L, "turn_preview_m"), "leader: how far ahead along the path a "
          "turn slows it", "m", min=0.0, min_open=True, fleet="control", feeds="LeaderGains.turn_preview_m"),
    Param("xy_goal_tolerance", "double", core_default(_L, "xy_goal_tolerance"), "the leader stops within this "
          "distance of the path's end", "m", min=0.0, min_open=True, fleet="control",
          feeds="LeaderGains.xy_goal_tolerance"),
    Param("yaw_goal_tolerance", "double", core_default(_L, "yaw_goal_tolerance"), "at the path's end the leader "
          "turns in place until its yaw is this close to the last pose's (the goal's yaw)", "rad", min=0.0,
          min_open=True, fleet="control", feeds="LeaderGains.yaw_goal_tolerance"),
    Param("map_yaml", "string", "", "the map (as the planner's map_yaml); the formation contracts where the "
          "aisle along the path is narrow ('' = no map: it never contracts)"),
    Param("frame", "string", core_default(_C, "frame"), "where the slots are: 'path' (along the leader's path, "
          "contracting in narrow aisles) or 'leader' (turning rigidly with the leader's yaw, the paper's Eq. 27)",
          choices=FRAMES, fleet="control", feeds="ControllerSettings.frame"),
    Param("radius", "double", core_default(_SH, "radius_m"), "AGV disc radius (the fleet loader sets the "
          "simulator's sim.radius)", "m", min=0.0, min_open=True, feeds="ShapeSettings.radius_m"),
    Param("margin", "double", core_default(_SH, "margin_m"), "free distance kept between a disc and a shelf and "
          "between two slots' discs; also the planner's inflation margin", "m", min=0.0, fleet="control",
          feeds="ShapeSettings.margin_m"),
    Param("column_gap", "double", core_default(_SH, "column_gap_m"), "free gap between two discs when the "
          "formation falls into a column", "m", min=0.0, fleet="control", feeds="ShapeSettings.column_gap_m"),
    Param("ramp", "double", core_default(_SH, "ramp_m"), "path length over which the formation contracts "
          "before a narrow stretch and recovers after it (a re-ordering into a column takes longer: no slot "
          "moves back along the path at more than half the leader's speed)", "m", min=0.0, min_open=True,
          fleet="control", feeds="ShapeSettings.ramp_m"),
    Param("formation_feedback", "double", core_default(_X, "feedback_gain_per_m"), "leader: divide its speed by "
          "1 + formation_feedback * max(0, largest follower slot error - feedback_deadband) (0 = off; the "
          "leader then hears no follower)", "1/m", min=0.0, fleet="control",
          feeds="LeaderExtras.feedback_gain_per_m"),
    Param("feedback_deadband", "double", core_default(_X, "feedback_deadband_m"), "leader: slot errors below this "
          "do not slow it", "m", min=0.0, fleet="control", feeds="LeaderExtras.feedback_deadband_m"),
    Param("rotate_min_angle", "double", core_default(_X, "rotate_min_angle_rad"), "leader: turn in place first "
          "when the path's heading differs from its yaw by more than this", "rad", min=0.0, fleet="control",
          feeds="LeaderExtras.rotate_min_angle_rad"),
    Param("settle_tolerance", "double", core_default(_C, "settle_tolerance_m"), "a follower this close to its "
          "slot while its reference neighbours stand still stops instead of correcting (no spinning on the "
          "spot, so its yaw stays a usable heading reference)", "m", min=0.0, fleet="control",
          feeds="ControllerSettings.settle_tolerance_m"),
    Param("odom_timeout_s", "double", core_default(_C, "odom_timeout_s"), "neighbour odometry older than this "
          "(sim time) -> hold and report", "s", min=0.0, min_open=True, fleet="control",
          feeds="ControllerSettings.odom_timeout_s"),
    Param("safety", "bool", core_default(_SF, "enabled"), "the safety layer under the command (a control "
          "barrier function on the scan and the heard neighbours; msgs_doc/algorithms.md)", fleet="control",
          feeds="SafetySettings.enabled"),
    Param("scan_topic", "string", "scan", "sensor_msgs/LaserScan of this AGV for the safety layer (relative: "
          "/<agv>/scan); '' = no scan (the layer then sees only the neighbours it hears)"),
    Param("safety_margin", "double", core_default(_SF, "margin_m"), "free gap the safety layer keeps between "
          "this AGV's disc and anything its scan sees or it hears", "m", min=0.0, fleet="control",
          feeds="SafetySettings.margin_m"),
    Param("safety_gamma", "double", core_default(_SF, "gamma_per_s"), "barrier slope near the margin: the AGV "
          "closes on an obstacle at most at safety_gamma times its free distance beyond the margin", "1/s",
          min=0.0, min_open=True, fleet="control", feeds="SafetySettings.gamma_per_s"),
    Param("safety_decel", "double", core_default(_SF, "decel_mps2"), "braking deceleration the safety layer "
          "plans with: it closes on an obstacle at most as fast as it can stop before the margin at this rate",
          "m/s^2", min=0.0, min_open=True, fleet="control", feeds="SafetySettings.decel_mps2"),
    Param("safety_lookahead", "double", core_default(_SF, "lookahead_m"), "distance ahead of the centre of the "
          "point the safety layer steers (the unicycle's centre cannot move sideways)", "m", min=0.0,
          min_open=True, fleet="control", feeds="SafetySettings.lookahead_m"),
    Param("safety_range", "double", core_default(_SF, "range_m"), "scan returns and neighbours farther than this "
          "from the centre are ignored by the safety layer", "m", min=0.0, min_open=True, fleet="control",
          feeds="SafetySettings.range_m"),
    Param("replan_on_stall", "bool", core_default(_X, "replan_on_stall"), "leader: on a stall, publish the scan "
          "returns in its way that the map does not show on /<agv>/blocked so that the planner re-plans "
          "round them (no re-plan when there are none)", fleet="control",
          feeds="LeaderExtras.replan_on_stall"),
    Param("stall_time", "double", core_default(_SF, "stall_s"), "sim seconds the safety layer may hold a "
          "command that asks to move before the AGV reports a stall and resolves it", "s", min=0.0,
          min_open=True, fleet="control", feeds="SafetySettings.stall_s"),
    Param("yield_turn", "double", core_default(_SF, "yield_turn_rad"), "while stalled and yield_time after, the "
          "safety layer turns the command's direction this far, to the right first and the other way after "
          "every further yield_time of the stall (two AGVs blocking each other head-on pass); 0 = off", "rad",
          min=0.0, max=1.5707963267948966,
          fleet="control", feeds="SafetySettings.yield_turn_rad"),
    Param("yield_time", "double", core_default(_SF, "yield_s"), "sim seconds each side of the give-way holds "
          "during a stall, and the give-way after it", "s", min=0.0, fleet="control", feeds="SafetySettings.yield_s"),
    Param("neighbour_wait_s", "double", 0.05, "wall seconds to wait for neighbours' odometry of a step", "s",
          min=0.0, settable=True),
    Param("own_odom_wall_timeout_s", "double", 2.0, "wall seconds without own odometry (after the first) after "
          "which the simulator is reported gone and a zero command is sent (0 = never)", "s", min=0.0,
          settable=True),
    Param("marker_period", "double", 0.5, "sim seconds between MarkerArray publications (0 = never)", "s",
          min=0.0, settable=True),
    Param("diagnostics_period", "double", 1.0, "sim seconds between /diagnostics reports (0 = only on events)",
          "s", min=0.0, settable=True),
    Param("startup_timeout_s", "double", 0.0, "wall seconds from the node's start within which its own odometry "
          "must arrive; past them it logs an ERROR and exits with code 75 (EX_TEMPFAIL) so that its supervisor "
          "starts it again (a restarted process that hears nothing: issue 14 item 4). 0 = wait for ever (a node "
          "started by hand); agv-fleet up and the demo set the simulator's wait_for_agents + the planner's "
          "max_planning_time + 20 s, at least 60 (agv_fleet.fleet.startup_timeout)", "s", min=0.0),
], _formation_config)


# ------------------------------------------------------------------ simulator
MODES = ("lockstep", "realtime")


@dataclass(frozen=True, eq=False)
class SimSettings:
    """The simulator node's validated settings (see :data:`SIM`)."""

    map_yaml: str
    agents: tuple[str, ...]
    start_poses: np.ndarray
    config: SimConfig
    mode: str
    real_time_factor: float
    lockstep_timeout: float
    dead_after_steps: int
    wait_for_agents: float
    odom_subscribers: tuple[int, ...]
    hold_until_path: tuple[str, ...]
    hold_republish: float
    diagnostics_period: float
    parked_names: tuple[str, ...]
    parked_poses: np.ndarray
    scan_enabled: bool
    scan: ScanConfig
    scan_seed: int
    state_file: str
    resume: bool


def _parked(v: dict[str, Any], agents: list[str]) -> tuple[list[str], np.ndarray]:
    """The parked obstacles' names and poses (P, 3), checked for names and
    counts; walls and overlaps are checked by the node against its map."""
    names = list(v["parked_names"])
    for p in names:
        problem = agv_name_problem(p)
        if problem:
            raise ParamError("parked_names", problem.replace("AGV name", "parked name"))
    if len(set(names)) != len(names):
        raise ParamError("parked_names", f"has duplicate names: {names}")
    clash = sorted(set(names) & set(agents))
    if clash:
        raise ParamError("parked_names", f"names {clash} are also agents")
    poses = np.asarray(v["parked_poses"], dtype=float)
    if poses.size != 3 * len(names):
        raise ParamError("parked_poses", f"must hold 3 numbers (x, y, yaw) per parked name: {3 * len(names)} "
                         f"for {len(names)} parked, got {poses.size}")
    return names, poses.reshape(-1, 3)


def _sim_config(v: dict[str, Any]) -> SimSettings:
    agents = list(v["agents"])
    if not agents:
        raise ParamError("agents", "must list at least one AGV name")
    for a in agents:
        problem = agv_name_problem(a)
        if problem:
            raise ParamError("agents", problem)
    if len(set(agents)) != len(agents):
        raise ParamError("agents", f"has duplicate names: {agents}")
    poses = np.asarray(v["start_poses"], dtype=float)
    if poses.size != 3 * len(agents):
        raise ParamError("start_poses", f"must hold 3 numbers (x, y, yaw) per AGV: {3 * len(agents)} for "
                         f"{len(agents)} agents, got {poses.size}")
    subs = list(v["odom_subscribers"])
    if subs and len(subs) != len(agents):
        raise ParamError("odom_subscribers", f"must have one entry per agent ({len(agents)}), got {len(subs)}")
    timeout = v["cmd_timeout"]
    config = _core(lambda: SimConfig(dt_s=v["dt"], radius_m=v["radius"],
                                     cmd_timeout_s=timeout if timeout > 0 else math.inf, limits=_limits(v)),
                   {"dt_s": "dt", "radius_m": "radius", "cmd_timeout_s": "cmd_timeout", "no-tunnelling": "dt"},
                   "dt")
    parked, parked_poses = _parked(v, agents)
    scan = _core(lambda: ScanConfig(n_beams=v["scan_beams"], fov_rad=v["scan_fov"],
                                    range_min_m=v["scan_range_min"], range_max_m=v["scan_range_max"],
                                    noise_std_m=v["scan_noise_std"], period_s=v["scan_period"]),
                 {"n_beams": "scan_beams", "fov_rad": "scan_fov", "range_max_m": "scan_range_max",
                  "range_min_m": "scan_range_min", "noise_std_m": "scan_noise_std", "period_s": "scan_period"},
                 "scan_range_max")
    return SimSettings(map_yaml=v["map_yaml"], agents=tuple(agents), start_poses=poses.reshape(-1, 3),
                       config=config, mode=v["mode"], real_time_factor=v["real_time_factor"],
                       lockstep_timeout=v["lockstep_timeout"], dead_after_steps=v["dead_after_steps"],
                       wait_for_agents=v["wait_for_agents"],
                       odom_subscribers=tuple(subs) if subs else (1,) * len(agents),
                       hold_until_path=tuple(v["hold_until_path"]), hold_republish=v["hold_republish"],
                       diagnostics_period=v["diagnostics_period"], parked_names=tuple(parked),
                       parked_poses=parked_poses, scan_enabled=v["scan_enabled"], scan=scan,
                       scan_seed=v["scan_seed"], state_file=v["state_file"].strip(), resume=v["resume"])


_S = SimConfig
_SC = ScanConfig
SIM = Schema("agv_sim", [
    Param("map_yaml", "string", "warehouse", "Nav2 map YAML path or shipped map name; '' or 'none' = no walls"),
    Param("agents", "string[]", None, "AGV names; AGV i lives in namespace /<agents[i]>"),
    Param("start_poses", "double[]", None, "flat [x, y, yaw, ...] start pose of every AGV", "m, m, rad"),
    Param("parked_names", "string[]", None, "names of parked obstacles: discs of the AGV radius that never move, "
          "stop an AGV touching them and show in every scan, with no node and no topics (names unique, not "
          "agents)"),
    Param("parked_poses", "double[]", None, "flat [x, y, yaw, ...] pose of every parked obstacle (clear of walls, "
          "the map edge and every other disc)", "m, m, rad"),
    Param("dt", "double", core_default(_S, "dt_s"), "step length (sim time)", "s", min=0.0, max=1.0,
          min_open=True, fleet="sim", feeds="SimConfig.dt_s"),
    Param("radius", "double", core_default(_S, "radius_m"), "AGV collision disc radius", "m", min=0.01,
          max=10.0, fleet="sim", feeds="SimConfig.radius_m"),
    *_limit_rows("sim", " the simulated wheels follow"),
    Param("cmd_timeout", "double", core_default(_S, "cmd_timeout_s"), "sim seconds after which an AGV without "
          "a new command brakes (0 = never)", "s", min=0.0, max=1e9, fleet="sim", feeds="SimConfig.cmd_timeout_s"),
    Param("mode", "string", "lockstep", "'lockstep' (advance when every live AGV answered) or 'realtime'",
          choices=MODES, fleet="sim"),
    Param("real_time_factor", "double", 1.0, "sim seconds per wall second in realtime mode", min=0.0, max=1000.0,
          min_open=True, settable=True, fleet="sim"),
    Param("lockstep_timeout", "double", 0.5, "wall seconds to wait for missing commands of a step", "s",
          min=0.0, max=60.0, min_open=True, settable=True, fleet="sim"),
    Param("dead_after_steps", "int", 5, "consecutive unanswered steps after which an AGV is no longer waited for",
          min=1, max=_INT_MAX, settable=True, fleet="sim"),
    Param("wait_for_agents", "double", 10.0, "wall seconds to wait at start for every AGV's cmd_vel publisher "
          "and odom subscriber", "s", min=0.0, max=3600.0, fleet="sim"),
    Param("odom_subscribers", "int[]", None, "per AGV, how many odom subscribers to wait for at start "
          "(empty: 1 each)"),
    Param("hold_until_path", "string[]", None, "latched nav_msgs/Path topics; if set, time stands still at "
          "t = 0 until a path has arrived on each and (lock-step) every AGV has answered step 0, at most "
          "wait_for_agents after the last path (empty = off; a fleet file may give one topic as a string)",
          fleet="sim"),
    Param("hold_republish", "double", 0.5, "wall seconds between re-publications of step 0 while holding", "s",
          min=0.01, max=60.0, fleet="sim"),
    Param("diagnostics_period", "double", 1.0, "sim seconds between periodic /diagnostics reports", "s",
          min=0.0, max=3600.0, settable=True, fleet="sim"),
    Param("scan_enabled", "bool", True, "publish sensor_msgs/LaserScan on /<agv>/scan for every AGV (not for "
          "parked obstacles)", fleet="sim"),
    Param("scan_beams", "int", core_default(_SC, "n_beams"), "beams per scan", min=2, max=100000, fleet="sim",
          feeds="ScanConfig.n_beams"),
    Param("scan_fov", "double", core_default(_SC, "fov_rad"), "field of view centred on the AGV's x axis; "
          "2 pi = full circle (increment fov / beams), else the edge beams lie at +-fov/2 (increment "
          "fov / (beams - 1))", "rad", min=0.0, max=core_default(_SC, "fov_rad"), min_open=True, fleet="sim",
          feeds="ScanConfig.fov_rad"),
    Param("scan_range_min", "double", core_default(_SC, "range_min_m"), "shortest range; a closer hit is -inf",
          "m", min=0.0, max=1000.0, fleet="sim", feeds="ScanConfig.range_min_m"),
    Param("scan_range_max", "double", core_default(_SC, "range_max_m"), "longest range (> scan_range_min); no "
          "hit within it is +inf", "m", min=0.0, max=1000.0, min_open=True, fleet="sim",
          feeds="ScanConfig.range_max_m"),
    Param("scan_noise_std", "double", core_default(_SC, "noise_std_m"), "standard deviation of the Gaussian "
          "noise on each finite range (clipped to the range limits); 0 = exact", "m", min=0.0, max=100.0,
          fleet="sim", feeds="ScanConfig.noise_std_m"),
    Param("scan_period", "double", core_default(_SC, "period_s"), "sim seconds between scans (0 = every "
          "step; else the first step of each period)", "s", min=0.0, max=3600.0, fleet="sim",
          feeds="ScanConfig.period_s"),
    Param("scan_seed", "int", 0, "seed of the scan noise generator (numpy default_rng): the same seed gives "
          "the same noise in a lock-step run", min=0, max=_INT_MAX, fleet="sim"),
    Param("state_file", "string", "", "file the state is written to before every step is "
          "published, for a restart (agv_sim.checkpoint: memory-mapped, two slots, a torn write never read; "
          "agv-fleet up and the demo set one per run); '' = none"),
    Param("resume", "bool", False, "start from state_file's state (poses, velocities, stopped discs, sim time) "
          "instead of start_poses: a restarted simulator (agv-fleet up and the demo restart it so). No file yet "
          "starts from start_poses; a file that does not fit the fleet refuses to start"),
], _sim_config)

#: Every node's schema by fleet-file section.
SCHEMAS = {"planner": PLANNER, "control": FORMATION, "sim": SIM}
