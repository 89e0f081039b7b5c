"""Whole cleaning missions on the paper map: start -> intercepts -> final target, never through a reef."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from shapely.geometry import Point
from gp_testmaps import assert_path_clear

from asv_world.scenario import load_scenario
from drift_predictor.query import PredictionQuery, TrackPrediction
from global_planner.collision import CollisionWorld
from global_planner.ordering import OrderSettings, order_targets
from global_planner.planner import (STATUS_PLANNED, STATUS_SKIPPED, BoatMotion, PlanRequest, catch_reach_m,
                                   escape_point, lead_start, leg_seed, onward_distance, plan_leg, plan_mission)
from global_planner.rrt import RrtSettings
from global_planner.visibility import VisibilityGraph
from rostest_helpers import REPO

PAPER = load_scenario(REPO / "bringup" / "scenarios" / "uniform_0p10.yaml")
RRT = RrtSettings.for_variant("improved", refine_iterations=80, seed=1)
SPEED = 0.6


@pytest.fixture(scope="module")
def world():
    return CollisionWorld.from_scenario(PAPER)


@pytest.fixture(scope="module")
def vis(world):
    return VisibilityGraph(world)


def drifting_floaters(t0: float = 0.0) -> PredictionQuery:
    """The scenario's floaters drifting with its 0.10 m/s northward current."""
    t = t0 + np.arange(0.0, 121.0, 4.0)
    return PredictionQuery(TrackPrediction(i + 1, t, np.asarray(xy) + np.outer(t - t0, (0.0, 0.1)),
                                           np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))
                           for i, xy in enumerate(PAPER.floaters))


@pytest.mark.parametrize("variant", ["rrt_star", "improved"])
def test_mission_through_drifting_floaters(world, vis, variant):
    q = drifting_floaters()
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q,
                                    RrtSettings.for_variant(variant, refine_iterations=80, seed=2), SPEED, vis=vis,
                                    reach_tolerance_m=0.35))
    assert plan.success, plan.failure_reason
    assert_path_clear(world, plan.path, PAPER.start_xy, PAPER.final_target)
    planned = [t for t in plan.targets if t.status == STATUS_PLANNED]
    skipped = [t for t in plan.targets if t.status == STATUS_SKIPPED]
    assert len(planned) + len(skipped) == len(PAPER.floaters)
    assert all(t.reason for t in skipped) and len(planned) >= 4
    assert len(plan.key_node_indices) == len(planned) + 1 and plan.key_node_indices[-1] == len(plan.path) - 1
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(plan.path, axis=0), axis=1))])
    etas = [t.eta_s for t in planned]
    assert etas == sorted(etas) and plan.eta_final_s >= etas[-1]
    for t, k in zip(planned, plan.key_node_indices):
        assert np.allclose(plan.path[k], t.xy)
        assert t.eta_s >= s[k] / SPEED - 1e-9                      # no faster than the path allows (it may wait)
        # the floater is within the capture radius + re-timing tolerance when the boat arrives
        assert np.hypot(*(q.position(t.track_id, t.eta_s)[0] - t.xy)) <= 0.35 + 0.2 + 1e-6
    assert plan.iterations == sum(leg.iterations for leg in plan.legs)
    assert plan.node_count == sum(leg.node_count for leg in plan.legs)


def test_mission_with_no_targets_goes_to_the_final_target(world, vis):
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 5.0, PAPER.final_target, None, RRT, SPEED, vis=vis))
    assert plan.success and plan.targets == ()
    assert_path_clear(world, plan.path, PAPER.start_xy, PAPER.final_target)
    assert plan.key_node_indices == (len(plan.path) - 1,)
    assert plan.eta_final_s == pytest.approx(5.0 + plan.length_m / SPEED)


def test_target_in_a_reef_is_skipped_with_reason_others_planned(world, vis):
    q = PredictionQuery.static({1: (2.2, 2.8), 2: (3.5, 1.2), 3: (6.8, 4.2)}, 0.0)     # 2 is in reef_a
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis))
    assert plan.success
    status = {t.track_id: t for t in plan.targets}
    assert status[2].status == STATUS_SKIPPED and "reef_a" in status[2].reason
    assert status[1].status == STATUS_PLANNED and status[3].status == STATUS_PLANNED
    assert_path_clear(world, plan.path, PAPER.start_xy, PAPER.final_target)


@pytest.mark.parametrize("start,final,fragment", [
    ((3.5, 1.0), (9.0, 2.0), "start (3.50, 1.00) is inside obstacle 'reef_a'"),
    ((1.0, 1.0), (6.5, 2.0), "final target (6.50, 2.00) is inside obstacle 'reef_b'"),
    ((1.0, 1.0), (6.5, 3.2), "final target (6.50, 3.20) is 0.40 m from obstacle 'reef_b'"),
])
def test_start_or_final_blocked_is_an_explicit_error(world, vis, start, final, fragment):
    plan = plan_mission(PlanRequest(world, start, 0.0, final, None, RRT, SPEED, vis=vis, allow_start_escape=True))
    assert not plan.success and fragment in plan.failure_reason and len(plan.path) == 0


