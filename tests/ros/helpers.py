"""Small helpers for the ROS integration tests (see conftest.py for fixtures).

* :func:`spin_until` spins an executor until a predicate holds or a wall
  deadline passes (never a bare sleep).
* :class:`NodeProcess` runs ``python -m <module> --ros-args ...`` in its own
  process group with stdout/stderr captured to a file, and always kills it.
* :class:`FakeClock` publishes ``/clock`` from a test node.
"""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

from rclpy.executors import Executor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from agv_ros.conversions import clock_msg
from agv_ros.qos import CLOCK

#: Repository root (holds the packages); subprocesses get it on PYTHONPATH.
REPO_ROOT = pathlib.Path(__file__).resolve().parents[2]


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
    PYTHONPATH, plus ``extra``."""
    env = dict(os.environ)
    parts = [str(REPO_ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(parts))
    env["PYTHONUNBUFFERED"] = "1"
    if extra:
        env.update(extra)
    return env


class NodeProcess:
    """A node (or any Python module) in a subprocess with its own process group.

    Parameters
    ----------
    module : str
        Module run as ``python -m module``.
    args : sequence of str
        Arguments after the module, e.g. ``["--ros-args", "-p", "x:=1"]``.
    log_path : path-like
        File receiving the process's stdout and stderr.
    env : dict, optional
        Extra environment variables.
    """

    def __init__(self, module: str, args: Sequence[str], log_path, env: dict[str, str] | None = None) -> None:
        self.module = module
        self.argv = [sys.executable, "-m", module, *args]
        self.log_path = pathlib.Path(log_path)
        self._log = open(self.log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(
            self.argv, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            env=subprocess_env(env), cwd=str(REPO_ROOT), start_new_session=True,
        )

    @property
    def pid(self) -> int:
        """Process id (also the process group id)."""
        return self.proc.pid

    def output(self) -> str:
        """Everything the process wrote so far."""
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait(self, timeout_s: float) -> int:
        """Wait for exit; returns the exit code (raises TimeoutExpired)."""
        return self.proc.wait(timeout=timeout_s)

    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process group (ignored once it is gone)."""
        try:
            os.killpg(self.proc.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGTERM the group, SIGKILL after ``grace_s``; returns the exit code."""
        if self.proc.poll() is None:
            self.signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        self.signal(signal.SIGKILL)  # also reaps stragglers left in the group
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        self._log.close()
        return self.proc.returncode

    def describe(self) -> str:
        """Command, exit status and output, for assertion messages."""
        return (f"$ {' '.join(self.argv)}\n(exit {self.proc.poll()})\n"
                f"---- output ----\n{self.output()[-4000:]}")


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
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(") ", 1)[1][0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False
