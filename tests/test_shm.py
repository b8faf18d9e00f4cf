"""agv_fleet.shm: zombie Fast DDS segments are told apart by their lock
(a fake shared-memory folder; a lock held by a live child process)."""

from __future__ import annotations

import os
import subprocess
import sys

from agv_fleet.shm import clean_zombie_segments, segments_of, shm_report, zombie_segments

LIVE = "fastrtps_00112233445566aa"
DEAD = "fastrtps_ffeeddccbbaa9988"


def _fake(tmp_path):
    for name in (LIVE, LIVE + "_el", DEAD, DEAD + "_el", "fastrtps_port7001", "sem.fastrtps_port7001_mutex",
                 "lttng-ust-wait-6"):
        (tmp_path / name).write_bytes(b"x")


def _holder(path) -> subprocess.Popen:
    """A child that holds an exclusive flock on ``path`` until its stdin closes."""
    code = ("import fcntl, os, sys; fd = os.open(sys.argv[1], os.O_RDONLY); fcntl.flock(fd, fcntl.LOCK_EX); "
            "print('locked', flush=True); sys.stdin.read()")
    p = subprocess.Popen([sys.executable, "-c", code, str(path)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                         text=True)
    assert p.stdout.readline().strip() == "locked"
    return p


def test_a_segment_whose_lock_is_held_is_in_use_the_other_a_zombie(tmp_path):
    _fake(tmp_path)
    holder = _holder(tmp_path / (LIVE + "_el"))
    try:
        r = shm_report(str(tmp_path))
        assert r.segments_in_use == 1 and r.zombie_segments == (DEAD,) and r.port_files == 1
        assert clean_zombie_segments(str(tmp_path)) == 1
        left = sorted(os.listdir(tmp_path))
        assert DEAD not in left and DEAD + "_el" not in left
        assert LIVE in left and LIVE + "_el" in left and "fastrtps_port7001" in left and "lttng-ust-wait-6" in left
    finally:
        holder.stdin.close()
        holder.wait()
    # its owner gone, the live one is a zombie too
    assert zombie_segments(str(tmp_path)) == [LIVE]


def test_a_missing_folder_reports_nothing(tmp_path):
    r = shm_report(str(tmp_path / "none"))
    assert (r.segments_in_use, r.zombie_segments, r.port_files) == (0, (), 0)
    assert clean_zombie_segments(str(tmp_path / "none")) == 0


def test_segments_of_reads_the_mapped_segments_of_a_process(tmp_path):
    import mmap

    # a mapped file under /dev/shm with a segment's name (our own, removed at the end)
    name = "fastrtps_0123456789abcdef"
    path = f"/dev/shm/{name}"
    with open(path, "wb") as f:
        f.write(b"\0" * 4096)
    try:
        with open(path, "r+b") as f, mmap.mmap(f.fileno(), 4096):
            assert name in segments_of(os.getpid())
    finally:
        os.unlink(path)
    assert segments_of(2**22 + 12345) == set()  # no such process
