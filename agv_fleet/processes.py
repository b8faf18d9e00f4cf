"""Child processes of the project: environment, process groups, domain ids.

One implementation of three things every part that starts processes needs
(``agv-fleet up`` and the demo through :class:`agv_fleet.bringup.FleetProcessGroup`,
``agv-fleet bench fleet``, the ROS integration tests):

* :func:`child_env`: the environment of a child process: the repository
  root first on ``PYTHONPATH`` (de-duplicated), ``PYTHONUNBUFFERED=1`` and
  the ROS discovery settings (``ROS_DOMAIN_ID`` when given,
  ``ROS_AUTOMATIC_DISCOVERY_RANGE`` given, else inherited, else
  ``LOCALHOST``).
* :class:`ChildProcess`: one child in its own session / process group
  (``start_new_session``), its output to a log file and / or a line
  callback; :meth:`~ChildProcess.stop` sends SIGTERM to the whole group,
  SIGKILL after a grace period (the group too: no grandchild outlives it).
  :class:`ProcessGroup`: several of them started together and always
  stopped together (one shared grace period).
* :func:`claim_domain_id`: a ``ROS_DOMAIN_ID`` that no other process of
  this machine using the same scheme holds: the first id of a range whose
  lock file (``<tempdir>/agv_fleet_domains/<id>.lock``) this process can
  ``flock`` exclusively. The lock is held for the life of the process (or
  until :func:`release_domain_id`); the kernel drops it when the holder
  exits, however it exits. The lock files stay (empty, one per id) so that
  no unlink can race with another claimer.

Standard library only (no rclpy): safe to import before ``rclpy.init``.
"""

from __future__ import annotations

import fcntl
import os
import pathlib
import signal
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence

from agv_ros.entry import node_blas_threads

__all__ = [
    "REPO_ROOT",
    "DEFAULT_GRACE_S",
    "DOMAIN_ID_MAX",
    "DOMAIN_FIRST",
    "DOMAIN_LAST",
    "ChildProcess",
    "catches_signal",
    "ProcessGroup",
    "child_env",
    "claim_domain_id",
    "release_domain_id",
    "domain_lock_dir",
]

#: Repository root (holds the packages); child processes get it on PYTHONPATH.
REPO_ROOT = pathlib.Path(__file__).resolve().parents[1]

#: Seconds between SIGTERM and SIGKILL when stopping.
DEFAULT_GRACE_S = 5.0

#: Largest ROS_DOMAIN_ID that rmw_fastrtps accepts on Linux.
DOMAIN_ID_MAX = 232
#: Range :func:`claim_domain_id` picks from by default: 0 (the default domain
#: of every ROS 2 user) is skipped, and ids above 101 would put the DDS ports
#: (7400 + 250 x id + ...) into Linux's ephemeral port range.
DOMAIN_FIRST, DOMAIN_LAST = 1, 101


