"""World truth (asv_sim.world): advection, collection, losses, collisions, obstacles, mission."""
import copy
import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from asv_world.scenario import parse_scenario
from asv_sim.world import ACTIVE, COLLECTED, COMPLETED, LOST, RUNNING, STARTING, TIMEOUT, World, _ReefGeometry

BASE = {
    "description": "world test",
    "area": {"x_min": 0.0, "y_min": 0.0, "x_max": 20.0, "y_max": 20.0},
    "boat": {"start": {"x": 2.0, "y": 2.0, "yaw_deg": 0.0}},
    "mission": {"final_target": [18.0, 2.0], "timeout_s": 1000.0},
    "floaters": {"positions": [], "random_walk_std": 0.0},
}


def make(**changes):
    d = copy.deepcopy(BASE)
    for k, v in changes.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            d[k].update(v)
        else:
            d[k] = v
    return parse_scenario(d, name="t")


def steps(world, seconds):
    events = []
    for _ in range(int(round(seconds / world.dt_s))):
        events += world.step()
    return events


def drive_to(world, xy, speed=0.6, until=None, max_s=200.0):
    """Simple heading controller towards xy; returns all events."""
    events = []
    for _ in range(int(max_s / world.dt_s)):
        s = world.boat.state
        err = (math.atan2(xy[1] - s.y, xy[0] - s.x) - s.yaw + math.pi) % (2 * math.pi) - math.pi
        world.set_command(speed, 2.0 * err)
        events += world.step()
        if until is not None and until(world):
            break
    return events


@pytest.mark.parametrize("vel", [(0.1, 0.0), (0.0, 0.1), (-0.05, 0.08), (0.0, 0.0)])
def test_floater_in_uniform_flow_moves_v_times_t(vel):
    w = World(make(floaters={"positions": [[10.0, 10.0], [5.0, 15.0]]},
                   flow=[{"type": "uniform", "velocity_mps": list(vel)}]))
    steps(w, 20.0)
    expect = np.array([[10.0, 10.0], [5.0, 15.0]]) + np.array(vel) * 20.0
    assert np.allclose(w.floater_xy, expect, atol=1e-9)
    assert np.allclose(w.floater_velocity, vel, atol=1e-9)
    assert (w.floater_status == ACTIVE).all()


def test_floater_in_periodic_flow_matches_the_integral():
    amp, period = 0.2, 8.0
    w = World(make(floaters={"positions": [[10.0, 10.0]]},
                   flow=[{"type": "periodic", "amplitude_mps": [amp, 0.0], "period_s": period}]))
    steps(w, 5.0)
    t = w.t_s
    x_exact = 10.0 + amp * period / (2 * math.pi) * (1.0 - math.cos(2 * math.pi * t / period))
    assert w.floater_xy[0, 0] == pytest.approx(x_exact, abs=1e-7)


def test_random_walk_scale_and_seed():
    sigma, n, t = 0.02, 400, 25.0
    pos = [[10.0, 10.0]] * n
    sc = make(floaters={"positions": pos, "random_walk_std": sigma})
    w = World(sc, seed=3)
    steps(w, t)
    disp = w.floater_xy - 10.0
    assert np.std(disp) == pytest.approx(sigma * math.sqrt(t), rel=0.1)
    assert abs(np.mean(disp)) < 3 * sigma * math.sqrt(t) / math.sqrt(2 * n)
    again = World(sc, seed=3)
    steps(again, t)
    assert np.array_equal(again.floater_xy, w.floater_xy)
    other = World(sc, seed=4)
    steps(other, t)
    assert not np.allclose(other.floater_xy, w.floater_xy)


def test_floater_reached_by_the_boat_is_collected_exactly_once():
    w = World(make(floaters={"positions": [[6.0, 2.0], [15.0, 15.0]]}))
    ev = drive_to(w, (6.0, 2.0), until=lambda w: w.boat.state.x > 9.0)
    # circle back over the same spot
    ev += drive_to(w, (6.0, 2.0), until=lambda w: math.hypot(w.boat.state.x - 6.0, w.boat.state.y - 2.0) < 0.05, max_s=60)
    got = [e for e in ev if e.kind == "collected"]
    assert len(got) == 1 and got[0].index == 0
    assert w.collected == 1 and w.floater_status.tolist() == [COLLECTED, ACTIVE]
    # the event happened within the capture radius of the boat centre
    assert math.hypot(got[0].xy[0] - 6.0, got[0].xy[1] - 2.0) <= w.scenario.capture_radius_m + 1e-9
    assert w.mission().remaining == 1


