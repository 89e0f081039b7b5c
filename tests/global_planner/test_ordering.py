"""Cleaning order with the real drift_predictor PredictionQuery: the DP is optimal (brute force
over permutations with the same timing), skipped targets say why, leg times respect obstacles,
and the visibility graph finds the true optimum around a convex obstacle."""
from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import MultiPoint, Point, box

from drift_predictor.query import PredictionQuery, TrackPrediction
from global_planner.collision import CollisionSettings, CollisionWorld
from global_planner.ordering import (OrderSettings, RouteTimer, _exact, _exact_scored, _heuristic, brute_force_order,
                                     order_targets)
from global_planner.visibility import VisibilityGraph

SPEED = 0.8


def drifting(targets: dict[int, tuple], vel, t0=0.0, horizon=200.0) -> PredictionQuery:
    t = t0 + np.linspace(0.0, horizon, 41)
    preds = []
    for tid, xy in targets.items():
        v = np.asarray(vel[tid] if isinstance(vel, dict) else vel, dtype=float)
        preds.append(TrackPrediction(tid, t, np.asarray(xy) + np.outer(t - t0, v), np.tile(np.eye(2) * 0.01, (len(t), 1, 1))))
    return PredictionQuery(preds)


@pytest.fixture(scope="module")
def open_world():
    return CollisionWorld(box(0, 0, 30, 30), [box(14, 10, 16, 20)], CollisionSettings(0.25, 0.5))


@pytest.mark.parametrize("seed", range(8))
def test_dp_matches_brute_force(seed, open_world):
    rng = np.random.default_rng(seed)
    n = 3 + seed % 3                                       # 3..5 targets
    targets = {i + 1: tuple(rng.uniform(3, 27, 2)) for i in range(n)}
    vel = {i + 1: tuple(rng.normal(0, 0.06, 2)) for i in range(n)}
    q = drifting(targets, vel, horizon=120.0)
    vis = VisibilityGraph(open_world)
    timer = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=vis)
    order = _exact(timer)
    best = brute_force_order(timer)
    best_t = best.final_time_s
    assert len(order) == len(best.order)
    assert timer.route(order).final_time_s == pytest.approx(best_t, abs=1e-9)
    # the heuristic is never better than the optimum, and finds it on these small cases or comes close
    h = _heuristic(timer, passes=4)
    assert timer.route(h).final_time_s >= best_t - 1e-9
    assert timer.route(h).final_time_s <= 1.1 * best_t


def test_order_result_is_timed_and_uses_the_exact_method(open_world):
    q = drifting({1: (5.0, 25.0), 2: (25.0, 5.0), 3: (10.0, 10.0)}, (0.0, 0.05))
    res = order_targets(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=VisibilityGraph(open_world))
    assert res.method == "exact" and len(res.visits) == 3 and not res.skipped
    t_prev, xy_prev = 0.0, np.array([2.0, 2.0])
    for v in res.visits:
        # each intercept is where the floater is at that time, and no faster than the boat
        assert np.allclose(v.xy, q.position(v.track_id, v.t_s)[0], atol=1e-6)
        assert v.t_s - t_prev >= np.hypot(*(v.xy - xy_prev)) / SPEED - 1e-6
        t_prev, xy_prev = v.t_s, v.xy
    assert res.final_time_s >= t_prev + np.hypot(*(np.array([28.0, 28.0]) - xy_prev)) / SPEED - 1e-6


def test_heuristic_above_exact_limit(open_world):
    rng = np.random.default_rng(5)
    targets = {i: tuple(rng.uniform(3, 27, 2)) for i in range(1, 11)}
    q = drifting(targets, (0.02, 0.0))
    res = order_targets(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=VisibilityGraph(open_world),
                        settings=OrderSettings(exact_max_targets=8))
    assert res.method == "heuristic" and len(res.visits) == 10
    assert sorted(v.track_id for v in res.visits) == list(range(1, 11))


def test_skipped_targets_have_reasons(open_world):
    q = drifting({1: (5.0, 5.0),            # fine
                  2: (20.0, 20.0),          # runs away faster than the boat
                  3: (15.0, 15.0),          # sits inside the reef
                  4: (29.9, 15.0)},         # too close to the area boundary (static)
                 {1: (0, 0), 2: (1.5, 1.5), 3: (0, 0), 4: (0, 0)}, horizon=60.0)
    res = order_targets(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=VisibilityGraph(open_world))
    assert [v.track_id for v in res.visits] == [1]
    why = {s.track_id: s.reason for s in res.skipped}
    assert set(why) == {2, 3, 4}
    assert "no intercept" in why[2]
    assert "inside obstacle 'reef_0'" in why[3]
    assert "area boundary" in why[4]


