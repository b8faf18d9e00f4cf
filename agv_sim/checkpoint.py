"""The simulator's state on disk, so that a restarted simulator goes on from
the last state it published instead of the start poses (numpy and the
standard library only).

A state file holds the AGV and parked names (written once, when the file
is created) and two *slots*, each a complete state: the sim time, the
step count, the collision count, and per disc its pose ``[x, y, yaw]``,
velocity ``[v, omega]`` (what its odometry reported) and whether a
collision stopped it. :class:`StateWriter` maps the file into memory and
writes step ``k`` into slot ``k % 2`` between two copies of ``k`` (its
first and last field), so a process killed mid-write leaves a torn slot
whose copies differ and the other slot intact; :func:`read_state` takes the
complete slot with the higher ``k``. Writing is a few numpy copies into
the page cache, no system call (measured by ``agv-fleet bench sim``): the
simulator node writes every step *before* it publishes it, so no node ever
holds a step that the file does not have, and a restarted simulator never
sends the clock backwards. (A power cut may lose what the page cache had
not written back; a killed process does not.)

What a state file does not hold (lost in a restart): the commands of the
step in flight (every AGV brakes until its node answers the restarted
simulator), the lock-step bookkeeping (dead AGVs are waited for again),
the collision list (its count is kept), and the scan noise generator's
position (the restarted one is seeded again from ``scan_seed``).
"""

from __future__ import annotations

import json
import math
import mmap
import os
from dataclasses import dataclass

import numpy as np

from agv_sim.errors import SimParameterError

__all__ = ["MAGIC", "SavedState", "StateFileError", "StateWriter", "read_state", "write_state"]

#: The first 8 bytes of a state file (format version 1).
MAGIC = b"AGVSIM\x00\x01"


class StateFileError(SimParameterError):
    """A state file cannot be read, is malformed, or does not fit the fleet
    (a ``ValueError``); the message names the file and what is wrong."""


@dataclass(frozen=True)
class SavedState:
    """One complete state (arrays of the AGVs, then the parked discs)."""

    t_s: float
    n_steps: int
    agents: tuple[str, ...]
    parked: tuple[str, ...]
    pose: np.ndarray
    vel: np.ndarray
    stopped: np.ndarray
    n_collisions: int


def _slot_dtype(n: int) -> np.dtype:
    return np.dtype([("seq0", "<i8"), ("t_s", "<f8"), ("n_steps", "<i8"), ("n_collisions", "<i8"),
                     ("pose", "<f8", (n, 3)), ("vel", "<f8", (n, 2)), ("stopped", "u1", (n,)),
                     ("seq1", "<i8")], align=True)


def _header(agents, parked) -> bytes:
    names = json.dumps({"agents": list(agents), "parked": list(parked)}, separators=(",", ":")).encode()
    body = MAGIC + len(names).to_bytes(8, "little") + names
    return body + b"\0" * (-len(body) % 8)


class StateWriter:
    """Writes the simulator's state to ``path`` each step (see the module text).

    Creating it replaces any file at ``path`` with one holding no complete
    state yet.

    Parameters
    ----------
    path : path-like
    agents, parked : sequence of str
        The simulator's AGV and parked names (fixed for the file's life).
    """

    def __init__(self, path: str | os.PathLike, agents, parked=()) -> None:
        self.path = os.fspath(path)
        self.n = len(agents) + len(parked)
        head = _header(agents, parked)
        dtype = _slot_dtype(self.n)
        size = len(head) + 2 * dtype.itemsize
        tmp = self.path + ".new"
        with open(tmp, "wb") as f:  # complete before it takes the name: a reader never sees half a header
            f.write(head + b"\0" * (size - len(head)))
        os.replace(tmp, self.path)
        fd = os.open(self.path, os.O_RDWR | os.O_CLOEXEC)
        try:
            self._mm = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        self._slots = np.ndarray((2,), dtype=dtype, buffer=self._mm, offset=len(head))
        self._seq = 0

    def write(self, t_s: float, n_steps: int, pose, vel, stopped, n_collisions: int) -> None:
        """Write one complete state into the older slot."""
        self._seq += 1
        s = self._slots[self._seq % 2]
        s["seq0"] = self._seq  # first: a torn slot has seq0 != seq1
        s["t_s"] = t_s
        s["n_steps"] = n_steps
        s["n_collisions"] = n_collisions
        s["pose"] = pose
        s["vel"] = vel
        s["stopped"] = stopped
        s["seq1"] = self._seq  # last

    def close(self) -> None:
        """Unmap the file (it stays on disk with its last state)."""
        if self._mm is not None:
            del self._slots
            self._mm.close()
            self._mm = None


def write_state(path: str | os.PathLike, state: SavedState) -> None:
    """Create a state file at ``path`` holding ``state`` (tests, tools)."""
    w = StateWriter(path, state.agents, state.parked)
    try:
        w.write(state.t_s, state.n_steps, state.pose, state.vel, state.stopped, state.n_collisions)
    finally:
        w.close()


def read_state(path: str | os.PathLike, agents, parked=()) -> SavedState | None:
    """The newest complete state of a state file, checked against the fleet.

    Parameters
    ----------
    path : path-like
        A file :class:`StateWriter` wrote.
    agents, parked : sequence of str
        The simulator's AGV and parked names; the file must name the same,
        in the same order.

    Returns
    -------
    SavedState or None
        None when the file holds no complete state (the simulator died
        before its first step was written).

    Raises
    ------
    StateFileError
        When the file cannot be read, is not a state file, is truncated,
        names other AGVs, or its state holds a value that is not finite.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise StateFileError(f"state file {path}: cannot be read ({exc.strerror or exc})") from None
    if data[:8] != MAGIC:
        raise StateFileError(f"state file {path}: not an agv_sim state file (version 1)")
    size = int.from_bytes(data[8:16], "little")
    try:
        names = json.loads(data[16:16 + size].decode())
    except ValueError:
        raise StateFileError(f"state file {path}: its names header is damaged") from None
    for key, want in (("agents", list(agents)), ("parked", list(parked))):
        if names.get(key) != want:
            raise StateFileError(f"state file {path}: {key} {names.get(key)!r} are not this simulator's {want!r}")
    n = len(agents) + len(parked)
    offset = len(_header(agents, parked))
    dtype = _slot_dtype(n)
    if len(data) != offset + 2 * dtype.itemsize:
        raise StateFileError(f"state file {path}: {len(data)} bytes, expected {offset + 2 * dtype.itemsize}")
    slots = np.frombuffer(data, dtype=dtype, count=2, offset=offset)
    complete = [s for s in slots if s["seq0"] == s["seq1"] and s["seq0"] > 0]
    if not complete:
        return None
    s = max(complete, key=lambda s: int(s["seq0"]))
    t_s = float(s["t_s"])
    finite = np.all(np.isfinite(s["pose"])) and np.all(np.isfinite(s["vel"]))
    if not (math.isfinite(t_s) and t_s >= 0.0 and finite):
        raise StateFileError(f"state file {path}: its state holds a value that is not finite (or t_s < 0)")
    return SavedState(t_s, int(s["n_steps"]), tuple(agents), tuple(parked), s["pose"].copy(), s["vel"].copy(),
                      s["stopped"].astype(bool), int(s["n_collisions"]))
