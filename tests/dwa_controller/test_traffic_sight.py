"""traffic_sight: a local goal whose straight run keeps clear of the moving obstacles, and its use
by the segment manager and the controller."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dwa_controller.controller import ControllerConfig, ControllerInputs, LocalController, OdomSample, Stamped
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import ObstacleSet
from dwa_controller.segments import PlanInput, SegmentManager, SegmentSettings
from dwa_controller.traffic_sight import TrafficSight, TrafficSightSettings, traffic_free

HULL = 0.25
S = TrafficSightSettings(speed_mps=0.8, margin_m=0.3, horizon_s=6.0, step_s=0.25, hull_radius_m=HULL)


def obstacles(rows) -> ObstacleSet:
    """rows of (x, y, vx, vy, radius)."""
    a = np.asarray(rows, dtype=float).reshape(-1, 5)
    return ObstacleSet(a[:, :2].copy(), a[:, 2:4].copy(), a[:, 4].copy())


def brute_gap(a, b, ob: ObstacleSet, s: TrafficSightSettings) -> float:
    """The closest hull-to-disc distance of the run a -> b at s.speed_mps (judged up to s.horizon_s,
    the run only), by a fine time scan: the ground truth."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    length = float(np.hypot(*(b - a)))
    t_end = min(s.horizon_s, length / s.speed_mps)
    best = math.inf
    for t in np.linspace(0.0, t_end, 4001):
        boat = a + (b - a) * (s.speed_mps * t / length)
        d = np.hypot(*(ob.xy + t * ob.vel - boat).T) - ob.radius_m - s.hull_radius_m
        best = min(best, float(d.min()))
    return best


# the boat at (0, 0) runs north to (0, 4) at 0.8 m/s (on y = 2 after 2.5 s); one eastbound
# obstacle (r 0.3) on the lane y = 2
@pytest.mark.parametrize("x0,speed,expect", [
    (-0.5, 0.2, False),     # at x = 0 when the boat crosses: in the way
    (-1.5, 0.6, False),     # fast, from further west: there as well
    (-1.6, 0.2, True),      # still 1.1 m west when the boat crosses: it passes ahead of it
    (0.6, 0.2, True),       # already east of the crossing and moving away
    (-0.5, -0.2, True),     # westbound, gone west of the crossing by then
])
def test_a_run_across_a_lane_is_free_only_clear_of_the_obstacle(x0, speed, expect):
    ob = obstacles([(x0, 2.0, speed, 0.0, 0.3)])
    got = bool(traffic_free(S, (0.0, 0.0), [(0.0, 4.0)], ob)[0])
    truth = brute_gap((0.0, 0.0), (0.0, 4.0), ob, S)
    assert got == expect
    assert (truth >= S.margin_m) == expect


@pytest.mark.parametrize("seed", range(6))
def test_traffic_free_agrees_with_a_fine_scan(seed):
    """Free whenever the true closest approach keeps the margin; never free when it comes
    closer than the margin by more than half a step of the relative motion."""
    rng = np.random.default_rng(seed)
    ob = obstacles(np.column_stack([rng.uniform(-4, 4, (3, 2)), rng.uniform(-0.4, 0.4, (3, 2)),
                                    rng.uniform(0.2, 0.5, 3)]))
    goals = rng.uniform(-5, 5, (40, 2))
    got = traffic_free(S, (0.0, 0.0), goals, ob)
    slack = 0.5 * S.step_s * (S.speed_mps + float(np.hypot(*ob.vel.T).max()))
    checked = 0
    for g, free in zip(goals, got):
        truth = brute_gap((0.0, 0.0), g, ob, S)
        if truth >= S.margin_m:
            assert free, (g, truth)
            checked += 1
        elif truth < S.margin_m - slack:
            assert not free, (g, truth)
            checked += 1
    assert checked >= 30


def test_only_the_run_counts_not_a_wait_at_its_end():
    # the goal (0, 1) lies beside the lane; the obstacle passes it at t ~ 3.75 s, after the 1.25 s
    # run (a boat that waited at the goal would be hit)
    ob = obstacles([(-1.5, 1.4, 0.4, 0.0, 0.3)])
    assert traffic_free(S, (0.0, 0.0), [(0.0, 1.0)], ob)[0]
    assert brute_gap((0.0, 0.0), (0.0, 1.0), ob, S) >= S.margin_m


def test_no_obstacles_and_bad_points():
    goals = np.array([[1.0, 0.0], [np.nan, 0.0], [0.0, np.inf]])
    assert traffic_free(S, (0.0, 0.0), goals, None).tolist() == [True, False, False]
    ob = obstacles([(5.0, 5.0, 0.0, 0.0, 0.3)])
    assert traffic_free(S, (0.0, 0.0), goals, ob).tolist() == [True, False, False]
    assert not traffic_free(S, (np.nan, 0.0), goals[:1], ob)[0]


