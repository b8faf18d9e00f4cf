"""Fleet description files: load, validate, and turn into node processes.

A fleet file (YAML) names the map, the planner/control/simulator settings,
the AGVs and the communication graph::

    map: warehouse                # shipped map name, or a path relative to this file
    planner: {planner: apf-aco, seed: 0, inflation_radius: 1.6}
    control: {epsilon: 0.5}
    sim: {mode: lockstep, dt: 0.05, radius: 0.3}
    agvs:
      - {name: agv1, role: leader, start: [1.8, 48.5, 0.0], goal: [49.5, 0.5]}
      - {name: agv2, role: follower, start: [1.5, 49.5, 0.0], slot: [-0.3, 1.0]}
      - {name: agv3, role: follower, start: [0.5, 48.5, 0.0], slot: [-1.3, 0.0]}
    graph: {agv2: [agv1], agv3: [agv1, agv2]}   # receiver: [senders it listens to]

Rules (every violation raises :class:`FleetError` naming the key at fault):

* Top-level keys: ``map`` (required), ``agvs`` (required), ``planner``,
  ``control``, ``sim``, ``graph``, ``supervision``
  (:mod:`agv_fleet.supervision`), ``hosting`` (``{agvs_per_process: K,
  parameter_services: BOOL}``: the formation nodes of K AGVs share one
  process, default :func:`default_agvs_per_process`; whether those hosted
  nodes get rclpy's parameter services, default
  :func:`default_parameter_services`) (optional). Unknown keys are refused at
  every level.
* ``planner`` / ``control`` / ``sim`` hold parameters of the planner node,
  of every formation node and of the simulator node; the accepted keys and
  their ROS types are :data:`PLANNER_PARAMS`, :data:`CONTROL_PARAMS`,
  :data:`SIM_PARAMS` (integers are accepted for doubles and converted, so
  the ``--params-file`` types always match the nodes' declarations).
* ``agvs``: a non-empty list; each entry has ``name`` (a ROS namespace
  token: ``[A-Za-z_][A-Za-z0-9_]*``, unique), ``role`` (``leader``,
  ``follower`` or ``parked``; at least one leader), ``start`` ``[x, y, yaw]``
  (3 finite numbers, metres/radians, on the map and in a free cell), a
  leader's ``goal`` ``[x, y]`` or ``[x, y, yaw]`` (required, on the map,
  free; with a yaw the formation ends turned to it where its slots have
  room to swing round the goal, :mod:`formation_control.pathframe`), and
  for a follower ``slot`` ``[x, y]`` (required; its place in its leader's
  body frame). A leader may give ``slot: [0, 0]`` only. ``role: parked``
  is an AGV with no node (a parked vehicle, a pallet the map does not
  show): a disc of the simulator's radius at ``start`` that never moves,
  collides and shows in every scan, but is not in the planner's map, in
  the graph, or given a slot or goal.
* ``graph``: ``{receiver: [senders]}``; robots not listed listen to nobody.
  Omitted (one leader only): every follower listens to the leader (a star).
  **Formations** are the graph's connected parts (edges taken both ways):
  each must hold exactly one leader, and within each the graph must have a
  spanning tree rooted at that leader with ``control.epsilon`` stable on it
  (checked with :class:`formation_control.graph.CommGraph`). Slots are
  unique within a formation and free round its leader's start.
* Several formations: each has its own planner node ``/<leader>/planner``
  publishing ``/<leader>/leader_path`` (:attr:`Fleet.path_topic`); a fleet
  with one formation keeps ``/planner`` and ``/leader_path``. Formations
  hear nothing of each other: they avoid each other through their scans.
  ``sim.hold_until_path`` (a topic or a list of topics) may name only the
  fleet's path topics.

:func:`node_commands` then writes one ``--params-file`` per node process
and returns the command lines (:class:`NodeSpec`).
"""

from __future__ import annotations

import math
import pathlib
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property

import yaml

from agv_common.clearance import planning_grid
from agv_common.errors import MapError
from agv_common.schema import Param, ParamError
from agv_fleet.processes import child_env
from agv_fleet.supervision import Supervision, SupervisionError, parse_supervision
from agv_ros.host_specs import dump_host_specs
from agv_ros.schemas import FORMATION, PLANNER, SIM, agv_name_problem
from agv_sim.collisions import collision_map_for
from agv_sim.errors import SimParameterError
from agv_sim.kinematics import SimConfig, make_state
from formation_control.graph import CommGraph, GraphError
from formation_control.shape import footprint_radius
from formation_planner.maps import load_map, resolve_map
from formation_planner.planning import escape_cells

__all__ = [
    "AgvSpec",
    "Fleet",
    "FleetError",
    "NodeSpec",
    "PLANNER_PARAMS",
    "CONTROL_PARAMS",
    "SIM_PARAMS",
    "load_fleet",
    "parse_fleet",
    "planner_parameters",
    "clearances",
    "formation_parameters",
    "sim_parameters",
    "node_commands",
    "startup_timeout",
    "resolve_map",
    "default_agvs_per_process",
    "default_parameter_services",
]

#: The node parameters a fleet file may set, by section (``planner:``,
#: ``control:``, ``sim:``): name -> row of the node's schema
#: (:mod:`agv_ros.schemas`, the one definition of type, default and range).
PLANNER_PARAMS: dict[str, Param] = {r.name: r for r in PLANNER.fleet_rows("planner")}
CONTROL_PARAMS: dict[str, Param] = {r.name: r for r in FORMATION.fleet_rows("control")}
SIM_PARAMS: dict[str, Param] = {r.name: r for r in SIM.fleet_rows("sim")}
_SECTION_PARAMS = {"planner": PLANNER_PARAMS, "control": CONTROL_PARAMS, "sim": SIM_PARAMS}

