"""The TF tree (REP-105) as plain data: which frames, which transforms (pure Python).

    map ──(/tf)──> odom ──(/tf)──> base_link            the boat
    map ──(/tf)──> uav_base_link ──(/tf_static)──> uav_camera   the UAV and its nadir camera

- ``map``: the scenario's ENU frame (every planner, tracker and map message).
- ``odom``: the boat's odometry frame. The bridge aligns the autopilot's EKF origin with the map
  origin, so ``map -> odom`` is the identity; it is still sent on ``/tf`` (where a localisation
  node would send its correction) so that tools find the whole chain there.
- ``base_link``: the boat (FLU), from ``/asv/odom``.
- ``uav_base_link``: the UAV (FLU), from ``/uav/pose``; ``uav_camera`` is its downward-looking
  camera (optical convention: z along the view, x right, y down in the image), fixed: ``/tf_static``.

:func:`boat_transforms`, :func:`uav_transforms` and :data:`STATIC_TRANSFORMS` give the transforms
for a pose; ``asv_bringup.tf_node`` turns them into tf2_msgs/TFMessage.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MAP, ODOM, BASE_LINK = "map", "odom", "base_link"
UAV_BASE_LINK, UAV_CAMERA = "uav_base_link", "uav_camera"


@dataclass(frozen=True)
class Transform:
    """``child`` in ``parent`` at ``stamp_s``: translation [m] and rotation (x, y, z, w)."""
    parent: str
    child: str
    stamp_s: float
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if not self.parent or not self.child or self.parent == self.child:
            raise ValueError(f"a transform needs two different frames, got {self.parent!r} -> {self.child!r}")
        values = (self.stamp_s, *self.translation, *self.rotation)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{self.parent} -> {self.child}: non-finite value in {values}")
        norm = math.sqrt(sum(q * q for q in self.rotation))
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"{self.parent} -> {self.child}: rotation is not a unit quaternion (|q| = {norm})")


def _unit(q: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    n = math.sqrt(sum(v * v for v in q))
    if not math.isfinite(n) or n < 1e-9:
        raise ValueError(f"degenerate quaternion {q}")
    return tuple(v / n for v in q)


def boat_transforms(stamp_s: float, position: tuple[float, float, float],
                    orientation: tuple[float, float, float, float]) -> list[Transform]:
    """``map -> odom`` (identity) and ``odom -> base_link`` for the boat's odometry pose
    (position in map/odom [m], orientation x, y, z, w). ValueError on non-finite input."""
    return [Transform(MAP, ODOM, stamp_s),
            Transform(ODOM, BASE_LINK, stamp_s, tuple(map(float, position)), _unit(tuple(map(float, orientation))))]


def uav_transforms(stamp_s: float, position: tuple[float, float, float],
                   orientation: tuple[float, float, float, float]) -> list[Transform]:
    """``map -> uav_base_link`` for the UAV's pose. ValueError on non-finite input."""
    return [Transform(MAP, UAV_BASE_LINK, stamp_s, tuple(map(float, position)), _unit(tuple(map(float, orientation))))]


_H = math.sqrt(0.5)
# the camera looks straight down: camera x = -body y (right), y = -body x, z = -body z (a half
# turn about (1, -1, 0)/sqrt 2)
STATIC_TRANSFORMS = (Transform(UAV_BASE_LINK, UAV_CAMERA, 0.0, rotation=(_H, -_H, 0.0, 0.0)),)