def test_start_inside_the_safety_margin_escapes_only_when_allowed(world, vis):
    start = (2.75, 1.5)               # 0.25 m west of reef_a: inside the 0.75 m clearance, not the reef
    plan = plan_mission(PlanRequest(world, start, 0.0, PAPER.final_target, None, RRT, SPEED, vis=vis))
    assert not plan.success and "from obstacle 'reef_a'" in plan.failure_reason
    plan = plan_mission(PlanRequest(world, start, 0.0, PAPER.final_target, None, RRT, SPEED, vis=vis, allow_start_escape=True))
    assert plan.success and plan.start_escaped
    # with nothing to collect the escape heads for the final target (9, 2): east of reef_a's
    # west face the way on is round its north end, so north and not the nearest way out (west)
    esc = escape_point(world, start, onward=onward_distance(vis, [PAPER.final_target]))
    assert np.array_equal(plan.path[0], start) and np.array_equal(plan.path[1], esc)
    nearest = escape_point(world, start)
    assert esc[1] > start[1] and nearest[0] < start[0]
    assert world.path_is_free(plan.path[1:]).ok
    # the escape move itself keeps the hull off the reef
    from shapely.geometry import LineString
    assert min(r.distance(LineString(plan.path[:2])) for r in world.reefs) >= world.settings.hull_radius_m - 1e-9


GAP = (6.77, 6.5)       # between reef_c's north-east and reef_e's south-west corner (1.08 m apart)


@pytest.mark.parametrize("heading_deg, north", [(128.0, True), (90.0, True), (-60.0, False), (0.0, False), (None, False)])
def test_escape_from_a_narrow_gap_goes_the_way_the_boat_is_heading(world, heading_deg, north):
    assert "from obstacle 'reef_c'" in world.where_blocked(GAP)
    h = None if heading_deg is None else np.radians(heading_deg)
    esc = escape_point(world, GAP, heading_rad=h, speed_mps=SPEED, turn_rate_radps=1.0)
    assert esc is not None and not world.where_blocked(esc)
    assert (esc[1] > GAP[1]) == north
    if h is None:             # the shortest escape: no free point is nearer
        assert np.hypot(*(esc - GAP)) == pytest.approx(np.hypot(*(escape_point(world, GAP) - GAP)))
        assert np.hypot(*(esc - GAP)) < np.hypot(*(escape_point(world, GAP, heading_rad=np.radians(128.0)) - GAP))


def test_plan_from_the_gap_heading_north_escapes_north_and_is_shorter(world, vis):
    goal = (9.0, 8.6)                                   # north of reef_e: the boat is on its way there
    q = PredictionQuery.static({1: goal}, 0.0)
    heading = BoatMotion(np.radians(128.0))
    plans = {name: plan_mission(PlanRequest(world, GAP, 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis,
                                            allow_start_escape=True, motion=m, track_ids=[1]))
             for name, m in (("heading", heading), ("nearest", None))}
    for p in plans.values():
        assert p.success and p.start_escaped and p.targets[0].status == STATUS_PLANNED
        assert world.path_is_free(p.path[1:]).ok
    # the escape counts the way on (visibility graph): north either way -- south of the gap the
    # way north leads round reef_c or reef_e
    assert plans["heading"].path[1][1] > GAP[1] and plans["nearest"].path[1][1] > GAP[1]


@pytest.mark.parametrize("goal, north", [((9.0, 8.6), True), ((4.0, 8.6), True), ((6.7, 3.6), False),
                                         (None, False)])
def test_escape_from_the_gap_facing_south_goes_where_the_way_on_is_shorter(world, vis, goal, north):
    # the boat caught a floater in the gap heading south-east (-60 deg): the quickest way out is
    # south; with the next target north of reef_e or reef_c the way on from there leads round a
    # reef (ground truth: the visibility graph's distances), so it turns and escapes north
    h = np.radians(-60.0)
    onward = None if goal is None else onward_distance(vis, [goal])
    esc = escape_point(world, GAP, heading_rad=h, speed_mps=SPEED, turn_rate_radps=1.0, onward=onward)
    assert esc is not None and not world.where_blocked(esc)
    assert (esc[1] > GAP[1]) == north
    if goal is not None:
        south = escape_point(world, GAP, heading_rad=h, speed_mps=SPEED, turn_rate_radps=1.0)
        assert south[1] < GAP[1]
        # the chosen one is no slower all told (escape + turn + the way on)
        def total(p):
            turn = abs(np.angle(np.exp(1j * (np.arctan2(p[1] - GAP[1], p[0] - GAP[0]) - h))))
            return np.hypot(*(p - GAP)) / SPEED + turn + onward(p[None, :])[0] / SPEED
        assert total(esc) <= total(south) + 1e-9


def test_escape_without_predictions_heads_for_the_final_target(world, vis):
    # track ids but no prediction query (nothing to place them with): no crash, the escape heads
    # for the final target, as with no targets at all
    start = (2.75, 1.5)
    plan = plan_mission(PlanRequest(world, start, 0.0, PAPER.final_target, None, RRT, SPEED, vis=vis,
                                    allow_start_escape=True, track_ids=[1, 2]))
    bare = plan_mission(PlanRequest(world, start, 0.0, PAPER.final_target, None, RRT, SPEED, vis=vis,
                                    allow_start_escape=True))
    assert plan.success and plan.start_escaped and np.array_equal(plan.path[1], bare.path[1])


