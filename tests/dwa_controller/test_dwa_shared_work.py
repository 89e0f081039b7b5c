"""The DWA's shared work gives the same numbers, to the last bit, as the plain computation:
cell-table lookups vs asv_common.geometry.BilinearGrid, rollouts sharing their surge / heading
profiles vs one rollout per sample, row minima vs the full clearance arrays, batched line-of-sight
checks vs one check per line, the transposed row minimum and running sum vs numpy's own."""
from __future__ import annotations

import numpy as np
import pytest

from asv_common.geometry import BilinearGrid
from dwa_controller.costmap import DistanceField, GridCurrent, build_distance_field
from dwa_controller.critics import CriticContext, ObstacleSet, row_min
from dwa_controller.dwa import BoatState, DwaSettings, _positions, rollout, sample_window, dynamic_window


def _plain_lookup(field: DistanceField, xy: np.ndarray) -> np.ndarray:
    """DistanceField.lookup through BilinearGrid.at (clamped), minus the distance to the grid."""
    g = BilinearGrid((field.origin_x, field.origin_y), field.resolution_m, field.values)
    fx = (xy[..., 0] - field.origin_x) * (1.0 / field.resolution_m)
    fy = (xy[..., 1] - field.origin_y) * (1.0 / field.resolution_m)
    d = g.at(fx, fy)[0]
    ox = np.maximum(0.0, np.maximum(-fx, fx - g.upper[0]))
    oy = np.maximum(0.0, np.maximum(-fy, fy - g.upper[1]))
    return d - np.sqrt(ox * ox + oy * oy) * field.resolution_m


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("shape", [(7, 9), (1, 6), (5, 1), (40, 33)])
def test_grid_lookups_equal_bilinear_grid_bitwise(seed, shape):
    rng = np.random.default_rng(seed)
    h, w = shape
    field = DistanceField(-1.3, 2.1, 0.25, rng.normal(0.0, 1.0, (h, w)))
    inside = np.stack([rng.uniform(-1.3, -1.3 + 0.25 * (w - 1), (50, 3)),
                       rng.uniform(2.1, 2.1 + 0.25 * (h - 1), (50, 3))], axis=-1)
    anywhere = rng.uniform(-4.0, 14.0, (60, 2))
    nodes = np.stack([-1.3 + 0.25 * np.arange(w), np.full(w, 2.1 + 0.25 * (h - 1))], axis=-1)   # the edge
    for xy in (inside, anywhere, nodes, anywhere[0]):
        assert np.array_equal(field.lookup(xy), _plain_lookup(field, xy))
    u, v = rng.normal(0.0, 0.2, (h, w)), rng.normal(0.0, 0.2, (h, w))
    cur = GridCurrent(0.5, -0.5, 0.5, u, v)
    plain = BilinearGrid((0.5, -0.5), 0.5, np.stack([u, v], axis=-1), offset=0.5)
    for xy in (inside, anywhere, anywhere[0]):
        assert np.array_equal(cur(xy), plain(xy))
        cx, cy = cur.components(xy[..., 0], xy[..., 1])
        assert np.array_equal(np.stack([cx, cy], axis=-1), plain(xy))


def _currents(kind: str):
    if kind == "none":
        return None
    if kind == "constant":
        return (0.07, -0.12)
    rng = np.random.default_rng(3)
    return GridCurrent(-2.0, -2.0, 0.5, rng.normal(0.0, 0.2, (12, 12)), rng.normal(0.0, 0.2, (12, 12)))


