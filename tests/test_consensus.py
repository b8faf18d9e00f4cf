"""Tests of formation_control.consensus (paper section 4.2, Eqs. 26-28)."""

from dataclasses import replace

import numpy as np
import pytest

from agv_common.errors import ParameterError
from formation_control.consensus import (
    FollowerGains,
    LeaderGains,
    consensus_displacements,
    follower_command,
    formation_error,
    formation_heading,
    leader_command,
    leader_speed,
    slot_offsets,
)
from formation_control.graph import CommGraph

DT = 0.05
NAMES = ("L", "F1", "F2", "F3")
# F3 hears only F1 and F2 (two hops from the leader)
EDGES = (("F1", "L"), ("F2", "L"), ("F1", "F2"), ("F2", "F1"), ("F3", "F1"), ("F3", "F2"))
SLOTS = np.array([[0.0, 0.0], [-2.0, 1.0], [-2.0, -1.0], [-4.0, 0.0]])


def _odom(pose, vel=(0.0, 0.0)):
    return np.concatenate([pose, vel])


def _run_point_model(graph, x, yaw, leader_pose, leader_vel, steps, gains):
    """Every follower calls follower_command with only its neighbours' odometry."""
    x = x.copy()
    for _ in range(steps):
        odom = np.column_stack([x, yaw, np.zeros((graph.n, 2))])
        odom[0] = _odom(leader_pose, leader_vel)
        new = x.copy()
        for f in graph.followers:
            i = graph.index[f]
            j = [graph.index[n] for n in graph.neighbours(f)]
            c = follower_command(x[i], SLOTS[i], odom[j], SLOTS[j], gains, DT,
                                 heading_weights=graph.heading_weights(f))
            new[i] = x[i] + c.velocity * DT  # Eq. 26 point model
            yaw[i] = c.heading_rad  # a point robot "faces" the formation heading
        x = new
    return x


def test_follower_law_reaches_offsets():
    g = CommGraph(NAMES, EDGES, "L")
    gains = FollowerGains(epsilon=0.2, feedforward=False)
    g.check_gain(gains.epsilon)
    rng = np.random.default_rng(7)
    x = SLOTS + rng.normal(scale=3.0, size=SLOTS.shape)
    x[0] = 0.0
    yaw = np.zeros(4)
    x = _run_point_model(g, x, yaw, np.zeros(3), (0.0, 0.0), 400, gains)
    err = formation_error(np.zeros(3), x, SLOTS)
    assert np.max(np.abs(err)) < 1e-6


def test_offsets_rotate_with_leader_heading():
    g = CommGraph(NAMES, EDGES, "L")
    gains = FollowerGains(epsilon=0.2, feedforward=False)
    leader = np.array([10.0, 5.0, np.pi / 2])  # leader turned 90 degrees left
    x = np.array([[10.0, 5.0], [0.0, 0.0], [3.0, 3.0], [-5.0, 0.0]])
    yaw = np.zeros(4)
    x = _run_point_model(g, x, yaw, leader, (0.0, 0.0), 600, gains)
    rotated = np.array([[0.0, 0.0], [-1.0, -2.0], [1.0, -2.0], [0.0, -4.0]])
    np.testing.assert_allclose(x, leader[:2] + rotated, atol=1e-6)
    # F3 never hears the leader but learned its heading through F1/F2
    np.testing.assert_allclose(yaw[3], np.pi / 2, atol=1e-9)
    np.testing.assert_allclose(slot_offsets([0, 0], [[1.0, 0.0]], np.pi / 2), [[0.0, 1.0]],
                               atol=1e-15)


def test_single_call_is_eq27():
    own, slot = np.array([1.0, 2.0]), np.array([-2.0, 1.0])
    nb = np.array([_odom([0.0, 0.0, 0.0]), _odom([3.0, 0.0, 0.0])])
    nbs = np.array([[0.0, 0.0], [-2.0, -1.0]])
    c = follower_command(own, slot, nb, nbs, FollowerGains(epsilon=0.1, feedforward=False, normalized=False), DT)
    r = nbs - slot
    expected = 0.1 * np.sum(nb[:, :2] - own - r, axis=0) / DT
    np.testing.assert_allclose(c.velocity, expected)
    np.testing.assert_allclose(c.error, np.sum(nb[:, :2] - own - r, axis=0) / 2)
    # normalized (the default): the same sum divided by the in-degree (2 here)
    cn = follower_command(own, slot, nb, nbs, FollowerGains(epsilon=0.1, feedforward=False), DT)
    np.testing.assert_allclose(cn.velocity, expected / 2)


def test_consensus_displacements_match_per_robot_law():
    g = CommGraph(NAMES, EDGES, "L")
    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 2))
    theta = 0.7
    u = consensus_displacements(g, x, SLOTS, theta, 0.2)
    assert np.all(u[0] == 0)
    gains = FollowerGains(epsilon=0.2, feedforward=False, normalized=False)  # Eq. 27 as written
    for f in g.followers:
        i = g.index[f]
        j = [g.index[n] for n in g.neighbours(f)]
        odom = np.column_stack([x[j], np.full(len(j), theta), np.zeros((len(j), 2))])
        c = follower_command(x[i], SLOTS[i], odom, SLOTS[j], gains, DT)
        np.testing.assert_allclose(c.velocity * DT, u[i], atol=1e-12)


