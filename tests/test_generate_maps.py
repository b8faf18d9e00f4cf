"""Generated held-out maps and pairs (formation_planner.maps.generate) and the
``agv-fleet bench heldout`` benchmark on a tiny configuration."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agv_common.errors import ParameterError
from agv_common.grid import GridMap
from formation_planner import exact
from formation_planner.maps import load_movingai_map, load_scenarios, package_map
from formation_planner.maps.generate import (
    ROOM_DOOR_PROBABILITY,
    components,
    largest_component,
    movingai_text,
    pair_connectivity,
    random_map,
    room_map,
    scenario_pairs,
    scenario_text,
)


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def room_structure(file_occ: np.ndarray, room: int) -> tuple[int, int]:
    """Check a room map drawn top row first (Moving AI orientation) and return
    (wall segments, segments with a door)."""
    h, w = file_occ.shape
    wall_rows, wall_cols = np.arange(0, h, room), np.arange(0, w, room)
    assert file_occ[np.ix_(wall_rows, wall_cols)].all(), "wall crossings are blocked"
    inside = np.ones_like(file_occ)
    inside[wall_rows, :] = False
    inside[:, wall_cols] = False
    assert not file_occ[inside].any(), "no blocked cell inside a room"
    segments = doors = 0
    for wr in wall_rows:
        for c0 in wall_cols:
            seg = file_occ[wr, c0 + 1 : min(c0 + room, w)]
            if seg.size:
                gaps = int((~seg).sum())
                assert gaps <= 1, "at most one door per wall segment"
                segments += 1
                doors += gaps
    for wc in wall_cols:
        for r0 in wall_rows:
            seg = file_occ[r0 + 1 : min(r0 + room, h), wc]
            if seg.size:
                gaps = int((~seg).sum())
                assert gaps <= 1
                segments += 1
                doors += gaps
    return segments, doors


# ------------------------------------------------------------------- maps
def test_same_seed_same_map_and_other_seed_differs():
    for make in (lambda g: random_map(64, 48, 0.2, g), lambda g: room_map(64, 48, 8, g)):
        a, b, c = make(rng(7)), make(rng(7)), make(rng(8))
        assert np.array_equal(a.occupied, b.occupied)
        assert not np.array_equal(a.occupied, c.occupied)
        assert (a.width, a.height) == (64, 48)


def test_generators_leave_the_global_seed_alone():
    legacy = np.random  # the global state is what this test is about
    legacy.seed(3)  # noqa: NPY002
    before = legacy.random()  # noqa: NPY002
    legacy.seed(3)  # noqa: NPY002
    random_map(32, 32, 0.1, rng(1))
    room_map(32, 32, 4, rng(1))
    scenario_pairs(random_map(16, 16, 0.1, rng(2)), 3, rng(3))
    assert legacy.random() == before  # noqa: NPY002


@pytest.mark.parametrize("density", [0.0, 0.1, 0.2, 0.4])
def test_random_map_density(density):
    g = random_map(128, 128, density, rng(11))
    sigma = np.sqrt(density * (1 - density) / g.n_cells)
    assert abs(g.occupied.mean() - density) <= 5 * sigma + 1e-12


def test_room_map_has_the_structure_of_the_moving_ai_room_map():
    shipped = load_movingai_map(package_map("benchmarks/movingai/room-32-32-4.map")).grid()
    seg, doors = room_structure(shipped.occupied[::-1], 4)
    assert doors / seg == pytest.approx(ROOM_DOOR_PROBABILITY)
    g = room_map(64, 64, 8, rng(2026))
    seg, doors = room_structure(g.occupied[::-1], 8)
    assert seg == 128
    assert 0.70 <= doors / seg <= 0.95  # 0.83 +- 4 sigma
    # row 0 of the grid is the bottom: the file's top row (a wall) is grid row height - 1
    assert g.occupied[-1, :].sum() >= 64 - 8 and g.occupied[:, 0].sum() >= 64 - 8
    assert not g.occupied[0, 1:8].any()  # the bottom edge is open, as in room-32-32-4
    assert largest_component(g).sum() / g.free_flat.sum() > 0.95


def test_room_map_door_probability_extremes():
    closed = room_map(32, 32, 8, rng(0), door_probability=0.0)
    seg, doors = room_structure(closed.occupied[::-1], 8)
    assert doors == 0
    assert components(closed).max() + 1 == 16  # 4 x 4 sealed rooms
    open_ = room_map(32, 32, 8, rng(0), door_probability=1.0)
    seg, doors = room_structure(open_.occupied[::-1], 8)
    assert doors == seg
    assert pair_connectivity(open_) == 1.0


def test_components_follow_the_no_corner_cutting_rule():
    g = GridMap.from_rows([".@", "@."])  # the two free cells touch only diagonally
    lab = components(g)
    assert sorted(lab.tolist()) == [-1, -1, 0, 1]
    g2 = GridMap.from_rows(["..", "@."])
    assert (components(g2)[g2.free_flat] == 0).all()


# ------------------------------------------------------------- scenarios
def split_map() -> GridMap:
    """8 free columns | wall | 11 free columns, 10 rows: two components."""
    occ = np.zeros((10, 20), dtype=bool)
    occ[:, 8] = True
    return GridMap(occ)


def test_scenario_pairs_stay_in_the_main_component_and_count_skips():
    g = split_map()
    assert pair_connectivity(g) == pytest.approx((80**2 + 110**2) / 190**2)
    sc = scenario_pairs(g, 20, rng(4), min_dist=3)
    assert len(sc) == 20
    assert sc.skipped > 0  # starts drawn in the small part (p = 80/190 each) are thrown away
    assert sc.component_fraction == pytest.approx(110 / 190)
    for p in sc:
        assert p.start[0] > 8 and p.goal[0] > 8


def test_scenario_optimum_is_the_astar_length_and_lengths_spread():
    g = random_map(64, 64, 0.2, rng(5))
    sc = scenario_pairs(g, 12, rng(6), min_dist=8)
    assert len(sc) == 12 and [p.bucket for p in sc] == list(range(12))
    opts = np.array([p.optimum for p in sc])
    if sc.relaxed == 0:
        assert np.all(np.diff(opts) >= 0)  # band k holds pair k
        assert opts.min() >= 8
    assert opts.max() - opts.min() >= 0.5 * (sc.diameter - 8)  # not only short pairs
    main = largest_component(g)
    for p in list(sc)[::3]:
        s, t = int(g.index(*p.start)), int(g.index(*p.goal))
        assert main[s] and main[t] and s != t
        assert g.path_length_cells(exact.astar(g, s, t).cells) == pytest.approx(p.optimum, rel=1e-12)
        assert g.cell_to_world(*p.start) == p.start_xy


def test_scenarios_and_maps_round_trip_through_the_moving_ai_readers(tmp_path):
    g = room_map(40, 24, 6, rng(9))
    (tmp_path / "m.map").write_text(movingai_text(g))
    assert np.array_equal(load_movingai_map(tmp_path / "m.map").grid().occupied, g.occupied)
    sc = scenario_pairs(g, 5, rng(1))
    (tmp_path / "m.scen").write_text(scenario_text(sc, g, "m.map"))
    back = load_scenarios(tmp_path / "m.scen")
    assert [b.start_cell for b in back] == [p.start for p in sc]
    assert [b.goal_cell for b in back] == [p.goal for p in sc]
    assert [b.optimal_length for b in back] == pytest.approx([p.optimum for p in sc], abs=1e-8)


@pytest.mark.parametrize("call", [
    lambda: random_map(64, 64, 1.0, rng()),
    lambda: random_map(64, 64, -0.1, rng()),
    lambda: random_map(64, 64, float("nan"), rng()),
    lambda: random_map(1, 64, 0.1, rng()),
    lambda: random_map(64, 2.5, 0.1, rng()),
    lambda: random_map(64, 64, 0.1, 42),
    lambda: room_map(64, 64, 1, rng()),
    lambda: room_map(0, 64, 8, rng()),
    lambda: room_map(64, 64, 8, rng(), door_probability=1.5),
    lambda: room_map(64, 64, 8, np.random.RandomState(0)),
    lambda: scenario_pairs(random_map(16, 16, 0.0, rng()), 0, rng()),
    lambda: scenario_pairs(random_map(16, 16, 0.0, rng()), 3, rng(), min_dist=0.5),
    lambda: scenario_pairs(random_map(16, 16, 0.0, rng()), 3, rng(), min_dist=100.0),
    lambda: scenario_pairs(GridMap(np.ones((4, 4), dtype=bool)), 3, rng()),
])
def test_bad_arguments_raise_parameter_error(call):
    with pytest.raises(ParameterError):
        call()


# ------------------------------------------------------------- the bench
def test_bench_heldout_tiny_run(tmp_path, capsys):
    from agv_fleet import bench_heldout, cli

    assert "heldout" in cli._BENCHES
    out = tmp_path / "h"
    rc = bench_heldout.main(["--maps", "random-64-64-10", "--pairs", "2", "--seeds", "1", "--out", str(out)])
    assert rc == 0
    table = capsys.readouterr().out
    assert "random-64-64-10" in table and "overall" in table
    data = json.loads((out / "heldout.json").read_text())
    assert data["config"]["map_seed"] == 2026 and data["config"]["seeds"] == [0]
    (row,) = data["maps"]
    for key in ("runs", "successes", "ratio_median", "ratio_p95", "ratio_worst", "hit_rate", "time_median_s",
                "astar_median_s", "dijkstra_median_s", "p95_met", "worst_met", "skipped", "pairs"):
        assert key in row
    assert row["runs"] == 2 and row["pairs"] == 2
    assert row["successes"] == 2 and row["ratio_worst"] >= 1.0 - 1e-9
    assert set(data["overall"]) >= {"p95_met", "worst_met", "all_maps_met"}
    assert 1 <= len(data["worst_cases"]) <= 5
    w = data["worst_cases"][0]
    assert {"map", "pair", "seed", "ratio", "command"} <= set(w)
    assert (out / "maps" / "random-64-64-10.map").exists()
    assert len((out / "runs.jsonl").read_text().splitlines()) == 2
    # the generated map is the one build_map gives (the file and the run agree)
    g = bench_heldout.build_map("random-64-64-10", 2026)
    assert np.array_equal(load_movingai_map(out / "maps" / "random-64-64-10.map").grid().occupied, g.occupied)


@pytest.mark.parametrize("argv", [["--prune-ratio", "1.0"], ["--planner", "astar", "--off", "prune"],
                                  ["--prune-ratio", "nan"]])
def test_bench_heldout_refuses_bad_planner_settings(argv, tmp_path, capsys):
    from agv_fleet import bench_heldout

    with pytest.raises(SystemExit) as exc:
        bench_heldout.main([*argv, "--out", str(tmp_path)])
    assert exc.value.code == 2 and "error:" in capsys.readouterr().err