@pytest.mark.parametrize("response", ["ramp", "instant"])
@pytest.mark.parametrize("hold", ["none", "dual"])
@pytest.mark.parametrize("current", ["none", "constant", "grid"])
@pytest.mark.parametrize("mode", ["along_rollout", "at_boat"])
def test_rollout_equals_one_rollout_per_sample(response, hold, current, mode):
    s = DwaSettings(velocity_response=response, current_mode=mode, v_samples=4, w_samples=5)
    state = BoatState(0.3, -0.4, 0.7, v=0.45, w=-0.3)
    v, w = sample_window(s, dynamic_window(s, state.v, state.w))
    holds = None
    if hold == "dual":
        v, w = np.concatenate([v, v]), np.concatenate([w, w])
        holds = np.concatenate([np.full(v.size // 2, s.yaw_rate_hold_s), np.full(v.size // 2, np.inf)])
    cur = _currents(current)
    ro = rollout(s, state, v, w, cur, holds)
    for i in range(v.size):
        one = rollout(s, state, v[i:i + 1], w[i:i + 1], cur, None if holds is None else holds[i:i + 1])
        for name in ("xy", "yaw", "surge", "ground_vel"):
            assert np.array_equal(getattr(ro, name)[i], getattr(one, name)[0]), (i, name)


def _context(seed: int, obstacles: ObstacleSet) -> CriticContext:
    rng = np.random.default_rng(seed)
    s = DwaSettings(v_samples=5, w_samples=7)
    state = BoatState(0.0, 0.0, float(rng.uniform(-3, 3)), v=0.5, w=0.1)
    v, w = sample_window(s, dynamic_window(s, state.v, state.w))
    ro = rollout(s, state, v, w, (0.05, 0.02))
    return CriticContext(ro, goal_xy=(3.0, 0.0), hull_radius_m=0.25, max_speed_mps=0.8,
                         max_yaw_rate_radps=1.0, obstacles=obstacles)


@pytest.mark.parametrize("seed", range(6))
def test_row_minima_equal_the_full_clearance_arrays(seed):
    rng = np.random.default_rng(seed)
    m = 3
    ob = ObstacleSet(rng.uniform(-3.0, 3.0, (m, 2)), rng.uniform(-0.4, 0.4, (m, 2)), rng.uniform(0.1, 0.5, m),
                     age_s=float(rng.uniform(0.0, 0.5)))
    # and one keeping pace with the boat: every look-ahead distance nearly the same (ties)
    follower = ObstacleSet(np.array([[1.5, 0.2]]), np.array([[0.5, 0.0]]), np.array([0.3]))
    for obs in (ob, follower):
        ctx = _context(seed, obs)
        for back in (False, True):
            assert np.array_equal(ctx.min_obstacle_clearance(back), ctx.obstacle_clearance(back)[0].min(axis=1))
        for lookahead in (0.0, 1.0, 3.0):
            assert np.array_equal(ctx.min_obstacle_clearance_ahead(lookahead),
                                  ctx.obstacle_clearance_ahead(lookahead).min(axis=1))
    empty = _context(seed, ObstacleSet.empty())
    assert empty.min_obstacle_clearance() is None and empty.min_obstacle_clearance_ahead(3.0) is None


@pytest.mark.parametrize("seed", range(5))
def test_first_free_line_of_sight_equals_one_check_per_line(seed):
    rng = np.random.default_rng(seed)
    field = build_distance_field([(-5, -5), (10, -5), (10, 10), (-5, 10)],
                                 [[(2.0, 1.0), (4.0, 1.0), (4.0, 3.0), (2.0, 3.0)],
                                  [(6.0, 5.0), (8.0, 5.5), (7.0, 7.0)]], resolution_m=0.1)
    see = field.line_of_sight(0.5)
    for _ in range(20):
        a = rng.uniform(-5.5, 10.5, 2)
        bs = a + rng.uniform(-6.0, 6.0, (int(rng.integers(1, 12)), 2))
        here = float(field.lookup(a.reshape(1, 2))[0])
        one_each = [field.segment_clearance(a, b) >= min(0.5, here - 1e-3) for b in bs]
        assert [see(a, b) for b in bs] == one_each
        assert see.first_free(a, bs) == (one_each.index(True) if any(one_each) else -1)


@pytest.mark.parametrize("shape", [(462, 30), (1, 1), (5, 1), (0, 30), (7, 60)])
def test_row_min_and_positions_equal_numpy_bitwise(shape):
    rng = np.random.default_rng(shape[0])
    a = rng.normal(0.0, 1.0, shape)
    assert np.array_equal(row_min(a), a.min(axis=1))
    assert np.array_equal(row_min(a[:, ::-1]), a.min(axis=1))           # any layout
    for mid in (False, True):
        plain = np.cumsum(a * 0.1, axis=1)
        if mid:
            plain -= 0.05 * a
        assert np.array_equal(_positions(a, 0.1, 2.5, midpoints=mid), plain + 2.5)
