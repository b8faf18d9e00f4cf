"""The switches of formation_planner.aco (issue 12): each one off gives the
paper's behaviour, apf-aco-paper is a planner everywhere a name is taken,
and the planner-ablation bench runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agv_common.errors import ParameterError
from agv_common.grid import SQRT2, GridMap
from formation_planner import aco
from formation_planner.exact import astar
from formation_planner.maps import load_map, package_map
from formation_planner.planning import ACO_PLANNERS, PLANNERS, plan, validate_cell_path

SIMPLE = "benchmarks/paper/paper-simple-10x10.map"
COMPLEX = "benchmarks/paper/paper-complex-10x10.map"
SHORT = dict(n_ants=10, n_iterations=6)


def _grid(rel):
    return load_map(package_map(rel)).grid()


def _open_5x5():
    """Obstacle-free 5 x 5; from cell (0, 2) toward goal (4, 2) the force is +x exactly."""
    grid = GridMap.from_rows(["....."] * 5)
    return grid, int(grid.index(0, 2)), int(grid.index(4, 2))


def test_heuristic_goal_term_off_is_eq13_times_eta_f_by_hand():
    grid, c, goal = _open_5x5()
    p = aco.AcoParams(goal_heuristic=False)  # beta 6, gamma 2, floor 0.05
    h = aco.heuristic_table("apf-aco", grid, goal, p)
    c45 = np.sqrt(0.5)
    # MOVES: +x, +y, -x, -y, (1,1), (-1,1), (-1,-1), (1,-1); (0, 2) has no -x neighbour
    want = {0: 1.0, 1: 0.5**2, 3: 0.5**2, 4: SQRT2**-6 * ((1 + c45) / 2) ** 2,
            7: SQRT2**-6 * ((1 + c45) / 2) ** 2}
    for k, v in want.items():
        np.testing.assert_allclose(h[c, k], v, rtol=1e-12)
    assert h[c, 2] == 0 and h[c, 5] == 0 and h[c, 6] == 0  # off the map
    # one step right the move back (-x) is against the force: the floor, not 0
    c1 = int(grid.index(1, 2))
    np.testing.assert_allclose(h[c1, 2], 0.05**2, rtol=1e-12)
    # the same table for the paper variant, and without eta_F the literal Eq. 13
    np.testing.assert_array_equal(h, aco.heuristic_table("apf-aco-paper", grid, goal, aco.AcoParams()))
    plain = aco.heuristic_table("apf-aco-paper", grid, goal, aco.AcoParams(apf_heuristic=False))
    np.testing.assert_array_equal(plain, aco.heuristic_table("aco", grid, goal, aco.AcoParams()))


def test_heuristic_goal_term_on_adds_octile_distance():
    grid, c, goal = _open_5x5()
    h = aco.heuristic_table("apf-aco", grid, goal, aco.AcoParams(apf_heuristic=False))
    np.testing.assert_allclose(h[c, 0], (1.0 / (1.0 + 3.0)) ** 6)  # to (1, 2): 3 cells from the goal
    np.testing.assert_allclose(h[c, 1], (1.0 / (1.0 + 4.0 + (SQRT2 - 1.0))) ** 6)  # to (0, 3)
    assert aco.apf_factor(grid, goal, aco.AcoParams())[c].argmax() == 0  # the force points +x


def test_shortening_off_returns_a_raw_ant_path(monkeypatch):
    grid = _grid(SIMPLE)

    def boom(*_a, **_k):
        raise AssertionError("shorten_path called with improve off")

    monkeypatch.setattr(aco, "shorten_path", boom)
    cp = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(improve=False, **SHORT),
                 rng=np.random.default_rng(0))
    assert cp.history == cp.raw_history and cp.best_iteration == cp.raw_best_iteration
    np.testing.assert_allclose(grid.path_length_cells(cp.cells), cp.raw_history[-1])
    with pytest.raises(AssertionError, match="improve off"):
        aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT), rng=np.random.default_rng(0))


def test_shortening_on_beats_the_ants_of_the_paper_variant():
    grid = _grid(SIMPLE)
    cp = aco.run("apf-aco-paper", grid, 0, 99, params=aco.AcoParams(improve=True, **SHORT),
                 rng=np.random.default_rng(0))
    assert cp.history[-1] < cp.raw_history[-1] - 1e-9
    np.testing.assert_allclose(cp.history[-1], 9 * SQRT2)


def test_seeding_off_gives_uniform_initial_pheromone():
    grid = _grid(SIMPLE)
    p = aco.AcoParams()
    seeded = aco._colony("apf-aco-paper", grid, 0, 99, p).tau
    assert seeded.max() == pytest.approx(p.tau_init * p.seed_boost) and seeded.min() == pytest.approx(p.tau_init)
    for name in ("apf-aco", "apf-aco-paper"):
        flat = aco._colony(name, grid, 0, 99, aco.AcoParams(apf_seeding=False)).tau
        assert np.all(flat == p.tau_init)


@pytest.mark.parametrize(("adaptive", "constant"), [(False, True), (True, False)])
def test_adaptive_volatility_off_keeps_rho_constant(monkeypatch, adaptive, constant):
    seen = []
    real = aco.global_update_improved

    def spy(tau, grid, best_path, l_best, l_worst, rho, *rest):
        seen.append(rho)
        real(tau, grid, best_path, l_best, l_worst, rho, *rest)

    monkeypatch.setattr(aco, "global_update_improved", spy)
    p = aco.AcoParams(adaptive_rho=adaptive, stagnation_T=1, n_ants=10, n_iterations=15)
    aco.run("apf-aco-paper", _grid(SIMPLE), 0, 99, params=p, rng=np.random.default_rng(1))
    assert len(seen) == 15
    assert (set(seen) == {0.1}) is constant
    if adaptive:
        assert min(seen) == pytest.approx(p.rho_min)


def test_backtracking_off_ants_die_in_dead_ends():
    grid = GridMap.from_rows(["......."])  # start in the middle, goal at the right end, dead end left
    for name, extra in (("aco", {}), ("apf-aco-paper", dict(apf_heuristic=False, apf_seeding=False))):
        p = dict(n_ants=30, n_iterations=1, **extra)
        on = aco.run(name, grid, 3, 6, params=aco.AcoParams(**p), rng=np.random.default_rng(0))
        off = aco.run(name, grid, 3, 6, params=aco.AcoParams(backtrack=False, **p), rng=np.random.default_rng(0))
        assert on.arrived == [30]  # every ant that went left came back
        assert 0 < off.arrived[0] < 30  # those that went left died there
        np.testing.assert_array_equal(off.cells, [3, 4, 5, 6])


def test_eq17_worst_and_best_from_the_same_lengths(monkeypatch):
    seen = []
    real = aco.global_update_improved

    def spy(tau, grid, best_path, l_best, l_worst, *rest):
        seen.append((l_best, l_worst))
        real(tau, grid, best_path, l_best, l_worst, *rest)

    monkeypatch.setattr(aco, "global_update_improved", spy)
    aco.run("apf-aco", _grid(COMPLEX), 0, 99, params=aco.AcoParams(n_ants=1, n_iterations=5),
            rng=np.random.default_rng(2))
    assert seen and all(b == w for b, w in seen)  # one shortened ant is both best and worst


def test_switch_validation_and_resolution():
    for bad in ("yes", 1, 0.0):
        with pytest.raises(ParameterError, match="goal_heuristic"):
            aco.AcoParams(goal_heuristic=bad)
    assert aco.switches("apf-aco", aco.AcoParams()) == aco.VARIANT_SWITCHES["apf-aco"]
    paper = aco.switches("apf-aco-paper", aco.AcoParams())
    assert (paper.goal_heuristic, paper.improve) == (False, False)
    assert paper.apf_heuristic and paper.apf_seeding and paper.adaptive_rho and paper.backtrack
    assert aco.switches("aco", aco.AcoParams(backtrack=False)).backtrack is False
    with pytest.raises(ParameterError, match="classical"):
        aco.switches("aco", aco.AcoParams(improve=True))


def test_paper_variant_is_apf_aco_with_the_paper_switches():
    grid = _grid(COMPLEX)
    sw = {k: getattr(aco.VARIANT_SWITCHES["apf-aco-paper"], k) for k in aco.SWITCHES}
    a = aco.run("apf-aco-paper", grid, 0, 99, params=aco.AcoParams(**SHORT), rng=np.random.default_rng(4))
    b = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT, **sw), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a.cells, b.cells)
    assert a.history == b.history
    every = {k: True for k in aco.SWITCHES}
    c = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT, **every), rng=np.random.default_rng(4))
    d = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT), rng=np.random.default_rng(4))
    np.testing.assert_array_equal(c.cells, d.cells)


@pytest.mark.parametrize("rel", [SIMPLE, COMPLEX])
def test_apf_aco_paper_plans_valid_paths_on_the_paper_maps(rel):
    grid = _grid(rel)
    opt = grid.path_length_cells(astar(grid, 0, 99).cells)
    for seed in range(2):
        r = plan(grid, (0.5, 0.5), (9.5, 9.5), "apf-aco-paper", seed=seed, exact_ends=False)
        assert r.ok, r.message
        cells = np.array([grid.index(*grid.world_to_cell(x, y)) for x, y in r.path])
        validate_cell_path(grid, cells, 0, 99)
        assert not grid.occupied.ravel()[cells].any()
        assert r.grid_length_m >= opt - 1e-9 and r.iterations == 50


def test_paper_planner_name_everywhere(capsys):
    from agv_fleet.cli import main

    assert "apf-aco-paper" in PLANNERS and "apf-aco-paper" in ACO_PLANNERS
    rc = main(["plan", "--json", "--map", str(package_map(SIMPLE)), "--start", "0.5,0.5", "--goal", "9.5,9.5",
               "--planner", "apf-aco-paper", "--ants", "5", "--iterations", "3"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["planner"] == "apf-aco-paper" and out["iterations"] == 3
    assert out["grid_length_m"] >= out["optimum_m"] - 1e-9


def test_planner_ablation_bench_table_and_json(capsys):
    from agv_fleet import bench_planner_ablation as bench
    from agv_fleet.cli import _BENCHES

    assert _BENCHES["planner-ablation"][0] == "agv_fleet.bench_planner_ablation"
    assert _BENCHES["ablation"][0] == "agv_fleet.bench_ablation"
    tiny = ["--seeds", "1", "--maps", "simple-10x10", "--ants", "4", "--iterations", "2"]
    assert bench.main(tiny) == 0
    text = capsys.readouterr().out
    for label, *_ in bench.ablation_rows():
        assert label in text
    for head in ("simple-10x10", "opt 12.7279", "len/opt", "p95", "it0", "hit"):
        assert head in text
    last = len(bench.ablation_rows())
    assert bench.main([*tiny, "--json", "--rows", f"1,{last}"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["bench"] == "planner-ablation" and out["seeds"] == 1
    assert [r["row"] for r in out["rows"]] == ["paper (apf-aco-paper)", "full (apf-aco)"]
    row = out["rows"][0]
    for key in ("map", "switches", "ok_rate", "hit_rate", "ratio_mean", "ratio_p95", "it_best_median",
                "it_raw_best_median", "time_median_s"):
        assert key in row
    assert row["switches"]["goal_heuristic"] is False and out["rows"][1]["switches"]["improve"] is True
    np.testing.assert_allclose(out["maps"][0]["optimum"], [9 * SQRT2])


def test_planner_ablation_sweep_runs(capsys):
    from agv_fleet import bench_planner_ablation as bench

    assert bench.main(["--sweep", "--seeds", "1", "--sweep-maps", "simple-10x10", "--ants", "3",
                       "--iterations", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    labels = {r["row"] for r in out["rows"]}
    assert out["mode"] == "sweep" and "defaults" in labels and "gamma=0" in labels and "rho_min=0.01" in labels
    assert all(r["planner"] == "apf-aco-paper" for r in out["rows"])


def test_table3_planners_option_is_checked():
    from agv_fleet import bench_table3

    assert "apf-aco-paper" in bench_table3.TABLE1_PLANNERS
    assert "apf-aco-paper" in [row[1] for row in bench_table3.PLANNERS]
    with pytest.raises(SystemExit) as err:
        bench_table3.main(["--planners", "aco,bogus", "--out", "/nonexistent/never-written"])
    assert err.value.code == 2


def test_prune_stops_every_ant_whose_walk_passes_the_limit():
    grid = _grid("benchmarks/movingai/room-32-32-4.map")
    free = np.flatnonzero(grid.free_flat)
    start, goal = int(free[0]), int(free[-1])
    col = aco._colony("apf-aco", grid, start, goal, aco.AcoParams())
    free_walk = aco._walk(col, np.random.default_rng(2))
    arrived = free_walk.length[free_walk.reached]
    assert arrived.size >= 2 and arrived.max() > arrived.min() * 1.05  # walks of several lengths
    limit = float(np.median(arrived))
    col = aco._colony("apf-aco", grid, start, goal, aco.AcoParams())  # fresh pheromone
    pruned = aco._walk(col, np.random.default_rng(2), prune_len=limit)
    assert not pruned.active.any()
    # an ant stops in the step that takes it past the limit (a step is at most sqrt 2)
    assert pruned.length.max() <= limit + SQRT2 + 1e-9
    assert np.all(pruned.length[~pruned.reached] > limit)
    assert pruned.reached.sum() < free_walk.reached.sum()


def test_prune_is_ours_and_off_in_the_paper_variant():
    assert aco.VARIANT_SWITCHES["apf-aco"].prune and aco.VARIANT_SWITCHES["geodesic-aco"].prune
    assert not aco.VARIANT_SWITCHES["apf-aco-paper"].prune
    assert not aco.VARIANT_SWITCHES["aco"].prune and not aco.VARIANT_SWITCHES["aco-goal"].prune
    with pytest.raises(ParameterError):
        aco.switches("aco", aco.AcoParams(prune=True))  # the classical variants take only backtrack
    for bad in (1.0, 0.5, float("inf"), float("nan")):
        with pytest.raises(ParameterError, match="prune_ratio"):
            aco.AcoParams(prune_ratio=bad)
    # off: no walk is cut, so the colony runs as before the switch existed
    grid = _grid(COMPLEX)
    off = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT, prune=False), rng=np.random.default_rng(1))
    huge = aco.run("apf-aco", grid, 0, 99, params=aco.AcoParams(**SHORT, prune_ratio=1e9),
                   rng=np.random.default_rng(1))
    np.testing.assert_array_equal(off.cells, huge.cells)
    assert off.raw_history == huge.raw_history and off.arrived == huge.arrived