@pytest.mark.parametrize("bad", [dict(speed_mps=0.0), dict(horizon_s=-1.0), dict(step_s=math.nan),
                                 dict(margin_m=-0.1), dict(hull_radius_m=math.inf)])
def test_settings_are_checked(bad):
    with pytest.raises(ValueError):
        dataclasses.replace(S, **bad)


@pytest.mark.parametrize("bad", [dict(sight_traffic_margin_m=-1.0), dict(sight_traffic_horizon_s=0.0),
                                 dict(sight_traffic_step_s=math.inf)])
def test_segment_settings_check_the_sight_traffic_fields(bad):
    with pytest.raises(ValueError):
        SegmentSettings(**bad)


# --- first_free: the furthest goal free of reefs and traffic, else the furthest free of reefs ---
LANE = obstacles([(-0.5, 2.0, 0.2, 0.0, 0.3)])        # in the way of the run north at x = 0
GOALS = np.array([[0.0, 4.0], [-1.5, 2.5], [1.0, 1.0]])


@pytest.mark.parametrize("as_callable", [False, True])
def test_first_free_skips_a_goal_in_the_traffic(as_callable):
    field = build_distance_field([(-10, -10), (10, -10), (10, 10), (-10, 10)], [], 0.1)
    los = field.line_of_sight(0.5)
    static = (lambda a, b: los(a, b)) if as_callable else los
    sight = TrafficSight(static, S, LANE)
    assert traffic_free(S, (0.0, 0.0), GOALS, LANE).tolist() == [False, True, True]
    assert sight.first_free((0.0, 0.0), GOALS) == 1
    assert not sight((0.0, 0.0), GOALS[0]) and sight((0.0, 0.0), GOALS[1])


def test_first_free_falls_back_to_the_reefs_alone_and_to_none():
    field = build_distance_field([(-10, -10), (10, -10), (10, 10), (-10, 10)],
                                 [[(-3.0, 1.5), (-1.0, 1.5), (-1.0, 3.5), (-3.0, 3.5)]], 0.1)
    los = field.line_of_sight(0.5)
    sight = TrafficSight(los, S, LANE)
    two = GOALS[:2]                                    # the first in the traffic, the second behind a reef
    assert not los((0.0, 0.0), two[1]) and los((0.0, 0.0), two[0])
    assert sight.first_free((0.0, 0.0), two) == 0      # no goal free of both: the reefs' answer
    assert sight.first_free((0.0, 0.0), two[1:]) == -1


# --- in the segment manager: the goal does not cut the corner round an obstacle's stern --------
# the plan goes west of an eastbound obstacle's lane (y = 2) and back east: (0, 0) -> (-0.8, 2)
# -> (-0.8, 3) -> (1.5, 3.5). The 3 m lookahead point's straight line crosses the lane 0.25 m
# east of the corner, as the obstacle comes by.
CORNER = np.array([[0.0, 0.0], [-0.8, 2.0], [-0.8, 3.0], [1.5, 3.5]])
ASTERN = obstacles([(-0.3, 2.0, 0.2, 0.0, 0.3)])
OPEN = build_distance_field([(-10, -10), (10, -10), (10, 10), (-10, 10)], [], 0.1)


def _goal(line_free):
    m = SegmentManager(SegmentSettings(lookahead_m=3.0, lookahead_step_m=0.25))
    m.set_plan(PlanInput.from_path(1, CORNER))
    return np.asarray(m.update((0.0, 0.0), 0.0, line_free=line_free).goal_xy)


def test_the_local_goal_keeps_the_plans_way_round_an_obstacles_stern():
    reefs_only = _goal(OPEN.line_of_sight(0.5))
    with_traffic = _goal(TrafficSight(OPEN.line_of_sight(0.5), S, ASTERN))
    assert brute_gap((0.0, 0.0), reefs_only, ASTERN, S) < S.margin_m       # the cut runs into it
    assert brute_gap((0.0, 0.0), with_traffic, ASTERN, S) >= S.margin_m    # this one passes astern
    assert float(np.hypot(*with_traffic)) < float(np.hypot(*reefs_only))   # pulled back along the path
    assert 1.5 < float(np.hypot(*with_traffic)) < 3.0                      # and still well ahead


@pytest.mark.parametrize("on", [True, False])
def test_the_controller_uses_it_by_setting(on):
    cfg = ControllerConfig(segments=SegmentSettings(lookahead_m=3.0, sight_traffic=on))
    ctl = LocalController(cfg)
    odom = OdomSample(0.0, 0.0, 0.0, math.atan2(2.0, -0.8), 0.6, 0.0, 0.0)
    out = ctl.step(ControllerInputs(now_s=0.0, odom=odom, plan=Stamped(0.0, PlanInput.from_path(1, CORNER)),
                                    distance_field=OPEN, obstacles=Stamped(0.0, ASTERN)))
    gap = brute_gap((0.0, 0.0), out.status.goal_xy, ASTERN, S)
    assert (gap >= S.margin_m) == on