def _leaving_and_still():
    """Track 1 drifts north at 0.15 m/s towards the top edge (free water ends at y = 29.25, at
    t = 18.3 s); track 2 lies still 4 m west of the boat; the final target is east, past track 1."""
    t = np.linspace(0.0, 200.0, 401)
    cov = np.tile(np.eye(2) * 0.01, (len(t), 1, 1))
    return PredictionQuery([TrackPrediction(1, t, np.array([12.0, 26.5]) + np.outer(t, (0.0, 0.15)), cov),
                            TrackPrediction(2, t, np.tile([6.0, 24.0], (len(t), 1)), cov)])


@pytest.mark.parametrize("spare_s, first", [(0.0, 2), (5.0, 1)])
def test_a_floater_about_to_leave_is_caught_first_when_time_to_spare_is_asked(open_world, spare_s, first):
    # ground truth: the quickest order takes the still floater first and meets the leaving one at
    # t = 14.5 s, 28.68 m north, 3.8 s before it is out of reach; asking for 5 s to spare
    # puts the leaving floater first (caught at t = 4.7 s, 9 s early) at the price of a later finish
    q = _leaving_and_still()
    vis = VisibilityGraph(open_world)
    res = order_targets(q, (10.0, 24.0), 0.0, SPEED, (25.0, 28.0), world=open_world, vis=vis,
                        settings=OrderSettings(spare_time_s=spare_s))
    assert [v.track_id for v in res.visits][0] == first and len(res.visits) == 2 and not res.skipped
    leaving = next(v for v in res.visits if v.track_id == 1)
    # the floater is still in the free water spare_s after the planned meeting
    assert open_world.point_free(q.position(1, leaving.t_s + spare_s)[0])
    # the DP is still exact with the check (it is a per-intercept feasibility test)
    timer = RouteTimer(q, (10.0, 24.0), 0.0, SPEED, (25.0, 28.0), world=open_world, vis=vis, spare_time_s=spare_s)
    assert timer.route(_exact(timer)).final_time_s == pytest.approx(brute_force_order(timer).final_time_s, abs=1e-9)


def test_a_floater_with_no_time_to_spare_in_any_order_is_skipped_with_the_reason(open_world):
    q = _leaving_and_still()
    vis = VisibilityGraph(open_world)
    # starting far off, the boat meets track 1 only in its last seconds of reach
    res = order_targets(q, (12.0, 16.0), 0.0, SPEED, (25.0, 28.0), world=open_world, vis=vis,
                        settings=OrderSettings(spare_time_s=5.0), track_ids=[1])
    assert not res.visits and "no time to spare" in res.skipped[0].reason
    assert order_targets(q, (12.0, 16.0), 0.0, SPEED, (25.0, 28.0), world=open_world, vis=vis,
                         settings=OrderSettings(spare_time_s=0.0), track_ids=[1]).visits


@pytest.mark.parametrize("name", ["spare_time_s", "spare_time_min_s", "keep_radius_m", "narrow_margin_m"])
@pytest.mark.parametrize("bad", [-1.0, math.nan, math.inf])
def test_order_settings_reject_a_bad_spare_time_or_keep_radius(name, bad):
    with pytest.raises(ValueError, match=name):
        OrderSettings(**{name: bad})


@pytest.mark.parametrize("near, radius, expect_t", [
    ((5.0, 6.0), 1.0, 40.0),        # on the floater's track: when it gets there (the boat waits)
    ((5.6, 6.0), 1.0, 40.0),        # 0.6 m off it: its closest approach
    ((5.6, 6.0), 0.5, None),        # ... but not within 0.5 m
    ((5.0, 1.0), 1.0, None),        # behind the floater: it never comes back
    ((5.0, 25.0), 1.0, None),       # beyond the prediction's reach (limit) and the wait
])
def test_near_intercept_keeps_the_meeting_place_where_the_floater_still_passes(open_world, near, radius, expect_t):
    q = drifting({1: (5.0, 2.0)}, (0.0, 0.1), horizon=100.0)
    timer = RouteTimer(q, (3.0, 5.0), 0.0, SPEED, (25.0, 28.0), world=open_world, track_ids=[1], max_wait_s=120.0)
    ic = timer.near_intercept(1, (3.0, 5.0), 0.0, near, radius)
    if expect_t is None:
        assert ic is None
    else:
        assert ic is not None and ic.t_s == pytest.approx(expect_t, abs=0.5)
        assert np.hypot(*(ic.xy - np.asarray(near))) <= radius
        assert np.allclose(ic.xy, q.position(1, ic.t_s)[0])
        # the boat can be there by then
        assert np.hypot(*(ic.xy - (3.0, 5.0))) <= SPEED * ic.t_s


