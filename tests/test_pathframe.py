"""The formation's shape (formation_control.shape), the slots along the path
(formation_control.pathframe), the arrival rule and the oscillation figure,
with numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_common.errors import ParameterError
from agv_common.limits import AgvLimits
from formation_control.arrival import formation_arrived, leader_arrived
from formation_control.metrics import error_figures, oscillation_m
from formation_control.pathframe import PathFrame
from formation_control.shape import FormationShape, ShapeSettings, footprint_radius
from formation_control.unicycle import scale_into_box

WEDGE = np.array([[0.0, 0.0], [-0.9, 0.5], [-1.1, -0.7]])
ABREAST = np.array([[0.0, 0.0], [0.0, 1.5], [0.0, -1.5]])
V5 = np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0], [-2.0, 2.0], [-2.0, -2.0]])
SQUARE = np.array([[0.0, 0.0], [0.0, -1.2], [-1.2, 0.0], [-1.2, -1.2]])


def _pair_min(p: np.ndarray) -> float:
    d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return float(d.min())


@pytest.mark.parametrize("slots", [WEDGE, ABREAST, V5, SQUARE], ids=["wedge", "abreast", "v5", "square"])
def test_shape_never_brings_two_slots_closer_than_the_pair_distance(slots):
    sh = FormationShape(slots, 0)
    need = sh.settings.pair_distance_m
    start = min(need, _pair_min(slots))  # a formation tighter than that stays as tight as the user made it
    sig = np.linspace(2.0, 0.0, 401)
    dmin = min(_pair_min(sh.slots_at(s)) for s in sig)
    assert dmin >= start - 1e-9
    np.testing.assert_allclose(sh.slots_at(2.0), slots)
    col = sh.slots_at(0.0)
    np.testing.assert_allclose(col[:, 1], 0.0)  # a column on the path
    assert np.all(col[0] == 0.0)  # the leader never moves
    # the column keeps the order of the slots' x (at the leader's x the leader first): nobody passes anybody
    not_leader = np.r_[0.0, np.ones(len(slots) - 1)]
    order = np.lexsort((-slots[:, 1], not_leader, -slots[:, 0]))
    assert np.all(np.diff(col[order, 0]) < 0)


def test_shape_numbers_for_the_wedge():
    sh = FormationShape(WEDGE, 0, ShapeSettings(radius_m=0.3, margin_m=0.4))
    # pairs closer than 1.0 m in x need lat * |dy| >= sqrt(1.0^2 - dx^2): the leader and agv2
    # (dx 0.9, dy 0.5) bind, agv2 and agv3 (dx 0.2, dy 1.2) less so
    np.testing.assert_allclose(sh.lat_safe, max(math.sqrt(1.0 - 0.81) / 0.5, math.sqrt(1.0 - 0.04) / 1.2))
    np.testing.assert_allclose(sh.column_x, [0.0, -1.0, -2.0])
    np.testing.assert_allclose(sh.slots_at(1.5)[:, 1], WEDGE[:, 1] * (sh.lat_safe + 0.5 * (1 - sh.lat_safe)))
    # inverse: the largest sigma whose lateral factor fits
    for a in (1.0, 0.95, sh.lat_safe + 0.01, 0.3, 0.0):
        sg = float(sh.sigma_for_lateral(a))
        assert sh.lateral(sg) <= a + 1e-12
    assert float(sh.sigma_for_lateral(1.3)) == 2.0
    np.testing.assert_allclose(footprint_radius(WEDGE, 0.3, 0.4), math.hypot(1.1, 0.7) + 0.7)


def test_shape_refuses_bad_slots():
    with pytest.raises(ParameterError, match="leader's slot"):
        FormationShape([[0.5, 0.0], [-1.0, 0.0]], 0)
    with pytest.raises(ParameterError, match="overlap"):
        FormationShape([[0.0, 0.0], [-0.5, 0.0]], 0)


def test_straight_path_gives_the_papers_formation():
    path = np.array([[0.0, 0.0], [30.0, 0.0]])
    fr = PathFrame(path, FormationShape(WEDGE, 0))
    d = fr.desired(10.0)
    np.testing.assert_allclose(d, WEDGE + [10.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(fr.sigma(10.0), 2.0)
    np.testing.assert_allclose(fr.project([12.3, 0.4]), 12.3, atol=1e-9)
    np.testing.assert_allclose(fr.desired_rate(10.0), np.tile([1.0, 0.0], (3, 1)), atol=1e-9)


def test_narrow_corridor_contracts_and_recovers():
    # a corridor 20 m long and 2.4 m wide between x = 20 and x = 40: clearance 1.2 m on its centre line
    path = np.array([[0.0, 0.0], [60.0, 0.0]])

    def clearance(p):
        return np.where((p[:, 0] > 20.0) & (p[:, 0] < 40.0), 1.2, 5.0)

    sh = FormationShape(V5, 0)
    fr = PathFrame(path, sh, clearance)
    assert fr.sigma(5.0) == 2.0 and fr.sigma(55.0) == 2.0  # the user's V before and after
    inside = fr.sigma(30.0)
    lat = sh.lateral(inside)
    # every slot inside the corridor keeps radius + margin from its walls
    assert lat * sh.y_max + 0.3 + 0.4 <= 1.2 + 1e-9
    # the change is spread over the ramp: at most 2 / ramp per metre of the leader's travel
    s = np.linspace(0, 60, 601)
    sig = np.array([fr.sigma(v) for v in s])
    assert np.max(np.abs(np.diff(sig))) <= 2.0 / sh.settings.ramp_m * 0.1 + 1e-9
    # already contracted before the tail... and still contracted while the tail is inside
    one_sample = 2.0 / sh.settings.ramp_m * fr.ds  # the schedule's resolution at the corridor's sharp edge
    assert fr.sigma(20.0) <= inside + one_sample + 1e-9  # the leader enters: already contracted
    assert fr.sigma(39.5 - sh.x_min) <= inside + one_sample + 1e-9  # the last slot (x_min behind) is still inside


def test_the_start_extends_along_the_leaders_yaw():
    path = np.array([[0.0, 0.0], [10.0, 10.0]])  # first heading 45 deg
    fr = PathFrame(path, FormationShape(WEDGE, 0), start_heading=0.0)  # the leader faces +x
    assert not fr.rigid_start
    np.testing.assert_allclose(fr.point([-1.0]), [[-1.0, 0.0]])  # behind the start: along its yaw
    back = PathFrame(path, FormationShape(WEDGE, 0), start_heading=math.pi)  # faces away: turn round first
    assert back.rigid_start and back.rigid_now(0.0, math.pi) and not back.rigid_now(0.0, math.pi / 4)


def test_arrival_rule():
    assert leader_arrived([1.0, 1.0], [1.2, 1.0], 0.25) and not leader_arrived([1.0, 1.0], [1.3, 1.0], 0.25)
    pos = np.array([[0.0, 0.0], [-1.0, 0.1]])
    des = np.array([[9.0, 9.0], [-1.0, 0.0]])  # the leader's row is ignored
    still = np.zeros((2, 2))
    assert formation_arrived(pos, still, des, 0, [0.1, 0.0], 0.25)
    assert not formation_arrived(pos, still + [[0.0, 0.1], [0.0, 0.0]], des, 0, [0.1, 0.0], 0.25)  # turning
    assert not formation_arrived(pos + [[0.0, 0.0], [0.0, 0.3]], still, des, 0, [0.1, 0.0], 0.25)


def test_arrival_rule_with_the_goal_s_yaw():
    goal = [1.2, 1.0, math.pi]
    assert not leader_arrived([1.0, 1.0, math.pi / 2], goal, 0.25, 0.25)  # at the goal, not yet turned
    assert leader_arrived([1.0, 1.0, -math.pi + 0.2], goal, 0.25, 0.25)  # the yaw wraps round
    assert leader_arrived([1.0, 1.0, math.pi / 2], goal, 0.25)  # no yaw tolerance given: not checked
    assert leader_arrived([1.0, 1.0, math.pi / 2], goal[:2], 0.25, 0.25)  # no yaw in the goal: not checked
    with pytest.raises(ValueError, match="yaw"):
        leader_arrived([1.0, 1.0], goal, 0.25, 0.25)
    pos = np.array([[1.0, 1.0, math.pi / 2], [1.0, 0.0, math.pi / 2]])
    des = np.array([[0.0, 0.0], [1.0, 0.0]])
    still = np.zeros((2, 2))
    assert not formation_arrived(pos, still, des, 0, goal, 0.25, 0.25)
    assert formation_arrived(pos + [[0.0, 0.0, math.pi / 2], [0.0, 0.0, 0.0]], still, des, 0, goal, 0.25, 0.25)


def test_oscillation_figure_reads_a_weave_and_ignores_a_slow_drift():
    t = np.arange(0.0, 60.0, 0.05)
    weave = np.zeros((t.size, 1, 2))
    weave[:, 0, 1] = 0.25 * np.sin(2 * np.pi * 0.7 * t)  # +-0.25 m at 0.7 Hz
    np.testing.assert_allclose(oscillation_m(t, weave), 0.5, rtol=0.05)
    drift = np.zeros((t.size, 1, 2))
    drift[:, 0, 0] = 0.3 * np.sin(2 * np.pi * 0.02 * t)  # a slow lag, 0.02 Hz
    assert oscillation_m(t, drift) < 0.01
    pos = np.zeros((t.size, 2, 2))
    pos[:, 1] = weave[:, 0]
    fig = error_figures(t, pos, np.zeros_like(pos), 0)
    np.testing.assert_allclose(fig["max_m"], 0.25, rtol=1e-3)
    np.testing.assert_allclose(fig["rms_m"], 0.25 / math.sqrt(2), rtol=1e-2)


def test_scale_into_box_keeps_the_direction():
    lim = AgvLimits(max_v_mps=1.0, min_v_mps=-0.3, max_omega_radps=1.5)
    out = scale_into_box([0.5, 3.0], lim)
    np.testing.assert_allclose(out, [0.25, 1.5])
    # below the reverse limit: reverse at the limit, turn round at the requested rate (clipped on its own)
    np.testing.assert_allclose(scale_into_box([-0.6, 0.3], lim), [-0.3, 0.3])
    np.testing.assert_allclose(scale_into_box([-0.6, -4.0], lim), [-0.3, -1.5])
    np.testing.assert_allclose(scale_into_box([[0.2, 0.1]], lim), [[0.2, 0.1]])


def test_equal_x_slots_queue_by_hops_from_the_leader():
    """A line abreast heard down a chain: the column puts the follower that
    hears the leader in front of the one that hears it (without hops: by y)."""
    slots = np.array([[0.0, 0.0], [0.0, -1.5], [0.0, 1.5]])  # agv2 right, agv3 left
    by_y = FormationShape(slots, 0)
    assert by_y.column_x[2] > by_y.column_x[1]  # the left slot first
    chained = FormationShape(slots, 0, hops=[0, 1, 2])  # agv3 hears agv2, agv2 the leader
    np.testing.assert_allclose(chained.column_x, [0.0, -1.0, -2.0])


def test_column_places_keep_their_spacing_round_a_corner():
    """The slots are spaced along the rounded curve's own arc length: round a
    right angle the column's neighbours stay about one spacing apart instead
    of bunching up where the rounding cuts the corner."""
    column = np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.0], [-3.0, 0.0]])
    sh = FormationShape(column, 0)
    fr = PathFrame(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), sh, heading_window_m=3.0)
    gaps = []
    for s_l in np.arange(8.0, 16.0, 0.1):
        d = fr.desired(s_l, 0.0)
        gaps.append(np.hypot(*np.diff(d, axis=0).T))
    gaps = np.array(gaps)
    assert gaps.min() > 0.95 * sh.settings.column_spacing_m  # chords of a 1 m arc on the rounded corner
    assert gaps.max() < sh.settings.column_spacing_m + 1e-6


def test_a_narrow_corner_is_rounded_inside_the_aisle():
    """Rounded over +-w, a corner is cut toward its inside; with the path's
    clearance 1 m (a 2 m aisle) the rounding is limited so the curve keeps
    ``radius + margin / 2`` from the corner's shelf, whatever the formation's
    width asks for."""
    def clearance(p):  # an L-shaped 2 m aisle along y = 0 and x = 10 (inner walls at y = 1, x = 9)
        p = np.atleast_2d(p)
        along_x = np.where(p[:, 0] <= 11.0, 1.0 - np.abs(p[:, 1]), 0.0)
        along_y = np.where(p[:, 1] >= -1.0, 1.0 - np.abs(p[:, 0] - 10.0), 0.0)
        inner = np.hypot(p[:, 0] - 9.0, p[:, 1] - 1.0)  # the inside corner of the shelf
        return np.minimum(np.maximum(along_x, along_y), np.where((p[:, 0] < 9.0) | (p[:, 1] > 1.0), inner, 9.0))
    wide = np.array([[0.0, 0.0], [-1.0, 4.0], [-1.0, -4.0]])  # y_max 4 m: +-4 m of rounding unlimited
    sh = FormationShape(wide, 0)
    fr = PathFrame(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), sh, clearance)
    corner = fr.curve(np.linspace(6.0, 14.0, 81))
    cut = np.hypot(corner[:, 0] - 9.0, corner[:, 1] - 1.0).min()
    assert cut >= sh.settings.radius_m + 0.5 * sh.settings.margin_m - 0.02


def test_slots_are_placed_round_where_the_leader_is():
    """``desired_positions`` on the path frame: a leader 0.2 m left of its
    path moves every slot by the same 0.2 m (as the consensus law moves the
    followers), and its own row is its position."""
    from formation_control.arrival import desired_positions

    sh = FormationShape(np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [20.0, 0.0]]), sh)
    on = desired_positions(fr, sh, [10.0, 0.0, 0.0])
    off = desired_positions(fr, sh, [10.0, 0.2, 0.0])
    np.testing.assert_allclose(off[0], [10.0, 0.2], atol=1e-9)
    np.testing.assert_allclose(off - on, np.tile([0.0, 0.2], (3, 1)), atol=1e-9)
    np.testing.assert_allclose(on, [[10.0, 0.0], [9.0, 1.0], [9.0, -1.0]], atol=1e-9)


def _aisle_clearance(half_width: float):
    """Clearance in an endless aisle along x, walls at y = +-half_width."""
    return lambda p: half_width - np.abs(np.asarray(p, dtype=float).reshape(-1, 2)[:, 1])


def test_a_leader_near_a_wall_moves_the_slots_behind_it_only_as_far_as_they_keep_clear():
    """In a 2 m aisle a leader 0.7 m off the centre line (stopped at a goal
    near the wall) would move the column behind it into the wall; each slot
    moves only as far along that offset as keeps ``r + margin / 2`` clear
    (on the tried fractions of 0.1), and a small offset moves it all the way."""
    from formation_control.arrival import desired_positions

    sh = FormationShape(np.array([[0.0, 0.0], [-1.0, 0.0], [-2.0, 0.0]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [20.0, 0.0]]), sh, _aisle_clearance(1.0))
    need = sh.settings.sight_clearance_m
    d = desired_positions(fr, sh, [10.0, 0.7, 0.0])
    np.testing.assert_allclose(d[0], [10.0, 0.7])
    lat = d[1:, 1]
    assert np.all(1.0 - lat >= need - 1e-9), lat
    assert np.all(1.0 - lat < need + 0.07 + 1e-9), lat  # the last fraction that keeps clear, not less
    np.testing.assert_allclose(d[1:, 0], [9.0, 8.0])  # the shift was lateral: x stays
    small = desired_positions(fr, sh, [10.0, 0.2, 0.0])
    np.testing.assert_allclose(small[1:], [[9.0, 0.2], [8.0, 0.2]], atol=1e-9)
    # without a map the whole offset applies
    free = PathFrame(np.array([[0.0, 0.0], [20.0, 0.0]]), sh)
    np.testing.assert_allclose(free.shifted(np.array([[9.0, 0.0]]), [0.0, 0.7]), [[9.0, 0.7]])
    # a slot already too close moves the whole way (no worse than the law alone)
    np.testing.assert_allclose(fr.shifted(np.array([[9.0, 0.8]]), [0.0, -0.3]), [[9.0, 0.5]])


def test_an_offset_is_carried_round_a_bend_in_the_paths_axes():
    """``carry``: on a straight leg an offset stays what it is; round a left
    right-angle an offset 0.3 m left of the path (+y on the first leg) is
    0.3 m left of it on the second leg (-x), and 0.2 m ahead becomes 0.2 m
    ahead (+y)."""
    sh = FormationShape(np.array([[0.0, 0.0], [-1.0, 0.0]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]]), sh)
    np.testing.assert_allclose(fr.carry([0.2, 0.3], 5.0, [8.0, 12.0]), [[0.2, 0.3], [0.2, 0.3]], atol=1e-9)
    s_after = fr.project([20.0, 10.0])
    np.testing.assert_allclose(fr.carry([0.2, 0.3], 5.0, s_after), [[-0.3, 0.2]], atol=1e-9)
    # row by row, and back again
    back = fr.carry(fr.carry([[0.2, 0.3], [0.0, -0.5]], [5.0, 5.0], [s_after, s_after]), [s_after] * 2, [5.0, 5.0])
    np.testing.assert_allclose(back, [[0.2, 0.3], [0.0, -0.5]], atol=1e-9)


def test_a_leader_beside_its_path_moves_the_slots_round_a_bend_beside_the_path_too():
    """A leader beside the path just past a left turn, its column behind it
    still before the turn: every slot keeps the leader's offset in its own
    place's path axes (ahead / to the left), not the leader's world offset,
    which before the turn would point backwards along the path."""
    from formation_control.arrival import desired_positions

    sh = FormationShape(np.array([[0.0, 0.0], [-2.0, 0.0], [-4.0, 0.0]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]]), sh)
    leader = np.array([19.7, 3.0, math.pi / 2])
    s_l = fr.project(leader[:2])
    d = desired_positions(fr, sh, leader)
    plain = fr.desired(s_l)
    np.testing.assert_allclose(d[0], leader[:2])
    th_l = float(fr.heading(s_l))
    off = leader[:2] - plain[0]
    ahead, left = off @ [math.cos(th_l), math.sin(th_l)], off @ [-math.sin(th_l), math.cos(th_l)]
    assert abs(left) > 0.25 and abs(ahead) < 1e-6  # beside the path, not ahead (a projection)
    arcs = s_l + sh.slots_at(fr.sigma(s_l))[:, 0]
    for k in (1, 2):
        th = float(fr.heading(arcs[k]))
        want = left * np.array([-math.sin(th), math.cos(th)])
        np.testing.assert_allclose(d[k] - plain[k], want, atol=1e-9)
    assert abs(float(fr.heading(arcs[2])) - th_l) > 1.0  # the tail's axes differ from the leader's


def test_no_slot_moves_back_along_the_path_while_the_formation_re_orders():
    """Seven abreast into a 1.4 m corridor: the formation re-orders into a
    column (slots move up to 6 m back along the path). Every slot's place
    on the path, ``s_L + x_k``, still grows with the leader's ``s_L`` at no
    less than half its rate (``REORDER_RATE``), so no follower backs up the
    path and a follower can read ``s_L`` back from a neighbour's place. The
    contraction is still complete when the leader enters."""
    from formation_control.pathframe import REORDER_RATE

    abreast7 = np.column_stack([np.zeros(7), 1.2 * (np.arange(7) - 3.0)])
    abreast7 = abreast7[np.argsort(np.abs(abreast7[:, 1]), kind="stable")]  # the leader (0, 0) first
    path = np.array([[0.0, 0.0], [120.0, 0.0]])

    def clearance(p):
        return np.where((p[:, 0] > 40.0) & (p[:, 0] < 60.0), 0.7, 6.0)

    sh = FormationShape(abreast7, 0)
    assert np.max(np.abs(sh.column_x - sh.slots[:, 0])) >= 5.9  # a long re-ordering
    fr = PathFrame(path, sh, clearance)
    s = np.arange(0.0, 120.0, 0.05)
    place = s[:, None] + sh.x_at(fr.sigma_at(s))  # (S, N)
    rate = np.diff(place, axis=0) / 0.05
    assert rate.min() >= 1.0 - REORDER_RATE - 0.02, rate.min()  # sampled schedule: within 2 %
    assert fr.sigma(40.0) <= 0.05 + 1e-9  # a column (lateral 0) when the leader enters
    assert fr.sigma(60.0 - sh.x_min + fr.ramp_m + 0.1) == 2.0  # the user's shape again, a ramp after the tail left


def test_no_follower_is_put_in_front_of_every_agv_it_hears_where_the_pair_can_pass():
    """A chain agv1 <- agv2 <- agv3 whose slots' x put agv3 in front of agv2:
    in a column agv3 would wait for agv2 (its only reference) while blocking
    it. With the references the column puts agv3 behind agv2, and the
    re-order keeps the pair apart while they pass (suite scenario 175)."""
    slots = np.array([[0.0, 0.0], [-2.0, -1.5], [-1.0, 1.5]])  # agv3's x ahead of agv2's, 3 m apart laterally
    plain = FormationShape(slots, 0, hops=[0, 1, 2])
    assert plain.column_x[2] > plain.column_x[1]  # by x: agv3 in front of agv2
    refs = [np.array([], dtype=int), np.array([0]), np.array([1])]
    sh = FormationShape(slots, 0, hops=[0, 1, 2], references=refs)
    np.testing.assert_allclose(sh.column_x, [0.0, -1.0, -2.0])
    need = sh.settings.pair_distance_m
    assert sh.lat_safe >= need / 3.0 - 1e-12  # the passing pair's lateral room
    dmin = min(_pair_min(sh.slots_at(s)) for s in np.linspace(2.0, 0.0, 401))
    assert dmin >= need - 1e-9
    # laterally too close to pass (0.5 m < the pair distance): the order stays by x
    tight = np.array([[0.0, 0.0], [-2.0, -0.25], [-1.0, 0.25]])
    kept = FormationShape(tight, 0, hops=[0, 1, 2], references=refs)
    np.testing.assert_allclose(kept.column_x, FormationShape(tight, 0, hops=[0, 1, 2]).column_x)
    assert kept.column_x[2] > kept.column_x[1]


def test_the_desired_positions_of_some_agents_are_those_of_the_whole_formation():
    """PathFrame.desired / desired_rate with ``rows`` (what one AGV's law needs)
    give exactly the rows of the whole formation's, a slot behind the path's
    start included; FormationShape.x_at with ``cols`` the columns of the whole."""
    shape = FormationShape(np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0], [-2.0, 0.0], [-3.0, 0.5]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [12.0, 6.0]]), shape, start_heading=0.5)
    for s_l in (0.0, 0.5, 4.0, 7.5, 11.0):
        for sigma in (None, 0.3, 1.0, 2.0):
            whole = fr.desired(s_l, sigma)
            np.testing.assert_array_equal(fr.desired(s_l, sigma, rows=[3, 1]), whole[[3, 1]])
        np.testing.assert_array_equal(fr.desired_rate(s_l, rows=[4]), fr.desired_rate(s_l)[[4]])
    sig = np.linspace(0.0, 2.0, 41)
    np.testing.assert_array_equal(shape.x_at(sig, [2, 0]), shape.x_at(sig)[:, [2, 0]])


def test_desired_many_is_the_desired_of_each_leader_arc_length():
    """PathFrame.desired_many over K arc lengths (the follower law's three per
    step) gives, element for element, the K single answers, slots still
    waiting behind the path's start (s_L < their -x) included."""
    shape = FormationShape(np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0], [-2.0, 0.0], [-3.0, 0.5]]), 0)
    fr = PathFrame(np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0], [12.0, 6.0]]), shape, start_heading=0.5)
    s_l = np.array([0.05, -0.05, 0.0, 1.5, 2.95, 6.3, 11.0])
    many = fr.desired_many(s_l)
    assert many.shape == (s_l.size, 5, 2)
    for k, s in enumerate(s_l):
        np.testing.assert_array_equal(many[k], fr.desired(float(s)))
    rows = [4, 0, 2]
    sig = np.array([0.3, 1.0, 2.0, 0.0, 1.7, 0.6, 2.0])
    part = fr.desired_many(s_l, sig, rows)
    for k, s in enumerate(s_l):
        np.testing.assert_array_equal(part[k], fr.desired(float(s), float(sig[k]))[rows])
    # a slot behind the start at s_L = 0.5 runs toward where it joins the path (not along the extension)
    d = fr.desired_many([0.5])[0]
    assert d[4, 0] < 0.0 and np.all(np.isfinite(d))


