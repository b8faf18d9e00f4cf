"""agv_ros.signals: a stop signal is recorded and the stop is bounded in
time, also when the main thread is stuck in a C call and never runs the
Python handler (plain Python children, no ROS)."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest

from agv_fleet.processes import REPO_ROOT
from agv_ros.signals import STOP_LIMIT_S, StopSignals

PY = sys.executable

# the child prints "ready", then does what STUCK says; LIMIT is its deadline
_CHILD = textwrap.dedent("""
    import ctypes, sys, time
    from agv_ros.signals import StopSignals
    stop = StopSignals(limit_s=LIMIT, label="child").__enter__()
    MODE = sys.argv[1]
    if MODE == "c-call":
        # the main thread relocks a normal pthread mutex: a deadlock in C with
        # the GIL released that no signal interrupts, so it never returns to
        # Python and the Python handler never runs
        libc = ctypes.CDLL(None)
        mutex = ctypes.create_string_buffer(64)  # zeroed: PTHREAD_MUTEX_INITIALIZER (glibc)
        assert libc.pthread_mutex_lock(mutex) == 0
        print("ready", flush=True)
        libc.pthread_mutex_lock(mutex)
    elif MODE == "loop":
        # a well-behaved loop that checks the request
        print("ready", flush=True)
        while not stop.requested():
            time.sleep(0.01)
        print("stopped on", stop.received, flush=True)
""")


def _run(mode: str, limit_s: float, sig: int) -> tuple[int, str, str, float]:
    proc = subprocess.Popen([PY, "-c", _CHILD.replace("LIMIT", repr(limit_s)), mode], cwd=REPO_ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        t0 = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=limit_s + 10.0)
        return proc.returncode, out, err, time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_main_thread_stuck_in_c_still_ends_at_the_deadline(sig):
    code, _out, err, elapsed = _run("c-call", 0.5, sig)
    assert code == 0
    # the watcher thread recorded the signal (the Python handler never ran)
    assert f"still running 0.5 s after {signal.Signals(sig).name}" in err
    assert 0.4 <= elapsed < 5.0


def test_a_loop_that_checks_ends_by_itself_without_the_forced_exit():
    code, out, err, _elapsed = _run("loop", 3.0, signal.SIGTERM)
    assert code == 0
    assert "stopped on SIGTERM" in out
    assert "still running" not in err


def test_the_default_deadline_is_below_the_supervisors_grace():
    from agv_fleet.processes import DEFAULT_GRACE_S

    assert STOP_LIMIT_S < DEFAULT_GRACE_S


def test_a_bad_limit_is_refused():
    with pytest.raises(ValueError, match="limit_s"):
        StopSignals(limit_s=0.0)


def test_handlers_and_wakeup_fd_come_back_on_exit():
    before = signal.getsignal(signal.SIGTERM)
    with StopSignals(limit_s=None):
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before
    # limit_s=None arms no wake-up socket: the test runner's own is untouched
    old = signal.set_wakeup_fd(-1)
    signal.set_wakeup_fd(old)
    with StopSignals(limit_s=None):
        now = signal.set_wakeup_fd(-1)
        signal.set_wakeup_fd(now)
        assert now == old
