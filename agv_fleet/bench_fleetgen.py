"""The generated fleet of the fleet benches (``agv-fleet bench fleet`` and
``agv-fleet bench law``): a leader on an open map with its followers on a
grid behind it, and the formation node parameters the benches give them."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DT", "SPACING_M", "formation_params", "make_fleet"]

#: Control period of the benches' lock-step, seconds (20 Hz).
DT = 0.05
#: Grid spacing of the generated fleet's slots, metres.
SPACING_M = 1.5


def make_fleet(n: int, spacing_m: float = SPACING_M, origin=(0.0, 0.0)) -> dict:
    """A generated fleet of ``n`` AGVs for an open map.

    The leader ``agv1`` stands at ``origin`` facing +x. Followers fill a grid
    of slots behind it (``spacing_m`` apart; rows of ``ceil(sqrt(n))``
    lateral places rounded up to odd, nearest places first). Follower k listens to the one or
    two AGVs ranked before it that are nearest (a graph where information
    flows from the leader backwards: every follower hears one or two AGVs
    closer to the leader, so there is a spanning tree rooted at the leader
    and the in-degree is at most 2). Start poses are the slots (yaw 0).

    Returns
    -------
    dict
        ``agents`` (names), ``slots`` (n, 2), ``start`` (n, 3), ``edges``
        (``"receiver<-sender"`` strings), ``senders`` (per AGV, the list it
        listens to), ``leader``.
    """
    if n < 1:
        raise ValueError(f"a fleet needs at least one AGV, got n={n}")
    width = max(1, math.ceil(math.sqrt(n)))
    width += 1 - width % 2  # odd: the leader's place is in the middle of row 0
    lateral = np.arange(width) - (width - 1) / 2.0
    cand = [(-r * spacing_m, c * spacing_m) for r in range(n) for c in lateral]
    cand.sort(key=lambda p: (-p[0], abs(p[1]), -p[1]))
    cand.remove((0.0, 0.0))
    slots = np.array([(0.0, 0.0)] + cand[:n - 1], dtype=float).reshape(n, 2)
    names = [f"agv{i + 1}" for i in range(n)]
    senders: list[list[str]] = [[]]
    edges: list[str] = []
    for k in range(1, n):
        d = np.hypot(*(slots[:k] - slots[k]).T)
        near = [int(j) for j in np.argsort(d, kind="stable")[:2]]
        if len(near) == 2 and d[near[1]] > 1.5 * d[near[0]]:
            near = near[:1]
        senders.append([names[j] for j in near])
        edges += [f"{names[k]}<-{names[j]}" for j in near]
    start = np.column_stack([slots + np.asarray(origin, dtype=float), np.zeros(n)])
    return {"agents": names, "slots": slots, "start": start, "edges": edges, "senders": senders,
            "leader": names[0]}


def formation_params(fleet: dict, name: str, safety: bool = True) -> dict:
    """The formation node parameters of AGV ``name`` of a :func:`make_fleet` fleet
    (``safety``: its safety layer on), as the benches give them."""
    return {"safety": safety, "role": "leader" if name == fleet["leader"] else "follower",
            "agents": list(fleet["agents"]), "edges": list(fleet["edges"]),
            "slots": [float(v) for v in fleet["slots"].ravel()],
            "leader": fleet["leader"], "path_topic": "/leader_path", "rate_hz": 1.0 / DT,
            "epsilon": 0.1, "desired_speed": 0.6, "lookahead": 1.0, "odom_timeout_s": 0.5,
            "use_sim_time": True}
