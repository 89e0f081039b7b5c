"""Moving obstacles in the global planner: the space-time conflict check (traffic) and legs
planned round the obstacles they would meet (planner._Mission.clear_of_traffic)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from shapely.geometry import box

from global_planner.collision import CollisionSettings, CollisionWorld
from global_planner.planner import PlanRequest, plan_mission
from global_planner.rrt import RrtSettings
from global_planner.traffic import Conflict, ObstacleTrack, Traffic, TrafficSettings, conflict_region, timed_points
from global_planner.visibility import VisibilityGraph

HULL = 0.25
SPEED = 0.6
RRT = RrtSettings.for_variant("improved", refine_iterations=80, seed=3)


def brute_gaps(path, t0, speed, track: ObstacleTrack, n: int = 4000):
    """The boat along path at speed from t0 and the obstacle at constant velocity, sampled finely:
    (times, boat-to-centre distances), written out independently of the module."""
    p = np.asarray(path, dtype=float)
    seg = [math.dist(a, b) for a, b in zip(p[:-1], p[1:])]
    total = sum(seg)
    out_t, out_d = [], []
    for k in range(n + 1):
        s = total * k / n
        i, rest = 0, s
        while i < len(seg) - 1 and rest > seg[i]:
            rest -= seg[i]
            i += 1
        f = 0.0 if seg[i] == 0.0 else min(rest / seg[i], 1.0)
        bx, by = p[i] + f * (p[i + 1] - p[i])
        t = t0 + s / speed
        ox = track.xy[0] + (t - track.stamp_s) * track.velocity_mps[0]
        oy = track.xy[1] + (t - track.stamp_s) * track.velocity_mps[1]
        out_t.append(t)
        out_d.append(math.hypot(bx - ox, by - oy))
    return np.array(out_t), np.array(out_d)


# ---------------------------------------------------------------------------------- the check
@pytest.mark.parametrize("speed", [0.3, 0.6, 1.0])
def test_timed_points_run_along_the_path_at_the_speed(speed):
    path = [(0.0, 0.0), (3.0, 0.0), (3.0, 4.0)]
    t, xy = timed_points(path, 10.0, speed, 0.5)
    assert t[0] == 10.0 and t[-1] == pytest.approx(10.0 + 7.0 / speed)
    assert np.allclose(xy[-1], (3.0, 4.0))
    assert np.all(np.diff(t) <= 0.5 + 1e-9)
    d = np.where(xy[:, 1] > 0.0, 3.0 + xy[:, 1], xy[:, 0])          # distance along the path
    assert np.allclose(d, (t - 10.0) * speed)


@pytest.mark.parametrize("v_boat,v_obs,r", [(0.6, 0.2, 0.3), (0.8, 0.0, 0.5), (0.4, 0.4, 0.2)])
def test_head_on_conflict_is_where_the_radii_touch(v_boat, v_obs, r):
    s = TrafficSettings(margin_m=0.1, growth_mps=0.0, step_s=0.05)
    tr = Traffic([ObstacleTrack(7, (10.0, 0.0), (-v_obs, 0.0), r, 0.0)], 0.0, s)
    c = tr.first_conflict([(0.0, 0.0), (12.0, 0.0)], 0.0, v_boat, HULL)
    t_touch = (10.0 - (r + HULL + 0.1)) / (v_boat + v_obs)
    assert c is not None and c.obstacle_id == 7
    assert t_touch <= c.t_s <= t_touch + 0.05 + 1e-9
    assert c.boat_xy[0] == pytest.approx(v_boat * c.t_s)
    assert c.obstacle_xy[0] == pytest.approx(10.0 - v_obs * c.t_s)


def test_an_obstacle_that_crosses_after_the_boat_has_passed_is_no_conflict():
    # the boat passes x = 5 at t = 8.3 s; the obstacle reaches y = 0 there at t = 15 s
    tr = Traffic([ObstacleTrack(1, (5.0, 6.0), (0.0, -0.4), 0.3, 0.0)], 0.0, TrafficSettings(growth_mps=0.0))
    assert tr.first_conflict([(0.0, 0.0), (10.0, 0.0)], 0.0, SPEED, HULL) is None
    # leaving 6 s later, the boat meets it
    c = tr.first_conflict([(0.0, 0.0), (10.0, 0.0)], 6.0, SPEED, HULL)
    assert c is not None and 4.0 < c.boat_xy[0] < 6.0


def test_nothing_is_predicted_beyond_the_horizon_nor_when_off():
    track = ObstacleTrack(1, (10.0, 0.0), (0.0, 0.0), 0.3, 0.0)        # waiting at x = 10
    path = [(0.0, 0.0), (12.0, 0.0)]                                  # the boat gets there at ~15 s
    assert Traffic([track], 0.0, TrafficSettings(horizon_s=20.0)).first_conflict(path, 0.0, SPEED, HULL) is not None
    assert Traffic([track], 0.0, TrafficSettings(horizon_s=10.0)).first_conflict(path, 0.0, SPEED, HULL) is None
    assert Traffic([track], 0.0, TrafficSettings(enabled=False)).first_conflict(path, 0.0, SPEED, HULL) is None
    assert Traffic([], 0.0).first_conflict(path, 0.0, SPEED, HULL) is None


def test_an_obstacle_not_reported_for_memory_s_is_forgotten():
    seen = [ObstacleTrack(1, (5.0, 0.0), (0.0, 0.0), 0.3, 8.0), ObstacleTrack(2, (5.0, 0.0), (0.0, 0.0), 0.3, 6.5)]
    tr = Traffic(seen, 10.0, TrafficSettings(memory_s=3.0))
    assert [t.id for t in tr.tracks] == [1] and len(tr) == 1
    assert Traffic(seen[1:], 10.0, TrafficSettings(memory_s=3.0)).first_conflict(
        [(0.0, 0.0), (10.0, 0.0)], 10.0, SPEED, HULL) is None
    assert Traffic(seen[1:], 10.0, TrafficSettings(memory_s=4.0)).first_conflict(
        [(0.0, 0.0), (10.0, 0.0)], 10.0, SPEED, HULL) is not None


def test_the_margin_grows_with_the_time_ahead():
    # passes 1.0 m from the path's end at ~17 s: clear with a fixed margin, a conflict once it grows
    track = ObstacleTrack(1, (10.0, 1.0), (0.0, 0.0), 0.3, 0.0)
    path = [(0.0, 0.0), (10.0, 0.0)]
    fixed = TrafficSettings(margin_m=0.1, growth_mps=0.0, horizon_s=60.0)
    assert Traffic([track], 0.0, fixed).first_conflict(path, 0.0, SPEED, HULL) is None
    grows = dataclasses.replace(fixed, growth_mps=0.05)
    c = Traffic([track], 0.0, grows).first_conflict(path, 0.0, SPEED, HULL)
    # 0.3 + 0.25 + 0.1 + 0.05 t > 1.0 from t = 7 s on; the gap falls below that only near the end
    assert c is not None and c.t_s > 7.0


@pytest.mark.parametrize("seed", range(8))
def test_conflicts_agree_with_a_brute_force_timing(seed):
    rng = np.random.default_rng(seed)
    path = np.cumsum(rng.uniform(-3.0, 3.0, (4, 2)), axis=0)
    tracks = []
    for i in range(3):                  # each one passes near a point of the path some time in the first 10 s
        v = rng.uniform(-0.3, 0.3, 2)
        near = path[rng.integers(len(path))] + rng.uniform(-1.0, 1.0, 2)
        tracks.append(ObstacleTrack(i, tuple(near - v * rng.uniform(0.0, 10.0)), tuple(v),
                                    float(rng.uniform(0.1, 0.5)), float(rng.uniform(-2.0, 0.0))))
    s = TrafficSettings(margin_m=0.1, growth_mps=0.0, step_s=0.02, horizon_s=1e3)
    c = Traffic(tracks, 0.0, s).first_conflict(path, 0.0, SPEED, HULL)
    strict, loose = math.inf, math.inf           # first time well inside the reach, and just inside it
    for tr in tracks:
        t, d = brute_gaps(path, 0.0, SPEED, tr)
        reach = tr.radius_m + HULL + 0.1
        for tol, which in ((-1e-3, "strict"), (1e-3, "loose")):
            hit = d < reach + tol
            if hit.any():
                first = float(t[np.argmax(hit)])
                strict, loose = (min(strict, first), loose) if which == "strict" else (strict, min(loose, first))
    if math.isinf(loose):
        assert c is None
    if math.isfinite(strict):
        assert c is not None and loose - 0.01 <= c.t_s <= strict + 0.05


# ---------------------------------------------------------------------------------- meetings
@pytest.mark.parametrize("meeting_s", [0.0, 1.0])
def test_a_meeting_place_is_taken_while_an_obstacle_is_within_reach(meeting_s):
    # eastbound at 0.2 m/s along y = 0 from x = 0 at t = 0: at the point (4, 0.5) the obstacle's
    # centre is within 0.3 + 0.25 + 0.1 = 0.65 m while |x(t) - 4| < sqrt(0.65^2 - 0.5^2) = 0.415 m,
    # i.e. for t in (17.92, 22.08) s; meeting_s widens that by as much either side
    s = TrafficSettings(margin_m=0.1, growth_mps=0.0, horizon_s=60.0, meeting_s=meeting_s)
    traffic = Traffic([ObstacleTrack(0, (0.0, 0.0), (0.2, 0.0), 0.3, 0.0)], 0.0, s)
    half = math.sqrt(0.65 ** 2 - 0.5 ** 2) / 0.2
    t = np.linspace(10.0, 30.0, 2001)
    clear = traffic.clear_at(np.tile([4.0, 0.5], (len(t), 1)), t, HULL)
    taken = np.abs(t - 20.0) < half + meeting_s
    edge = np.abs(np.abs(t - 20.0) - (half + meeting_s)) < 0.02
    assert np.array_equal(clear[~edge], ~taken[~edge])
    assert traffic.clear_at([[4.0, 1.0]], [20.0], HULL).all()                        # 1 m off the lane
    # a fast one crossing the point in 0.4 s, between the window's ends: taken all the same
    fast = Traffic([ObstacleTrack(1, (0.0, 4.0), (3.0, 0.0), 0.3, 0.0)], 0.0, dataclasses.replace(s, meeting_s=1.0))
    assert not fast.clear_at([[4.0, 4.3]], [4.0 / 3.0 + 0.5], HULL).any()
    assert Traffic([], 0.0, s).clear_at([[0.0, 0.0]], [0.0], HULL).all()
    off = dataclasses.replace(s, enabled=False)
    assert Traffic(traffic.tracks, 0.0, off).clear_at([[4.0, 0.5]], [20.0], HULL).all()
    short = dataclasses.replace(s, horizon_s=10.0)                                  # not predicted at 20 s
    assert Traffic(traffic.tracks, 0.0, short).clear_at([[4.0, 0.5]], [20.0], HULL).all()


@pytest.mark.parametrize("kwargs,name", [({"horizon_s": -1.0}, "horizon_s"), ({"step_s": 0.0}, "step_s"),
                                         ({"margin_m": math.nan}, "margin_m"), ({"max_repairs": 11}, "max_repairs"),
                                         ({"meeting_s": -0.5}, "meeting_s"), ({"wait_step_s": 0.0}, "wait_step_s"),
                                         ({"wait_replans": -1}, "wait_replans")])
def test_settings_are_checked(kwargs, name):
    with pytest.raises(ValueError, match=name):
        TrafficSettings(**kwargs)


def test_bad_obstacles_and_times_are_refused():
    with pytest.raises(ValueError, match="obstacle 3"):
        ObstacleTrack(3, (math.nan, 0.0), (0.0, 0.0), 0.3, 0.0)
    with pytest.raises(ValueError, match="radius"):
        ObstacleTrack(3, (0.0, 0.0), (0.0, 0.0), -0.1, 0.0)
    with pytest.raises(ValueError, match="now_s"):
        Traffic([], math.inf)


@pytest.mark.parametrize("reach, blocked_m", [(1.0, 1.0), (1.3, 1.3), (0.5, 0.8)])
def test_the_region_round_a_meeting_blocks_the_reach_round_that_stretch_of_track(reach, blocked_m):
    # as a reef of a world with 0.75 m of clearance: blocked within the reach (at least the 0.05 m
    # sliver plus the clearance) of the obstacle's centre from 1.5 s before to 1.5 s after
    c = Conflict(2, 5.0, np.array([10.0, 8.0]), np.array([10.0, 10.0]), 0.3, (0.2, 0.0))
    region = conflict_region(c, 1.5, reach, 0.75)
    w = CollisionWorld(box(0.0, 0.0, 20.0, 20.0), [region], CollisionSettings(HULL, 0.5))
    for x, y in [(10.0, 10.0 + blocked_m - 0.05), (10.3 + blocked_m - 0.05, 10.0), (9.7 - blocked_m + 0.05, 10.0)]:
        assert not w.point_free((x, y)), (x, y)
    for x, y in [(10.0, 10.0 + blocked_m + 0.1), (10.3 + blocked_m + 0.1, 10.0), (9.7 - blocked_m - 0.1, 10.0)]:
        assert w.point_free((x, y)), (x, y)


# ---------------------------------------------------------------------------------- the planner
@pytest.fixture(scope="module")
def block_world():
    """12 m x 8 m with a block in the middle: a south passage (the short way from (1, 2) to
    (11, 2)) and a north one (about 5 m longer)."""
    w = CollisionWorld(box(0.0, 0.0, 12.0, 8.0), [box(4.0, 2.5, 8.0, 5.5)], CollisionSettings(HULL, 0.5),
                       names=["block"])
    return w, VisibilityGraph(w)


def _plan(block_world, tracks=(), settings=TrafficSettings()):
    w, vis = block_world
    traffic = Traffic(tracks, 0.0, settings) if tracks is not None else None
    return plan_mission(PlanRequest(w, (1.0, 2.0), 0.0, (11.0, 2.0), None, RRT, SPEED, vis=vis, traffic=traffic))


def test_a_leg_through_a_passage_an_obstacle_comes_along_goes_the_other_way(block_world):
    oncoming = ObstacleTrack(0, (11.0, 1.2), (-0.25, 0.0), 0.3, 0.0)
    blind = _plan(block_world, None)
    assert blind.success and blind.path[:, 1].max() < 2.5                     # south, through the passage
    assert Traffic([oncoming], 0.0).first_conflict(blind.path, 0.0, SPEED, HULL) is not None
    plan = _plan(block_world, [oncoming])
    assert plan.success and plan.traffic_repairs == 1 and plan.traffic_conflicts == 0
    assert plan.path[:, 1].max() > 5.5                                         # north round the block
    t, d = brute_gaps(plan.path, 0.0, SPEED, oncoming)
    assert d.min() > 0.3 + HULL + 0.1                                          # never meets it
    assert plan.length_m <= blind.length_m + TrafficSettings().max_detour_s * SPEED


def test_an_obstacle_away_from_the_leg_changes_nothing(block_world):
    far = ObstacleTrack(0, (11.0, 7.0), (-0.25, 0.0), 0.3, 0.0)               # along the north passage
    plan, blind = _plan(block_world, [far]), _plan(block_world, None)
    assert plan.traffic_repairs == 0 and plan.traffic_conflicts == 0 and np.array_equal(plan.path, blind.path)


def test_the_leg_is_kept_when_the_way_round_is_too_long_or_the_goal_is_taken(block_world):
    oncoming = ObstacleTrack(0, (11.0, 1.2), (-0.25, 0.0), 0.3, 0.0)
    blind = _plan(block_world, None)
    short = _plan(block_world, [oncoming], TrafficSettings(max_detour_s=2.0))
    assert (short.traffic_repairs, short.traffic_conflicts) == (0, 1) and np.array_equal(short.path, blind.path)
    parked = ObstacleTrack(0, (11.0, 2.3), (0.0, 0.0), 0.3, 0.0)              # waiting at the final target
    at_goal = _plan(block_world, [parked], TrafficSettings(horizon_s=60.0))
    assert at_goal.success and (at_goal.traffic_repairs, at_goal.traffic_conflicts) == (0, 1)
    assert np.array_equal(at_goal.path, blind.path)
    none = _plan(block_world, [oncoming], TrafficSettings(max_repairs=0))
    assert (none.traffic_repairs, none.traffic_conflicts) == (0, 1) and np.array_equal(none.path, blind.path)


def _floater_on_the_lane(world, traffic, order=None):
    """A floater parked 0.3 m north of the eastbound obstacle's lane (y = 1.2) at x = 3, the boat
    at (1, 3.5): the boat is there at about 4.2 s, just as the obstacle (from x = 2.2 at 0.25
    m/s) passes."""
    from drift_predictor.query import PredictionQuery, TrackPrediction
    w, vis = world
    t = np.linspace(0.0, 120.0, 61)
    q = PredictionQuery([TrackPrediction(1, t, np.tile([3.0, 1.5], (len(t), 1)), np.tile(np.eye(2) * 1e-4, (len(t), 1, 1)))])
    kw = {} if order is None else {"order": order}
    return plan_mission(PlanRequest(w, (1.0, 3.5), 0.0, (11.0, 7.0), q, RRT, SPEED, vis=vis, track_ids=[1],
                                    traffic=traffic, **kw))


def test_a_meeting_waits_until_the_obstacle_has_left_the_floater(block_world):
    from global_planner.planner import STATUS_PLANNED
    track = ObstacleTrack(0, (2.2, 1.2), (0.25, 0.0), 0.3, 0.0)
    s = TrafficSettings()
    blind = _floater_on_the_lane(block_world, None)
    plan = _floater_on_the_lane(block_world, Traffic([track], 0.0, s))
    b, m = blind.targets[0], plan.targets[0]
    assert b.status == m.status == STATUS_PLANNED
    reach = 0.3 + HULL + s.margin_m

    def gap(t):
        return math.hypot(3.0 - (2.2 + 0.25 * t), 1.5 - 1.2)
    assert gap(b.eta_s) < reach                                  # the earliest meeting is taken by the obstacle
    assert m.eta_s > b.eta_s
    # the meeting is clear of it from meeting_s before to meeting_s after, and is the first such time
    for dt in np.linspace(-s.meeting_s, s.meeting_s, 21):
        assert gap(m.eta_s + dt) >= reach - 1e-6
    first_clear = (3.0 + math.sqrt(reach ** 2 - 0.3 ** 2) - 2.2) / 0.25 + s.meeting_s
    assert m.eta_s == pytest.approx(first_clear, abs=0.1)


def test_a_meeting_that_waits_is_sent_with_its_time_as_not_before(block_world):
    """The controller holds back for it (CleaningTarget.not_before); a meeting that does not wait
    has none, nor one that waits less than order.hold_back_min_s."""
    from global_planner.ordering import OrderSettings
    track = ObstacleTrack(0, (2.2, 1.2), (0.25, 0.0), 0.3, 0.0)
    blind = _floater_on_the_lane(block_world, None).targets[0]
    plan = _floater_on_the_lane(block_world, Traffic([track], 0.0))
    waits = plan.targets[0]
    assert math.isnan(blind.not_before_s)
    assert waits.not_before_s == waits.eta_s and waits.eta_s > blind.eta_s + 1.0
    patient_plan = _floater_on_the_lane(block_world, Traffic([track], 0.0),
                                        OrderSettings(hold_back_min_s=waits.eta_s - blind.eta_s + 1.0))
    patient = patient_plan.targets[0]
    assert patient.eta_s == waits.eta_s and math.isnan(patient.not_before_s)
    # the leg to it is checked as the boat drives it: slowly enough to get there at the meeting
    # time it meets no obstacle; at the cruise speed it would (at the taken meeting place)
    leg = plan.path[:plan.key_node_indices[0] + 1]
    length = float(np.hypot(*np.diff(leg, axis=0).T).sum())
    assert Traffic([track], 0.0).first_conflict(leg, 0.0, length / waits.eta_s, HULL) is None
    assert Traffic([track], 0.0).first_conflict(leg, 0.0, SPEED, HULL) is not None
    assert plan.traffic_conflicts == patient_plan.traffic_conflicts - 1


@pytest.mark.parametrize("v_obs", [0.1, 0.2, 0.3])
def test_the_departure_wait_is_the_first_step_that_meets_no_obstacle(v_obs):
    # a slow obstacle ahead on the boat's straight way east: the boat catches it up unless it
    # leaves late enough for the obstacle to be past the end of the way when it gets there
    s = TrafficSettings(margin_m=0.1, growth_mps=0.0, horizon_s=100.0, step_s=0.05, wait_step_s=0.5)
    tr = Traffic([ObstacleTrack(0, (4.0, 0.0), (v_obs, 0.0), 0.3, 0.0)], 0.0, s)
    path = [(0.0, 0.0), (8.0, 0.0)]
    w = tr.departure_wait(path, 0.0, SPEED, HULL)
    assert w > 0.0 and w % 0.5 == pytest.approx(0.0, abs=1e-9)
    assert tr.first_conflict(path, w, SPEED, HULL) is None
    assert tr.first_conflict(path, w - 0.5, SPEED, HULL) is not None
    # ground truth: the obstacle's disc (0.65 m reach) clears x = 8 at (8.65 - 4) / v; the boat gets there 8 / 0.6 s after leaving
    assert w == pytest.approx((8.65 - 4.0) / v_obs - 8.0 / SPEED, abs=0.5 + 1e-6)
    assert tr.departure_wait([(0.0, 3.0), (8.0, 3.0)], 0.0, SPEED, HULL) == 0.0      # a way it does not meet
    short = Traffic(tr.tracks, 0.0, dataclasses.replace(s, horizon_s=5.0))          # nothing is predicted after 5 s
    assert short.departure_wait(path, 0.0, SPEED, HULL) <= 5.0


def _two_floaters(world, traffic, track_ids=(1, 2), final=(1.0, 7.0)):
    """Floater 1 parked beyond the south passage's east end (9.5, 1.5), floater 2 north-west of the
    block (2, 6.5); the boat at (1, 1.5) at the passage's west end."""
    from drift_predictor.query import PredictionQuery, TrackPrediction
    w, vis = world
    t = np.linspace(0.0, 200.0, 101)
    q = PredictionQuery([TrackPrediction(i, t, np.tile(p, (len(t), 1)), np.tile(np.eye(2) * 1e-4, (len(t), 1, 1)))
                         for i, p in ((1, (9.5, 1.5)), (2, (2.0, 6.5)))])
    return plan_mission(PlanRequest(w, (1.0, 1.5), 0.0, final, q, RRT, SPEED, vis=vis, track_ids=list(track_ids),
                                    traffic=traffic))


