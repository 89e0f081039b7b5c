"""asv_common.tf_ros on real rclpy topics: a node's TfBroadcaster sends its pose's transforms on /tf
with the pose's stamp, its static transforms latched on /tf_static (a late subscriber still gets
them), a pose that cannot make a transform sends nothing and is counted, and with no reader of
/tf a pose is checked but not sent."""
from __future__ import annotations

import math

import pytest
from geometry_msgs.msg import Pose
from tf2_msgs.msg import TFMessage

from asv_common import qos, tf
from asv_common.tf_ros import TfBroadcaster, tf_message
from asv_common.validate import RejectCounter


def _pose(x: float, y: float, yaw: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y = x, y
    p.orientation.z, p.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return p


def _edges(msgs) -> set[tuple[str, str]]:
    return {(t.header.frame_id, t.child_frame_id) for m in msgs for t in m.transforms}


@pytest.mark.integration
def test_broadcaster_sends_pose_transforms_and_latched_static(ros):
    rejects = RejectCounter(ros.node.get_logger(), "test")
    sent: list[TFMessage] = []                 # everything the broadcaster hands to a publisher

    def publish(publisher, msg):
        sent.append(msg)
        publisher.publish(msg)

    bc = TfBroadcaster(ros.node, rejects, tf.STATIC_TRANSFORMS, publish=publish)
    assert len(sent) == 1                      # the static transforms, at once
    assert not bc.listened()
    assert not bc.send_pose("odom", tf.boat_transforms, 11.0, _pose(math.inf, 0.0, 0.0))
    assert rejects.total == 1                  # checked without a reader too
    assert bc.send_pose("odom", tf.boat_transforms, 11.5, _pose(1.0, 1.0, 0.0))
    assert len(sent) == 1                      # no reader of /tf: nothing built or sent
    got: list[TFMessage] = []
    static: list[TFMessage] = []
    ros.node.create_subscription(TFMessage, "/tf", got.append, qos.TF)
    ros.node.create_subscription(TFMessage, "/tf_static", static.append, qos.TF_STATIC)   # after the publish
    ros.wait_for(lambda: bc.listened() and bool(static), 20.0, "the /tf reader matched, latched /tf_static")
    assert _edges(static) == {("uav_base_link", "uav_camera")}

    assert bc.send_pose("odom", tf.boat_transforms, 12.25, _pose(3.0, -1.5, 0.7))
    assert len(sent) == 2                      # a reader now: sent
    ros.wait_for(lambda: bool(got), 20.0, "/tf")
    assert _edges(got) == {("map", "odom"), ("odom", "base_link")}
    boat = next(t for t in got[0].transforms if t.child_frame_id == "base_link")
    assert (boat.header.stamp.sec, boat.header.stamp.nanosec) == (12, 250_000_000)   # not the pose of 11.5 s
    assert (boat.transform.translation.x, boat.transform.translation.y) == (3.0, -1.5)
    assert boat.transform.rotation.z == pytest.approx(math.sin(0.35))

    bad = _pose(math.nan, 0.0, 0.0)
    assert not bc.send_pose("odom", tf.boat_transforms, 13.0, bad)
    assert rejects.total == 2
    assert bc.send_pose("uav", tf.uav_transforms, 13.5, _pose(1.0, 2.0, 0.0))
    ros.wait_for(lambda: len(got) >= 2, 20.0, "the second /tf")
    assert len(got) == 2 and _edges(got[1:]) == {("map", "uav_base_link")}   # the rejected pose sent nothing


@pytest.mark.parametrize("stamp_s, sec, nanosec", [(0.0, 0, 0), (1.5, 1, 500_000_000), (73.95, 73, 950_000_000)])
def test_tf_message_keeps_stamp_frames_and_values(stamp_s, sec, nanosec):
    m = tf_message(tf.boat_transforms(stamp_s, (1.0, 2.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    assert [(t.header.frame_id, t.child_frame_id) for t in m.transforms] == [("map", "odom"), ("odom", "base_link")]
    assert all((t.header.stamp.sec, t.header.stamp.nanosec) == (sec, nanosec) for t in m.transforms)
    assert (m.transforms[1].transform.translation.x, m.transforms[1].transform.translation.y) == (1.0, 2.0)
