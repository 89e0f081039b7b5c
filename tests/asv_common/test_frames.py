"""Frame conventions of asv_common.frames: ENU/NED, FLU/FRD, yaw, flat-earth geodesy, quaternions."""
import math

import numpy as np
import pytest

from asv_common import frames as F

RNG_SEED = 20240601


@pytest.mark.parametrize("enu, ned", [
    ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),     # east
    ((0.0, 1.0, 0.0), (1.0, 0.0, 0.0)),     # north
    ((0.0, 0.0, 1.0), (0.0, 0.0, -1.0)),    # up
    ((3.0, -2.0, 0.5), (-2.0, 3.0, -0.5)),
])
def test_enu_ned_known_vectors(enu, ned):
    assert F.enu_to_ned(*enu) == pytest.approx(ned)
    assert F.ned_to_enu(*ned) == pytest.approx(enu)


def test_enu_ned_round_trip_random():
    rng = np.random.default_rng(RNG_SEED)
    for v in rng.uniform(-100, 100, size=(50, 3)):
        assert F.ned_to_enu(*F.enu_to_ned(*v)) == pytest.approx(tuple(v))
        assert F.enu_to_ned(*F.ned_to_enu(*v)) == pytest.approx(tuple(v))


@pytest.mark.parametrize("yaw_enu, yaw_ned", [
    (0.0, math.pi / 2),            # facing east
    (math.pi / 2, 0.0),            # facing north
    (-math.pi / 2, -math.pi),      # facing south (wrapped to [-pi, pi))
    (math.pi / 4, math.pi / 4),    # north-east
    (3 * math.pi / 4, -math.pi / 4),   # north-west
])
def test_yaw_enu_ned_known(yaw_enu, yaw_ned):
    assert F.yaw_enu_to_ned(yaw_enu) == pytest.approx(yaw_ned)
    assert math.isclose(F.wrap_pi(F.yaw_ned_to_enu(yaw_ned) - yaw_enu), 0.0, abs_tol=1e-12)


def test_yaw_round_trip_and_wrap_range():
    rng = np.random.default_rng(RNG_SEED + 1)
    for a in rng.uniform(-10, 10, size=100):
        w = F.wrap_pi(a)
        assert -math.pi <= w < math.pi
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9) and math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
        back = F.yaw_ned_to_enu(F.yaw_enu_to_ned(a))
        assert math.isclose(F.wrap_pi(back - a), 0.0, abs_tol=1e-9)


@pytest.mark.parametrize("flu, frd", [
    ((1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),     # forward stays forward
    ((0.0, 1.0, 0.0), (0.0, -1.0, 0.0)),    # left -> -right
    ((0.0, 0.0, 0.7), (0.0, 0.0, -0.7)),    # CCW yaw rate (z up) -> negative clockwise rate (z down)
])
def test_flu_frd_known_and_involution(flu, frd):
    assert F.flu_to_frd(*flu) == pytest.approx(frd)
    assert F.frd_to_flu(*F.flu_to_frd(*flu)) == pytest.approx(flu)


@pytest.mark.parametrize("lat0", [0.0, 29.7495, -60.0])
def test_local_global_round_trip_and_scale(lat0):
    lon0 = 107.2625
    rng = np.random.default_rng(RNG_SEED + 2)
    for x, y in rng.uniform(-500, 500, size=(20, 2)):
        lat, lon = F.local_to_global(x, y, lat0, lon0)
        assert F.global_to_local(lat, lon, lat0, lon0) == pytest.approx((x, y), abs=1e-6)
    # 1 km north is 1000 / R rad of latitude; 1 km east shrinks with cos(lat0)
    lat, lon = F.local_to_global(0.0, 1000.0, lat0, lon0)
    assert lat - lat0 == pytest.approx(math.degrees(1000.0 / F.EARTH_RADIUS_M)) and lon == lon0
    lat, lon = F.local_to_global(1000.0, 0.0, lat0, lon0)
    assert lon - lon0 == pytest.approx(math.degrees(1000.0 / (F.EARTH_RADIUS_M * math.cos(math.radians(lat0)))))


def test_quaternion_yaw_round_trip():
    for yaw in np.linspace(-math.pi, math.pi, 13, endpoint=False):
        q = F.yaw_to_quaternion(yaw)
        assert sum(c * c for c in q) == pytest.approx(1.0)
        assert math.isclose(F.wrap_pi(F.quaternion_to_yaw(*q) - yaw), 0.0, abs_tol=1e-12)


def test_body_world_rotation():
    # heading north (ENU yaw pi/2): forward is north, left is west
    assert F.body_to_world(math.pi / 2, 1.0, 0.0) == pytest.approx((0.0, 1.0))
    assert F.body_to_world(math.pi / 2, 0.0, 1.0) == pytest.approx((-1.0, 0.0))
    rng = np.random.default_rng(RNG_SEED + 3)
    yaw = rng.uniform(-math.pi, math.pi, 30)
    vx, vy = rng.normal(size=30), rng.normal(size=30)
    bx, by = F.rotate_batch(yaw, vx, vy)
    for k in range(30):
        assert (bx[k], by[k]) == pytest.approx(F.body_to_world(yaw[k], vx[k], vy[k]))
        assert F.world_to_body(yaw[k], bx[k], by[k]) == pytest.approx((vx[k], vy[k]))