_TOP_KEYS = ("map", "planner", "control", "sim", "agvs", "graph", "supervision", "hosting")
_AGV_KEYS = ("name", "role", "start", "goal", "slot")

#: Fleets of up to this many AGVs run one process per formation node by default.
ONE_PROCESS_PER_AGV_MAX = 8
#: Larger fleets host their formation nodes in this many processes by default
#: (each hosting several nodes on one executor, as ROS 2 composition does).
DEFAULT_FORMATION_PROCESSES = 2


#: A host process of more formation nodes than this starts them without
#: rclpy's parameter services by default (``hosting.parameter_services``):
#: 14 of a hosted node's 23 DDS endpoints, and creating them grows with the
#: number already in the process (BENCHMARKS.md section 5, the 300-AGV start-up).
HOSTED_PARAMETER_SERVICES_MAX = 50


def default_parameter_services(hosted: int) -> bool:
    """Whether the formation nodes of a process hosting ``hosted`` of them get
    rclpy's parameter services when the fleet file does not say
    (``hosting.parameter_services``): up to :data:`HOSTED_PARAMETER_SERVICES_MAX`."""
    return hosted <= HOSTED_PARAMETER_SERVICES_MAX


def default_agvs_per_process(n: int) -> int:
    """How many formation nodes share one process when the fleet file does not
    say (``hosting.agvs_per_process``): 1 up to :data:`ONE_PROCESS_PER_AGV_MAX`
    AGVs, else as many as puts them into :data:`DEFAULT_FORMATION_PROCESSES`
    processes (BENCHMARKS.md section 5 has the measurement behind it)."""
    return 1 if n <= ONE_PROCESS_PER_AGV_MAX else math.ceil(n / DEFAULT_FORMATION_PROCESSES)


class FleetError(ValueError):
    """A fleet file is invalid; the message starts with the key at fault."""


@dataclass(frozen=True)
class AgvSpec:
    """One AGV of a fleet.

    Attributes
    ----------
    name : str
        ROS namespace token (the AGV runs in ``/<name>``).
    role : str
        ``"leader"``, ``"follower"`` or ``"parked"``.
    start : tuple of float
        Start pose (x, y, yaw) in the map frame, metres and radians.
    slot : tuple of float
        Place (x, y) in its leader's body frame, metres; (0, 0) for a leader.
    goal : tuple of float or None
        A leader's goal (x, y) or (x, y, yaw); None for a follower.
    """

    name: str
    role: str
    start: tuple[float, float, float]
    slot: tuple[float, float] = (0.0, 0.0)
    goal: tuple[float, ...] | None = None


