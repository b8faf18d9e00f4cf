"""The simulator's lock-step barrier as a pure state machine: answers in,
step completion and dead-AGV verdicts out.

At every published step the barrier is opened (:meth:`LockstepBarrier.open`):
every live AGV is waited for. Each AGV's first command of the step is its
answer (:meth:`LockstepBarrier.answer`); the step is complete when every
waited-for AGV has answered. When the step is closed
(:meth:`LockstepBarrier.close`, at advance, complete or after the wall
time-out), an AGV that was waited for and did not answer has missed one
more step; one that answered has missed none. An AGV that misses
``dead_after_steps`` consecutive steps is dead: it is no longer waited for
(the fleet goes on without it) until its next command revives it.

The simulator node (:mod:`agv_ros.sim_node`) owns the wall clock and the
kinematics; this class owns only the bookkeeping, so it is unit-tested
without ROS.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agv_sim.errors import SimParameterError

__all__ = ["Answered", "LockstepBarrier"]


@dataclass(frozen=True)
class Answered:
    """What one command did to the barrier.

    Attributes
    ----------
    revived : bool
        The AGV was dead and is waited for again from the next step.
    completes : bool
        This answer was the last one the open step waited for.
    """

    revived: bool = False
    completes: bool = False


class LockstepBarrier:
    """Lock-step bookkeeping for ``n`` AGVs (see the module docstring).

    Parameters
    ----------
    n : int
        Number of AGVs (>= 1).
    dead_after_steps : int
        Consecutive missed steps that make an AGV dead (>= 1).

    Raises
    ------
    SimParameterError
        For ``n < 1`` or ``dead_after_steps < 1``.
    """

    def __init__(self, n: int, dead_after_steps: int) -> None:
        if int(n) < 1:
            raise SimParameterError(f"n must be >= 1, got {n!r}")
        self.n = int(n)
        self.dead_after_steps = dead_after_steps
        self.answered = np.zeros(self.n, dtype=bool)
        self.waited = np.zeros(self.n, dtype=bool)
        self.missed = np.zeros(self.n, dtype=np.int64)
        self.dead = np.zeros(self.n, dtype=bool)
        self.n_waiting = 0

    @property
    def dead_after_steps(self) -> int:
        """Consecutive missed steps that make an AGV dead (settable, >= 1)."""
        return self._dead_after

    @dead_after_steps.setter
    def dead_after_steps(self, value: int) -> None:
        if int(value) < 1:
            raise SimParameterError(f"dead_after_steps must be >= 1, got {value!r}")
        self._dead_after = int(value)

    @property
    def complete(self) -> bool:
        """Every AGV the open step waits for has answered."""
        return self.n_waiting == 0

    def open(self) -> None:
        """A new step was published: wait for every live AGV."""
        self.answered[:] = False
        np.logical_not(self.dead, out=self.waited)
        self.n_waiting = int(self.waited.sum())

    def answer(self, i: int) -> Answered:
        """AGV ``i`` sent a command."""
        revived = bool(self.dead[i])
        if revived:
            self.dead[i] = False
            self.missed[i] = 0
        if self.answered[i]:
            return Answered(revived, False)
        self.answered[i] = True
        completes = False
        if self.waited[i]:
            self.n_waiting -= 1
            completes = self.n_waiting == 0
        return Answered(revived, completes)

    def missing(self) -> np.ndarray:
        """Indices of the AGVs the open step still waits for."""
        return np.flatnonzero(self.waited & ~self.answered)

    def close(self) -> np.ndarray:
        """The open step ends (the simulator advances): count misses and
        return the indices of the AGVs that became dead now."""
        missed = self.waited & ~self.answered
        self.missed[missed] += 1
        self.missed[self.answered] = 0
        newly = missed & (self.missed >= self._dead_after) & ~self.dead
        self.dead |= newly
        return np.flatnonzero(newly)
