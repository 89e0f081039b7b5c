"""LocalController.step: the controller's per-cycle decisions (pure; the node, the closed-loop
harness and tests/dwa_controller/dwa_closed_loop.py call the same step)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dwa_controller.controller import (MODE_DWA, MODE_HOLDING, MODE_RECOVERY, MODE_STOPPED, REPLAN_BLOCKED,
                                       REPLAN_SEGMENT_DONE, REPLAN_STUCK, ControllerConfig, ControllerInputs,
                                       LocalController, NodeSettings, OdomSample, Stamped)
from dwa_controller.costmap import build_distance_field
from dwa_controller.critics import ObstacleSet
from dwa_controller.progress import ProgressSettings, Recovery
from dwa_controller.segments import TRACK_CONFIRMED, CollectedEvent, PlanInput, TrackInfo

WATER = [(-10.0, -10.0), (20.0, -10.0), (20.0, 10.0), (-10.0, 10.0)]
FIELD = build_distance_field(WATER, [], 0.1)
# twelve moving obstacles closing in on (5, 0) from every side: every sample collides
_ANG = np.linspace(0.0, 2.0 * math.pi, 12, endpoint=False)
_DIR = np.stack([np.cos(_ANG), np.sin(_ANG)], axis=1)
RING = ObstacleSet(np.array([5.0, 0.0]) + 1.2 * _DIR, -0.8 * _DIR, np.full(12, 0.3))
LINE = Stamped(0.0, PlanInput.from_path(1, [[0.0, 0.0], [10.0, 0.0]]))
DT = 0.1


def odom(t, x=0.0, y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0) -> OdomSample:
    return OdomSample(t, x, y, yaw, vx, vy, wz)


def inputs(t, **kw) -> ControllerInputs:
    base = dict(now_s=t, odom=odom(t), plan=LINE, distance_field=FIELD)
    base.update(kw)
    return ControllerInputs(**base)


def config(**node) -> ControllerConfig:
    return ControllerConfig(node=NodeSettings(**node))


def test_replan_reasons_are_the_messages():
    from asv_uav_msgs.msg import ReplanRequest
    from dwa_controller.controller import REPLAN_OSCILLATING
    assert (REPLAN_STUCK, REPLAN_OSCILLATING, REPLAN_BLOCKED, REPLAN_SEGMENT_DONE) == (
        ReplanRequest.REASON_STUCK, ReplanRequest.REASON_OSCILLATING, ReplanRequest.REASON_BLOCKED,
        ReplanRequest.REASON_SEGMENT_DONE)


def test_fresh_inputs_drive():
    out = LocalController().step(inputs(0.0))
    assert out.mode == MODE_DWA and out.v_mps > 0.0 and out.stop_reason is None
    assert out.dwa is not None and out.status.index == 0 and out.new_plan
    assert out.state.x == 0.0 and out.state.v == 0.0


@pytest.mark.parametrize("case,kw,reason,warn", [
    ("no odometry", dict(odom=None), "no odometry yet", False),
    ("odometry rejected", dict(odom_rejected="non-finite pose"), "odometry rejected: non-finite pose", True),
    ("non-finite odometry", dict(odom=odom(5.0, x=math.nan)), "odometry rejected", True),
    ("no plan", dict(plan=None), "no plan yet", False),
    ("no map", dict(distance_field=None), "no water map yet", False),
])
def test_missing_or_bad_inputs_stop_the_boat(case, kw, reason, warn):
    out = LocalController().step(inputs(5.0, **kw))
    assert out.mode == MODE_STOPPED and (out.v_mps, out.w_radps) == (0.0, 0.0), case
    assert reason in out.stop_reason and out.status is None and out.dwa is None
    assert [(e.level, reason in e.text) for e in out.events] == [("warning" if warn else "info", True)]


_BAD_INPUTS = {
    "obstacle": lambda t, bad: dict(obstacles=Stamped(t, ObstacleSet(np.array([[1.5, bad]]), np.zeros((1, 2)), np.array([0.3])))),
    "obstacle stamp": lambda t, bad: dict(obstacles=Stamped(bad, ObstacleSet(np.array([[1.5, 0.0]]), np.zeros((1, 2)), np.array([0.3])))),
    "current": lambda t, bad: dict(current=Stamped(t, np.array([0.0, bad]))),
    "current grid": lambda t, bad: dict(current=Stamped(t, lambda xy: np.full(np.shape(xy), bad))),
    "track": lambda t, bad: dict(tracks=Stamped(t, {3: TrackInfo(3, (bad, 1.0), TRACK_CONFIRMED)})),
    "collection event": lambda t, bad: dict(collected=(CollectedEvent(t, (bad, 0.0)),)),
    "time": lambda t, bad: dict(now_s=bad),
}


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("what", sorted(_BAD_INPUTS))
def test_non_finite_inputs_stop_the_boat_with_a_reason(what, bad):
    """The node filters first; the core fails closed too: a zero command naming what was wrong."""
    out = LocalController().step(inputs(5.0, **_BAD_INPUTS[what](5.0, bad)))
    assert out.mode == MODE_STOPPED and (out.v_mps, out.w_radps) == (0.0, 0.0), what
    assert "non-finite" in out.stop_reason, out.stop_reason
    assert [e.level for e in out.events if "zero command" in e.text] == ["warning"]
    fine = LocalController().step(inputs(5.0, **_BAD_INPUTS[what](5.0, 0.0)) if what != "time" else inputs(5.0))
    assert fine.mode == MODE_DWA and fine.stop_reason is None, what        # the same input, finite: it drives


def test_a_non_finite_goal_from_a_track_stops_the_boat():
    """A plan whose intercept track reports a NaN position: the local goal would be NaN; the DWA
    fault reaches the controller's output as a stop."""
    plan = Stamped(0.0, PlanInput(2, np.array([[0.0, 0.0], [4.0, 0.0], [8.0, 0.0]]), (1, 2), (7,)))
    ctl = LocalController()
    bad = ctl.step(inputs(5.0, plan=plan, tracks=Stamped(5.0, {7: TrackInfo(7, (math.nan, 0.0), TRACK_CONFIRMED)})))
    assert bad.mode == MODE_STOPPED and (bad.v_mps, bad.w_radps) == (0.0, 0.0)
    assert "non-finite" in bad.stop_reason


