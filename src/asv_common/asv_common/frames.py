"""Planar frame helpers shared by the nodes and the simulator (map ENU, base_link FLU)."""
from __future__ import annotations

import math


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """ENU yaw [rad] of the rotation (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def yaw_from_quaternion(q) -> float:
    """ENU yaw [rad] of a geometry_msgs/Quaternion."""
    return quaternion_to_yaw(q.x, q.y, q.z, q.w)


def body_to_world(yaw: float, vx_body: float, vy_body: float) -> tuple[float, float]:
    """Rotate a planar body vector (FLU) into the world (ENU) by the ENU yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * vx_body - s * vy_body, s * vx_body + c * vy_body)
