"""asv_common.geometry: angle wrapping, distance to a polyline, bilinear grids (against direct
computation)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from asv_common.geometry import BilinearGrid, point_polyline_distance, wrap_angle


@pytest.mark.parametrize("a, expected", [(0.0, 0.0), (math.pi, -math.pi), (-math.pi, -math.pi), (3 * math.pi, -math.pi),
                                         (2 * math.pi + 0.5, 0.5), (-2 * math.pi - 0.5, -0.5), (7.0, 7.0 - 2 * math.pi)])
def test_wrap_angle_scalar(a, expected):
    assert wrap_angle(a) == pytest.approx(expected, abs=1e-12)
    assert isinstance(wrap_angle(a), float)


def test_wrap_angle_array_matches_scalar():
    a = np.random.default_rng(1).uniform(-50, 50, size=(7, 3))
    w = wrap_angle(a)
    assert w.shape == a.shape and np.all(w >= -math.pi) and np.all(w < math.pi)
    assert np.allclose(np.cos(w), np.cos(a)) and np.allclose(np.sin(w), np.sin(a))
    assert np.allclose(w, [[wrap_angle(float(x)) for x in row] for row in a])


def _brute_distance(p, poly):
    best = math.inf
    for a, b in zip(poly[:-1], poly[1:]):
        for t in np.linspace(0.0, 1.0, 20001):
            best = min(best, math.dist(p, a + t * (b - a)))
    return best


@pytest.mark.parametrize("seed", range(4))
def test_point_polyline_distance_against_dense_sampling(seed):
    rng = np.random.default_rng(seed)
    poly = rng.uniform(-5, 5, size=(rng.integers(2, 6), 2))
    pts = rng.uniform(-7, 7, size=(9, 2))
    d = point_polyline_distance(pts, poly)
    assert d.shape == (9,)
    for p, dp in zip(pts, d):
        assert dp == pytest.approx(_brute_distance(p, poly), abs=1e-3)
        assert dp <= _brute_distance(p, poly) + 1e-12           # exact: never more than a sample


def test_point_polyline_distance_degenerate_polylines():
    p = np.array([3.0, 4.0])
    assert float(point_polyline_distance(p, np.array([[0.0, 0.0]]))) == pytest.approx(5.0)
    assert float(point_polyline_distance(p, np.zeros((0, 2)))) == math.inf
    repeated = np.array([[0.0, 0.0], [0.0, 0.0], [6.0, 0.0]])   # a zero-length segment
    assert float(point_polyline_distance(p, repeated)) == pytest.approx(4.0)
    grid = np.zeros((4, 5, 2))
    assert point_polyline_distance(grid, repeated).shape == (4, 5)


@pytest.mark.parametrize("offset", [0.0, 0.5])
def test_bilinear_grid_reproduces_an_affine_field_and_clamps(offset):
    res, origin = 0.25, (-1.0, 2.0)
    h, w = 6, 9
    nodes = np.stack(np.meshgrid(origin[0] + (np.arange(w) + offset) * res,
                                 origin[1] + (np.arange(h) + offset) * res), axis=-1)     # (h, w, 2)
    f = lambda xy: np.stack([1.0 + 2.0 * xy[..., 0] - 3.0 * xy[..., 1], 0.5 * xy[..., 1]], axis=-1)
    g = BilinearGrid(origin, res, f(nodes), offset=offset)
    rng = np.random.default_rng(3)
    lo, hi = nodes[0, 0], nodes[-1, -1]
    inside = rng.uniform(lo, hi, size=(50, 2))
    assert np.allclose(g(inside), f(inside), atol=1e-12)                 # bilinear is exact on affine
    assert g(inside.reshape(5, 10, 2)).shape == (5, 10, 2)
    far = np.array([[lo[0] - 3.0, lo[1] - 3.0], [hi[0] + 3.0, hi[1] + 1.0]])
    assert np.allclose(g(far), f(np.array([lo, hi])), atol=1e-12)        # clamped to the edge nodes
    single = BilinearGrid(origin, res, np.full((1, 1), 7.0))             # one node: repeated
    assert np.allclose(single(inside), 7.0) and single(inside).shape == (50,)


def test_bilinear_grid_refuses_bad_input():
    with pytest.raises(ValueError, match="resolution_m"):
        BilinearGrid((0.0, 0.0), 0.0, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="values"):
        BilinearGrid((0.0, 0.0), 1.0, np.zeros((0, 3)))


@pytest.mark.parametrize("channels", [None, 1, 2])
def test_bilinear_grid_one_point_equals_the_array_path_bitwise(channels):
    """A single point (the lookup at the boat) takes a Python-float path: the same bits."""
    rng = np.random.default_rng(3)
    shape = (6, 9) if channels is None else (6, 9, channels)
    g = BilinearGrid((-1.0, 0.5), 0.3, rng.normal(0.0, 1.0, shape), offset=0.5)
    pts = np.concatenate([rng.uniform(-2.0, 4.0, (200, 2)),                     # inside and beyond
                          np.array([[-0.85, 0.65], [-0.85 + 8 * 0.3, 0.65 + 5 * 0.3]])])   # first / last node
    for p in pts:
        pair = g(np.stack([p, p]))                  # two points: the array path
        assert np.array_equal(g(p[None, :])[0], pair[0])
    fx, fy = g.node_coordinates(pts).T
    both = g.at(np.stack([fx, fx], axis=1), np.stack([fy, fy], axis=1))
    for k in range(len(pts)):
        assert np.array_equal(g.at(fx[k:k + 1], fy[k:k + 1])[..., 0], both[..., k, 0])
