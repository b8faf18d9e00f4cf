"""agv_fleet.processes: child environment, process groups, domain-id claims
(no ROS: plain Python children)."""

from __future__ import annotations

import os
import pathlib
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time

import pytest

from agv_fleet import processes
from agv_fleet.processes import REPO_ROOT, ChildProcess, ProcessGroup, child_env, claim_domain_id, release_domain_id

PY = sys.executable


def _gone(pid: int, timeout_s: float) -> bool:
    """Whether ``pid`` (not necessarily our child) exits within ``timeout_s``
    (waits on a pidfd: no polling sleep)."""
    try:
        fd = os.pidfd_open(pid)
    except ProcessLookupError:
        return True
    try:
        return bool(select.select([fd], [], [], timeout_s)[0])
    finally:
        os.close(fd)


class _Lines:
    """Collects a child's output lines; :meth:`wait_for` blocks on an event."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()

    def __call__(self, line: str) -> None:
        with self._cond:
            self.lines.append(line)
            self._cond.notify_all()

    def wait_for(self, pred, timeout_s: float) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: pred(self.lines), timeout=timeout_s)


# ------------------------------------------------------------------ child_env
def test_child_env_repo_first_deduplicated_unbuffered_localhost():
    other = "/some/where"
    base = {"PYTHONPATH": os.pathsep.join([other, str(REPO_ROOT), "", other]), "KEEP": "1"}
    env = child_env(base)
    assert env["PYTHONPATH"].split(os.pathsep) == [str(REPO_ROOT), other]
    assert env["PYTHONUNBUFFERED"] == "1" and env["KEEP"] == "1"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_DOMAIN_ID" not in env
    assert "PYTHONUNBUFFERED" not in base  # the base is not modified
    assert env["OPENBLAS_NUM_THREADS"] == "1"
    assert child_env({"OPENBLAS_NUM_THREADS": "4"})["OPENBLAS_NUM_THREADS"] == "4"  # the user's choice wins


def test_child_env_domain_discovery_and_extra():
    env = child_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "7"})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["ROS_DOMAIN_ID"] == "7"  # inherited
    env = child_env({}, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "X": "y"}, domain_id=12)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["X"] == "y" and env["ROS_DOMAIN_ID"] == "12"
    assert child_env({}, discovery_range="OFF")["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "OFF"
    assert child_env({}, {"PYTHONPATH": "/a"})["PYTHONPATH"] == os.pathsep.join([str(REPO_ROOT), "/a"])
    assert child_env()["PYTHONPATH"].split(os.pathsep)[0] == str(REPO_ROOT)  # default base: os.environ
    with pytest.raises(ValueError, match="0..232"):
        child_env({}, domain_id=233)


# ------------------------------------------------------------------ ChildProcess
def test_child_logs_to_file_and_reports_its_exit_code(tmp_path):
    log = tmp_path / "c.log"
    p = ChildProcess([PY, "-c", "import sys; print('out'); print('err', file=sys.stderr); raise SystemExit(4)"],
                     env=child_env(), log_path=log).start()
    assert p.wait(20.0) == 4 and p.returncode == 4 and p.poll() == 4
    assert p.stop() == 4  # stopping an exited child keeps its code
    assert p.output().splitlines() == ["out", "err"]
    assert "(exit 4)" in p.describe() and "err" in p.describe()


def test_child_is_its_own_process_group_and_sigterm_stops_it():
    lines = _Lines()
    p = ChildProcess([PY, "-c", "import time; print('up', flush=True); time.sleep(60)"], on_line=lines).start()
    try:
        assert os.getpgid(p.pid) == p.pid != os.getpgid(0)
        assert lines.wait_for(lambda ls: "up" in ls, 20.0)
        t0 = time.monotonic()
        assert p.stop(grace_s=10.0) == -signal.SIGTERM
        assert time.monotonic() - t0 < 5.0  # no wait for the grace period
        # it had no handler: the default action, as for a node stopped while its interpreter starts
        assert p.term_caught is False and p.stopped_cleanly()
    finally:
        p.stop(grace_s=0.0)


@pytest.mark.parametrize(("exit_code", "clean"), [(0, True), (3, False)])
def test_a_stop_handler_is_seen_and_its_exit_code_counts(exit_code, clean):
    code = ("import signal, sys, time\n"
            f"signal.signal(signal.SIGTERM, lambda *a: sys.exit({exit_code}))\n"
            "print('up', flush=True)\n"
            "time.sleep(60)\n")
    lines = _Lines()
    p = ChildProcess([PY, "-c", code], on_line=lines).start()
    try:
        assert lines.wait_for(lambda ls: "up" in ls, 20.0), p.describe()
        assert processes.catches_signal(p.pid, signal.SIGTERM) is True
        assert processes.catches_signal(p.pid, signal.SIGUSR2) is False
        assert p.stop(grace_s=10.0) == exit_code
        assert p.term_caught is True and p.stopped_cleanly() is clean
        assert processes.catches_signal(p.pid, signal.SIGTERM) is None  # gone
    finally:
        p.stop(grace_s=0.0)


def test_child_ignoring_sigterm_is_killed_after_the_grace_with_its_grandchild():
    code = ("import signal, subprocess, sys, time\n"
            "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
            "g = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)'])\n"
            "print(g.pid, flush=True)\n"
            "time.sleep(60)\n")
    lines = _Lines()
    p = ChildProcess([PY, "-c", code], on_line=lines).start()
    try:
        assert lines.wait_for(lambda ls: bool(ls), 20.0), p.describe()
        grandchild = int(lines.lines[0])
        t0 = time.monotonic()
        assert p.stop(grace_s=0.5) == -signal.SIGKILL
        assert time.monotonic() - t0 >= 0.5
        assert p.term_caught is False and not p.stopped_cleanly()  # ignored, not caught; a SIGKILL never is clean
        assert _gone(grandchild, 10.0)  # the whole group got the SIGKILL
    finally:
        p.stop(grace_s=0.0)


def test_child_must_start_once():
    p = ChildProcess([PY, "-c", "pass"])
    with pytest.raises(RuntimeError, match="not started"):
        p.poll()
    assert p.stop() is None  # nothing to stop
    with ChildProcess([PY, "-c", "pass"]) as q:
        with pytest.raises(RuntimeError, match="already started"):
            q.start()
        assert q.wait(20.0) == 0
    assert q.returncode == 0


# ------------------------------------------------------------------ ProcessGroup
def test_group_stops_all_with_one_grace_and_keeps_codes(tmp_path):
    group = ProcessGroup(grace_s=5.0, log_dir=tmp_path / "logs")
    ready = _Lines()
    with group:
        group.spawn("a/sleeper", [PY, "-c", "import time; print('up', flush=True); time.sleep(60)"], on_line=ready)
        group.spawn("quitter", [PY, "-c", "print('bye'); raise SystemExit(3)"])
        with pytest.raises(ValueError, match="already"):
            group.spawn("quitter", [PY, "-c", "pass"])
        assert group.children["quitter"].wait(20.0) == 3
        assert group.poll() == [("quitter", 3)] and not group.running()
        assert ready.wait_for(lambda ls: "up" in ls, 20.0)
        pids = group.pids
    assert {k: c.returncode for k, c in group.children.items()} == {"a/sleeper": -signal.SIGTERM, "quitter": 3}
    assert all(_gone(p, 5.0) for p in pids.values())
    assert (tmp_path / "logs" / "a_sleeper.log").read_text() == "up\n"
    assert (tmp_path / "logs" / "quitter.log").read_text() == "bye\n"


# ------------------------------------------------------------------ domain ids
@pytest.fixture
def claims(tmp_path):
    """Releases, after the test, every domain id the test claimed in ``tmp_path``."""
    held: list[int] = []
    yield held
    for d in held:
        release_domain_id(d, lock_dir=tmp_path)


def test_two_claims_in_one_process_differ(tmp_path, claims):
    a = claim_domain_id(lock_dir=tmp_path, first=5, last=7)
    claims.append(a)
    b = claim_domain_id(lock_dir=tmp_path, first=5, last=7)
    claims.append(b)
    assert (a, b) == (5, 6)
    release_domain_id(a, lock_dir=tmp_path)
    c = claim_domain_id(lock_dir=tmp_path, first=5, last=7)  # released: free again
    claims.append(c)
    assert c == 5


def test_claims_exhausted_and_override(tmp_path, claims):
    claims.append(claim_domain_id(lock_dir=tmp_path, first=9, last=9))
    with pytest.raises(RuntimeError, match="no free ROS domain id in 9..9"):
        claim_domain_id(lock_dir=tmp_path, first=9, last=9)
    assert claim_domain_id(" 9 ", lock_dir=tmp_path) == 9  # forced: returned even when held
    assert claim_domain_id("", lock_dir=tmp_path, first=10, last=10) == 10  # empty: pick one
    claims.append(10)
    claims.append(claim_domain_id(11, lock_dir=tmp_path))  # a forced free id is locked ...
    assert claim_domain_id(lock_dir=tmp_path, first=11, last=12) == 12  # ... so automatic claims skip it
    claims.append(12)
    for bad in ("x", 233, -1):
        with pytest.raises(ValueError):
            claim_domain_id(bad, lock_dir=tmp_path)


def test_claim_of_another_process_is_skipped_until_it_exits(tmp_path, claims):
    code = ("import sys\n"
            "from agv_fleet.processes import claim_domain_id\n"
            f"print(claim_domain_id(lock_dir={str(tmp_path)!r}, first=20, last=30), flush=True)\n"
            "sys.stdin.readline()\n")
    holder = subprocess.Popen([PY, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                              env=child_env(), cwd=str(REPO_ROOT))
    try:
        theirs = int(holder.stdout.readline())
        assert theirs == 20
        mine = claim_domain_id(lock_dir=tmp_path, first=20, last=30)
        claims.append(mine)
        assert mine == 21
        holder.stdin.write("done\n")
        holder.stdin.flush()
        assert holder.wait(timeout=20.0) == 0
        again = claim_domain_id(lock_dir=tmp_path, first=20, last=30)  # the kernel dropped the holder's lock
        claims.append(again)
        assert again == theirs
    finally:
        if holder.poll() is None:
            holder.kill()
            holder.wait(timeout=10.0)
        holder.stdin.close()
        holder.stdout.close()


def test_default_lock_dir_is_under_the_temporary_directory():
    d = processes.domain_lock_dir()
    assert d.parent == pathlib.Path(tempfile.gettempdir()) and d.name == "agv_fleet_domains"