def test_plan_after_a_catch_in_the_gap_facing_south_escapes_north(world, vis):
    # whole-system run (uniform_0p10 seed 1): the boat caught a floater at the gap's north end
    # heading south-east; the plan for the north-east floater escaped south and went round reef_c
    # (15 m instead of about 4 m) and the floater was lost
    start = (6.45, 7.17)                                # 0.75 m west of reef_e: in its margin
    q = PredictionQuery.static({5: (9.0, 8.6)}, 0.0)
    h = np.radians(-40.0)
    m = BoatMotion(h, (0.43 * np.cos(h), 0.43 * np.sin(h)), lead_time_s=1.0)
    plan = plan_mission(PlanRequest(world, start, 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis,
                                    allow_start_escape=True, motion=m, track_ids=[5]))
    assert plan.success and plan.start_escaped and plan.targets[0].status == STATUS_PLANNED
    k = plan.key_node_indices[0]
    leg = np.sum(np.hypot(*np.diff(plan.path[:k + 1], axis=0).T))
    lead, esc = plan.path[1], plan.path[2]
    assert esc[1] > lead[1] and leg < 6.0


@pytest.mark.parametrize("keep, kept", [((8.0, 2.6), True), ((8.0, 3.2), False), ((8.3, 2.6), True), (None, False)])
def test_the_target_heading_for_keeps_its_meeting_place_unless_it_costs_more_than_the_switch_gain(world, vis, keep, kept):
    # a floater drifting north at 0.1 m/s east of reef_b; the boat meets it first at about y 2.3
    q = drifting_from({1: (8.0, 2.0)}, (0.0, 0.1))
    plan = plan_mission(PlanRequest(world, (9.0, 3.0), 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis, track_ids=[1],
                                    prefer_first=1, prefer_first_xy=keep))
    assert plan.success and plan.targets[0].status == STATUS_PLANNED
    tg = plan.targets[0]
    if kept:       # where the floater passes closest to the old place, it waits there (switch gain 5 s)
        assert np.hypot(*(tg.xy - q.position(1, tg.eta_s)[0])) < 0.05 and abs(tg.xy[1] - 2.6) < 0.05
    else:          # the earliest meeting
        assert tg.xy[1] < 2.5


def drifting_from(start: dict, vel) -> PredictionQuery:
    t = np.arange(0.0, 121.0, 2.0)
    return PredictionQuery(TrackPrediction(tid, t, np.asarray(xy) + np.outer(t, vel), np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))
                           for tid, xy in start.items())


@pytest.mark.parametrize("v, w, t, expect", [
    ((0.5, 0.0), 0.0, 2.0, (1.0, 0.0)),
    ((0.0, 0.0), 1.0, 2.0, (0.0, 0.0)),
    ((1.0, 0.0), np.pi / 2, 1.0, (2 / np.pi, 2 / np.pi)),      # a quarter circle of radius 2/pi
    ((0.0, 1.0), -np.pi, 1.0, (2 / np.pi, 0.0)),                # half a circle, clockwise
])
def test_boat_motion_follows_the_constant_turn_arc(v, w, t, expect):
    pose = BoatMotion(0.3, v, w).after(t)
    assert pose.displacement_m == pytest.approx(expect, abs=1e-9)
    assert pose.heading_rad == pytest.approx(0.3 + w * t)


@pytest.mark.parametrize("kwargs, name", [
    (dict(heading_rad=np.nan), "finite"), (dict(heading_rad=0.0, velocity_mps=(np.inf, 0.0)), "finite"),
    (dict(heading_rad=0.0, lead_time_s=-1.0), "lead_time_s"), (dict(heading_rad=0.0, turn_rate_radps=0.0), "turn_rate"),
])
def test_boat_motion_rejects_bad_values(kwargs, name):
    with pytest.raises(ValueError, match=name):
        BoatMotion(**kwargs)


def test_lead_start_moves_along_the_track_and_stops_short_of_a_reef(world):
    free = lead_start(world, (1.0, 3.0), BoatMotion(0.0, (0.5, 0.0), lead_time_s=2.0))
    assert free.xy == pytest.approx((2.0, 3.0)) and free.lead_s == 2.0
    # towards reef_a (x 3..4, y 0.5..2) from 1.0 m west of it at 0.6 m/s for 2 s: 1.2 m would hit it
    short = lead_start(world, (2.0, 1.2), BoatMotion(0.0, (0.6, 0.0), lead_time_s=2.0))
    assert short.lead_s == pytest.approx(1.0) and short.xy == pytest.approx((2.6, 1.2))
    assert world.reefs[0].distance(Point(short.xy)) >= world.settings.hull_radius_m
    # standing still: no lead
    assert lead_start(world, (1.0, 3.0), BoatMotion(0.0, lead_time_s=2.0)).lead_s == 0.0


def test_plan_starts_where_the_boat_will_be_when_it_lands(world, vis):
    motion = BoatMotion(0.0, (0.5, 0.0), lead_time_s=2.0)
    plan = plan_mission(PlanRequest(world, (1.0, 3.0), 10.0, PAPER.final_target, None, RRT, SPEED, vis=vis, motion=motion))
    assert plan.success and plan.lead_time_s == 2.0 and not plan.start_escaped
    assert plan.path[0] == pytest.approx((1.0, 3.0)) and plan.path[1] == pytest.approx((2.0, 3.0))
    assert world.path_is_free(plan.path[1:]).ok
    # the timing starts at the lead point 2 s later
    rest = float(np.sum(np.linalg.norm(np.diff(plan.path[1:], axis=0), axis=1)))
    assert plan.eta_final_s == pytest.approx(12.0 + rest / SPEED)
    assert plan_mission(PlanRequest(world, (1.0, 3.0), 10.0, PAPER.final_target, None, RRT, SPEED, vis=vis)).lead_time_s == 0.0


