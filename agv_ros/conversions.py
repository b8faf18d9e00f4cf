"""Every ROS message <-> numpy conversion of the project, in one place.

Node modules call only these functions to turn messages into arrays and back,
so the cores never see a message and the nodes never do arithmetic. Every
``*_to_*`` reader validates what it reads and raises :class:`MessageError`
(a ValueError) for NaN/Inf, wrong frames or malformed content, so a node can
drop, log and count a bad message in one ``except`` clause. The
``*_wire_to_*`` readers take a serialized message (a ``raw=True``
subscription's bytes) and apply the same checks to the fields
:mod:`agv_ros.cdr` reads from it, without building the message.
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, Twist
from nav_msgs.msg import OccupancyGrid, Odometry, Path
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from agv_ros import cdr
from formation_control.controller import ArcEstimate
from formation_control.safety import Scan

__all__ = [
    "MessageError",
    "time_to_sec",
    "sec_to_time",
    "clock_msg",
    "yaw_to_quaternion",
    "quaternion_to_yaw",
    "path_end_yaw",
    "path_start_yaw",
    "pose_stamped_to_xy_yaw",
    "goal_pose_msg",
    "path_to_array",
    "array_to_path",
    "grid_to_occupancy",
    "occupancy_to_values",
    "odometry_msg",
    "odometry_to_arrays",
    "odometry_wire_to_arrays",
    "laser_scan_msg",
    "laser_scan_ranges",
    "twist_msg",
    "twist_to_array",
    "twist_wire_to_array",
    "diagnostic_array",
    "formation_markers",
    "laser_scan_to_arrays",
    "laser_scan_wire_to_arrays",
    "safety_markers",
    "points_to_pose_array",
    "pose_array_to_points",
    "ARC_FRAME",
    "arc_estimate_msg",
    "msg_to_arc_estimate",
]

#: frame_id of ``/<agv>/leader_arc``: the coordinates are along the leader's path, not in ``map``.
ARC_FRAME = "leader_path"

#: How far a quaternion's norm may stray from 1 before it is refused.
QUATERNION_NORM_TOLERANCE = 1e-3


class MessageError(ValueError):
    """A received message is malformed (non-finite values, wrong frame, ...)."""


# ---------------------------------------------------------------- time
def time_to_sec(stamp: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return _seconds(stamp.sec, stamp.nanosec)


def _seconds(sec: int, nanosec: int) -> float:
    return float(sec) + 1e-9 * float(nanosec)


def sec_to_time(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of ``t_s`` seconds (rounded to the ns)."""
    ns = int(round(float(t_s) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def sec_to_duration(t_s: float) -> Duration:
    """``builtin_interfaces/Duration`` of ``t_s`` seconds."""
    ns = int(round(float(t_s) * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def clock_msg(t_s: float) -> Clock:
    """``rosgraph_msgs/Clock`` at ``t_s`` seconds of sim time."""
    return Clock(clock=sec_to_time(t_s))


# ---------------------------------------------------------------- poses
def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Quaternion of a rotation by ``yaw`` about z (REP-103, CCW positive)."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def quaternion_to_yaw(q: Quaternion, *, check: bool = True) -> float:
    """Yaw of a quaternion; refuses non-finite or non-unit ones when ``check``."""
    return _yaw(float(q.x), float(q.y), float(q.z), float(q.w), check)


def _yaw(x: float, y: float, z: float, w: float, check: bool) -> float:
    if check:
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
            raise MessageError("orientation quaternion has non-finite components")
        n = math.sqrt(x * x + y * y + z * z + w * w)
        if abs(n - 1.0) > QUATERNION_NORM_TOLERANCE:
            raise MessageError(f"orientation quaternion is not unit length (norm {n:.6g})")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _finite(name: str, *values: float) -> None:
    if not all(math.isfinite(float(v)) for v in values):
        raise MessageError(f"{name} has non-finite values {tuple(float(v) for v in values)}")


def _check_frame(header: Header, frame_id: str | None, what: str) -> None:
    _check_frame_id(header.frame_id, frame_id, what)


def _check_frame_id(actual: str, frame_id: str | None, what: str) -> None:
    if frame_id is not None and actual != frame_id:
        raise MessageError(f"{what} is in frame {actual!r}, expected {frame_id!r}")


def _deserialize(buf: bytes, msg_type):
    """A serialized message that :mod:`agv_ros.cdr` does not read, through rclpy."""
    try:
        return deserialize_message(buf, msg_type)
    except Exception as exc:  # rclpy raises RuntimeError/ValueError/... for bytes it cannot take
        raise MessageError(f"undecodable {msg_type.__name__} ({len(buf)} bytes): {exc}") from None


def pose_stamped_to_xy_yaw(msg: PoseStamped, frame_id: str | None = "map") -> tuple[float, float, float]:
    """(x, y, yaw) of a PoseStamped, checked for frame, finiteness and a unit quaternion."""
    _check_frame(msg.header, frame_id, "pose")
    p = msg.pose.position
    _finite("pose position", p.x, p.y, p.z)
    return float(p.x), float(p.y), quaternion_to_yaw(msg.pose.orientation)


def goal_pose_msg(x: float, y: float, yaw: float | None, stamp: Time, frame_id: str = "map") -> PoseStamped:
    """A goal as the planner reads it from ``goal_pose``: ``yaw`` None gives
    the identity orientation, which the planner takes as "no yaw" (the
    path's last pose then keeps its last segment's heading)."""
    msg = PoseStamped(header=Header(stamp=stamp, frame_id=frame_id))
    msg.pose.position = Point(x=float(x), y=float(y), z=0.0)
    msg.pose.orientation = yaw_to_quaternion(0.0) if yaw is None else yaw_to_quaternion(yaw)
    return msg


def _pose(x: float, y: float, yaw: float) -> Pose:
    return Pose(position=Point(x=float(x), y=float(y), z=0.0), orientation=yaw_to_quaternion(yaw))


# ---------------------------------------------------------------- paths
def path_to_array(msg: Path, frame_id: str | None = "map") -> np.ndarray:
    """World points (k, 2) of a nav_msgs/Path; refuses an empty path, a
    wrong frame and non-finite points."""
    _check_frame(msg.header, frame_id, "path")
    if not msg.poses:
        raise MessageError("path is empty")
    pts = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in msg.poses], dtype=float)
    if not np.all(np.isfinite(pts)):
        raise MessageError("path has non-finite points")
    return pts


def path_start_yaw(msg: Path) -> float:
    """The yaw of a path's first pose (the leader's yaw when it was planned)."""
    if not msg.poses:
        raise MessageError("path is empty")
    return quaternion_to_yaw(msg.poses[0].pose.orientation)


def path_end_yaw(msg: Path) -> float:
    """The yaw of a path's last pose (the goal's yaw, or the last segment's heading)."""
    if not msg.poses:
        raise MessageError("path is empty")
    return quaternion_to_yaw(msg.poses[-1].pose.orientation)


def array_to_path(points, stamp: Time, frame_id: str = "map", *, end_yaw: float | None = None,
                  start_yaw: float | None = None) -> Path:
    """nav_msgs/Path through world points (k, 2).

    Each pose faces along the segment it starts (towards the next point).
    The last pose has ``end_yaw`` when given (a goal's orientation), else
    the last segment's heading (0 for a one-point path). The first pose has
    ``start_yaw`` when given: the robot's yaw when the path was planned (as a
    Nav2 path starts at the robot's pose; the formation nodes read it with
    :func:`path_start_yaw`).
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    header = Header(stamp=stamp, frame_id=frame_id)
    msg = Path(header=header)
    if len(pts) == 0:
        return msg
    d = np.diff(pts, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0]) if len(d) else np.zeros(0)
    last = float(end_yaw) if end_yaw is not None else (yaw[-1] if len(yaw) else 0.0)
    yaw = np.append(yaw, last)
    if start_yaw is not None and len(yaw) > 1:
        yaw[0] = float(start_yaw)
    msg.poses = [
        PoseStamped(header=header, pose=_pose(x, y, a)) for (x, y), a in zip(pts, yaw, strict=True)
    ]
    return msg


# ---------------------------------------------------------------- maps
def grid_to_occupancy(values, resolution: float, origin: Sequence[float], stamp: Time,
                      frame_id: str = "map") -> OccupancyGrid:
    """nav_msgs/OccupancyGrid of int8 ``values`` (H, W), row 0 at the bottom
    (the map's origin), 0 free / 100 occupied / -1 unknown."""
    v = np.asarray(values)
    if v.dtype == bool:
        v = np.where(v, 100, 0)
    v = v.astype(np.int8)
    msg = OccupancyGrid()
    msg.header = Header(stamp=stamp, frame_id=frame_id)
    msg.info.map_load_time = stamp
    msg.info.resolution = float(resolution)
    msg.info.width = int(v.shape[1])
    msg.info.height = int(v.shape[0])
    msg.info.origin = _pose(origin[0], origin[1], 0.0)
    msg.data = v.ravel().tolist()
    return msg


def occupancy_to_values(msg: OccupancyGrid) -> tuple[np.ndarray, float, tuple[float, float]]:
    """(values (H, W) int8, resolution, origin (x, y)) of an OccupancyGrid."""
    h, w = int(msg.info.height), int(msg.info.width)
    data = np.asarray(msg.data, dtype=np.int8)
    if data.size != h * w:
        raise MessageError(f"occupancy grid has {data.size} cells, expected {h} x {w}")
    o = msg.info.origin.position
    return data.reshape(h, w), float(msg.info.resolution), (float(o.x), float(o.y))


# ---------------------------------------------------------------- odometry
def odometry_msg(x: float, y: float, yaw: float, v: float, omega: float, stamp: Time,
                 child_frame_id: str, frame_id: str = "map") -> Odometry:
    """nav_msgs/Odometry of a planar pose and body-frame twist (v along x)."""
    msg = Odometry()
    msg.header = Header(stamp=stamp, frame_id=frame_id)
    msg.child_frame_id = child_frame_id
    msg.pose.pose = _pose(x, y, yaw)
    msg.twist.twist.linear.x = float(v)
    msg.twist.twist.angular.z = float(omega)
    return msg


def odometry_to_arrays(msg: Odometry, frame_id: str | None = "map") -> tuple[np.ndarray, np.ndarray, float]:
    """(pose [x, y, yaw], velocity [v, omega], stamp seconds) of an Odometry,
    checked for frame and finiteness."""
    p, q, t, stamp = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist, msg.header.stamp
    return _odometry(msg.header.frame_id, stamp.sec, stamp.nanosec, p.x, p.y, q.x, q.y, q.z, q.w,
                     t.linear.x, t.angular.z, frame_id)


def odometry_wire_to_arrays(buf: bytes, frame_id: str | None = "map") -> tuple[np.ndarray, np.ndarray, float]:
    """:func:`odometry_to_arrays` of a serialized Odometry (a ``raw=True``
    subscription's bytes), read without building the message
    (:func:`agv_ros.cdr.odometry_fields`; rclpy deserializes what that does not read)."""
    f = cdr.odometry_fields(buf)
    if f is None:
        return odometry_to_arrays(_deserialize(buf, Odometry), frame_id)
    return _odometry(*f, frame_id)


def _odometry(frame: str, sec: int, nanosec: int, x: float, y: float, qx: float, qy: float, qz: float,
              qw: float, v: float, omega: float, frame_id: str | None) -> tuple[np.ndarray, np.ndarray, float]:
    _check_frame_id(frame, frame_id, "odometry")
    _finite("odometry position", x, y)
    yaw = _yaw(float(qx), float(qy), float(qz), float(qw), True)
    _finite("odometry twist", v, omega)
    return np.array([x, y, yaw]), np.array([v, omega]), _seconds(sec, nanosec)


# ---------------------------------------------------------------- range scans
def laser_scan_ranges(ranges) -> array.array:
    """A float32 ``array.array`` of ``ranges`` for ``LaserScan.ranges`` (the
    message keeps it as is: no per-element check, no copy on assignment)."""
    return array.array("f", np.ascontiguousarray(ranges, dtype=np.float32).ravel().tobytes())


def laser_scan_msg(ranges, stamp: Time, frame_id: str, angle_min: float, angle_increment: float,
                   range_min: float, range_max: float, scan_time: float = 0.0,
                   time_increment: float = 0.0) -> LaserScan:
    """sensor_msgs/LaserScan of one scan (REP 117: ``+inf`` no return within
    ``range_max``, ``-inf`` closer than ``range_min``).

    Parameters
    ----------
    ranges : array_like, shape (n,)
        Range of beam ``k`` (metres) at ``angle_min + k * angle_increment``
        (radians, counter-clockwise, in ``frame_id``); sent as float32.
    stamp : builtin_interfaces/Time
        Time of the scan.
    frame_id : str
        The scanner's frame (the simulator: ``<agv>/base_link``).
    angle_min, angle_increment : float
        First beam's angle and the step between beams (radians);
        ``angle_max = angle_min + (n - 1) * angle_increment``.
    range_min, range_max : float
        Valid range limits (metres).
    scan_time : float, optional
        Seconds between scans.
    time_increment : float, optional
        Seconds between beams (0: every beam at the same instant).
    """
    r = laser_scan_ranges(ranges)
    msg = LaserScan()
    msg.header = Header(stamp=stamp, frame_id=frame_id)
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min) + max(len(r) - 1, 0) * float(angle_increment)
    msg.time_increment = float(time_increment)
    msg.scan_time = float(scan_time)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    msg.ranges = r
    return msg


# ---------------------------------------------------------------- commands
def twist_msg(v: float, omega: float) -> Twist:
    """geometry_msgs/Twist of a unicycle command."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(omega)
    return msg


def twist_to_array(msg: Twist) -> np.ndarray:
    """[v, omega] of a Twist; refuses non-finite fields. Components a
    unicycle cannot follow (linear.y, linear.z, angular.x, angular.y) are
    ignored, as diff_drive_controller does."""
    return _twist(msg.linear.x, msg.linear.y, msg.linear.z, msg.angular.x, msg.angular.y, msg.angular.z)


def twist_wire_to_array(buf: bytes) -> np.ndarray:
    """:func:`twist_to_array` of a serialized Twist (see :func:`odometry_wire_to_arrays`)."""
    f = cdr.twist_fields(buf)
    if f is None:
        return twist_to_array(_deserialize(buf, Twist))
    return _twist(*f)


def _twist(vx: float, vy: float, vz: float, wx: float, wy: float, wz: float) -> np.ndarray:
    _finite("twist", vx, vy, vz, wx, wy, wz)
    return np.array([vx, wz], dtype=float)


# ---------------------------------------------------------------- status
_LEVELS = {"OK": DiagnosticStatus.OK, "WARN": DiagnosticStatus.WARN,
           "ERROR": DiagnosticStatus.ERROR, "STALE": DiagnosticStatus.STALE}


def diagnostic_array(name: str, level: str, message: str, values: dict | None = None,
                     stamp: Time | None = None, hardware_id: str = "") -> DiagnosticArray:
    """A one-status diagnostic_msgs/DiagnosticArray for ``/diagnostics``.

    ``level`` is one of OK, WARN, ERROR, STALE; ``values`` become key/value
    pairs (as strings).
    """
    status = DiagnosticStatus(level=_LEVELS[level], name=name, message=message,
                              hardware_id=hardware_id)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in (values or {}).items()]
    arr = DiagnosticArray(status=[status])
    if stamp is not None:
        arr.header.stamp = stamp
    return arr


def formation_markers(positions, slots, links, stamp: Time, frame_id: str = "map",
                      ns: str = "formation") -> MarkerArray:
    """RViz markers: LINE_LIST of the communication links between AGV
    positions (``links`` as index pairs into ``positions``) and SPHERE_LIST
    of the desired slots (world points)."""
    header = Header(stamp=stamp, frame_id=frame_id)
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    sl = np.asarray(slots, dtype=float).reshape(-1, 2)
    link = Marker(header=header, ns=ns, id=0, type=Marker.LINE_LIST, action=Marker.ADD)
    link.scale.x = 0.05
    link.color = ColorRGBA(r=0.1, g=0.6, b=1.0, a=0.9)
    link.pose.orientation.w = 1.0
    for i, j in links:
        link.points.append(Point(x=pos[i, 0], y=pos[i, 1], z=0.0))
        link.points.append(Point(x=pos[j, 0], y=pos[j, 1], z=0.0))
    slot = Marker(header=header, ns=ns, id=1, type=Marker.SPHERE_LIST, action=Marker.ADD)
    slot.scale.x = slot.scale.y = slot.scale.z = 0.25
    slot.color = ColorRGBA(r=1.0, g=0.5, b=0.0, a=0.8)
    slot.pose.orientation.w = 1.0
    slot.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in sl]
    return MarkerArray(markers=[link, slot])


# ---------------------------------------------------------------- safety layer
def laser_scan_to_arrays(msg, frame_id: str | None = None) -> Scan:
    """A ``sensor_msgs/LaserScan`` as :class:`formation_control.safety.Scan`; ``frame_id`` (when
    given) must match the header's. Ranges may hold inf/NaN (REP 117: no
    return); the angles and limits must be finite.

    Raises
    ------
    MessageError
        Non-finite angles or limits, an empty scan, or the wrong frame.
    """
    m, stamp = msg, msg.header.stamp
    return _scan(m.header.frame_id, stamp.sec, stamp.nanosec, m.angle_min, m.angle_max, m.angle_increment,
                 m.time_increment, m.scan_time, m.range_min, m.range_max, m.ranges, frame_id)


def laser_scan_wire_to_arrays(buf: bytes, frame_id: str | None = None) -> Scan:
    """:func:`laser_scan_to_arrays` of a serialized LaserScan (see
    :func:`odometry_wire_to_arrays`)."""
    f = cdr.scan_fields(buf)
    if f is None:
        return laser_scan_to_arrays(_deserialize(buf, LaserScan), frame_id)
    return _scan(*f, frame_id)


def _scan(frame: str, sec: int, nanosec: int, angle_min: float, angle_max: float, angle_increment: float,
          time_increment: float, scan_time: float, range_min: float, range_max: float, ranges,
          frame_id: str | None) -> Scan:
    _check_frame_id(frame, frame_id, "scan")
    _finite("scan angles and limits", angle_min, angle_increment, range_min, range_max)
    ranges = np.asarray(ranges, dtype=float)
    if ranges.size == 0:
        raise MessageError("scan has no ranges")
    scan_time = float(scan_time) if math.isfinite(scan_time) and scan_time > 0.0 else 0.0
    return Scan(ranges, float(angle_min), float(angle_increment), float(range_min), float(range_max),
                _seconds(sec, nanosec), scan_time)


def safety_markers(position, constraint_points, active_points, stamp: Time, slowdown: float,
                   frame_id: str = "map", ns: str = "safety") -> MarkerArray:
    """RViz markers of the safety layer: POINTS of the obstacle points it
    constrained on (grey), POINTS of the active ones (red), and a text of
    the slow-down above the AGV."""
    header = Header(stamp=stamp, frame_id=frame_id)
    out = []
    for k, (pts, color) in enumerate(((constraint_points, ColorRGBA(r=0.6, g=0.6, b=0.6, a=0.8)),
                                       (active_points, ColorRGBA(r=1.0, g=0.1, b=0.1, a=1.0)))):
        m = Marker(header=header, ns=ns, id=k, type=Marker.POINTS, action=Marker.ADD)
        m.scale.x = m.scale.y = 0.08 + 0.04 * k
        m.color = color
        m.pose.orientation.w = 1.0
        m.points = [Point(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(pts, dtype=float).reshape(-1, 2)]
        out.append(m)
    p = np.asarray(position, dtype=float)
    text = Marker(header=header, ns=ns, id=2, type=Marker.TEXT_VIEW_FACING, action=Marker.ADD)
    text.pose.position = Point(x=float(p[0]), y=float(p[1]), z=0.8)
    text.pose.orientation.w = 1.0
    text.scale.z = 0.3
    text.color = ColorRGBA(r=1.0, g=0.2, b=0.2, a=1.0 if slowdown > 0 else 0.0)
    text.text = f"safety -{100 * slowdown:.0f}%" if slowdown > 0 else ""
    out.append(text)
    return MarkerArray(markers=out)


def points_to_pose_array(points, stamp: Time, frame_id: str = "map") -> PoseArray:
    """geometry_msgs/PoseArray of world points (M, 2) (identity orientations):
    what a stalled leader sends the planner on ``/<leader>/blocked``."""
    msg = PoseArray(header=Header(stamp=stamp, frame_id=frame_id))
    msg.poses = [_pose(float(x), float(y), 0.0) for x, y in np.asarray(points, dtype=float).reshape(-1, 2)]
    return msg


def pose_array_to_points(msg: PoseArray, frame_id: str | None = "map") -> np.ndarray:
    """The (M, 2) positions of a PoseArray.

    Raises
    ------
    MessageError
        Wrong frame or a non-finite position.
    """
    _check_frame(msg.header, frame_id, "blocked points")
    pts = np.array([[p.position.x, p.position.y] for p in msg.poses], dtype=float).reshape(-1, 2)
    if not np.isfinite(pts).all():
        raise MessageError("blocked points are not all finite")
    return pts


def arc_estimate_msg(est: ArcEstimate) -> PoseStamped:
    """geometry_msgs/PoseStamped of an AGV's estimate of the leader's
    progress (``/<agv>/leader_arc``): frame ``leader_path``, stamp the sim
    time of the estimate, ``pose.position.x`` the leader's arc length on its
    path (m), ``position.y`` its rate along it (m/s), ``position.z`` the
    path's key (:func:`formation_control.controller.path_key`, an integer
    below 2^32), ``pose.orientation`` the formation's turn round the leader
    at the goal so far (a rotation about z by ``turn_rad``; identity before
    that turn)."""
    return PoseStamped(header=Header(stamp=sec_to_time(est.t), frame_id=ARC_FRAME),
                       pose=Pose(position=Point(x=float(est.s_m), y=float(est.rate_mps), z=float(est.path_key)),
                                 orientation=yaw_to_quaternion(est.turn_rad)))


def msg_to_arc_estimate(msg: PoseStamped) -> ArcEstimate:
    """The :class:`~formation_control.controller.ArcEstimate` of a ``/<agv>/leader_arc`` message.

    Raises
    ------
    MessageError
        Wrong frame, a non-finite value, a path key that is not an integer
        in [0, 2^32), or an orientation that is not a unit quaternion.
    """
    _check_frame(msg.header, ARC_FRAME, "leader arc estimate")
    p = msg.pose.position
    _finite("leader arc estimate", p.x, p.y, p.z)
    if p.z != math.floor(p.z) or not 0.0 <= p.z < 2.0 ** 32:
        raise MessageError(f"leader arc estimate: path key {p.z!r} is not an integer in [0, 2^32)")
    try:
        turn = quaternion_to_yaw(msg.pose.orientation)
    except MessageError as exc:
        raise MessageError(f"leader arc estimate: {exc}") from None
    return ArcEstimate(float(p.x), float(p.y), time_to_sec(msg.header.stamp), int(p.z), turn)
