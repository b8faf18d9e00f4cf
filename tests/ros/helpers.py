"""Small helpers for the ROS integration tests (see conftest.py for fixtures).

* :func:`spin_until` spins an executor until a predicate holds or a wall
  deadline passes (never a bare sleep).
* :class:`NodeProcess` runs ``python -m <module> --ros-args ...`` in its own
  process group with stdout/stderr captured to a file, and always kills it
  (a :class:`agv_fleet.processes.ChildProcess`).
* :func:`subprocess_env` is :func:`agv_fleet.processes.child_env`.
* :class:`FakeClock` publishes ``/clock`` from a test node.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence

from rclpy.executors import Executor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from agv_fleet.processes import REPO_ROOT, ChildProcess, child_env
from agv_ros.conversions import clock_msg
from agv_ros.qos import CLOCK

__all__ = ["REPO_ROOT", "FakeClock", "NodeProcess", "pid_alive", "proc_family", "proc_stat", "spin_until",
           "subprocess_env"]


def spin_until(executor: Executor, predicate: Callable[[], bool], timeout_s: float,
               step_s: float = 0.05) -> bool:
    """Spin ``executor`` until ``predicate()`` is true or ``timeout_s`` wall
    seconds pass; returns the predicate's last value."""
    deadline = time.monotonic() + timeout_s
    while True:
        if predicate():
            return True
        left = deadline - time.monotonic()
        if left <= 0.0:
            return bool(predicate())
        executor.spin_once(timeout_sec=min(step_s, left))


def subprocess_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """The test's environment (domain id, discovery range) with the repo on
    PYTHONPATH, plus ``extra`` (:func:`agv_fleet.processes.child_env`)."""
    return child_env(extra=extra)


class NodeProcess(ChildProcess):
    """A node (or any Python module) in a subprocess with its own process
    group, started at once (cwd: the repository).

    Parameters
    ----------
    module : str
        Module run as ``python -m module``.
    args : sequence of str
        Arguments after the module, e.g. ``["--ros-args", "-p", "x:=1"]``.
    log_path : path-like
        File receiving the process's stdout and stderr.
    env : dict, optional
        Extra environment variables (on top of :func:`subprocess_env`).
    """

    def __init__(self, module: str, args: Sequence[str], log_path, env: dict[str, str] | None = None) -> None:
        super().__init__([sys.executable, "-m", module, *args], env=subprocess_env(env), cwd=REPO_ROOT,
                         log_path=log_path, label=module)
        self.module = module
        self.start()


class FakeClock:
    """Publishes ``/clock`` from a test node: call :meth:`tick` for each step."""

    def __init__(self, node: Node, dt: float = 0.05, t0: float = 0.0) -> None:
        self.pub = node.create_publisher(Clock, "/clock", CLOCK)
        self.dt = float(dt)
        self.t = float(t0)

    def publish(self, t_s: float) -> None:
        """Publish time ``t_s`` (seconds) and remember it."""
        self.t = float(t_s)
        self.pub.publish(clock_msg(self.t))

    def tick(self) -> float:
        """Advance by ``dt`` and publish; returns the new time."""
        self.publish(self.t + self.dt)
        return self.t


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (from /proc)."""
    s = proc_stat(pid)
    return s is not None and s[2] != "Z"


def proc_stat(pid: int) -> tuple[int, int, str] | None:
    """(ppid, pgrp, state) of a process, None when gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            rest = f.read().rsplit(") ", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return None
    return int(rest[1]), int(rest[2]), rest[0]


def _processes() -> dict[int, tuple[int, int, str]]:
    """:func:`proc_stat` of every live (not zombie) process."""
    out = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            s = proc_stat(int(d))
            if s is not None and s[2] != "Z":
                out[int(d)] = s
    return out


def proc_family(roots: set[int]) -> set[int]:
    """``roots``, every process in their process groups, and all descendants."""
    procs = _processes()
    fam = {p for p, (_pp, pg, _s) in procs.items() if p in roots or pg in roots}
    grew = True
    while grew:
        kids = {p for p, (pp, _pg, _s) in procs.items() if pp in fam} - fam
        fam |= kids
        grew = bool(kids)
    return fam
