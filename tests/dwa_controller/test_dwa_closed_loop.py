"""Closed loop: the DWA core (default settings and critics) drives the simulator's vessel model
(asv_sim.vessel: 3-DOF dynamics + the autopilot's speed / yaw-rate loops). Ground truth is the
simulated vessel's track."""
from __future__ import annotations

import math

import numpy as np
import pytest

from asv_world.scenario import load_scenario, resolve_scenario
from dwa_closed_loop import MovingDisc, run_closed_loop
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import ApfSettings, default_critics
from dwa_controller.dwa import DwaSettings

S = DwaSettings()
STRAIGHT = [[1.0, 1.0], [9.0, 1.0]]


def cross_track(r, y0=1.0, after_s=0.0):
    k = (r.t_s >= after_s) & (r.t_s <= r.t_reached_s)
    return float(np.abs(r.xy[k, 1] - y0).max())


@pytest.mark.parametrize("yaw", [0.0, math.pi])
def test_reaches_the_goal_within_the_limits(yaw):
    r = run_closed_loop(STRAIGHT, start_yaw=yaw, duration_s=30.0)
    assert r.reached, f"ended at {r.xy[-1]}"
    assert np.hypot(*(r.xy[r.t_s == r.t_reached_s][0] - [9.0, 1.0])) <= 0.4 + 1e-9
    # 8 m at 0.8 m/s is 10 s; turning round costs a few more
    assert r.t_reached_s < (14.0 if yaw == 0.0 else 20.0)
    assert r.cmd[:, 0].min() >= 0.0 and r.cmd[:, 0].max() <= S.max_speed_mps + 1e-9
    assert np.abs(r.cmd[:, 1]).max() <= S.max_yaw_rate_radps + 1e-9
    # after arrival the boat holds (zero command) and stops near the target
    assert np.all(r.cmd[r.t_s > r.t_reached_s] == 0.0)
    assert np.hypot(*(r.xy[-1] - [9.0, 1.0])) < 0.6


def test_keeps_the_safety_distance_from_a_reef():
    # the path runs 0.5 m from the reef (hull clearance 0.25 m, inside the paper's gamma = 0.75 m)
    water = [(-5.0, -6.0), (12.0, -6.0), (12.0, 6.0), (-5.0, 6.0)]
    field = build_distance_field(water, [[(3.0, 1.5), (4.0, 1.5), (4.0, 3.0), (3.0, 3.0)]])
    path = [[1.0, 1.0], [6.0, 1.0]]
    with_apf = run_closed_loop(path, distance_field=field)
    without = run_closed_loop(path, distance_field=field,
                              critics=default_critics({"apf": ApfSettings(weight=0.0)}))
    assert with_apf.reached and without.reached
    clear_apf = (field.lookup(with_apf.xy) - S.hull_radius_m).min()
    clear_off = (field.lookup(without.xy) - S.hull_radius_m).min()
    assert clear_apf >= 0.33, clear_apf
    assert clear_apf > clear_off + 0.07, (clear_apf, clear_off)
    assert clear_off > 0.0   # the reef clearance critic alone still never touches


def test_avoids_a_moving_obstacle_crossing_its_path():
    # crosses x = 5 northwards at 0.4 m/s: a boat holding its line at full speed would hit it
    obstacle = MovingDisc(xy=(5.0, -1.5), vel=(0.0, 0.4), radius_m=0.3)
    blind = run_closed_loop(STRAIGHT, obstacles=[], duration_s=12.0)
    t_cross = blind.t_s[np.argmin(np.abs(blind.xy[:, 0] - 5.0))]
    assert np.hypot(5.0 - 5.0, 1.0 - obstacle.at(t_cross)[1]) < obstacle.radius_m + S.hull_radius_m
    r = run_closed_loop(STRAIGHT, obstacles=[obstacle], duration_s=30.0)
    assert r.reached
    assert r.min_obstacle_gap_m > 0.0, r.min_obstacle_gap_m      # never closer than hull + radius
    assert r.blocked_cycles == 0


def test_compensates_a_cross_current():
    current = np.array([0.0, 0.3])        # north, across the eastbound path, 37 % of top speed
    aware = run_closed_loop(STRAIGHT, current=current, duration_s=30.0)
    blind = run_closed_loop(STRAIGHT, current=None, true_current=current, duration_s=30.0)
    assert aware.reached
    assert cross_track(aware) < 0.45
    assert cross_track(aware, after_s=5.0) < 0.3
    worst_blind = float(np.abs(blind.xy[blind.t_s <= (blind.t_reached_s if blind.reached else 1e9), 1] - 1.0).max())
    assert worst_blind > 2.0 * cross_track(aware)
    # it crabs: the bow points up-current (south of east) while the track stays east
    mid = (aware.t_s > 5.0) & (aware.t_s < aware.t_reached_s - 2.0)
    assert np.all(aware.heading[mid] < -0.15)