@dataclass(frozen=True, eq=False)
class Fleet:
    """A validated fleet file.

    Attributes
    ----------
    map_yaml : str
        Absolute path of the map file every node loads.
    agvs : tuple of AgvSpec
        The AGVs in file order.
    graph : dict
        ``receiver -> tuple of senders`` for every AGV (empty tuple: listens to nobody).
    planner, control, sim : dict
        Parameter overrides of the planner, formation and simulator nodes,
        with ROS-typed values.
    source : str
        The fleet file the description came from ("" for an in-memory one).
    parked : tuple of AgvSpec
        The ``role: parked`` entries (no node; discs in the simulator only).
    groups : tuple of tuple of str
        The AGV names of each formation (file order), formations in their
        leaders' file order; empty: one formation of every AGV.
    namespace : str
        For one formation of a fleet of several (:attr:`formations`), its
        leader's name, the namespace of its planner; "" otherwise.
    supervision : Supervision
        What ``agv-fleet up`` and the demo do when a node exits
        (:mod:`agv_fleet.supervision`).
    hosts : tuple of tuple of str
        The AGVs whose formation nodes share one process
        (``formation_host<i>``, :func:`node_commands`), in file order; empty:
        one process per formation node.
    parameter_services : bool
        Whether the nodes of a host process get rclpy's parameter services
        (``hosting.parameter_services``; default :func:`default_parameter_services`
        of the largest host). A node alone in its process always has them.
    """

    map_yaml: str
    agvs: tuple[AgvSpec, ...]
    graph: Mapping[str, tuple[str, ...]]
    planner: Mapping[str, object] = field(default_factory=dict)
    control: Mapping[str, object] = field(default_factory=dict)
    sim: Mapping[str, object] = field(default_factory=dict)
    source: str = ""
    parked: tuple[AgvSpec, ...] = ()
    groups: tuple[tuple[str, ...], ...] = ()
    namespace: str = ""
    supervision: Supervision = field(default_factory=Supervision)
    hosts: tuple[tuple[str, ...], ...] = ()
    parameter_services: bool = True

    @property
    def names(self) -> list[str]:
        """AGV names in file order."""
        return [a.name for a in self.agvs]

    def setting(self, section: str, name: str) -> object:
        """Parameter ``name`` of section ``section`` (``"planner"``,
        ``"control"`` or ``"sim"``) as the nodes run it: the fleet file's
        value, else the node schema's default (:mod:`agv_ros.schemas`, the
        one place a default is written).

        Raises
        ------
        KeyError
            If the section has no such parameter (a fleet file cannot set it).
        """
        rows = _SECTION_PARAMS[section]
        if name not in rows:
            raise KeyError(f"{section}.{name}: not a parameter a fleet file sets")
        values = {"planner": self.planner, "control": self.control, "sim": self.sim}[section]
        return values[name] if name in values else rows[name].default

    @cached_property
    def formations(self) -> tuple[Fleet, ...]:
        """One fleet per formation (its AGVs, its graph, no parked discs),
        in the leaders' file order; ``(self,)`` for a fleet of one formation."""
        if len(self.groups) <= 1:
            return (self,)
        out = []
        for names in self.groups:
            members = tuple(a for a in self.agvs if a.name in names)
            lead = next(a.name for a in members if a.role == "leader")
            out.append(Fleet(self.map_yaml, members, {n: self.graph.get(n, ()) for n in names}, self.planner,
                             self.control, self.sim, self.source, (), (tuple(names),), lead))
        return tuple(out)

    def formation_of(self, name: str) -> Fleet:
        """The formation (:attr:`formations`) AGV ``name`` belongs to (KeyError if none)."""
        for f in self.formations:
            if any(a.name == name for a in f.agvs):
                return f
        raise KeyError(name)

    @property
    def leader(self) -> AgvSpec:
        """The leader AGV of a fleet of one formation.

        Raises
        ------
        ValueError
            For a fleet of several formations (use :attr:`formations`).
        """
        if len(self.formations) > 1:
            raise ValueError(f"the fleet has {len(self.formations)} formations (leaders "
                             f"{', '.join(f.leader.name for f in self.formations)}): use Fleet.formations")
        return next(a for a in self.agvs if a.role == "leader")

    @property
    def path_topic(self) -> str:
        """The topic of the leader's path (``/leader_path``, or
        ``/<leader>/leader_path`` for one formation of several)."""
        if len(self.formations) > 1:
            raise ValueError("a fleet of several formations has one path topic per formation: path_topics")
        return f"/{self.namespace}/leader_path" if self.namespace else "/leader_path"

    @property
    def node_labels(self) -> list[str]:
        """The label of every node process (:func:`node_commands`): ``agv_sim``,
        each planner (``planner``, or ``<leader>/planner`` with several
        formations), then ``<agv>/formation`` for every AGV, or
        ``formation_host<i>`` (1, 2, ...) for each process of :attr:`hosts`."""
        return (["agv_sim"] + [f"{f.namespace}/planner" if f.namespace else "planner" for f in self.formations]
                + self.formation_labels)

    @property
    def formation_labels(self) -> list[str]:
        """The labels of the formation nodes' processes (:attr:`node_labels`)."""
        if self.hosts:
            return [f"formation_host{i + 1}" for i in range(len(self.hosts))]
        return [f"{a.name}/formation" for a in self.agvs]

    @property
    def process_agvs(self) -> list[tuple[str, ...]]:
        """The AGVs of each formation process, in :attr:`formation_labels` order."""
        return list(self.hosts) if self.hosts else [(a.name,) for a in self.agvs]

    @property
    def path_topics(self) -> list[str]:
        """Every formation's path topic (:attr:`path_topic`)."""
        return [f.path_topic for f in self.formations]

    @property
    def edges(self) -> list[str]:
        """Graph edges as ``"receiver<-sender"`` strings (the formation node's ``edges`` parameter)."""
        return [f"{r}<-{s}" for r in self.names for s in self.graph.get(r, ())]

    def agv(self, name: str) -> AgvSpec:
        """The AGV called ``name`` (KeyError if none)."""
        for a in self.agvs:
            if a.name == name:
                return a
        raise KeyError(name)


@dataclass(frozen=True)
class NodeSpec:
    """One node process of a fleet.

    Attributes
    ----------
    name : str
        Label for logs: ``"planner"``, ``"agv_sim"`` or ``"<agv>/formation"``.
    argv : list of str
        Command line (``python -m module --ros-args ... --params-file F``).
    env : dict of str
        Complete environment for the process.
    params_file : str
        The parameters YAML written for it.
    restart_argv : list of str
        Command line of a restart by the supervisor (empty: ``argv``); the
        simulator's and the planners' add ``resume:=true`` (they go on from
        their state files).
    """

    name: str
    argv: list[str]
    env: dict[str, str]
    params_file: str = ""
    restart_argv: list[str] = field(default_factory=list)


# ----------------------------------------------------------------- parsing
def _err(key: str, msg: str) -> FleetError:
    return FleetError(f"{key}: {msg}")


def _check_keys(d: Mapping, allowed, where: str) -> None:
    for k in d:
        if k not in allowed:
            raise _err(f"{where}{k}" if where else str(k),
                       f"unknown key; allowed keys are {', '.join(allowed)}")


def _mapping(v, key: str) -> dict:
    if v is None:
        return {}
    if not isinstance(v, Mapping):
        raise _err(key, f"must be a mapping, got {type(v).__name__} {v!r}")
    return dict(v)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _numbers(v, key: str, lengths: tuple[int, ...]) -> tuple[float, ...]:
    what = " or ".join(str(n) for n in lengths)
    if not isinstance(v, (list, tuple)) or len(v) not in lengths or not all(_is_number(x) for x in v):
        raise _err(key, f"must be a list of {what} numbers, got {v!r}")
    out = tuple(float(x) for x in v)
    if not all(math.isfinite(x) for x in out):
        raise _err(key, f"must hold finite numbers, got {v!r}")
    return out


def _section(doc: Mapping, name: str, table: Mapping[str, Param]) -> dict:
    """The ``name`` section's values, each checked against its schema row
    (integers become doubles, so the ``--params-file`` types always match
    the nodes' declarations)."""
    d = _mapping(doc.get(name), name)
    _check_keys(d, tuple(table), f"{name}.")
    out = {}
    for k, v in d.items():
        if table[k].type == "string[]" and isinstance(v, str):
            v = [v]  # one topic for a list of topics (sim.hold_until_path)
        try:
            out[k] = table[k].check(v)
        except ParamError as exc:
            raise _err(f"{name}.{k}", exc.reason) from None
    return out