REEF = [{"name": "wall", "polygon": [[8.0, 0.5], [16.0, 0.5], [16.0, 4.0], [8.0, 4.0]]}]


def test_hull_touching_a_reef_counts_one_collision_per_contact():
    w = World(make(reefs=REEF))
    # drive into the reef (it does not stop the boat) and on inside it: one contact episode
    ev = drive_to(w, (12.0, 2.0), until=lambda w: w.t_s > 20.0)
    assert 8.0 < w.boat.state.x < 16.0
    hits = [e for e in ev if e.kind == "reef_collision"]
    assert len(hits) == 1 and hits[0].detail == "wall"
    assert w.reef_collisions == 1 and w.collisions == 1
    assert w.min_clearance_reef_m < 0.0
    # back off, then touch again: a second episode
    drive_to(w, (4.0, 2.0), until=lambda w: w.boat.state.x < 6.0)
    assert w.reef_collisions == 1
    drive_to(w, (10.0, 2.0), until=lambda w: w.reef_collisions == 2, max_s=40)
    assert w.reef_collisions == 2


def test_reef_clearance_is_tracked_without_contact():
    w = World(make(reefs=REEF))
    drive_to(w, (7.25, 2.0), speed=0.3, until=lambda w: w.boat.state.x >= 7.0, max_s=100)
    w.set_command(0.0, 0.0)
    steps(w, 5.0)
    x = w.boat.state.x
    assert w.reef_collisions == 0
    assert w.min_clearance_reef_m == pytest.approx(8.0 - x - w.vessel_params.hull_radius_m, abs=0.05)


def test_floater_drifting_into_a_reef_is_lost_never_collected():
    w = World(make(reefs=[{"name": "rock", "polygon": [[9.0, 12.0], [11.0, 12.0], [11.0, 13.0], [9.0, 13.0]]}],
                   floaters={"positions": [[10.0, 10.0], [15.0, 19.5]]},
                   flow=[{"type": "uniform", "velocity_mps": [0.0, 0.2]}]))
    ev = steps(w, 12.0)
    lost = {e.index: e for e in ev if e.kind == "lost"}
    assert set(lost) == {0, 1}
    assert lost[0].detail == "stranded on rock" and lost[0].xy[1] >= 12.0
    assert lost[1].detail == "left the area"
    assert w.lost == 2 and w.collected == 0 and (w.floater_status == LOST).all()
    # a lost floater stays where it stranded and is never collected
    where = w.floater_xy[0].copy()
    w.boat.state.x, w.boat.state.y = float(where[0]), float(where[1] - 1.0)
    steps(w, 2.0)
    assert w.collected == 0 and np.array_equal(w.floater_xy[0], where)


def test_moving_obstacle_contact_counts_once():
    w = World(make(obstacles=[{"radius_m": 0.3, "start": [8.0, 2.0], "velocity_mps": [-0.4, 0.0]}]))
    w.set_command(0.0, 0.0)
    ev = steps(w, 30.0)       # passes right through the boat, then bounces off the west wall and comes back
    hits = [e for e in ev if e.kind == "obstacle_collision"]
    assert len(hits) == 2 and w.obstacle_collisions == 2 and w.collisions == 2
    assert w.min_clearance_obstacle_m < 0.0


def test_straight_obstacle_bounces_inside_the_area():
    w = World(make(obstacles=[{"radius_m": 0.5, "start": [18.0, 10.0], "velocity_mps": [0.7, 0.3]}]))
    xs, ys = [], []
    for _ in range(int(120 / w.dt_s)):
        w.step()
        xs.append(w.obstacle_xy[0, 0])
        ys.append(w.obstacle_xy[0, 1])
    assert min(xs) >= 0.5 - 1e-9 and max(xs) <= 19.5 + 1e-9
    assert min(ys) >= 0.5 - 1e-9 and max(ys) <= 19.5 + 1e-9
    assert np.hypot(*w.obstacle_velocity[0]) == pytest.approx(math.hypot(0.7, 0.3))
    assert min(xs) < 2.0 and max(xs) > 18.0      # it crossed the area, so it bounced


