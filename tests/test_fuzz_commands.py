"""Fuzzing the command path of the simulator without ROS: random and extreme
``geometry_msgs/Twist`` messages (every field drawn from all floats incl.
NaN, +-Inf, +-1e300, subnormals) go through
:func:`agv_ros.conversions.twist_to_array` exactly as ``agv_sim`` does
(a refused Twist becomes a NaN row, i.e. "no command: brake") and then
through :func:`agv_sim.kinematics.step`.

Invariants checked after every step, for every AGV:

* speed and yaw rate inside the velocity box, change per step inside the
  acceleration limits (a stopped AGV has zero velocity);
* the pose stays finite and the disc never overlaps a wall or leaves the
  map; the straight move of the step crosses no occupied cell, so an AGV
  can never tunnel through a wall;
* discs never overlap; a collided AGV stays put.

The ROS half (a few hundred Twists through the real simulator node) is in
``tests/ros/test_faults_input.py``.
"""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agv_common.grid import GridMap
from agv_common.limits import AgvLimits
from agv_ros.conversions import MessageError, twist_to_array
from agv_sim.collisions import collision_map_for
from agv_sim.kinematics import SimConfig, make_state, step

# test_fuzz_volume counts what the tests before it fed: all on one xdist worker
pytestmark = pytest.mark.xdist_group("test_fuzz_commands")

LIM = AgvLimits(max_v_mps=1.0, min_v_mps=-0.3, max_omega_radps=1.5, max_accel_mps2=1.0, max_alpha_radps2=3.0)
CFG = SimConfig(dt_s=0.05, radius_m=0.3, cmd_timeout_s=0.5, limits=LIM)
# thin (one-cell) walls: the place where tunnelling would show first
GRID = GridMap.from_rows([
    "..........",
    "...#......",
    "...#..#...",
    "...#..#...",
    "......#...",
    "..........",
])
CMAP = collision_map_for(GRID, CFG.radius_m)
START = np.array([[2.5, 3.5, 0.0], [4.5, 2.5, np.pi], [5.5, 4.5, -1.0]])

EXTREME = [0.0, -0.0, 1e300, -1e300, 1e-300, 5e-324, float("inf"), -float("inf"), float("nan"),
           1.0, -1.0, 0.3, -0.3, 1.5, -1.5, 2.0, 1e6]
_num = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(EXTREME),
                 st.floats(-3.0, 3.0))
_twist = st.tuples(_num, _num, _num, _num, _num, _num)  # linear x, y, z, angular x, y, z

#: Twists fed per test run (asserted below, so the figure in the report is measured).
COUNT = {"twists": 0, "refused": 0, "steps": 0, "collisions": 0}


def _twist_msg(f: tuple[float, ...]) -> Twist:
    m = Twist()
    m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y, m.angular.z = f
    return m


def _cmd_row(f: tuple[float, ...]) -> np.ndarray:
    """What agv_sim does with a received Twist."""
    COUNT["twists"] += 1
    try:
        return twist_to_array(_twist_msg(f))
    except MessageError:
        COUNT["refused"] += 1
        return np.array([np.nan, np.nan])


def _crosses_wall(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per AGV, whether the straight move a[i] -> b[i] passes over an occupied
    cell or off the map (1 cm samples; a step moves at most 5 cm)."""
    f = np.linspace(0.0, 1.0, 8)[None, :, None]
    pts = a[:, None, :] + f * (b - a)[:, None, :]  # (n, 8, 2)
    cell = np.floor((pts - np.asarray(GRID.origin)) / GRID.resolution).astype(np.int64)
    ix, iy = cell[..., 0], cell[..., 1]
    off = (ix < 0) | (iy < 0) | (ix >= GRID.width) | (iy >= GRID.height)
    occ = GRID.occupied[np.clip(iy, 0, GRID.height - 1), np.clip(ix, 0, GRID.width - 1)]
    return (off | occ).any(axis=1)


def _check_step(prev, s) -> None:
    v, w = s.vel[:, 0], s.vel[:, 1]
    assert np.all((v >= LIM.min_v_mps) & (v <= LIM.max_v_mps)), s.vel
    assert np.all(np.abs(w) <= LIM.max_omega_radps), s.vel
    # the acceleration limits hold for every AGV that did not collide in this step
    # (a collision stops the AGV on the spot, as a bumper would)
    dv = np.abs(s.vel - prev.vel)[~s.stopped | prev.stopped]
    assert np.all(dv[:, 0] <= LIM.max_accel_mps2 * CFG.dt_s + 1e-12), (prev.vel, s.vel)
    assert np.all(dv[:, 1] <= LIM.max_alpha_radps2 * CFG.dt_s + 1e-12), (prev.vel, s.vel)
    assert np.all(np.isfinite(s.pose)) and np.all(np.isfinite(s.vel))
    np.testing.assert_array_equal(s.vel[s.stopped], 0.0)
    wall, edge = CMAP.check(s.pose[:, :2])
    assert not wall.any() and not edge.any(), s.pose
    assert not _crosses_wall(prev.pose[:, :2], s.pose[:, :2]).any(), (prev.pose, s.pose)
    d = s.pose[:, None, :2] - s.pose[None, :, :2]
    d2 = (d ** 2).sum(-1) + np.eye(len(s.pose)) * 1e9
    assert np.all(d2 >= (2 * CFG.radius_m) ** 2 - 1e-12)
    np.testing.assert_array_equal(s.pose[prev.stopped], prev.pose[prev.stopped])


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
@given(seq=st.lists(st.tuples(_twist, _twist, _twist), min_size=1, max_size=12),
       hold=st.integers(1, 10))
def test_fuzzed_twists_never_exceed_limits_or_cross_walls(seq, hold):
    s = make_state(START, check=GRID, cfg=CFG)
    for fields in seq:
        cmd = np.array([_cmd_row(f) for f in fields])
        for _ in range(hold):
            prev = s
            s, cols = step(s, cmd, 0.0, CMAP, CFG)
            COUNT["steps"] += 1
            COUNT["collisions"] += len(cols)
            _check_step(prev, s)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(f=_twist)
def test_refused_twist_is_exactly_the_non_finite_one(f):
    finite = all(np.isfinite(f))
    try:
        row = twist_to_array(_twist_msg(f))
    except MessageError as exc:
        assert not finite and "non-finite" in str(exc)
        return
    assert finite
    np.testing.assert_array_equal(row, [f[0], f[5]])  # only linear.x and angular.z are used


def test_full_speed_into_a_thin_wall_stops_before_it():
    """The worst case by hand: max forward speed straight at a one-cell wall."""
    s = make_state([[1.0, 3.5, 0.0]], check=GRID, cfg=CFG)  # wall column x in [3, 4)
    cmd = np.array([[1e300, 0.0]])
    for _ in range(200):
        prev = s
        s, _ = step(s, cmd, 0.0, CMAP, CFG)
        _check_step(prev, s)
    assert s.stopped[0]
    assert s.pose[0, 0] < 3.0 - CFG.radius_m + 1e-9  # still on the near side


def test_fuzz_volume():
    """Runs last in this file: the fuzzing above really fed thousands of Twists."""
    assert COUNT["twists"] >= 3000, COUNT
    assert COUNT["refused"] >= 300, COUNT  # non-finite ones were exercised
    assert COUNT["collisions"] >= 1, COUNT  # and walls/AGVs were hit
