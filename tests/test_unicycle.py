"""Tests of formation_control.unicycle and the measured-vs-predicted contraction."""

import numpy as np
import pytest

from agv_common.errors import ParameterError
from agv_common.limits import AgvLimits
from formation_control.unicycle import (
    UnicycleGains,
    limit_command,
    planar_to_unicycle,
    unicycle_command,
)

LIM = AgvLimits(max_v_mps=1.0, min_v_mps=-0.3, max_omega_radps=1.5, max_accel_mps2=1.0,
                max_alpha_radps2=3.0)
DT = 0.05


def test_lookahead_linearisation_is_exact_for_the_point():
    g = UnicycleGains(lookahead_b_m=0.5)
    yaw = 0.4
    u = np.array([0.3, -0.2])
    v, w = planar_to_unicycle(u, yaw, g)
    # velocity of the point b ahead: v*e(yaw) + b*w*e(yaw + 90 deg)
    pt = v * np.array([np.cos(yaw), np.sin(yaw)]) + 0.5 * w * np.array([-np.sin(yaw),
                                                                         np.cos(yaw)])
    np.testing.assert_allclose(pt, u, atol=1e-12)


def test_heading_mode():
    g = UnicycleGains(mode="heading", heading_gain_per_s=2.0)
    np.testing.assert_allclose(planar_to_unicycle([0.0, 1.0], 0.0, g), [0.0, np.pi], atol=1e-12)
    np.testing.assert_allclose(planar_to_unicycle([1.0, 0.0], 0.0, g), [1.0, 0.0])
    np.testing.assert_array_equal(planar_to_unicycle([1e-4, 0.0], 1.0, g), [0.0, 0.0])


def test_command_within_limits_and_acceleration_clamped():
    rng = np.random.default_rng(0)
    u = rng.normal(scale=5.0, size=(200, 2))
    yaw = rng.uniform(-np.pi, np.pi, 200)
    prev = np.column_stack([rng.uniform(-0.3, 1.0, 200), rng.uniform(-1.5, 1.5, 200)])
    out = unicycle_command(u, yaw, prev, DT, LIM)
    assert out.shape == (200, 2)
    assert np.all(out[:, 0] <= 1.0 + 1e-12) and np.all(out[:, 0] >= -0.3 - 1e-12)
    assert np.all(np.abs(out[:, 1]) <= 1.5 + 1e-12)
    assert np.all(np.abs(out[:, 0] - prev[:, 0]) <= LIM.max_accel_mps2 * DT + 1e-12)
    assert np.all(np.abs(out[:, 1] - prev[:, 1]) <= LIM.max_alpha_radps2 * DT + 1e-12)
    # from rest a full-speed request only gains a*dt
    np.testing.assert_allclose(limit_command([5.0, -9.0], [0.0, 0.0], DT, LIM), [0.05, -0.15])
    # inside every limit: passed through unchanged
    np.testing.assert_allclose(limit_command([0.52, 0.1], [0.5, 0.0], DT, LIM), [0.52, 0.1])


def test_unicycle_errors():
    with pytest.raises(ParameterError, match="mode"):
        UnicycleGains(mode="magic")
    with pytest.raises(ParameterError, match="dt_s"):
        limit_command([0, 0], [0, 0], 0.0, LIM)
    with pytest.raises(ParameterError, match="shape"):
        limit_command([0, 0], [[0, 0], [0, 0]], DT, LIM)
    with pytest.raises(ParameterError, match="finite"):
        planar_to_unicycle([np.nan, 0.0], 0.0, UnicycleGains())


def test_measured_contraction_matches_prediction():
    from agv_fleet.bench_formation import run_consensus
    from formation_control.graph import CommGraph, bidirectional

    names = tuple(f"r{k}" for k in range(6))
    ring = CommGraph(names, bidirectional(zip(names, names[1:] + names[:1], strict=True)), "r0")
    chain = CommGraph(names, tuple(zip(names[1:], names[:-1], strict=True)), "r0")
    rng = np.random.default_rng(0)
    for g, eps, grounded in ((ring, 0.3, True), (ring, 0.3, False), (chain, 0.1, True)):
        r = run_consensus("t", g, eps, grounded, rng)
        np.testing.assert_allclose(r["measured"], r["predicted"], rtol=0.05)


def test_unicycle_follower_settles_in_sim():
    """A follower unicycle behind a straight-moving leader ends in its slot."""
    from agv_sim.kinematics import SimConfig, make_state, step
    from formation_control.consensus import FollowerGains, follower_command, formation_error

    cfg = SimConfig(dt_s=DT, radius_m=0.3, cmd_timeout_s=np.inf, limits=LIM)
    state = make_state([[0.0, 0.0, 0.0], [-3.0, -3.0, 0.0]])
    slots = np.array([[0.0, 0.0], [-1.0, -1.0]])
    fg, ug = FollowerGains(epsilon=0.05), UnicycleGains()
    for _ in range(1200):
        odom = np.column_stack([state.pose, state.vel])
        fc = follower_command(odom[1, :2], slots[1], odom[:1], slots[:1], fg, DT)
        cmd = np.array([[0.5, 0.0],
                        unicycle_command(fc.velocity, odom[1, 2], odom[1, 3:], DT, LIM, ug)])
        state, coll = step(state, cmd, 0.0, None, cfg)
        assert not coll
    err = formation_error(state.pose[0], state.pose[:, :2], slots)
    assert np.hypot(*err[1]) < 1e-3


def test_one_robot_gives_the_values_of_the_array_path():
    """unicycle_command of one robot (Python floats) equals, bit for bit, the
    same request as a 1-row array (numpy): saturated, reversing and
    acceleration-limited requests included, with and without scaling."""
    rng = np.random.default_rng(3)
    lim = AgvLimits()
    for scale in (True, False):
        gains = UnicycleGains(scale_saturation=scale)
        for _ in range(400):
            req = rng.normal(0.0, 1.5, 2)
            prev = rng.uniform([lim.min_v_mps, -lim.max_omega_radps], [lim.max_v_mps, lim.max_omega_radps])
            yaw = float(rng.uniform(-4.0, 4.0))
            one = unicycle_command(req, yaw, prev, 0.05, lim, gains)
            rows = unicycle_command(req[None, :], np.array([yaw]), prev[None, :], 0.05, lim, gains)
            assert one.shape == (2,)
            np.testing.assert_array_equal(one, rows[0])
    with pytest.raises(ParameterError, match="finite"):
        unicycle_command(np.array([np.nan, 0.0]), 0.0, np.zeros(2), 0.05, lim)
