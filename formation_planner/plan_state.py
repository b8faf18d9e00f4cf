"""The planner's last published path on disk, so that a restarted planner
publishes the same path again instead of planning a new one from wherever
the leader stands (numpy and the standard library only).

Why not plan again: a path planned from the leader's pose in mid-run starts
inside the inflated obstacles whenever the leader is near a shelf or near
its goal, and leaving and re-entering the inflation can make it several
metres long for a leader standing 0.3 m from its goal; the formation then
follows a different path (a new path key, progress from zero) for nothing.
The saved path is the one every node still holds.

A state file is one JSON object (:data:`VERSION` 1): the map and leader it
was planned for, the goal ``[x, y]`` or ``[x, y, yaw]``, where that goal
came from (``goal parameter``, ``goal_pose``, ``blocked``), the path's
points ``[[x, y], ...]``, the start and end yaws written in the message
(or null), its stamp (sim seconds) and length. It is replaced atomically
(written to a temporary file in the same directory, then renamed), so a
process killed while writing leaves the previous state whole.
"""

from __future__ import annotations

import json
import math
import os
import pathlib
import tempfile
from dataclasses import dataclass

import numpy as np

__all__ = ["VERSION", "PlanStateError", "SavedPlan", "load_plan", "save_plan"]

#: Format version of the state file.
VERSION = 1


class PlanStateError(ValueError):
    """A planner state file cannot be read or does not describe a path."""


@dataclass(frozen=True)
class SavedPlan:
    """A path as the planner published it.

    Attributes
    ----------
    map_yaml, leader : str
        The planner's ``map_yaml`` and ``leader`` parameters when it planned.
    goal : tuple of float
        ``(x, y)`` or ``(x, y, yaw)``.
    source : str
        Where the goal came from.
    points : ndarray, shape (P, 2)
        The path's positions, P >= 1.
    start_yaw, end_yaw : float or None
        The yaws the message's first and last poses were given.
    stamp_s : float
        The message's stamp, seconds.
    length_m : float
        The path's length.
    """

    map_yaml: str
    leader: str
    goal: tuple[float, ...]
    source: str
    points: np.ndarray
    start_yaw: float | None
    end_yaw: float | None
    stamp_s: float
    length_m: float


def save_plan(path: str | os.PathLike, plan: SavedPlan) -> None:
    """Replace the state file ``path`` by ``plan`` (atomically)."""
    p = pathlib.Path(path)
    doc = {"version": VERSION, "map_yaml": plan.map_yaml, "leader": plan.leader,
           "goal": [float(v) for v in plan.goal], "source": plan.source,
           "points": np.asarray(plan.points, dtype=float).tolist(),
           "start_yaw": None if plan.start_yaw is None else float(plan.start_yaw),
           "end_yaw": None if plan.end_yaw is None else float(plan.end_yaw),
           "stamp_s": float(plan.stamp_s), "length_m": float(plan.length_m)}
    fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp", dir=p.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(doc, f)  # floats are written by repr: they read back exactly
        os.replace(tmp, p)
    except BaseException:
        pathlib.Path(tmp).unlink(missing_ok=True)
        raise


def load_plan(path: str | os.PathLike) -> SavedPlan | None:
    """The plan in state file ``path``; None when there is no file.

    Raises
    ------
    PlanStateError
        When the file cannot be read or is not a version-1 plan with finite
        values.
    """
    p = pathlib.Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise PlanStateError(f"{p}: cannot be read ({exc.strerror or exc})") from None
    try:
        doc = json.loads(text)
        if not isinstance(doc, dict) or doc.get("version") != VERSION:
            raise PlanStateError(f"{p}: not a version-{VERSION} planner state")
        points = np.asarray(doc["points"], dtype=float)
        goal = tuple(float(v) for v in doc["goal"])
        yaws = [None if doc[k] is None else float(doc[k]) for k in ("start_yaw", "end_yaw")]
        plan = SavedPlan(map_yaml=str(doc["map_yaml"]), leader=str(doc["leader"]), goal=goal,
                         source=str(doc["source"]), points=points, start_yaw=yaws[0], end_yaw=yaws[1],
                         stamp_s=float(doc["stamp_s"]), length_m=float(doc["length_m"]))
    except PlanStateError:
        raise
    except (ValueError, KeyError, TypeError) as exc:
        raise PlanStateError(f"{p}: not a planner state ({type(exc).__name__}: {exc})") from None
    values = [*goal, plan.stamp_s, plan.length_m, *(y for y in yaws if y is not None)]
    if points.ndim != 2 or points.shape[0] < 1 or points.shape[1] != 2 or len(goal) not in (2, 3) \
            or not np.all(np.isfinite(points)) or not all(math.isfinite(v) for v in values):
        raise PlanStateError(f"{p}: the saved path or goal is malformed or not finite")
    return plan