# an obstacle going east along the south passage at 0.2 m/s, 3 m ahead of the boat: no room to
# pass it there, and the north way round is more than max_detour_s longer
_AHEAD = ObstacleTrack(0, (4.0, 1.5), (0.2, 0.0), 0.3, 0.0)
_NO_WAY_ROUND = TrafficSettings(max_detour_s=2.0, horizon_s=60.0, wait_replans=4)


def test_a_first_leg_with_no_way_round_is_timed_with_its_wait_and_the_order_serves_another_first(block_world):
    blind = _two_floaters(block_world, None)
    assert [t.track_id for t in blind.targets] == [1, 2]          # blind: through the passage first
    once = _two_floaters(block_world, Traffic([_AHEAD], 0.0, dataclasses.replace(_NO_WAY_ROUND, wait_replans=0)))
    assert [t.track_id for t in once.targets] == [1, 2] and once.traffic_conflicts >= 1
    tid, wait = once.first_leg_wait
    leg = once.path[:once.key_node_indices[0] + 1]
    traffic = Traffic([_AHEAD], 0.0, _NO_WAY_ROUND)
    assert tid == 1 and wait == traffic.departure_wait(leg, 0.0, SPEED, HULL) > 5.0
    plan = _two_floaters(block_world, traffic)
    assert plan.success and plan.start_waits == ((1, wait),)
    assert [t.track_id for t in plan.targets] == [2, 1]            # floater 2 while the obstacle clears the passage
    # the order with the wait is the better one: the first order finishes later by the wait
    assert plan.eta_final_s < once.eta_final_s + wait
    # off (the default): the wait is reported, not charged
    assert TrafficSettings().wait_replans == 0 and once.start_waits == ()


