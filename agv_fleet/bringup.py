"""``agv-fleet up FLEET.yaml``: start every node of a fleet, each in its own process.

The fleet file is validated first (nothing starts if it is invalid). Every
node runs in its own process group; each line it prints is prefixed with
``[<label>]`` (``[agv2/formation]``, ``[planner]``, ``[agv_sim]``). Ctrl-C or
SIGTERM stops them all (SIGTERM, then SIGKILL after a grace period); when one
node exits on its own, the others are stopped too, the exit code of the one
that died is reported and ``up`` returns 1.

:class:`FleetProcessGroup` is the reusable part (the demo uses it).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from typing import TextIO

from agv_fleet.fleet import FleetError, NodeSpec, load_fleet, node_commands

__all__ = ["FleetProcessGroup", "fleet_env", "main"]

#: Seconds between SIGTERM and SIGKILL when stopping.
DEFAULT_GRACE_S = 5.0


def fleet_env(domain_id: int | None = None, discovery_range: str | None = None,
              base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for fleet processes: ``base`` (default ``os.environ``) with
    ``ROS_DOMAIN_ID`` (when given) and ``ROS_AUTOMATIC_DISCOVERY_RANGE``
    (given, else the inherited value, else ``LOCALHOST``)."""
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if discovery_range is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    else:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