def test_waypoint_obstacle_loops_at_its_speed():
    wps = [[4.0, 10.0], [12.0, 10.0], [12.0, 16.0]]      # loop length 8 + 6 + 10 = 24 m
    w = World(make(obstacles=[{"radius_m": 0.3, "waypoints": wps, "speed_mps": 0.4}]))
    steps(w, 1.0)
    assert np.hypot(*w.obstacle_velocity[0]) == pytest.approx(0.4)
    steps(w, 24.0 / 0.4 - 1.0)                           # one full loop
    assert w.obstacle_xy[0] == pytest.approx([4.0, 10.0], abs=1e-6)
    steps(w, 25.0)                                       # 10 m along: past the first corner
    assert w.obstacle_xy[0] == pytest.approx([12.0, 12.0], abs=1e-6)


def test_mission_completes_only_with_nothing_remaining():
    w = World(make(floaters={"positions": [[10.0, 6.0]]}))
    assert w.state == STARTING
    drive_to(w, (18.0, 2.0), until=lambda w: math.hypot(w.boat.state.x - 18, w.boat.state.y - 2) < 0.2)
    assert w.state == RUNNING and not w.final_target_reached     # a floater is left
    drive_to(w, (10.0, 6.0), until=lambda w: w.collected == 1)
    ev = drive_to(w, (18.0, 2.0), until=lambda w: w.state == COMPLETED)
    assert w.state == COMPLETED and w.final_target_reached
    done = [e for e in ev if e.kind == "completed"]
    assert len(done) == 1
    end = w.mission()
    steps(w, 5.0)
    later = w.mission()
    assert later.state == COMPLETED and later.elapsed_s == end.elapsed_s == pytest.approx(done[0].t_s)


def test_segments_are_reached_in_order():
    sc = make(mission={"final_target": [18.0, 2.0], "segments": [{"final_target": [10.0, 10.0]},
                                                                  {"final_target": [18.0, 2.0]}]})
    w = World(sc)
    drive_to(w, (18.0, 2.0), until=lambda w: math.hypot(w.boat.state.x - 18, w.boat.state.y - 2) < 0.2)
    assert w.state == RUNNING and w.segment_index == 0            # skipped the first segment's target
    ev = drive_to(w, (10.0, 10.0), until=lambda w: w.segment_index == 1)
    assert [e.kind for e in ev].count("segment_reached") == 1
    drive_to(w, (18.0, 2.0), until=lambda w: w.state == COMPLETED)
    assert w.state == COMPLETED


def test_timeout():
    w = World(make(floaters={"positions": [[10.0, 10.0]]}), timeout_s=3.0)
    ev = steps(w, 5.0)
    assert w.state == TIMEOUT and [e.kind for e in ev].count("timeout") == 1
    assert w.mission().elapsed_s == pytest.approx(3.0)


def test_reef_geometry_matches_shapely():
    polys = [[[3.0, 3.0], [6.0, 2.0], [7.0, 5.0], [5.0, 4.0], [4.0, 6.0]],     # concave
             [[10.0, 10.0], [12.0, 10.0], [12.0, 14.0], [10.0, 14.0]]]
    reefs = [type("R", (), {"name": f"r{k}", "polygon": tuple(map(tuple, p))})() for k, p in enumerate(polys)]
    g = _ReefGeometry(reefs)
    shapes = [Polygon(p) for p in polys]
    rng = np.random.default_rng(11)
    pts = rng.uniform(0.0, 15.0, size=(400, 2))
    inside_idx = g.inside_any(pts)
    for (x, y), ki in zip(pts, inside_idx):
        exact = g.point_distances(float(x), float(y))
        for k, shp in enumerate(shapes):
            assert exact[k][0] == pytest.approx(shp.exterior.distance(Point(x, y)), abs=1e-9)
            assert exact[k][1] == shp.contains(Point(x, y))
        want = next((k for k, shp in enumerate(shapes) if shp.contains(Point(x, y))), -1)
        assert ki == want
    # the box lower bound never exceeds the true distance
    for x, y in pts[:50]:
        for (lb, _), (d, inside) in zip(g.point_distances(x, y, cutoff=0.0), g.point_distances(x, y)):
            assert inside or lb <= d + 1e-12
