"""agv_sim.checkpoint: the simulator's state file (pure, no ROS)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from agv_sim.checkpoint import FORMAT, SavedState, StateFileError, read_state, write_state


def _state(**kw) -> SavedState:
    base = dict(t_s=12.35, n_steps=247, agents=("agv1", "agv2"), parked=("cart",),
                pose=np.array([[1.0, 2.0, 0.5], [3.0, 4.0, -3.1], [9.0, 9.0, 0.0]]),
                vel=np.array([[0.8, 0.1], [0.0, -0.2], [0.0, 0.0]]), stopped=np.array([False, True, True]),
                n_collisions=1)
    base.update(kw)
    return SavedState(**base)


def test_round_trip_keeps_every_number_exactly(tmp_path):
    s = _state(pose=np.array([[0.1 + 0.2, 1 / 3, np.pi], [3.0, 4.0, -3.1], [9.0, 9.0, 0.0]]))
    f = tmp_path / "s.json"
    write_state(f, s)
    r = read_state(f, ["agv1", "agv2"], ["cart"])
    assert (r.t_s, r.n_steps, r.n_collisions) == (12.35, 247, 1)
    np.testing.assert_array_equal(r.pose, s.pose)  # JSON floats round-trip exactly (repr)
    np.testing.assert_array_equal(r.vel, s.vel)
    np.testing.assert_array_equal(r.stopped, [False, True, True])
    assert json.loads(f.read_text())["format"] == FORMAT


def test_write_is_atomic_and_leaves_no_temporary_file(tmp_path):
    f = tmp_path / "s.json"
    write_state(f, _state())
    write_state(f, _state(t_s=13.0))
    assert read_state(f, ["agv1", "agv2"], ["cart"]).t_s == 13.0
    assert os.listdir(tmp_path) == ["s.json"]


def test_a_write_that_fails_midway_keeps_the_previous_state(tmp_path, monkeypatch):
    import agv_sim.checkpoint as checkpoint

    f = tmp_path / "s.json"
    write_state(f, _state())

    def half_then_fail(doc, fh, **_kw):
        fh.write('{"format": "agv_sim st')
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(checkpoint.json, "dump", half_then_fail)
    with pytest.raises(OSError, match="No space left"):
        write_state(f, _state(t_s=99.0))
    monkeypatch.undo()
    assert read_state(f, ["agv1", "agv2"], ["cart"]).t_s == 12.35
    assert os.listdir(tmp_path) == ["s.json"]


@pytest.mark.parametrize(("edit", "match"), [
    (lambda d: d.update(format="x"), "format must be 'agv_sim state 1'"),
    (lambda d: d.update(agents=["agv2", "agv1"]), "agents"),
    (lambda d: d.update(parked=[]), "parked"),
    (lambda d: d.pop("vel"), "no field 'vel'"),
    (lambda d: d.update(pose=[[1, 2, 3]]), r"pose must have shape \(3, 3\)"),
    (lambda d: d.update(pose=[[1, 2, "a"]] * 3), "pose is not an array of numbers"),
    (lambda d: d.update(stopped=[0, 1, 1]), "stopped is not an array of true/false"),
    (lambda d: d.update(t_s=-1.0), "t_s must be a finite number >= 0"),
    (lambda d: d.update(n_steps=2.5), "n_steps must be an integer"),
])
def test_a_bad_file_is_refused_naming_the_field(tmp_path, edit, match):
    f = tmp_path / "s.json"
    write_state(f, _state())
    doc = json.loads(f.read_text())
    edit(doc)
    f.write_text(json.dumps(doc))
    with pytest.raises(StateFileError, match=match):
        read_state(f, ["agv1", "agv2"], ["cart"])


def test_a_non_finite_or_unreadable_file_is_refused(tmp_path):
    f = tmp_path / "s.json"
    write_state(f, _state())
    f.write_text(f.read_text().replace("0.8", "NaN"))
    with pytest.raises(StateFileError, match="vel holds a value that is not finite"):
        read_state(f, ["agv1", "agv2"], ["cart"])
    f.write_text("{not json")
    with pytest.raises(StateFileError, match="not JSON"):
        read_state(f, ["agv1", "agv2"], ["cart"])
    with pytest.raises(StateFileError, match="cannot be read"):
        read_state(tmp_path / "missing.json", ["agv1"])
    assert issubclass(StateFileError, ValueError)