def test_an_obstacle_in_the_way_whichever_way_the_boat_leaves_is_left_to_the_controller(block_world):
    # an obstacle backing off south from the boat's own position at 0.1 m/s: every first leg meets
    # it at once and would wait the same 6.5 s (0.65 m reach / 0.1 m/s). Charged to floater 2
    # (first, with the final target near the start), the order serves floater 1 first, which
    # waits as long: no wait is charged, the first plan is taken
    backing_off = ObstacleTrack(0, (1.0, 1.5), (0.0, -0.1), 0.3, 0.0)
    s = dataclasses.replace(_NO_WAY_ROUND, horizon_s=20.0)
    home = (3.0, 0.8)
    once = _two_floaters(block_world, Traffic([backing_off], 0.0, dataclasses.replace(s, wait_replans=0)), final=home)
    assert once.first_leg_wait == (2, pytest.approx(6.5))
    charged = _two_floaters(block_world, Traffic([backing_off], 0.0, dataclasses.replace(s, wait_replans=1)), final=home)
    assert charged.targets[0].track_id == 1 and charged.first_leg_wait == (1, pytest.approx(6.5))
    plan = _two_floaters(block_world, Traffic([backing_off], 0.0, s), final=home)
    assert plan.success and plan.start_waits == () and plan.first_leg_wait == once.first_leg_wait
    assert [t.track_id for t in plan.targets] == [t.track_id for t in once.targets]
    assert [t.eta_s for t in plan.targets] == [t.eta_s for t in once.targets]


