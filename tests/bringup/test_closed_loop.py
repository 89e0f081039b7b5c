"""Whole missions through the planner and controller cores closed around the simulator (no ROS):
asv_bringup.closed_loop, the nodes' ReplanPolicy and LocalController. Perfect perception and
instant planning, so a failure here is the planner's or the controller's own (a stall next to a
reef, a floater never caught)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asv_bringup.closed_loop import ClosedLoop, LoopSettings, truth_query
from asv_world.scenario import load_scenario, resolve_scenario
from asv_sim.world import World
from dwa_controller.critics import ApfSettings


@pytest.fixture(scope="module")
def settings():
    return LoopSettings.from_config()


def test_rrt_settings_come_from_the_planner_config():
    """The planner's parameter file restates no RRT default, so the harness plans with the
    tuned defaults: iteration budgets only (deterministic on any machine)."""
    from global_planner.rrt import RrtSettings
    s = LoopSettings.from_config()
    assert s.rrt == RrtSettings() and s.rrt.time_budget_s == 0.0


def test_config_is_read_like_the_nodes_read_it(tmp_path):
    (tmp_path / "dwa_controller.yaml").write_text(
        "dwa_controller:\n  ros__parameters:\n    turn_speed_mps: 0.5\n    homing_radius_m: 1.2\n"
        "    rate_hz: 5.0\n    progress:\n      recovery_duration_s: 3.0\n    critics:\n"
        "      apf: {safety_distance_m: 0.9}\n")
    (tmp_path / "global_planner.yaml").write_text(
        "global_planner:\n  ros__parameters:\n    retry_skipped_s: 7.0\n    refine_iterations: 11\n"
        "    spare_time_s: 2.0\n")
    s = LoopSettings.from_config(tmp_path)
    c = s.controller
    assert (c.dwa.turn_speed_mps, c.segments.homing_radius_m, c.node.rate_hz) == (0.5, 1.2, 5.0)
    assert c.progress.recovery_duration_s == 3.0 and c.critics["apf"].safety_distance_m == 0.9
    assert (s.planner.retry_skipped_s, s.rrt.refine_iterations, s.order.spare_time_s) == (7.0, 11, 2.0)
    # everything else: the dataclass defaults (the tuned values)
    d = LoopSettings()
    assert c.dwa.horizon_s == d.controller.dwa.horizon_s and s.planner.rate_hz == d.planner.rate_hz
    assert c.critics["apf"].eta == ApfSettings().eta


def test_the_scenario_parameters_are_the_orchestrators():
    sc = load_scenario(resolve_scenario("segments"))
    s = LoopSettings.from_config().for_scenario(sc, 7)
    c = s.controller
    assert (c.dwa.max_speed_mps, c.dwa.max_accel_mps2, c.dwa.hull_radius_m, c.dwa.capture_radius_m) == (
        sc.max_speed_mps, sc.max_accel_mps2, sc.hull_radius_m, sc.capture_radius_m)
    assert c.segments.arrive_radius_m == sc.arrive_radius_m == s.planner.arrive_radius_m
    assert s.planner.final_targets == [tuple(seg.final_target) for seg in sc.segments]
    assert (s.planner.boat_speed_mps, s.planner.capture_radius_m, s.rrt.seed) == (sc.max_speed_mps, sc.capture_radius_m, 7)


def test_predictions_refresh_as_often_as_the_predictor_publishes():
    from drift_predictor.predictor_node import PredictorNodeSettings
    assert LoopSettings().prediction_period_s == PredictorNodeSettings().publish_period_s
    assert LoopSettings.from_config().prediction_period_s == PredictorNodeSettings().publish_period_s


def test_truth_query_follows_the_simulated_drift():
    sc = load_scenario(resolve_scenario("vortex"))
    w = World(sc, seed=0)
    q = truth_query(w, 0.0, 20.0, 0.5)
    for _ in range(int(round(10.0 / w.dt_s))):
        w.step()
    for i in q.track_ids():
        xy, _ = q.position(i, w.t_s)
        assert np.hypot(*(xy - w.floater_xy[i])) < 0.15         # only the random walk differs


@pytest.mark.parametrize("name,seed", [("uniform_0p10", 0), ("vortex", 1)])
def test_mission_collects_every_floater_without_contact(settings, name, seed):
    res = ClosedLoop(load_scenario(resolve_scenario(name)), seed=seed, settings=settings).run()
    m = res.mission
    assert m.collected == m.total and m.lost == 0
    assert m.collisions == 0 and m.min_clearance_reef_m > 0.0 and m.min_clearance_obstacle_m > 0.0
    assert m.final_target_reached and res.success
    assert m.t_s < 120.0


def test_vortex_seed_0_loses_at_most_the_floater_leaving_along_the_north_edge(settings):
    # Known weakness (README, "Missions"): while the boat chases a floater circling in the core at
    # (3.5, 4) (linear homing on a 0.6 m circle), floater 4 drifts out along the north edge.
    # It used to pass by luck: a 1.6 mm larger reef buffer (the exact-clearance fix) changed it.
    res = ClosedLoop(load_scenario(resolve_scenario("vortex")), seed=0, settings=settings).run()
    m = res.mission
    assert m.collected >= m.total - 1 and m.collisions == 0 and m.final_target_reached


def test_homing_next_to_a_reef_does_not_stall(settings):
    # the periodic case, seed 1, used to stall 0.5 m from a floater drifting between two reefs
    # (the reef repulsion held the boat off it) until the floater left the area
    res = ClosedLoop(load_scenario(resolve_scenario("periodic")), seed=1, settings=settings).run()
    assert res.success, res

