"""Frame conventions shared by every package (pure Python/numpy).

- map: ENU (x east, y north, z up); yaw from east, counter-clockwise.
- base_link: FLU (x forward, y left, z up); yaw rate positive counter-clockwise.
- MAVLink local: NED (x north, y east, z down); yaw from north, clockwise.
- MAVLink body: FRD (x forward, y right, z down); yaw rate positive clockwise (seen from above).
"""
from __future__ import annotations

import math

import numpy as np

from .geometry import wrap_angle

EARTH_RADIUS_M = 6378137.0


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


wrap_pi = wrap_angle   # angle wrapped to [-pi, pi) (asv_common.geometry)


def enu_to_ned(x_e: float, y_n: float, z_u: float = 0.0) -> tuple[float, float, float]:
    return (y_n, x_e, -z_u)


def ned_to_enu(x_n: float, y_e: float, z_d: float = 0.0) -> tuple[float, float, float]:
    return (y_e, x_n, -z_d)


def yaw_enu_to_ned(yaw_enu: float) -> float:
    return wrap_pi(math.pi / 2.0 - yaw_enu)


def yaw_ned_to_enu(yaw_ned: float) -> float:
    return wrap_pi(math.pi / 2.0 - yaw_ned)


def flu_to_frd(x: float, y: float, z: float = 0.0) -> tuple[float, float, float]:
    """Vectors (velocities) and angular rates alike: y and z flip."""
    return (x, -y, -z)


frd_to_flu = flu_to_frd  # the same involution


def local_to_global(x_e: float, y_n: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    """Flat-earth conversion of map ENU metres around (lat0, lon0) to WGS84 degrees."""
    lat = lat0_deg + math.degrees(y_n / EARTH_RADIUS_M)
    lon = lon0_deg + math.degrees(x_e / (EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))))
    return lat, lon


def global_to_local(lat_deg: float, lon_deg: float, lat0_deg: float, lon0_deg: float) -> tuple[float, float]:
    y_n = math.radians(lat_deg - lat0_deg) * EARTH_RADIUS_M
    x_e = math.radians(lon_deg - lon0_deg) * EARTH_RADIUS_M * math.cos(math.radians(lat0_deg))
    return x_e, y_n


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Rotation about z by yaw -> (x, y, z, w)."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def world_to_body(yaw: float, vx: float, vy: float) -> tuple[float, float]:
    c, s = math.cos(yaw), math.sin(yaw)
    return (c * vx + s * vy, -s * vx + c * vy)


def rotate_batch(yaw: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised body_to_world."""
    c, s = np.cos(yaw), np.sin(yaw)
    return c * vx - s * vy, s * vx + c * vy


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Intrinsic Z-Y-X (yaw, pitch, roll) Euler angles -> quaternion (x, y, z, w)."""
    cr, sr = math.cos(roll / 2.0), math.sin(roll / 2.0)
    cp, sp = math.cos(pitch / 2.0), math.sin(pitch / 2.0)
    cy, sy = math.cos(yaw / 2.0), math.sin(yaw / 2.0)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def euler_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix Rz(yaw) @ Ry(pitch) @ Rx(roll): body vectors -> world vectors."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def attitude_ned_frd_to_enu_flu(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """MAVLink ATTITUDE (FRD body in NED, yaw from north clockwise) -> (roll, pitch, yaw) of the
    FLU body in ENU (yaw from east counter-clockwise): roll' = roll, pitch' = -pitch,
    yaw' = pi/2 - yaw."""
    return (roll, -pitch, yaw_ned_to_enu(yaw))
