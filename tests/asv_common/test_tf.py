"""asv_common.tf: the REP-105 tree as data (map -> odom -> base_link, map -> uav_base_link ->
uav_camera), checked against scipy's rotations."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from asv_common import tf


def _matrix(t: tf.Transform) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(t.rotation).as_matrix()      # scipy: (x, y, z, w)
    m[:3, 3] = t.translation
    return m


@pytest.mark.parametrize("seed", range(5))
def test_boat_chain_composes_to_the_odometry_pose(seed):
    rng = np.random.default_rng(seed)
    pos = tuple(rng.uniform(-20, 20, 3))
    quat = tuple(Rotation.from_euler("z", rng.uniform(-math.pi, math.pi)).as_quat())
    map_odom, odom_base = tf.boat_transforms(12.5, pos, quat)
    assert (map_odom.parent, map_odom.child, odom_base.parent, odom_base.child) == ("map", "odom", "odom", "base_link")
    assert map_odom.stamp_s == odom_base.stamp_s == 12.5
    np.testing.assert_allclose(_matrix(map_odom), np.eye(4))         # the EKF origin is the map origin
    composed = _matrix(map_odom) @ _matrix(odom_base)
    np.testing.assert_allclose(composed[:3, 3], pos)
    np.testing.assert_allclose(composed[:3, :3], Rotation.from_quat(quat).as_matrix(), atol=1e-12)


def test_uav_pose_and_a_non_unit_quaternion_normalised():
    (t,) = tf.uav_transforms(3.0, (1.0, 2.0, 30.0), (0.0, 0.0, 2.0, 0.0))
    assert (t.parent, t.child) == ("map", "uav_base_link")
    assert t.translation == (1.0, 2.0, 30.0) and t.rotation == (0.0, 0.0, 1.0, 0.0)


def test_the_camera_looks_straight_down_with_image_right_to_starboard():
    (cam,) = tf.STATIC_TRANSFORMS
    assert (cam.parent, cam.child) == ("uav_base_link", "uav_camera")
    r = Rotation.from_quat(cam.rotation).as_matrix()              # columns: camera axes in the body frame
    np.testing.assert_allclose(r[:, 2], [0, 0, -1], atol=1e-12)    # optical z (view) points down
    np.testing.assert_allclose(r[:, 0], [0, -1, 0], atol=1e-12)    # image x to the right (body -y, FLU)
    assert np.linalg.det(r) == pytest.approx(1.0)


@pytest.mark.parametrize("pos, quat", [
    ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, math.inf, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0)),
])
def test_bad_poses_are_refused(pos, quat):
    with pytest.raises(ValueError):
        tf.boat_transforms(1.0, pos, quat)
    with pytest.raises(ValueError):
        tf.uav_transforms(1.0, pos, quat)


def test_a_transform_needs_two_frames_and_a_finite_stamp():
    with pytest.raises(ValueError):
        tf.Transform("map", "map", 0.0)
    with pytest.raises(ValueError):
        tf.Transform("map", "odom", math.nan)
    with pytest.raises(ValueError):
        tf.Transform("map", "odom", 0.0, rotation=(0.0, 0.0, 0.5, 0.5))
