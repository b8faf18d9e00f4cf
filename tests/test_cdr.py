"""agv_ros.cdr: the per-step messages read from and written to their bytes
give the same values, bit for bit, as rclpy's own (de)serializer."""

import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import LaserScan

from agv_ros import cdr
from agv_ros import conversions as cv

FRAMES = ["", "m", "map", "odom", "agv1/base_link", "a" * 37, "wärehouse/ø"]


def _padding(frames: list[str], align: int) -> slice:
    """The padding bytes after a message's leading strings (the header's
    frame_id, then ``frames[1:]``) before a field of ``align`` bytes, counted
    as XCDR1 does (from the end of the 4-byte encapsulation header); rclpy
    leaves whatever memory held there."""
    off = 8  # the stamp
    for f in frames:
        off = (off + 3) // 4 * 4 + 4 + len(f.encode()) + 1
    return slice(4 + off, 4 + (off + align - 1) // align * align)


def _same_bytes(ours: bytes, rclpys: bytes, pad: slice) -> bool:
    theirs = bytearray(rclpys)
    theirs[pad] = bytes(pad.stop - pad.start)
    return ours == bytes(theirs)


def _random_odometry(rng: np.random.Generator, frame: str, child: str) -> Odometry:
    m = Odometry()
    m.header.frame_id, m.child_frame_id = frame, child
    m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
    p, q = m.pose.pose.position, m.pose.pose.orientation
    p.x, p.y, p.z = rng.normal(size=3) * 100
    q.x, q.y, q.z, q.w = rng.normal(size=4) / 2
    m.pose.covariance = rng.normal(size=36).tolist()
    t = m.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = rng.normal(size=6)
    m.twist.covariance = rng.normal(size=36).tolist()
    return m


def test_odometry_fields_equal_the_messages():
    rng = np.random.default_rng(3)
    for frame in FRAMES:
        for child in FRAMES:
            m = _random_odometry(rng, frame, child)
            buf = serialize_message(m)
            p, q, t = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
            want = (frame, m.header.stamp.sec, m.header.stamp.nanosec, p.x, p.y, q.x, q.y, q.z, q.w,
                    t.linear.x, t.angular.z)
            assert cdr.odometry_fields(buf) == want


def test_odometry_wire_reader_gives_the_message_readers_values_and_errors():
    rng = np.random.default_rng(4)
    for k in range(200):
        yaw = rng.uniform(-4, 4)
        m = cv.odometry_msg(*rng.normal(size=2) * 50, yaw, *rng.normal(size=2), cv.sec_to_time(rng.uniform(0, 1e5)),
                            f"agv{k}/base_link")
        got = cv.odometry_wire_to_arrays(serialize_message(m))
        want = cv.odometry_to_arrays(m)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        assert got[2] == want[2]
    # the same refusals, the same words
    bad = [cv.odometry_msg(1.0, 2.0, 0.0, 0.0, 0.0, cv.sec_to_time(1.0), "a/base_link", frame_id="odom"),
           cv.odometry_msg(math.nan, 2.0, 0.0, 0.0, 0.0, cv.sec_to_time(1.0), "a/base_link"),
           cv.odometry_msg(1.0, 2.0, 0.0, math.inf, 0.0, cv.sec_to_time(1.0), "a/base_link")]
    bad[0].pose.pose.orientation.w = 1.0
    q = cv.odometry_msg(1.0, 2.0, 0.0, 0.0, 0.0, cv.sec_to_time(1.0), "a/base_link")
    q.pose.pose.orientation.w = 2.0
    bad.append(q)
    for m in bad:
        with pytest.raises(cv.MessageError) as a:
            cv.odometry_to_arrays(m)
        with pytest.raises(cv.MessageError) as b:
            cv.odometry_wire_to_arrays(serialize_message(m))
        assert str(a.value) == str(b.value)


def test_buffers_it_does_not_read_go_through_rclpy_or_are_refused():
    m = cv.odometry_msg(1.0, 2.0, 0.5, 0.1, 0.0, cv.sec_to_time(2.0), "a/base_link")
    buf = serialize_message(m)
    for cut in (0, 3, 10, 40, len(buf) - 300):
        assert cdr.odometry_fields(buf[:cut]) is None
        with pytest.raises(cv.MessageError, match="undecodable Odometry"):
            cv.odometry_wire_to_arrays(buf[:cut])
    assert cdr.odometry_fields(b"\x00\x00" + buf[2:]) is None  # big endian: not read here
    # a string without its NUL, a length past the end
    assert cdr.odometry_fields(buf[:12] + b"\xff\xff\xff\x7f" + buf[16:]) is None
    s = serialize_message(cv.laser_scan_msg([1.0, 2.0], cv.sec_to_time(1.0), "a/base_link", 0.0, 0.1, 0.05, 8.0))
    assert cdr.scan_fields(s[:-8]) is None
    with pytest.raises(cv.MessageError, match="undecodable LaserScan"):
        cv.laser_scan_wire_to_arrays(s[:-8])
    assert cdr.twist_fields(b"\x00\x01\x00\x00" + bytes(40)) is None


def test_scan_wire_reader_equals_the_received_message():
    rng = np.random.default_rng(5)
    for frame in FRAMES:
        for n in (1, 2, 7, 180, 721):
            r = rng.uniform(0.0, 10.0, n)
            r[rng.random(n) < 0.2] = np.inf
            m = cv.laser_scan_msg(r, cv.sec_to_time(rng.uniform(0, 1e4)), frame, rng.uniform(-4, 0),
                                  rng.uniform(0.001, 0.1), 0.05, 8.0, scan_time=rng.choice([0.0, 0.05, 0.1]))
            m.intensities = rng.uniform(0, 1, int(rng.integers(0, 3)) * n).tolist()
            buf = serialize_message(m)
            received = deserialize_message(buf, LaserScan)  # float32 fields as a subscriber has them
            got, want = cv.laser_scan_wire_to_arrays(buf, frame), cv.laser_scan_to_arrays(received, frame)
            np.testing.assert_array_equal(got.ranges, want.ranges)
            assert (got.angle_min, got.angle_increment, got.range_min, got.range_max, got.t, got.scan_time) == \
                (want.angle_min, want.angle_increment, want.range_min, want.range_max, want.t, want.scan_time)
    m = cv.laser_scan_msg([1.0], cv.sec_to_time(1.0), "a/base_link", 0.0, 0.1, 0.05, 8.0)
    with pytest.raises(cv.MessageError, match="frame 'a/base_link', expected 'b'"):
        cv.laser_scan_wire_to_arrays(serialize_message(m), "b")
    m.ranges = []
    with pytest.raises(cv.MessageError, match="no ranges"):
        cv.laser_scan_wire_to_arrays(serialize_message(m))


def test_writers_give_rclpys_bytes():
    rng = np.random.default_rng(6)
    for k in range(50):
        template = cv.odometry_msg(0.0, 0.0, 0.0, 0.0, 0.0, cv.sec_to_time(0.0), f"agv{k}/base_link")
        w = cdr.OdometryWriter(template)
        x, y, yaw, v, om = rng.normal(size=5) * 10
        stamp = cv.sec_to_time(rng.uniform(0, 1e5))
        m = cv.odometry_msg(x, y, yaw, v, om, stamp, f"agv{k}/base_link")
        q = m.pose.pose.orientation
        pad = _padding(["map", f"agv{k}/base_link"], 8)
        assert _same_bytes(w.write(stamp.sec, stamp.nanosec, x, y, q.z, q.w, v, om), serialize_message(m), pad)
        beams = int(rng.integers(1, 400))
        sw = cdr.LaserScanWriter(cv.laser_scan_msg(np.full(beams, np.inf), cv.sec_to_time(0.0), f"agv{k}/base_link",
                                                   -math.pi, 2 * math.pi / beams, 0.05, 8.0, scan_time=0.05))
        r = rng.uniform(0.05, 8.0, beams)
        r[rng.random(beams) < 0.3] = np.inf
        m = cv.laser_scan_msg(r, stamp, f"agv{k}/base_link", -math.pi, 2 * math.pi / beams, 0.05, 8.0,
                              scan_time=0.05)
        assert _same_bytes(sw.write(stamp.sec, stamp.nanosec, r), serialize_message(m),
                           _padding([f"agv{k}/base_link"], 4))
        v, om = rng.normal(size=2)
        tb = cdr.TwistWriter().write(v, om)
        assert tb == serialize_message(cv.twist_msg(v, om))
        np.testing.assert_array_equal(cv.twist_wire_to_array(tb), cv.twist_to_array(deserialize_message(tb, Twist)))
    with pytest.raises(cv.MessageError, match="twist has non-finite"):
        cv.twist_wire_to_array(cdr.TwistWriter().write(math.nan, 0.0))
