"""tf_publisher: the TF tree (REP-105, asv_common.tf) on /tf and /tf_static.

    python -m asv_bringup.tf_node --ros-args -p use_sim_time:=true      (ros2 run asv_bringup tf_publisher)

Subscribes: asv/odom (nav_msgs/Odometry) -> ``map -> odom`` and ``odom -> base_link`` on /tf;
uav/pose (geometry_msgs/PoseStamped) -> ``map -> uav_base_link`` on /tf; the fixed frames
(``uav_base_link -> uav_camera``) once on /tf_static (reliable, transient local). Each transform
carries the stamp of the message it comes from (sim time). /tf and /tf_static are absolute names:
``run_all.py --namespace`` remaps them into the stack's namespace. The node takes no part in
lockstep: nothing in the stack reads /tf, so it only follows what the stack publishes.
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from tf2_msgs.msg import TFMessage

from asv_common import qos, tf
from asv_common.node_main import run_node
from asv_common.timeutil import from_sec, to_sec
from asv_common.validate import RejectCounter


def transform_msg(t: tf.Transform) -> TransformStamped:
    m = TransformStamped()
    m.header.stamp = from_sec(t.stamp_s)
    m.header.frame_id = t.parent
    m.child_frame_id = t.child
    m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = t.translation
    (m.transform.rotation.x, m.transform.rotation.y,
     m.transform.rotation.z, m.transform.rotation.w) = t.rotation
    return m


def tf_message(transforms) -> TFMessage:
    return TFMessage(transforms=[transform_msg(t) for t in transforms])


def _pose(p) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    return ((p.position.x, p.position.y, p.position.z),
            (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))


class TfPublisher(Node):
    def __init__(self) -> None:
        super().__init__("tf_publisher")
        self._rejects = RejectCounter(self.get_logger(), "tf_publisher")
        self._pub_tf = self.create_publisher(TFMessage, "/tf", qos.TF)
        self._pub_static = self.create_publisher(TFMessage, "/tf_static", qos.TF_STATIC)
        self._pub_static.publish(tf_message(tf.STATIC_TRANSFORMS))
        self.create_subscription(Odometry, "asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(PoseStamped, "uav/pose", self._on_uav_pose, qos.SENSOR)

    def _on_odom(self, msg: Odometry) -> None:
        self._publish("/asv/odom", tf.boat_transforms, to_sec(msg.header.stamp), msg.pose.pose)

    def _on_uav_pose(self, msg: PoseStamped) -> None:
        self._publish("/uav/pose", tf.uav_transforms, to_sec(msg.header.stamp), msg.pose)

    def _publish(self, source: str, make, stamp_s: float, pose) -> None:
        try:
            transforms = make(stamp_s, *_pose(pose))
        except ValueError as exc:
            self._rejects.reject(source, str(exc))
            return
        self._pub_tf.publish(tf_message(transforms))


def main(args=None) -> None:
    run_node(TfPublisher, args)


if __name__ == "__main__":
    main()
