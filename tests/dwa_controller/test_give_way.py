"""give_way: when the boat lets a moving obstacle cross its way, and the controller's use of it."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dwa_controller.controller import ControllerConfig, ControllerInputs, LocalController, OdomSample, Stamped
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import ObstacleSet
from dwa_controller.give_way import GiveWaySettings, GiveWayTimer, give_way
from dwa_controller.segments import PlanInput

S = GiveWaySettings(enabled=True)       # (off by default: see give_way's docstring)
HULL = 0.25


def one(xy, vel, radius=0.3) -> ObstacleSet:
    return ObstacleSet(np.array([xy], dtype=float), np.array([vel], dtype=float), np.array([radius]))


def brute_gap(xy, goal, ob: ObstacleSet, speed, horizon, drift=(0.0, 0.0), hold=False) -> float:
    """The closest hull-to-disc distance over the horizon, by a fine time scan (ground truth)."""
    best = math.inf
    xy, goal, drift = (np.asarray(a, dtype=float) for a in (xy, goal, drift))
    d = goal - xy
    dist = float(np.hypot(*d))
    for t in np.linspace(0.0, horizon, 2401):
        boat = xy + t * drift if hold else xy + (d / dist) * min(speed * t, dist)
        p = ob.xy[0] + t * ob.vel[0]
        best = min(best, float(np.hypot(*(boat - p))) - ob.radius_m[0] - HULL)
    return best


# the boat at (0, 0) heads north for (0, 4); obstacles on the eastbound lane y = 2
@pytest.mark.parametrize("x0,speed,expect", [
    (-1.5, 0.3, True),     # reaches the crossing as the boat does: give way
    (-0.8, 0.2, True),     # (the paper's obstacles run at 0.2 m/s)
    (-4.0, 0.2, False),    # far away: the boat crosses long before it arrives
    (1.2, 0.2, False),     # has passed already, moving away
    (-1.5, 0.0, False),    # standing still: the DWA goes round it
    (-1.5, 0.04, False),   # slower than min_obstacle_speed_mps
])
def test_crossing_lane(x0, speed, expect):
    ob = one((x0, 2.0), (speed, 0.0))
    c = give_way(S, (0.0, 0.0), (0.0, 4.0), ob, HULL)
    assert (c is not None) == expect
    if speed > S.min_obstacle_speed_mps:
        truth = brute_gap((0.0, 0.0), (0.0, 4.0), ob, S.course_speed_mps, S.horizon_s)
        assert (truth < S.margin_m) == expect or abs(truth - S.margin_m) < 0.02
    if c is not None:
        assert c.index == 0 and 0.0 <= c.t_s <= S.horizon_s and c.gap_m < S.margin_m


def test_no_give_way_when_waiting_is_not_safe():
    # coming straight at the boat down its own way: waiting would be hit, the DWA must evade
    ob = one((0.0, 2.5), (0.0, -0.4))
    assert brute_gap((0.0, 0.0), (0.0, 4.0), ob, 0.0, S.horizon_s, hold=True) < S.wait_margin_m
    assert give_way(S, (0.0, 0.0), (0.0, 4.0), ob, HULL) is None


def test_the_current_carries_a_waiting_boat_into_the_lane():
    ob = one((-1.0, 1.6), (0.2, 0.0))
    assert give_way(S, (0.0, 0.0), (0.0, 4.0), ob, HULL) is not None
    drift = (0.0, 0.2)                     # 1.2 m north over the horizon: into the lane
    assert brute_gap((0.0, 0.0), (0.0, 4.0), ob, 0.0, S.horizon_s, drift=drift, hold=True) < S.wait_margin_m
    assert give_way(S, (0.0, 0.0), (0.0, 4.0), ob, HULL, drift_mps=drift) is None


def test_the_first_conflict_is_named():
    obs = ObstacleSet(np.array([[-3.0, 3.5], [-1.0, 1.0]]), np.array([[0.5, 0.0], [0.3, 0.0]]), np.full(2, 0.3))
    c = give_way(S, (0.0, 0.0), (0.0, 4.0), obs, HULL)
    assert c is not None and c.index == 1


def test_off_and_empty():
    ob = one((-1.5, 2.0), (0.3, 0.0))
    assert give_way(dataclasses.replace(S, enabled=False), (0.0, 0.0), (0.0, 4.0), ob, HULL) is None
    assert give_way(S, (0.0, 0.0), (0.0, 4.0), None, HULL) is None
    assert give_way(S, (0.0, 0.0), (0.0, 4.0), ObstacleSet.empty(), HULL) is None
    assert give_way(S, (math.nan, 0.0), (0.0, 4.0), ob, HULL) is None      # fails closed: the DWA decides


@pytest.mark.parametrize("bad", [dict(horizon_s=0.0), dict(step_s=-1.0), dict(margin_m=math.nan),
                                 dict(step_s=7.0), dict(max_duration_s=math.inf)])
def test_settings_are_checked(bad):
    with pytest.raises(ValueError):
        GiveWaySettings(**bad)


def test_timer_bounds_one_give_way():
    s = dataclasses.replace(S, max_duration_s=4.0)
    timer = GiveWayTimer()
    allowed = [timer.allow(s, 0.1 * k, True) for k in range(121)]           # wanted for 12 s
    t = 0.1 * np.flatnonzero(allowed)
    assert allowed[0] and t[t < 5.0].max() < 4.0 + 1e-9                     # at most 4 s in one go
    assert not any(allowed[41:80])                                          # then 4 s free
    assert allowed[81]                                                      # then again
    assert not timer.allow(s, 20.0, False) and timer.allow(s, 20.1, True)   # a pause restarts it


# --- in the controller -------------------------------------------------------------------------
WATER = [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)]
FIELD = build_distance_field(WATER, [], 0.1)
NORTH = Stamped(0.0, PlanInput.from_path(1, [[0.0, 0.0], [0.0, 6.0]]))


def _step(ctl, ob, v=0.6, t=0.0):
    odom = OdomSample(t, 0.0, 0.0, math.pi / 2, v, 0.0, 0.0)
    return ctl.step(ControllerInputs(now_s=t, odom=odom, plan=NORTH, distance_field=FIELD,
                                     obstacles=Stamped(t, ob)))


def test_controller_slows_down_for_a_crossing_obstacle():
    crossing = one((-1.5, 2.0), (0.3, 0.0))
    on = ControllerConfig(give_way=S)
    assert _step(LocalController(), crossing).give_way is None            # off by default
    out = _step(LocalController(on), crossing)
    assert out.give_way is not None and out.give_way.index == 0
    # the top speed is capped: the boat brakes (the window's lower edge) instead of going on
    free = _step(LocalController(ControllerConfig(give_way=dataclasses.replace(S, enabled=False))), crossing)
    assert free.give_way is None
    assert out.v_mps < free.v_mps and out.v_mps < 0.6
    assert any("giving way" in e.text for e in out.events)
    # a passed obstacle is not waited for
    gone = _step(LocalController(on), one((1.2, 2.0), (0.3, 0.0)))
    assert gone.give_way is None and gone.v_mps >= 0.6


# --- while holding back for a meeting (while_held_back) ---------------------------------------
# a meeting at key node (0, 3) not before t = 10 s: the boat at (0, 0) holds back to 0.3 m/s
HELD = Stamped(0.0, PlanInput(3, np.array([[0.0, 0.0], [0.0, 3.0], [0.0, 6.0]]), (1, 2), (7,), (10.0,)))
DUE = Stamped(0.0, PlanInput(3, np.array([[0.0, 0.0], [0.0, 3.0], [0.0, 6.0]]), (1, 2), (7,), (None,)))


def _held_step(plan, ob, give_way_settings, v=0.3):
    odom = OdomSample(0.0, 0.0, 0.0, math.pi / 2, v, 0.0, 0.0)
    ctl = LocalController(ControllerConfig(give_way=give_way_settings))
    return ctl.step(ControllerInputs(now_s=0.0, odom=odom, plan=plan, distance_field=FIELD,
                                     obstacles=Stamped(0.0, ob)))


@pytest.mark.parametrize("while_held_back", [True, False])
def test_a_boat_held_back_gives_way_to_an_obstacle_crossing_its_way(while_held_back):
    """Giving way in general is off; held back, the boat is early, so it lets the obstacle that
    crosses its way at the hold-back speed pass: the top speed drops to give_way.speed_cap_mps."""
    crossing = one((-1.5, 2.0), (0.3, 0.0))
    assert brute_gap((0.0, 0.0), (0.0, 3.0), crossing, 0.3, 6.0) < S.margin_m
    out = _held_step(HELD, crossing, GiveWaySettings(while_held_back=while_held_back))
    assert out.status.hold_back_cap_mps == pytest.approx(0.3)
    assert any("holding back" in e.text for e in out.events)
    assert (out.give_way is not None) is while_held_back
    assert any("giving way" in e.text for e in out.events) is while_held_back
    assert (out.dwa.window.v_max <= 0.3 - 0.8 * 0.25 + 1e-9) is while_held_back   # braking at its hardest


def test_a_boat_not_held_back_does_not_give_way():
    """The same obstacle with the meeting due now (no not-before time): giving way stays off."""
    out = _held_step(DUE, one((-1.5, 2.0), (0.3, 0.0)), GiveWaySettings(while_held_back=True))
    assert out.status.hold_back_cap_mps is None and out.give_way is None


def test_held_back_the_course_is_judged_at_the_hold_back_speed():
    """An obstacle crossing at y = 2.5 blocks a course at the give-way course speed (0.6 m/s) but
    not one at the hold-back speed (0.3 m/s): the held-back boat goes on."""
    ob = one((-1.2, 2.5), (0.3, 0.0))
    assert brute_gap((0.0, 0.0), (0.0, 3.0), ob, S.course_speed_mps, S.horizon_s) < S.margin_m
    assert brute_gap((0.0, 0.0), (0.0, 3.0), ob, 0.3, S.horizon_s) > S.margin_m
    assert give_way(S, (0.0, 0.0), (0.0, 3.0), ob, HULL) is not None
    out = _held_step(HELD, ob, GiveWaySettings(while_held_back=True))
    assert out.status.hold_back_cap_mps == pytest.approx(0.3) and out.give_way is None
