"""Visibility-graph shortest paths on the buffered obstacles (pure numpy + shapely + scipy).

Shortest collision-free paths among polygons bend only at reflex corners of the free space, so
the graph's vertices are those corners (taken from the free space computed with a slightly larger
clearance, so they lie just outside the blocked region), plus the query points; an edge is any
pair whose segment passes ``CollisionWorld.segments_free``. Dijkstra (scipy.sparse.csgraph) gives
the optimum with respect to the same polygonal obstacles the planner uses: the reference for the
length ratios in bench/planner.py, and the obstacle-aware distance oracle of the cleaning order.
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
    """Reflex corners of the free space and the free segments between them."""

    def __init__(self, world: CollisionWorld, offset_m: float | None = None, chunk: int = 20000) -> None:
        self.world = world
        eps = offset_m if offset_m is not None else max(1e-4, 1e-3 * world.clearance_m)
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

    @property
    def edge_count(self) -> int:
        return int(len(self._ei))

    def _graph(self, points: np.ndarray):
        """Sparse graph of the vertices plus the query points (indices n .. n+k-1)."""
        v = self.vertices
        n, k = len(v), len(points)
        rows, cols, w = [self._ei], [self._ej], [self._ew]
        if n:
            pi = np.repeat(np.arange(k), n)
            vi = np.tile(np.arange(n), k)
            free = self.world.segments_free(points[pi], v[vi])
            rows.append(n + pi[free])
            cols.append(vi[free])
            w.append(np.linalg.norm(points[pi[free]] - v[vi[free]], axis=1))
        if k > 1:
            a, b = np.triu_indices(k, k=1)
            free = self.world.segments_free(points[a], points[b])
            rows.append(n + a[free])
            cols.append(n + b[free])
            w.append(np.linalg.norm(points[a[free]] - points[b[free]], axis=1))
        r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
        ww = np.maximum(ww, 1e-12)            # csgraph drops explicit zeros
        size = n + k
        return coo_matrix((ww, (r, c)), shape=(size, size)).tocsr(), n

    def distances(self, points) -> np.ndarray:
        """(K, K) shortest collision-free distances between the points [m] (inf if unreachable
        or a point is not free)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        ok = self.world.points_free(pts)
        g, n = self._graph(pts)
        d = dijkstra(g, directed=False, indices=np.arange(n, n + len(pts)))[:, n:]
        d[~ok, :] = np.inf
        d[:, ~ok] = np.inf
        np.fill_diagonal(d, np.where(ok, 0.0, np.inf))
        return d

    def shortest_path(self, a, b) -> ShortestPath:
        """The shortest collision-free polyline a ... b."""
        pts = np.asarray([a, b], dtype=float).reshape(2, 2)
        if not self.world.points_free(pts).all():
            return ShortestPath(math.inf, np.zeros((0, 2)))
        g, n = self._graph(pts)
        dist, pred = dijkstra(g, directed=False, indices=n, return_predecessors=True)
        if not math.isfinite(dist[n + 1]):
            return ShortestPath(math.inf, np.zeros((0, 2)))
        allpts = np.vstack([self.vertices, pts])
        chain = [n + 1]
        while chain[-1] != n:
            chain.append(int(pred[chain[-1]]))
        return ShortestPath(float(dist[n + 1]), allpts[chain[::-1]])