def test_capture_radius_lets_a_target_near_a_reef_count(open_world):
    q = PredictionQuery.static({1: (16.6, 15.0)}, 0.0)      # 0.6 m from the reef: inside the clearance
    vis = VisibilityGraph(open_world)
    assert order_targets(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=vis).skipped
    res = order_targets(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=vis, reach_tolerance_m=0.35)
    assert [v.track_id for v in res.visits] == [1] and not res.skipped


def test_leg_times_follow_the_detour_around_obstacles(open_world):
    vis = VisibilityGraph(open_world)
    q = PredictionQuery.static({1: (20.0, 15.0)}, 0.0)       # behind the wall seen from (10, 15)
    res = order_targets(q, (10.0, 15.0), 0.0, SPEED, (20.0, 16.0), world=open_world, vis=vis)
    detour = vis.shortest_path((10.0, 15.0), (20.0, 15.0)).length_m
    assert detour > 10.0 + 1.0
    assert res.visits[0].t_s == pytest.approx(detour / SPEED, rel=1e-6)


def test_visibility_graph_is_the_optimum_around_a_convex_obstacle(open_world):
    """Ground truth: around one convex obstacle the shortest path is the shorter side of the convex
    hull of the (buffered) obstacle, the start and the goal."""
    vis = VisibilityGraph(open_world)
    a, b = (10.0, 13.0), (20.0, 16.0)
    sp = vis.shortest_path(a, b)
    length, path = sp.length_m, sp.path
    assert open_world.path_is_free(path).ok
    hull = MultiPoint([*open_world.buffered[0].exterior.coords, a, b]).convex_hull.exterior
    sa, sb = hull.project(Point(a)), hull.project(Point(b))
    one = abs(sb - sa)
    truth = min(one, hull.length - one)
    assert length == pytest.approx(truth, rel=2e-4)
    # no obstacle between: the straight line
    assert vis.shortest_path((2.0, 2.0), (8.0, 9.0)).length_m == pytest.approx(math.hypot(6.0, 7.0))
    # a point inside the reef: unreachable
    assert vis.shortest_path((2.0, 2.0), (15.0, 15.0)).length_m == math.inf


def test_current_target_stays_first_unless_switching_clearly_pays(open_world):
    # two static targets about as far from the boat, the final target beyond them: the DP prefers
    # one order; asked to keep the other target first, it does while that costs < switch_gain_s
    q = PredictionQuery.static({1: (8.0, 3.0), 2: (3.0, 8.0)}, 0.0)
    vis = VisibilityGraph(open_world)
    kw = dict(world=open_world, vis=vis)
    free = order_targets(q, (2.0, 2.0), 0.0, SPEED, (12.0, 4.0), **kw)
    first, other = free.visits[0].track_id, free.visits[1].track_id
    kept = order_targets(q, (2.0, 2.0), 0.0, SPEED, (12.0, 4.0), prefer_first=other,
                         settings=OrderSettings(switch_gain_s=60.0), **kw)
    assert [v.track_id for v in kept.visits] == [other, first] and "kept" in kept.method
    assert kept.final_time_s > free.final_time_s           # it does cost something
    switched = order_targets(q, (2.0, 2.0), 0.0, SPEED, (12.0, 4.0), prefer_first=other,
                             settings=OrderSettings(switch_gain_s=0.5), **kw)
    assert [v.track_id for v in switched.visits] == [first, other]
    # a preferred track that is no target any more changes nothing
    gone = order_targets(q, (2.0, 2.0), 0.0, SPEED, (12.0, 4.0), prefer_first=99, **kw)
    assert [v.track_id for v in gone.visits] == [first, other]


# ------------------------------------------------------------------ caches and bounds: the same answers
def _tracks_for_table() -> PredictionQuery:
    t = np.linspace(10.0, 70.0, 31)
    cov = np.tile(np.eye(2) * 0.01, (len(t), 1, 1))
    bend = np.c_[5.0 + 0.1 * (t - 10.0), 8.0 + np.sin(0.1 * t)]
    return PredictionQuery([TrackPrediction(1, t, bend, cov),
                            TrackPrediction(2, np.array([10.0]), np.array([[3.0, 4.0]]), np.zeros((1, 2, 2)))])