def test_a_lead_into_a_channel_with_no_way_out_plans_from_where_the_boat_is():
    from shapely.geometry import box
    # a 0.8 m channel (hull fits, clearance does not), 10 m long; the boat at its west mouth heading in
    w = CollisionWorld(box(0, 0, 20, 10), [box(5, 0, 15, 4.6), box(5, 5.4, 15, 10)])
    start, motion = (4.5, 5.0), BoatMotion(0.0, (0.5, 0.0), lead_time_s=4.0)
    assert lead_start(w, start, motion).lead_s == 4.0 and escape_point(w, (6.5, 5.0)) is None
    plan = plan_mission(PlanRequest(w, start, 0.0, (1.0, 9.0), None, RRT, SPEED, vis=VisibilityGraph(w),
                                    allow_start_escape=True, motion=motion))
    assert plan.success, plan.failure_reason
    assert plan.lead_time_s == 0.0 and plan.start_escaped and np.array_equal(plan.path[0], start)
    assert plan.path[1][0] < 4.5                                    # out of the mouth, westwards


def test_unreachable_target_is_skipped_not_fatal():
    from shapely.geometry import box
    ring = box(3, 3, 7, 7).difference(box(4.0, 4.0, 6.0, 6.0))          # a lagoon with no way in
    w = CollisionWorld(box(0, 0, 10, 10), [ring])
    q = PredictionQuery.static({1: (5.0, 5.0), 2: (1.5, 8.5)}, 0.0)
    plan = plan_mission(PlanRequest(w, (1.0, 1.0), 0.0, (9.0, 9.0), q, RRT, SPEED, vis=VisibilityGraph(w)))
    assert plan.success
    st = {t.track_id: t for t in plan.targets}
    assert st[2].status == STATUS_PLANNED
    assert st[1].status == STATUS_SKIPPED and "not reachable around the obstacles" in st[1].reason
    assert_path_clear(w, plan.path, (1.0, 1.0), (9.0, 9.0))


def test_leg_falls_back_to_the_visibility_graph_when_the_rrt_finds_nothing(world, vis):
    # an RRT with a budget of 3 samples cannot route around reef_a; the visibility graph can
    starved = RrtSettings.for_variant("improved", max_iterations=3, seed=1)
    static = PredictionQuery.static({1: (5.0, 1.0)}, 0.0)
    plan = plan_mission(PlanRequest(world, (1.0, 1.0), 0.0, PAPER.final_target, static, starved, SPEED, vis=vis))
    assert plan.success
    assert any(lg.failure_reason.startswith("rrt failed") for lg in plan.legs)
    check = world.path_is_free(plan.path)
    assert check.ok, check.reason
    without = plan_mission(PlanRequest(world, (1.0, 1.0), 0.0, PAPER.final_target, static, starved, SPEED))
    assert not without.success                      # no graph to fall back on


def test_target_in_a_sealed_pocket_is_skipped_without_searching():
    # a ring of reefs around (5, 5): the floater inside cannot be reached; the planner says so
    # at once instead of spending the RRT's 50000 iterations
    ring = [[(3.0, 3.0), (7.0, 3.0), (7.0, 3.6), (3.0, 3.6)], [(3.0, 6.4), (7.0, 6.4), (7.0, 7.0), (3.0, 7.0)],
            [(3.0, 3.0), (3.6, 3.0), (3.6, 7.0), (3.0, 7.0)], [(6.4, 3.0), (7.0, 3.0), (7.0, 7.0), (6.4, 7.0)]]
    w = CollisionWorld([(0, 0), (10, 0), (10, 10), (0, 10)], ring)
    v = VisibilityGraph(w)
    plan = plan_mission(PlanRequest(w, (1.0, 1.0), 0.0, (9.0, 9.0), PredictionQuery.static({1: (5.0, 5.0)}, 0.0),
                                    RRT, SPEED, vis=v))
    assert plan.success
    (tg,) = plan.targets
    assert tg.status == STATUS_SKIPPED
    assert plan.iterations < 5000


def test_a_floater_leaving_the_area_is_planned_at_sprint_speed_when_cruise_speed_misses_it(world, vis):
    # 3 m ahead of the boat, drifting north at 0.15 m/s towards the edge (free water ends 0.75 m
    # inside it): at the 0.45 m/s cruise speed the boat meets it only outside the area; at the
    # 0.8 m/s top speed about 0.7 m inside the edge.
    t = np.arange(0.0, 121.0, 1.0)
    q = PredictionQuery([TrackPrediction(1, t, np.array([3.5, 8.6]) + np.outer(t, (0.0, 0.15)),
                                         np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))])
    start, final = (3.5, 5.6), PAPER.final_target
    cruise = plan_mission(PlanRequest(world, start, 0.0, final, q, RRT, 0.45, vis=vis, reach_tolerance_m=0.35))
    assert cruise.success and not cruise.sprinted
    assert [t.status for t in cruise.targets] == [STATUS_SKIPPED] and "outside the area" in cruise.targets[0].reason
    fast = plan_mission(PlanRequest(world, start, 0.0, final, q, RRT, 0.45, vis=vis, reach_tolerance_m=0.35, sprint_speed_mps=0.8))
    assert fast.success and fast.sprinted and fast.planned_count == 1
    (tg,) = fast.targets
    assert tg.status == STATUS_PLANNED and tg.xy[1] < 10.0 - 0.75 + 0.35
    assert np.hypot(*(q.position(1, tg.eta_s)[0] - tg.xy)) <= 0.35 + 0.2 + 1e-6     # it is there when the boat is
    # nothing skipped: one attempt only
    near = PredictionQuery([TrackPrediction(1, t, np.array([3.5, 7.0]) + np.outer(t, (0.0, 0.05)),
                                            np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))])
    one = plan_mission(PlanRequest(world, start, 0.0, final, near, RRT, 0.45, vis=vis, reach_tolerance_m=0.35, sprint_speed_mps=0.8))
    assert one.success and not one.sprinted and one.planned_count == 1