def test_controllers_of_one_process_share_a_path_frame():
    """shared_frame builds one frame per path, shape, clearance and start
    heading, and drops it when nobody holds it."""
    import gc
    import weakref

    from formation_control.pathframe import shared_frame

    slots = np.array([[0.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])
    path = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 6.0]])
    a, b = FormationShape(slots, 0), FormationShape(slots.copy(), 0)  # equal inputs, two objects
    fa = shared_frame(path, a, start_heading=0.0)
    assert shared_frame(path.copy(), b, start_heading=0.0) is fa
    assert shared_frame(path, a, start_heading=0.3) is not fa
    assert shared_frame(path, FormationShape(slots * 1.5, 0), start_heading=0.0) is not fa
    np.testing.assert_array_equal(fa.desired(3.0), PathFrame(path, b, start_heading=0.0).desired(3.0))
    gone = weakref.ref(fa)
    del fa
    gc.collect()
    assert gone() is None


def test_a_goal_yaw_of_its_own_turns_the_slots_round_the_leader_at_the_goal():
    sh = FormationShape(ABREAST, 0)
    path = np.array([[0.0, 0.0], [10.0, 0.0]])
    fr = PathFrame(path, sh, end_yaw=0.5 * math.pi)  # the last leg runs along +x, the goal faces +y
    assert fr.end_turn_rad == pytest.approx(0.5 * math.pi) and not fr.end_turn_blocked
    end = fr.length_m
    # before the leader has turned, or away from the goal: no turn (the slots as along the path)
    assert fr.end_angle(end, 0.03) == 0.0 and fr.end_angle(end, -0.4) == 0.0
    assert fr.end_angle(end - 1.0, 1.0) == 0.0
    # as far as the leader has turned, never more than the whole turn
    assert fr.end_angle(end, 0.7) == pytest.approx(0.7)
    assert fr.end_angle(end, 2.0) == pytest.approx(0.5 * math.pi)
    goal = fr.curve(end)[0]
    turned = fr.end_slots(end, 0.5 * math.pi)
    np.testing.assert_allclose(turned, goal + np.array([[0.0, 0.0], [-1.5, 0.0], [1.5, 0.0]]), atol=1e-9)
    np.testing.assert_allclose(fr.end_slots(end, 0.0), fr.desired(end), atol=1e-12)  # no jump at its start


