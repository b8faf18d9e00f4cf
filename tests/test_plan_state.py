"""The planner's state file (formation_planner.plan_state): what a restarted
planner publishes again."""

from __future__ import annotations

import json

import numpy as np
import pytest

from formation_planner.plan_state import VERSION, PlanStateError, SavedPlan, load_plan, save_plan


def _plan(**kw) -> SavedPlan:
    base = {"map_yaml": "warehouse", "leader": "agv1", "goal": (49.5, 0.5, -0.785), "source": "goal_pose",
            "points": np.array([[1.8, 48.5], [10.0 / 3.0, 40.1], [49.5, 0.5]]), "start_yaw": -0.785,
            "end_yaw": None, "stamp_s": 12.35, "length_m": 67.123456789}
    base.update(kw)
    return SavedPlan(**base)


def test_a_saved_plan_reads_back_exactly(tmp_path):
    f = tmp_path / "planner.plan.json"
    plan = _plan()
    save_plan(f, plan)
    back = load_plan(f)
    np.testing.assert_array_equal(back.points, plan.points)  # bit for bit: the path key stays the same
    assert (back.goal, back.start_yaw, back.end_yaw, back.stamp_s, back.length_m, back.source) == \
        (plan.goal, plan.start_yaw, plan.end_yaw, plan.stamp_s, plan.length_m, plan.source)
    save_plan(f, _plan(points=np.array([[0.0, 0.0]]), goal=(0.0, 0.0)))  # replaced, no temporary file left
    assert load_plan(f).points.shape == (1, 2)
    assert [p.name for p in tmp_path.iterdir()] == ["planner.plan.json"]


def test_no_file_is_no_plan(tmp_path):
    assert load_plan(tmp_path / "missing.json") is None


@pytest.mark.parametrize(("text", "message"), [
    ("{not json", "not a planner state"),
    (json.dumps({"version": VERSION + 1}), f"not a version-{VERSION} planner state"),
    ("[1, 2]", f"not a version-{VERSION} planner state"),
    ("GOOD:points=[[1.0, NaN]]", "malformed or not finite"),
    ("GOOD:points=[[1.0, 2.0, 3.0]]", "malformed or not finite"),
    ("GOOD:goal=[1.0]", "malformed or not finite"),
    ("GOOD:stamp_s=Infinity", "malformed or not finite"),
    ("GOOD:-length_m", "not a planner state"),
])
def test_a_bad_state_file_is_refused_with_its_name(tmp_path, text, message):
    f = tmp_path / "planner.plan.json"
    if text.startswith("GOOD:"):
        save_plan(f, _plan())
        doc = json.loads(f.read_text())
        change = text[5:]
        if change.startswith("-"):
            del doc[change[1:]]
        else:
            key, value = change.split("=")
            doc[key] = json.loads(value)
        text = json.dumps(doc)
    f.write_text(text)
    with pytest.raises(PlanStateError, match=message) as info:
        load_plan(f)
    assert str(f) in str(info.value) and isinstance(info.value, ValueError)
