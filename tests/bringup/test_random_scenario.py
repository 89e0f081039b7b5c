"""Random scenarios (asv_bringup.random_scenario): valid, within the ranges, every floater catchable
(checked again here in the real world step with the random walk), deterministic per seed; the
catchability check itself on hand-made cases; random:SEED names and files."""
from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, box

from asv_bringup import random_scenario as rs
from asv_world.flow import FLOW_TERM_TYPES
from asv_world.scenario import ScenarioError, load_scenario, parse_scenario
from asv_sim.world import ACTIVE, World

SETTINGS = rs.RandomScenarioSettings()
SEEDS = range(0, 12)
WORLD_SEEDS = range(0, 6)


@pytest.fixture(scope="module")
def generated():
    return {}


def scen(seed, cache):
    if seed not in cache:
        cache[seed] = rs.generate(seed)
    return cache[seed]


@pytest.mark.parametrize("seed", SEEDS)
def test_generated_scenario_is_valid_and_within_the_ranges(seed, generated):
    s = scen(seed, generated)
    # it went through parse_scenario (validation); the file round trip gives the same scenario
    assert s.name == f"random:{seed}"
    x0, y0, x1, y1 = s.area
    assert (x0, y0) == (0.0, 0.0) and 10.0 <= x1 <= 30.0 and 10.0 <= y1 <= 30.0
    assert 2 <= len(s.reefs) <= 6 and 3 <= len(s.floaters) <= 10 and 0 <= len(s.obstacles) <= 3
    assert {type(t) for t in s.flow.terms} <= set(FLOW_TERM_TYPES.values())
    area = box(*s.area)
    reefs = [r.shape for r in s.reefs]
    for a, b in itertools.combinations(reefs, 2):
        assert a.distance(b) >= SETTINGS.reef_gap_m                # apart: the boat passes between
    for r in reefs:
        assert r.is_valid and area.contains(r)
    for xy in (s.start_xy, s.final_target):
        assert area.exterior.distance(Point(xy)) >= SETTINGS.free_clearance_m - 1e-9
        assert min(r.distance(Point(xy)) for r in reefs) >= SETTINGS.free_clearance_m - 1e-9
    for q in s.floaters:
        assert min(r.distance(Point(q)) for r in reefs) >= SETTINGS.floater_clearance_m - 1e-9
        assert math.dist(q, s.start_xy) >= SETTINGS.floater_start_gap_m
    for o in s.obstacles:
        assert SETTINGS.obstacle_radius_m[0] - 0.01 <= o.radius_m <= SETTINGS.obstacle_radius_m[1] + 0.01
        assert math.dist(o.start, s.start_xy) >= SETTINGS.obstacle_start_gap_m
        if o.waypoints:
            loop = LineString(list(o.waypoints) + [o.waypoints[0]])
            assert all(loop.distance(r) >= o.radius_m for r in reefs)
            assert loop.distance(Point(s.start_xy)) > o.radius_m + s.hull_radius_m
    assert s.timeout_s >= SETTINGS.timeout_min_s
    vis = rs.visibility_graph(s, SETTINGS)
    assert math.isfinite(vis.distances([s.start_xy, s.final_target])[0, 1])   # the target is reachable


def _check_leg(s, vis, from_xy, from_s, leg, speed_fraction):
    """The shortest path of the leg (polyline checked with shapely against the raw reefs and the
    area) is short enough for the boat at the assumed speed."""
    speed = speed_fraction * s.max_speed_mps
    assert leg.catch_s <= leg.lost_s - SETTINGS.catch_margin_s
    sp = vis.shortest_path(from_xy, leg.catch_xy)
    length, path = sp.length_m, sp.path
    assert length == pytest.approx(leg.distance_m, abs=1e-6)
    line = LineString(path)
    assert min(line.distance(r.shape) for r in s.reefs) >= s.hull_radius_m
    assert box(*s.area).buffer(-s.hull_radius_m + 1e-9).contains(line)
    assert length - s.capture_radius_m <= speed * (leg.catch_s - from_s) + 1e-9


