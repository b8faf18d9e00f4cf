"""``agv-fleet bench fleet``'s report, without ROS: a run with no latency samples still draws."""

from __future__ import annotations

import math

from agv_fleet.bench_fleet import _plot, _table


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