@pytest.mark.parametrize("tid", [1, 2])
def test_track_table_positions_are_the_query_positions(tid):
    from global_planner.tracks import TrackTable
    q = _tracks_for_table()
    table = TrackTable(q)
    # before the start, on the points, between them, beyond the horizon, beyond the limit
    ts = np.concatenate([[0.0, 10.0, 10.3, 12.0, 69.99, 70.0, 71.5, 129.0, 130.0, 500.0],
                         np.random.default_rng(tid).uniform(0.0, 200.0, 50)])
    got = table.positions(tid, ts)
    for t, xy in zip(ts, got):
        assert np.array_equal(xy, q.position(tid, float(t))[0]), t


@pytest.mark.parametrize("seed,t0_range", [(0, (-20.0, 260.0)), (1, (-20.0, 260.0)), (2, (-20.0, 260.0)),
                                          (3, (40.0, 90.0)), (4, (60.0, 300.0))])
def test_track_table_intercepts_are_the_query_intercepts(seed, t0_range):
    # departures before the prediction starts, inside it, beyond the horizon and the limit, at
    # zero speed, on the target; static and moving tracks with uneven steps; all departures late
    # (the pieces before them left out)
    from global_planner.tracks import TrackTable
    rng = np.random.default_rng(seed)
    preds = [TrackPrediction(9, np.array([5.0]), np.array([[4.0, 4.0]]), np.zeros((1, 2, 2)))]
    for tid in range(1, 4):
        t = np.unique(np.sort(rng.uniform(0.0, 100.0, int(rng.integers(2, 40)))))
        xy = 5.0 + np.cumsum(rng.normal(0.0, 1.0, (len(t), 2)), axis=0)
        preds.append(TrackPrediction(tid, t, xy, np.tile(np.eye(2) * 0.01, (len(t), 1, 1))))
    q = PredictionQuery(preds)
    table = TrackTable(q)
    for tid in q.track_ids():
        b = rng.uniform(-5.0, 20.0, (150, 2))
        s = rng.uniform(0.0, 1.5, 150)
        t0 = rng.uniform(*t0_range, 150)
        s[:5] = 0.0
        b[5] = q.position(tid, float(t0[5]))[0]
        got = table.earliest_intercepts(tid, b, s, t0)
        for i in range(150):
            ic = q.earliest_intercept(tid, b[i], float(s[i]), float(t0[i]))
            assert (ic is None and np.isnan(got[i])) or (ic is not None and ic.t_s == got[i]), (tid, i)


@pytest.mark.parametrize("spare_s, waits", [(0.0, None), (5.0, None), (0.0, {2: 4.0, 3: 7.5})])
def test_batched_legs_are_the_single_legs(open_world, spare_s, waits):
    # intercepts in the reef, along the bank and beyond it, waits for a floater to drift clear
    q = drifting({1: (14.5, 8.0), 2: (5.0, 25.0), 3: (28.9, 15.0), 4: (20.0, 22.0)},
                 {1: (0.0, 0.06), 2: (0.0, 0.05), 3: (0.02, 0.0), 4: (-0.1, -0.02)}, horizon=120.0)
    kw = dict(world=open_world, vis=VisibilityGraph(open_world), reach_tolerance_m=0.35, spare_time_s=spare_s,
              start_waits=waits)
    rng = np.random.default_rng(4)
    xy, t = rng.uniform(1.0, 29.0, (40, 2)), rng.uniform(0.0, 90.0, 40)
    sites = rng.integers(0, 5, 40)
    batch_timer, single_timer = (RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), **kw) for _ in range(2))
    ks = rng.integers(0, 4, 40)
    for k in range(5):                              # one target each, then all mixed
        kk = np.full(40, k) if k < 4 else ks
        met = batch_timer.legs(kk, sites, xy, t)
        for i in range(40):
            ic = single_timer.leg(int(sites[i]), xy[i], float(t[i]), int(kk[i]))
            if ic is None:
                assert np.isnan(met.t_s[i])
            else:
                assert met.t_s[i] == ic.t_s and np.array_equal(met.xy[i], ic.xy)


@pytest.mark.parametrize("wait_s", [0.5, 4.0, 12.0])
def test_a_start_wait_delays_only_the_first_leg_to_its_target(open_world, wait_s):
    q = drifting({1: (10.0, 5.0), 2: (5.0, 25.0), 3: (20.0, 22.0)}, {1: (0.0, 0.05), 2: (0.05, 0.0), 3: (-0.1, 0.0)})
    kw = dict(world=open_world, vis=VisibilityGraph(open_world), reach_tolerance_m=0.35)
    plain = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), **kw)
    waits = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), start_waits={1: wait_s}, **kw)
    k = waits.ids.index(1)
    late, now = waits.leg(0, waits.boat_xy, 0.0, k), plain.leg(0, plain.boat_xy, 0.0, k)
    # ground truth: the intercept of a boat that leaves wait_s later
    assert late.t_s == plain.leg(0, plain.boat_xy, wait_s, k).t_s and late.t_s > now.t_s
    # from any other site, and to the other targets, nothing changes
    for j in range(3):
        assert waits.leg(2, (15.0, 25.0), 10.0, j).t_s == plain.leg(2, (15.0, 25.0), 10.0, j).t_s
        if j != k:
            assert waits.leg(0, waits.boat_xy, 0.0, j).t_s == plain.leg(0, plain.boat_xy, 0.0, j).t_s
    order = [k] + [j for j in range(3) if j != k]
    assert waits.retime(order).visits[0].t_s == pytest.approx(plain.detour_intercept(1, plain.boat_xy, wait_s).t_s)


