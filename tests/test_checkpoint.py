"""agv_sim.checkpoint: the simulator's state file (pure, no ROS)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from agv_sim.checkpoint import MAGIC, SavedState, StateFileError, StateWriter, read_state, write_state

AGENTS, PARKED = ["agv1", "agv2"], ["cart"]


def _state(**kw) -> SavedState:
    base = dict(t_s=12.35, n_steps=247, agents=tuple(AGENTS), parked=tuple(PARKED),
                pose=np.array([[0.1 + 0.2, 1 / 3, np.pi], [3.0, 4.0, -3.1], [9.0, 9.0, 0.0]]),
                vel=np.array([[0.8, 0.1], [0.0, -0.2], [0.0, 0.0]]), stopped=np.array([False, True, True]),
                n_collisions=1)
    base.update(kw)
    return SavedState(**base)


def test_round_trip_keeps_every_number_exactly(tmp_path):
    s = _state()
    write_state(tmp_path / "s", s)
    r = read_state(tmp_path / "s", AGENTS, PARKED)
    assert (r.t_s, r.n_steps, r.n_collisions) == (12.35, 247, 1)
    np.testing.assert_array_equal(r.pose, s.pose)
    np.testing.assert_array_equal(r.vel, s.vel)
    np.testing.assert_array_equal(r.stopped, [False, True, True])
    assert r.stopped.dtype == bool


def test_the_newest_complete_slot_wins_and_a_torn_one_is_skipped(tmp_path):
    f = tmp_path / "s"
    w = StateWriter(f, AGENTS, PARKED)
    assert read_state(f, AGENTS, PARKED) is None  # no complete state yet
    s = _state()
    for k in range(1, 6):
        w.write(k * 0.05, k, s.pose + k, s.vel, s.stopped, 0)
        assert read_state(f, AGENTS, PARKED).n_steps == k
    # killed in the middle of writing step 6: its slot has seq0 = 6 and the old seq1
    torn = w._slots[6 % 2]
    torn["seq0"] = 6
    torn["pose"] = np.nan
    r = read_state(f, AGENTS, PARKED)
    assert r.n_steps == 5 and r.t_s == 0.25
    np.testing.assert_array_equal(r.pose, s.pose + 5)
    w.close()
    assert os.listdir(tmp_path) == ["s"]


def test_a_new_writer_replaces_an_old_file(tmp_path):
    f = tmp_path / "s"
    write_state(f, _state())
    StateWriter(f, ["other"]).close()
    assert read_state(f, ["other"]) is None


@pytest.mark.parametrize(("damage", "match"), [
    (lambda b: b"XXXXXXXX" + b[8:], "not an agv_sim state file"),
    (lambda b: b[:-8], "bytes, expected"),
    (lambda b: b[:16] + b"!" + b[17:], "names header is damaged"),
])
def test_a_damaged_file_is_refused(tmp_path, damage, match):
    f = tmp_path / "s"
    write_state(f, _state())
    f.write_bytes(damage(f.read_bytes()))
    with pytest.raises(StateFileError, match=match):
        read_state(f, AGENTS, PARKED)


def test_a_file_of_another_fleet_or_with_nan_is_refused(tmp_path):
    f = tmp_path / "s"
    write_state(f, _state())
    with pytest.raises(StateFileError, match=r"agents \['agv1', 'agv2'\] are not this simulator's \['agv2', 'agv1'\]"):
        read_state(f, ["agv2", "agv1"], PARKED)
    with pytest.raises(StateFileError, match="parked"):
        read_state(f, AGENTS, [])
    write_state(f, _state(vel=np.full((3, 2), np.inf)))
    with pytest.raises(StateFileError, match="not finite"):
        read_state(f, AGENTS, PARKED)
    with pytest.raises(StateFileError, match="cannot be read"):
        read_state(tmp_path / "missing", AGENTS)
    assert f.read_bytes()[:8] == MAGIC
    assert issubclass(StateFileError, ValueError)
