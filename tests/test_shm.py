"""agv_fleet.shm: zombie Fast DDS segments are told apart by their lock;
agv_ros.shm_ports: which port locks a new process holds (a fake
shared-memory folder and a fake /proc; a lock held by a live child)."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys

from agv_fleet.shm import clean_zombie_segments, segments_of, shm_report, zombie_segments
from agv_ros.shm_ports import guard_zombie_ports, mapped_ports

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


def _maps(proc, pid: int, *lines: str) -> None:
    (proc / str(pid)).mkdir(parents=True)
    (proc / str(pid) / "maps").write_text("".join(line + "\n" for line in lines))


def _locked_by_other(path) -> bool:
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    else:
        return False
    finally:
        os.close(fd)


def test_the_mappings_name_the_ports_removed_ones_too(tmp_path):
    _maps(tmp_path, 11, "7f0-7f1 rw-s 00000000 00:19 42 /dev/shm/fastrtps_port7413",
          "7f2-7f3 rw-s 00000000 00:19 43 /dev/shm/fastrtps_port7415 (deleted)",
          "7f4-7f5 rw-s 00000000 00:19 44 /dev/shm/fastrtps_5c2df4760ab61d5f",
          "7f6-7f7 r-xp 00000000 08:01 45 /usr/lib/libfastrtps.so.2.14")
    _maps(tmp_path, 12, "7f0-7f1 rw-s 00000000 00:19 46 /dev/shm/fastrtps_port7001")
    (tmp_path / "self").mkdir()  # not a pid: skipped
    (tmp_path / "13").mkdir()  # no maps (gone meanwhile): skipped
    assert mapped_ports(str(tmp_path)) == {7413, 7415, 7001}
    assert mapped_ports(str(tmp_path / "none")) == set()


def test_a_zombie_port_is_held_only_while_some_process_maps_it(tmp_path):
    shm, proc = tmp_path / "shm", tmp_path / "proc"
    shm.mkdir()
    for name in ("fastrtps_port7413", "fastrtps_port7413_el",  # zombie, mapped (as a removed segment)
                 "fastrtps_port7415", "fastrtps_port7415_el",  # zombie, mapped by nobody: safe again
                 "fastrtps_port7417", "fastrtps_port7417_el",  # its reader lives
                 "fastrtps_port7400", "fastrtps_port7400_sl",  # a shared (multicast) port: never judged
                 "fastrtps_00112233445566aa_el", "sem.fastrtps_port7413_mutex"):
        (shm / name).write_bytes(b"")
    _maps(proc, 11, "7f0-7f1 rw-s 0 00:19 1 /dev/shm/fastrtps_port7413 (deleted)",
          "7f2-7f3 rw-s 0 00:19 2 /dev/shm/fastrtps_port7417", "7f4-7f5 rw-s 0 00:19 3 /dev/shm/fastrtps_port7400")
    reader = _holder(shm / "fastrtps_port7417_el")
    try:
        with guard_zombie_ports(str(shm), str(proc)) as guard:
            assert guard.ports == (7413,)
            assert "keeping off 1 shared-memory port(s)" in guard.describe() and "[7413]" in guard.describe()
            # another process (the next participant) cannot take it; the unmapped zombie it can
            assert _locked_by_other(shm / "fastrtps_port7413_el")
            assert not _locked_by_other(shm / "fastrtps_port7415_el")
        assert guard.ports == (7413,) and not _locked_by_other(shm / "fastrtps_port7413_el")  # released
        guard.close()  # idempotent
    finally:
        reader.stdin.close()
        reader.wait()
    # its reader gone and the port still mapped, 7417 is held too
    with guard_zombie_ports(str(shm), str(proc)) as guard:
        assert guard.ports == (7413, 7417)


def test_no_folder_or_no_zombie_holds_nothing(tmp_path):
    assert guard_zombie_ports(str(tmp_path / "none"), str(tmp_path)).ports == ()
    with guard_zombie_ports(str(tmp_path), str(tmp_path)) as guard:
        assert guard.ports == () and guard.describe() == ""
