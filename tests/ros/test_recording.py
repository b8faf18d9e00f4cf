"""agv_fleet.recording: the schemas it writes decode what it recorded, and
``agv-fleet bag info`` refuses what is not a finished MCAP file."""

from __future__ import annotations

import pytest
from geometry_msgs.msg import Twist, Vector3
from rclpy.serialization import serialize_message

from agv_fleet import recording
from agv_fleet.recording import Recorder, bag_info, msg_definition
from agv_ros.qos import STATE


class _Node:
    """Just what Recorder needs of a node when nothing is discovered."""

    def get_topic_names_and_types(self):
        return []

    def create_subscription(self, cls, topic, cb, qos, raw=False):
        assert raw  # recorded still serialised
        self.cb = cb
        return object()

    def destroy_subscription(self, sub):
        pass


def test_definitions_carry_every_dependency():
    text = msg_definition("nav_msgs/msg/Odometry")
    deps = [line for line in text.splitlines() if line.startswith("MSG: ")]
    assert deps[:2] == ["MSG: std_msgs/Header", "MSG: builtin_interfaces/Time"]
    assert "MSG: geometry_msgs/Quaternion" in deps and len(deps) == len(set(deps))
    with pytest.raises(FileNotFoundError, match="no_such_msgs/msg/Nothing"):
        msg_definition("no_such_msgs/msg/Nothing")


def test_recorded_messages_decode_with_the_written_schema(tmp_path):
    from mcap_ros2.reader import read_ros2_messages

    node = _Node()
    rec = Recorder(node, tmp_path / "r.mcap")
    rec.subscribe("/agv1/cmd_vel", "geometry_msgs/msg/Twist", STATE)
    for k in range(5):
        node.cb(serialize_message(Twist(linear=Vector3(x=0.1 * k), angular=Vector3(z=-0.2))))
    rec.close()
    got = [(m.channel.topic, m.ros_msg.linear.x, m.ros_msg.angular.z) for m in read_ros2_messages(str(rec.path))]
    assert got == [("/agv1/cmd_vel", pytest.approx(0.1 * k), pytest.approx(-0.2)) for k in range(5)]
    info = bag_info(rec.path)
    assert info.topics == {"/agv1/cmd_vel": ("geometry_msgs/msg/Twist", 5)} and info.messages == 5


def test_a_recording_finished_at_a_step_holds_that_step_and_no_later_one(tmp_path):
    """The demo ends the recording at its last step: odometry stamped later is
    not recorded, and caught_up() says when the late step itself is in (on
    a loaded machine the recorder's messages arrived seconds behind the
    monitor's, and the file ended 7 s of sim time early)."""
    from mcap_ros2.reader import read_ros2_messages
    from nav_msgs.msg import Odometry

    def odom(t: float) -> bytes:
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = int(t), int(round((t - int(t)) * 1e9))
        return serialize_message(m)

    assert recording._stamp_s(odom(134.15)) == pytest.approx(134.15, abs=1e-9)
    node = _Node()
    rec = Recorder(node, tmp_path / "r.mcap")
    rec.subscribe("/agv1/odom", "nav_msgs/msg/Odometry", STATE, stamped=True)
    for k in range(3):
        node.cb(odom(0.05 * k))
    rec.finish_at(0.2)
    assert not rec.caught_up()  # steps 3 and 4 are still on their way
    for k in range(3, 7):  # they arrive, and two later steps after them
        node.cb(odom(0.05 * k))
    assert rec.caught_up()
    rec.close()
    got = [m.ros_msg.header.stamp.nanosec * 1e-9 for m in read_ros2_messages(str(rec.path))]
    assert got == pytest.approx([0.0, 0.05, 0.1, 0.15, 0.2])


def test_bag_info_refuses_missing_and_broken_files(tmp_path, capsys):
    with pytest.raises(ValueError, match="no such file"):
        bag_info(tmp_path / "none.mcap")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    with pytest.raises(ValueError, match="not a readable MCAP file"):
        bag_info(bad)
    assert recording.main(["info", str(bad)]) == 2
    assert "agv-fleet bag info:" in capsys.readouterr().err