def _check_point(grid, xy, key: str, what: str) -> None:
    x, y = xy[0], xy[1]
    if not grid.contains_world(x, y):
        x0, x1, y0, y1 = grid.extent
        raise _err(key, f"{what} ({x:g}, {y:g}) lies off the map [{x0:g}, {x1:g}) x [{y0:g}, {y1:g})")
    ix, iy = grid.world_to_cell(x, y)
    if grid.occupied[iy, ix]:
        raise _err(key, f"{what} ({x:g}, {y:g}) lies inside a wall (cell ({ix}, {iy}) is occupied)")


def _top_level(doc) -> None:
    if not isinstance(doc, Mapping):
        raise FleetError(f"(top level): a fleet file must be a mapping, got {type(doc).__name__}")
    _check_keys(doc, _TOP_KEYS, "")
    for req in ("map", "agvs"):
        if req not in doc:
            raise _err(req, "required key is missing")


def _hosting(raw, agvs: list[AgvSpec]) -> tuple[tuple[tuple[str, ...], ...], bool]:
    """The ``hosting`` section -> (:attr:`Fleet.hosts`, :attr:`Fleet.parameter_services`)."""
    k = default_agvs_per_process(len(agvs))
    services = None
    if raw is not None:
        if not isinstance(raw, Mapping):
            raise _err("hosting", f"must be a mapping such as {{agvs_per_process: 4}}, got {raw!r}")
        _check_keys(raw, ("agvs_per_process", "parameter_services"), "hosting.")
        k = raw.get("agvs_per_process", k)
        if not isinstance(k, int) or isinstance(k, bool) or k < 1:
            raise _err("hosting.agvs_per_process", f"must be an integer >= 1, got {k!r}")
        services = raw.get("parameter_services")
        if services is not None and not isinstance(services, bool):
            raise _err("hosting.parameter_services", f"must be true or false, got {services!r}")
    if k == 1 and services is False:
        raise _err("hosting.parameter_services", "false applies to processes that host several formation "
                   "nodes; with one process per node (agvs_per_process 1, the default up to "
                   f"{ONE_PROCESS_PER_AGV_MAX} AGVs) every node keeps its parameter services")
    if services is None:
        services = default_parameter_services(min(k, len(agvs)))
    if k == 1:
        return (), True
    names = [a.name for a in agvs]
    return tuple(tuple(names[i:i + k]) for i in range(0, len(names), k)), services


def _load_map(value, base: pathlib.Path | None):
    if not isinstance(value, str) or not value.strip():
        raise _err("map", f"must be a shipped map name or a file path, got {value!r}")
    try:
        map_path = resolve_map(value, base)
        return map_path, load_map(map_path)
    except MapError as exc:
        raise _err("map", str(exc)) from None


def _agv(entry, i: int, grid, seen: dict[str, int]) -> AgvSpec:
    """One ``agvs[i]`` entry, checked on its own."""
    key = f"agvs[{i}]"
    if not isinstance(entry, Mapping):
        raise _err(key, f"must be a mapping, got {entry!r}")
    _check_keys(entry, _AGV_KEYS, f"{key}.")
    for req in ("name", "role", "start"):
        if req not in entry:
            raise _err(f"{key}.{req}", "required key is missing")
    name = entry["name"]
    problem = agv_name_problem(name)
    if problem:
        raise _err(f"{key}.name", problem)
    if name in seen:
        raise _err(f"{key}.name", f"duplicate AGV name {name!r} (also agvs[{seen[name]}])")
    seen[name] = i
    role = entry["role"]
    if role not in ("leader", "follower", "parked"):
        raise _err(f"{key}.role", f"must be 'leader', 'follower' or 'parked', got {role!r}")
    start = _numbers(entry["start"], f"{key}.start", (3,))
    _check_point(grid, start, f"{key}.start", "start")
    goal = None
    if role == "parked":
        for k in ("goal", "slot"):
            if k in entry:
                raise _err(f"{key}.{k}", "a parked AGV has no node: it takes only name, role and start")
        return AgvSpec(name=name, role=role, start=start)
    if role == "leader":
        if "goal" not in entry:
            raise _err(f"{key}.goal", "the leader needs a goal [x, y] or [x, y, yaw]")
        goal = _numbers(entry["goal"], f"{key}.goal", (2, 3))
        _check_point(grid, goal, f"{key}.goal", "goal")
        slot = (0.0, 0.0)
        if "slot" in entry:
            s = _numbers(entry["slot"], f"{key}.slot", (2,))
            if s != (0.0, 0.0):
                raise _err(f"{key}.slot", f"the leader's slot is the origin of the formation: "
                           f"[0, 0] or omitted, got {entry['slot']!r}")
    else:
        if "goal" in entry:
            raise _err(f"{key}.goal", "only the leader has a goal (followers keep their slot)")
        if "slot" not in entry:
            raise _err(f"{key}.slot", "a follower needs its slot [x, y] in the leader's body frame")
        slot = _numbers(entry["slot"], f"{key}.slot", (2,))
    return AgvSpec(name=name, role=role, start=start, slot=slot, goal=goal)


def _agvs(raw, grid) -> tuple[list[AgvSpec], dict[str, int]]:
    """Every AGV and the index of each name."""
    if not isinstance(raw, list) or not raw:
        raise _err("agvs", f"must be a non-empty list of AGVs, got {raw!r}")
    seen: dict[str, int] = {}
    agvs = [_agv(entry, i, grid, seen) for i, entry in enumerate(raw)]
    if all(a.role == "parked" for a in agvs):
        raise _err("agvs", "every AGV is parked: a fleet needs a leader")
    if not any(a.role == "leader" for a in agvs):
        raise _err("agvs", "no AGV has role 'leader': every formation needs one")
    return agvs, seen


