"""Keep a new participant off the shared-memory ports a killed process left poisoned.

The defect (Fast DDS 2.14, the version of the Jazzy wheels; issue 14 item 4)
-----------------------------------------------------------------------------
Every Fast DDS participant listens on shared-memory *ports*: a segment
``/dev/shm/fastrtps_port<N>`` that any process may write to, and an
``flock`` on ``fastrtps_port<N>_el`` that its one reader holds for as long
as it lives. A writer maps a port once and keeps it. When the reader is
SIGKILLed, its lock goes with it; a participant started later (typically
the same node, restarted) may pick the same port number, finds the lock
free ("zombie"), removes the segment and creates a new one under the same
name. The live writers keep the old, now unlinked segment mapped, and they
only drop it when their watchdog finds its dead reader stuck, that is,
killed while it *waited* for data or while it *processed* a message. A
reader killed in between (its thread between two messages) looks healthy
for ever: every live writer goes on pushing into the orphan, and the new
reader on that port hears none of them - for ever, through any number of
restarts, as each takes the same number again.

Reproduced every time by ``tools/shm_restart_repro.py --pattern
between-messages``: it stops the subscriber with gdb when the receive
thread of its user-data port enters ``SharedMemGlobal::Port::wait_pop``
(after one message, before it waits for the next;
:func:`between_messages_gdb_script`), SIGKILLs it there and starts it
again (5 of 5 rounds deaf, msgs_doc/faults.md). The publisher then maps
``/dev/shm/fastrtps_port<N> (deleted)`` while the new subscriber, on port
``<N>``, hears nothing (Fast DDS source: ``SharedMemGlobal.hpp``,
``Port::WatchTask::update_status_all_listeners`` and
``open_port_internal``).

The workaround
--------------
Before a process creates its participant, :func:`guard_zombie_ports` takes
the free ``flock`` of every zombie port that a live process still maps
(``/proc/<pid>/maps``: the writers that may push into an orphan) and holds
it while the process lives. Fast DDS then sees those ports as in use and
moves the new participant to other port numbers (its "mutation" of a port
that cannot be opened), where every writer meets it afresh. A zombie port
nobody maps is left alone: it is safe again, and Fast DDS reclaims it.
The cost: one port number per killed reader stays unused while its old
writers live. Every node process of this project (and the bring-up, demo
and topic tools) guards itself; a participant of another program can still
take a poisoned port, and processes of other users (whose maps cannot be
read) are not seen.

Standard library only: safe to use before ``rclpy.init``.
"""

from __future__ import annotations

import fcntl
import os
import re

__all__ = ["PROC_DIR", "SHM_DIR", "PortGuard", "between_messages_gdb_script", "guard_zombie_ports",
           "mapped_ports", "take_lock"]

SHM_DIR = "/dev/shm"
PROC_DIR = "/proc"
_PORT_LOCK = re.compile(r"^fastrtps_port(\d{1,5})_el$")
_MAPPED_PORT = re.compile(r"/fastrtps_port(\d{1,5})(?: \(deleted\))?$")


class PortGuard:
    """The port locks a process holds (:func:`guard_zombie_ports`); a
    context manager that releases them on exit.

    Attributes
    ----------
    ports : tuple of int
        The port numbers held, ascending.
    """

    def __init__(self, held: dict[int, int]) -> None:
        self._fds = held
        self.ports = tuple(sorted(held))

    def describe(self) -> str:
        """One log line about the ports held ("" when none)."""
        if not self.ports:
            return ""
        return (f"keeping off {len(self.ports)} shared-memory port(s) whose reader was killed while other "
                f"processes still map them (Fast DDS would hand them out again, deaf): {list(self.ports)}")

    def close(self) -> None:
        """Release every lock (idempotent)."""
        for fd in self._fds.values():
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = {}

    def __enter__(self) -> PortGuard:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def take_lock(path: str) -> int | None:
    """An fd holding ``path``'s exclusive ``flock`` (the lock Fast DDS's
    owners hold), or None when a live process holds it, the file cannot be
    opened, or it was replaced while the lock was taken."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        # the file a lock is held on must still be the one under that name (Fast DDS removes a
        # lock file it held when it lets go; a lock on a removed file protects nothing)
        if os.fstat(fd).st_ino != os.stat(path).st_ino:
            raise OSError("replaced")
    except OSError:
        os.close(fd)
        return None
    return fd


def mapped_ports(proc_dir: str = PROC_DIR) -> set[int]:
    """The shared-memory port numbers some readable process maps (a removed
    segment too: a writer's orphan).

    Parameters
    ----------
    proc_dir : str
        The proc file system (``/proc``).
    """
    ports: set[int] = set()
    try:
        pids = [p for p in os.listdir(proc_dir) if p.isdigit()]
    except OSError:
        return ports
    for pid in pids:
        try:
            with open(os.path.join(proc_dir, pid, "maps"), encoding="utf-8", errors="replace") as f:
                for line in f:
                    if "fastrtps_port" in line:
                        m = _MAPPED_PORT.search(line.rstrip("\n"))
                        if m:
                            ports.add(int(m.group(1)))
        except OSError:  # gone meanwhile, or another user's
            continue
    return ports


def guard_zombie_ports(shm_dir: str = SHM_DIR, proc_dir: str = PROC_DIR) -> PortGuard:
    """Hold the lock of every shared-memory port whose reader is gone while
    a live process still maps the port.

    Call it before ``rclpy.init`` and keep the returned guard while the
    participant lives (see the module text for why).

    Parameters
    ----------
    shm_dir : str
        The shared-memory folder (``/dev/shm``).
    proc_dir : str
        The proc file system (``/proc``), read for the mappings.

    Returns
    -------
    PortGuard
        The locks taken (none when no port is a zombie or the folder is
        missing).
    """
    try:
        names = os.listdir(shm_dir)
    except OSError:
        return PortGuard({})
    held: dict[int, int] = {}
    for name in names:
        m = _PORT_LOCK.match(name)
        if m:
            fd = take_lock(os.path.join(shm_dir, name))
            if fd is not None:
                held[int(m.group(1))] = fd
    if held:  # locked first, then judged: no participant can take one meanwhile
        mapped = mapped_ports(proc_dir)
        for port in [p for p in held if p not in mapped]:
            os.close(held.pop(port))
    return PortGuard(held)


def between_messages_gdb_script(domain_id: int) -> str:
    """The reproduction's gdb script (``gdb -p PID -batch -nx -x FILE``):
    stop the process when the receive thread of one of its user-data
    unicast shared-memory ports (RTPS port mapping: 7400 + 250 domain + 11
    + 2 participant) enters ``SharedMemGlobal::Port::wait_pop`` - it has
    handled a message and is about to wait for the next - and kill it
    there. Used by ``tools/shm_restart_repro.py`` and
    ``tests/ros/test_shm_ports.py``.
    """
    base = 7400 + 250 * int(domain_id)
    return f"""python
import gdb
class _BetweenMessages(gdb.Breakpoint):
    def stop(self):
        name = gdb.selected_thread().name or ""
        offset = int(name[8:] or 0) - {base} if name.startswith("dds.shm.") else -1
        return 11 <= offset < 250 and offset % 2 == 1
_BetweenMessages("eprosima::fastdds::rtps::SharedMemGlobal::Port::wait_pop")
end
continue
kill
"""
