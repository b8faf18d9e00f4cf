"""The simulator's state on disk, so that a restarted simulator goes on from
the last state it published instead of the start poses (numpy and the
standard library only).

A state file is one small JSON object (format :data:`FORMAT`): the sim
time, the step count, the AGV and parked names, and per disc its pose
``[x, y, yaw]``, velocity ``[v, omega]`` (what its odometry reported) and
whether a collision stopped it. :func:`write_state` replaces the file
atomically (a temporary file in the same folder, then ``os.replace``), so
a process killed mid-write leaves the previous state, never half a file.
The simulator node writes it *before* it publishes a step: no node ever
holds a step that the file does not have, so a restarted simulator never
sends the clock backwards.

What a state file does not hold (lost in a restart): the commands of the
step in flight (every AGV brakes until its node answers the restarted
simulator), the lock-step bookkeeping (dead AGVs are waited for again),
the collision list (its count is kept), and the scan noise generator's
position (the restarted one is seeded again from ``scan_seed``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from agv_sim.errors import SimParameterError

__all__ = ["FORMAT", "SavedState", "StateFileError", "read_state", "write_state"]

#: The ``format`` field of a state file.
FORMAT = "agv_sim state 1"


class StateFileError(SimParameterError):
    """A state file is missing a field, malformed, or does not fit the fleet
    (a ``ValueError``); the message names the file and the field."""


@dataclass(frozen=True)
class SavedState:
    """One state file's content (arrays of the AGVs, then the parked discs)."""

    t_s: float
    n_steps: int
    agents: tuple[str, ...]
    parked: tuple[str, ...]
    pose: np.ndarray
    vel: np.ndarray
    stopped: np.ndarray
    n_collisions: int


def write_state(path: str | os.PathLike, state: SavedState) -> None:
    """Write ``state`` to ``path`` atomically (see the module text)."""
    path = os.fspath(path)
    doc = {"format": FORMAT, "t_s": float(state.t_s), "n_steps": int(state.n_steps),
           "agents": list(state.agents), "parked": list(state.parked),
           "pose": np.asarray(state.pose, dtype=float).tolist(), "vel": np.asarray(state.vel, dtype=float).tolist(),
           "stopped": [bool(s) for s in np.asarray(state.stopped)], "n_collisions": int(state.n_collisions)}
    folder = os.path.dirname(path) or "."
    fd, tmp = tempfile.mkstemp(prefix=".agv_sim_state.", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(doc, f, separators=(",", ":"))
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_state(path: str | os.PathLike, agents: list[str] | tuple[str, ...],
               parked: list[str] | tuple[str, ...] = ()) -> SavedState:
    """Read a state file and check that it belongs to this fleet.

    Parameters
    ----------
    path : path-like
        The file :func:`write_state` wrote.
    agents, parked : sequence of str
        The simulator's AGV and parked names; the file must name the same,
        in the same order.

    Returns
    -------
    SavedState

    Raises
    ------
    StateFileError
        When the file cannot be read or parsed, a field is missing or of the
        wrong shape, a number is not finite, or the names differ.
    """
    path = os.fspath(path)
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except OSError as exc:
        raise StateFileError(f"state file {path}: cannot be read ({exc.strerror or exc})") from None
    except ValueError as exc:
        raise StateFileError(f"state file {path}: not JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise StateFileError(f"state file {path}: format must be {FORMAT!r}, got {got!r}")
    for key, want in (("agents", list(agents)), ("parked", list(parked))):
        if doc.get(key) != want:
            raise StateFileError(f"state file {path}: {key} {doc.get(key)!r} are not this simulator's {want!r}")
    n = len(agents) + len(parked)

    def array(key: str, cols: int | None, dtype) -> np.ndarray:
        try:
            raw = doc[key]
            if dtype is bool and not (isinstance(raw, list) and all(isinstance(b, bool) for b in raw)):
                raise TypeError
            a = np.asarray(raw, dtype=dtype)
        except KeyError:
            raise StateFileError(f"state file {path}: no field {key!r}") from None
        except (TypeError, ValueError):
            what = "true/false values" if dtype is bool else "numbers"
            raise StateFileError(f"state file {path}: {key} is not an array of {what}") from None
        shape = (n,) if cols is None else (n, cols)
        if a.shape != shape:
            raise StateFileError(f"state file {path}: {key} must have shape {shape}, got {a.shape}")
        if dtype is float and not np.all(np.isfinite(a)):
            raise StateFileError(f"state file {path}: {key} holds a value that is not finite")
        return a

    pose, vel = array("pose", 3, float), array("vel", 2, float)
    stopped = array("stopped", None, bool)
    t_s, steps, cols = doc.get("t_s"), doc.get("n_steps"), doc.get("n_collisions", 0)
    if not isinstance(t_s, (int, float)) or isinstance(t_s, bool) or not math.isfinite(t_s) or t_s < 0:
        raise StateFileError(f"state file {path}: t_s must be a finite number >= 0, got {t_s!r}")
    for key, value in (("n_steps", steps), ("n_collisions", cols)):
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise StateFileError(f"state file {path}: {key} must be an integer >= 0, got {value!r}")
    return SavedState(float(t_s), steps, tuple(agents), tuple(parked), pose, vel, stopped, cols)
