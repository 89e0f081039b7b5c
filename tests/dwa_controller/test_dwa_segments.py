"""Segment manager, progress / oscillation checks, recovery and the staleness guard (pure)."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from dwa_controller.progress import (OscillationChecker, ProgressChecker, ProgressSettings,
                                     Recovery, stale_reason)
from dwa_controller.segments import (TRACK_COLLECTED, TRACK_CONFIRMED, TRACK_LOST, CollectedEvent,
                                     PlanInput, SegmentManager, SegmentSettings, TrackInfo,
                                     point_at, project_on_polyline)

# start (0, 0) -> intercept of track 7 at (4, 0) -> intercept of track 9 at (4, 4) -> final (8, 4)
PATH = np.array([[0, 0], [2, 0], [4, 0], [4, 2], [4, 4], [6, 4], [8, 4]], dtype=float)
PLAN = PlanInput(3, PATH, (2, 4, 6), (7, 9))
SET = SegmentSettings(arrive_radius_m=0.4, homing_radius_m=1.5, homing_speed_mps=0.4, lookahead_m=1.0,
                      collect_match_radius_m=1.0, final_decel_mps2=0.4, min_approach_speed_mps=0.15)


def manager() -> SegmentManager:
    m = SegmentManager(SET)
    assert m.set_plan(PLAN)
    return m


def tracks(**status_xy) -> dict:
    out = {}
    for name, (st, xy) in status_xy.items():
        tid = int(name[1:])
        out[tid] = TrackInfo(tid, xy, st)
    return out


def test_first_segment_follows_the_path_with_a_lookahead():
    m = manager()
    s = m.update((0.5, 0.1), 0.0)
    assert s.active and not s.finished and s.index == 0 and s.track_id == 7 and not s.is_final
    assert s.key_xy.tolist() == [4.0, 0.0]
    assert s.goal_xy == pytest.approx([1.5, 0.0])            # projection 0.5 + lookahead 1.0
    assert not s.homing and s.speed_cap_mps is None
    assert s.path_xy[0] == pytest.approx([0.5, 0.0]) and s.path_xy[-1].tolist() == [4.0, 0.0]
    # progress never goes backwards, even when the boat does
    s = m.update((1.8, 0.0), 1.0)
    assert s.goal_xy == pytest.approx([2.8, 0.0])
    s = m.update((1.0, 0.0), 2.0)
    assert s.goal_xy == pytest.approx([2.8, 0.0])


def test_homing_on_the_tracked_floater_near_the_target():
    m = manager()
    tr = tracks(t7=(TRACK_CONFIRMED, (4.3, 0.6)), t9=(TRACK_CONFIRMED, (4.0, 4.0)))
    s = m.update((3.2, 0.2), 0.0, tr)
    assert s.homing and s.index == 0
    assert s.goal_xy.tolist() == [4.3, 0.6]                   # the floater, not the intercept
    assert s.speed_cap_mps == pytest.approx(0.4)
    assert s.path_xy is None
    far = manager().update((0.5, 0.0), 0.0, tr)
    assert not far.homing


def test_collected_event_near_the_target_completes_the_segment():
    m = manager()
    tr = tracks(t7=(TRACK_CONFIRMED, (4.3, 0.6)), t9=(TRACK_CONFIRMED, (4.0, 4.0)))
    m.update((3.2, 0.2), 1.0, tr)
    # a collection far from the target (another floater) does not count
    s = m.update((3.4, 0.3), 2.0, tr, [CollectedEvent(2.0, (1.0, 3.0))])
    assert s.index == 0 and not s.done
    s = m.update((4.2, 0.5), 3.0, tr, [CollectedEvent(3.0, (4.25, 0.55))])
    assert [(d.index, d.track_id, d.reason) for d in s.done] == [(0, 7, "collected")]
    assert s.index == 1 and s.track_id == 9 and s.key_xy.tolist() == [4.0, 4.0]


def test_events_before_the_segment_started_are_ignored():
    m = manager()
    m.update((0.0, 0.0), 10.0)
    s = m.update((3.0, 0.0), 11.0, None, [CollectedEvent(5.0, (4.0, 0.0))])
    assert s.index == 0


@pytest.mark.parametrize("status,reason", [(TRACK_COLLECTED, "track_collected"), (TRACK_LOST, "track_lost")])
def test_track_status_completes_the_segment(status, reason):
    m = manager()
    s = m.update((1.0, 0.0), 0.0, tracks(t7=(status, (4.0, 0.0)), t9=(TRACK_CONFIRMED, (4.0, 4.0))))
    assert [d.reason for d in s.done] == [reason] and s.index == 1


def test_missing_track_skips_and_no_tracks_reaches_the_intercept():
    m = manager()
    s = m.update((1.0, 0.0), 0.0, tracks(t9=(TRACK_CONFIRMED, (4.0, 4.0))))
    assert [d.reason for d in s.done] == ["track_lost"]
    m = manager()
    assert m.update((3.0, 0.0), 0.0, None).index == 0           # no track list: keep going
    s = m.update((3.8, 0.1), 1.0, None)
    assert [d.reason for d in s.done] == ["intercept_reached"] and s.index == 1


def test_homing_timeout_gives_the_floater_up():
    m = manager()
    tr = tracks(t7=(TRACK_CONFIRMED, (4.3, 0.6)), t9=(TRACK_CONFIRMED, (4.0, 4.0)))
    assert m.update((3.5, 0.0), 0.0, tr).homing
    assert m.update((3.6, 0.0), SET.homing_timeout_s - 1.0, tr).index == 0
    s = m.update((3.6, 0.0), SET.homing_timeout_s + 0.5, tr)
    assert [d.reason for d in s.done] == ["homing_timeout"]


def test_final_segment_slows_down_and_finishes_then_holds():
    m = SegmentManager(SET)
    m.set_plan(PlanInput(1, np.array([[0.0, 0.0], [5.0, 0.0]]), (1,), ()))
    s = m.update((1.0, 0.0), 0.0)
    assert s.is_final and s.track_id is None
    assert s.speed_cap_mps == pytest.approx(math.sqrt(2 * 0.4 * 4.0))
    s = m.update((4.5, 0.0), 1.0)
    assert s.speed_cap_mps == pytest.approx(math.sqrt(2 * 0.4 * 0.5))
    floor = SegmentManager(SegmentSettings(min_approach_speed_mps=0.7, final_decel_mps2=0.4))
    floor.set_plan(PlanInput(1, np.array([[0.0, 0.0], [5.0, 0.0]]), (1,), ()))
    assert floor.update((4.5, 0.0), 1.0).speed_cap_mps == pytest.approx(0.7)
    s = m.update((4.7, 0.1), 2.0)
    assert s.finished and [d.reason for d in s.done] == ["arrived"]
    s = m.update((5.0, 0.7), 3.0)                  # stays finished (hold) within station keeping
    assert s.finished and not s.done


def test_a_new_plan_id_resets_and_the_same_one_does_not():
    m = manager()
    m.update((1.0, 0.0), 0.0, tracks(t7=(TRACK_COLLECTED, (4.0, 0.0)), t9=(TRACK_CONFIRMED, (4, 4))))
    assert m.index == 1
    assert not m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9)))
    assert m.index == 1
    assert m.set_plan(PlanInput(4, PATH, (2, 4, 6), (7, 9)))
    assert m.index == 0 and not m.finished


@pytest.mark.parametrize("other", [
    PlanInput(3, PATH + 0.5, (2, 4, 6), (7, 9)),                 # another path
    PlanInput(3, PATH, (2, 6), (9,)),                            # other key nodes and targets
    PlanInput(3, PATH, (2, 4, 6), (9, 7))])                      # the targets in another order
def test_the_same_plan_id_with_another_plan_resets(other):
    """A restarted planner numbers its plans from 1 again: its plan with an id the controller
    follows already is still a new plan when it differs."""
    m = manager()
    m.update((1.0, 0.0), 0.0, tracks(t7=(TRACK_COLLECTED, (4.0, 0.0)), t9=(TRACK_CONFIRMED, (4, 4))))
    assert m.index == 1
    assert m.set_plan(other) and m.index == 0 and m.plan is other


def test_a_controller_started_mid_mission_resumes_at_the_first_target_left():
    """A restarted controller gets the latched plan from its start: the targets collected before
    its restart (COLLECTED in the track list) or gone (LOST, no longer listed) are passed at the
    first cycle, the boat heads for the first one left, never back to the start of the plan."""
    m = manager()
    s = m.update((4.1, 3.0), 50.0, tracks(t7=(TRACK_COLLECTED, (4.0, 0.0)), t9=(TRACK_CONFIRMED, (4.0, 4.2))))
    assert s.index == 1 and s.track_id == 9 and [d.reason for d in s.done] == ["track_collected"]
    gone = manager()
    s = gone.update((7.0, 4.0), 90.0, tracks(t9=(TRACK_LOST, (4.0, 4.2))))
    assert s.index == 2 and s.is_final and [d.reason for d in s.done] == ["track_lost", "track_lost"]


def test_no_plan_is_inactive():
    s = SegmentManager(SET).update((0.0, 0.0), 0.0)
    assert not s.active and s.goal_xy is None


@pytest.mark.parametrize("kw", [
    {"path_xy": np.zeros((0, 2))}, {"path_xy": np.array([[0.0, math.nan]])},
    {"key_node_indices": ()}, {"key_node_indices": (5,)}, {"key_node_indices": (1, 0)},
    {"target_track_ids": (1,)},
])
def test_plan_input_validation(kw):
    base = dict(plan_id=1, path_xy=np.array([[0.0, 0.0], [1.0, 0.0]]), key_node_indices=(1,),
                target_track_ids=())
    base.update(kw)
    with pytest.raises(ValueError):
        PlanInput(**base)


def test_polyline_projection_and_point_at():
    p = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    s = np.array([0.0, 2.0, 4.0])
    assert project_on_polyline(p, s, np.array([1.0, 0.5])) == pytest.approx(1.0)
    assert project_on_polyline(p, s, np.array([2.5, 1.5])) == pytest.approx(3.5)
    # restricted to s >= 3: the nearest allowed point
    assert project_on_polyline(p, s, np.array([1.0, 0.5]), s_min=3.0) == pytest.approx(3.0)
    assert point_at(p, s, 3.0).tolist() == [2.0, 1.0]
    assert point_at(p, s, 99.0).tolist() == [2.0, 2.0]


# --- progress / oscillation / recovery --------------------------------------------------------

P = ProgressSettings(required_movement_radius_m=0.5, movement_time_allowance_s=5.0,
                     oscillation_window_s=4.0, oscillation_max_flips=4,
                     oscillation_min_yaw_rate_radps=0.2, recovery_duration_s=2.0,
                     recovery_yaw_rate_radps=0.5)


def test_progress_checker_flags_a_boat_that_does_not_move():
    c = ProgressChecker(P)
    flags = [c.check((0.005 * k, 0.0), 0.1 * k) for k in range(80)]   # creeping at 0.05 m/s
    assert not any(flags[:50]) and any(flags)
    first = flags.index(True)
    assert 0.1 * first == pytest.approx(5.1, abs=0.15)


def test_progress_checker_is_quiet_while_moving():
    c = ProgressChecker(P)
    assert not any(c.check((0.3 * k * 0.1, 0.0), 0.1 * k) for k in range(300))


def test_oscillation_checker():
    c = OscillationChecker(P)
    flips = [c.add(0.5 * k, 0.5 if k % 2 else -0.5) for k in range(12)]
    assert any(flips)
    steady = OscillationChecker(P)
    assert not any(steady.add(0.1 * k, 0.3 + 0.05 * math.sin(k)) for k in range(200))
    small = OscillationChecker(P)                                   # below the yaw-rate floor
    assert not any(small.add(0.5 * k, 0.1 if k % 2 else -0.1) for k in range(40))


def test_recovery_rotates_towards_the_goal_then_ends():
    r = Recovery(P)
    r.start(Recovery.ROTATE, 10.0)
    v, w = r.command(10.5, (0.0, 0.0), 0.0, (0.0, -3.0))           # goal to the right
    assert v == 0.0 and w == pytest.approx(-0.5)
    assert r.command(10.5, (0.0, 0.0), -math.pi / 2, (0.0, -3.0)) == (0.0, 0.0)   # aligned
    assert r.active(11.9) and not r.active(12.1)
    r.start(Recovery.STOP, 20.0)
    assert r.command(20.1, (0.0, 0.0), 0.0, (5.0, 5.0)) == (0.0, 0.0)
    with pytest.raises(ValueError):
        r.start("dance", 0.0)


@pytest.mark.parametrize("stamp,now,timeout,stale", [
    (None, 5.0, 0.5, True), (4.6, 5.0, 0.5, False), (4.4, 5.0, 0.5, True),
    (0.0, 1e6, 0.0, False), (math.nan, 5.0, 0.5, True),
    (5.9, 5.0, 0.5, False), (6.1, 5.0, 0.5, True), (1e6, 5.0, 0.0, True)])    # future beyond 1 s: stale
def test_stale_reason(stamp, now, timeout, stale):
    assert (stale_reason("odometry", stamp, now, timeout) is not None) == stale


def test_station_keeping_after_arrival():
    m = SegmentManager(SET)
    m.set_plan(PlanInput(1, np.array([[0.0, 0.0], [5.0, 0.0]]), (1,), ()))
    assert m.update((4.8, 0.0), 0.0).finished
    # drifting inside the station-keeping radius: keep holding
    assert m.update((5.0, 0.8), 5.0).finished
    # pushed beyond it: the final segment re-opens, straight back to the target, no new event
    s = m.update((5.0, 1.2), 9.0)
    assert not s.finished and s.is_final and not s.done
    assert s.key_xy.tolist() == [5.0, 0.0] and s.goal_xy == pytest.approx([5.0, 0.2])   # 1 m lookahead
    s = m.update((5.0, 0.3), 12.0)
    assert s.finished and not s.done
    off = SegmentManager(SegmentSettings(station_keep_radius_m=0.0))
    off.set_plan(PlanInput(1, np.array([[0.0, 0.0], [5.0, 0.0]]), (1,), ()))
    off.update((4.8, 0.0), 0.0)
    assert off.update((5.0, 9.0), 60.0).finished


# --- added for missions: line of sight to the local goal, a drifting floater, mission progress --

def test_lookahead_goal_stays_in_sight_around_a_reef_corner():
    # the path turns a corner around a reef at (2..4, 1..3); from the boat at (2.5, 0.2), 3 m
    # ahead along the path lies behind the reef. The goal is pulled back until the boat sees it.
    from dwa_controller.costmap import build_distance_field
    field = build_distance_field([(-5, -5), (10, -5), (10, 10), (-5, 10)], [[(2.0, 1.0), (4.0, 1.0), (4.0, 3.0), (2.0, 3.0)]])
    path = np.array([[0.0, 0.0], [4.7, 0.0], [4.7, 4.0], [0.0, 4.0]])
    m = SegmentManager(SegmentSettings(lookahead_m=3.0, lookahead_step_m=0.25, sight_clearance_m=0.5))
    m.set_plan(PlanInput.from_path(1, path))
    blind = SegmentManager(SegmentSettings(lookahead_m=3.0))
    blind.set_plan(PlanInput.from_path(1, path))
    boat = np.array([2.5, 0.2])
    see = field.line_of_sight(0.5)
    s = m.update(boat, 0.0, line_free=see)
    b = blind.update(boat, 0.0)
    assert b.goal_xy == pytest.approx([4.7, 0.8])             # 3 m on: behind the reef's corner
    assert not see(boat, b.goal_xy)
    assert see(boat, s.goal_xy)
    assert s.goal_xy[1] == pytest.approx(0.0, abs=1e-9) or s.goal_xy[0] == pytest.approx(4.7)
    assert 1.0 < float(np.hypot(*(s.goal_xy - boat))) < 3.0    # still ahead, not at the boat
    # past the corner the full lookahead is in sight again
    s2 = m.update(np.array([4.7, 0.3]), 1.0, line_free=see)
    assert s2.goal_xy == pytest.approx([4.7, 3.3], abs=1e-6)


def test_homing_passes_the_floater_drift_and_measures_progress_by_distance():
    m = manager()
    tr = {7: TrackInfo(7, (4.3, 0.6), TRACK_CONFIRMED, (0.0, 0.1)), 9: TrackInfo(9, (4.0, 4.0), TRACK_CONFIRMED)}
    s = m.update((3.2, 0.2), 0.0, tr)
    assert s.homing and s.goal_velocity_mps == (0.0, 0.1)
    assert s.progress_m == pytest.approx(-math.hypot(1.1, 0.4))
    far = manager().update((0.5, 0.1), 0.0, tr)
    assert not far.homing and far.goal_velocity_mps is None
    assert far.progress_m == pytest.approx(0.5)               # arc length along the segment


def test_progress_checker_drifting_with_the_current_is_no_progress():
    # the boat moves 0.1 m/s over ground (the current carries it) but its mission progress stays
    c = ProgressChecker(P)
    flags = [c.check((0.0, 0.01 * k), 0.1 * k, progress_m=-1.0, phase=(0, True)) for k in range(80)]
    assert any(flags) and 0.1 * flags.index(True) == pytest.approx(5.1, abs=0.15)
    # gaining on the floater 0.15 m/s is progress
    c = ProgressChecker(P)
    assert not any(c.check((0.0, 0.0), 0.1 * k, progress_m=-3.0 + 0.015 * k, phase=(0, True)) for k in range(150))
    # a new phase (segment, homing) restarts the baseline
    c = ProgressChecker(P)
    assert not any(c.check((0.0, 0.0), 0.1 * k, progress_m=0.0, phase=(k // 40, False)) for k in range(160))


# --- holding back for a meeting's not-before time -----------------------------------------------

@pytest.mark.parametrize("t_s,not_before,cap,left", [
    (0.0, 7.0, 0.5, 7.0),          # 3.5 m left along the segment in 7 s: 0.5 m/s
    (2.0, 9.0, 0.5, 7.0),
    (0.0, 70.0, 0.25, 70.0),       # never below hold_back_min_speed_mps
    (0.0, 2.0, 1.75, 2.0),         # late already: the cap does not bind (above any top speed)
    (7.0, 7.0, None, None),        # due: no hold back
    (9.0, 7.0, None, None)])
def test_a_meeting_not_to_be_reached_early_caps_the_speed_to_get_there_on_time(t_s, not_before, cap, left):
    m = SegmentManager(SET)
    m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (not_before, None)))
    s = m.update((0.5, 0.0), t_s)
    assert not s.homing and s.index == 0 and s.speed_cap_mps is None      # the controller applies it
    assert s.hold_back_cap_mps == (None if cap is None else pytest.approx(cap))
    assert s.held_back_s == (None if left is None else pytest.approx(left))


def test_holding_back_while_homing_aims_at_the_floater_and_keeps_the_homing_cap():
    m = SegmentManager(SET)                     # homing_speed_mps 0.4
    m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (20.0, None)))
    tr = tracks(t7=(TRACK_CONFIRMED, (4.0, 0.0)), t9=(TRACK_CONFIRMED, (4.0, 4.0)))
    s = m.update((3.0, 0.0), 10.0, tr)          # 1 m from the floater, due in 10 s
    assert s.homing and s.speed_cap_mps == pytest.approx(0.4)
    assert s.hold_back_cap_mps == pytest.approx(0.25) and s.held_back_s == pytest.approx(10.0)
    s = m.update((3.0, 0.0), 19.0, tr)          # due in 1 s: 1 m/s would do (the homing cap binds)
    assert s.hold_back_cap_mps == pytest.approx(1.0)


def test_only_the_meeting_with_a_not_before_time_is_held_back_and_never_when_off():
    m = SegmentManager(SET)
    m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (None, 30.0)))
    assert m.update((0.5, 0.0), 0.0).hold_back_cap_mps is None        # segment 0: any time
    m.update((4.0, 0.0), 1.0, collected=[CollectedEvent(1.0, (4.0, 0.0))])
    s = m.update((4.0, 0.5), 1.0)
    assert s.index == 1 and s.hold_back_cap_mps == pytest.approx(0.25)   # 3.5 m in 29 s: the floor
    off = SegmentManager(dataclasses.replace(SET, hold_back=False))
    off.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (30.0, None)))
    s = off.update((0.5, 0.0), 0.0)
    assert s.hold_back_cap_mps is None and s.held_back_s is None


def test_another_not_before_time_is_another_plan():
    m = SegmentManager(SET)
    assert m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (5.0, None)))
    assert not m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (5.0, None)))
    assert m.set_plan(PlanInput(3, PATH, (2, 4, 6), (7, 9), (6.0, None)))


@pytest.mark.parametrize("not_before", [(1.0,), (1.0, 2.0, 3.0), (math.inf, None), (math.nan, None)])
def test_not_before_times_are_checked(not_before):
    with pytest.raises(ValueError, match="not_before_s"):
        PlanInput(3, PATH, (2, 4, 6), (7, 9), not_before)


def test_hold_back_settings_are_checked():
    with pytest.raises(ValueError, match="hold_back_min_speed_mps"):
        SegmentSettings(hold_back_min_speed_mps=0.0)
    with pytest.raises(ValueError, match="hold_back_clearance_m"):
        SegmentSettings(hold_back_clearance_m=-0.1)