# ------------------------------------------------------------------ environment
def child_env(base: Mapping[str, str] | None = None, extra: Mapping[str, str] | None = None, *,
              domain_id: int | None = None, discovery_range: str | None = None) -> dict[str, str]:
    """Environment for a child process of the project.

    Parameters
    ----------
    base : mapping, optional
        Starting environment (default ``os.environ``); not modified.
    extra : mapping, optional
        Variables set on top of ``base`` (they win over inherited values,
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` included); a ``PYTHONPATH`` given
        here still gets the repository root in front.
    domain_id : int, optional
        ``ROS_DOMAIN_ID`` (0..:data:`DOMAIN_ID_MAX`); default: inherited.
    discovery_range : str, optional
        ``ROS_AUTOMATIC_DISCOVERY_RANGE``; default: as in ``base`` / ``extra``,
        else ``LOCALHOST`` (nothing leaves the machine).

    Returns
    -------
    dict
        A new environment: :data:`REPO_ROOT` first on ``PYTHONPATH`` (each
        entry once, empty entries dropped), ``PYTHONUNBUFFERED=1`` (output
        lines arrive as they are written), ``OPENBLAS_NUM_THREADS`` as the
        nodes' console scripts set it (:func:`agv_ros.entry.node_blas_threads`)
        and the discovery settings.

    Raises
    ------
    ValueError
        For a domain id outside 0..:data:`DOMAIN_ID_MAX`.
    """
    env = dict(os.environ if base is None else base)
    if extra:
        env.update(extra)
    parts = [str(REPO_ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    env["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(parts))
    env["PYTHONUNBUFFERED"] = "1"
    node_blas_threads(env)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(_check_domain(domain_id))
    if discovery_range is not None:
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = discovery_range
    elif not env.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


# ------------------------------------------------------------------ one child
def _signal_group(pid: int, sig: int) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def catches_signal(pid: int, sig: int) -> bool | None:
    """Whether process ``pid`` has a handler for ``sig`` now (the ``SigCgt``
    mask of ``/proc/<pid>/status``); None when that cannot be read (gone, or
    no ``/proc``)."""
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool(int(line.split()[1], 16) >> (int(sig) - 1) & 1)
    except (OSError, ValueError):
        return None
    return None


class ChildProcess:
    """A child process in its own session and process group.

    Parameters
    ----------
    argv : sequence of str
        Command line.
    env : mapping, optional
        Its whole environment (default: this process's; see :func:`child_env`).
    cwd : path-like, optional
        Working directory (default: this process's).
    log_path : path-like, optional
        File receiving the child's raw stdout and stderr (truncated at start).
    on_line : callable, optional
        Called with each output line (decoded, without the newline) from a
        reader thread; the output then goes through a pipe (and still to
        ``log_path`` when given). Without ``log_path`` and ``on_line`` the
        output is discarded.
    label : str, optional
        A name for messages (default: the command).
    append : bool, optional
        Append to ``log_path`` instead of starting it afresh (a restart).

    Attributes
    ----------
    term_caught : bool or None
        Set by :meth:`terminate`: whether the process had a SIGTERM handler
        when the signal was sent (:func:`catches_signal`; None: not sent, or
        unknown). A node stopped while its interpreter is still starting,
        before its stop handler is in (:func:`agv_ros.signals.install_early`),
        dies of the signal's default action (exit code -15) with nothing to
        tear down yet: :meth:`stopped_cleanly` counts that as a clean stop.

    Examples
    --------
    >>> p = ChildProcess(["sleep", "60"], log_path="/tmp/sleep.log").start()  # doctest: +SKIP
    >>> p.stop(grace_s=2.0)  # doctest: +SKIP
    -15
    """

    def __init__(self, argv: Sequence[str], *, env: Mapping[str, str] | None = None, cwd=None,
                 log_path=None, on_line: Callable[[str], None] | None = None, label: str | None = None,
                 append: bool = False) -> None:
        self.argv = [str(a) for a in argv]
        self.env = dict(env) if env is not None else None
        self.cwd = str(cwd) if cwd is not None else None
        self.log_path = pathlib.Path(log_path) if log_path is not None else None
        self.on_line = on_line
        self.label = label or " ".join(self.argv)
        self.append = append
        self.proc: subprocess.Popen | None = None
        self._log = None
        self._reader: threading.Thread | None = None
        self.term_caught: bool | None = None

    # ------------------------------------------------------------ start
    def start(self) -> ChildProcess:
        """Start the process (once); returns self."""
        if self.proc is not None:
            raise RuntimeError(f"{self.label}: already started")
        if self.log_path is not None:
            self._log = open(self.log_path, "ab" if self.append else "wb")  # noqa: SIM115 - closed in close()
        if self.on_line is not None:
            out = subprocess.PIPE
        else:
            out = self._log if self._log is not None else subprocess.DEVNULL
        try:
            self.proc = subprocess.Popen(self.argv, env=self.env, cwd=self.cwd, stdin=subprocess.DEVNULL,
                                         stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
        except BaseException:
            self.close()
            raise
        if self.on_line is not None:
            self._reader = threading.Thread(target=self._pump, daemon=True, name=f"out-{self.label}")
            self._reader.start()
        return self

    def _pump(self) -> None:
        stdout = self.proc.stdout
        try:
            for raw in iter(stdout.readline, b""):
                if self._log is not None:
                    self._log.write(raw)
                    self._log.flush()
                self.on_line(raw.decode("utf-8", errors="replace").rstrip("\n"))
        except (OSError, ValueError):
            pass
        finally:
            stdout.close()

    # ------------------------------------------------------------ state
    def _started(self) -> subprocess.Popen:
        if self.proc is None:
            raise RuntimeError(f"{self.label}: not started")
        return self.proc

    @property
    def pid(self) -> int:
        """Process id (also the process group id)."""
        return self._started().pid

    @property
    def returncode(self) -> int | None:
        """Exit code once reaped (negative: killed by that signal), else None."""
        return self._started().returncode

    def poll(self) -> int | None:
        """Exit code if the process has exited, else None."""
        return self._started().poll()

    def wait(self, timeout_s: float | None = None) -> int:
        """Wait for exit; returns the exit code.

        Raises
        ------
        subprocess.TimeoutExpired
            When it still runs after ``timeout_s``.
        """
        return self._started().wait(timeout=timeout_s)

    def output(self) -> str:
        """Everything written to ``log_path`` so far (empty without one)."""
        if self._log is not None and not self._log.closed:
            self._log.flush()
        if self.log_path is None:
            return ""
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def describe(self) -> str:
        """Command, exit status and output tail, for error messages."""
        code = self.proc.poll() if self.proc is not None else "not started"
        return f"$ {' '.join(self.argv)}\n(exit {code})\n---- output ----\n{self.output()[-4000:]}"

    # ------------------------------------------------------------ stop
    def signal(self, sig: int) -> None:
        """Send ``sig`` to the process group (ignored once it is gone)."""
        _signal_group(self._started().pid, sig)

    def terminate(self) -> None:
        """SIGTERM the group if the process still runs (noting in
        :attr:`term_caught` whether it had a handler for it)."""
        if self.proc is not None and self.proc.poll() is None:
            self.term_caught = catches_signal(self.proc.pid, signal.SIGTERM)
            self.signal(signal.SIGTERM)

    def stopped_cleanly(self) -> bool:
        """The process exited 0, or died of the SIGTERM of a stop that came
        before it had a handler for it (see :attr:`term_caught`)."""
        code = None if self.proc is None else self.proc.returncode
        return code == 0 or (code == -signal.SIGTERM and self.term_caught is False)

    def kill(self, timeout_s: float = 5.0) -> int | None:
        """SIGKILL the group (also when the process itself has exited: no
        straggler of its group survives) and reap it; returns the exit code."""
        if self.proc is None:
            return None
        self.signal(signal.SIGKILL)
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:  # pragma: no cover - unkillable process
            pass
        return self.proc.returncode

    def close(self, timeout_s: float = 2.0) -> None:
        """Wait up to ``timeout_s`` for the output reader, close the log file."""
        if self._reader is not None:
            self._reader.join(timeout=timeout_s)
        if self._log is not None:
            self._log.close()

    def stop(self, grace_s: float = DEFAULT_GRACE_S) -> int | None:
        """SIGTERM the group, SIGKILL after ``grace_s``; returns the exit code."""
        if self.proc is not None and self.proc.poll() is None:
            self.terminate()
            try:
                self.proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                pass
        code = self.kill()
        self.close()
        return code

    def __enter__(self) -> ChildProcess:
        return self.start() if self.proc is None else self

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------ several
class ProcessGroup:
    """Child processes started together and always stopped together.

    Parameters
    ----------
    grace_s : float
        Seconds between SIGTERM and SIGKILL in :meth:`stop`.
    log_dir : path-like, optional
        When given, :meth:`spawn` writes each child's output to
        ``<log_dir>/<label>.log`` (``/`` of the label replaced by ``_``).

    Attributes
    ----------
    children : dict
        :class:`ChildProcess` by label, in start order.

    Examples
    --------
    >>> with ProcessGroup(grace_s=2.0, log_dir="/tmp/logs") as group:  # doctest: +SKIP
    ...     group.spawn("pong", [sys.executable, "-m", "agv_fleet.bench_fleet", "--pong"], env=child_env())
    """

    def __init__(self, grace_s: float = DEFAULT_GRACE_S, log_dir=None) -> None:
        self.grace_s = float(grace_s)
        self.log_dir = pathlib.Path(log_dir) if log_dir is not None else None
        self.children: dict[str, ChildProcess] = {}
        self._stopping = False

    def log_path(self, label: str) -> pathlib.Path | None:
        """Where :meth:`spawn` writes the output of ``label`` (None without ``log_dir``)."""
        return self.log_dir / f"{label.replace('/', '_')}.log" if self.log_dir is not None else None

    def add(self, label: str, child: ChildProcess) -> ChildProcess:
        """Start ``child`` (unless started) and keep it under ``label``; returns it."""
        if label in self.children:
            raise ValueError(f"a process labelled {label!r} is already in the group")
        if child.proc is None:
            child.start()
        self.children[label] = child
        return child

    def spawn(self, label: str, argv: Sequence[str], *, env: Mapping[str, str] | None = None, cwd=None,
              on_line: Callable[[str], None] | None = None, append: bool = False) -> ChildProcess:
        """Start ``argv`` as a :class:`ChildProcess` under ``label`` (output to
        :meth:`log_path` when the group has a ``log_dir``, appended to it with
        ``append``); returns it."""
        if label in self.children:
            raise ValueError(f"a process labelled {label!r} is already in the group")
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        child = ChildProcess(argv, env=env, cwd=cwd, log_path=self.log_path(label), on_line=on_line, label=label,
                             append=append)
        return self.add(label, child)

    @property
    def pids(self) -> dict[str, int]:
        """Process id (= process group id) of each child, by label."""
        return {k: c.pid for k, c in self.children.items()}

    def poll(self) -> list[tuple[str, int]]:
        """``(label, exit code)`` of every child that has exited (empty while all run)."""
        return [(k, c.returncode) for k, c in self.children.items() if c.poll() is not None]

    def running(self) -> bool:
        """Whether there are children and every one is still alive."""
        return bool(self.children) and not self.poll()

    def stop(self, grace_s: float | None = None) -> dict[str, int | None]:
        """SIGTERM every process group, SIGKILL what is left after ``grace_s``
        (one grace period for all), then SIGKILL every group (no grandchild
        outlives the group) and reap.

        Returns
        -------
        dict
            Exit code of each child by label (negative: killed by that signal).
        """
        grace = self.grace_s if grace_s is None else float(grace_s)
        self._stopping = True
        _stop_all(self.children.values(), grace)
        return {k: c.returncode for k, c in self.children.items()}

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _stop_all(children: Iterable[ChildProcess], grace_s: float = DEFAULT_GRACE_S) -> None:
    """Stop several children with one shared grace period (see :meth:`ProcessGroup.stop`)."""
    children = [c for c in children if c.proc is not None]
    for c in children:
        c.terminate()
    deadline = time.monotonic() + grace_s
    for c in children:
        try:
            c.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for c in children:
        c.kill()
    for c in children:
        c.close()


# ------------------------------------------------------------------ domain ids
#: (lock directory, domain id) -> file descriptor of its lock, for the claims of this process.
_CLAIMS: dict[tuple[str, int], int] = {}
_CLAIMS_LOCK = threading.Lock()


def _check_domain(domain_id) -> int:
    try:
        d = int(domain_id)
    except (TypeError, ValueError):
        raise ValueError(f"ROS domain id must be an integer, got {domain_id!r}") from None
    if not 0 <= d <= DOMAIN_ID_MAX:
        raise ValueError(f"ROS domain id must be in 0..{DOMAIN_ID_MAX}, got {d}")
    return d


def domain_lock_dir() -> pathlib.Path:
    """Directory of the domain lock files: ``<tempdir>/agv_fleet_domains``."""
    return pathlib.Path(tempfile.gettempdir()) / "agv_fleet_domains"


def _lock_dir(lock_dir) -> pathlib.Path:
    return domain_lock_dir() if lock_dir is None else pathlib.Path(os.path.abspath(lock_dir))


def _try_lock(lock_dir: pathlib.Path, domain_id: int) -> int | None:
    """File descriptor holding the exclusive lock of ``domain_id``, or None if taken."""
    path = lock_dir / f"{domain_id}.lock"
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o666)
    except PermissionError:  # another user's lock file: flock needs no write access
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        return None
    except BaseException:
        os.close(fd)
        raise
    try:  # who holds it, for whoever wonders (best effort)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    except OSError:
        pass
    return fd


def claim_domain_id(override: int | str | None = None, *, first: int = DOMAIN_FIRST, last: int = DOMAIN_LAST,
                    lock_dir=None) -> int:
    """A ROS domain id that no other process on this machine holds.

    Takes the first id in ``first..last`` whose lock file in ``lock_dir``
    this process can lock (``flock(LOCK_EX | LOCK_NB)``) and keeps the lock
    open for the life of the process (or until :func:`release_domain_id`).
    Every call claims one more id: two claims of one process never return
    the same one, nor does a claim in another process while this one holds
    it. The kernel releases the lock when the holder exits, however it exits.

    Parameters
    ----------
    override : int or str, optional
        An id forced by the caller (e.g. ``$AGV_TEST_DOMAIN_ID``); empty or
        None: pick one. A forced id is returned even when another process
        holds it, and locked when it is free (so automatic claims skip it).
    first, last : int
        Inclusive range to pick from (default 1..101).
    lock_dir : path-like, optional
        Directory of the lock files (default :func:`domain_lock_dir`,
        created world-writable and sticky, like ``/tmp``).

    Returns
    -------
    int
        The domain id.

    Raises
    ------
    ValueError
        For an override or range outside 0..:data:`DOMAIN_ID_MAX`.
    RuntimeError
        When every id of the range is held.
    """
    shared = lock_dir is None
    lock_dir = _lock_dir(lock_dir)
    if not os.path.isdir(lock_dir):
        try:
            lock_dir.mkdir(parents=True)
            if shared:  # other users' runs share the DDS domains of this machine
                os.chmod(lock_dir, 0o1777)
        except FileExistsError:
            pass
    if override is not None and str(override).strip():
        d = _check_domain(str(override).strip())
        with _CLAIMS_LOCK:
            if (str(lock_dir), d) not in _CLAIMS:
                fd = _try_lock(lock_dir, d)
                if fd is not None:
                    _CLAIMS[str(lock_dir), d] = fd
        return d
    lo, hi = _check_domain(first), _check_domain(last)
    with _CLAIMS_LOCK:
        for d in range(lo, hi + 1):
            if (str(lock_dir), d) in _CLAIMS:
                continue
            fd = _try_lock(lock_dir, d)
            if fd is not None:
                _CLAIMS[str(lock_dir), d] = fd
                return d
    raise RuntimeError(f"no free ROS domain id in {lo}..{hi}: every lock in {lock_dir} is held")


def release_domain_id(domain_id: int, *, lock_dir=None) -> None:
    """Give up this process's claim of ``domain_id`` in ``lock_dir`` (default
    :func:`domain_lock_dir`); nothing if it holds none."""
    with _CLAIMS_LOCK:
        fd = _CLAIMS.pop((str(_lock_dir(lock_dir)), int(domain_id)), None)
    if fd is not None:
        os.close(fd)  # closing the only descriptor of the lock releases it
