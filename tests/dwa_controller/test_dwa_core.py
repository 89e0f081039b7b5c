"""DWA core: dynamic window, rollout motion model, planner selection, grids (pure numpy)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from asv_world.flow import FlowModel, VortexFlow
from dwa_controller.costmap import GridCurrent, build_distance_field
from dwa_controller.critics import ObstacleSet, default_critics
from dwa_controller.dwa import (BoatState, DwaPlanner, DwaSettings, LocalProblem, commitment_binds,
                                dynamic_window, hold_threatened, rollout, sample_window, turn_side)

S = DwaSettings()


# --- dynamic window ----------------------------------------------------------------------------

@pytest.mark.parametrize("v0,w0", [(0.0, 0.0), (0.8, 0.0), (0.4, 1.0), (0.4, -1.0), (-0.3, 0.0),
                                   (1.5, 3.0), (0.79, -0.95), (0.05, 0.2)])
@pytest.mark.parametrize("cap", [None, 0.3])
def test_window_respects_limits_and_accelerations(v0, w0, cap):
    win = dynamic_window(S, v0, w0, cap)
    v, w = sample_window(S, win)
    assert v.size == S.v_samples * S.w_samples
    vc = min(max(v0, S.min_speed_mps), S.max_speed_mps)
    wc = min(max(w0, -S.max_yaw_rate_radps), S.max_yaw_rate_radps)
    dv, dw = S.max_accel_mps2 * S.window_time_s, S.max_yaw_accel_radps2 * S.window_time_s
    eps = 1e-12
    assert np.all(v >= S.min_speed_mps - eps) and np.all(v <= S.max_speed_mps + eps)   # no reversing
    assert np.all(np.abs(w) <= S.max_yaw_rate_radps + eps)
    assert np.all(np.abs(v - vc) <= dv + eps) and np.all(np.abs(w - wc) <= dw + eps)
    if cap is not None:
        # at most the cap, unless the boat cannot slow down to it within the window
        assert np.all(v <= max(cap, vc - dv) + eps)
    # the window's corners are sampled
    assert v.min() == pytest.approx(win.v_min) and v.max() == pytest.approx(win.v_max)
    assert w.min() == pytest.approx(win.w_min) and w.max() == pytest.approx(win.w_max)


def test_window_allows_reversing_only_when_configured():
    s = DwaSettings(min_speed_mps=-0.3)
    assert dynamic_window(s, 0.0, 0.0).v_min == pytest.approx(-0.2)
    assert dynamic_window(S, 0.0, 0.0).v_min == 0.0


# --- rollout motion model (eq. 6 + current) ----------------------------------------------------

INSTANT = DwaSettings(velocity_response="instant", horizon_s=3.0, step_s=0.05)


def test_rollout_straight_line_and_arc():
    st = BoatState(1.0, 2.0, math.pi / 2)
    ro = rollout(INSTANT, st, np.array([0.5, 0.6]), np.array([0.0, 0.4]))
    assert ro.xy.shape == (2, INSTANT.n_steps, 2)
    assert ro.xy[0, -1] == pytest.approx([1.0, 2.0 + 0.5 * 3.0], abs=1e-9)
    # constant (v, w): a circle of radius v / w around the centre left of the bow
    r = 0.6 / 0.4
    centre = np.array([1.0 - r, 2.0])
    assert np.allclose(np.hypot(*(ro.xy[1] - centre).T), r, atol=1e-3)
    assert ro.yaw[1, -1] == pytest.approx(math.pi / 2 + 0.4 * 3.0)


def test_rollout_ramp_respects_accelerations():
    s = DwaSettings(horizon_s=2.0, step_s=0.1, yaw_rate_hold_s=0.0)
    st = BoatState(0.0, 0.0, 0.0, v=0.2, w=0.0)
    ro = rollout(s, st, np.array([0.8, 0.0]), np.array([1.0, -1.0]))
    dv = np.diff(np.concatenate([[0.2], ro.surge[0]]))
    assert np.all(dv <= s.max_accel_mps2 * s.step_s + 1e-9)
    assert ro.surge[0, -1] == pytest.approx(0.8)          # reached within the horizon
    assert ro.surge[1, -1] == pytest.approx(0.0)
    assert np.all(ro.surge[1] >= 0.0)
    # the yaw rate ramps at max_yaw_accel: after 0.5 s it is at the 1 rad/s command
    yaw_rate = np.diff(np.concatenate([[0.0], ro.yaw[0]])) / s.step_s
    assert np.all(np.diff(yaw_rate) <= s.max_yaw_accel_radps2 * s.step_s + 1e-9)
    assert yaw_rate[-1] == pytest.approx(1.0)


def test_rollout_yaw_rate_hold_then_straighten():
    s = DwaSettings(horizon_s=3.0, step_s=0.1, yaw_rate_hold_s=1.0)
    ro = rollout(s, BoatState(0.0, 0.0, 0.0, v=0.5, w=0.0), np.array([0.5, 0.5]), np.array([1.0, -0.4]),
                 hold_s=np.array([1.0, 1.0]))
    rate = np.diff(np.concatenate([np.zeros((2, 1)), ro.yaw], axis=1), axis=1) / s.step_s
    t_mid = ro.t_s - 0.05
    assert np.all(np.abs(np.diff(rate, axis=1)) <= s.max_yaw_accel_radps2 * s.step_s + 1e-9)
    assert rate[0, t_mid.searchsorted(0.9)] == pytest.approx(1.0)    # reached and held
    assert rate[1, t_mid.searchsorted(0.9)] == pytest.approx(-0.4)
    assert np.allclose(rate[:, t_mid > 1.6], 0.0, atol=1e-9)          # straightened out
    # total turn: ramp-up + hold + ramp-down of a trapezoid
    assert ro.yaw[0, -1] == pytest.approx(1.0 * 1.0, abs=0.02)
    assert ro.yaw[1, -1] == pytest.approx(-0.4 * 1.0, abs=0.02)
    arcs = rollout(s, BoatState(0.0, 0.0, 0.0, v=0.5), np.array([0.5]), np.array([1.0]), hold_s=np.array([np.inf]))
    assert arcs.yaw[0, -1] == pytest.approx(1.0 * 3.0 - 0.25, abs=0.02)   # constant arc (after the ramp)


def test_planner_scores_held_turns_and_constant_arcs():
    s = DwaSettings()
    p = DwaPlanner(s, default_critics())
    res = p.plan(BoatState(0.0, 0.0, 0.0, v=0.4), LocalProblem(goal_xy=(5.0, 0.0)))
    n = s.v_samples * s.w_samples
    assert res.total.size == s.n_samples == 2 * n
    assert np.array_equal(res.rollouts.v_cmd[:n], res.rollouts.v_cmd[n:])
    turning = np.argmax(np.abs(res.rollouts.w_cmd[:n]))
    assert abs(res.rollouts.yaw[turning, -1]) < abs(res.rollouts.yaw[n + turning, -1])
    single = DwaSettings(constant_arcs_too=False)
    assert single.n_samples == n
    assert DwaPlanner(single, default_critics()).plan(BoatState(0, 0, 0), LocalProblem(goal_xy=(5.0, 0.0))).total.size == n


def test_rollout_adds_the_current_to_the_ground_track():
    st = BoatState(0.0, 0.0, 0.0)
    ro = rollout(INSTANT, st, np.array([0.5, 0.0]), np.array([0.0, 0.0]), current=(0.0, 0.2))
    assert ro.xy[0, -1] == pytest.approx([1.5, 0.6], abs=1e-9)
    assert ro.xy[1, -1] == pytest.approx([0.0, 0.6], abs=1e-9)    # drifting at v = 0
    assert ro.ground_vel[0, -1] == pytest.approx([0.5, 0.2])


def test_rollout_along_a_varying_current_beats_the_boat_lookup():
    # a vortex: the current changes along the rollout. Truth: fine RK-free Euler of the same model
    flow = FlowModel((VortexFlow(center=(0.0, 2.0), circulation_m2ps=2.0, core_radius_m=1.0),))
    fn = lambda xy: flow.velocity(xy, 0.0)  # noqa: E731
    st = BoatState(0.0, 0.0, 0.0)
    v, w = np.array([0.6]), np.array([0.2])
    truth = np.array([0.0, 0.0])
    yaw, dt = 0.0, 0.001
    for _ in range(int(3.0 / dt)):
        yaw += 0.5 * w[0] * dt
        truth = truth + dt * (0.6 * np.array([math.cos(yaw), math.sin(yaw)]) + fn(truth))
        yaw += 0.5 * w[0] * dt
    along = rollout(DwaSettings(velocity_response="instant", current_mode="along_rollout"), st, v, w, fn)
    at_boat = rollout(DwaSettings(velocity_response="instant", current_mode="at_boat"), st, v, w, fn)
    err_along = np.hypot(*(along.xy[0, -1] - truth))
    err_boat = np.hypot(*(at_boat.xy[0, -1] - truth))
    assert err_along < 0.1
    assert err_along < 0.5 * err_boat


# --- the planner --------------------------------------------------------------------------------

def test_planner_heads_for_the_goal():
    p = DwaPlanner(DwaSettings(), default_critics())
    res = p.plan(BoatState(0.0, 0.0, math.pi / 2, v=0.3), LocalProblem(goal_xy=(5.0, 0.0)))
    assert not res.blocked and res.best_index >= 0
    assert res.w_radps < 0.0                              # goal to the right: turn clockwise
    assert np.isfinite(res.total[res.valid]).all() and np.isinf(res.total[~res.valid]).all()
    assert res.costs.shape == (res.total.size, len(p.critics))
    assert res.total[res.best_index] == pytest.approx(res.total.min())


def test_planner_all_invalid_takes_the_largest_clearance_sample():
    # full speed 0.3 m short of a wall: no sample in the window can avoid it. Holding still is no
    # answer on moving water, so the boat takes the sample that stays farthest from the wall.
    field = build_distance_field([(0, -5), (10, -5), (10, 5), (0, 5)], [[(2.0, -5), (3.0, -5), (3.0, 5), (2.0, 5)]])
    p = DwaPlanner(DwaSettings(), default_critics())
    res = p.plan(BoatState(1.45, 0.0, 0.0, v=0.8), LocalProblem(goal_xy=(5.0, 0.0), distance_field=field))
    assert res.blocked and res.evading
    assert not res.valid.any() and np.isinf(res.total).all()
    clear = field.lookup(res.rollouts.xy) - DwaSettings().hull_radius_m        # (S, T)
    T = clear.shape[1]
    first = np.where((clear <= 0).any(axis=1), (clear <= 0).argmax(axis=1), T)
    assert first[res.best_index] == first.max()                # the latest contact: most time to re-plan
    straight = int(np.argmin(np.abs(res.rollouts.w_cmd) + np.abs(res.rollouts.v_cmd - 0.8)))
    assert first[res.best_index] > first[straight]             # better than ploughing on


def test_planner_blocked_in_a_current_does_not_drift_into_the_reef():
    # stopped 0.07 m from a reef with a 0.2 m/s current setting onto it: every rollout comes closer;
    # the chosen one must keep more clearance than drifting with the current would
    field = build_distance_field([(-5, -5), (10, -5), (10, 5), (-5, 5)], [[(0.0, 0.6), (4.0, 0.6), (4.0, 2.0), (0.0, 2.0)]])
    p = DwaPlanner(DwaSettings(), default_critics())
    state = BoatState(2.0, 0.28, 0.0, v=0.0)
    res = p.plan(state, LocalProblem(goal_xy=(2.0, 4.0), distance_field=field, current=(0.0, 0.2)))
    assert res.blocked and res.evading
    drift_end = np.array([[2.0, 0.28 + 0.2 * DwaSettings().horizon_s]])
    drift_clear = float(field.lookup(drift_end)[0]) - DwaSettings().hull_radius_m
    chosen_clear = float(field.lookup(res.rollouts.xy[res.best_index]).min()) - DwaSettings().hull_radius_m
    assert chosen_clear > drift_clear + 0.1


def test_planner_evades_when_only_moving_obstacles_block_every_sample():
    # a fast obstacle bearing down on a slow boat: every rollout meets it within the horizon, so
    # holding still is no option; the boat takes the sample that stays farthest from it
    p = DwaPlanner(DwaSettings(), default_critics())
    ob = ObstacleSet(np.array([[1.6, 0.0]]), np.array([[-0.6, 0.0]]), np.array([0.3]))
    res = p.plan(BoatState(0.0, 0.0, 0.0, v=0.1), LocalProblem(goal_xy=(5.0, 0.0), obstacles=ob))
    assert res.blocked and res.evading
    assert res.window.v_min >= 0.0                       # no astern by default (ArduPilot Rover GUIDED)
    oc = np.hypot(*(res.rollouts.xy - ob.at(res.rollouts.t_s)[None, :, 0, :]).transpose(2, 0, 1)).min(axis=1)
    if not res.valid.any():
        assert oc[res.best_index] == pytest.approx(oc.max())
    hold = np.hypot(*(ob.at(res.rollouts.t_s)[:, 0, :]).T).min()      # a boat staying at the origin
    assert oc[res.best_index] > hold + 0.1
    # where the vehicle can back away, astern escape commands get it out of the way altogether
    astern = DwaPlanner(DwaSettings(evade_reverse_speed_mps=0.3), default_critics())
    res2 = astern.plan(BoatState(0.0, 0.0, 0.0, v=0.1), LocalProblem(goal_xy=(5.0, 0.0), obstacles=ob))
    assert res2.blocked and res2.evading and res2.valid[res2.best_index]
    assert res2.window.v_min < 0.0
    oc2 = np.hypot(*(res2.rollouts.xy - ob.at(res2.rollouts.t_s)[None, :, 0, :]).transpose(2, 0, 1)).min(axis=1)
    assert oc2[res2.best_index] > oc[res.best_index]


def test_planner_picks_valid_samples_only_around_an_obstacle():
    # an obstacle dead ahead: the straight samples are invalid, the chosen one turns away
    p = DwaPlanner(DwaSettings(), default_critics())
    ob = ObstacleSet(np.array([[1.5, 0.0]]), np.zeros((1, 2)), np.array([0.3]))
    res = p.plan(BoatState(0.0, 0.0, 0.0, v=0.6), LocalProblem(goal_xy=(5.0, 0.0), obstacles=ob))
    straight = np.argmin(np.abs(res.rollouts.w_cmd) + np.abs(res.rollouts.v_cmd - 0.6))
    assert not res.valid[straight]
    assert res.valid[res.best_index] and abs(res.w_radps) > 0.0
    gap = np.hypot(*(res.best_xy - [1.5, 0.0]).T).min() - 0.55
    assert gap > 0.0


@pytest.mark.parametrize("bearing_deg,yaw_rate,side", [
    (30.0, 0.0, 0), (-60.0, 0.5, 0),            # within turn_commit_rad of the bow: free to choose
    (80.0, -0.4, 1), (-80.0, 0.4, -1),          # off the bow: towards the goal, whatever it turns now
    (160.0, -0.6, 1), (-160.0, 0.6, -1),
    (178.0, -0.5, -1), (-178.0, 0.5, 1),        # near dead astern: on round the side it is turning
    (178.0, 0.0, 1), (-178.0, 0.0, -1),         # ... or the goal's side when it is not turning
])
def test_turn_side_is_the_goals_side_off_the_bow(bearing_deg, yaw_rate, side):
    b = math.radians(bearing_deg)
    state = BoatState(1.0, 2.0, 0.3, v=0.4, w=yaw_rate)
    goal = (1.0 + 2.0 * math.cos(0.3 + b), 2.0 + 2.0 * math.sin(0.3 + b))
    assert turn_side(S, state, goal) == side
    assert turn_side(DwaSettings(turn_commit_rad=math.pi), state, goal) == 0        # off
    assert turn_side(S, state, (1.2, 2.1)) == 0                                    # goal within 0.5 m


@pytest.mark.parametrize("w0", [-0.9, -0.6, -0.35, 0.0])
def test_planner_turns_towards_a_goal_off_the_bow(w0):
    # moving at speed, still turning right from the last leg, the goal 105 degrees to the left: no
    # chosen command turns further right than the window forces (the boat does not go round the
    # long way), and the goal's side is taken as soon as the window reaches it
    p = DwaPlanner(DwaSettings(), default_critics())
    state = BoatState(0.0, 0.0, 0.0, v=0.45, w=w0)
    res = p.plan(state, LocalProblem(goal_xy=(-0.6, 2.2)))
    assert not res.blocked
    if res.window.w_max >= 0.0:
        assert res.w_radps >= -1e-9
    else:
        assert res.w_radps == pytest.approx(res.window.w_max)       # the hardest turn back to the left


def test_planner_turns_away_from_the_goal_side_when_that_side_is_blocked():
    # the goal is to the left, but a reef fills the water ahead and to the left: every sample that
    # holds straight or turns left meets it, so the commitment gives way and the boat turns right
    field = build_distance_field([(-4, -4), (6, -4), (6, 6), (-4, 6)], [[(0.8, 0.0), (3.0, 0.0), (3.0, 3.0), (0.8, 3.0)]])
    p = DwaPlanner(DwaSettings(), default_critics())
    res = p.plan(BoatState(0.0, 0.0, 0.0, v=0.45, w=0.0), LocalProblem(goal_xy=(-0.6, 2.2), distance_field=field))
    assert not (res.valid & (res.rollouts.w_cmd >= 0.0)).any() and res.valid.any()
    assert not res.blocked and res.valid[res.best_index] and res.w_radps < 0.0


# accelerating seed 8 at t = 10 s: the floater behind-left, the eastbound obstacle on the left
_BESIDE = ObstacleSet(np.array([[3.0, 4.2]]), np.array([[0.2, 0.0]]), np.array([0.3]))
_BESIDE_STATE = BoatState(3.17, 2.72, math.radians(10.4), v=0.37, w=0.0)
_FREEING = DwaSettings(turn_commit_min_radps=0.1)


@pytest.mark.parametrize("goal", [(2.79, 3.19), (2.0, 3.6), (1.9, 3.2)])
def test_an_obstacle_filling_the_goals_side_frees_the_turn(goal):
    # the goal's side is left, but the obstacle beside the boat's left makes every left turn cost
    # more than straight on: the binding side then leaves only straight on, away from the goal (the
    # traced run went 8 s east at the turn speed); freed, the boat turns right, away from the obstacle
    assert turn_side(S, _BESIDE_STATE, goal) == 1
    problem = LocalProblem(goal_xy=goal, obstacles=_BESIDE, current=(0.0, 0.07), homing=True,
                           goal_velocity_mps=(0.0, 0.07))
    freed = DwaPlanner(_FREEING, default_critics()).plan(_BESIDE_STATE, problem)
    bound = DwaPlanner(S, default_critics()).plan(_BESIDE_STATE, problem)      # off by default
    assert not freed.blocked and freed.w_radps <= -_FREEING.turn_commit_min_radps
    assert abs(bound.w_radps) < _FREEING.turn_commit_min_radps     # the side binds: straight on


def test_without_the_obstacle_the_goals_side_still_binds():
    res = DwaPlanner(_FREEING, default_critics()).plan(_BESIDE_STATE,
                                                       LocalProblem(goal_xy=(2.0, 3.6), current=(0.0, 0.07)))
    assert not res.blocked and res.w_radps >= _FREEING.turn_commit_min_radps


@pytest.mark.parametrize("total,w,side,moving,binds", [
    ([1.0, 2.0, 3.0], [-0.2, 0.0, 0.2], 0, True, False),           # no side to bind
    ([2.0, 1.0, 3.0], [-0.2, 0.0, 0.2], 1, False, True),           # no moving obstacle: as ever
    ([2.0, 1.0, 3.0], [-0.2, 0.0, 0.2], 1, True, False),           # the side leaves straight on
    ([2.0, 3.0, 1.0], [-0.2, 0.0, 0.2], 1, True, True),            # the side's best turns that way
    ([3.0, 1.0, 2.0], [0.2, 0.0, -0.2], -1, True, False),          # the same, mirrored
    ([2.0, 1.0, 3.0], [-0.3, -0.2, -0.1], 1, True, True),          # the window cannot turn left yet
    ([np.inf, 1.0, np.inf], [-0.2, 0.0, 0.2], 1, True, False),     # every left turn invalid
])
def test_commitment_binds(total, w, side, moving, binds):
    assert commitment_binds(_FREEING, np.array(total), np.array(w), side, moving) is binds
    assert commitment_binds(S, np.array(total), np.array(w), side, moving) is (side != 0)   # off: always


@pytest.mark.parametrize("mode", ["none", "max", "minmax"])
def test_normalisation_keeps_the_valid_ordering_bounded(mode):
    p = DwaPlanner(DwaSettings(normalization=mode), default_critics())
    res = p.plan(BoatState(0.0, 0.0, 0.0, v=0.4), LocalProblem(goal_xy=(5.0, 1.0), path_xy=np.array([[0, 0], [5, 1.0]])))
    assert not res.blocked
    tot = res.total[res.valid]
    if mode != "none":
        assert tot.max() <= sum(res.critic_weights) + 1e-9     # every normalised cost is in [0, 1]
    assert np.all(np.isfinite(tot))


@pytest.mark.parametrize("kw,name", [
    ({"max_speed_mps": 0.0}, "max_speed_mps"), ({"min_speed_mps": 0.9}, "min_speed_mps"),
    ({"max_accel_mps2": -1.0}, "max_accel_mps2"), ({"v_samples": 0}, "v_samples"),
    ({"horizon_s": math.nan}, "horizon_s"), ({"step_s": 5.0}, "step_s"),
    ({"velocity_response": "jump"}, "velocity_response"), ({"current_mode": "x"}, "current_mode"),
    ({"normalization": "sum"}, "normalization"), ({"hull_radius_m": -0.1}, "hull_radius_m"),
    ({"turn_commit_rad": -0.1}, "turn_commit_rad"), ({"turn_commit_rad": math.nan}, "turn_commit_rad"),
    ({"turn_commit_min_radps": -0.1}, "turn_commit_min_radps"),
    ({"turn_commit_min_radps": math.inf}, "turn_commit_min_radps"),
])
def test_settings_reject_bad_values(kw, name):
    with pytest.raises(ValueError, match=name):
        DwaSettings(**kw)


_OBSTACLE_AHEAD = ObstacleSet(np.array([[1.5, 0.0]]), np.zeros((1, 2)), np.array([0.3]))
_NAN = math.nan


def _flow_grid(value: float):
    return GridCurrent.from_arrays(-5.0, -5.0, 1.0, 10, 10, np.full(100, 0.1), np.full(100, 0.0)) if math.isfinite(value) \
        else (lambda xy: np.full(np.shape(xy), value))


@pytest.mark.parametrize("bad", [_NAN, math.inf, -math.inf])
@pytest.mark.parametrize("what", ["obstacle position", "obstacle velocity", "obstacle radius", "obstacle age",
                                  "goal", "path", "current", "current at the boat", "boat state", "speed cap",
                                  "goal velocity"])
def test_planner_fails_closed_on_a_non_finite_input(what, bad):
    """A NaN/Inf anywhere: a zero command and the reason, never a command that treats the
    obstacle as absent (with a NaN obstacle ahead every rollout would count as clear)."""
    ob = _OBSTACLE_AHEAD
    state = BoatState(0.0, 0.0, 0.0, v=0.6)
    kw = dict(goal_xy=(5.0, 0.0), obstacles=ob)
    if what == "obstacle position":
        kw["obstacles"] = ObstacleSet(np.array([[bad, 0.0]]), ob.vel, ob.radius_m)
    elif what == "obstacle velocity":
        kw["obstacles"] = ObstacleSet(ob.xy, np.array([[0.0, bad]]), ob.radius_m)
    elif what == "obstacle radius":
        kw["obstacles"] = ObstacleSet(ob.xy, ob.vel, np.array([bad]))
    elif what == "obstacle age":
        kw["obstacles"] = ObstacleSet(ob.xy, ob.vel, ob.radius_m, bad)
    elif what == "goal":
        kw["goal_xy"] = (5.0, bad)
    elif what == "path":
        kw["path_xy"] = np.array([[0.0, 0.0], [bad, 0.0]])
    elif what == "current":
        kw["current"] = (bad, 0.0)
    elif what == "current at the boat":
        kw["current"] = _flow_grid(bad)
    elif what == "boat state":
        state = BoatState(0.0, 0.0, bad, v=0.6)
    elif what == "speed cap":
        kw["speed_cap_mps"] = bad
    else:
        kw["goal_velocity_mps"] = (bad, 0.0)
    p = DwaPlanner(DwaSettings(), default_critics())
    res = p.plan(state, LocalProblem(**kw))
    assert (res.v_mps, res.w_radps) == (0.0, 0.0) and res.blocked and res.best_index == -1
    assert res.fault is not None and f"non-finite {what}" in res.fault, res.fault
    ok = p.plan(BoatState(0.0, 0.0, 0.0, v=0.6), LocalProblem(goal_xy=(5.0, 0.0), obstacles=ob,
                                                              current=_flow_grid(0.0)))
    assert ok.fault is None and ok.v_mps > 0.0 and abs(ok.w_radps) > 0.0    # the same case, finite: it turns away


# --- grids ---------------------------------------------------------------------------------------

def test_distance_field_matches_shapely_and_is_signed():
    boundary = [(0, 0), (10, 0), (10, 8), (0, 8)]
    reefs = [[(3, 1), (4, 1), (4, 3), (3, 3)], [(6, 5), (7.5, 4.5), (7, 6.5)]]
    f = build_distance_field(boundary, reefs, resolution_m=0.05)
    free = shapely.Polygon(boundary).difference(shapely.union_all([shapely.Polygon(r) for r in reefs]))
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.5, -0.5], [10.5, 8.5], size=(400, 2))
    truth = np.array([free.boundary.distance(shapely.Point(p)) * (1 if free.contains(shapely.Point(p)) else -1)
                      for p in pts])
    assert np.abs(f.lookup(pts) - truth).max() < 0.05 * math.sqrt(0.5) + 1e-9
    # beyond the grid: still negative and falling (outside the water map)
    far = f.lookup(np.array([[-5.0, 4.0], [-10.0, 4.0]]))
    assert far[0] < 0.0 and far[1] < far[0]


def test_grid_current_bilinear_reproduces_a_linear_field_and_clamps():
    res, w, h = 0.5, 8, 6
    xs = (np.arange(w) + 0.5) * res + 1.0
    ys = (np.arange(h) + 0.5) * res - 2.0
    gx, gy = np.meshgrid(xs, ys)
    u = 0.1 + 0.05 * gx - 0.02 * gy
    v = -0.03 * gx
    g = GridCurrent.from_arrays(1.0, -2.0, res, w, h, u.ravel(), v.ravel())
    rng = np.random.default_rng(11)
    pts = rng.uniform([xs[0], ys[0]], [xs[-1], ys[-1]], size=(100, 2))
    out = g(pts)
    assert np.allclose(out[:, 0], 0.1 + 0.05 * pts[:, 0] - 0.02 * pts[:, 1], atol=1e-12)
    assert np.allclose(out[:, 1], -0.03 * pts[:, 0], atol=1e-12)
    # outside: the edge cell's value
    assert g(np.array([[-100.0, ys[0]]]))[0, 0] == pytest.approx(u[0, 0])
    one = GridCurrent.from_arrays(0.0, 0.0, 1.0, 1, 1, [0.2], [0.1])
    assert one.uniform and one(np.zeros((3, 4, 2)))[2, 3].tolist() == [0.2, 0.1]
    with pytest.raises(ValueError):
        GridCurrent.from_arrays(0.0, 0.0, 1.0, 2, 2, [0.0, 1.0, math.nan, 0.0], [0.0] * 4)


def test_hold_threatened_by_an_approaching_obstacle_only():
    s = DwaSettings()
    coming = ObstacleSet(np.array([[3.0, 0.0]]), np.array([[-1.0, 0.0]]), np.array([0.3]))
    leaving = ObstacleSet(np.array([[3.0, 0.0]]), np.array([[1.0, 0.0]]), np.array([0.3]))
    passing = ObstacleSet(np.array([[3.0, 1.0]]), np.array([[-1.0, 0.0]]), np.array([0.3]))  # 1 m abeam
    assert hold_threatened(s, (0.0, 0.0), coming, 0.15)
    assert not hold_threatened(s, (0.0, 0.0), leaving, 0.15)
    assert not hold_threatened(s, (0.0, 0.0), passing, 0.15)      # clearance 0.45 m
    assert hold_threatened(s, (0.0, 0.0), passing, 0.5)
    assert not hold_threatened(s, (0.0, 0.0), None, 0.15)


def test_distance_field_of_the_lake_map_respects_the_cap():
    """bench_lake (1 km, 30 islands) at the default 0.05 m would be 4e8 nodes (3 GB): coarsened to
    the cap, and still the signed distance to the nearest island or bank at its nodes."""
    from asv_world.scenario import load_scenario, resolve_scenario
    sc = load_scenario(resolve_scenario("bench_lake"))
    boundary = list(sc.area_shape.exterior.coords)[:-1]
    f = build_distance_field(boundary, [list(r.polygon) for r in sc.reefs], 0.05, max_cells=250_000)
    assert f.shape[0] * f.shape[1] <= 250_000 and f.resolution_m > 0.05
    free = sc.area_shape.difference(shapely.union_all([r.shape for r in sc.reefs]))
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, 1000.0, (200, 2))
    exact = np.array([free.boundary.distance(shapely.Point(p)) * (1 if free.contains(shapely.Point(p)) else -1) for p in pts])
    assert np.max(np.abs(f.lookup(pts) - exact)) <= 0.75 * f.resolution_m      # bilinear of a 1-Lipschitz field


@pytest.mark.parametrize("bad", [[(0.0, 0.0), (10.0, 0.0), (10.0, math.nan)], [(0.0, 0.0), (math.inf, 0.0), (5.0, 5.0)]])
def test_distance_field_refuses_non_finite_coordinates(bad):
    with pytest.raises(ValueError, match="non-finite"):
        build_distance_field([(-5, -5), (20, -5), (20, 20), (-5, 20)], [bad])
