"""Fleet files nobody tuned, driven offline through the nodes' own cores
(agv_fleet.offline): an off-centre goal, a formation wider than an aisle, a
start facing away from the path, the weave gone on a straight leg, and the
regression fleets kept under tests/fleets/."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest
import yaml

from agv_common.grid import GridMap
from agv_fleet.fleet import FleetError, load_fleet, parse_fleet
from agv_fleet.offline import agv_distance, run_offline, wall_clearance
from agv_ros.schemas import FORMATION
from formation_control.metrics import error_figures
from formation_planner.maps import write_nav2_map

HERE = pathlib.Path(__file__).resolve().parent
CONTROL = {"rate_hz": 20.0, "epsilon": 0.1, "desired_speed": 0.8, "k": 0.2, "lookahead": 1.0, "max_v": 1.0,
           "max_omega": 1.5, "xy_goal_tolerance": 0.25, "odom_timeout_s": 0.5}
SIM = {"dt": 0.05, "radius": 0.3, "max_v": 1.0, "min_v": -0.3, "max_omega": 1.5, "max_accel": 1.0, "max_alpha": 3.0}
WEDGE = [[-0.9, 0.5], [-1.1, -0.7]]


def _map(tmp_path: pathlib.Path, rows: list[str]) -> str:
    grid = GridMap.from_rows(rows, resolution=1.0)
    path = tmp_path / "map.yaml"
    write_nav2_map(grid, path)
    return str(path)


def _fleet(map_yaml: str, start, goal, slots, *, graph=None, control=None, offsets=None):
    """A fleet file as a user writes it: followers in their slots around the
    leader's start (``offsets``: per follower index, metres off its slot)."""
    x, y, th = start
    c, s = np.cos(th), np.sin(th)
    agvs = [{"name": "agv1", "role": "leader", "start": list(start), "goal": list(goal)}]
    for i, (sx, sy) in enumerate(slots):
        dx, dy = (offsets or {}).get(i, (0.0, 0.0))
        agvs.append({"name": f"agv{i + 2}", "role": "follower", "slot": [sx, sy],
                     "start": [float(x + c * sx - s * sy + dx), float(y + s * sx + c * sy + dy), th]})
    doc = {"map": map_yaml, "planner": {"planner": "astar"}, "control": {**CONTROL, **(control or {})},
           "sim": dict(SIM), "agvs": agvs}
    if graph:
        doc["graph"] = graph
    return parse_fleet(doc)


def _check(run, grid_path: str):
    from formation_planner.maps import load_map

    grid = load_map(grid_path).grid()
    assert run.plan.ok, run.plan.message
    assert run.collisions == []
    assert run.reached, f"not reached by t = {run.t[-1]:.1f} s"
    assert wall_clearance(run, grid) > 0.0
    assert agv_distance(run) >= 2 * 0.3


OPEN = ["." * 24] * 12


def test_off_centre_goal_is_reached_within_tolerance(tmp_path):
    m = _map(tmp_path, OPEN)
    goal = (19.37, 6.81)  # not a cell centre
    run = run_offline(_fleet(m, (3.2, 5.3, 0.0), goal, WEDGE))
    _check(run, m)
    np.testing.assert_allclose(run.plan.path[-1], goal)  # the path ends where the user asked
    assert np.hypot(*(run.pose[-1, 0, :2] - goal)) <= 0.25


def test_goal_yaw_is_the_leaders_last_turn(tmp_path):
    m = _map(tmp_path, OPEN)
    goal = (17.6, 6.2, 2.0)  # arrive facing 2 rad (the last leg runs along +x)
    run = run_offline(_fleet(m, (3.2, 5.3, 0.0), goal, WEDGE))
    _check(run, m)
    assert abs(np.angle(np.exp(1j * (run.pose[-1, 0, 2] - goal[2])))) <= 0.25
    assert np.hypot(*(run.pose[-1, 0, :2] - goal[:2])) <= 0.25


def test_a_goal_yaw_across_the_last_leg_is_turned_to_before_arrival(tmp_path):
    """The path runs north up the west aisle and the goal asks for west: the
    leader creeps into the goal's tolerance (Eq. 28 slows it in proportion to
    the distance left), turns in place, and only then has the formation
    arrived. The arrival rule without the goal's yaw called it arrived at
    72.15 s, standing within the tolerance still facing north."""
    path = tmp_path / "yaw.yaml"
    path.write_text("""map: warehouse
agvs:
  - {name: north, role: leader, start: [3.0, 22.0, 1.5708], goal: [3.0, 40.0, 3.1416]}
  - {name: n_left, role: follower, start: [2.0, 21.6, 1.5708], slot: [-0.4, 1.0]}
  - {name: n_right, role: follower, start: [4.0, 21.6, 1.5708], slot: [-0.4, -1.0]}
graph: {n_left: [north], n_right: [north, n_left]}
""")
    run = run_offline(load_fleet(path))
    assert run.reached and run.collisions == []
    tol = FORMATION["yaw_goal_tolerance"].default
    assert abs(math.remainder(run.pose[-1, 0, 2] - math.pi, 2 * math.pi)) <= tol
    assert np.hypot(run.pose[-1, 0, 0] - 3.0, run.pose[-1, 0, 1] - 40.0) <= FORMATION["xy_goal_tolerance"].default


