"""Tests of the classical and improved ACO (paper section 3)."""

import numpy as np
import pytest

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import SQRT2, GridMap
from formation_planner import aco
from formation_planner.exact import astar
from formation_planner.geometry import shorten_path
from formation_planner.maps import load_map, package_map
from formation_planner.planning import plan, validate_cell_path

SIMPLE = "benchmarks/paper/paper-simple-10x10.map"
COMPLEX = "benchmarks/paper/paper-complex-10x10.map"


def _grid(rel):
    return load_map(package_map(rel)).grid()


def test_local_update_eq16_by_hand():
    tau = np.ones((3, 8))
    aco.local_update(tau, np.array([0, 2]), np.array([1, 4]), lam=0.1, tau_0=0.1)
    np.testing.assert_allclose(tau[0, 1], 0.9 * 1.0 + 0.1 * 0.1)
    np.testing.assert_allclose(tau[2, 4], 0.91)
    assert np.count_nonzero(tau != 1.0) == 2


def test_global_updates_eq14_17_by_hand():
    grid = GridMap.from_rows(["..."])  # cells 0 - 1 - 2, moves +x (col 0) and -x (col 2)
    path = np.array([0, 1, 2])
    tau = np.ones((3, 8))
    aco.global_update_classical(tau, grid, [path, path], [2.0, 2.0], rho=0.1, q=10.0)
    np.testing.assert_allclose(tau[0, 0], 0.9 + 2 * 10.0 / 2.0)  # Eqs. 14-15
    np.testing.assert_allclose(tau[1, 2], 0.9)
    tau = np.ones((3, 8))
    aco.global_update_improved(tau, grid, path, l_best=2.0, l_worst=4.0, rho=0.1, epsilon=0.5,
                               tau_min=0.0001, tau_max=100.0)
    np.testing.assert_allclose(tau[[0, 1], [0, 0]], 0.9 + 0.5 * 4.0 / 2.0)  # Eq. 17
    np.testing.assert_allclose(tau[1, 2], 0.9)
    tau = np.ones((3, 8))
    aco.global_update_improved(tau, grid, path, 2.0, 4.0, 0.1, 0.5, tau_min=0.95, tau_max=1.5)
    np.testing.assert_allclose(tau[0, 0], 1.5)  # bounded above
    np.testing.assert_allclose(tau[1, 2], 0.95)  # bounded below


def test_adaptive_volatility_eq18():
    p = aco.AcoParams(stagnation_T=5, gamma_rho=0.9, rho_min=0.06)
    assert aco.adapt_volatility(0.1, 4, p) == 0.1
    np.testing.assert_allclose(aco.adapt_volatility(0.1, 5, p), 0.09)
    np.testing.assert_allclose(aco.adapt_volatility(0.065, 9, p), 0.06)
    np.testing.assert_allclose(aco.adapt_volatility(0.059, 9, p), 0.06)


def test_literal_eq13_heuristic_has_no_goal_direction():
    grid = _grid(SIMPLE)
    p = aco.AcoParams()
    h1 = aco.heuristic_table("aco", grid, 99, p)
    h2 = aco.heuristic_table("aco", grid, 0, p)
    np.testing.assert_array_equal(h1, h2)
    valid = grid.neighbour_table >= 0
    np.testing.assert_allclose(h1[valid & (np.arange(8) < 4)], 1.0)
    np.testing.assert_allclose(h1[valid & (np.arange(8) >= 4)], SQRT2**-6)
    assert np.all(h1[~valid] == 0)


def test_seeded_pheromone_is_higher_near_apf_path():
    grid = _grid(SIMPLE)
    p = aco.AcoParams()
    tau = aco.initial_pheromone(grid, 0, 99, p, seeded=True)
    assert tau.max() == pytest.approx(p.tau_init * p.seed_boost)
    assert tau.min() == pytest.approx(p.tau_init)
    flat = aco.initial_pheromone(grid, 0, 99, p, seeded=False)
    assert np.all(flat == p.tau_init)


