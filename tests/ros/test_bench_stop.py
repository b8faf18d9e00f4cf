"""``agv-fleet bench fleet`` stopped by SIGTERM while its formation
processes step: it exits 130 and leaves none of its child processes behind
(it used to end at once, by SIGTERM's default action, and its formation
processes kept running).

Marked ``slow`` (about 20 s; ``-m "not slow"`` skips it).
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
import sys
import time

import pytest

from .helpers import pid_alive, proc_family, subprocess_env

pytestmark = pytest.mark.slow

DEADLINE_S = 120.0


def _read_until(proc: subprocess.Popen, words: str, deadline: float) -> str:
    """stderr lines of ``proc`` until one holds ``words`` (waits on the pipe, bounded by ``deadline``)."""
    seen = []
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    try:
        while time.monotonic() < deadline:
            if not sel.select(timeout=deadline - time.monotonic()):
                continue
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            if words in line:
                return "".join(seen)
    finally:
        sel.close()
    raise AssertionError(f"no line with {words!r} in time; stderr so far:\n{''.join(seen)[-3000:]}")


def test_sigterm_stops_the_bench_and_every_child_process(tmp_path):
    # warm-up longer than the test: the formation processes step until the signal;
    # the bench prints "stepping" every 10 s of its warm-up
    argv = [sys.executable, "-m", "agv_fleet.bench_fleet", "--sizes", "3", "--host-sizes", "",
            "--multi-host", "0", "--no-before", "--no-safety-ablation", "--no-warehouse", "--rounds", "50",
            "--steps", "10", "--warmup", "1000000", "--out", str(tmp_path / "out")]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=subprocess_env(), start_new_session=True)
    deadline = time.monotonic() + DEADLINE_S
    children: set[int] = set()
    try:
        _read_until(proc, "stepping", deadline)
        children = proc_family({proc.pid}) - {proc.pid}
        assert len(children) >= 3, children  # the three formation processes (and what they started)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
        err = proc.stderr.read()
        assert rc == 130, err[-3000:]
        assert "stopped by SIGTERM" in err
        left = [p for p in children if pid_alive(p)]
        assert left == [], f"child processes left running: {left}"
    finally:
        for pid in [proc.pid, *children]:  # whatever a failure left
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
        proc.wait()
