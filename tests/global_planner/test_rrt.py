"""RRT* (traditional and improved) and its collision model against plain-shapely ground truth."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from gp_testmaps import CLEARANCE, assert_path_clear, random_free_point, random_world
from shapely.geometry import LineString, Point, Polygon, box

from asv_world.scenario import load_scenario
from global_planner.collision import CollisionSettings, CollisionWorld, polyline_length
import shapely

from global_planner.rrt import CleaningPoints, RrtSettings, compute_band, cut_corners, plan_rrt, shortcut_path
from global_planner.visibility import VisibilityGraph
from rostest_helpers import REPO

PAPER = load_scenario(REPO / "bringup" / "scenarios" / "uniform_0p10.yaml")
CHEAP = dict(step_size_m=0.5, goal_tolerance_m=0.5, max_iterations=2000, refine_iterations=30)
FAST = dict(step_size_m=0.8, goal_tolerance_m=0.8, rewire_radius_max_m=1.6, max_iterations=1500, refine_iterations=10)


@pytest.fixture(scope="module")
def paper_world() -> CollisionWorld:
    return CollisionWorld.from_scenario(PAPER)


# ------------------------------------------------------------------ collision model
@pytest.mark.parametrize("seed", range(5))
def test_segment_checks_agree_with_true_distance(seed):
    """Conservative and tight: a segment closer than the clearance to a reef is never free; one
    farther than the circumscribed buffer (0.75 / cos(pi/16)) is always free."""
    w = random_world(seed)
    rng = np.random.default_rng(100 + seed)
    a = rng.uniform(0.8, 9.2, (400, 2))
    b = a + rng.normal(0.0, 2.0, (400, 2))
    b = np.clip(b, 0.8, 9.2)
    free = w.segments_free(a, b)
    for ok, p, q in zip(free, a, b):
        d = min(r.distance(LineString([p, q])) for r in w.reefs)
        if d < CLEARANCE:
            assert not ok
        if d > w.buffer_distance_m + 1e-9:
            assert ok


@pytest.mark.parametrize("seed", range(6))
def test_buffered_reef_boundary_keeps_the_clearance_at_any_corner_angle(seed):
    # quadrilaterals with odd corner angles (GEOS splits such arcs into chords a little longer
    # than a 16th of a circle: 1 / cos(pi / 16) alone left chords 0.7495 m from the reef)
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0.0, 2.0 * math.pi, 4))
    reef = Polygon(np.column_stack([5.0 + 1.5 * np.cos(ang), 5.0 + rng.uniform(0.8, 1.5, 4) * np.sin(ang)]))
    w = CollisionWorld(box(0, 0, 10, 10), [reef], CollisionSettings(0.25, 0.5))
    assert reef.distance(w.buffered[0].exterior) >= CLEARANCE
    assert w.buffer_distance_m >= CLEARANCE / math.cos(math.pi / 16) and w.buffer_distance_m < CLEARANCE * 1.05


@pytest.mark.parametrize("xy,free", [((5.0, 6.74), False), ((5.0, 6.80), True), ((6.5, 6.5), False), ((6.57, 6.57), True),
                                     ((6.0 + 0.75 / math.sqrt(2) - 0.01, 6.0 + 0.75 / math.sqrt(2) - 0.01), False),
                                     ((0.74, 3.0), False), ((0.77, 3.0), True), ((5.0, 5.0), False)])
def test_point_clearance_edges(xy, free):
    w = CollisionWorld(box(0, 0, 10, 10), [box(4, 4, 6, 6)], CollisionSettings(0.25, 0.5))
    assert w.point_free(xy) is free


@pytest.mark.parametrize("seed", range(4))
def test_clearance_grid_bounds_the_true_distance_from_below(seed):
    w = random_world(seed)
    pts = np.random.default_rng(seed).uniform(-0.5, 10.5, (500, 2))
    true = shapely.distance(w.blocked, shapely.points(pts))
    lb = w.clearance_grid.lower_bound(pts)
    assert np.all(lb <= true + 1e-12)
    assert np.allclose([w.clearance_grid.lower_bound_at(x, y) for x, y in pts], lb, atol=1e-12)
    inside = w.points_free(pts)
    assert np.median(true[inside] - lb[inside]) < w.clearance_grid.h       # and not much below


@pytest.mark.parametrize("seed", range(5))
def test_segment_checks_with_the_grid_give_the_plain_shapely_answer(seed):
    """Ground truth: plain shapely on the blocked region (and the area's box). The grid accepts a
    good share of the segments itself; none of them may differ."""
    w = random_world(seed)
    rng = np.random.default_rng(200 + seed)
    a = rng.uniform(-0.2, 10.2, (600, 2))
    b = a + rng.normal(0.0, rng.choice([0.3, 1.5]), (600, 2))
    coords = np.stack([a, b], axis=1)
    in_box = ((coords >= 0.0) & (coords <= 10.0)).all(axis=(1, 2))
    truth = in_box & ~shapely.intersects(w.blocked, shapely.linestrings(coords))
    assert np.array_equal(w.segments_free(a, b), truth)
    assert [w.segment_free(p, q) for p, q in zip(a, b)] == truth.tolist()
    g = w.clearance_grid
    by_grid = in_box & (g.lower_bound(a) + g.lower_bound(b) > np.hypot(*(b - a).T))
    assert by_grid.sum() >= 0.2 * truth.sum()


@pytest.mark.parametrize("seed", range(4))
def test_usable_points_are_the_free_ones_and_those_within_reach_of_them(seed):
    # ground truth: free (plain shapely on the blocked region) or within reach of the free space
    w = random_world(seed)
    pts = np.random.default_rng(seed).uniform(-1.0, 11.0, (5000, 2))
    free = ((pts >= 0.0) & (pts <= 10.0)).all(axis=1) & ~shapely.intersects_xy(w.blocked, pts[:, 0], pts[:, 1])
    for reach in (0.0, 0.35, 0.55, 1.2):
        near = shapely.distance(w.free, shapely.points(pts)) < reach
        truth = free | near
        got = w.points_usable(pts, reach)
        # the grown region is a polygon: exact up to its chords (a hair inside the true offset)
        off = got != truth
        assert off.mean() < 0.002 and np.all(np.abs(shapely.distance(w.free, shapely.points(pts[off])) - reach) < 0.01)
        assert [w.point_usable(p, reach) for p in pts[:300]] == got[:300].tolist()
        assert np.array_equal(w.snappable(pts[:300], reach), [w.snap_to_free(p, reach) is not None for p in pts[:300]])


@pytest.mark.parametrize("seed", range(3))
def test_snappable_is_snap_to_free_for_points_round_the_clearance(seed):
    # ground truth: snap_to_free point by point; the points lie round the clearance's edge (where
    # the rings decide) and beyond the reach (where none can free them)
    w = random_world(seed)
    rng = np.random.default_rng(50 + seed)
    edge = np.vstack([np.asarray(b.exterior.coords) for b in w.buffered])
    pts = edge[rng.integers(0, len(edge), 1500)] + rng.normal(0.0, 0.5, (1500, 2))
    for reach in (0.2, 0.35, 0.9):
        want = [w.snap_to_free(p, reach) is not None for p in pts]
        assert np.array_equal(w.snappable(pts, reach), want)
        assert 0 < sum(want) < len(pts)


def test_nearest_obstacle_points_match_shapely():
    w = random_world(3)
    from shapely.ops import nearest_points
    q = np.array([2.0, 7.5])
    pts, d = w.nearest_obstacle_points(q)
    shapes = [*w.reefs, w.boundary.exterior]
    assert len(pts) == len(shapes)
    for p, dist, s in zip(pts, d, shapes):
        ref = nearest_points(s, Point(q))[0]
        assert dist == pytest.approx(s.distance(Point(q)), abs=1e-9)
        assert np.allclose(p, [ref.x, ref.y], atol=1e-9)
    near, _ = w.nearest_obstacle_points(q, within_m=float(np.sort(d)[1]) + 1e-9)
    assert len(near) == 2


@pytest.mark.parametrize("seed", range(3))
def test_nearest_obstacle_points_within_a_reach_are_those_of_all_obstacles_that_close(seed):
    # the grid's short list of obstacles per node must not drop one that is within the reach
    w = random_world(seed)
    for q in np.random.default_rng(seed).uniform(0.0, 10.0, (200, 2)):
        pts_all, d_all = w.nearest_obstacle_points(q)
        pts, d = w.nearest_obstacle_points(q, within_m=1.5)
        keep = d_all < 1.5
        assert np.array_equal(pts, pts_all[keep]) and np.array_equal(d, d_all[keep])


# ------------------------------------------------------------------ every returned path is clear
def test_random_maps_paths_clear_and_never_shorter_than_optimum():
    """200 seeded maps, both variants (alternating): every success is collision-free by plain
    shapely, starts and ends where asked and is no shorter than the visibility-graph optimum;
    unreachable goals fail with a reason, reachable ones are (almost always) solved."""
    solved = reachable = 0
    for seed in range(200):
        w = random_world(seed)
        rng = np.random.default_rng(seed)
        start, goal = random_free_point(w, rng), random_free_point(w, rng)
        variant = "improved" if seed % 2 else "rrt_star"
        res = plan_rrt(w, start, goal, RrtSettings.for_variant(variant, seed=seed, **FAST))
        vis = VisibilityGraph(w)
        opt = vis.shortest_path(start, goal).length_m
        if math.isfinite(opt):
            reachable += 1
        if res.success:
            solved += 1
            assert_path_clear(w, res.path, start, goal)
            assert res.length_m == pytest.approx(polyline_length(res.path))
            # the optimum wraps the buffers grown by the graph's offset (its corners lie outside
            # them): longer than the true one by at most the offset times the angle turned
            assert res.length_m >= opt - 2.0 * math.pi * vis.offset_m * len(w.reefs) - 1e-9
            assert 0 <= res.iterations_to_first_solution <= res.iterations <= FAST["max_iterations"]
            assert res.node_count <= res.iterations + 1
        else:
            assert res.failure_reason and len(res.path) == 0
        if not math.isfinite(opt):
            assert not res.success
    assert reachable >= 150
    assert solved >= 0.95 * reachable


# ------------------------------------------------------------------ explicit errors
@pytest.mark.parametrize("start,goal,fragment", [
    ((5.0, 5.0), (9.0, 9.0), "start (5.00, 5.00) is inside obstacle 'reef_0'"),
    ((1.0, 1.0), (5.0, 5.0), "goal (5.00, 5.00) is inside obstacle 'reef_0'"),
    ((1.0, 1.0), (6.5, 5.0), "goal (6.50, 5.00) is 0.50 m from obstacle 'reef_0'"),
    ((0.3, 1.0), (9.0, 9.0), "closer than the clearance"),
    ((1.0, 1.0), (12.0, 5.0), "outside the area"),
    ((math.nan, 1.0), (9.0, 9.0), "not finite"),
])
def test_start_or_goal_blocked_is_an_explicit_error(start, goal, fragment):
    w = CollisionWorld(box(0, 0, 10, 10), [box(4, 4, 6, 6)], CollisionSettings(0.25, 0.5))
    res = plan_rrt(w, start, goal, RrtSettings.for_variant("improved", **CHEAP))
    assert not res.success
    assert fragment in res.failure_reason
    assert res.path.shape == (0, 2)


def test_enclosed_goal_fails_within_budget():
    ring = box(3, 3, 7, 7).difference(box(4.9, 4.9, 5.1, 5.1))     # the goal is walled in
    w = CollisionWorld(box(0, 0, 10, 10), [ring], CollisionSettings(0.05, 0.0))
    res = plan_rrt(w, (1.0, 1.0), (5.0, 5.0), RrtSettings(max_iterations=300, step_size_m=0.5))
    assert not res.success and "no path within 300 iterations" in res.failure_reason


# ------------------------------------------------------------------ the paper's claim, measured
def test_improved_needs_fewer_iterations_than_rrt_star_on_paper_map(paper_world):
    it = {}
    for variant in ("rrt_star", "improved"):
        runs = [plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target,
                         RrtSettings.for_variant(variant, seed=s, refine_iterations=0)) for s in range(15)]
        assert all(r.success for r in runs)
        it[variant] = float(np.median([r.iterations_to_first_solution for r in runs]))
    assert it["improved"] < it["rrt_star"], it


def test_deterministic_for_a_seed(paper_world):
    s = RrtSettings.for_variant("improved", seed=11, **CHEAP)
    a = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, s)
    b = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, s)
    c = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, dataclasses.replace(s, seed=12))
    assert np.array_equal(a.path, b.path) and a.iterations == b.iterations
    assert not np.array_equal(a.path, c.path)


# ------------------------------------------------------------------ anytime refinement
@pytest.mark.parametrize("seed", range(6))
def test_anytime_refinement_stops_only_within_the_ratio_of_the_bound(paper_world, seed):
    """With the visibility-graph optimum as the bound, a leg either stops at its first solution
    (its length within refine_stop_ratio of the bound) or refines for refine_iterations as it
    does without one; off (ratio 0) or without a bound it is the plain search."""
    opt = VisibilityGraph(paper_world).shortest_path(PAPER.start_xy, PAPER.final_target).length_m
    base = RrtSettings.for_variant("improved", seed=seed, refine_iterations=40)
    plain = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, base)
    off = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, dataclasses.replace(base, refine_stop_ratio=0.0),
                   lower_bound_m=opt)
    assert np.array_equal(off.path, plain.path) and off.iterations == plain.iterations
    for ratio in (1.02, 1.2):
        r = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target,
                     dataclasses.replace(base, refine_stop_ratio=ratio), lower_bound_m=opt)
        assert r.success and r.iterations_to_first_solution == plain.iterations_to_first_solution
        assert r.length_m >= opt - 1e-3                        # a bound: nothing beats the optimum
        if r.iterations == r.iterations_to_first_solution:      # stopped at the first solution
            assert r.length_m <= ratio * opt + 1e-9
        else:                                                   # refined exactly as without the bound
            assert np.array_equal(r.path, plain.path) and r.iterations == plain.iterations
    loose = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target,
                     dataclasses.replace(base, refine_stop_ratio=2.0), lower_bound_m=opt)
    assert loose.iterations == loose.iterations_to_first_solution < plain.iterations


def test_anytime_refinement_never_stops_on_a_bound_out_of_reach(paper_world):
    # a bound no path attains (half the optimum): the search refines as without it
    opt = VisibilityGraph(paper_world).shortest_path(PAPER.start_xy, PAPER.final_target).length_m
    base = RrtSettings.for_variant("improved", seed=3, refine_iterations=25)
    plain = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, base)
    r = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, base, lower_bound_m=0.5 * opt)
    assert np.array_equal(r.path, plain.path) and r.iterations == plain.iterations
    assert r.iterations == r.iterations_to_first_solution + 25


# ------------------------------------------------------------------ band (eq. 2, Table 1)
def _band_world():
    # one reef on the start-goal line (y in [4, 7]), one off it (ignored: not an initial obstacle)
    return CollisionWorld(box(0, 0, 20, 12), [box(9, 4, 11, 7), box(15, 9, 17, 11)], CollisionSettings(0.25, 0.5))


@pytest.mark.parametrize("extra", [0, 2])
def test_band_offsets_until_each_side_clears_the_initial_obstacles(extra):
    w = _band_world()
    d = w.buffer_distance_m                         # 0.7647 m: the buffered reef spans y in [3.235, 7.765]
    band = compute_band(w, (1.0, 5.0), (19.0, 5.0), 0.5, extra)
    assert band.initial_obstacles == (0,)
    # upward: 5 + k 0.5 > 7 + d  -> k = 6 (3.0 m); downward: 5 - k 0.5 < 4 - d -> k = 4 (2.0 m)
    assert band.t_plus == pytest.approx(0.5 * (6 + extra))
    assert band.t_minus == pytest.approx(0.5 * (4 + extra))
    assert math.ceil((7 + d - 5) / 0.5) == 6 and math.ceil((5 - 4 + d) / 0.5) == 4
    assert band.contains([(10.0, 5.0 + band.t_plus - 1e-6), (10.0, 5.0 - band.t_minus + 1e-6)]).all()
    assert not band.contains([(10.0, 5.0 + band.t_plus + 1e-3), (10.0, 5.0 - band.t_minus - 1e-3)]).any()
    # the final offsets really clear the initial obstacle, the one before does not (upwards)
    up = lambda t: LineString([(1.0, 5.0 + t), (19.0, 5.0 + t)])
    assert not w.buffered[0].intersects(up(0.5 * 6)) and w.buffered[0].intersects(up(0.5 * 5))


def test_band_restricts_the_samples_and_tree(paper_world):
    """With the band on and an ample patience, every tree node lies in the band: path nodes show it."""
    s = RrtSettings.for_variant("rrt_star", use_band=True, seed=4, goal_bias=0.0, band_patience_iterations=10**6,
                                **CHEAP)
    res = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, s)
    assert res.success and res.band is not None and res.band_widenings == 0
    assert res.band.contains(res.path).all()


def test_a_guide_makes_the_band_its_corridor(paper_world):
    """With a guide (the visibility graph's path) the samples, and so the tree, stay in the
    corridor round it; without band_follows_guide eq. 2's band is used as before."""
    from global_planner.rrt import Corridor
    guide = VisibilityGraph(paper_world).shortest_path(PAPER.start_xy, PAPER.final_target).path
    s = RrtSettings.for_variant("rrt_star", use_band=True, seed=4, goal_bias=0.0, band_patience_iterations=10**6,
                                **CHEAP)
    res = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, s, guide=guide)
    assert res.success and isinstance(res.band, Corridor) and res.band_widenings == 0
    assert res.band.contains(res.path).all() and res.band.contains(guide).all()
    # every sample point lies in the corridor, the bands in proportion to their lengths
    rng = np.random.default_rng(0)
    pts = np.array([res.band.point(*rng.random(2)) for _ in range(2000)])
    assert res.band.contains(pts).all()
    share = np.array([b.contains(pts).mean() for b in res.band.bands])
    lengths = np.array([b.s_max - b.s_min for b in res.band.bands])
    assert np.all(share >= 0.5 * lengths / lengths.sum())
    plain = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, dataclasses.replace(s, band_follows_guide=False),
                     guide=guide)
    assert not isinstance(plain.band, Corridor) and plain.band.initial_obstacles