def test_with_no_order_leaving_the_full_time_to_spare_the_planner_asks_less_before_it_sprints(world, vis):
    # floater 1 drifts north at 0.15 m/s towards the edge; floater 2 lies still. No order at the
    # cruise speed meets 1 with 15 s to spare; with 5 s an order meets 1 first, at 5.7 s. The
    # sprint without time to spare would take 2 first and meet 1 only at 10.1 s.
    t = np.arange(0.0, 121.0, 0.5)
    cov = np.tile(np.eye(2) * 0.01, (len(t), 1, 1))
    q = PredictionQuery([TrackPrediction(1, t, np.array([3.3, 7.2]) + np.outer(t, (0.0, 0.15)), cov),
                         TrackPrediction(2, t, np.tile([2.3, 3.3], (len(t), 1)), cov)])
    start, final = (3.6, 5.5), (4.7, 8.5)
    kw = dict(world=world, vis=vis, reach_tolerance_m=0.35)
    order = OrderSettings(spare_time_s=15.0, spare_time_min_s=5.0)
    assert [v.track_id for v in order_targets(q, start, 0.0, 0.45, final, settings=order, **kw).visits] == [2]
    rushed = order_targets(q, start, 0.0, 0.8, final, settings=OrderSettings(spare_time_s=0.0), **kw)
    assert [v.track_id for v in rushed.visits] == [2, 1]
    req = PlanRequest(world, start, 0.0, final, q, RRT, 0.45, vis=vis, reach_tolerance_m=0.35, sprint_speed_mps=0.8,
                      order=order)
    plan = plan_mission(req)
    assert plan.success and not plan.sprinted and plan.planned_count == 2
    assert [tg.track_id for tg in plan.targets] == [1, 2]
    assert world.point_usable(q.position(1, plan.targets[0].eta_s + 5.0)[0], 0.35)     # 5 s to spare
    assert req.relaxed().order.spare_time_s == 5.0
    # without the relaxed order (spare_time_min_s = spare_time_s) the sprint is taken, as before
    same = dataclasses.replace(req, order=OrderSettings(spare_time_s=15.0, spare_time_min_s=15.0))
    assert same.relaxed() is None
    fast = plan_mission(same)
    assert fast.sprinted and [tg.track_id for tg in fast.targets] == [2, 1]


@pytest.mark.parametrize("capture, margin, catch, reach", [
    (0.35, 0.5, 0.3, 0.55), (0.35, 0.5, 0.5, 0.35), (0.35, 0.5, 0.8, 0.35), (0.0, 0.5, 0.0, 0.5), (0.35, 0.0, 0.3, 0.35)])
def test_catch_reach_adds_the_margin_the_controller_gives_up_while_homing(capture, margin, catch, reach):
    assert catch_reach_m(capture, margin, catch) == pytest.approx(reach)


@pytest.mark.parametrize("bad", [-0.1, float("nan"), float("inf")])
def test_catch_reach_rejects_bad_values(bad):
    with pytest.raises(ValueError, match="catch_margin_m"):
        catch_reach_m(0.35, 0.5, bad)


def test_a_floater_drifting_along_the_bank_is_planned_at_the_homing_clearance(world, vis):
    # a floater 0.3 m from the north bank, still (it stays there): outside the free water (0.75 m
    # from the bank) by 0.45 m, beyond the capture radius (0.35 m) from it, so with the capture
    # radius alone it is skipped; at the homing clearance (0.3 m hull to bank) the boat's centre
    # may come 0.55 m from the bank and collects it from there
    t = np.arange(0.0, 121.0, 1.0)
    q = PredictionQuery([TrackPrediction(1, t, np.tile([4.0, 9.7], (len(t), 1)),
                                         np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))])
    start, final = (4.0, 7.8), PAPER.final_target
    strict = plan_mission(PlanRequest(world, start, 0.0, final, q, RRT, SPEED, vis=vis, reach_tolerance_m=0.35))
    assert strict.success and [t.status for t in strict.targets] == [STATUS_SKIPPED]
    assert "area boundary" in strict.targets[0].reason
    reach = catch_reach_m(0.35, 0.5, 0.3)
    plan = plan_mission(PlanRequest(world, start, 0.0, final, q, RRT, SPEED, vis=vis, reach_tolerance_m=reach))
    assert plan.success and plan.planned_count == 1
    (tg,) = plan.targets
    # the key node lies in the free water, within the reach of the floater
    assert world.point_free(tg.xy) and np.hypot(*(tg.xy - np.array([4.0, 9.7]))) <= reach + 1e-9
    # from the key node the boat reaches the capture radius at a hull clearance >= the catch margin
    to_floater = np.array([4.0, 9.7]) - tg.xy
    d = float(np.hypot(*to_floater))
    catch_point = tg.xy + to_floater * max(0.0, d - 0.35) / d
    assert 10.0 - catch_point[1] - 0.25 >= 0.3 - 1e-6


def test_visibility_graph_paths_pass_the_exact_check(world, vis):
    # the fallback of a leg whose RRT found nothing: it must be usable (was: a third of the paths
    # from the north of the paper map to the final target failed the exact check by 0.5 mm)
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 10.0, (800, 2))
    pts = pts[world.points_free(pts)][:300]
    for p in pts:
        sp = vis.shortest_path(p, PAPER.final_target)
        assert np.isfinite(sp.length_m)
        check = world.path_is_free(sp.path)
        assert check.ok, (p, check.reason)


