"""``/<agv>/leader_arc``: the relayed estimate of the leader's progress as a
geometry_msgs/PoseStamped, both ways, and what the reader refuses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agv_ros.conversions import ARC_FRAME, MessageError, arc_estimate_msg, msg_to_arc_estimate
from formation_control.controller import ArcEstimate, path_key


def test_an_estimate_goes_through_the_message_unchanged():
    key = path_key(np.array([[0.0, 0.0], [3.5, 1.25], [7.0, 1.25]]))
    est = ArcEstimate(12.375, -0.25, 41.05, key, -1.2)
    msg = arc_estimate_msg(est)
    assert msg.header.frame_id == ARC_FRAME == "leader_path"
    p = msg.pose.position
    assert (p.x, p.y, p.z) == (12.375, -0.25, float(key))
    back = msg_to_arc_estimate(msg)
    assert back.s_m == est.s_m and back.rate_mps == est.rate_mps and back.path_key == key
    np.testing.assert_allclose(back.turn_rad, -1.2, atol=1e-12)  # through a quaternion
    assert msg_to_arc_estimate(arc_estimate_msg(ArcEstimate(1.0, 0.0, 0.0, 3))).turn_rad == 0.0  # no turn
    np.testing.assert_allclose(back.t, 41.05, atol=1e-9)  # through builtin_interfaces/Time (ns)


def test_the_path_key_tells_paths_apart_and_depends_only_on_the_points():
    a = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert path_key(a) == path_key(a.copy()) == path_key(a.tolist())
    assert path_key(a) != path_key(a + [0.0, 1e-9])
    assert 0 <= path_key(a) < 2 ** 32


@pytest.mark.parametrize("field, value, words", [
    ("frame", "map", "frame 'map'"),
    ("x", math.nan, "non-finite"),
    ("z", 1.5, "not an integer"),
    ("z", -1.0, "not an integer"),
    ("z", 2.0 ** 32, "not an integer"),
    ("w", 0.5, "not unit length"),
    ("w", math.inf, "non-finite"),
])
def test_a_bad_estimate_is_refused(field, value, words):
    msg = arc_estimate_msg(ArcEstimate(1.0, 0.5, 2.0, 7))
    if field == "frame":
        msg.header.frame_id = value
    elif field == "w":
        msg.pose.orientation.w = value
    else:
        setattr(msg.pose.position, field, value)
    with pytest.raises(MessageError, match=words):
        msg_to_arc_estimate(msg)
