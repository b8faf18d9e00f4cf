"""What ``agv-fleet up`` and the demo do when a node process exits on its own.

A fleet file may set a policy per kind of node and per node::

    supervision:
      formation: {policy: respawn, max_restarts: 5, backoff: 0.5}   # every formation node
      planner:   {policy: respawn}                                  # every planner
      sim:       {policy: respawn}                                  # the simulator
      nodes:     {agv3/formation: {policy: ignore}}                 # one node, by its label

Policies:

* ``respawn`` (the default for every node): start the node again after
  ``backoff`` seconds, doubling with each restart of that node up to
  :data:`MAX_BACKOFF_S`; after ``max_restarts`` restarts (default 5) the
  next exit stops the fleet. While a formation node is down its AGV brakes
  (the simulator's ``cmd_timeout``) and lock-step goes on without it;
  restarted, it reads the latched path and the odometry it listens to and
  takes up its slot (one that hears no own odometry within 60 s or more exits
  with code 75 and is restarted again: ``startup_timeout_s``). A restarted planner publishes the last path it
  published again (its state file, ``resume:=true``; the formation nodes
  keep tracking it: nothing changes for them); with no saved path it plans
  from the leader's pose to its ``goal`` parameter. While the simulator is down time stands still (no
  ``/clock``, no odometry: every node holds); a restarted simulator goes on
  from the last state it published (its state file, ``resume:=true``; see
  :mod:`agv_sim.checkpoint` for what is lost).
* ``stop-fleet``: stop every node.
* ``ignore``: log the exit and go on without the node.

Every exit, restart and give-up is logged with the node's label, its exit
code and the sim time when known (:class:`Supervisor`), and kept in
:attr:`Supervisor.events` (the demo's summary counts them).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

__all__ = ["DEFAULT_POLICIES", "MAX_BACKOFF_S", "NodePolicy", "POLICIES", "Supervision", "SupervisionError",
           "Supervisor", "parse_supervision"]

POLICIES = ("respawn", "stop-fleet", "ignore")
#: Longest wait before a restart, seconds.
MAX_BACKOFF_S = 10.0


class SupervisionError(ValueError):
    """A ``supervision`` section is invalid; the message names the key."""


@dataclass(frozen=True)
class NodePolicy:
    """What to do when one node exits on its own."""

    policy: str = "respawn"
    max_restarts: int = 5
    backoff_s: float = 0.5


#: The defaults by kind of node.
DEFAULT_POLICIES: Mapping[str, NodePolicy] = {"formation": NodePolicy(), "planner": NodePolicy(),
                                              "sim": NodePolicy()}


@dataclass(frozen=True)
class Supervision:
    """The policies of a fleet: by kind (``formation``, ``planner``, ``sim``) and by node label."""

    kinds: Mapping[str, NodePolicy] = field(default_factory=lambda: dict(DEFAULT_POLICIES))
    nodes: Mapping[str, NodePolicy] = field(default_factory=dict)

    def policy(self, label: str) -> NodePolicy:
        """The policy of the node with process label ``label`` (``agv_sim``,
        ``planner``, ``<leader>/planner``, ``<agv>/formation``)."""
        if label in self.nodes:
            return self.nodes[label]
        return self.kinds[_kind(label)]


def _kind(label: str) -> str:
    if label == "agv_sim":
        return "sim"
    return "planner" if label == "planner" or label.endswith("/planner") else "formation"


def _policy(raw, key: str, base: NodePolicy, kind: str) -> NodePolicy:
    if not isinstance(raw, Mapping):
        raise SupervisionError(f"{key}: must be a mapping such as {{policy: respawn}}, got {raw!r}")
    for k in raw:
        if k not in ("policy", "max_restarts", "backoff"):
            raise SupervisionError(f"{key}.{k}: unknown key; allowed keys are policy, max_restarts, backoff")
    policy = raw.get("policy", base.policy)
    if policy not in POLICIES:
        raise SupervisionError(f"{key}.policy: must be one of {', '.join(POLICIES)}, got {policy!r}")
    n = raw.get("max_restarts", base.max_restarts)
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise SupervisionError(f"{key}.max_restarts: must be an integer >= 0, got {n!r}")
    b = raw.get("backoff", base.backoff_s)
    if not isinstance(b, (int, float)) or isinstance(b, bool) or not 0.0 <= b <= MAX_BACKOFF_S:
        raise SupervisionError(f"{key}.backoff: must be a number of seconds in [0, {MAX_BACKOFF_S:g}], got {b!r}")
    return NodePolicy(policy, n, float(b))


def parse_supervision(raw, labels: list[str]) -> Supervision:
    """The ``supervision`` section (None: the defaults); ``labels`` are the
    fleet's node labels (:func:`agv_fleet.fleet.node_commands`), the only
    names ``nodes`` may use.

    Raises
    ------
    SupervisionError
        Naming the key at fault.
    """
    if raw is None:
        return Supervision()
    if not isinstance(raw, Mapping):
        raise SupervisionError(f"supervision: must be a mapping, got {raw!r}")
    kinds = dict(DEFAULT_POLICIES)
    nodes: dict[str, NodePolicy] = {}
    for key, value in raw.items():
        if key in kinds:
            kinds[key] = _policy(value, f"supervision.{key}", DEFAULT_POLICIES[key], key)
        elif key == "nodes":
            if not isinstance(value, Mapping):
                raise SupervisionError(f"supervision.nodes: must be a mapping of node labels, got {value!r}")
            for label, v in value.items():
                if label not in labels:
                    raise SupervisionError(f"supervision.nodes.{label}: no such node; the fleet's nodes are "
                                           f"{', '.join(labels)}")
                kind = _kind(label)
                nodes[label] = _policy(v, f"supervision.nodes.{label}", kinds.get(kind, DEFAULT_POLICIES[kind]), kind)
        else:
            raise SupervisionError(f"supervision.{key}: unknown key; allowed keys are formation, planner, sim, nodes")
    return Supervision(kinds, nodes)


class Supervisor:
    """Applies a :class:`Supervision` to a running
    :class:`agv_fleet.bringup.FleetProcessGroup`: call :meth:`check` from
    the loop that waits on the fleet.

    Parameters
    ----------
    group : FleetProcessGroup
    supervision : Supervision
    say : callable
        Where the log lines go.
    sim_time : callable, optional
        The current sim time (None when unknown), for the log lines.
    """

    def __init__(self, group, supervision: Supervision, say: Callable[[str], None],
                 sim_time: Callable[[], float | None] | None = None) -> None:
        self.group = group
        self.supervision = supervision
        self.say = say
        self.sim_time = sim_time or (lambda: None)
        self.restarts: dict[str, int] = {}
        self.events: list[dict] = []
        self._due: dict[str, float] = {}  # label -> monotonic time of its restart
        self._ignored: set[str] = set()

    def _event(self, label: str, what: str, code: int | None, text: str) -> None:
        t = self.sim_time()
        self.events.append({"node": label, "event": what, "exit_code": code,
                            "sim_time_s": None if t is None else round(float(t), 3), "wall_s": time.time()})
        when = f" at t={t:.2f} s" if t is not None else ""
        self.say(f"[supervisor] {label} {text}{when}")

    def check(self) -> str | None:
        """Handle the nodes that exited since the last call and restart those
        whose back-off is over. Returns why the fleet must stop, or None."""
        now = time.monotonic()
        for label, code in self.group.poll():
            if label in self._due or label in self._ignored:
                continue
            pol = self.supervision.policy(label)
            n = self.restarts.get(label, 0)
            if pol.policy == "ignore":
                self._ignored.add(label)
                self._event(label, "ignored", code, f"exited with code {code}; ignored (policy ignore)")
            elif pol.policy == "respawn" and n < pol.max_restarts:
                wait = min(MAX_BACKOFF_S, pol.backoff_s * 2.0 ** n)
                self._due[label] = now + wait
                self._event(label, "exit", code, f"exited with code {code}; restarting in {wait:g} s "
                            f"(restart {n + 1} of {pol.max_restarts})")
            else:
                why = (f"{label} exited with code {code} after {n} restarts (max_restarts {pol.max_restarts})"
                       if pol.policy == "respawn" else f"{label} exited with code {code} (policy stop-fleet)")
                self._event(label, "give-up", code, f"exited with code {code}; stopping the fleet")
                return why
        for label, due in list(self._due.items()):
            if now >= due:
                del self._due[label]
                self.group.respawn(label)
                self.restarts[label] = self.restarts.get(label, 0) + 1
                self._event(label, "restart", None, f"restarted (pid {self.group.pids[label]})")
        return None