def test_band_widens_when_it_holds_no_path():
    # a wall across the whole band forces the detour far outside it
    w = CollisionWorld(box(0, 0, 20, 20), [box(9, 0, 11, 16)], CollisionSettings(0.25, 0.5))
    s = RrtSettings.for_variant("rrt_star", use_band=True, seed=1, band_patience_iterations=200, delta_s_m=0.5,
                                band_extra_steps=0, max_iterations=20000, refine_iterations=10)
    res = plan_rrt(w, (2.0, 2.0), (18.0, 2.0), s)
    assert res.success and res.band_widenings >= 1
    assert res.path[:, 1].max() > 16.7


# ------------------------------------------------------------------ key nodes (Figure 4), shortcut
def test_cleaning_point_near_the_path_becomes_a_key_node():
    w = CollisionWorld(box(0, 0, 20, 6), [], CollisionSettings(0.25, 0.5))
    # a floater drifting north, 0.6 m below the straight line at the moment the boat passes x = 8
    speed = 0.8
    t_pass = 7.0 / speed
    cp = CleaningPoints(np.array([[8.0, 3.0 - 0.6 - 0.05 * t_pass]]), np.array([[0.0, 0.05]]), 0.0, speed)
    on = RrtSettings.for_variant("improved", seed=2, **CHEAP)
    res = plan_rrt(w, (1.0, 3.0), (19.0, 3.0), on, cp)
    assert res.success and res.key_points == (0,)
    k = res.key_node_indices[0]
    t_k = res.key_times_s[0]
    assert np.allclose(res.path[k], cp.at(t_k)[0], atol=0.3)       # the floater is there then (re-timed)
    assert np.hypot(*(res.path[k] - cp.at(t_pass)[0])) < 0.3
    off = plan_rrt(w, (1.0, 3.0), (19.0, 3.0), dataclasses.replace(on, use_key_nodes=False), cp)
    assert off.key_points == ()
    far = CleaningPoints(np.array([[8.0, 0.9]]), np.zeros((1, 2)), 0.0, speed)   # 2.1 m off the line
    assert plan_rrt(w, (1.0, 3.0), (19.0, 3.0), on, far).key_points == ()