# ------------------------------------------------------------------ the request, seeds, determinism
@pytest.mark.parametrize("field, value", [
    ("start_xy", (np.nan, 1.0)), ("start_xy", (1.0,)), ("final_xy", (np.inf, 2.0)), ("t0_s", np.nan),
    ("speed_mps", 0.0), ("speed_mps", -0.5), ("speed_mps", np.inf), ("intercept_tolerance_m", -0.1),
    ("reach_tolerance_m", np.nan), ("prefer_first_xy", (np.nan, 0.0)), ("sprint_speed_mps", np.nan)])
def test_plan_request_rejects_bad_values_naming_the_field(world, vis, field, value):
    base = dict(world=world, start_xy=PAPER.start_xy, t0_s=0.0, final_xy=PAPER.final_target, query=None,
                rrt=RRT, speed_mps=SPEED, vis=vis)
    with pytest.raises(ValueError, match=field):
        PlanRequest(**{**base, field: value})


def test_plan_request_normalises_its_values(world):
    req = PlanRequest(world, [1, 1], 0, (9, 2), None, RRT, 1, track_ids=[np.int64(3), 1], prefer_first=np.int64(3),
                      sprint_speed_mps=0.5)
    assert req.start_xy.dtype == float and req.start_xy.shape == (2,) and req.track_ids == (3, 1)
    assert isinstance(req.prefer_first, int) and isinstance(req.speed_mps, float)
    assert not req.sprints                                  # not faster than the cruise speed: no sprint
    fast = req.sprinting()
    assert fast.speed_mps == 0.5 and fast.sprint_speed_mps is None and fast.order.spare_time_s == 0.0


def test_leg_seeds_differ_per_leg_and_the_plan_uses_them(world, vis):
    seeds = [leg_seed(2**31 - 5, k) for k in range(50)]
    assert len(set(seeds)) == 50 and all(0 <= s < 2**31 for s in seeds)
    # a plan with nothing to collect is one leg, the RRT with seed leg_seed(seed, 0)
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, None, RRT, SPEED, vis=vis))
    alone = plan_leg(world, PAPER.start_xy, PAPER.final_target, dataclasses.replace(RRT, seed=leg_seed(RRT.seed, 0)),
                     None, vis)
    other = plan_leg(world, PAPER.start_xy, PAPER.final_target, dataclasses.replace(RRT, seed=leg_seed(RRT.seed, 1)),
                     None, vis)
    assert len(plan.legs) == 1 and np.array_equal(plan.legs[0].path, alone.path)
    assert not np.array_equal(alone.path, other.path)


def _same_plan(a, b) -> bool:
    return (a.success == b.success and np.array_equal(a.path, b.path) and a.key_node_indices == b.key_node_indices
            and a.eta_final_s == b.eta_final_s and a.iterations == b.iterations and a.sprinted == b.sprinted
            and [(t.track_id, t.status, t.reason, t.eta_s) for t in a.targets]
            == [(t.track_id, t.status, t.reason, t.eta_s) for t in b.targets]
            and all(np.array_equal(t.xy, u.xy, equal_nan=True) for t, u in zip(a.targets, b.targets)))


@pytest.mark.parametrize("start, motion", [(PAPER.start_xy, None), ((6.45, 7.17), BoatMotion(-0.7, (0.3, -0.3), 0.2, 1.0))])
def test_the_same_request_gives_the_same_plan(world, vis, start, motion):
    req = PlanRequest(world, start, 3.0, PAPER.final_target, drifting_floaters(), RRT, SPEED, vis=vis,
                      allow_start_escape=True, reach_tolerance_m=0.55, sprint_speed_mps=0.8, motion=motion,
                      prefer_first=3, prefer_first_xy=(3.3, 5.2))
    first = plan_mission(req)
    assert first.success and first.planned_count >= 3
    assert _same_plan(first, plan_mission(req))
    # and with empty caches (a fresh graph of the same map)
    assert _same_plan(first, plan_mission(dataclasses.replace(req, vis=VisibilityGraph(world))))


def test_a_sprint_that_cannot_collect_more_leaves_the_cruise_plan(world, vis):
    # the target in reef_a cannot be collected at any speed: the sprint's order visits no more
    # targets than the cruise plan collects, so its legs are not planned and the cruise plan stands
    q = PredictionQuery.static({1: (2.2, 2.8), 2: (3.5, 1.2)}, 0.0)
    req = PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis)
    cruise = plan_mission(req)
    sprint = plan_mission(dataclasses.replace(req, sprint_speed_mps=0.8))
    assert cruise.success and cruise.planned_count == 1 and not sprint.sprinted
    assert _same_plan(cruise, sprint)


