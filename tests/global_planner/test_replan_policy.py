"""ReplanPolicy: when the planner plans (pure; the planner node and the closed-loop harness call
the same step and plan_landed)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from drift_predictor.query import PredictionQuery, TrackPrediction
from global_planner.planner import STATUS_PLANNED, STATUS_SKIPPED, MissionPlan, PlannedTarget
from global_planner.replan import (RETRY_FAILED, TARGETS_CHANGED_WHILE_PLANNING, PlannerNodeSettings,
                                   ReplanInputs, ReplanPolicy, collected_reason, controller_reason,
                                   point_to_polyline_distance)

FINAL = (10.0, 0.0)
SETTINGS = PlannerNodeSettings(final_targets_xy=FINAL)
BOAT = np.array([0.0, 0.0])


def plan(targets=(), path=((0.0, 0.0), (10.0, 0.0)), success=True) -> MissionPlan:
    p = np.asarray(path, dtype=float)
    n_planned = sum(1 for t in targets if t.status == STATUS_PLANNED)
    return MissionPlan(success=success, path=p, key_node_indices=tuple(range(1, n_planned + 1)) + (len(p) - 1,),
                       targets=tuple(targets), final_xy=np.asarray(FINAL), eta_final_s=20.0, iterations=1,
                       node_count=1, planning_time_s=0.1, failure_reason="" if success else "no path")


def target(tid: int, xy, t_s: float, status=STATUS_PLANNED) -> PlannedTarget:
    return PlannedTarget(tid, status, np.asarray(xy, dtype=float), t_s, 0.1, intercept_t_s=t_s)


def static_query(positions: dict[int, tuple[float, float]]) -> PredictionQuery:
    return PredictionQuery([TrackPrediction(tid, np.array([0.0]), np.array([xy], dtype=float), np.eye(2)[None] * 1e-4)
                            for tid, xy in positions.items()])


def step(policy, t, boat=BOAT, ids=(), query=None, map_ready=True, **kw):
    return policy.step(ReplanInputs(t, None if boat is None else np.asarray(boat, dtype=float), map_ready,
                                    tuple(ids), query, **kw))


def planned(policy, t, ids=(), p=None, **kw):
    """A cycle that must plan; the plan lands at once."""
    d = step(policy, t, ids=ids, **kw)
    assert d.plan, d
    landed = policy.plan_landed(plan() if p is None else p, t, d.target_ids, ids)
    return d, landed


@pytest.mark.parametrize("kw", [dict(map_ready=False), dict(boat=None), dict(now_nan=True)])
def test_no_plan_without_a_map_odometry_or_a_clock(kw):
    kw = dict(kw)
    now = math.nan if kw.pop("now_nan", False) else 10.0
    d = step(ReplanPolicy(SETTINGS), now, ids=(1,), query=static_query({1: (5.0, 1.0)}), map_changed=True, **kw)
    assert not d.plan


def test_no_final_targets_is_a_warning_not_a_plan():
    d = step(ReplanPolicy(PlannerNodeSettings()), 10.0, ids=(1,))
    assert not d.plan and "final_targets_xy" in d.warning


@pytest.mark.parametrize("wait", [0.0, 5.0, 12.0])
@pytest.mark.parametrize("t", [0.0, 4.9, 5.0, 11.9, 12.0])
def test_the_first_plan_waits_for_a_confirmed_target_or_first_plan_wait_s(wait, t):
    policy = ReplanPolicy(PlannerNodeSettings(final_targets_xy=FINAL, first_plan_wait_s=wait))
    d = step(policy, t)
    assert d.plan == (t >= wait)
    if d.plan:
        assert d.reason == "first plan" and tuple(d.final_xy) == FINAL and d.target_ids == ()
    # a confirmed target: at once
    d = step(ReplanPolicy(PlannerNodeSettings(final_targets_xy=FINAL, first_plan_wait_s=wait)), t, ids=(3,))
    assert d.plan and d.target_ids == (3,)


@pytest.mark.parametrize("interval", [0.5, 2.0, 5.0])
def test_noted_reasons_wait_for_the_min_interval_and_stay_pending(interval):
    policy = ReplanPolicy(PlannerNodeSettings(final_targets_xy=FINAL, replan_min_interval_s=interval))
    planned(policy, 10.0)
    early = step(policy, 10.0 + 0.4 * interval, events=(collected_reason(1),))
    assert not early.plan and policy.pending == (collected_reason(1),)
    assert not step(policy, 10.0 + 0.9 * interval).plan
    d = step(policy, 10.0 + interval, events=(controller_reason("stuck", "moved < 0.5 m"),))
    assert d.plan and d.reason == "floater collected (total 1); controller: stuck moved < 0.5 m"
    assert policy.pending == ()


def test_a_new_map_is_urgent_unless_the_last_attempt_failed():
    policy = ReplanPolicy(SETTINGS)
    planned(policy, 10.0)
    d = step(policy, 10.25, map_changed=True)
    assert d.plan and d.reason.startswith("water map")
    policy.plan_landed(plan(success=False), 10.25, (), ())
    assert RETRY_FAILED in policy.pending
    assert not step(policy, 10.5, map_changed=True).plan            # a failed attempt: wait the interval
    d = step(policy, 10.25 + SETTINGS.replan_min_interval_s)
    assert d.plan and RETRY_FAILED in d.reason


def test_a_failed_or_raising_planner_is_retried_after_the_interval():
    policy = ReplanPolicy(SETTINGS)
    d = step(policy, 10.0, ids=(1,))
    landed = policy.plan_landed(RuntimeError("boom"), 10.0, d.target_ids, (1,))
    assert not landed.accepted and "boom" in landed.error and policy.plan is None and policy.plan_id == 0
    assert not step(policy, 11.0, ids=(1,)).plan
    d = step(policy, 12.0, ids=(1,))
    assert d.plan and "first plan" in d.reason and RETRY_FAILED in d.reason


def test_plan_ids_count_accepted_plans_only():
    policy = ReplanPolicy(SETTINGS)
    assert planned(policy, 10.0)[1].plan_id == 1
    d = step(policy, 12.0, events=("x",))
    assert not policy.plan_landed(plan(success=False), 12.0, d.target_ids, ()).accepted and policy.plan_id == 1
    d = step(policy, 14.0)
    landed = policy.plan_landed(plan(), 14.0, d.target_ids, ())
    assert landed.accepted and landed.plan_id == 2 == policy.plan_id


def test_targets_changing_while_planning_replan_at_once():
    policy = ReplanPolicy(SETTINGS)
    d = step(policy, 10.0, ids=(1, 2), query=static_query({1: (3.0, 0.0), 2: (6.0, 0.0)}))
    p = plan([target(1, (3.0, 0.0), 14.0), target(2, (6.0, 0.0), 18.0)], path=((0, 0), (3, 0), (6, 0), (10, 0)))
    landed = policy.plan_landed(p, 10.0, d.target_ids, (2,))        # 1 was collected meanwhile
    assert landed.accepted and policy.plan is p
    d = step(policy, 10.25, ids=(2,), query=static_query({2: (6.0, 0.0)}))
    assert d.plan and TARGETS_CHANGED_WHILE_PLANNING in d.reason and "confirmed tracks changed" in d.reason


def test_a_changed_target_set_replans():
    policy = ReplanPolicy(SETTINGS)
    q = static_query({1: (5.0, 0.0)})
    planned(policy, 10.0, ids=(1,), query=q, p=plan([target(1, (5.0, 0.0), 16.0)], path=((0, 0), (5, 0), (10, 0))))
    assert not step(policy, 12.0, ids=(1,), query=q).plan
    d = step(policy, 12.25, ids=(1, 4), query=static_query({1: (5.0, 0.0), 4: (2.0, 2.0)}))
    assert d.plan and d.reason == "confirmed tracks changed"


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("shift_fraction", [0.5, 0.99, 1.01, 2.0])
def test_an_intercept_the_prediction_moved_replans(seed, shift_fraction):
    rng = np.random.default_rng(seed)
    threshold = SETTINGS.replan_intercept_shift_m
    ic = np.array([5.0, 0.5])
    ang = rng.uniform(-math.pi, math.pi)
    moved = ic + shift_fraction * threshold * np.array([math.cos(ang), math.sin(ang)])
    policy = ReplanPolicy(SETTINGS)
    planned(policy, 10.0, ids=(1,), query=static_query({1: tuple(ic)}),
            p=plan([target(1, ic, 16.0)], path=((0, 0), tuple(ic), (10, 0))))
    d = step(policy, 13.0, ids=(1,), query=static_query({1: tuple(moved)}))
    assert d.plan == (shift_fraction > 1.0)
    if d.plan:
        assert d.reason.startswith("intercept of track 1 moved")


def test_an_intercept_time_already_past_is_no_reason():
    """The boat is late: the floater has drifted on from the meeting place (the prediction starts
    now), which says nothing new about the prediction."""
    policy = ReplanPolicy(SETTINGS)
    ic = np.array([5.0, 0.5])
    drifting = PredictionQuery([TrackPrediction(1, np.array([20.0, 40.0]), np.array([[5.0, 2.5], [5.0, 4.5]]),
                                                np.broadcast_to(np.eye(2) * 1e-4, (2, 2, 2)))])
    planned(policy, 10.0, ids=(1,), query=static_query({1: tuple(ic)}),
            p=plan([target(1, ic, 16.0)], path=((0, 0), tuple(ic), (10, 0))))
    assert not step(policy, 20.0, boat=(4.0, 0.4), ids=(1,), query=drifting).plan
    # ahead of the boat the same prediction is a reason
    late = ReplanPolicy(SETTINGS)
    planned(late, 10.0, ids=(1,), query=static_query({1: tuple(ic)}),
            p=plan([target(1, ic, 30.0)], path=((0, 0), tuple(ic), (10, 0))))
    d = step(late, 20.0, boat=(4.0, 0.4), ids=(1,), query=drifting)
    assert d.plan and d.reason == "intercept of track 1 moved 3.00 m"


@pytest.mark.parametrize("retry", [0.0, 5.0])
def test_a_skipped_target_is_retried_every_retry_skipped_s(retry):
    policy = ReplanPolicy(PlannerNodeSettings(final_targets_xy=FINAL, retry_skipped_s=retry))
    q = static_query({1: (5.0, 0.0), 2: (8.0, 8.0)})
    p = plan([target(1, (5.0, 0.0), 16.0), target(2, (math.nan, math.nan), math.nan, STATUS_SKIPPED)],
             path=((0, 0), (5, 0), (10, 0)))
    planned(policy, 10.0, ids=(1, 2), query=q, p=p)
    assert not step(policy, 14.9, ids=(1, 2), query=q).plan
    d = step(policy, 15.0, ids=(1, 2), query=q)
    assert d.plan == (retry > 0.0)
    if d.plan:
        assert d.reason == "retry skipped track(s) 2"


@pytest.mark.parametrize("limit", [1.0, 2.0])
@pytest.mark.parametrize("fraction", [0.5, 0.99, 1.01, 3.0])
def test_a_boat_off_the_path_replans(limit, fraction):
    policy = ReplanPolicy(PlannerNodeSettings(final_targets_xy=FINAL, replan_path_deviation_m=limit))
    planned(policy, 10.0)
    off = fraction * limit
    d = step(policy, 12.0, boat=(4.0, -off))
    assert d.plan == (fraction > 1.0)
    if d.plan:
        assert d.reason == f"boat {off:.2f} m off the path"


@pytest.mark.parametrize("resurvey", [True, False])
def test_the_next_segment_starts_at_the_final_target_with_nothing_left(resurvey):
    second = (10.0, 8.0)
    s = PlannerNodeSettings(final_targets_xy=(*FINAL, *second), request_resurvey=resurvey)
    policy = ReplanPolicy(s)
    planned(policy, 10.0)
    near = np.array(FINAL) + [0.3, 0.0]
    # a target left: no advance
    d = step(policy, 30.0, boat=near, ids=(5,), query=static_query({5: (2.0, 2.0)}))
    assert policy.segment == 0 and not d.request_survey and tuple(d.final_xy) == FINAL
    policy = ReplanPolicy(s)
    planned(policy, 10.0)
    d = step(policy, 11.0, boat=near)                                # urgent: within the min interval
    assert d.plan and policy.segment == 1 == d.segment and tuple(d.final_xy) == second
    assert d.reason == "segment 1 (final target 10.00, 8.00)" and d.request_survey == resurvey
    # the last segment stays the last one
    d = step(policy, 20.0, boat=second)
    assert policy.segment == 1 and not d.request_survey


def test_point_to_polyline_distance():
    path = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 3.0]])
    assert point_to_polyline_distance(np.array([2.0, 1.0]), path) == pytest.approx(1.0)
    assert point_to_polyline_distance(np.array([5.0, 4.0]), path) == pytest.approx(math.sqrt(2.0))
    assert point_to_polyline_distance(np.array([1.0, 1.0]), path[:1]) == pytest.approx(math.sqrt(2.0))
    assert point_to_polyline_distance(np.array([1.0, 1.0]), path[:0]) == math.inf


THREE = PlannerNodeSettings(final_targets_xy=(10.0, 0.0, 10.0, 10.0, 0.0, 10.0))


@pytest.mark.parametrize("mission_segment, expect", [(None, 0), (0, 0), (1, 1), (2, 2), (7, 2)])
def test_a_restarted_planner_resumes_at_the_mission_segment(mission_segment, expect):
    """A planner (re)started mid-mission plans for the segment the simulator's mission status
    reports (clamped to the last), not segment 0 again; without a status (a real boat) from 0."""
    policy = ReplanPolicy(THREE)
    d = step(policy, 30.0, boat=(5.0, 5.0), mission_segment=mission_segment)
    assert d.plan and d.segment == expect == policy.segment
    assert tuple(d.final_xy) == THREE.final_targets[expect]
    assert ("resumed at mission segment" in d.reason) == (expect > 0), d.reason


def test_the_mission_segment_is_taken_once_before_the_first_plan_only():
    """After its first plan the planner advances the segments by its own rule (as on a real boat):
    a later mission status does not move it, neither forward nor back."""
    policy = ReplanPolicy(THREE)
    d, _ = planned(policy, 30.0, boat=(5.0, 5.0), mission_segment=1)
    assert d.segment == 1
    for seg in (0, 2):
        d = step(policy, 40.0 + seg, boat=(5.0, 5.0), mission_segment=seg)
        assert d.segment == 1 and policy.segment == 1
    fresh = ReplanPolicy(THREE)
    planned(fresh, 30.0, boat=(5.0, 5.0), mission_segment=0)
    assert step(fresh, 35.0, boat=(5.0, 5.0), mission_segment=2).segment == 0


@pytest.mark.parametrize("bad", [(math.nan, 0.0), (0.0, math.inf)])
def test_a_non_finite_boat_position_is_not_planned_on(bad):
    d = step(ReplanPolicy(SETTINGS), 30.0, boat=bad, ids=(1,), query=static_query({1: (5.0, 1.0)}))
    assert not d.plan and "non-finite boat position" in d.warning
