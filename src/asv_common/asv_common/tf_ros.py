"""The TF tree on ROS topics: asv_common.tf's transforms as tf2_msgs/TFMessage on /tf and /tf_static.

The node that owns a pose sends its transforms itself, as mavros and the PX4 bridges do: the MAVLink
bridge ``map -> odom -> base_link`` with every odometry message, the UAV node ``map -> uav_base_link``
with every pose and the camera once on /tf_static. /tf and /tf_static are absolute names
(``run_all.py --namespace`` remaps them into the stack's namespace), never lockstep-gated
(asv_common.lockstep.UNGATED_TOPICS): nothing in the stack reads them.
"""
from __future__ import annotations

from typing import Callable, Iterable

from geometry_msgs.msg import TransformStamped
from tf2_msgs.msg import TFMessage

from asv_common import qos, tf
from asv_common.timeutil import from_sec
from asv_common.validate import RejectCounter

TF_TOPIC, TF_STATIC_TOPIC = "/tf", "/tf_static"


def transform_msg(t: tf.Transform) -> TransformStamped:
    m = TransformStamped()
    m.header.stamp = from_sec(t.stamp_s)
    m.header.frame_id = t.parent
    m.child_frame_id = t.child
    m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = t.translation
    (m.transform.rotation.x, m.transform.rotation.y,
     m.transform.rotation.z, m.transform.rotation.w) = t.rotation
    return m


def tf_message(transforms: Iterable[tf.Transform]) -> TFMessage:
    return TFMessage(transforms=[transform_msg(t) for t in transforms])


def pose_tuple(p) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """A geometry_msgs/Pose as (position, orientation x, y, z, w)."""
    return ((p.position.x, p.position.y, p.position.z),
            (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w))


class TfBroadcaster:
    """/tf (and, when ``static`` is given, /tf_static once, latched) for one node. A pose that
    cannot make a transform (non-finite, degenerate quaternion) is counted in ``rejects`` and sends
    nothing. ``publish(publisher, msg)`` replaces ``publisher.publish(msg)`` (a node that publishes
    from a reader thread and must stay quiet while its context shuts down)."""

    def __init__(self, node, rejects: RejectCounter, static: Iterable[tf.Transform] = (),
                 publish: Callable[[object, TFMessage], None] | None = None) -> None:
        self._rejects = rejects
        self._send = publish or (lambda publisher, msg: publisher.publish(msg))
        self._pub = node.create_publisher(TFMessage, TF_TOPIC, qos.TF)
        static = tuple(static)
        self._static_pub = None
        if static:
            self._static_pub = node.create_publisher(TFMessage, TF_STATIC_TOPIC, qos.TF_STATIC)
            self._send(self._static_pub, tf_message(static))

    def send_pose(self, source: str, make: Callable[..., list[tf.Transform]], stamp_s: float, pose) -> bool:
        """Send ``make(stamp_s, position, orientation)`` for a geometry_msgs/Pose; False if rejected.
        With no reader of /tf (a bench run without recorder or viewer) the pose is checked but no
        message is built or sent: /tf is volatile, so a reader that comes later misses nothing."""
        try:
            transforms = make(stamp_s, *pose_tuple(pose))
        except ValueError as exc:
            self._rejects.reject(source, str(exc))
            return False
        if self.listened():
            self._send(self._pub, tf_message(transforms))
        return True

    def listened(self) -> bool:
        """Whether some reader of /tf is matched with this broadcaster."""
        return self._pub.get_subscription_count() > 0