def _check_starts(agvs: list[AgvSpec], radius: float, sim_grid) -> None:
    """Starts apart and free (parked discs included). ``agvs`` in file order
    (indices of messages)."""
    for i, a in enumerate(agvs):
        for j in range(i):
            b = agvs[j]
            d = math.hypot(a.start[0] - b.start[0], a.start[1] - b.start[1])
            if d < 2.0 * radius:
                raise _err(f"agvs[{i}].start", f"{a.name} starts {d:.3g} m from {b.name}, "
                           f"closer than two AGV radii ({2 * radius:g} m)")
    # the simulator's own start check (a disc touching a wall or leaving the map)
    try:
        make_state([a.start for a in agvs], check=collision_map_for(sim_grid, radius),
                   cfg=SimConfig(radius_m=radius))
    except SimParameterError as exc:
        m = re.search(r"AGVs? (\d+)", str(exc))
        i = int(m.group(1)) if m else 0
        raise _err(f"agvs[{i}].start", f"{agvs[i].name}: {exc}") from None


def _check_slots(every: list[AgvSpec], group: tuple[str, ...], radius: float, sim_grid) -> None:
    """One formation's slots: unique, and free round its leader's start pose
    (walls and parked discs). ``every`` is the file's list (indices of messages)."""
    idx = [i for i, a in enumerate(every) if a.name in group]
    slots: dict[tuple[float, float], str] = {}
    for i in idx:
        a = every[i]
        if a.slot in slots:
            raise _err(f"agvs[{i}].slot", f"{a.name} has the same slot as {slots[a.slot]}")
        slots[a.slot] = a.name
    # every slot around the leader's start pose must be free: the formation forms there
    lead = next(every[i] for i in idx if every[i].role == "leader")
    x0, y0, th = lead.start
    c, s = math.cos(th), math.sin(th)
    at = [(x0 + c * every[i].slot[0] - s * every[i].slot[1], y0 + s * every[i].slot[0] + c * every[i].slot[1], th)
          for i in idx]
    try:
        make_state(at, check=collision_map_for(sim_grid, radius), cfg=SimConfig(radius_m=radius))
    except SimParameterError as exc:
        m = re.search(r"AGVs? (\d+)", str(exc))
        k = int(m.group(1)) if m else 0
        raise _slot_not_free(every, idx[k], at[k], "") from None
    for k, i in enumerate(idx):
        for p in (a for a in every if a.role == "parked"):
            if math.hypot(at[k][0] - p.start[0], at[k][1] - p.start[1]) < 2.0 * radius:
                raise _slot_not_free(every, i, at[k], f" (parked {p.name} stands there)")


def _slot_not_free(agvs: list[AgvSpec], i: int, xy, why: str) -> FleetError:
    return _err(f"agvs[{i}].slot", f"{agvs[i].name}'s slot around the leader's start pose, at "
                f"({xy[0]:.2f}, {xy[1]:.2f}), is not free for its disc{why}: the formation forms there "
                f"before it moves; move the leader's start or change the slot")


def _check_inflated(grid, lead: AgvSpec, i_lead: int, inflation: float) -> None:
    """The planner plans on the grid cleared by its smallest inflation: catch
    205/206 before starting (a start or goal inside the inflation is fine
    when the planner can leave or enter it, :func:`escape_cells`)."""
    if inflation <= 0.0:
        return
    cleared = planning_grid(grid, inflation)
    for what, xy in (("start", lead.start), ("goal", lead.goal)):
        if escape_cells(grid, cleared, xy, inflation + grid.resolution) is None:
            raise _err(f"agvs[{i_lead}].{what}", f"{what} ({xy[0]:g}, {xy[1]:g}) has no free cell within "
                       f"{inflation + grid.resolution:g} m that keeps the planner's smallest clearance "
                       f"{inflation:g} m (AGV radius + margin, or planner.min_inflation_radius)")


def _graph(raw, agvs: list[AgvSpec], seen: Mapping[str, int]) -> dict[str, tuple[str, ...]]:
    """The ``graph`` section: receiver -> senders for every driven AGV."""
    names = [a.name for a in agvs]
    leaders = [a.name for a in agvs if a.role == "leader"]
    if raw is None:
        if len(leaders) > 1:
            raise _err("graph", f"required with several leaders ({', '.join(leaders)}): say whom each "
                       f"follower listens to; the graph's connected parts are the formations")
        return {n: (() if n == leaders[0] else (leaders[0],)) for n in names}
    g = _mapping(raw, "graph")
    graph: dict[str, tuple[str, ...]] = {n: () for n in names}
    for recv, senders in g.items():
        key = f"graph.{recv}"
        if recv not in seen:
            raise _err(key, f"unknown robot {recv!r}; robots are {', '.join(names)}")
        if isinstance(senders, str):
            senders = [senders]
        if not isinstance(senders, list) or not all(isinstance(s, str) for s in senders):
            raise _err(key, f"must be a list of robot names, got {senders!r}")
        for s in senders:
            if s not in seen:
                raise _err(key, f"unknown robot {s!r}; robots are {', '.join(names)}")
            if s == recv:
                raise _err(key, f"{recv} cannot listen to itself")
        if len(set(senders)) != len(senders):
            raise _err(key, f"lists a sender twice: {senders!r}")
        graph[recv] = tuple(senders)
    return graph


