"""The fleet's per-step messages in their wire form: Odometry, LaserScan and
Twist read from and written to their serialized bytes (CDR, little endian,
the encoding rmw_fastrtps sends: OMG XCDR version 1, what
``rclpy.serialization.serialize_message`` gives).

Why: every step the simulator sends each AGV an Odometry and a LaserScan and
receives its Twist; a host of many formation nodes takes 100 of each. rclpy
turns every received message into Python objects (an Odometry is 15 of
them) and every sent one back; measured here (``tools/wire_bench.py``)
that conversion is most of a message's cost in the receiving process. The
subscriptions that take these messages therefore ask rclpy for the bytes
(``raw=True``) and read the few fields they use straight from them, and the
simulator fills pre-serialized templates and publishes bytes. The values are
the same, bit for bit, as through the message objects
(``tests/test_cdr.py`` compares both ways with rclpy's own serializer).

A buffer this module does not recognise (another encapsulation, for
example big endian, or a length that does not add up) is not guessed at: the
readers return None and the caller falls back to rclpy's deserializer
(:mod:`agv_ros.conversions` ``*_wire_*`` functions).

Layout (XCDR1): a 4-byte encapsulation header (``00 01`` = CDR little
endian, then two option bytes), then the fields in declaration order, each
aligned to its own size counted from the end of the header; a string is a
uint32 length (with its NUL) and the bytes; a sequence a uint32 count and
the elements.
"""

from __future__ import annotations

import struct

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.serialization import serialize_message

__all__ = ["odometry_fields", "scan_fields", "twist_fields", "OdometryWriter", "LaserScanWriter",
           "TwistWriter"]

#: The encapsulation identifier of CDR little endian (the options that follow are not read).
CDR_LE = b"\x00\x01"
_HEAD = 4  # encapsulation header bytes; alignment counts from its end

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time: int32 sec, uint32 nanosec
_POSE = struct.Struct("<7d")  # geometry_msgs/Pose: position x y z, orientation x y z w
_TWIST = struct.Struct("<6d")  # geometry_msgs/Twist: linear x y z, angular x y z
_SCAN_INFO = struct.Struct("<7f")  # angle_min, angle_max, angle_increment, time_increment, scan_time, range_min/max
_POSE_COV = 36 * 8  # float64[36]


def _align(off: int, n: int) -> int:
    """``off`` (counted from the end of the header) rounded up to a multiple of ``n``."""
    return (off + n - 1) // n * n


def _string(buf: bytes, off: int) -> tuple[str, int] | None:
    """The string at payload offset ``off`` (aligned to 4 first) and the offset after it."""
    off = _align(off, 4)
    if _HEAD + off + 4 > len(buf):
        return None
    (n,) = _U32.unpack_from(buf, _HEAD + off)
    start = _HEAD + off + 4
    if n == 0 or start + n > len(buf) or buf[start + n - 1] != 0:
        return None
    try:
        return bytes(buf[start:start + n - 1]).decode("utf-8"), off + 4 + n
    except UnicodeDecodeError:
        return None


def _header(buf: bytes) -> tuple[str, int, int, int] | None:
    """std_msgs/Header of a message that starts with one: ``(frame_id, sec,
    nanosec, offset after it)``, or None (not CDR little endian, too short)."""
    if len(buf) < _HEAD + 12 or buf[:2] != CDR_LE:
        return None
    sec, nanosec = _STAMP.unpack_from(buf, _HEAD)
    s = _string(buf, 8)
    if s is None:
        return None
    return s[0], sec, nanosec, s[1]


def _odometry_offsets(buf: bytes) -> tuple[str, str, int, int, int, int] | None:
    """``(frame_id, child_frame_id, sec, nanosec, offset of the pose, offset
    after the child frame)`` of a serialized Odometry (payload offsets)."""
    h = _header(buf)
    if h is None:
        return None
    frame, sec, nanosec, off = h
    s = _string(buf, off)
    if s is None:
        return None
    child, off = s
    pose = _align(off, 8)
    # pose (7 doubles), its covariance, twist (6 doubles), its covariance
    if _HEAD + pose + _POSE.size + _POSE_COV + _TWIST.size + _POSE_COV > len(buf):
        return None
    return frame, child, sec, nanosec, pose, off


def odometry_fields(buf: bytes) -> tuple | None:
    """The fields of a serialized nav_msgs/Odometry the fleet reads:
    ``(frame_id, sec, nanosec, x, y, qx, qy, qz, qw, linear_x, angular_z)``,
    or None when the buffer is not one this module reads (the caller then
    deserializes it)."""
    o = _odometry_offsets(buf)
    if o is None:
        return None
    frame, _, sec, nanosec, pose, _ = o
    x, y, _, qx, qy, qz, qw = _POSE.unpack_from(buf, _HEAD + pose)
    vx, _, _, _, _, wz = _TWIST.unpack_from(buf, _HEAD + pose + _POSE.size + _POSE_COV)
    return frame, sec, nanosec, x, y, qx, qy, qz, qw, vx, wz