@pytest.mark.parametrize("seed", WORLD_SEEDS)
def test_every_floater_is_catchable_and_all_in_one_tour_in_the_world(seed, generated):
    """Ground truth: each floater on its own from the start, and the greedy tour leg by leg, are
    short enough; in the world at the scenario's own step, with the floaters' random walk, every
    floater is still adrift at its catch time, close to the predicted point."""
    s = scen(seed, generated)
    vis = rs.visibility_graph(s, SETTINGS)
    reach = rs.floater_reach(s, SETTINGS)
    assert len(reach) == len(s.floaters)
    for r in reach:
        _check_leg(s, vis, s.start_xy, SETTINGS.catch_delay_s, r, SETTINGS.catch_speed_fraction)
    tour = rs.catch_schedule(s, SETTINGS)
    assert tour.missed == () and sorted(leg.index for leg in tour.legs) == list(range(len(s.floaters)))
    here, now = s.start_xy, SETTINGS.catch_delay_s
    for leg in tour.legs:
        _check_leg(s, vis, here, now, leg, SETTINGS.tour_speed_fraction)
        here, now = leg.catch_xy, leg.catch_s
    w = World(dataclasses.replace(s, capture_radius_m=1e-6), seed=seed)   # the unpowered boat collects nothing
    for r in sorted(list(reach) + list(tour.legs), key=lambda r: r.catch_s):
        while w.t_s < r.catch_s - 1e-9:
            w.step()
        assert w.floater_status[r.index] == ACTIVE, (seed, r)
        assert math.dist(w.floater_xy[r.index], r.catch_xy) < 0.25


def test_same_seed_same_yaml_and_the_file_loads_back(tmp_path, generated):
    text = rs.scenario_yaml(3)
    p = rs.write_scenario(3, tmp_path / "scenario.yaml")            # generated a second time
    assert p.read_text() == text
    back = load_scenario(p)
    assert dataclasses.replace(back, path="x") == dataclasses.replace(scen(3, generated), path="x")
    assert back.name == "random:3" and back.description.startswith("Random scenario (seed 3)")
    assert scen(4, generated) != scen(3, generated)


def test_write_scenario_refuses_to_overwrite_another_scenario(tmp_path):
    p = rs.write_scenario(4, tmp_path / "out" / "scenario.yaml")
    assert load_scenario(p).name == "random:4"
    assert rs.write_scenario(4, p) == p                                       # same content: fine
    with pytest.raises(ScenarioError, match="another scenario"):
        rs.write_scenario(5, p)
    assert load_scenario(p).name == "random:4"                                 # not overwritten


@pytest.mark.parametrize("name, seed", [("random:0", 0), ("random:42", 42), ("uniform_0p10", None),
                                        ("/tmp/random.yaml", None)])
def test_random_seed_of_names(name, seed):
    assert rs.random_seed(name) == seed


@pytest.mark.parametrize("name", ["random:", "random:x", "random:-1", "random:1.5", "random:1-3"])
def test_malformed_random_names_are_refused(name):
    with pytest.raises(ScenarioError, match="random:SEED"):
        rs.random_seed(name)


@pytest.mark.parametrize("bad", [-1, 1.5, "3", True, None])
def test_generate_refuses_bad_seeds(bad):
    with pytest.raises(ValueError, match="seed"):
        rs.generate_data(bad)


@pytest.mark.parametrize("kw", [{"side_range_m": (30.0, 10.0)}, {"reef_count": (2,)}, {"floater_count": (3, 1000)},
                                {"catch_speed_fraction": 0.0}, {"check_dt_s": math.nan},
                                {"vortex_count_probabilities": (0.5, 0.4)}])
def test_settings_are_checked(kw):
    with pytest.raises(ValueError, match=next(iter(kw))):
        rs.RandomScenarioSettings(**kw)


# ------------------------------------------------------------------------------------------
# the catchability check on hand-made cases