def _formations(agvs: list[AgvSpec], graph: Mapping[str, tuple[str, ...]]) -> tuple[tuple[str, ...], ...]:
    """The graph's connected parts (edges both ways), each with exactly one
    leader and a spanning tree rooted at it; in the leaders' file order."""
    names = [a.name for a in agvs]
    part = {n: n for n in names}  # union-find over the undirected edges

    def root(n: str) -> str:
        while part[n] != n:
            part[n] = part[part[n]]
            n = part[n]
        return n

    for r, senders in graph.items():
        for s in senders:
            part[root(r)] = root(s)
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(root(n), []).append(n)
    role = {a.name: a.role for a in agvs}
    out = []
    for members in groups.values():
        leads = [n for n in members if role[n] == "leader"]
        if not leads:
            raise _err("graph", f"{', '.join(members)} hear no leader and no leader hears them: every "
                       f"formation (connected part of the graph) needs one leader")
        if len(leads) > 1:
            raise _err("graph", f"leaders {' and '.join(leads)} are in one connected part of the graph "
                       f"({', '.join(members)}): a formation has one leader; remove the edges that join them")
        try:
            CommGraph(tuple(members), tuple((r, s) for r in members for s in graph[r]), leads[0])
        except GraphError as exc:
            raise _err("graph", str(exc)) from None
        out.append((names.index(leads[0]), tuple(members)))
    return tuple(m for _, m in sorted(out))


def _check_hold(fleet: Fleet) -> None:
    """``sim.hold_until_path`` may only name path topics of the fleet."""
    topics = fleet.path_topics
    for t in fleet.sim.get("hold_until_path", ()):
        if t not in topics:
            raise _err("sim.hold_until_path", f"{t!r} is not a path topic of this fleet; its planners "
                       f"publish {', '.join(topics)}")


#: Where a refusal of a node parameter that the bring-up derives from the
#: fleet (not from a section) points in the fleet file.
_DERIVED_KEYS = {"goal": "agvs[{leader}].goal", "edges": "graph", "agents": "agvs", "slots": "agvs",
                 "start_poses": "agvs", "leader": "agvs", "role": "agvs"}


def _check_nodes(fleet: Fleet, index: Mapping[str, int]) -> None:
    """Run every node's own configuration on the parameters the bring-up will
    give it (:func:`planner_parameters`, :func:`formation_parameters`,
    :func:`sim_parameters`), so that no node refuses a fleet that loaded.
    ``index``: each AGV's position in the file (for the key at fault)."""
    jobs = [("planner", PLANNER, planner_parameters(f), f.leader.name) for f in fleet.formations]
    jobs += [("control", FORMATION, {**formation_parameters(fleet, a.name), "agent": a.name},
              fleet.formation_of(a.name).leader.name) for a in fleet.agvs]
    jobs.append(("sim", SIM, sim_parameters(fleet), fleet.formations[0].leader.name))
    for section, schema, params, lead in jobs:
        try:
            schema.configure(params)
        except ParamError as exc:
            if exc.param in getattr(fleet, section):
                key = f"{section}.{exc.param}"
            else:
                key = _DERIVED_KEYS.get(exc.param, section).format(leader=index[lead])
            raise _err(key, exc.reason) from None


def parse_fleet(doc, base_dir=None, source: str = "") -> Fleet:
    """Validate a fleet description already read from YAML.

    The checks run in this order: the top-level keys; the map; the
    ``planner``/``control``/``sim`` sections against the nodes' schema rows;
    every AGV; the starts (apart, free of walls for the simulator's disc);
    the graph and its formations; each formation's slots; each leader's
    start and goal on the planner's inflated grid; ``sim.hold_until_path``;
    last, every node's own configuration on the parameters the bring-up
    will pass (so a fleet that loads is one no node refuses).

    Parameters
    ----------
    doc : mapping
        The parsed YAML document.
    base_dir : path-like, optional
        Directory a relative ``map`` path is resolved against.
    source : str
        File name for messages.

    Raises
    ------
    FleetError
        For any invalid content; the message starts with the key at fault
        (``agvs[1].start: ...``).
    """
    base = pathlib.Path(base_dir) if base_dir is not None else None
    _top_level(doc)
    map_path, loaded = _load_map(doc["map"], base)
    planner = _section(doc, "planner", PLANNER_PARAMS)
    control = _section(doc, "control", CONTROL_PARAMS)
    sim = _section(doc, "sim", SIM_PARAMS)
    grid = loaded.grid(allow_unknown=bool(planner.get("allow_unknown", PLANNER["allow_unknown"].default)))
    every, seen = _agvs(doc["agvs"], grid)
    radius = float(sim.get("radius", SIM["radius"].default))
    sim_grid = loaded.grid()
    _check_starts(every, radius, sim_grid)
    agvs = [a for a in every if a.role != "parked"]
    parked = tuple(a for a in every if a.role == "parked")
    for a in parked:
        if doc.get("graph") and a.name in _mapping(doc["graph"], "graph"):
            raise _err(f"graph.{a.name}", f"{a.name} is parked: it has no node to listen")
    driven_seen = {n: i for n, i in seen.items() if any(a.name == n for a in agvs)}
    graph = _graph(doc.get("graph"), agvs, driven_seen)
    groups = _formations(agvs, graph)
    for g in groups:
        _check_slots(every, g, radius, sim_grid)
    hosts, services = _hosting(doc.get("hosting"), agvs)
    fleet = Fleet(map_yaml=str(map_path), agvs=tuple(agvs), graph=graph, planner=planner,
                  control=control, sim=sim, source=source, parked=parked,
                  groups=groups if len(groups) > 1 else (), hosts=hosts, parameter_services=services)
    try:
        sup = parse_supervision(doc.get("supervision"), fleet.node_labels)
    except SupervisionError as exc:
        raise FleetError(str(exc)) from None
    fleet = replace(fleet, supervision=sup)
    for f in fleet.formations:
        _check_inflated(grid, f.leader, seen[f.leader.name], min(clearances(f)))
    _check_hold(fleet)
    _check_nodes(fleet, seen)
    return fleet


