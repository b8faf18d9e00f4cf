"""``agv-fleet bench fleet``'s report, without ROS: a run with no latency samples still draws; the
budget splits a step's CPU into the law and the rest."""

from __future__ import annotations

import math

import pytest

from agv_fleet.bench_fleet import _budget_table, _plot, _table, measure_budget


def _row(layout: str, rtf: float, lat: float) -> dict:
    return {"n": 300, "layout": layout, "rtf": rtf, "steps_per_s": 20 * rtf, "latency_median_ms": lat,
            "latency_p99_ms": lat, "cpu_sim": 0.1, "cpu_formation_total": 0.9, "rss_sim_mb": 270.0,
            "rss_formation_total_mb": 700.0, "processes": 2, "lockstep_timeouts": 10, "cpu_other": 0.0,
            "connect_s": 14.5}


def test_rows_without_latency_samples_are_drawn_and_tabled(tmp_path):
    # 300 AGVs whose host answered no awaited step in the window: every latency NaN (the plot raised)
    rows = [_row("one-process", 0.07, math.nan), _row("one-process-params-on", 0.07, math.nan)]
    out = tmp_path / "fleet.png"
    _plot(out, {"median_ms": 0.5}, rows)
    assert out.stat().st_size > 0
    text = _table({"median_ms": 0.5, "p99_ms": 1.0, "rounds": 10, "executor": "events"}, rows)
    assert "one-process-params-on" in text and "14.5" in text  # the start-up column


def test_the_budget_splits_a_steps_cpu_into_the_law_and_the_rest():
    # 25 steps/s: 40 ms a step; the formation processes at 0.9 CPU s/s are 36 ms of CPU a step
    rows = [_row("one-process", 1.25, 12.0), _row("per-process", 1.25, 12.0)]
    laws = [{"n": 300, "safety": True, "together": True, "law_ms_per_step": 30.0, "follower_us": math.nan},
            {"n": 300, "safety": True, "together": False, "law_ms_per_step": 20.0, "follower_us": 650.0}]
    for r, law in zip(rows, (27.0, math.nan), strict=True):
        r["safety"], r["law_cpu_ms_per_step"] = True, law  # the nodes' own account (nan: not every node reported)
    text = _budget_table(rows, laws)
    hosted = next(line for line in text.splitlines() if " one-process " in line).split()
    # N, layout, wall ms, form CPU ms, law ms, rest ms, law alone, sim CPU ms, all CPU ms, law us
    assert [float(v) for v in hosted[2:9]] == pytest.approx([40.0, 36.0, 27.0, 9.0, 30.0, 4.0, 40.0])
    assert hosted[9] == "-"
    alone = next(line for line in text.splitlines() if " per-process " in line).split()
    assert alone[4:6] == ["-", "-"] and float(alone[6]) == pytest.approx(20.0) and alone[9] == "650"


def test_the_law_reports_give_the_fleets_law_cpu_per_step_between_two_marks():
    from types import SimpleNamespace as NS

    from agv_fleet.bench_fleet import _LawReports

    def diag(name, answers, cpu):
        return NS(status=[NS(name=f"formation: {name}", values=[NS(key="answers", value=str(answers)),
                                                                NS(key="law_cpu_s", value=f"{cpu:.6f}")]),
                          NS(name="agv_sim: step", values=[])])

    rep = _LawReports()
    rep.on_diagnostics(diag("agv1", 100, 0.5))
    rep.on_diagnostics(diag("agv2", 90, 0.25))
    rep.mark()
    rep.on_diagnostics(diag("agv1", 300, 0.9))  # 2 ms a step
    rep.on_diagnostics(diag("agv2", 190, 0.35))  # 1 ms a step
    rep.mark()
    assert rep.ms_per_step(2) == pytest.approx(3.0)
    assert math.isnan(rep.ms_per_step(3))  # an AGV that never reported: no figure rather than a low one


def test_the_budget_times_the_law_once_per_size_layer_and_hosting():
    rows = [{"n": 3, "safety": True, "layout": "per-process"}, {"n": 3, "safety": True, "layout": "one-process"},
            {"n": 3, "safety": False, "layout": "one-process (no safety)"},
            {"n": 3, "safety": True, "layout": "one-process"}]
    laws = measure_budget(rows, steps=3, warmup=2)
    assert [(w["n"], w["safety"], w["together"]) for w in laws] == [(3, False, True), (3, True, False), (3, True, True)]
    assert all(w["law_ms_per_step"] > 0.0 for w in laws)
    assert laws[1]["follower_us"] > 0.0 and math.isnan(laws[2]["follower_us"])
