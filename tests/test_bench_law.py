"""``agv-fleet bench law``: the offline loop it times is the bench fleet's fleet, closed and repeatable."""

from __future__ import annotations

import math

import pytest

from agv_fleet.bench_law import main, run_law


def test_the_law_bench_drives_the_generated_fleet_repeatably():
    on = run_law(4, steps=6, warmup=4, safety=True)
    again = run_law(4, steps=6, warmup=4, safety=True)
    off = run_law(4, steps=6, warmup=4, safety=False)
    assert on["digest"] == again["digest"]  # the same fleet, the same trajectory: a digest can check a change
    together = run_law(4, steps=6, warmup=4, safety=True, together=True)  # as a host answers: answer_many
    assert together["digest"] == on["digest"] and together["step_ms"] > 0.0
    assert math.isnan(together["leader_us"]) and math.isnan(together["follower_us"])
    for r in (on, off):
        assert r["collisions"] == 0
        assert r["leader_x_m"] > 0.0  # the leader drives along its path
        assert r["leader_us"] > 0.0 and r["follower_us"] > 0.0 and r["step_ms"] > 0.0 and r["settings_ms"] > 0.0
        assert r["steps"] == 6


def test_the_law_bench_refuses_bad_sizes(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--sizes", "3,x"])
    assert exc.value.code == 2
    assert "--sizes must be a comma list" in capsys.readouterr().err
