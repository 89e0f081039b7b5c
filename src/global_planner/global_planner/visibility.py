"""Visibility-graph shortest paths on the buffered obstacles (pure numpy + shapely + scipy).

Shortest collision-free paths among polygons bend only at reflex corners of the free space, so
the graph's vertices are those corners (taken from the free space computed with a slightly larger
clearance, so they lie just outside the blocked region); an edge is any pair whose segment passes
``CollisionWorld.segments_free``. Dijkstra (scipy.sparse.csgraph) gives the shortest distances
between all corners once; a query between two points is then the straight segment when it is
free, else the best of point -> a corner it sees -> ... -> a corner the other sees -> point (what
each point sees is kept per point). That is the optimum with respect to the same polygonal
obstacles the planner uses: the reference for the length ratios in bench/planner.py, and the
obstacle-aware distance oracle of the cleaning order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import MultiPolygon
from shapely.geometry.polygon import orient

from .collision import CollisionWorld


def _reflex_vertices(geom, world: CollisionWorld) -> np.ndarray:
    polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else ([geom] if not geom.is_empty else [])
    out = []
    for p in polys:
        p = orient(p, 1.0)                    # interior on the left of every ring
        for ring in [p.exterior, *p.interiors]:
            c = np.asarray(ring.coords, dtype=float)[:-1]
            if len(c) < 3:
                continue
            prev, nxt = np.roll(c, 1, axis=0), np.roll(c, -1, axis=0)
            a, b = c - prev, nxt - c
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            out.append(c[cross < 0.0])        # right turn: interior angle > 180 deg
    if not out:
        return np.zeros((0, 2))
    v = np.vstack(out)
    return v[world.points_free(v)]


@dataclass(frozen=True)
class ShortestPath:
    """VisibilityGraph.shortest_path: the optimum between two points."""
    length_m: float               # inf when there is no collision-free path
    path: np.ndarray              # (N, 2) a ... b; (0, 2) when there is none

    @property
    def connected(self) -> bool:
        return math.isfinite(self.length_m)


class VisibilityGraph:
    """Reflex corners of the free space and the free segments between them; the shortest
    distances between the corners (all pairs, computed once) and what each queried point sees
    (kept per point) make a query a few array operations."""

    sight_cache_size = 4096              # points whose view of the corners is kept

    def __init__(self, world: CollisionWorld, offset_m: float | None = None, chunk: int = 20000) -> None:
        self.world = world
        eps = offset_m if offset_m is not None else max(1e-4, 1e-3 * world.clearance_m)
        self.offset_m = eps          # the corners lie this far outside the buffered reefs
        q = world.settings.buffer_quad_segs
        grown = [r.buffer(world.buffer_distance_m + eps, quad_segs=q) for r in world.reefs]
        inset = world.boundary.buffer(-(world.clearance_m + eps), join_style="mitre", mitre_limit=10.0)
        free = inset.difference(shapely.union_all(grown)) if grown else inset
        self.vertices = _reflex_vertices(free, world)
        n = len(self.vertices)
        ii, jj = np.triu_indices(n, k=1)
        keep = np.zeros(len(ii), dtype=bool)
        for s in range(0, len(ii), chunk):
            keep[s:s + chunk] = world.segments_free(self.vertices[ii[s:s + chunk]], self.vertices[jj[s:s + chunk]])
        self._ei, self._ej = ii[keep], jj[keep]
        self._ew = np.linalg.norm(self.vertices[self._ei] - self.vertices[self._ej], axis=1)
        self._table: tuple[np.ndarray, np.ndarray] | None = None
        self._clear: np.ndarray | None = None
        self._sight_cache: dict[tuple[float, float], np.ndarray] = {}
        self._via_cache: dict[tuple[float, float], np.ndarray] = {}

    @property
    def edge_count(self) -> int:
        return int(len(self._ei))

    def forget_points(self) -> None:
        """Drop what the queried points see (it is computed again when asked)."""
        self._sight_cache.clear()
        self._via_cache.clear()

    # ------------------------------------------------------------------ caches
    def _vertex_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, n) shortest distances between the vertices and the predecessor matrix (computed
        once: the graph of the buffered reefs does not change)."""
        if self._table is None:
            n = len(self.vertices)
            g = coo_matrix((np.maximum(self._ew, 1e-12), (self._ei, self._ej)), shape=(n, n)).tocsr()
            self._table = dijkstra(g, directed=False, return_predecessors=True)
        return self._table

    def _vertex_clear(self) -> np.ndarray:
        """(n,) the clearance grid's lower bounds at the vertices (computed once)."""
        if self._clear is None:
            self._clear = self.world.clearance_grid.lower_bound(self.vertices)
        return self._clear

    def _sight(self, p: np.ndarray) -> np.ndarray:
        """(n,) distance from p to each vertex it sees (a free segment), inf to the others; kept
        per point (the planner asks about the same points again and again)."""
        key = (float(p[0]), float(p[1]))
        hit = self._sight_cache.get(key)
        if hit is None:
            v = self.vertices
            free = np.zeros(0, dtype=bool)
            if len(v):
                # the clearance grid's bounds at the ends: p's once, the vertices' kept
                clear_p = self.world.clearance_grid.lower_bound(np.reshape(p, (1, 2)))
                free = self.world.segments_free(np.broadcast_to(p, v.shape), v, np.broadcast_to(clear_p, len(v)),
                                                self._vertex_clear())
            hit = np.where(free, np.hypot(v[:, 0] - p[0], v[:, 1] - p[1]), np.inf)
            if len(self._sight_cache) >= self.sight_cache_size:
                self.forget_points()
            self._sight_cache[key] = hit
        return hit

    def _via_vertices(self, a: np.ndarray) -> np.ndarray:
        """(n,) shortest distance from a to each vertex through the graph; kept per point with
        what it sees (it follows from that and the vertex table)."""
        key = (float(a[0]), float(a[1]))
        hit = self._via_cache.get(key)
        if hit is None:
            d, _ = self._vertex_table()
            la = self._sight(a)
            seen = np.flatnonzero(np.isfinite(la))
            hit = np.full(len(self.vertices), np.inf) if len(seen) == 0 else (la[seen, None] + d[seen]).min(axis=0)
            self._via_cache[key] = hit
        return hit

    # ------------------------------------------------------------------ queries
    def distances(self, points) -> np.ndarray:
        """(K, K) shortest collision-free distances between the points [m] (inf if unreachable
        or a point is not free): the straight segment when it is free, else the best way through
        the vertices (a shortest path among polygons bends only at their reflex corners)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        k = len(pts)
        ok = self.world.points_free(pts)
        d = np.full((k, k), np.inf)
        if len(self.vertices):
            via = np.stack([self._via_vertices(p) for p in pts])                  # (K, n)
            sight = np.stack([self._sight(p) for p in pts])                       # (K, n)
            d = (via[:, None, :] + sight[None, :, :]).min(axis=2)
        if k > 1:
            a, b = np.triu_indices(k, k=1)
            free = self.world.segments_free(pts[a], pts[b])
            direct = np.where(free, np.hypot(*(pts[a] - pts[b]).T), np.inf)
            d[a, b] = np.minimum(d[a, b], direct)
            d[b, a] = np.minimum(d[b, a], direct)
        d = np.minimum(d, d.T)
        d[~ok, :] = np.inf
        d[:, ~ok] = np.inf
        np.fill_diagonal(d, np.where(ok, 0.0, np.inf))
        return d

    def distance(self, a, b) -> float:
        """distances([a, b])[0, 1] for one pair of points, without the rest of the matrix: the
        same candidates (through the vertices either way round, the straight segment), and a
        minimum does not depend on the order it is taken in [m]."""
        pts = np.asarray([a, b], dtype=float).reshape(2, 2)
        if not self.world.points_free(pts).all():
            return math.inf
        best = math.inf
        if len(self.vertices):
            best = min(float((self._via_vertices(pts[0]) + self._sight(pts[1])).min()),
                       float((self._via_vertices(pts[1]) + self._sight(pts[0])).min()))
        if self.world.segments_free(pts[:1], pts[1:])[0]:
            best = min(best, float(np.hypot(*(pts[:1] - pts[1:]).T)[0]))
        return best

    def shortest_path(self, a, b) -> ShortestPath:
        """The shortest collision-free polyline a ... b."""
        pts = np.asarray([a, b], dtype=float).reshape(2, 2)
        a, b = pts
        if not self.world.points_free(pts).all():
            return ShortestPath(math.inf, np.zeros((0, 2)))
        if self.world.segments_free(a, b)[0]:
            return ShortestPath(float(np.hypot(*(b - a))), pts.copy())
        if not len(self.vertices):
            return ShortestPath(math.inf, np.zeros((0, 2)))
        d, pred = self._vertex_table()
        la, lb = self._sight(a), self._sight(b)
        total = la[:, None] + d + lb[None, :]
        u, v = np.unravel_index(int(np.argmin(total)), total.shape)
        if not math.isfinite(total[u, v]):
            return ShortestPath(math.inf, np.zeros((0, 2)))
        chain = [int(v)]
        while chain[-1] != u:
            chain.append(int(pred[u, chain[-1]]))
        return ShortestPath(float(total[u, v]), np.vstack([a, self.vertices[chain[::-1]], b]))
