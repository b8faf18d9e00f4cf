"""Fast DDS shared-memory files left by killed node processes.

A Fast DDS participant on a host keeps one shared-memory *segment* per
participant (``/dev/shm/fastrtps_<16 hex digits>``, with a lock file
``..._el``) and listens on *ports* shared by every participant of a domain
(``fastrtps_port<N>``, ``..._el`` or ``..._sl``, ``sem.fastrtps_port<N>_mutex``).
A participant that exits cleanly removes its segment; one killed by
SIGKILL (or ended at its stop deadline, :mod:`agv_ros.signals`) leaves it.
Each owner holds an ``flock`` on the lock file for as long as it lives,
so a lock file that can be locked marks a *zombie*: the criterion of Fast
DDS's own ``fastdds shm clean`` (Fast DDS documentation, "Shared Memory
Transport"; this module is a separate implementation of that rule).
Fast DDS removes some zombies itself when a participant starts, not all:
measured here in a private ``/dev/shm``, 11 SIGKILLed participants left 6
zombie segments; over many restarts they fill the folder (Fast-DDS issue
#2790).

:func:`clean_zombie_segments` removes zombie participant segments:
``agv-fleet up`` and the demo call it at start-up and log the count;
``agv-fleet chaos`` reports the zombies a run left (:func:`zombie_segments`).
Port files are counted, not judged or removed: a port is shared by the
domain's participants, of other runs too. A port whose reader was killed
can leave live writers deaf to the next reader on that number: every
process of the project keeps off such ports (:mod:`agv_ros.shm_ports`).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from agv_ros.shm_ports import take_lock

__all__ = ["SHM_DIR", "ShmReport", "clean_zombie_segments", "segments_of", "shm_report", "zombie_segments"]

SHM_DIR = "/dev/shm"
_SEGMENT_LOCK = re.compile(r"^fastrtps_[0-9a-f]{16}_el$")
_MAPPED_SEGMENT = re.compile(r"/dev/shm/(fastrtps_[0-9a-f]{16})(?:\s|$)")
_PORT = re.compile(r"^fastrtps_port\d{1,5}$")


@dataclass(frozen=True)
class ShmReport:
    """Fast DDS files in the shared-memory folder: participant segments in
    use, zombie segments (their names), port files."""

    segments_in_use: int
    zombie_segments: tuple[str, ...]
    port_files: int


def _locked(path: str) -> bool:
    """Whether a live process holds ``path``'s flock (a file that cannot be
    opened is treated as held: never judged a zombie)."""
    fd = take_lock(path)
    if fd is None:
        return True
    os.close(fd)
    return False


def _names(shm_dir: str) -> list[str]:
    try:
        return sorted(os.listdir(shm_dir))
    except FileNotFoundError:
        return []


def shm_report(shm_dir: str = SHM_DIR) -> ShmReport:
    """Count the Fast DDS files in ``shm_dir`` (see the module text)."""
    names = _names(shm_dir)
    seg_locks = [n for n in names if _SEGMENT_LOCK.match(n)]
    zombies = tuple(n[:-3] for n in seg_locks if not _locked(os.path.join(shm_dir, n)))
    return ShmReport(len(seg_locks) - len(zombies), zombies, sum(1 for n in names if _PORT.match(n)))


def segments_of(pid: int) -> set[str]:
    """Names of the participant segments process ``pid`` has mapped (read
    from ``/proc/<pid>/maps``; empty when the process is gone)."""
    try:
        with open(f"/proc/{pid}/maps", encoding="utf-8", errors="replace") as f:
            return {m.group(1) for line in f for m in [_MAPPED_SEGMENT.search(line)] if m}
    except OSError:
        return set()


def zombie_segments(shm_dir: str = SHM_DIR) -> list[str]:
    """Names of the participant segments whose owner is gone."""
    return list(shm_report(shm_dir).zombie_segments)


def clean_zombie_segments(shm_dir: str = SHM_DIR) -> int:
    """Remove every zombie participant segment (the segment file and its
    lock file); returns how many. Files that vanish meanwhile or cannot be
    removed (another user's) are skipped."""
    removed = 0
    for name in zombie_segments(shm_dir):
        ok = False
        for f in (name, name + "_el"):
            try:
                os.unlink(os.path.join(shm_dir, f))
                ok = True
            except OSError:
                pass
        removed += ok
    return removed