@pytest.mark.parametrize("timeout", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("age_fraction", [0.0, 0.5, 0.99, 1.01, 3.0])
def test_odometry_older_than_the_timeout_stops_the_boat(timeout, age_fraction):
    ctl = LocalController(config(odom_timeout_s=timeout))
    out = ctl.step(inputs(10.0, odom=odom(10.0 - age_fraction * timeout)))
    stale = age_fraction > 1.0
    assert (out.mode == MODE_STOPPED) == stale
    if stale:
        assert (out.v_mps, out.w_radps) == (0.0, 0.0) and "odometry is stale" in out.stop_reason
        assert out.events[0].level == "warning"


@pytest.mark.parametrize("plan_timeout, age, stops", [(0.0, 1e5, False), (5.0, 4.9, False), (5.0, 5.1, True)])
def test_plan_older_than_the_plan_timeout_stops_the_boat(plan_timeout, age, stops):
    ctl = LocalController(config(plan_timeout_s=plan_timeout))
    out = ctl.step(inputs(age, odom=odom(age), plan=Stamped(0.0, LINE.value)))
    assert (out.mode == MODE_STOPPED) == stops
    assert not stops or "plan is stale" in out.stop_reason


def test_without_require_map_it_drives_without_a_map():
    out = LocalController(config(require_map=False)).step(inputs(0.0, distance_field=None))
    assert out.mode == MODE_DWA and out.v_mps > 0.0


def test_stop_events_are_throttled_on_the_input_clock():
    ctl = LocalController()
    times = [round(k * DT, 1) for k in range(125)]                   # 12.4 s of cycles without odometry
    logged = [t for t in times if ctl.step(inputs(t, odom=None)).events]
    assert logged == [0.0, 10.0]                                      # info: every 10 s
    ctl = LocalController()
    logged = [t for t in times if ctl.step(inputs(t, odom=odom(-5.0))).events]
    assert logged == [0.0, 5.0, 10.0]                                 # warning: every 5 s


def test_final_target_reached_holds_and_reports_the_segment_once():
    ctl = LocalController()
    at_target = odom(0.0, x=9.9, y=0.1)
    first = ctl.step(inputs(0.0, odom=at_target))
    assert first.mode == MODE_HOLDING and (first.v_mps, first.w_radps) == (0.0, 0.0)
    assert first.status.finished and first.stop_reason == "final target reached"
    assert [r.reason for r in first.replan] == [REPLAN_SEGMENT_DONE]
    assert any("final target reached: holding" in e.text for e in first.events)
    second = ctl.step(inputs(DT, odom=dataclasses.replace(at_target, t_s=DT)))
    assert second.mode == MODE_HOLDING and second.replan == ()
    assert not any("holding" in e.text for e in second.events if "zero command" not in e.text)


def _hold_gap(obstacles: ObstacleSet, xy, horizon_s: float, hull: float) -> float:
    t = np.linspace(0.0, horizon_s, 31)
    pos = obstacles.at(t)
    return float((np.hypot(pos[..., 0] - xy[0], pos[..., 1] - xy[1]) - obstacles.radius_m - hull).min())


@pytest.mark.parametrize("seed", range(4))
def test_a_threatened_hold_moves_out_of_the_way(seed):
    rng = np.random.default_rng(seed)
    ang = rng.uniform(-math.pi, math.pi)
    target = np.array([10.0, 0.0])
    # an obstacle 2 m away heading straight for the holding boat at 0.5 m/s
    start = target + 2.0 * np.array([math.cos(ang), math.sin(ang)])
    ob = ObstacleSet(start[None, :], (-0.5 * np.array([math.cos(ang), math.sin(ang)]))[None, :], np.array([0.3]))
    ctl = LocalController()
    s = ctl.config.dwa
    out = ctl.step(inputs(0.0, odom=odom(0.0, x=10.0, y=0.0, yaw=rng.uniform(-math.pi, math.pi)),
                          obstacles=Stamped(0.0, ob)))
    assert out.status.finished and out.mode == MODE_DWA
    assert any("moving obstacle is coming" in e.text for e in out.events)
    assert _hold_gap(ob, target, s.horizon_s, s.hull_radius_m) < ctl.config.node.hold_evade_margin_m
    best = out.dwa.rollouts.xy[out.dwa.best_index]                    # (T, 2)
    t = out.dwa.rollouts.t_s
    pos = ob.at(t)[:, 0, :]
    moving_gap = float((np.hypot(*(best - pos).T) - 0.3 - s.hull_radius_m).min())
    assert moving_gap > _hold_gap(ob, target, s.horizon_s, s.hull_radius_m) + 0.05
    # the same obstacle heading away: holding is safe
    away = ObstacleSet(start[None, :], -ob.vel, ob.radius_m)
    calm = LocalController()
    calm.step(inputs(0.0, odom=odom(0.0, x=10.0)))
    out = calm.step(inputs(DT, odom=odom(DT, x=10.0), obstacles=Stamped(DT, away)))
    assert out.mode == MODE_HOLDING and (out.v_mps, out.w_radps) == (0.0, 0.0)


@pytest.mark.parametrize("yaw, sign", [(math.pi / 2, -1.0), (-math.pi / 2, 1.0)])
def test_a_stuck_boat_rotates_towards_the_goal_and_asks_for_a_replan(yaw, sign):
    """The boat never moves (fed the same pose): after movement_time_allowance_s it is stuck."""
    ps = ProgressSettings()
    ctl = LocalController()
    outs = [ctl.step(inputs(t, odom=odom(t, yaw=yaw))) for t in np.round(np.arange(0.0, 14.0, DT), 1)]
    stuck = [k for k, o in enumerate(outs) if o.recovery_started == Recovery.ROTATE]
    assert len(stuck) == 1
    k = stuck[0]
    assert ps.movement_time_allowance_s < k * DT <= ps.movement_time_allowance_s + 2 * DT
    assert [r.reason for r in outs[k].replan] == [REPLAN_STUCK]
    assert all(REPLAN_STUCK not in [r.reason for r in o.replan] for o in outs[:k] + outs[k + 1:])
    n_rec = int(round(ps.recovery_duration_s / DT))
    rec = outs[k + 1:k + 1 + n_rec]
    assert all(o.mode == MODE_RECOVERY for o in rec[:-1])
    assert all(o.v_mps == 0.0 and o.w_radps == pytest.approx(sign * ps.recovery_yaw_rate_radps) for o in rec[:-1])
    assert outs[k + 1 + n_rec].mode == MODE_DWA


@pytest.mark.parametrize("interval", [1.0, 3.0])
def test_replan_requests_of_one_reason_are_rate_limited(interval):
    """Surrounded by closing obstacles every sample collides: blocked every cycle, a request
    every interval."""
    ctl = LocalController(config(replan_min_interval_s=interval))
    times = np.round(np.arange(0.0, 7.0, DT), 1)
    asked = [t for t in times
             if any(r.reason == REPLAN_BLOCKED for r in
                    ctl.step(inputs(t, odom=odom(t, x=5.0), obstacles=Stamped(t, RING))).replan)]
    expected, last = [], -math.inf
    for t in times:
        if t - last >= interval - 1e-9:
            expected.append(t)
            last = t
    assert asked == pytest.approx(expected)


def test_segment_done_requests_are_never_rate_limited():
    # two planned targets one step apart, each collected by the bin sensor in consecutive cycles
    path = [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [8.0, 0.0]]
    plan = Stamped(0.0, PlanInput(5, np.array(path), (1, 2, 3), (7, 8)))
    tracks = Stamped(0.0, {7: TrackInfo(7, (1.0, 0.0), TRACK_CONFIRMED), 8: TrackInfo(8, (2.0, 0.0), TRACK_CONFIRMED)})
    ctl = LocalController()
    ctl.step(inputs(0.0, plan=plan, tracks=tracks, odom=odom(0.0, x=0.9)))
    a = ctl.step(inputs(0.1, plan=plan, tracks=tracks, odom=odom(0.1, x=1.0),
                        collected=(CollectedEvent(0.05, (1.0, 0.0)),)))
    b = ctl.step(inputs(0.2, plan=plan, tracks=tracks, odom=odom(0.2, x=2.0),
                        collected=(CollectedEvent(0.15, (2.0, 0.0)),)))
    assert [r.reason for r in a.replan] == [REPLAN_SEGMENT_DONE] == [r.reason for r in b.replan]
    assert "track 7" in a.replan[0].detail and "track 8" in b.replan[0].detail
    assert b.status.index == 2 and b.status.is_final


def test_a_bin_event_while_stopped_is_kept_for_the_segments():
    path = [[0.0, 0.0], [2.0, 0.0], [8.0, 0.0]]
    plan = Stamped(0.0, PlanInput(2, np.array(path), (1, 2), (4,)))
    ctl = LocalController()
    assert ctl.step(inputs(0.0, plan=plan, odom=odom(0.0, x=1.0))).status.index == 0
    stopped = ctl.step(inputs(0.1, plan=plan, odom_rejected="non-finite pose",
                              collected=(CollectedEvent(0.1, (2.0, 0.0)),)))
    assert stopped.mode == MODE_STOPPED
    out = ctl.step(inputs(0.2, plan=plan, odom=odom(0.2, x=1.0)))
    assert [d.reason for d in out.status.done] == ["collected"] and out.status.index == 1


def test_a_new_plan_restarts_the_segments_once():
    ctl = LocalController()
    first = ctl.step(inputs(0.0))
    same = ctl.step(inputs(DT, odom=odom(DT)))
    other = ctl.step(inputs(2 * DT, odom=odom(2 * DT), plan=Stamped(0.2, PlanInput.from_path(2, [[0, 0], [0, 5]]))))
    assert first.new_plan and not same.new_plan and other.new_plan
    assert any("following plan 2" in e.text for e in other.events)
    assert other.status.key_xy.tolist() == [0.0, 5.0]


@pytest.mark.parametrize("seed", range(5))
def test_the_window_starts_from_the_surge_through_the_water(seed):
    """tolerance 0: the measured surge, i.e. the ground velocity minus the current along the bow."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-math.pi, math.pi)
    ground = rng.uniform(-0.5, 0.5, 2)                       # map ENU [m/s]
    cur = rng.uniform(-0.2, 0.2, 2)
    c, s = math.cos(yaw), math.sin(yaw)
    body = (c * ground[0] + s * ground[1], -s * ground[0] + c * ground[1])
    expected = float(np.dot(ground - cur, [c, s]))
    ctl = LocalController(config(surge_model_tolerance_mps=0.0))
    out = ctl.step(inputs(0.0, odom=odom(0.0, yaw=yaw, vx=body[0], vy=body[1]), current=Stamped(0.0, cur)))
    assert out.state.v == pytest.approx(expected, abs=1e-12)
    # a stale current estimate (older than flow_timeout_s) counts as none
    stale = LocalController(config(surge_model_tolerance_mps=0.0, flow_timeout_s=1.0))
    out = stale.step(inputs(5.0, odom=odom(5.0, yaw=yaw, vx=body[0], vy=body[1]), current=Stamped(0.0, cur)))
    assert out.state.v == pytest.approx(float(np.dot(ground, [c, s])), abs=1e-12)


def test_the_surge_model_follows_the_command_within_the_tolerance():
    ctl = LocalController()
    a = ctl.config.dwa.max_accel_mps2
    first = ctl.step(inputs(0.0))
    # the boat reports no speed yet (within 0.3 m/s of the model): the model's ramp to the command
    second = ctl.step(inputs(DT, odom=odom(DT)))
    assert second.state.v == pytest.approx(min(first.v_mps, a * DT))
    # a measurement far off the model wins
    far = ctl.step(inputs(2 * DT, odom=odom(2 * DT, vx=0.7)))
    assert far.state.v == pytest.approx(0.7)


def test_configure_keeps_the_mission_and_uses_the_new_settings():
    path = [[0.0, 0.0], [2.0, 0.0], [8.0, 0.0]]
    plan = Stamped(0.0, PlanInput(2, np.array(path), (1, 2), (4,)))
    ctl = LocalController()
    ctl.step(inputs(0.0, plan=plan, odom=odom(0.0, x=1.9), collected=(CollectedEvent(0.0, (2.0, 0.0)),)))
    slow = dataclasses.replace(ctl.config, dwa=dataclasses.replace(ctl.config.dwa, max_speed_mps=0.3))
    ctl.configure(slow)
    out = ctl.step(inputs(0.1, plan=plan, odom=odom(0.1, x=1.9, vx=0.3)))
    assert not out.new_plan and out.status.index == 1
    assert out.v_mps <= 0.3 + 1e-12


def test_bad_critic_settings_are_refused():
    with pytest.raises(ValueError, match="critics"):
        ControllerConfig(critics={"nope": ProgressSettings()})
    with pytest.raises(ValueError, match="critics"):
        ControllerConfig(critics={"apf": ProgressSettings()})


def test_a_meeting_due_later_holds_the_boat_back_and_says_so():
    """Planned meeting 4 m ahead, not before t = 20 s: the command stays within what gets the boat
    there on time (0.25 m/s floor), the log says why, throttled on the input clock; once due the
    boat goes at full speed."""
    path = np.array([[0.0, 0.0], [4.0, 0.0], [8.0, 0.0]])
    plan = Stamped(0.0, PlanInput(2, path, (1, 2), (7,), (20.0,)))
    ctl = LocalController()
    times = np.round(np.arange(0.0, 12.0, DT), 1)
    outs, on_time, x, v = [], [], 0.0, 0.0
    for t in times:                                  # a boat that does what it is told
        out = ctl.step(inputs(t, plan=plan, odom=odom(t, x=x, vx=v)))
        outs.append(out)
        on_time.append(max(0.25, (4.0 - x) / (20.0 - t)))
        v, x = out.v_mps, x + out.v_mps * DT
    assert all(o.mode == MODE_DWA for o in outs)
    assert all(o.v_mps <= c + 1e-9 for o, c in zip(outs, on_time))
    assert max(o.v_mps for o in outs) > 0.2                              # it does move on
    said = [t for o, t in zip(outs, times) for e in o.events if "holding back" in e.text]
    assert said and said[0] == 0.0 and all(b - a >= 5.0 - 1e-9 for a, b in zip(said, said[1:]))
    late = LocalController().step(inputs(20.0, plan=plan, odom=odom(20.0, x=1.0, vx=0.8)))
    assert late.status.speed_cap_mps is None and late.v_mps > 0.7


@pytest.mark.parametrize("behind_m, held", [(1.6, False), (4.0, True)])
def test_no_holding_back_while_a_moving_obstacle_comes_at_the_boat(behind_m, held):
    """The meeting above, an obstacle (r 0.3 m) coming up from behind at 0.4 m/s: 1.6 m behind it
    would be within hold_back_clearance_m (1 m) of a boat staying put inside the 3 s horizon, so
    the DWA keeps its full speed to keep away; 4 m behind it would not (the boat holds back)."""
    path = np.array([[0.0, 0.0], [4.0, 0.0], [8.0, 0.0]])
    plan = Stamped(0.0, PlanInput(2, path, (1, 2), (7,), (20.0,)))
    ob = ObstacleSet(np.array([[-behind_m, 0.0]]), np.array([[0.4, 0.0]]), np.array([0.3]))
    out = LocalController().step(inputs(0.0, plan=plan, odom=odom(0.0, vx=0.25), obstacles=Stamped(0.0, ob)))
    assert out.mode == MODE_DWA and out.status.hold_back_cap_mps == pytest.approx(0.25)
    assert any("holding back" in e.text for e in out.events) is held
    assert (out.dwa.window.v_max <= 0.25 + 1e-9) is held