@pytest.mark.parametrize("name", aco.VARIANTS)
def test_paths_valid_and_lengths_octile(name):
    grid = _grid(COMPLEX)
    params = aco.AcoParams(n_iterations=10)
    cp = aco.run(name, grid, 0, 99, params=params, rng=np.random.default_rng(3))
    validate_cell_path(grid, cp.cells, 0, 99)
    assert len(set(cp.cells.tolist())) == cp.cells.size
    ix, iy = grid.unravel(cp.cells)
    diag = int(np.sum((np.abs(np.diff(ix)) == 1) & (np.abs(np.diff(iy)) == 1)))
    straight = cp.cells.size - 1 - diag
    np.testing.assert_allclose(grid.path_length_cells(cp.cells), straight + diag * SQRT2)
    assert cp.iterations == 10 and len(cp.history) == 10
    assert 1 <= cp.best_iteration <= 10
    np.testing.assert_allclose(cp.history[-1], grid.path_length_cells(cp.cells))
    assert all(a >= b for a, b in zip(cp.history, cp.history[1:], strict=False))
    assert cp.history[cp.best_iteration - 1] == cp.history[-1]


def test_reproducible_by_seed():
    grid = _grid(COMPLEX)
    p = aco.AcoParams(n_iterations=8)
    for name in ("aco", "apf-aco"):
        a = aco.run(name, grid, 0, 99, params=p, rng=np.random.default_rng(7))
        b = aco.run(name, grid, 0, 99, params=p, rng=np.random.default_rng(7))
        np.testing.assert_array_equal(a.cells, b.cells)
        assert a.history == b.history and a.best_iteration == b.best_iteration


def test_apf_aco_hits_optimum_on_paper_simple():
    grid = _grid(SIMPLE)
    for seed in range(3):
        r = plan(grid, (0.5, 0.5), (9.5, 9.5), "apf-aco", seed=seed)
        assert r.ok
        np.testing.assert_allclose(r.length_m, 9 * SQRT2)


def test_backtracking_ants_solve_the_maze():
    grid = _grid("benchmarks/movingai/maze-32-32-2.map")
    s, g = int(grid.index(1, 30)), int(grid.index(31, 0))  # Moving AI (1,1) -> (31,31)
    opt = grid.path_length_cells(astar(grid, s, g).cells)
    p = aco.AcoParams(n_ants=10, n_iterations=2)
    for name in ("aco", "apf-aco"):
        cp = aco.run(name, grid, s, g, params=p, rng=np.random.default_rng(1))
        validate_cell_path(grid, cp.cells, s, g)
        assert np.isfinite(cp.history[0])  # found in the very first iteration
        assert grid.path_length_cells(cp.cells) >= opt - 1e-9


def test_shorten_path_never_longer():
    grid = _grid(COMPLEX)
    rng = np.random.default_rng(0)
    cp = aco.run("aco", grid, 0, 99, params=aco.AcoParams(n_iterations=1), rng=rng)
    short = shorten_path(grid, cp.cells)
    validate_cell_path(grid, short, 0, 99)
    assert grid.path_length_cells(short) <= grid.path_length_cells(cp.cells) + 1e-12


def test_unreachable_goal_and_unknown_variant():
    grid = GridMap.from_rows(["..#..", "..#..", "..#.."])
    with pytest.raises(PlanningError) as err:
        aco.run("apf-aco", grid, 0, 4, params=aco.AcoParams(n_iterations=2))
    assert err.value.code == ErrorCode.NO_VALID_PATH
    with pytest.raises(PlanningError) as err:
        aco.run("bogus", grid, 0, 1)
    assert err.value.code == ErrorCode.INVALID_PLANNER


@pytest.mark.parametrize("kw", [dict(n_ants=-1), dict(n_ants=0), dict(rho=1.5), dict(rho=0.0),
                                dict(alpha=-1.0), dict(local_lambda=1.0), dict(epsilon=0.0),
                                dict(tau_min=30.0), dict(rho_min=0.5), dict(gamma_rho=1.0),
                                dict(seed_boost=0.5), dict(max_steps=-3)])
def test_parameter_validation(kw):
    with pytest.raises(ParameterError):
        aco.AcoParams(**kw)


def test_a_walled_off_goal_is_refused_before_any_ant_walks():
    occ = np.zeros((200, 200), dtype=bool)
    occ[:, 120] = True  # a wall across the map: both ends free, no route
    grid = GridMap(occ)
    assert grid.free_flat.sum() > aco.AcoParams().coarse_above  # the coarse-to-fine path is taken
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    with pytest.raises(PlanningError) as err:
        aco.run("apf-aco", grid, grid.index(10, 10), grid.index(190, 190), rng=rng)
    assert err.value.code == ErrorCode.NO_VALID_PATH and "walled off" in str(err.value)
    assert rng.bit_generator.state == before  # no ant drew a random number
