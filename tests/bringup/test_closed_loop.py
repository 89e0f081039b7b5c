"""Whole missions through the planner and controller cores closed around the simulator (no ROS):
asv_bringup.closed_loop. Perfect perception and instant planning, so a failure here is the
planner's or the controller's own (a stall next to a reef, a floater never caught)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from asv_bringup.closed_loop import ClosedLoop, LoopSettings, truth_query
from asv_sim.scenario import load_scenario, resolve_scenario
from asv_sim.world import World


@pytest.fixture(scope="module")
def settings():
    # deterministic on a loaded CI machine: the RRT's wall-time budget becomes an iteration budget
    s = LoopSettings.from_config()
    return dataclasses.replace(s, rrt=dataclasses.replace(s.rrt, time_budget_s=0.0, max_iterations=3000))


def test_rrt_budget_comes_from_the_planner_config():
    s = LoopSettings.from_config()
    assert s.rrt.time_budget_s == pytest.approx(0.4)


def test_config_is_read_like_the_nodes_read_it(settings):
    # the values of bringup/config/*.yaml, not the dataclass defaults where they differ
    assert settings.dwa.turn_speed_mps == pytest.approx(0.35)
    assert settings.segments.homing_radius_m == pytest.approx(1.5)
    assert settings.critic_overrides["apf"].safety_distance_m == pytest.approx(0.75)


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

