"""tf_publisher: the TF tree (REP-105, asv_common.tf) on /tf and /tf_static.

    python -m asv_bringup.tf_node --ros-args -p use_sim_time:=true      (ros2 run asv_bringup tf_publisher)

Subscribes: asv/odom (nav_msgs/Odometry) -> ``map -> odom`` and ``odom -> base_link`` on /tf;
uav/pose (geometry_msgs/PoseStamped) -> ``map -> uav_base_link`` on /tf; the fixed frames
(``uav_base_link -> uav_camera``) once on /tf_static (reliable, transient local). Each transform
carries the stamp of the message it comes from (sim time). /tf and /tf_static are absolute names.

The stack does not start it: the MAVLink bridge and the UAV node send their own TF
(asv_common.tf_ros, their ``publish_tf`` parameters). It is the tool for odometry from elsewhere
(a bag recorded without /tf, another bridge such as mavros with its TF off).
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node

from asv_common import qos, tf
from asv_common.node_main import run_node
from asv_common.tf_ros import TfBroadcaster
from asv_common.timeutil import to_sec
from asv_common.validate import RejectCounter


class TfPublisher(Node):
    def __init__(self) -> None:
        super().__init__("tf_publisher")
        self._tf = TfBroadcaster(self, RejectCounter(self.get_logger(), "tf_publisher"), tf.STATIC_TRANSFORMS)
        self.create_subscription(Odometry, "asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(PoseStamped, "uav/pose", self._on_uav_pose, qos.SENSOR)

    def _on_odom(self, msg: Odometry) -> None:
        self._tf.send_pose("/asv/odom", tf.boat_transforms, to_sec(msg.header.stamp), msg.pose.pose)

    def _on_uav_pose(self, msg: PoseStamped) -> None:
        self._tf.send_pose("/uav/pose", tf.uav_transforms, to_sec(msg.header.stamp), msg.pose)


def main(args=None) -> None:
    run_node(TfPublisher, args)


if __name__ == "__main__":
    main()