def _scan_layout(buf: bytes) -> tuple | None:
    """``(frame_id, sec, nanosec, the 7 float32 fields, beams, offset of the
    ranges in buf, offset after the frame_id in buf)`` of a serialized LaserScan."""
    h = _header(buf)
    if h is None:
        return None
    frame, sec, nanosec, end = h
    off = _HEAD + _align(end, 4)
    if off + _SCAN_INFO.size + 4 > len(buf):
        return None
    info = _SCAN_INFO.unpack_from(buf, off)
    off += _SCAN_INFO.size
    (n,) = _U32.unpack_from(buf, off)
    if off + 4 + 4 * n + 4 > len(buf):  # the ranges and the intensities' count
        return None
    return frame, sec, nanosec, info, n, off + 4, _HEAD + end


def scan_fields(buf: bytes) -> tuple | None:
    """The fields of a serialized sensor_msgs/LaserScan: ``(frame_id, sec,
    nanosec, angle_min, angle_max, angle_increment, time_increment,
    scan_time, range_min, range_max, ranges)`` (``ranges`` a float32 array
    viewing the buffer; the intensities are not read), or None (see
    :func:`odometry_fields`)."""
    s = _scan_layout(buf)
    if s is None:
        return None
    frame, sec, nanosec, info, n, off, _ = s
    return (frame, sec, nanosec, *info, np.frombuffer(buf, dtype="<f4", count=n, offset=off))


def twist_fields(buf: bytes) -> tuple[float, float, float, float, float, float] | None:
    """``(linear x, y, z, angular x, y, z)`` of a serialized geometry_msgs/Twist, or None."""
    if len(buf) < _HEAD + _TWIST.size or buf[:2] != CDR_LE:
        return None
    return _TWIST.unpack_from(buf, _HEAD)


class OdometryWriter:
    """One AGV's Odometry as bytes: ``template`` (a message) serialized once,
    then each :meth:`write` sets the stamp, the planar pose and the body
    twist in a copy. Every other field keeps the template's value.

    Parameters
    ----------
    template : nav_msgs/Odometry
        The message (frames, covariances) whose serialized form is filled.
    """

    def __init__(self, template) -> None:
        self._buf = bytearray(serialize_message(template))
        o = _odometry_offsets(bytes(self._buf))
        if o is None:
            raise ValueError("OdometryWriter: rclpy's serialized Odometry is not CDR little endian")
        pose = _HEAD + o[4]
        self._buf[_HEAD + o[5]:pose] = bytes(pose - _HEAD - o[5])  # the padding (rclpy leaves what memory held)
        self._xy, self._q = pose, pose + 3 * 8 + 2 * 8  # position x, y; orientation z, w
        twist = pose + _POSE.size + _POSE_COV
        self._v, self._w = twist, twist + 5 * 8

    def write(self, sec: int, nanosec: int, x: float, y: float, qz: float, qw: float, v: float,
              omega: float) -> bytes:
        """The serialized message with these values (floats as given, no rounding)."""
        b = self._buf
        _STAMP.pack_into(b, _HEAD, sec, nanosec)
        struct.pack_into("<2d", b, self._xy, x, y)
        struct.pack_into("<2d", b, self._q, qz, qw)
        struct.pack_into("<d", b, self._v, v)
        struct.pack_into("<d", b, self._w, omega)
        return bytes(b)


class LaserScanWriter:
    """One scanner's LaserScan as bytes: ``template`` (a message with the
    final number of beams) serialized once, then each :meth:`write` sets the
    stamp and the ranges (float32, as the message keeps them) in a copy."""

    def __init__(self, template) -> None:
        buf = serialize_message(template)
        s = _scan_layout(buf)
        if s is None:
            raise ValueError("LaserScanWriter: rclpy's serialized LaserScan is not CDR little endian")
        self.n_beams = s[4]
        self._buf = bytearray(buf)
        end = s[6]  # the frame_id's end; the padding after it zeroed (rclpy leaves what memory held)
        pad = _align(end - _HEAD, 4) - (end - _HEAD)
        self._buf[end:end + pad] = bytes(pad)
        self._ranges = np.frombuffer(self._buf, dtype="<f4", count=self.n_beams, offset=s[5])

    def write(self, sec: int, nanosec: int, ranges: np.ndarray) -> bytes:
        """The serialized message with this stamp and ``ranges`` (``n_beams``
        values, converted to float32 as ``LaserScan.ranges`` stores them)."""
        _STAMP.pack_into(self._buf, _HEAD, sec, nanosec)
        self._ranges[:] = ranges
        return bytes(self._buf)


class TwistWriter:
    """A planar command as a serialized geometry_msgs/Twist (``linear.x``,
    ``angular.z``; the other four components 0)."""

    def __init__(self) -> None:
        self._buf = bytearray(serialize_message(Twist()))
        if twist_fields(bytes(self._buf)) is None:
            raise ValueError("TwistWriter: rclpy's serialized Twist is not CDR little endian")

    def write(self, v: float, omega: float) -> bytes:
        """The serialized Twist of ``(v, omega)``."""
        _TWIST.pack_into(self._buf, _HEAD, v, 0.0, 0.0, 0.0, 0.0, omega)
        return bytes(self._buf)