def load_fleet(path) -> Fleet:
    """Read and validate a fleet YAML file (see the module docstring).

    Raises
    ------
    FleetError
        For a missing or unreadable file, bad YAML or invalid content.
    """
    p = pathlib.Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FleetError(f"(file): fleet file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FleetError(f"(file): cannot read fleet file {str(p)!r}: {exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise FleetError(f"(file): {str(p)!r} is not valid YAML: {exc}") from None
    try:
        return parse_fleet(doc, base_dir=p.resolve().parent, source=str(p))
    except FleetError as exc:
        raise FleetError(f"{p}: {exc}") from None


# ------------------------------------------------------ node parameters
def clearances(fleet: Fleet) -> tuple[float, float]:
    """The planner's inflations for this fleet, unless the fleet file sets
    them: ``(inflation_radius, min_inflation_radius)``.

    * preferred: the formation's footprint, farthest slot + AGV radius
      (``sim.radius``) + ``control.margin``
      (:func:`formation_control.shape.footprint_radius`): on such a path the
      user's formation fits at every heading;
    * fallback: AGV radius + margin, what a column on the path needs; where
      the planner had to use less than the footprint the formation contracts
      (:mod:`formation_control.pathframe`).
    """
    if len(fleet.formations) > 1:
        raise ValueError("clearances are per formation: pass one of Fleet.formations")
    radius = float(fleet.setting("sim", "radius"))
    margin = float(fleet.setting("control", "margin"))
    preferred = footprint_radius([a.slot for a in fleet.agvs], radius, margin)
    inflation = float(fleet.planner.get("inflation_radius", preferred))
    fallback = float(fleet.planner.get("min_inflation_radius", min(radius + margin, inflation)))
    return inflation, fallback


def planner_parameters(fleet: Fleet) -> dict[str, object]:
    """Parameters of the planner node of a formation (``/planner``, or
    ``/<leader>/planner`` for one of :attr:`Fleet.formations` of several);
    the inflations from :func:`clearances` unless the fleet file sets them."""
    lead = fleet.leader
    inflation, fallback = clearances(fleet)
    params: dict[str, object] = {"map_yaml": fleet.map_yaml, "leader": lead.name,
                                 "goal": [float(v) for v in (lead.goal or ())],
                                 "inflation_radius": inflation}
    if "min_inflation_radius" in PLANNER:
        params["min_inflation_radius"] = fallback
    params.update(fleet.planner)
    return params


def formation_parameters(fleet: Fleet, name: str) -> dict[str, object]:
    """Parameters of AGV ``name``'s formation node (``/<name>/formation``):
    the AGVs, graph, slots, leader and path topic of its formation only."""
    agv = fleet.agv(name)
    form = fleet.formation_of(name)
    slots: list[float] = []
    for a in form.agvs:
        slots += [float(a.slot[0]), float(a.slot[1])]
    params: dict[str, object] = {
        "role": agv.role,
        "agents": form.names,
        "edges": form.edges,
        "slots": slots,
        "leader": form.leader.name,
        "path_topic": form.path_topic,
        "map_yaml": fleet.map_yaml,
        "radius": float(fleet.setting("sim", "radius")),
    }
    params.update(fleet.control)
    return params


#: The simulator's state file in a run's work folder (:func:`node_commands`).
SIM_STATE_FILE = "agv_sim.state"
#: A planner's state file is ``<label>`` + this in the run's directory (formation_planner.plan_state).
PLANNER_STATE_SUFFIX = ".plan.json"
#: The least ``startup_timeout_s`` of a fleet run's formation nodes (:func:`startup_timeout`).
FORMATION_STARTUP_TIMEOUT_S = 60.0


def startup_timeout(fleet: Fleet) -> float:
    """Wall seconds after which a formation node of ``fleet``'s run that has
    heard no own odometry exits to be started again (its
    ``startup_timeout_s``): longer than a cold start may take, the
    simulator's wait for its subscribers (``wait_for_agents``) plus the
    first plan's budget (``max_planning_time``) plus 20 s, and at least
    :data:`FORMATION_STARTUP_TIMEOUT_S`."""
    wait = float(fleet.setting("sim", "wait_for_agents"))
    budget = float(fleet.setting("planner", "max_planning_time"))
    return max(FORMATION_STARTUP_TIMEOUT_S, wait + (budget or FORMATION_STARTUP_TIMEOUT_S) + 20.0)


#: The nodes restarted with ``resume:=true``: they go on from their state file.
RESUMING_MODULES = ("agv_ros.sim_node", "agv_ros.planner_node")


def sim_parameters(fleet: Fleet, odom_watchers: int = 0) -> dict[str, object]:
    """Parameters of the simulator node (``/agv_sim``). ``odom_watchers`` > 0:
    that many more subscribers of every ``/<agv>/odom`` (a monitor, a
    recorder) that the simulator waits for before its first step, besides
    the AGV's own node, its graph listeners and (for a leader) its planner."""
    poses: list[float] = []
    for a in fleet.agvs:
        poses += [float(v) for v in a.start]
    params: dict[str, object] = {"map_yaml": fleet.map_yaml, "agents": fleet.names, "start_poses": poses}
    if odom_watchers > 0:  # one subscription per process that needs the topic (a host shares one: run_many)
        procs = fleet.process_agvs
        params["odom_subscribers"] = [
            sum(1 for names in procs if a.name in names or any(a.name in fleet.graph.get(r, ()) for r in names))
            + (a.role == "leader") + odom_watchers for a in fleet.agvs]
    if fleet.parked:
        params["parked_names"] = [a.name for a in fleet.parked]
        params["parked_poses"] = [float(v) for a in fleet.parked for v in a.start]
    params.update(fleet.sim)
    return params


def _write_params(path: pathlib.Path, full_name: str, params: Mapping[str, object]) -> None:
    doc = {full_name: {"ros__parameters": dict(params)}}
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")


def node_commands(fleet: Fleet, workdir, *, python: str | None = None,
                  env: Mapping[str, str] | None = None, use_sim_time: bool = True,
                  odom_watchers: int = 0) -> list[NodeSpec]:
    """Command lines of every node of ``fleet``: simulator, planner, formation nodes.

    Writes one ``<label>.params.yaml`` per node into ``workdir`` (keyed by
    the node's full name, e.g. ``/agv2/formation``) and passes it with
    ``--ros-args --params-file``; the node name and namespace are set by
    remapping (``-r __node:=... -r __ns:=...``) and ``use_sim_time`` by ``-p``.
    The simulator keeps its state in ``workdir/agv_sim.state`` and each
    planner its last path in ``workdir/<label>.plan.json`` (files left by
    an earlier run are removed); both are restarted with ``resume:=true``
    (:attr:`NodeSpec.restart_argv`).

    Parameters
    ----------
    fleet : Fleet
        A validated fleet.
    workdir : path-like
        Directory for the parameter files (created if needed).
    python : str, optional
        Interpreter (default ``sys.executable``).
    env : mapping, optional
        Base environment (default ``os.environ``), completed by
        :func:`agv_fleet.processes.child_env` (the repository root first on
        ``PYTHONPATH``, so the modules import from any cwd).
    use_sim_time : bool
        Value of every node's ``use_sim_time`` (default True).
    odom_watchers : int
        Subscribers of every odometry topic outside the fleet that the
        simulator waits for (:func:`sim_parameters`): the demo's monitor,
        a recorder.

    Returns
    -------
    list of NodeSpec
        The simulator first, then the planner of each formation (label
        ``planner``, or ``<leader>/planner`` with several formations), then
        one formation node per AGV, or, with :attr:`Fleet.hosts`, one
        ``formation_host<i>`` process per group of AGVs (a spec file
        ``formation_host<i>.specs.yaml`` for
        :func:`agv_ros.formation_node.run_many`).
    """
    wd = pathlib.Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    py = python or sys.executable
    base = child_env(env)
    sim_time = "true" if use_sim_time else "false"

    startup_s = startup_timeout(fleet)
    state_file = wd / SIM_STATE_FILE
    state_file.unlink(missing_ok=True)  # a new run starts from the start poses
    jobs = [("agv_sim", "agv_ros.sim_node", "agv_sim", "/",
             {**sim_parameters(fleet, odom_watchers), "state_file": str(state_file)}, [])]
    planner_labels = [label for label in fleet.node_labels if label.endswith("planner")]
    for label, f in zip(planner_labels, fleet.formations, strict=True):  # a namespaced planner still publishes /map
        ns = f"/{f.namespace}" if f.namespace else "/"
        plan_file = wd / f"{label.replace('/', '_')}{PLANNER_STATE_SUFFIX}"
        plan_file.unlink(missing_ok=True)  # a new run plans its own first path
        jobs.append((label, "agv_ros.planner_node", "planner", ns,
                     {**planner_parameters(f), "state_file": str(plan_file)},
                     ["-r", "map:=/map"] if f.namespace else []))
    if not fleet.hosts:
        jobs += [(f"{a.name}/formation", "agv_ros.formation_node", "formation", f"/{a.name}",
                  {**formation_parameters(fleet, a.name), "startup_timeout_s": startup_s}, [])
                 for a in fleet.agvs]
    specs = []
    for label, module, node, ns, params, remaps in jobs:
        full = f"{ns.rstrip('/')}/{node}"
        pf = wd / f"{label.replace('/', '_')}.params.yaml"
        _write_params(pf, full, params)
        argv = [py, "-m", module, "--ros-args", "-r", f"__node:={node}", "-r", f"__ns:={ns}", *remaps,
                "--params-file", str(pf), "-p", f"use_sim_time:={sim_time}"]
        restart = [*argv, "-p", "resume:=true"] if module in RESUMING_MODULES else []
        specs.append(NodeSpec(name=label, argv=argv, env=dict(base), params_file=str(pf), restart_argv=restart))
    for label, names in zip(fleet.formation_labels, fleet.hosts, strict=True) if fleet.hosts else ():
        # several formation nodes on one executor (agv_ros.formation_node.run_many)
        sf = wd / f"{label}.specs.yaml"
        doc = [{"namespace": f"/{n}", "parameters": {**formation_parameters(fleet, n), "use_sim_time": use_sim_time,
                                                     "startup_timeout_s": startup_s}}
               for n in names]
        sf.write_text(dump_host_specs(doc), encoding="utf-8")
        argv = [py, "-m", "agv_ros.formation_node", "--spec-file", str(sf), "--host-name", label]
        if not fleet.parameter_services:
            argv += ["--parameter-services", "off"]
        specs.append(NodeSpec(name=label, argv=argv, env=dict(base), params_file=str(sf)))
    return specs
