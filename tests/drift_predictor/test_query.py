"""Drift query API (drift_predictor.query): piecewise-linear positions and intercept times."""
import math

import numpy as np
import pytest

from drift_predictor.query import Intercept, PredictionQuery, TrackPrediction


def linear(track_id, p0, v, t0=0.0, horizon=120.0, step=1.0, cov_rate=0.0):
    t = t0 + np.arange(0.0, horizon + 1e-9, step)
    xy = np.asarray(p0, float) + np.outer(t - t0, v)
    cov = np.array([np.eye(2) * (0.01 + cov_rate * (ti - t0)) for ti in t])
    return TrackPrediction(track_id, t, xy, cov)


def brute_force_intercept(q, tid, boat, speed, t0, t_max, dt=0.02):
    """First t where the boat can be at the target (gap <= 0): a fine scan, then bisection."""
    def gap(t):
        return np.hypot(*(q.position(tid, t)[0] - boat)) - speed * (t - t0)

    ts = np.arange(t0, t_max, dt)
    gaps = np.array([gap(t) for t in ts])
    idx = np.nonzero(gaps <= 0.0)[0]
    if len(idx) == 0:
        return None
    if idx[0] == 0:
        return t0
    lo, hi = ts[idx[0] - 1], ts[idx[0]]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if gap(mid) <= 0.0 else (mid, hi)
    return hi


@pytest.mark.parametrize("target,boat,speed", [((3.0, 4.0), (0.0, 0.0), 0.5), ((1.0, 1.0), (1.0, 1.0), 0.8),
                                               ((-2.0, 7.5), (4.0, -1.0), 1.3)])
def test_static_target_is_distance_over_speed(target, boat, speed):
    q = PredictionQuery.static({7: target}, t0_s=10.0)
    ic = q.earliest_intercept(7, boat, speed, 12.0)
    d = math.dist(target, boat)
    assert isinstance(ic, Intercept) and ic.track_id == 7
    assert ic.t_s == pytest.approx(12.0 + d / speed, abs=1e-9)
    assert np.allclose(ic.xy, target)
    assert q.position(7, 1e6)[0] == pytest.approx(target)           # a static target stays for ever


def test_target_moving_away_faster_than_the_boat_has_no_intercept():
    q = PredictionQuery([linear(1, (5.0, 0.0), (0.6, 0.0))])
    assert q.earliest_intercept(1, (0.0, 0.0), 0.5, 0.0) is None


def test_target_moving_away_slower_is_caught_up():
    q = PredictionQuery([linear(1, (5.0, 0.0), (0.3, 0.0))])
    ic = q.earliest_intercept(1, (0.0, 0.0), 0.5, 0.0)
    assert ic.t_s == pytest.approx(5.0 / (0.5 - 0.3))                # 25 s
    assert ic.xy == pytest.approx([5.0 + 0.3 * 25.0, 0.0])


def test_approaching_target_head_on():
    q = PredictionQuery([linear(1, (10.0, 0.0), (-0.2, 0.0))])
    ic = q.earliest_intercept(1, (0.0, 0.0), 0.8, 0.0)
    assert ic.t_s == pytest.approx(10.0 / 1.0)
    assert ic.xy == pytest.approx([8.0, 0.0])


def test_crossing_target_matches_the_closed_form():
    # target at (0, 5) moving east at 0.3; boat at origin at 0.5: |(0.3 t, 5)| = 0.5 t -> t = 5 / 0.4
    q = PredictionQuery([linear(2, (0.0, 5.0), (0.3, 0.0))])
    ic = q.earliest_intercept(2, (0.0, 0.0), 0.5, 0.0)
    assert ic.t_s == pytest.approx(12.5)
    assert np.hypot(*ic.xy) == pytest.approx(0.5 * 12.5)


def test_multi_segment_path_uses_the_segment_of_the_meeting():
    # east for 10 s at 1 m/s, then north at 1 m/s; the boat (0.9 m/s) meets it on the second leg
    t = np.arange(0.0, 31.0)
    xy = np.where(t[:, None] <= 10.0, np.column_stack([t, 0 * t]), np.column_stack([10.0 + 0 * t, t - 10.0]))
    q = PredictionQuery([TrackPrediction(3, t, xy, np.zeros((len(t), 2, 2)))])
    boat = np.array([0.0, 12.0])
    ic = q.earliest_intercept(3, boat, 0.9, 0.0)
    # closed form on the second leg: |(10, t - 10) - (0, 12)| = 0.9 t
    a, b, c = 1.0 - 0.81, -44.0, 100.0 + 484.0
    t_exact = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert 10.0 < ic.t_s < 30.0
    assert ic.t_s == pytest.approx(t_exact, abs=1e-9)
    assert ic.xy == pytest.approx([10.0, t_exact - 10.0])