def test_a_turn_to_a_goal_yaw_goes_the_leaders_way_and_half_way_round_is_unambiguous():
    sh = FormationShape(ABREAST, 0)
    fr = PathFrame(np.array([[0.0, 0.0], [10.0, 0.0]]), sh, end_yaw=-2.5)
    assert fr.end_turn_rad == pytest.approx(-2.5)
    assert fr.end_turned(0.0) == pytest.approx(0.0) and fr.end_turned(-2.5) == pytest.approx(-2.5)
    assert fr.end_turned(-1.25) == pytest.approx(-1.25)
    assert fr.end_angle(fr.length_m, -1.25) == pytest.approx(-1.25)


def test_no_turn_at_the_goal_without_a_yaw_of_its_own_or_without_room():
    sh = FormationShape(ABREAST, 0)
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.3, 0.4]])  # ends with a short hook
    hook = math.atan2(0.4, 0.3)
    # the last pose's yaw is the hook's own heading: the goal gave none
    assert PathFrame(path, sh, end_yaw=hook).end_turn_rad == 0.0
    assert not PathFrame(path, sh, end_yaw=hook).end_turn_blocked
    # an aisle 2.4 m wide (walls 1.2 m either side of the path): the abreast closes into a
    # column in it, and at the goal the column's tail (1 and 2 m behind) cannot swing round
    def wall(p):
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        return np.minimum(0.7 - p[:, 1], p[:, 1] + 1.7)
    blocked = PathFrame(np.array([[0.0, -0.5], [10.0, -0.5]]), sh, wall, end_yaw=0.5 * math.pi)
    assert blocked.end_turn_rad == 0.0 and blocked.end_turn_blocked
    assert blocked.end_angle(blocked.length_m, 1.5) == 0.0
    # in an aisle 3.4 m wide it contracts to a narrower abreast (1 m to either side), which can
    def far(p):
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        return np.minimum(1.2 - p[:, 1], p[:, 1] + 2.2)
    assert PathFrame(np.array([[0.0, -0.5], [10.0, -0.5]]), sh, far, end_yaw=0.5 * math.pi).end_turn_rad > 0.0
