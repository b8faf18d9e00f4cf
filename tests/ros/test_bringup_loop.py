"""Case 12: bring-up and shutdown in a loop (default 15 rounds; set
``AGV_BRINGUP_LOOPS`` to change it), and a running fleet stopped at random
moments (default 20; ``AGV_STOP_ROUNDS``).

Each round starts a tiny fleet (simulator, planner, one leader formation
node; every node its own process group, as ``agv-fleet up`` does with
:class:`agv_fleet.bringup.FleetProcessGroup`), waits until the simulator has
seen every AGV and the planner has published its path, then stops the group
(SIGTERM, SIGKILL only after the grace period) and checks, by scanning
``/proc`` (no psutil):

* no hang: every round finishes within its deadline and every node exits by
  SIGTERM (exit code 0, so SIGKILL was never needed); a node that reached
  its stop deadline (:data:`agv_ros.signals.STOP_LIMIT_S`, a forced exit 0
  with one stderr line) is reported as a warning, not hidden;
* no orphan: no process of the nodes' process groups, and no child of
  theirs, is left;
* no leaked shared memory: every ``/dev/shm`` file the nodes had mapped
  (Fast DDS ``fastrtps_*`` segments) is gone, apart from the per-port
  segments ``fastrtps_port*`` that Fast DDS shares between all participants
  of a domain on the host (checked separately: they are not left behind by
  us if no other participant of the test's domain uses them).

Marked ``slow`` (runs by default; ``-m "not slow"`` skips it).
"""

from __future__ import annotations

import io
import os
import pathlib
import threading
import time
import warnings

import pytest
import yaml

from agv_common.grid import GridMap
from agv_fleet.bringup import FleetProcessGroup
from agv_fleet.fleet import load_fleet, node_commands
from formation_planner.maps import write_nav2_map

from .helpers import pid_alive
from .helpers import proc_family as _family

LOOPS = int(os.environ.get("AGV_BRINGUP_LOOPS", "15"))
ROUND_DEADLINE_S = 30.0
#: /dev/shm names of Fast DDS (shared-memory transport and data-sharing); others (e.g. LTTng's
#: per-user ``lttng-ust-wait-*``, kept by design) are not ours to judge
DDS_SHM_PREFIXES = ("fastrtps_", "fast_datasharing", "sem.fastrtps_")

pytestmark = pytest.mark.slow

#: The stderr line of a node that reached its stop deadline (agv_ros.signals).
FORCED_EXIT = "exiting without finishing the teardown"


def _report_forced_exits(lines: list[str]) -> None:
    """Warn (shown in pytest's summary) about nodes that reached their stop
    deadline: a clean exit 0, but a teardown that hung."""
    if lines:
        warnings.warn(f"{len(lines)} forced exit(s) at the stop deadline: " + " | ".join(lines[:5]), stacklevel=2)


