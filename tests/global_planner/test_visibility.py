"""The visibility graph's cached queries (all-pairs table of the corners, what each point sees)
against the reference: Dijkstra over the whole graph, query points included, built from scratch."""
from __future__ import annotations

import math

import numpy as np
import pytest
from gp_testmaps import random_free_point, random_world
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from global_planner.visibility import VisibilityGraph


def reference_distances(vis: VisibilityGraph, pts: np.ndarray) -> np.ndarray:
    """Dijkstra over the corners and the query points, every free segment an edge."""
    world = vis.world
    nodes = np.vstack([vis.vertices, pts])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    free = world.segments_free(nodes[i], nodes[j])
    w = np.maximum(np.linalg.norm(nodes[i[free]] - nodes[j[free]], axis=1), 1e-12)
    g = coo_matrix((w, (i[free], j[free])), shape=(n, n)).tocsr()
    k = len(vis.vertices)
    d = dijkstra(g, directed=False, indices=np.arange(k, n))[:, k:]
    ok = world.points_free(pts)
    d[~ok, :] = np.inf
    d[:, ~ok] = np.inf
    np.fill_diagonal(d, np.where(ok, 0.0, np.inf))
    return d


@pytest.mark.parametrize("seed", range(6))
def test_cached_distances_equal_dijkstra_over_the_whole_graph(seed):
    world = random_world(seed)
    vis = VisibilityGraph(world)
    rng = np.random.default_rng(seed)
    pts = np.array([random_free_point(world, rng) for _ in range(6)] + [rng.uniform(0.0, 10.0, 2)])
    ref = reference_distances(vis, pts)
    for _ in range(2):                                  # asked again: from the caches
        d = vis.distances(pts)
        assert np.array_equal(np.isinf(d), np.isinf(ref))
        fin = np.isfinite(ref)
        assert d[fin] == pytest.approx(ref[fin], rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_cached_shortest_paths_are_the_reference_optimum_and_collision_free(seed):
    world = random_world(seed, max_reefs=5)
    vis = VisibilityGraph(world)
    rng = np.random.default_rng(50 + seed)
    for _ in range(8):
        a, b = random_free_point(world, rng), random_free_point(world, rng)
        ref = reference_distances(vis, np.array([a, b]))[0, 1]
        sp = vis.shortest_path(a, b)
        assert sp.connected == math.isfinite(ref)
        if sp.connected:
            assert sp.length_m == pytest.approx(ref, rel=1e-12)
            assert np.array_equal(sp.path[0], a) and np.array_equal(sp.path[-1], b)
            assert sp.length_m == pytest.approx(float(np.linalg.norm(np.diff(sp.path, axis=0), axis=1).sum()), rel=1e-12)
            assert world.path_is_free(sp.path).ok


def test_what_a_point_sees_is_kept_and_the_same_as_asked_afresh():
    world = random_world(3)
    vis = VisibilityGraph(world)
    rng = np.random.default_rng(3)
    pts = np.array([random_free_point(world, rng) for _ in range(5)])
    first = vis.distances(pts)
    assert len(vis._sight_cache) == len(pts)
    fresh = VisibilityGraph(world).distances(pts)
    assert np.array_equal(first, fresh)
    assert np.array_equal(vis.distances(pts[::-1]), first[::-1, ::-1])      # from the cache
    vis.sight_cache_size = 2                            # a full cache is emptied, never wrong
    more = np.array([random_free_point(world, rng) for _ in range(5)])
    assert np.array_equal(vis.distances(more), VisibilityGraph(world).distances(more))
    assert len(vis._sight_cache) <= 2