def test_feedforward_removes_lag_behind_moving_leader():
    slot = np.array([-2.0, 1.0])
    v, yaw = 1.0, 0.3
    for ff in (True, False):
        gains = FollowerGains(epsilon=0.1, feedforward=ff)
        # steady state: follower exactly in its slot, leader moving at v along yaw
        lead = np.array([0.0, 0.0, yaw])
        own = formation_error(lead, [[0.0, 0.0]], [[0.0, 0.0]])[0] + slot @ np.array(
            [[np.cos(yaw), np.sin(yaw)], [-np.sin(yaw), np.cos(yaw)]])
        c = follower_command(own, slot, [_odom(lead, (v, 0.0))], [[0.0, 0.0]], gains, DT)
        speed_along = c.velocity @ np.array([np.cos(yaw), np.sin(yaw)])
        # without feed-forward the follower has zero velocity in its slot: it must lag
        np.testing.assert_allclose(speed_along, v if ff else 0.0, atol=1e-12)
    # rotation term: leader turning at omega, slot velocity = omega x R p
    gains = FollowerGains(epsilon=0.1)
    c = follower_command(slot, slot, [_odom([0, 0, 0], (0.0, 0.5))], [[0.0, 0.0]], gains, DT)
    np.testing.assert_allclose(c.velocity, 0.5 * np.array([-slot[1], slot[0]]), atol=1e-12)


def test_formation_heading_circular_mean():
    assert formation_heading([np.pi - 0.1, -np.pi + 0.1]) == pytest.approx(np.pi)
    assert formation_heading([0.0, 1.0], [1.0, 0.0]) == pytest.approx(0.0)
    with pytest.raises(ParameterError, match="at least one > 0"):
        formation_heading([0.0, 1.0], [0.0, 0.0])


def test_leader_speed_saturates_and_vanishes():
    g = LeaderGains()  # u_1d = 1.5, k = 0.2, m = 0
    assert leader_speed(0.0, g) == 0.0
    np.testing.assert_allclose(leader_speed(1e6, g), 1.5, rtol=1e-5)
    s = leader_speed(np.array([1.0, 10.0, 100.0]), g)
    assert np.all(np.diff(s) > 0) and np.all(s < 1.5)
    np.testing.assert_allclose(s[1], 3 / np.pi * np.arctan(2.0))  # chi = (3/pi) arctan


def test_leader_tracks_path_and_stops_at_goal():
    gains = LeaderGains(lookahead_m=2.0, xy_goal_tolerance=0.05)
    path = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 0.0], [100.0, 100.0]])
    pos, k = np.array([0.0, -1.0]), 0
    speeds, done_at = [], None
    for step in range(40000):
        c = leader_command(pos, path, k, gains)
        assert c.progress_index >= k
        k = c.progress_index
        if c.done:
            done_at = step
            break
        speeds.append(c.speed_mps)
        pos = pos + c.velocity * DT
    assert done_at is not None
    assert np.hypot(*(pos - path[-1])) <= 0.05
    assert max(speeds) <= 1.5 and max(speeds) > 1.45  # saturates at u_1d on the long legs
    assert speeds[-1] < 0.05  # slowed down before the goal
    assert k == 1  # last segment starts at given point 1 (its repeat, point 2, is skipped)
    c = leader_command(path[-1], path, 2, gains)
    assert c.done and np.all(c.velocity == 0)


def test_leader_command_errors_and_single_point():
    g = LeaderGains()
    with pytest.raises(ParameterError, match="path is empty"):
        leader_command([0, 0], np.zeros((0, 2)), 0, g)
    with pytest.raises(ParameterError, match="finite"):
        leader_command([0, 0], [[0, 0], [np.nan, 1]], 0, g)
    c = leader_command([0.0, 0.0], [[3.0, 4.0]], 0, g)
    np.testing.assert_allclose(c.distance_to_goal_m, 5.0)
    np.testing.assert_allclose(c.velocity / c.speed_mps, [0.6, 0.8])
    with pytest.raises(ParameterError, match="epsilon"):
        FollowerGains(epsilon=0.0)
    with pytest.raises(ParameterError, match="lookahead_m"):
        LeaderGains(lookahead_m=-1.0)


def test_leader_slows_into_a_turn_only_when_asked():
    # an L-shaped path: 20 m east, then 20 m north
    path = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]])
    paper = LeaderGains(desired_speed_mps=1.0, lookahead_m=1.0)
    regulated = replace(paper, turn_slowdown=2.0, turn_preview_m=3.0)
    far = [5.0, 0.0, 0.0]       # 15 m before the corner: nothing ahead within 3 m
    near = [18.5, 0.0, 0.0]     # 1.5 m before a 90 degree turn
    for pos in (far, near):
        assert leader_command(pos, path, 0, paper).speed_mps > 0.8
    np.testing.assert_allclose(leader_command(far, path, 0, regulated).speed_mps,
                               leader_command(far, path, 0, paper).speed_mps)
    np.testing.assert_allclose(leader_command(near, path, 0, regulated).speed_mps,
                               leader_command(near, path, 0, paper).speed_mps / (1 + 2.0 * np.pi / 2))
    with pytest.raises(ParameterError):
        LeaderGains(turn_slowdown=-1.0)