@pytest.mark.parametrize("waits", [((1, -1.0),), ((1, math.nan),), ((1, math.inf),)])
def test_a_request_refuses_bad_start_waits(block_world, waits):
    w, vis = block_world
    with pytest.raises(ValueError, match="start_waits"):
        PlanRequest(w, (1.0, 1.5), 0.0, (11.0, 2.0), None, RRT, SPEED, vis=vis, start_waits=waits)


def test_a_first_target_that_stays_first_is_met_after_the_wait_and_held_back_for(block_world):
    blind = _two_floaters(block_world, None, track_ids=[1], final=(11.0, 2.0))
    traffic = Traffic([_AHEAD], 0.0, _NO_WAY_ROUND)
    plan = _two_floaters(block_world, traffic, track_ids=[1], final=(11.0, 2.0))
    (_, wait), = plan.start_waits
    b, m = blind.targets[0], plan.targets[0]
    assert m.track_id == 1 and m.eta_s >= b.eta_s + wait - 1e-6
    assert m.not_before_s == m.eta_s                                # the controller holds back to arrive then
    off = _two_floaters(block_world, Traffic([_AHEAD], 0.0, dataclasses.replace(_NO_WAY_ROUND, wait_replans=0)),
                        track_ids=[1], final=(11.0, 2.0))
    assert off.start_waits == () and off.targets[0].eta_s == pytest.approx(b.eta_s)