def test_memoised_timer_answers_like_a_fresh_one(open_world):
    from itertools import permutations
    rng = np.random.default_rng(7)
    targets = {i + 1: tuple(rng.uniform(3, 27, 2)) for i in range(4)}
    q = drifting(targets, {i: tuple(rng.normal(0, 0.06, 2)) for i in targets}, horizon=120.0)
    vis = VisibilityGraph(open_world)
    kw = dict(world=open_world, vis=vis, reach_tolerance_m=0.35, spare_time_s=2.0)
    shared = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), **kw)
    for perm in permutations(range(4), 3):
        fresh = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), **kw).route(list(perm))
        for _ in range(2):
            got = shared.route(list(perm))
            assert got.final_time_s == fresh.final_time_s
            assert [(i.track_id, i.t_s, tuple(i.xy)) for i in got.intercepts] == \
                   [(i.track_id, i.t_s, tuple(i.xy)) for i in fresh.intercepts]


@pytest.mark.parametrize("seed", range(4))
def test_blockwise_wait_scan_finds_the_first_step_of_the_full_scan(open_world, seed):
    """_first_step scans in growing blocks and drops the settled meetings; ground truth: every
    step of the full scan at once, the first one that can meet."""
    rng = np.random.default_rng(seed)
    q = drifting({1: (14.5, 8.0)}, {1: (rng.uniform(-0.05, 0.05), 0.06)}, horizon=120.0)
    timer = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, reach_tolerance_m=0.35,
                       max_wait_s=120.0)
    m = 60
    t = rng.uniform(0.0, 100.0, m)
    steps = rng.integers(0, 240, m)
    from_xy = rng.uniform(1.0, 29.0, (m, 2))
    t_s, speed = t - rng.uniform(0.0, 30.0, m), np.full(m, SPEED)
    got = timer._first_step(1, t, steps, from_xy, t_s, speed)
    k = np.arange(1, steps.max() + 1)
    good = (k[None, :] <= steps[:, None]) & timer._can_meet(1, t[:, None] + timer.wait_step_s * k[None, :], from_xy,
                                                             t_s, speed)
    want = np.where(good.any(axis=1), np.argmax(good, axis=1) + 1, 0)
    assert np.array_equal(got, want)
    assert 0 < (want > 0).sum() < m                 # some meet, some never do within their steps


@pytest.mark.parametrize("seed", range(6))
def test_bounded_dp_keeps_every_order_that_finishes_in_time(seed, open_world):
    """Branch and bound on the finish: with finish_by_s at or after the unbounded optimum (first
    target fixed, as the hysteresis asks) the same order, size and time; before it, nothing
    that collects as many and finishes by then (brute force over the permutations)."""
    from itertools import permutations
    rng = np.random.default_rng(20 + seed)
    n = 4 + seed % 2
    targets = {i + 1: tuple(rng.uniform(3, 27, 2)) for i in range(n)}
    q = drifting(targets, {i: tuple(rng.normal(0, 0.06, 2)) for i in targets}, horizon=120.0)
    timer = RouteTimer(q, (2.0, 2.0), 0.0, SPEED, (28.0, 28.0), world=open_world, vis=VisibilityGraph(open_world))
    first = seed % n
    free = _exact_scored(timer, first)
    assert free.size >= 3
    for slack in (0.0, 3.0, 1e6):
        got = _exact_scored(timer, first, free.final_time_s + slack)
        assert (got.order, got.size, got.final_time_s) == (free.order, free.size, free.final_time_s)
    early = free.final_time_s - 2.0
    got = _exact_scored(timer, first, early)
    assert got.size < free.size or got.final_time_s > early
    rest = sorted(set(range(n)) - {first})
    full = [timer.route([first, *p]).final_time_s for p in permutations(rest, free.size - 1)]
    assert min(full) == pytest.approx(free.final_time_s, abs=1e-9) and min(full) > early
