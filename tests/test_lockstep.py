"""The simulator's lock-step barrier (agv_sim.lockstep): completion, misses,
dead AGVs and their revival, with numbers."""

from __future__ import annotations

import numpy as np
import pytest

from agv_sim.errors import SimParameterError
from agv_sim.lockstep import LockstepBarrier


def test_a_step_completes_with_the_last_waited_answer_only():
    b = LockstepBarrier(3, dead_after_steps=2)
    b.open()
    assert b.n_waiting == 3 and not b.complete
    assert not b.answer(1).completes
    assert not b.answer(1).completes  # a second command of the same step is no answer
    assert not b.answer(0).completes
    np.testing.assert_array_equal(b.missing(), [2])
    assert b.answer(2).completes and b.complete
    np.testing.assert_array_equal(b.close(), [])
    np.testing.assert_array_equal(b.missed, [0, 0, 0])


def test_misses_count_consecutively_and_make_an_agv_dead():
    b = LockstepBarrier(2, dead_after_steps=3)
    for k in range(3):
        b.open()
        b.answer(0)
        assert not b.complete
        newly = b.close()
        np.testing.assert_array_equal(b.missed, [0, k + 1])
        np.testing.assert_array_equal(newly, [1] if k == 2 else [])
    np.testing.assert_array_equal(b.dead, [False, True])
    b.open()  # the dead AGV is no longer waited for
    assert b.n_waiting == 1 and b.answer(0).completes
    np.testing.assert_array_equal(b.close(), [])  # and is not reported dead twice


def test_an_answer_between_misses_resets_the_count():
    b = LockstepBarrier(1, dead_after_steps=2)
    for answers in (False, True, False):
        b.open()
        if answers:
            b.answer(0)
        b.close()
    np.testing.assert_array_equal(b.missed, [1])
    assert not b.dead[0]


def test_a_dead_agv_is_revived_by_its_next_command():
    b = LockstepBarrier(2, dead_after_steps=1)
    b.open()
    b.answer(0)
    np.testing.assert_array_equal(b.close(), [1])
    b.open()
    assert b.n_waiting == 1
    ans = b.answer(1)
    assert ans.revived and not ans.completes  # not waited for in this step
    assert not b.dead[1] and b.missed[1] == 0
    assert b.answer(0).completes
    b.close()
    b.open()
    assert b.n_waiting == 2  # waited for again from the next step


def test_bad_sizes_are_refused():
    with pytest.raises(SimParameterError, match="n must be >= 1"):
        LockstepBarrier(0, 5)
    b = LockstepBarrier(1, 5)
    with pytest.raises(SimParameterError, match="dead_after_steps"):
        b.dead_after_steps = 0
    assert b.dead_after_steps == 5
