"""Tests of the improved artificial potential field (paper section 2)."""

import numpy as np
import pytest

from agv_common.errors import ErrorCode, ParameterError, PlanningError
from agv_common.grid import GridMap
from formation_planner import apf
from formation_planner.planning import validate_cell_path

# A cup whose mouth faces away from the goal: plain APF stalls under its roof.
U_TRAP = [
    "...........",
    "...........",
    ".....G.....",
    "...........",
    "...#####...",
    "...#...#...",
    "...#...#...",
    "...#.S.#...",
    "...........",
    "...........",
    "...........",
]


def _cell(grid, rows, ch):
    r, c = next((i, row.index(ch)) for i, row in enumerate(rows) if ch in row)
    return int(grid.index(c, len(rows) - 1 - r))


def test_attractive_force_by_hand():
    f = apf.attractive_force([[0.0, 0.0], [3.0, 4.0]], (3.0, 4.0), k_att=2.0)
    np.testing.assert_allclose(f, [[6.0, 8.0], [0.0, 0.0]])  # k |X - Xg| toward the goal


def test_classical_repulsion_by_hand():
    f = apf.classical_repulsive_force([[0.0, 0.0], [5.0, 0.0]], [[1.0, 0.0]], k_rep=1.0, rho_0=2.0)
    # rho = 1: (1/1 - 1/2) / 1^2 = 0.5 away from the obstacle; out of range -> 0
    np.testing.assert_allclose(f, [[-0.5, 0.0], [0.0, 0.0]])


def test_improved_repulsion_by_hand():
    f1, f2 = apf.improved_repulsive_force([[0.0, 0.0]], [[1.0, 0.0]], (0.0, 4.0),
                                          eta=1.0, rho_0=2.0, n=0.5)
    # F_rep1 = eta (1/rho - 1/rho0) rho_g^n / rho^2 = 0.5 * 2 / 1 = 1, away (-x)
    np.testing.assert_allclose(f1, [[-1.0, 0.0]])
    # F_rep2 = n/2 eta (1/rho - 1/rho0)^2 rho_g^(n-1) = 0.25 * 0.25 * 0.5, toward the goal
    np.testing.assert_allclose(f2, [[0.0, 0.03125]])


def test_frep1_vanishes_at_the_goal():
    obs = [[1.0, 0.0]]
    mags = []
    for d in (1.0, 1e-2, 1e-4, 0.0):
        f1, f2 = apf.improved_repulsive_force([[0.0, 0.0]], obs, (0.0, d), 1.0, 2.0, 0.5)
        mags.append(np.hypot(*f1[0]))
    assert mags[0] > mags[1] > mags[2] > mags[3]
    np.testing.assert_allclose(mags[3], 0.0, atol=1e-12)
    # classical repulsion does not vanish there
    c = apf.classical_repulsive_force([[0.0, 0.0]], obs, 1.0, 2.0)
    assert np.hypot(*c[0]) > 0.4


def test_resultant_is_sum_and_field_matches_points():
    grid = GridMap.from_rows(["....", ".#..", "....", "..#."])
    p = apf.ApfParams()
    goal = (3.5, 3.5)
    field = apf.force_field(grid, goal, p)
    for c in np.nonzero(grid.free_flat)[0]:
        x = grid.cells_to_world([c])[0]
        obs = apf.grid_obstacle_points(grid, x, p.rho_0)
        np.testing.assert_allclose(field[c], apf.resultant_force(x, obs, goal, p)[0], atol=1e-9)
    x = grid.cells_to_world([int(grid.index(0, 2))])[0]  # (0.5, 2.5), wall square at x in [1, 2]
    obs = apf.grid_obstacle_points(grid, x, p.rho_0)
    assert any(np.allclose(o, [1.0, 2.5]) for o in obs)  # nearest point of the square
    f1, f2 = apf.improved_repulsive_force(x, obs, goal, p.eta, p.rho_0, p.n)
    np.testing.assert_allclose(apf.resultant_force(x, obs, goal, p),
                               apf.attractive_force(x, goal, p.k_att) + f1 + f2)


def test_virtual_target_escapes_u_trap_where_plain_apf_stalls():
    grid = GridMap.from_rows(U_TRAP)
    s, g = _cell(grid, U_TRAP, "S"), _cell(grid, U_TRAP, "G")
    with pytest.raises(PlanningError) as err:
        apf.apf_plan(grid, s, g, params=apf.ApfParams(virtual_targets=False))
    assert err.value.code == ErrorCode.NO_VALID_PATH
    assert "trapped" in str(err.value)
    cp = apf.apf_plan(grid, s, g, params=apf.ApfParams())
    validate_cell_path(grid, cp.cells, s, g)
    assert cp.best_iteration >= 1  # at least one virtual target was placed
    assert len(set(cp.cells.tolist())) == cp.cells.size  # loops removed


def test_virtual_target_formula():
    p = apf.ApfParams(beta_1=2.0, beta_2=3.0)
    # obstacles left of the robot->goal line (goal straight up): more on the left
    obs = np.array([[-1.0, 1.0], [-2.0, 1.0], [1.0, 1.0]])
    t = apf.virtual_target((0.0, 0.0), (4.0, 5.0), obs, p)
    assert t.shape == (2,)
    # X_b is the left obstacle farthest from the line, plus (beta_1, beta_2) toward the goal
    line = np.array([4.0, 5.0]) / np.hypot(4.0, 5.0)
    cross = line[0] * obs[:, 1] - line[1] * obs[:, 0]
    xb = obs[np.argmax(np.where(cross > 0, np.abs(cross), -1))]
    np.testing.assert_allclose(t, xb + [2.0, 3.0])


def test_apf_plan_open_map_is_straight_and_walled_goal_fails():
    grid = GridMap.from_rows(["......"] * 6)
    cp = apf.apf_plan(grid, 0, grid.n_cells - 1)
    np.testing.assert_allclose(grid.path_length_cells(cp.cells), 5 * np.sqrt(2.0))
    walled = GridMap.from_rows(["....#.", "....##", "......"])
    s, g = int(walled.index(0, 0)), int(walled.index(5, 2))
    with pytest.raises(PlanningError) as err:
        apf.apf_plan(walled, s, g, params=apf.ApfParams(max_steps=200))
    assert err.value.code == ErrorCode.NO_VALID_PATH


@pytest.mark.parametrize("kw", [dict(n=1.0), dict(n=0.0), dict(trap_beta=5.0), dict(eta=-1.0),
                                dict(rho_0=0.0), dict(max_steps=-1), dict(trap_window=2)])
def test_parameter_validation(kw):
    with pytest.raises(ParameterError):
        apf.ApfParams(**kw)