@pytest.mark.parametrize("budget", [0, 1, 60])
def test_the_plans_rrt_iterations_stay_within_its_budget_the_rest_follows_the_graph(world, vis, budget):
    q = drifting_floaters()
    rrt = dataclasses.replace(RRT, plan_iterations=budget, plan_rrt_legs=0)     # the budget alone
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q, rrt, SPEED, vis=vis,
                                    reach_tolerance_m=0.35))
    assert plan.success and plan.planned_count >= 4
    assert_path_clear(world, plan.path, PAPER.start_xy, PAPER.final_target)
    graph = [lg for lg in plan.legs if "visibility-graph path" in lg.failure_reason]
    if budget == 0:                                    # no budget: every leg is the RRT's
        assert not graph
        return
    assert sum(lg.iterations for lg in plan.legs) <= budget
    assert graph                                       # what the budget did not cover follows the graph
    for lg in graph:
        # the graph's optimum (key nodes spliced in may add to it; the corner cuts may take off what
        # the graph's corners, offset_m outside the buffers, add: at most the offset times the turn)
        opt = vis.shortest_path(lg.path[0], lg.path[-1]).length_m
        slack = 2.0 * np.pi * vis.offset_m * len(world.reefs)
        assert lg.length_m >= opt - slack and (lg.key_points or lg.length_m <= opt + 1e-6)


@pytest.mark.parametrize("rrt_legs", [0, 1, 2])
def test_only_the_plans_first_legs_are_the_rrts_the_later_follow_the_graph(world, vis, rrt_legs):
    q = drifting_floaters()
    rrt = dataclasses.replace(RRT, plan_iterations=0, plan_rrt_legs=rrt_legs)
    plan = plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q, rrt, SPEED, vis=vis,
                                    reach_tolerance_m=0.35))
    assert plan.success and plan.planned_count >= 4
    assert_path_clear(world, plan.path, PAPER.start_xy, PAPER.final_target)
    after = ["RRT legs: visibility-graph path" in lg.failure_reason for lg in plan.legs]
    if rrt_legs == 0:
        assert not any(after)
        return
    # the legs in the path: a leg planned once more (re-timed) replaces the one before it
    first_graph = after.index(True)
    assert not any(after[:first_graph]) and all(after[first_graph:])
    assert sum(1 for lg in plan.legs[:first_graph] if lg.iterations > 0 or "visibility" not in lg.failure_reason) >= 1
    assert len(plan.key_node_indices) > rrt_legs
    for lg in plan.legs[first_graph:]:
        opt = vis.shortest_path(lg.path[0], lg.path[-1]).length_m
        assert lg.key_points or lg.length_m <= opt + 1e-6