@pytest.mark.parametrize("graph", [None, {"agv2": ["agv1"], "agv3": ["agv2"]}], ids=["star", "chain"])
def test_the_formation_turns_round_its_leader_to_the_goals_yaw(tmp_path, graph):
    """A line abreast drives east to a goal that faces north: at the goal the
    leader turns, and the slots turn round it with it, so the line ends
    across the goal's yaw (east-west), not across the last leg's. Before,
    the followers stood north and south of the leader (the slots of the
    last leg), 1.4 m from where the goal's yaw puts them. In the chain agv3
    does not hear the leader: it gets the turn relayed with the leader's
    progress (``ArcEstimate.turn_rad``)."""
    m = _map(tmp_path, OPEN)
    goal = (16.0, 6.0, 0.5 * math.pi)
    abreast = [[0.0, 1.0], [0.0, -1.0]]
    run = run_offline(_fleet(m, (3.0, 6.0, 0.0), goal, abreast, graph=graph))
    _check(run, m)
    np.testing.assert_allclose(run.formations[0].plan.path[-1], goal[:2])  # the path ends at the goal
    lead = run.pose[-1, 0]
    assert abs(math.remainder(lead[2] - goal[2], 2 * math.pi)) <= FORMATION["yaw_goal_tolerance"].default
    c, s = math.cos(lead[2]), math.sin(lead[2])  # the slots turned as far as the leader (within the yaw tolerance)
    for k, (sx, sy) in enumerate(abreast, start=1):
        want = lead[:2] + np.array([c * sx - s * sy, s * sx + c * sy])
        assert np.hypot(*(run.pose[-1, k, :2] - want)) <= FORMATION["xy_goal_tolerance"].default, k
    # the last recorded slots (what arrival checked) are the turned ones
    np.testing.assert_allclose(run.desired[-1, 1:], run.pose[-1, 1:, :2], atol=FORMATION["xy_goal_tolerance"].default)


def test_formation_wider_than_the_aisle_passes_it(tmp_path):
    # a 3 m wide aisle (x 12..22) between two shelf blocks; the V is 4 m wide
    block = "." * 11 + "#" * 11 + "." * 22
    rows = ["." * 44] * 2 + [block] * 5 + ["." * 44] * 3 + [block] * 5 + ["." * 44] * 2
    m = _map(tmp_path, rows)
    v5 = [[-1.0, 1.0], [-1.0, -1.0], [-2.0, 2.0], [-2.0, -2.0]]
    run = run_offline(_fleet(m, (4.5, 9.5, 0.0), (40.3, 9.6), v5))
    _check(run, m)
    assert run.sigma.min() < 1.0  # it contracted (re-ordered toward a column) in the aisle
    assert run.sigma[-1] == 2.0  # and recovered the user's V after it
    fig = error_figures(run.t, run.pose, run.desired, run.leader_index)
    assert fig["rms_m"] < 0.3 and fig["max_m"] < 1.0  # re-ordering into the column lags the slots by < 1 m


def test_start_facing_away_from_the_path(tmp_path):
    m = _map(tmp_path, OPEN)
    square = [[0.0, -1.2], [-1.2, 0.0], [-1.2, -1.2]]
    fleet = _fleet(m, (8.0, 6.5, np.pi), (20.4, 6.2), square)  # faces -x, the goal is at +x
    run = run_offline(fleet)
    _check(run, m)
    yaw0 = run.pose[0, 0, 2]
    assert abs(np.angle(np.exp(1j * (yaw0 - np.pi)))) < 1e-9
    # the formation turned round the leader in place before it moved
    moved = np.flatnonzero(np.hypot(*(run.pose[:, 0, :2] - run.pose[0, 0, :2]).T) > 0.3)[0]
    assert abs(np.angle(np.exp(1j * run.pose[moved, 0, 2]))) < 0.3


def _straight(tmp_path, control):
    m = _map(tmp_path, ["." * 40] * 9)
    # agv3 hears the leader and agv2 (in-degree 2) and starts 0.3 m beside its slot
    return m, _fleet(m, (2.5, 4.5, 0.0), (37.2, 4.5), WEDGE, graph={"agv2": ["agv1"], "agv3": ["agv1", "agv2"]},
                     control=control, offsets={1: (0.0, 0.3)})


def test_no_weave_on_a_straight_leg(tmp_path):
    m, fleet = _straight(tmp_path, {})
    run = run_offline(fleet)
    _check(run, m)
    fig = error_figures(run.t, run.pose, run.desired, run.leader_index)
    assert fig["oscillation_m"] < 0.05
    # the paper's Eq. 27 sum with clipped saturation (the two causes of the weave) on the same fleet
    m, old = _straight(tmp_path, {"normalize_by_degree": False, "scale_saturation": False, "epsilon": 0.2})
    run_old = run_offline(old)
    old_fig = error_figures(run_old.t, run_old.pose, run_old.desired, run_old.leader_index)
    assert old_fig["oscillation_m"] > 2 * fig["oscillation_m"]


REGRESSION = sorted((HERE / "fleets").glob("*.yaml"))


@pytest.mark.slow
@pytest.mark.parametrize("path", REGRESSION, ids=[p.stem for p in REGRESSION])
def test_regression_fleets(path):
    """Fleet files that once failed (the reason is the file's first comment
    line); each must now arrive with no collision, or be refused with the
    message its ``# refused:`` line names, or still fail as its ``# xfail:``
    line says (the test fails when it starts to pass)."""
    text = path.read_text()
    refused = [ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("# refused:")]
    known = [ln.split(":", 1)[1].strip() for ln in text.splitlines() if ln.startswith("# xfail:")]
    if known:
        run = run_offline(load_fleet(path))
        assert not (run.reached and not run.collisions), f"{path.name} passes now: drop its '# xfail' line"
        pytest.xfail(known[0])
    if refused:
        with pytest.raises(FleetError, match=refused[0]):
            load_fleet(path)
        return
    fleet = load_fleet(path)
    run = run_offline(fleet)
    assert run.collisions == [] and run.reached, (yaml.safe_dump(fleet.leader.goal), run.collisions[:3])
