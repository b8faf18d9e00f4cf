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
from collections.abc import Mapping, Sequence
from typing import TextIO

from agv_fleet.discovery import DiscoveryError, fleet_discovery
from agv_fleet.fleet import FleetError, NodeSpec, load_fleet, node_commands
from agv_fleet.placement import PlacementError, add_placement_arguments, apply_launch_prefixes, select_nodes
from agv_fleet.processes import DEFAULT_GRACE_S, ProcessGroup, child_env
from agv_fleet.shm import clean_zombie_segments
from agv_fleet.supervision import Supervisor

__all__ = ["FleetProcessGroup", "fleet_env", "main"]


def fleet_env(domain_id: int | None = None, discovery_range: str | None = None,
              base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for fleet processes: :func:`agv_fleet.processes.child_env`
    of ``base`` (default ``os.environ``) with ``ROS_DOMAIN_ID`` (when given)
    and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (given, else the inherited value,
    else ``LOCALHOST``)."""
    return child_env(base, domain_id=domain_id, discovery_range=discovery_range)


class FleetProcessGroup(ProcessGroup):
    """Node processes started together and always stopped together.

    A :class:`agv_fleet.processes.ProcessGroup` of one
    :class:`~agv_fleet.processes.ChildProcess` per node spec, each line of
    output prefixed with ``[<label>]``.

    Parameters
    ----------
    specs : sequence of NodeSpec
        What to start (see :func:`agv_fleet.fleet.node_commands`).
    stream : text file, optional
        Where prefixed output lines go (default ``sys.stdout``); None to
        discard them (they still go to ``log_dir``).
    log_dir : path-like, optional
        When given, each node's raw output is also written to ``<label>.log``
        (``/`` of the label replaced by ``_``).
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
        super().__init__(grace_s=grace_s, log_dir=log_dir)
        self.specs = list(specs)
        self.stream = stream
        self._lock = threading.Lock()

    @property
    def procs(self) -> dict[str, subprocess.Popen]:
        """The ``subprocess.Popen`` of each started node, by label."""
        return {k: c.proc for k, c in self.children.items()}

    def start(self) -> FleetProcessGroup:
        """Start every process (each in a new session / process group)."""
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        try:
            for spec in self.specs:
                self.spawn(spec.name, spec.argv, env=spec.env,
                           on_line=self._printer(spec.name) if self.stream is not None else None)
        except BaseException:
            self.stop()
            raise
        return self

    def respawn(self, label: str) -> None:
        """Start the node ``label`` again with its restart command
        (:attr:`~agv_fleet.fleet.NodeSpec.restart_argv`, else its command; its
        log file is appended to); the exited process is reaped first."""
        spec = next(s for s in self.specs if s.name == label)
        self.children.pop(label).stop(grace_s=0.0)  # reaped, and nothing of its process group left
        self.spawn(label, spec.restart_argv or spec.argv, env=spec.env, append=True,
                   on_line=self._printer(label) if self.stream is not None else None)

    def _printer(self, label: str):
        def write(line: str) -> None:
            with self._lock:
                self.stream.write(f"[{label}] {line}\n")
                self.stream.flush()

        return write

    def __enter__(self) -> FleetProcessGroup:
        return self.start()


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
    ap.add_argument("--record", default=None, metavar="FILE.mcap",
                    help="record every topic to this MCAP file until the fleet stops (agv-fleet bag info, "
                         "Foxglove, ros2 bag)")
    ap.add_argument("--grace", type=float, default=DEFAULT_GRACE_S,
                    help=f"seconds between SIGTERM and SIGKILL on stop (default {DEFAULT_GRACE_S:g})")
    ap.add_argument("--only", default=None, metavar="PATTERNS",
                    help="start only these nodes (comma-separated labels or globs, e.g. 'agv_sim,planner' or "
                         "'agv[2-4]/formation'): the part of a fleet spread over several hosts that runs here "
                         "(msgs_doc/multihost.md)")
    add_placement_arguments(ap)
    ap.add_argument("--list-nodes", action="store_true", help="print the fleet's node labels and exit")
    return ap


class _Recording:
    """``--record``: a recorder node in this process, on the fleet's domain."""

    def __init__(self, fleet, path, env: dict) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions

        from agv_fleet.recording import fleet_recorder
        from agv_ros.runtime import make_executor
        from agv_ros.shm_ports import guard_zombie_ports

        for key in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DISCOVERY_SERVER"):  # the nodes' discovery, here too
            if env.get(key):
                os.environ[key] = env[key]
        self.ctx = Context()
        self.ports = guard_zombie_ports()  # before the participant (agv_ros.shm_ports)
        rclpy.init(context=self.ctx, domain_id=int(env.get("ROS_DOMAIN_ID") or 0),
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("agv_fleet_recorder", context=self.ctx, start_parameter_services=False)
        self.ex = make_executor("events", context=self.ctx)
        self.ex.add_node(self.node)
        self.rec = fleet_recorder(self.node, fleet, path)
        sys.stderr.write(f"agv-fleet up: recording every topic to {self.rec.path}\n")

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.05)
        self.rec.poll()

    def close(self) -> None:
        from agv_ros.runtime import shutdown_executor

        self.rec.close()
        shutdown_executor(self.ex, [self.node])
        self.ctx.try_shutdown()
        self.ports.close()
        n = sum(self.rec.counts.values())
        sys.stderr.write(f"agv-fleet up: recorded {n} messages on {len(self.rec.counts)} topics to {self.rec.path}\n")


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

    if ns.list_nodes:
        sys.stdout.write("\n".join(fleet.node_labels) + "\n")
        return 0

    tmp = None
    if ns.log_dir is None:
        tmp = tempfile.mkdtemp(prefix="agv-fleet-")
        workdir = pathlib.Path(tmp)
    else:
        workdir = pathlib.Path(ns.log_dir)
    env = fleet_env(ns.domain_id, ns.discovery_range)
    server = None
    try:
        if ns.discovery_server is not None:
            extra, server = fleet_discovery(ns.discovery_server, workdir / "discovery_server.log",
                                            lambda line: sys.stderr.write(f"agv-fleet up: {line}\n"))
            env.update(extra)
        specs = node_commands(fleet, workdir, env=env, odom_watchers=1 if ns.record else 0)
        if ns.only is not None:
            specs = select_nodes(specs, ns.only)
        specs = apply_launch_prefixes(specs, ns.launch_prefix)
    except (PlacementError, DiscoveryError) as exc:
        sys.stderr.write(f"agv-fleet up: {exc}\n")
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        return 2
    stop = threading.Event()
    received: list[int] = []

    def on_signal(signum, _frame):
        received.append(signum)
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rc = 0
    group = FleetProcessGroup(specs, stream=sys.stdout, log_dir=ns.log_dir, grace_s=ns.grace)
    rec = None
    supervisor = Supervisor(group, fleet.supervision, lambda line: sys.stderr.write(f"agv-fleet up: {line}\n"))
    try:
        removed = clean_zombie_segments()
        if removed:
            sys.stderr.write(f"agv-fleet up: removed {removed} Fast DDS shared-memory segment(s) left by killed "
                             f"processes\n")
        if server is not None:  # before the first client
            server.start()
        rec = _Recording(fleet, ns.record, env) if ns.record else None
        group.start()
        sys.stderr.write(f"agv-fleet up: started {len(group.procs)} nodes "
                         f"({', '.join(f'{k} pid {v}' for k, v in group.pids.items())}); Ctrl-C stops them\n")
        while not stop.is_set():
            if server is not None:
                server.check()
            why = supervisor.check()  # respawns, ignores or gives up by each node's policy
            if why:
                sys.stderr.write(f"agv-fleet up: {why}; stopping the fleet\n")
                rc = 1
                break
            if rec is not None:
                rec.spin(0.2)
            else:
                stop.wait(0.2)
        if received:
            sys.stderr.write(f"agv-fleet up: {signal.Signals(received[0]).name} received, stopping the fleet\n")
    except DiscoveryError as exc:
        sys.stderr.write(f"agv-fleet up: {exc}\n")
        rc = 2
    finally:
        codes = group.stop()
        if server is not None:
            server.stop()
        if rec is not None:
            rec.close()
        for s, h in old.items():
            signal.signal(s, h)
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    sys.stderr.write("agv-fleet up: stopped (" + ", ".join(
        f"{k}: {v}" + ("" if v == 0 or not group.children[k].stopped_cleanly() else " (stopped while it started)")
        for k, v in codes.items()) + ")\n")
    return rc


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