def test_a_cleaning_point_an_obstacle_takes_when_the_leg_passes_it_is_not_collected_there(monkeypatch):
    """Floater B (5.5, 2.1) lies on the way to floater A (10, 2); an obstacle coming south takes B
    from about 5 s to 10 s. The order meets A first (B's own meeting waits); the leg to A, with no
    way round (max_repairs 0), passes B at 7.5 s, and as a key node (Figure 4) would count B as
    collected there, in the obstacle's reach. It is planned again without cleaning points; B keeps
    a meeting of its own, clear of the obstacle."""
    from drift_predictor.query import PredictionQuery, TrackPrediction
    from global_planner.planner import _Mission
    w = CollisionWorld(box(0.0, 0.0, 12.0, 8.0), [box(4.0, 4.5, 8.0, 7.5)], CollisionSettings(HULL, 0.5))
    vis = VisibilityGraph(w)
    t = np.linspace(0.0, 120.0, 61)

    def parked(i, xy):
        return TrackPrediction(i, t, np.tile(xy, (len(t), 1)), np.tile(np.eye(2) * 1e-4, (len(t), 1, 1)))
    q = PredictionQuery([parked(1, [10.0, 2.0]), parked(2, [5.5, 2.1])])
    traffic = Traffic([ObstacleTrack(0, (5.5, 4.0), (0.0, -0.25), 0.3, 0.0)], 0.0, TrafficSettings(max_repairs=0))

    def plan():
        return plan_mission(PlanRequest(w, (1.0, 2.0), 0.0, (1.0, 1.0), q, RRT, SPEED, vis=vis, track_ids=[1, 2],
                                        traffic=traffic))

    def taken(p):
        return [x.track_id for x in p.targets if not traffic.clear_at(x.xy[None], np.array([x.eta_s]), HULL)[0]]
    p = plan()
    assert p.success and [x.track_id for x in p.targets] == [1, 2] and taken(p) == []
    assert p.targets[1].eta_s > p.targets[0].eta_s                           # B after A, on the way back
    monkeypatch.setattr(_Mission, "passes_taken_point", lambda self, leg: False)   # the check off: B at 7.5 s
    off = plan()
    assert [x.track_id for x in off.targets] == [2, 1] and taken(off) == [2]