class FleetProcessGroup:
    """Node processes started together and always stopped together.

    Parameters
    ----------
    specs : sequence of NodeSpec
        What to start (see :func:`agv_fleet.fleet.node_commands`).
    stream : text file, optional
        Where prefixed output lines go (default ``sys.stdout``); None to
        discard them (they still go to ``log_dir``).
    log_dir : path-like, optional
        When given, each node's raw output is also written to ``<label>.log``.
    grace_s : float
        Seconds between SIGTERM and SIGKILL in :meth:`stop`.

    Examples
    --------
    >>> with FleetProcessGroup(node_commands(fleet, workdir)) as group:  # doctest: +SKIP
    ...     while not group.poll():
    ...         time.sleep(0.5)
    """

    def __init__(self, specs: Sequence[NodeSpec], stream: TextIO | None = sys.stdout,
                 log_dir=None, grace_s: float = DEFAULT_GRACE_S) -> None:
        self.specs = list(specs)
        self.stream = stream
        self.log_dir = pathlib.Path(log_dir) if log_dir is not None else None
        self.grace_s = float(grace_s)
        self.procs: dict[str, subprocess.Popen] = {}
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self._stopping = False

    # ------------------------------------------------------------ start
    def start(self) -> FleetProcessGroup:
        """Start every process (each in a new session / process group)."""
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for spec in self.specs:
                proc = subprocess.Popen(
                    spec.argv, env=spec.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                    stderr=subprocess.STDOUT, start_new_session=True,
                )
                self.procs[spec.name] = proc
                t = threading.Thread(target=self._pump, args=(spec.name, proc), daemon=True,
                                     name=f"out-{spec.name}")
                t.start()
                self._threads.append(t)
        except BaseException:
            self.stop()
            raise
        return self

    def _pump(self, label: str, proc: subprocess.Popen) -> None:
        log = None
        if self.log_dir is not None:
            log = open(self.log_dir / f"{label.replace('/', '_')}.log", "wb")  # noqa: SIM115
        try:
            for raw in iter(proc.stdout.readline, b""):
                if log is not None:
                    log.write(raw)
                    log.flush()
                if self.stream is not None:
                    line = raw.decode("utf-8", errors="replace").rstrip("\n")
                    with self._lock:
                        self.stream.write(f"[{label}] {line}\n")
                        self.stream.flush()
        except (OSError, ValueError):
            pass
        finally:
            proc.stdout.close()
            if log is not None:
                log.close()

    # ------------------------------------------------------------ state
    @property
    def pids(self) -> dict[str, int]:
        """Process id (= process group id) of each node, by label."""
        return {k: p.pid for k, p in self.procs.items()}

    def poll(self) -> list[tuple[str, int]]:
        """``(label, exit code)`` of every process that has exited (empty while all run)."""
        return [(k, p.returncode) for k, p in self.procs.items() if p.poll() is not None]

    def running(self) -> bool:
        """Whether every process is still alive."""
        return bool(self.procs) and not self.poll()

    # ------------------------------------------------------------ stop
    @staticmethod
    def _killpg(proc: subprocess.Popen, sig: int) -> None:
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, grace_s: float | None = None) -> dict[str, int | None]:
        """SIGTERM every process group, SIGKILL what is left after ``grace_s``.

        Returns
        -------
        dict
            Exit code of each process by label (negative: killed by that signal).
        """
        grace = self.grace_s if grace_s is None else float(grace_s)
        self._stopping = True
        for p in self.procs.values():
            if p.poll() is None:
                self._killpg(p, signal.SIGTERM)
        deadline = time.monotonic() + grace
        for p in self.procs.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self.procs.values():
            self._killpg(p, signal.SIGKILL)  # the group too: no grandchild outlives us
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:  # pragma: no cover - unkillable process
                pass
        for t in self._threads:
            t.join(timeout=2.0)
        return {k: p.returncode for k, p in self.procs.items()}

    def __enter__(self) -> FleetProcessGroup:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------ CLI
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="agv-fleet up", description=__doc__.splitlines()[0])
    ap.add_argument("fleet", help="fleet YAML file (see agv_fleet/fleet.py)")
    ap.add_argument("--domain-id", type=int, default=None,
                    help="ROS_DOMAIN_ID for every node (default: inherited)")
    ap.add_argument("--discovery-range", default=None,
                    choices=("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT"),
                    help="ROS_AUTOMATIC_DISCOVERY_RANGE (default: inherited, else LOCALHOST)")
    ap.add_argument("--log-dir", default=None,
                    help="write each node's output and parameter file here (default: a temporary directory)")
    ap.add_argument("--grace", type=float, default=DEFAULT_GRACE_S,
                    help=f"seconds between SIGTERM and SIGKILL on stop (default {DEFAULT_GRACE_S:g})")
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``agv-fleet up``; returns the exit code (0 after Ctrl-C,
    1 when a node died, 2 for an invalid fleet or arguments)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["up"]:
        args = args[1:]
    ns = _parser().parse_args(args)
    if ns.domain_id is not None and not 0 <= ns.domain_id <= 232:
        sys.stderr.write(f"agv-fleet up: --domain-id must be in 0..232, got {ns.domain_id}\n")
        return 2
    try:
        fleet = load_fleet(ns.fleet)
    except FleetError as exc:
        sys.stderr.write(f"agv-fleet up: invalid fleet: {exc}\n")
        return 2

    tmp = None
    if ns.log_dir is None:
        tmp = tempfile.mkdtemp(prefix="agv-fleet-")
        workdir = pathlib.Path(tmp)
    else:
        workdir = pathlib.Path(ns.log_dir)
    stop = threading.Event()
    received: list[int] = []

    def on_signal(signum, _frame):
        received.append(signum)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rc = 0
    group = FleetProcessGroup(
        node_commands(fleet, workdir, env=fleet_env(ns.domain_id, ns.discovery_range)),
        stream=sys.stdout, log_dir=ns.log_dir, grace_s=ns.grace,
    )
    try:
        group.start()
        sys.stderr.write(f"agv-fleet up: started {len(group.procs)} nodes "
                         f"({', '.join(f'{k} pid {v}' for k, v in group.pids.items())}); Ctrl-C stops them\n")
        while not stop.is_set():
            dead = group.poll()
            if dead:
                for label, code in dead:
                    sys.stderr.write(f"agv-fleet up: node {label} exited unexpectedly with code {code}; "
                                     "stopping the fleet\n")
                rc = 1
                break
            stop.wait(0.2)
        if received:
            sys.stderr.write(f"agv-fleet up: {signal.Signals(received[0]).name} received, stopping the fleet\n")
    finally:
        codes = group.stop()
        for s, h in old.items():
            signal.signal(s, h)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    sys.stderr.write("agv-fleet up: stopped (" + ", ".join(f"{k}: {v}" for k, v in codes.items()) + ")\n")
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