def test_a_graph_leg_collects_the_cleaning_points_it_passes(world, vis):
    # a floater 0.3 m beside the way round reef_a, drifting with the boat: spliced in as a key node
    from global_planner.planner import graph_leg
    from global_planner.rrt import CleaningPoints
    sp = vis.shortest_path((1.0, 1.0), (5.0, 1.0))
    mid = sp.path[len(sp.path) // 2] + (0.0, 0.3)
    t_mid = float(np.sum(np.linalg.norm(np.diff(sp.path[:len(sp.path) // 2 + 1], axis=0), axis=1))) / SPEED
    cp = CleaningPoints(np.array([mid]), np.zeros((1, 2)), 0.0, SPEED)
    leg = graph_leg(world, (1.0, 1.0), (5.0, 1.0), RRT, cp, vis, "graph")
    assert leg.success and leg.failure_reason == "graph" and leg.key_points == (0,)
    assert np.allclose(leg.path[leg.key_node_indices[0]], mid) and leg.key_times_s[0] == pytest.approx(t_mid, abs=2.0)
    assert world.path_is_free(leg.path).ok


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("what", ["path", "covariance", "time"])
def test_a_non_finite_prediction_refuses_the_plan_naming_the_track(world, vis, what, bad):
    """A prediction that turned NaN/Inf after its checks (the request's points and times are
    checked by PlanRequest): no plan, a reason naming the track; the same prediction, finite,
    gives a plan."""
    def run(value):
        q = drifting_floaters()
        pred = q.prediction(2)
        object.__setattr__(pred, "t_s", pred.t_s.copy())      # the tracks share one time array
        if np.isfinite(value):
            pass
        elif what == "path":
            pred.xy[5, 1] = value                              # in place: past the prediction's validation
        elif what == "covariance":
            pred.cov[0, 0, 0] = value
        else:
            pred.t_s[-1] = value
        return plan_mission(PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, q, RRT, SPEED, vis=vis))
    plan = run(bad)
    assert not plan.success and len(plan.path) == 0 and plan.key_node_indices == ()
    assert "track 2: non-finite prediction" in plan.failure_reason and "not planning" in plan.failure_reason
    if np.isnan(bad):
        assert run(0.0).success


def test_a_leg_never_ends_longer_than_the_refine_bound(world, vis):
    """The traditional RRT* without refinement finds long legs; plan_leg replaces each leg without
    key nodes longer than refine_stop_ratio x the visibility-graph optimum by the graph's path
    (collision-free), and with the bound off (0) the RRT's leg stands, however long."""
    a, b = np.asarray(PAPER.start_xy, dtype=float), np.asarray(PAPER.final_target, dtype=float)
    opt = vis.shortest_path(a, b).length_m
    replaced = 0
    for seed in range(6):
        rough = RrtSettings.for_variant("rrt_star", refine_iterations=0, seed=seed)
        leg = plan_leg(world, a, b, rough, None, vis)
        raw = plan_leg(world, a, b, dataclasses.replace(rough, refine_stop_ratio=0.0), None, vis)
        assert leg.success and raw.success and "visibility-graph" not in raw.failure_reason
        assert leg.length_m <= rough.refine_stop_ratio * opt + 1e-9
        assert world.path_is_free(leg.path).ok
        if raw.length_m > rough.refine_stop_ratio * opt:
            replaced += 1
            assert "x: visibility-graph path" in leg.failure_reason
        else:
            assert leg.length_m == raw.length_m
    assert replaced >= 1            # the bound did replace some


# --- a narrower margin for a target the full one shuts out (order.narrow_margin_m) -----------------
def strip_world() -> CollisionWorld:
    """A 10 m square with a reef 4 m long whose top is 1.5 m below the north bank: the strip between
    them is closed at the full clearance (0.75 m each side), 0.7 m wide at the narrow one (0.40 m)."""
    from shapely.geometry import box
    return CollisionWorld(box(0, 0, 10, 10), [box(2.0, 6.0, 6.0, 8.5)])


def in_the_strip(t_end: float = 121.0) -> PredictionQuery:
    t = np.arange(0.0, t_end, 1.0)
    return PredictionQuery([TrackPrediction(1, t, np.tile([4.0, 9.25], (len(t), 1)), np.tile(np.eye(2) * 0.01, (len(t), 1, 1))),
                            TrackPrediction(2, t, np.tile([8.0, 3.0], (len(t), 1)), np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))])


def strip_request(**order) -> PlanRequest:
    order = {"narrow_replan": True, **order}
    w = strip_world()
    return PlanRequest(w, (1.0, 1.0), 0.0, (9.0, 1.0), in_the_strip(), RRT, SPEED, vis=VisibilityGraph(w),
                       reach_tolerance_m=catch_reach_m(0.35, 0.5, 0.3), order=OrderSettings(**order))


def test_a_floater_in_a_strip_the_full_margin_closes_is_planned_through_it_with_the_narrow_margin():
    for off in ({"narrow_replan": False}, {"narrow_margin_m": 0.5}):   # switched off, or at the collision margin
        full = plan_mission(strip_request(**off))
        assert full.success and not full.narrowed
        st = {t.track_id: t for t in full.targets}
        assert st[2].status == STATUS_PLANNED and st[1].status == STATUS_SKIPPED
    assert not OrderSettings().narrow_replan                          # off by default
    plan = plan_mission(strip_request())
    assert plan.success and plan.narrowed and plan.planned_count == 2
    narrow = strip_world().narrowed(0.15)
    assert_path_clear(narrow, plan.path, (1.0, 1.0), (9.0, 1.0), clearance=narrow.clearance_m)
    (catch,) = [t for t in plan.targets if t.track_id == 1]
    assert np.hypot(*(catch.xy - (4.0, 9.25))) <= catch_reach_m(0.35, 0.15, 0.3) + 1e-9
    # it goes through the strip: the full margin's check refuses that path
    assert not strip_world().path_is_free(plan.path).ok


def test_the_narrow_margin_keeps_the_catch_as_far_from_a_straight_bank_as_the_full_one():
    # a floater 0.15 m from the east bank, nothing in the way: the full margin's catch reach
    # (0.55 m to free water 0.75 m from the bank) does not reach it, and neither does the narrow
    # one (0.20 m to free water 0.40 m from the bank): the same point of the bank is the limit
    from shapely.geometry import box
    w = CollisionWorld(box(0, 0, 10, 10), [])
    t = np.arange(0.0, 121.0, 1.0)
    q = PredictionQuery([TrackPrediction(1, t, np.tile([9.85, 5.0], (len(t), 1)), np.tile(np.eye(2) * 0.01, (len(t), 1, 1)))])
    plan = plan_mission(PlanRequest(w, (5.0, 5.0), 0.0, (5.0, 1.0), q, RRT, SPEED, vis=VisibilityGraph(w),
                                    reach_tolerance_m=catch_reach_m(0.35, 0.5, 0.3),
                                    order=OrderSettings(narrow_replan=True)))
    assert plan.success and not plan.narrowed and plan.planned_count == 0


def test_a_plan_that_skips_nothing_is_the_same_with_the_narrow_margin_on_or_off(world, vis):
    req = PlanRequest(world, PAPER.start_xy, 0.0, PAPER.final_target, drifting_floaters(), RRT, SPEED, vis=vis,
                      reach_tolerance_m=0.55, order=OrderSettings(narrow_replan=True))
    on = plan_mission(req)
    assert on.success and on.planned_count == len(on.targets) and not on.narrowed
    assert _same_plan(on, plan_mission(dataclasses.replace(req, order=OrderSettings())))


def test_a_narrow_margin_that_collects_no_more_leaves_the_full_margin_plan():
    from shapely.geometry import box
    ring = box(3, 3, 7, 7).difference(box(4.0, 4.0, 6.0, 6.0))          # a lagoon with no way in
    w = CollisionWorld(box(0, 0, 10, 10), [ring])
    q = PredictionQuery.static({1: (5.0, 5.0), 2: (1.5, 8.5)}, 0.0)
    plan = plan_mission(PlanRequest(w, (1.0, 1.0), 0.0, (9.0, 9.0), q, RRT, SPEED, vis=VisibilityGraph(w),
                                    order=OrderSettings(narrow_replan=True)))
    assert plan.success and not plan.narrowed
    assert_path_clear(w, plan.path, (1.0, 1.0), (9.0, 9.0))       # the full clearance


def test_a_narrowed_world_is_made_once_per_margin_and_refuses_a_wider_or_bad_one():
    w = strip_world()
    n = w.narrowed(0.15)
    assert n is w.narrowed(0.15) and n.settings.safety_margin_m == 0.15 and n.reefs == w.reefs
    assert w.narrowed(w.settings.safety_margin_m) is w
    assert n.point_free((4.0, 9.25)) and not w.point_free((4.0, 9.25))
    for bad in (-0.1, 0.6, math.nan):
        with pytest.raises(ValueError, match="safety_margin_m"):
            w.narrowed(bad)