def test_stops_when_odometry_goes_stale():
    r = run_closed_loop(STRAIGHT, duration_s=10.0, odom_cutoff_s=3.0, odom_timeout_s=0.5)
    moving = r.cmd[r.t_s < 3.0, 0]
    assert moving.max() > 0.5
    assert np.all(r.cmd[r.t_s > 3.5 + 1e-9] == 0.0)
    # and the boat really stops (no creeping): the last 2 s move it less than 5 cm
    late = r.t_s > 8.0
    assert np.hypot(*(r.xy[late][-1] - r.xy[late][0])) < 0.05


def test_default_scenario_route_around_the_reefs():
    """The paper's world (reefs, 0.1 m/s northward flow): a hand-made route around reef_a and
    under reef_b to the final target, with the scenario's water map as the distance field."""
    sc = load_scenario(resolve_scenario("uniform_0p10"))
    x0, y0, x1, y1 = sc.area
    field = build_distance_field([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], [rf.polygon for rf in sc.reefs])
    flow = lambda xy: sc.flow.velocity(xy, 0.0)   # noqa: E731  (uniform: time does not matter)
    path = [[1.0, 1.0], [2.5, 2.6], [4.5, 2.6], [5.2, 0.7], [7.6, 0.7], [9.0, 2.0]]
    assert sc.final_target == (9.0, 2.0)
    r = run_closed_loop(path, current=flow, distance_field=field, duration_s=60.0)
    assert r.reached, f"ended at {r.xy[-1]}"
    clearance = field.lookup(r.xy[r.t_s <= r.t_reached_s]) - sc.hull_radius_m
    assert clearance.min() > 0.1, clearance.min()
    assert r.blocked_cycles == 0


def test_gives_way_to_an_obstacle_crossing_ahead_and_crosses_astern():
    # heading north across an eastbound lane at y = 1.6; the obstacle reaches x = 0 as the boat does
    from dwa_controller.give_way import GiveWaySettings
    obstacle = MovingDisc(xy=(-1.2, 1.6), vel=(0.2, 0.0), radius_m=0.3)
    r = run_closed_loop([[0.0, 0.0], [0.0, 5.0]], start_yaw=math.pi / 2, obstacles=[obstacle], duration_s=60.0,
                        give_way=GiveWaySettings(enabled=True))
    assert r.reached and r.give_way_cycles > 0
    assert r.min_obstacle_gap_m > 0.0, r.min_obstacle_gap_m
    # ground truth from the tracks: when the boat's hull reaches the lane, the obstacle has passed its bow
    k = int(np.argmax(r.xy[:, 1] + S.hull_radius_m >= 1.6 - obstacle.radius_m))
    assert obstacle.at(r.t_s[k])[0] - obstacle.radius_m > r.xy[k, 0] + S.hull_radius_m


@pytest.mark.parametrize("yaw_rate", [-0.6, -0.35, 0.0])
def test_turns_the_short_way_to_a_leg_that_leaves_to_the_side(yaw_rate):
    # just past a pick-up: moving at 0.45 m/s, still turning right, the next leg leaves 87 degrees
    # to the left past a reef. The boat turns left (never more than the yaw rate it had carries it
    # right) instead of going round the long way, a 270-degree pirouette
    field = build_distance_field([(-4.0, -4.0), (6.0, -4.0), (6.0, 6.0), (-4.0, 6.0)],
                                 [[(0.65, 1.5), (2.15, 1.3), (2.45, 2.7), (0.95, 3.0)]])
    path = [[0.0, 0.0], [-0.64, 2.11]]
    yaw0 = math.radians(20.0)
    runs = {commit: run_closed_loop(path, start_yaw=yaw0, start_speed_mps=0.45, start_yaw_rate_radps=yaw_rate,
                                    settings=DwaSettings(turn_commit_rad=commit), distance_field=field,
                                    duration_s=20.0)
            for commit in (DwaSettings().turn_commit_rad, math.pi)}
    r = runs[DwaSettings().turn_commit_rad]
    assert r.reached
    turned = np.unwrap(r.heading) - yaw0
    # a yaw rate of -0.6 rad/s takes 0.3 s to stop at 2 rad/s^2: 0.09 rad
    assert turned.min() > -(yaw_rate ** 2) / (2 * S.max_yaw_accel_radps2) - 0.05, math.degrees(turned.min())
    assert r.t_reached_s <= runs[math.pi].t_reached_s + 1e-9
    assert r.t_reached_s < 6.0, r.t_reached_s            # 2.2 m and an 87-degree turn