@pytest.mark.parametrize("seed", range(6))
def test_random_piecewise_paths_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.5, 3.0, 25))
    xy = np.cumsum(rng.normal(0.0, 0.6, (25, 2)), axis=0)
    q = PredictionQuery([TrackPrediction(4, t, xy, np.zeros((25, 2, 2)))])
    boat = rng.uniform(-5.0, 5.0, 2)
    speed = rng.uniform(0.3, 1.0)
    t0 = float(t[0] + rng.uniform(-2.0, 5.0))
    ic = q.earliest_intercept(4, boat, speed, t0)
    expected = brute_force_intercept(q, 4, boat, speed, t0, q.limit_s(4))
    if expected is None:
        assert ic is None
    else:
        assert ic is not None and ic.t_s == pytest.approx(expected, abs=1e-6)
        assert np.hypot(*(ic.xy - boat)) == pytest.approx(speed * (ic.t_s - t0), abs=1e-6)


def test_extrapolation_continues_the_last_velocity_up_to_the_limit():
    q = PredictionQuery([linear(5, (0.0, 0.0), (0.1, 0.0), horizon=60.0, cov_rate=0.001)])
    assert q.limit_s(5) == pytest.approx(120.0)                       # 2 x horizon by default
    xy, cov = q.position(5, 90.0)
    assert xy == pytest.approx([9.0, 0.0])
    assert cov == pytest.approx(np.eye(2) * (0.01 + 0.09))          # covariance growth continues too
    assert q.position(5, 500.0)[0] == pytest.approx([12.0, 0.0])     # clamped at the limit
    # intercept only possible in the extrapolated part; and none beyond the limit
    # closing at 0.01 m/s from 2 m: the meeting at 200 s is beyond the default limit (60 s) ...
    slow = [linear(6, (2.0, 0.0), (0.05, 0.0), horizon=30.0)]
    assert PredictionQuery(slow).earliest_intercept(6, (0.0, 0.0), 0.06, 0.0) is None
    # ... and found in the extrapolated part when the limit allows it
    ic = PredictionQuery(slow, extrapolation_factor=10.0).earliest_intercept(6, (0.0, 0.0), 0.06, 0.0)
    assert ic is not None and ic.t_s == pytest.approx(200.0)


def test_before_the_first_point_the_first_point_holds():
    q = PredictionQuery([linear(8, (1.0, 2.0), (0.5, 0.0), t0=100.0)])
    assert q.position(8, 50.0)[0] == pytest.approx([1.0, 2.0])
    ic = q.earliest_intercept(8, (1.0, 0.0), 1.0, 90.0)              # reachable while it still waits
    assert ic.t_s == pytest.approx(92.0) and ic.xy == pytest.approx([1.0, 2.0])


def test_interpolation_between_points():
    t = np.array([0.0, 10.0])
    q = PredictionQuery([TrackPrediction(9, t, [[0.0, 0.0], [10.0, 20.0]], [np.eye(2), 3.0 * np.eye(2)])])
    xy, cov = q.position(9, 2.5)
    assert xy == pytest.approx([2.5, 5.0]) and cov == pytest.approx(1.5 * np.eye(2))


def test_boat_already_at_the_target_meets_it_now():
    q = PredictionQuery([linear(1, (3.0, 3.0), (0.2, 0.1))])
    ic = q.earliest_intercept(1, (3.0, 3.0), 0.5, 0.0)
    assert ic.t_s == pytest.approx(0.0)


def test_zero_speed_only_meets_a_target_that_passes_by():
    q = PredictionQuery([linear(1, (-2.0, 0.0), (0.1, 0.0))])
    assert q.earliest_intercept(1, (0.0, 0.0), 0.0, 0.0).t_s == pytest.approx(20.0)
    assert q.earliest_intercept(1, (0.0, 1.0), 0.0, 0.0) is None


def test_bad_inputs():
    with pytest.raises(ValueError, match="t_s"):
        TrackPrediction(1, [0.0, 0.0], [[0, 0], [1, 1]], np.zeros((2, 2, 2)))
    with pytest.raises(ValueError, match="xy"):
        TrackPrediction(1, [0.0, 1.0], [[0, 0], [math.nan, 1]], np.zeros((2, 2, 2)))
    q = PredictionQuery([linear(1, (0.0, 0.0), (0.1, 0.0))])
    with pytest.raises(ValueError, match="speed_mps"):
        q.earliest_intercept(1, (0.0, 0.0), -1.0, 0.0)
    with pytest.raises(KeyError):
        q.position(99, 0.0)
    assert q.track_ids() == [1]