def test_shortcut_never_lengthens_and_keeps_key_nodes(paper_world):
    res = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, RrtSettings.for_variant("rrt_star", seed=5, **CHEAP))
    keep = (len(res.path) // 2,)
    short = shortcut_path(paper_world, res.path, keep)
    assert polyline_length(short.path) <= res.length_m + 1e-9
    assert np.array_equal(short.path[short.keep[0]], res.path[keep[0]])
    assert paper_world.path_is_free(short.path).ok


def test_corner_cuts_pull_a_wide_corner_in_to_the_optimum():
    # a 3-point path round one reef, far wide of it: the greedy shortcut cannot shorten it (the
    # corner node is needed), the partial shortcuts pull it in to the taut path
    w = CollisionWorld(box(0, 0, 12, 12), [box(4, 0, 6, 5)], CollisionSettings(0.25, 0.5))
    start, goal = np.array([2.0, 2.0]), np.array([8.0, 2.0])
    wide = np.array([start, [5.0, 10.5], goal])
    assert w.path_is_free(wide).ok
    opt = VisibilityGraph(w).shortest_path(start, goal).length_m
    assert polyline_length(shortcut_path(w, wide).path) == pytest.approx(polyline_length(wide))
    lengths = [polyline_length(cut_corners(w, wide, (), passes).path) for passes in (0, 1, 2, 3, 6)]
    assert all(b <= a + 1e-12 for a, b in zip(lengths, lengths[1:]))
    assert lengths[0] > 1.5 * opt and lengths[1] < 1.15 * opt and lengths[-1] < 1.02 * opt
    tight = cut_corners(w, wide, (), 6).path
    assert w.path_is_free(tight).ok and np.array_equal(tight[0], start) and np.array_equal(tight[-1], goal)


def test_corner_cuts_keep_key_nodes_and_never_lengthen(paper_world):
    res = plan_rrt(paper_world, PAPER.start_xy, PAPER.final_target, RrtSettings.for_variant("rrt_star", seed=5, **CHEAP))
    keep = (len(res.path) // 2,)
    t = cut_corners(paper_world, res.path, keep, 3)
    assert polyline_length(t.path) <= res.length_m + 1e-9
    assert np.array_equal(t.path[t.keep[0]], res.path[keep[0]])
    assert paper_world.path_is_free(t.path).ok


@pytest.mark.parametrize("field,value", [("step_size_m", 0.0), ("goal_bias", 1.5), ("max_iterations", 0),
                                         ("delta_s_m", -1.0), ("rho0_m", math.nan), ("band_growth", 1.0),
                                         ("corner_cut_passes", -1), ("corridor_steps", 0),
                                         ("refine_stop_ratio", 0.5), ("refine_stop_ratio", math.inf)])
def test_settings_reject_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        RrtSettings(**{field: value})
