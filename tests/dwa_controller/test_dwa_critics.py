"""Unit tests of every DWA critic against hand-computed ground truth (pure numpy, no ROS)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString

from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import (ApfCritic, ApfSettings, ClearanceSettings, CriticContext,
                                    GoalProgressCritic, GoalProgressSettings, HeadingCritic,
                                    HeadingSettings, ObstacleClearanceCritic,
                                    ObstacleClearanceSettings, ObstacleSet,
                                    PathDistanceCritic, PathSettings, ReefClearanceCritic,
                                    ReefClearanceSettings,
                                    TwirlingCritic, VelocityCritic, apf_repulsion,
                                    crop_polyline, point_polyline_distance)
from dwa_controller.dwa import BoatState, DwaSettings, rollout

# instant velocity response: rollouts are exact lines / arcs, easy to reason about
INSTANT = DwaSettings(velocity_response="instant", horizon_s=2.0, step_s=0.1, hull_radius_m=0.25)
OPEN_WATER = [(-5.0, -5.0), (10.0, -5.0), (10.0, 8.0), (-5.0, 8.0)]   # boundary >= 4 m away


def ctx_for(v, w, *, state=BoatState(0.0, 0.0, 0.0), goal=(10.0, 0.0), current=None, s=INSTANT, **kw):
    ro = rollout(s, state, np.asarray(v, float), np.asarray(w, float), current)
    return CriticContext(ro, goal_xy=goal, hull_radius_m=s.hull_radius_m, max_speed_mps=s.max_speed_mps,
                         max_yaw_rate_radps=s.max_yaw_rate_radps, **kw)


# --- heading (eq. 8) ---------------------------------------------------------------------------

def test_heading_zero_when_aimed_and_symmetric_in_w():
    c = HeadingCritic(HeadingSettings(fade_distance_m=0.0))
    res = c.evaluate(ctx_for([0.5, 0.5, 0.5], [0.0, 0.4, -0.4]))
    assert res.cost[0] == pytest.approx(0.0, abs=1e-12)
    assert res.cost[1] == pytest.approx(res.cost[2], rel=1e-9)
    assert res.cost[1] > 0.1
    assert res.invalid is None


@pytest.mark.parametrize("goal,expected", [((0.0, 10.0), 0.5), ((-10.0, 0.0), 1.0), ((10.0, 10.0), 0.25)])
def test_heading_is_angle_over_pi(goal, expected):
    # a boat that does not move: the bearing from its position, the bow heading (course undefined)
    c = HeadingCritic(HeadingSettings(fade_distance_m=0.0))
    res = c.evaluate(ctx_for([0.0], [0.0], goal=goal))
    assert res.cost[0] == pytest.approx(expected, abs=1e-9)


def test_heading_uses_course_over_ground_in_a_current():
    # bow east, current north 0.5 m/s at 0.5 m/s surge: course 45 deg; goal to the north-east
    res_course = HeadingCritic(HeadingSettings(fade_distance_m=0.0)).evaluate(
        ctx_for([0.5], [0.0], goal=(100.0, 101.0), current=(0.0, 0.5)))
    res_bow = HeadingCritic(HeadingSettings(fade_distance_m=0.0, use_course=False)).evaluate(
        ctx_for([0.5], [0.0], goal=(100.0, 101.0), current=(0.0, 0.5)))
    assert res_course.cost[0] < 0.01
    assert res_bow.cost[0] == pytest.approx(0.25, abs=0.01)


def test_heading_fades_for_rollouts_passing_the_goal():
    goal = (0.6, 0.0)   # 1.0 m/s for 2 s passes through it; the end bearing points back (pi)
    raw = HeadingCritic(HeadingSettings(fade_distance_m=0.0)).evaluate(ctx_for([1.0], [0.0], goal=goal))
    faded = HeadingCritic(HeadingSettings(fade_distance_m=0.5)).evaluate(ctx_for([1.0], [0.0], goal=goal))
    assert raw.cost[0] == pytest.approx(1.0)
    assert faded.cost[0] == pytest.approx(0.0, abs=1e-9)


# --- reef clearance --------------------------------------------------------------------------

REEF = [(2.0, 0.5), (3.0, 0.5), (3.0, 1.5), (2.0, 1.5)]   # bottom edge 0.5 m north of the x axis


@pytest.fixture(scope="module")
def reef_field():
    return build_distance_field(OPEN_WATER, [REEF], resolution_m=0.05, margin_m=0.5)


def test_reef_clearance_cost_and_contact(reef_field):
    c = ReefClearanceCritic(ReefClearanceSettings(range_m=1.0, contact_margin_m=0.05))
    state = BoatState(1.5, 0.0, 0.0)
    # east along y = 0: passes under the reef, clearance 0.5 - 0.25 = 0.25
    ctx = ctx_for([1.0], [0.0], state=state, distance_field=reef_field)
    res = c.evaluate(ctx)
    assert res.cost[0] == pytest.approx(1.0 - 0.25, abs=0.01)
    assert not res.invalid[0]
    # ground truth: the true distance of the rollout to the polygon minus the hull
    reef = shapely.Polygon(REEF)
    truth = min(reef.distance(shapely.Point(p)) for p in ctx.rollouts.xy[0]) - 0.25
    assert 1.0 - res.cost[0] == pytest.approx(truth, abs=0.035)
    # turning left (radius 1.25 m) runs into the reef
    assert c.evaluate(ctx_for([1.0], [0.8], state=state, distance_field=reef_field)).invalid[0]


def test_reef_contact_already_inside_margin_allows_backing_out(reef_field):
    c = ReefClearanceCritic(ReefClearanceSettings(contact_margin_m=0.2))
    state = BoatState(2.5, 0.35, -math.pi / 2)      # clearance 0.15 - 0.25 < 0: in contact, bow south
    ctx = ctx_for([0.5, 0.0, 0.5], [0.0, 0.0, 3.0], state=state, distance_field=reef_field,
                  s=DwaSettings(velocity_response="instant", horizon_s=2.0, max_yaw_rate_radps=3.0))
    res = c.evaluate(ctx)
    assert not res.invalid[0]          # moves away from the reef
    assert res.invalid[2]              # turns back into it (gets closer than now)


@pytest.mark.parametrize("homing_range_m", [0.2, 0.3, 0.6])
def test_reef_clearance_range_is_shorter_while_homing(reef_field, homing_range_m):
    # east along y = 0 under the reef: the closest clearance is 0.25 m (ground truth above)
    c = ReefClearanceCritic(ReefClearanceSettings(range_m=1.0, homing_range_m=homing_range_m))
    state = BoatState(1.5, 0.0, 0.0)
    cruising = c.evaluate(ctx_for([1.0], [0.0], state=state, distance_field=reef_field))
    homing = c.evaluate(ctx_for([1.0], [0.0], state=state, distance_field=reef_field, homing=True))
    assert cruising.cost[0] == pytest.approx(0.75, abs=0.01)
    assert homing.cost[0] == pytest.approx(max(0.0, 1.0 - 0.25 / homing_range_m), abs=0.02)
    # the contact check does not relax: turning into the reef stays invalid while homing
    assert c.evaluate(ctx_for([1.0], [0.8], state=state, distance_field=reef_field, homing=True)).invalid[0]


@pytest.mark.parametrize("homing, accel, valid", [(True, 2.0, True), (True, 0.5, False), (False, 2.0, False)])
def test_homing_rollout_past_the_pickup_does_not_count_against_the_reef(reef_field, homing, accel, valid):
    # north at 1 m/s towards a floater 1.1 m short of the reef's bottom edge (y = 0.5): the
    # straight rollout runs into the reef at t ~ 1.75 s. It picks the floater up (0.35 m) at
    # t = 0.55 s (the 0.6 s step); braking at 2 m/s^2 it stops within 0.5 s more, well clear; at 0.5 m/s^2 it
    # would need 2 s and reach the reef. Cruising (not homing) every point counts.
    c = ReefClearanceCritic(ReefClearanceSettings(contact_margin_m=0.05))
    state = BoatState(2.5, -1.5, math.pi / 2)
    ctx = ctx_for([1.0], [0.0], state=state, goal=(2.5, -0.6), distance_field=reef_field,
                  homing=homing, capture_radius_m=0.35, max_accel_mps2=accel)
    assert bool(c.evaluate(ctx).invalid[0]) is not valid
    done = ctx.after_pickup()
    if homing:
        # ground truth: points later than the first step within 0.35 m (t = 0.6 s at 0.1 s steps)
        # plus 1.0 / accel are dropped
        t = ctx.rollouts.t_s
        assert done[0].tolist() == (t > 0.6 + 1.0 / accel + 1e-9).tolist()
    else:
        assert done is None


@pytest.mark.parametrize("goal_ahead_m, due", [(0.9, False), (0.4, False), (0.3, True), (0.0, True)])
def test_no_stop_is_granted_once_the_pickup_is_due(reef_field, goal_ahead_m, due):
    # as above (north at 1 m/s, the straight rollout meets the reef at t ~ 1.75 s, braking at
    # 2 m/s^2): with the floater's estimate 0.3 m or less ahead the boat is within the capture
    # radius (0.35 m) already -- the pick-up is due, the controller has not heard of it yet. No stop
    # is assumed any more: every point counts and the straight rollout is invalid.
    c = ReefClearanceCritic(ReefClearanceSettings(contact_margin_m=0.05))
    state = BoatState(2.5, -1.5, math.pi / 2)
    ctx = ctx_for([1.0], [0.0], state=state, goal=(2.5, -1.5 + goal_ahead_m), distance_field=reef_field,
                  homing=True, capture_radius_m=0.35, max_accel_mps2=2.0)
    assert ctx.pickup_due() is due
    assert (ctx.after_pickup() is None) is due
    assert bool(c.evaluate(ctx).invalid[0]) is due


@pytest.mark.parametrize("bad", [0.0, -0.1, math.inf, math.nan])
def test_reef_clearance_settings_reject_bad_homing_range(bad):
    with pytest.raises(ValueError, match="homing_range_m"):
        ReefClearanceSettings(homing_range_m=bad)


def test_reef_critic_without_map_is_neutral():
    res = ReefClearanceCritic().evaluate(ctx_for([0.5, 0.2], [0.0, 0.3]))
    assert np.all(res.cost == 0.0) and not np.any(res.invalid)


# --- moving obstacles ------------------------------------------------------------------------

def test_obstacle_prediction_makes_a_crossing_invalid():
    # the boat goes east at 1 m/s; an obstacle 1 m south of x = 1 moves north at 1 m/s: they meet
    # at (1, 0) at t = 1 s. Standing still it would be harmless (closest 1 m - 0.55 m).
    c = ObstacleClearanceCritic(ObstacleClearanceSettings(contact_margin_m=0.0))
    moving = ObstacleSet(np.array([[1.0, -1.0]]), np.array([[0.0, 1.0]]), np.array([0.3]))
    still = ObstacleSet(np.array([[1.0, -1.0]]), np.array([[0.0, 0.0]]), np.array([0.3]))
    assert c.evaluate(ctx_for([1.0], [0.0], obstacles=moving)).invalid[0]
    res = c.evaluate(ctx_for([1.0], [0.0], obstacles=still))
    assert not res.invalid[0]
    assert 1.0 - res.cost[0] == pytest.approx(1.0 - 0.55, abs=1e-6)   # disc-disc clearance


def test_obstacle_observation_age_moves_the_prediction():
    # the boat goes east at 1 m/s. An obstacle seen 1 s ago at (1, -2) moving north at 1 m/s is now
    # at (1, -1) and meets the boat at (1, 0) at t = 1 s; taken as seen now it would pass behind
    # (closest 0.71 m between centres, clearance 0.16 m).
    c = ObstacleClearanceCritic(ObstacleClearanceSettings(contact_margin_m=0.0))
    seen_1s_ago = ObstacleSet(np.array([[1.0, -2.0]]), np.array([[0.0, 1.0]]), np.array([0.3]), age_s=1.0)
    seen_now = ObstacleSet(np.array([[1.0, -2.0]]), np.array([[0.0, 1.0]]), np.array([0.3]), age_s=0.0)
    assert c.evaluate(ctx_for([1.0], [0.0], obstacles=seen_1s_ago)).invalid[0]
    res = c.evaluate(ctx_for([1.0], [0.0], obstacles=seen_now))
    assert not res.invalid[0]
    assert 1.0 - res.cost[0] == pytest.approx(math.sqrt(0.5) - 0.55, abs=1e-6)


@pytest.mark.parametrize("check", [True, False])
def test_following_an_obstacle_keeps_the_room_for_it_to_turn_back(check):
    # the boat follows an obstacle east at its 0.2 m/s, 0.5 m hull to disc. Should it turn back
    # now (the end of its lane), the boat going on meets it within the 2 s horizon (closing
    # 0.4 m/s); stopping keeps 0.5 - 0.2 * 2 = 0.1 m. With the check only stopping stays valid.
    ob = ObstacleSet(np.array([[1.05, 0.0]]), np.array([[0.2, 0.0]]), np.array([0.3]))
    c = ObstacleClearanceCritic(ObstacleClearanceSettings(contact_margin_m=0.05, turn_back_check=check))
    ctx = ctx_for([0.2, 0.0], [0.0, 0.0], obstacles=ob)
    res = c.evaluate(ctx)
    assert bool(res.invalid[0]) is check
    assert not res.invalid[1]
    back, now = ctx.obstacle_clearance(True)
    assert now == pytest.approx(0.5, abs=1e-9)
    assert back[1, -1] == pytest.approx(0.5 - 0.2 * 2.0, abs=1e-6)       # stopped boat, t = 2 s
    # the cost is the constant-velocity prediction's either way (gap stays 0.5 m going on)
    assert 1.0 - res.cost[0] == pytest.approx(0.5, abs=1e-6)


def test_obstacle_critic_min_over_several_obstacles():
    c = ObstacleClearanceCritic(ObstacleClearanceSettings(range_m=2.0, contact_margin_m=0.0))
    ob = ObstacleSet(np.array([[0.0, 2.0], [0.0, -1.5]]), np.zeros((2, 2)), np.array([0.5, 0.25]))
    res = c.evaluate(ctx_for([0.0], [0.0], obstacles=ob))
    # clearances 2 - 0.5 - 0.25 = 1.25 and 1.5 - 0.25 - 0.25 = 1.0: the smaller counts
    assert 2.0 * (1.0 - res.cost[0]) == pytest.approx(1.0, abs=1e-6)


# --- path distance (eq. 9 in spirit) ------------------------------------------------------------

def test_path_distance_critic():
    path = np.array([[0.0, 0.0], [5.0, 0.0]])
    c = PathDistanceCritic(PathSettings(scale_m=2.0))
    on = c.evaluate(ctx_for([1.0], [0.0], path_xy=path))
    off = c.evaluate(ctx_for([1.0], [0.0], state=BoatState(0.0, 0.5, 0.0), path_xy=path))
    assert on.cost[0] == pytest.approx(0.0, abs=1e-12)
    assert off.cost[0] == pytest.approx(0.5 / 2.0, abs=1e-9)
    assert np.all(c.evaluate(ctx_for([1.0], [0.0])).cost == 0.0)   # no path: neutral


def test_point_polyline_distance_matches_shapely():
    rng = np.random.default_rng(7)
    poly = np.cumsum(rng.normal(size=(8, 2)), axis=0)
    pts = rng.uniform(-4, 4, size=(50, 2))
    line = LineString(poly)
    truth = np.array([line.distance(shapely.Point(p)) for p in pts])
    assert np.allclose(point_polyline_distance(pts, poly), truth, atol=1e-9)
    assert np.allclose(point_polyline_distance(pts, poly[:1]), np.hypot(*(pts - poly[0]).T))


def test_crop_polyline_keeps_the_stretch_near_the_boat():
    poly = np.array([[float(i), 0.0] for i in range(20)])
    cropped = crop_polyline(poly, (10.0, 0.0), 2.5)
    assert cropped[0, 0] == 7.0 and cropped[-1, 0] == 13.0
    far = crop_polyline(poly, (100.0, 0.0), 1.0)
    assert far[-1, 0] == 19.0 and len(far) == 2


# --- velocity (eq. 10 made safe) ---------------------------------------------------------------

@pytest.mark.parametrize("v,expected", [(0.0, 1.0), (0.4, 0.5), (0.8, 0.0)])
def test_velocity_critic(v, expected):
    res = VelocityCritic().evaluate(ctx_for([v], [0.0], s=DwaSettings(velocity_response="instant")))
    assert res.cost[0] == pytest.approx(expected)


# --- APF (eq. 4) -------------------------------------------------------------------------------

@pytest.mark.parametrize("rho", [0.02, 0.05, 0.25, 0.5, 0.7499, 0.75, 2.0])
def test_apf_repulsion_is_eq4(rho):
    eta, rho0, rho_min = 0.5, 0.75, 0.05
    r = max(rho, rho_min)
    expected = 0.5 * eta * (1.0 / r - 1.0 / rho0) ** 2 if r < rho0 else 0.0
    assert float(apf_repulsion(np.array(rho), rho0, eta, rho_min)) == pytest.approx(expected, rel=1e-12)


def test_apf_critic_mean_over_steps_and_monotone(reef_field):
    c = ApfCritic(ApfSettings(safety_distance_m=0.75, eta=0.5))
    # parallel runs under the reef at clearances 0.25 / 0.45 / 1.25 (outside the range)
    states = [BoatState(2.0, y, 0.0) for y in (0.0, -0.2, -1.0)]
    costs = [c.evaluate(ctx_for([0.5], [0.0], state=s, distance_field=reef_field)).cost[0] for s in states]
    assert costs[0] > costs[1] > costs[2] == 0.0
    # ground truth at the first: the mean of eq. 4 over the steps, clearance from shapely
    ro = ctx_for([0.5], [0.0], state=states[0]).rollouts
    reef = shapely.Polygon(REEF)
    rho = np.array([reef.distance(shapely.Point(p)) for p in ro.xy[0]]) - 0.25
    assert costs[0] == pytest.approx(apf_repulsion(rho, 0.75, 0.5, 0.05).mean(), rel=0.05)


def test_apf_includes_obstacles_only_when_asked():
    ob = ObstacleSet(np.array([[1.0, 0.9]]), np.zeros((1, 2)), np.array([0.3]))   # clearance 0.35
    on = ApfCritic(ApfSettings(include_obstacles=True)).evaluate(ctx_for([0.5], [0.0], obstacles=ob))
    off = ApfCritic(ApfSettings(include_obstacles=False)).evaluate(ctx_for([0.5], [0.0], obstacles=ob))
    assert on.cost[0] > 0.0 and off.cost[0] == 0.0


# --- goal progress ---------------------------------------------------------------------------

def test_progress_critic_scale():
    s = DwaSettings(velocity_response="instant", horizon_s=2.0, max_speed_mps=1.0)
    c = GoalProgressCritic(GoalProgressSettings(use_closest_approach=False))
    res = c.evaluate(ctx_for([1.0, 0.0, 1.0], [0.0, 0.0, math.pi / 4], goal=(10.0, 0.0), s=s,
                             state=BoatState(0.0, 0.0, 0.0)))
    assert res.cost[0] == pytest.approx(0.0, abs=1e-9)       # full gain (2 m) towards the goal
    assert res.cost[1] == pytest.approx(0.5, abs=1e-9)       # no move
    # quarter circle of radius 4/pi: ends at (1.27, 1.27), 8.82 m from the goal
    d = math.hypot(10.0 - 4.0 / math.pi, 4.0 / math.pi)
    assert res.cost[2] == pytest.approx((d - 8.0) / 4.0, abs=1e-3)
    away = c.evaluate(ctx_for([1.0], [0.0], goal=(-10.0, 0.0), s=s))
    assert away.cost[0] == pytest.approx(1.0)


def test_progress_closest_approach_rewards_passing_through():
    s = DwaSettings(velocity_response="instant", horizon_s=2.0, max_speed_mps=1.0)
    goal = (1.0, 0.0)
    end = GoalProgressCritic(GoalProgressSettings(use_closest_approach=False)).evaluate(
        ctx_for([1.0, 0.5], [0.0, 0.0], goal=goal, s=s))
    closest = GoalProgressCritic(GoalProgressSettings(use_closest_approach=True)).evaluate(
        ctx_for([1.0, 0.5], [0.0, 0.0], goal=goal, s=s))
    assert end.cost[0] > end.cost[1]                  # overshoots by 1 m, the slow one stops on it
    assert closest.cost[0] == pytest.approx(closest.cost[1])   # both pass through the goal


# --- twirling --------------------------------------------------------------------------------

def test_twirling_critic():
    res = TwirlingCritic().evaluate(ctx_for([0.5, 0.5, 0.5], [0.0, -0.5, 1.0]))
    assert res.cost.tolist() == pytest.approx([0.0, 0.5, 1.0])


# --- settings ----------------------------------------------------------------------------------

@pytest.mark.parametrize("cls,kw,name", [
    (HeadingSettings, {"weight": -1.0}, "weight"),
    (HeadingSettings, {"fade_distance_m": math.nan}, "fade_distance_m"),
    (ClearanceSettings, {"range_m": 0.0}, "range_m"),
    (ClearanceSettings, {"contact_margin_m": -0.1}, "contact_margin_m"),
    (PathSettings, {"points": 0}, "points"),
    (ApfSettings, {"safety_distance_m": 0.0}, "safety_distance_m"),
    (ApfSettings, {"min_distance_m": 1.0}, "min_distance_m"),
    (ApfSettings, {"eta": -0.5}, "eta"),
    (GoalProgressSettings, {"weight": math.inf}, "weight"),
])
def test_critic_settings_reject_bad_values(cls, kw, name):
    with pytest.raises(ValueError, match=name):
        cls(**kw)


# --- added for missions: a drifting goal, a boat the current carries, homing next to a reef ----

def test_heading_scores_the_bow_of_a_boat_hardly_moving_through_the_water():
    # stopped, bow east, a 0.1 m/s current north, goal to the north: the course over ground
    # points at the goal, but that is the current's doing; the bow is 90 deg off
    c = HeadingCritic(HeadingSettings(fade_distance_m=0.0, course_min_surge_mps=0.2))
    res = c.evaluate(ctx_for([0.0, 0.5], [0.0, 0.0], goal=(0.0, 50.0), current=(0.0, 0.1)))
    assert res.cost[0] == pytest.approx(0.5, abs=0.01)       # bow east, goal north
    assert res.cost[1] < 0.5                                  # moving: its course counts


def test_progress_critic_aims_at_the_drifting_goal():
    # a floater 1 m ahead drifting 0.3 m/s to the left (+y): the rollout turning towards where it
    # will be gets closer than the one aiming at where it is now
    s = DwaSettings(velocity_response="instant", horizon_s=2.0, max_speed_mps=1.0)
    kw = dict(s=s, goal=(1.0, 0.0))
    still = GoalProgressCritic().evaluate(ctx_for([0.5, 0.5], [0.3, 0.0], **kw)).cost
    drift = GoalProgressCritic().evaluate(ctx_for([0.5, 0.5], [0.3, 0.0], goal_velocity_mps=(0.0, 0.3), **kw)).cost
    assert still[1] <= still[0]               # a goal standing still: straight on is as good
    assert drift[0] < drift[1]                # drifting left: turning left wins
    ctx = ctx_for([0.5], [0.0], goal_velocity_mps=(0.0, 0.3), **kw)
    assert ctx.goal_at(2.0).tolist() == pytest.approx([1.0, 0.6])


def test_apf_relaxes_near_reefs_while_homing_only(reef_field):
    # 0.45 m from the reef: inside the 0.75 m safety distance, outside the 0.3 m homing one
    st = BoatState(2.0, -0.2, 0.0)
    c = ApfCritic(ApfSettings(safety_distance_m=0.75, homing_safety_distance_m=0.3))
    cruising = c.evaluate(ctx_for([0.5], [0.0], state=st, distance_field=reef_field)).cost[0]
    homing = c.evaluate(ctx_for([0.5], [0.0], state=st, distance_field=reef_field, homing=True)).cost[0]
    assert cruising > 0.0 and homing == 0.0
    ob = ObstacleSet(np.array([[1.0, 0.9]]), np.zeros((1, 2)), np.array([0.3]))   # clearance 0.35
    near_obstacle = c.evaluate(ctx_for([0.5], [0.0], obstacles=ob, homing=True)).cost[0]
    assert near_obstacle > 0.0                # moving obstacles keep the full range


@pytest.mark.parametrize("lookahead_s,stay_valid", [(0.0, True), (3.0, False)])
def test_obstacle_lookahead_sees_an_obstacle_coming_down_the_lane(lookahead_s, stay_valid):
    # an obstacle 1.3 m ahead (0.75 m hull to disc) coming at 0.2 m/s: over the 2 s horizon a
    # boat staying put keeps 0.35 m; 3 s further it would be hit. Turning away stays valid.
    ob = ObstacleSet(np.array([[1.3, 0.0]]), np.array([[-0.2, 0.0]]), np.array([0.3]))
    c = ObstacleClearanceCritic(ObstacleClearanceSettings(lookahead_s=lookahead_s))
    ctx = ctx_for([0.0, 0.5], [0.0, 1.0], obstacles=ob)
    res = c.evaluate(ctx)
    assert bool(~res.invalid[0]) == stay_valid
    assert not res.invalid[1]
    if lookahead_s > 0.0:
        ahead = ctx.obstacle_clearance_ahead(lookahead_s)
        assert ahead.shape == (2, ctx.rollouts.n_steps + 30)
        assert ahead[0, -1] == pytest.approx(1.3 - 0.2 * 5.0 - 0.55, abs=1e-6)   # still boat, t = 5 s