class _Stream(io.TextIOBase):
    """Thread-safe sink for the group's prefixed output, with a change event."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.changed = threading.Event()

    def write(self, s: str) -> int:
        self.lines.append(s)
        self.changed.set()
        return len(s)

    def text(self) -> str:
        return "".join(self.lines)


def _shm_files(pids: set[int]) -> set[str]:
    files = set()
    for pid in pids:
        try:
            with open(f"/proc/{pid}/maps") as f:
                for line in f:
                    i = line.find("/dev/shm/")
                    if i >= 0 and line[i + 9:].startswith(DDS_SHM_PREFIXES):
                        files.add(line[i:].strip().removesuffix(" (deleted)"))
        except (FileNotFoundError, PermissionError):
            pass
    return files


def _mapped_by_anyone(path: str) -> bool:
    """Whether any live process has ``path`` mapped."""
    pids = [int(d) for d in os.listdir("/proc") if d.isdigit()]
    return bool(_shm_files(set(pids)) & {path})


def _tiny_fleet(tmp_path: pathlib.Path) -> pathlib.Path:
    write_nav2_map(GridMap.from_rows(["." * 8] * 8), tmp_path / "tiny.yaml")
    doc = {"map": "tiny.yaml", "planner": {"planner": "astar"},
           "sim": {"wait_for_agents": 20.0, "lockstep_timeout": 0.5},
           "agvs": [{"name": "agv1", "role": "leader", "start": [1.5, 1.5, 0.0], "goal": [6.5, 6.5]}]}
    p = tmp_path / "tiny_fleet.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


def test_bringup_shutdown_loop_leaves_nothing_behind(tmp_path):
    fleet = load_fleet(_tiny_fleet(tmp_path))
    specs = node_commands(fleet, tmp_path / "params")
    shm_before = set(os.listdir("/dev/shm"))
    t0 = time.monotonic()
    all_shm: set[str] = set()
    worst = 0.0
    forced: list[str] = []
    for k in range(LOOPS):
        stream = _Stream()
        r0 = time.monotonic()
        group = FleetProcessGroup(specs, stream=stream, grace_s=5.0).start()
        try:
            deadline = r0 + ROUND_DEADLINE_S

            def up(text: str) -> bool:
                return "every AGV is connected" in text and "astar: path of" in text

            while not up(stream.text()) and time.monotonic() < deadline and group.running():
                stream.changed.wait(0.2)
                stream.changed.clear()
            assert up(stream.text()), f"round {k}: fleet not up\n{stream.text()[-3000:]}"
            roots = set(group.pids.values())
            fam = _family(roots)
            shm = _shm_files(fam)
            assert shm, f"round {k}: no shared-memory segment seen (Fast DDS SHM transport off?)"
            all_shm |= shm
        finally:
            codes = group.stop()
        worst = max(worst, time.monotonic() - r0)
        assert all(c == 0 for c in codes.values()), f"round {k}: exit codes {codes}\n{stream.text()[-3000:]}"
        forced += [f"round {k}: {line}" for line in stream.text().splitlines() if FORCED_EXIT in line]
        left = [p for p in fam if pid_alive(p)]
        assert not left, f"round {k}: orphans {left}"
        assert not _family(roots), f"round {k}: processes left in the nodes' groups"
        # leaked = still on disk although no live process maps it (a segment that
        # another DDS participant on this machine still uses is not ours to judge)
        leaked = [f for f in shm if os.path.exists(f) and not os.path.basename(f).startswith("fastrtps_port")]
        leaked = [f for f in leaked if not _mapped_by_anyone(f)]
        assert not leaked, f"round {k}: leaked shared memory {leaked}"
    elapsed = time.monotonic() - t0
    # every participant segment of every round is gone; no new port segment is left either
    # (a port segment that existed before, or is shared with another run, is not ours to judge)
    new_files = set(os.listdir("/dev/shm")) - shm_before
    ours = {os.path.basename(f) for f in all_shm}
    left_over = [f for f in sorted(new_files & ours) if not _mapped_by_anyone(f"/dev/shm/{f}")]
    assert not left_over, left_over
    assert worst < ROUND_DEADLINE_S
    assert elapsed < max(150.0, 4.0 * LOOPS), f"{LOOPS} rounds took {elapsed:.1f} s"
    _report_forced_exits(forced)


STOP_ROUNDS = int(os.environ.get("AGV_STOP_ROUNDS", "20"))
#: What a clean stop never prints (rclpy's executor logs a failed callback as FATAL with a trace).
UNCLEAN = ("FATAL", "Traceback", "Exception in", "context is invalid")


def test_stopping_a_running_fleet_at_random_moments_is_clean(tmp_path):
    """Issue 15 item 2: the warehouse fleet (5 node processes, lock-step,
    driving) stopped ``AGV_STOP_ROUNDS`` times (default 20) at a random
    moment, from start-up to well into the drive: every node exits 0 on
    SIGTERM (or, stopped while its interpreter still starts, before its stop
    handler is in, dies of that SIGTERM: ``ChildProcess.stopped_cleanly``,
    reported as a warning) and no output of any node shows a FATAL line or a
    traceback."""
    import numpy as np

    fleet = load_fleet(pathlib.Path(__file__).resolve().parents[2] / "agv_fleet" / "fleets" / "example.yaml")
    specs = node_commands(fleet, tmp_path / "params")
    rng = np.random.default_rng(2026)
    moments = rng.uniform(0.0, 4.0, STOP_ROUNDS)  # start-up takes 1-3 s here: both halves are hit
    forced: list[str] = []
    early: list[str] = []
    for k, wait_s in enumerate(moments.tolist()):
        stream = _Stream()
        group = FleetProcessGroup(specs, stream=stream, grace_s=5.0).start()
        try:
            end = time.monotonic() + wait_s
            while time.monotonic() < end and group.running():
                stream.changed.wait(min(0.1, max(end - time.monotonic(), 0.0)))
                stream.changed.clear()
            assert group.running(), f"round {k}: a node died before the stop\n{stream.text()[-3000:]}"
        finally:
            codes = group.stop()
        text = stream.text()
        # exit 0, or killed by the stop's SIGTERM before its interpreter had put the handler in (nothing
        # to tear down yet: ChildProcess.stopped_cleanly); a SIGKILL (-9) never counts
        clean = {label: group.children[label].stopped_cleanly() for label in codes}
        assert all(clean.values()), f"round {k} ({wait_s:.2f} s): exit codes {codes}\n{text[-3000:]}"
        early += [f"round {k} ({wait_s:.2f} s): {label}" for label, c in codes.items() if c != 0]
        bad = [line for line in text.splitlines() if any(u in line for u in UNCLEAN)]
        assert not bad, f"round {k} (stopped after {wait_s:.2f} s): " + "\n".join(bad[:10])
        forced += [f"round {k} ({wait_s:.2f} s): {line}" for line in text.splitlines() if FORCED_EXIT in line]
    _report_forced_exits(forced)
    if early:
        warnings.warn(f"{len(early)} node(s) stopped before their stop handler was in: " + " | ".join(early[:5]),
                      stacklevel=1)