_HAND = {"description": "hand-made", "area": {"x_min": 0.0, "y_min": 0.0, "x_max": 20.0, "y_max": 10.0},
         "boat": {"start": {"x": 1.0, "y": 5.0}}, "mission": {"final_target": [19.0, 1.0]},
         "floaters": {"positions": []}}


def hand(floaters, flow=(), reefs=(), start=(1.0, 5.0)):
    return parse_scenario({
        **_HAND, "reefs": [{"name": f"r{k}", "polygon": [list(p) for p in poly]} for k, poly in enumerate(reefs)],
        "boat": {"start": {"x": start[0], "y": start[1]}},
        "floaters": {"positions": [list(q) for q in floaters]}, "flow": list(flow)})


@pytest.mark.parametrize("distance_m", [3.0, 8.0, 15.0])
def test_still_water_catch_time_is_distance_over_speed(distance_m):
    s = hand([(1.0 + distance_m, 5.0)])
    (r,) = rs.floater_reach(s, SETTINGS)
    speed = SETTINGS.catch_speed_fraction * s.max_speed_mps
    exact = SETTINGS.catch_delay_s + (distance_m - s.capture_radius_m) / speed
    assert r.lost_s == math.inf and r.distance_m == pytest.approx(distance_m)
    assert exact <= r.catch_s < exact + SETTINGS.catch_sample_s + 1e-9      # the first sampled time after


def test_floater_leaving_the_area_before_the_boat_arrives_is_not_catchable():
    # 0.3 m/s east, 1.5 m from the east edge: gone after 5 s; the boat needs > 30 s
    s = hand([(18.5, 5.0)], flow=[{"type": "uniform", "velocity_mps": [0.3, 0.0]}])
    (r,) = rs.floater_reach(s, SETTINGS)
    assert r.lost_s == pytest.approx(1.5 / 0.3, abs=SETTINGS.check_dt_s + 1e-9)
    assert not r.catchable and r.catch_xy is None


@pytest.mark.parametrize("margin_s, catchable", [(0.0, True), (5.0, True), (9.0, True), (11.0, False)])
def test_the_boat_must_be_there_the_margin_before_the_floater_is_lost(margin_s, catchable):
    # 0.1 m/s east from x = 15.5: the boat (from x = 1) is within the capture radius from t = 34.3 s
    # (sampled: 35 s); the floater leaves the area at 45 s
    s = hand([(15.5, 5.0)], flow=[{"type": "uniform", "velocity_mps": [0.1, 0.0]}])
    settings = dataclasses.replace(SETTINGS, catch_margin_s=margin_s)
    (r,) = rs.floater_reach(s, settings)
    assert r.lost_s == pytest.approx(45.0, abs=SETTINGS.check_dt_s + 1e-9)
    assert r.catchable is catchable
    if catchable:
        assert r.catch_s == pytest.approx(35.0) and r.catch_xy[0] == pytest.approx(19.0, abs=1e-6)


def test_a_tour_misses_what_no_single_boat_can_catch_both_of():
    # two floaters 0.1 m/s east, one near the north edge, one near the south edge, both leaving at
    # 45 s: each is caught on its own at about 35 s, but not both by one boat, even at that speed
    s = hand([(15.5, 9.0), (15.5, 1.0)], flow=[{"type": "uniform", "velocity_mps": [0.1, 0.0]}], start=(1.0, 5.0))
    assert all(r.catchable for r in rs.floater_reach(s, SETTINGS))
    fast = dataclasses.replace(SETTINGS, tour_speed_fraction=SETTINGS.catch_speed_fraction)
    tour = rs.catch_schedule(s, fast)
    assert len(tour.legs) == 1 and len(tour.missed) == 1
    assert rs.catch_schedule(s, SETTINGS).missed == (0, 1)          # at the tour's (lower) speed: neither
    # still water: the same two floaters are both caught, in one tour, the nearer one first
    still = dataclasses.replace(s, flow=parse_scenario({**_HAND, "flow": []}).flow,
                                floaters=((6.0, 5.0), (12.0, 5.0)))
    tour = rs.catch_schedule(still, SETTINGS)
    assert tour.missed == () and [leg.index for leg in tour.legs] == [0, 1]
    speed = SETTINGS.tour_speed_fraction * still.max_speed_mps
    assert tour.legs[1].catch_s >= tour.legs[0].catch_s + (tour.legs[1].distance_m - still.capture_radius_m) / speed
    assert tour.end_s == tour.legs[1].catch_s


