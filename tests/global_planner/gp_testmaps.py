"""Seeded random maps and independent ground-truth checks for the global planner tests."""
from __future__ import annotations

import numpy as np
from shapely.geometry import LineString, Point, Polygon, box

from global_planner.collision import CollisionSettings, CollisionWorld

CLEARANCE = 0.75


def random_world(seed: int, size: float = 10.0, max_reefs: int = 4) -> CollisionWorld:
    """A size x size area with 1..max_reefs random convex-ish polygons (seeded)."""
    rng = np.random.default_rng(seed)
    reefs: list[Polygon] = []
    for _ in range(int(rng.integers(1, max_reefs + 1))):
        c = rng.uniform(0.2 * size, 0.8 * size, 2)
        r = rng.uniform(0.05, 0.15) * size
        k = int(rng.integers(3, 7))
        a = np.sort(rng.uniform(0.0, 2.0 * np.pi, k))
        p = Polygon(np.c_[c[0] + r * np.cos(a), c[1] + r * np.sin(a)])
        if p.is_valid and p.area > 0.01 * size:
            reefs.append(p)
    if not reefs:
        reefs.append(box(0.45 * size, 0.45 * size, 0.55 * size, 0.55 * size))
    return CollisionWorld(box(0.0, 0.0, size, size), reefs, CollisionSettings(0.25, 0.5))


def random_free_point(world: CollisionWorld, rng) -> np.ndarray:
    x0, y0, x1, y1 = world.bounds
    while True:
        p = rng.uniform((x0, y0), (x1, y1))
        if world.point_free(p):
            return p


def assert_path_clear(world: CollisionWorld, path, start, goal, clearance: float = CLEARANCE) -> None:
    """Ground truth with plain shapely on the raw reefs: every segment keeps the clearance, stays in
    the area inset, and the path starts and ends exactly where asked."""
    path = np.asarray(path)
    assert path.ndim == 2 and path.shape[1] == 2 and len(path) >= 2
    assert np.array_equal(path[0], np.asarray(start, dtype=float)), (path[0], start)
    assert np.array_equal(path[-1], np.asarray(goal, dtype=float)), (path[-1], goal)
    line = LineString(path)
    for r in world.reefs:
        assert r.distance(line) >= clearance - 1e-9, f"path passes {r.distance(line):.4f} m from a reef"
    assert world.boundary.exterior.distance(line) >= clearance - 1e-9
    assert world.boundary.contains(Point(path[0]))