def test_floater_drifting_onto_a_reef_strands_at_the_contact_time():
    # 0.1 m/s north, reef 2 m north of the floater: stranded after 20 s, before the boat (15 m away) arrives
    s = hand([(16.0, 3.0)], flow=[{"type": "uniform", "velocity_mps": [0.0, 0.1]}],
             reefs=[[(14.0, 5.0), (18.0, 5.0), (18.0, 7.0), (14.0, 7.0)]])
    (r,) = rs.floater_reach(s, SETTINGS)
    assert r.lost_s == pytest.approx(20.0, abs=SETTINGS.check_dt_s + 1e-9)
    assert not r.catchable
    # the same floater 4 m closer to the start: caught before it strands
    (r2,) = rs.floater_reach(dataclasses.replace(s, floaters=((12.0, 3.0),)), SETTINGS)
    assert r2.catchable and r2.catch_s <= r2.lost_s - SETTINGS.catch_margin_s


def test_a_reef_in_the_way_makes_the_distance_a_detour():
    wall = [(5.0, 1.0), (6.0, 1.0), (6.0, 9.5), (5.0, 9.5)]
    s = hand([(10.0, 5.0)], reefs=[wall])
    (r,) = rs.floater_reach(s, SETTINGS)
    straight = 9.0
    # around the wall's south end, keeping hull + safety margin: at least via the corner (5, 1) - (6, 1)
    via_corner = math.dist((1.0, 5.0), (5.0, 1.0)) + 1.0 + math.dist((6.0, 1.0), (10.0, 5.0))
    assert r.distance_m >= via_corner > straight
    speed = SETTINGS.catch_speed_fraction * s.max_speed_mps
    assert r.catch_s >= SETTINGS.catch_delay_s + (r.distance_m - s.capture_radius_m) / speed


def test_drift_samples_follow_the_world():
    s = hand([(5.0, 5.0), (10.0, 2.0)], flow=[{"type": "vortex", "center": [7.0, 5.0], "circulation_m2ps": 1.0,
                                               "core_radius_m": 0.6}])
    d = rs.drift_samples(s, SETTINGS, 20.0)
    times, xy, lost = d.times_s, d.xy, d.lost_s
    assert times[0] == 0.0 and times[-1] == pytest.approx(20.0) and np.all(np.isinf(lost))
    # on a vortex circle the distance to the centre stays (RK4), the angle advances
    r = np.linalg.norm(xy[:, 0] - np.array([7.0, 5.0]), axis=1)
    assert np.allclose(r, 2.0, atol=1e-3)
    w = World(dataclasses.replace(s, floater_random_walk_std=0.0, capture_radius_m=1e-6))
    while w.t_s < 20.0 - 1e-9:
        w.step()
    assert np.allclose(w.floater_xy, xy[-1], atol=2e-3)           # 0.05 s steps vs the check's 0.2 s


def test_drifts_taken_apart_equal_one_drift_of_all():
    flow = [{"type": "uniform", "velocity_mps": [0.3, 0.0]}]
    early = rs.drift_samples(hand([(18.5, 5.0)], flow), SETTINGS, 20.0)      # gone after 5 s: ends there
    late = rs.drift_samples(hand([(2.0, 2.0)], flow), SETTINGS, 20.0)
    both = rs.drift_samples(hand([(18.5, 5.0), (2.0, 2.0)], flow), SETTINGS, 20.0)
    assert len(early.times_s) < len(late.times_s) == len(both.times_s)
    took = rs.Drift.take([(early, 0), (late, 0)])
    assert np.array_equal(took.times_s, both.times_s)
    assert np.allclose(took.xy, both.xy) and np.array_equal(took.lost_s, both.lost_s)
