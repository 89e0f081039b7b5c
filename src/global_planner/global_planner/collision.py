"""Collision model of the global planner (pure numpy + shapely, no rclpy).

The boat is a disc of ``hull_radius_m``; it keeps ``safety_margin_m`` more from every reef, so
the configuration space is the area boundary inset by ``clearance_m = hull_radius_m +
safety_margin_m`` (the paper's safety distance gamma = 0.75 m) minus every reef buffered by the
same clearance. Frame: map ENU [m].

The round buffer is a polygon; to make sure a segment that misses the polygon also keeps the full
clearance from the true reef, the buffer distance is enlarged so the polygon circumscribes the
exact offset curve (chords of the arcs stay outside the clearance circle): first by
1 / cos(pi / 4q) (a quarter circle in q chords), then, measured, until the polygon's boundary is
at least the clearance from its reef everywhere (GEOS splits the arc of a corner that is not a
right angle into chords of up to 23 degrees instead of 22.5 at q = 4: visibility-graph paths along
such chords passed 0.7495 m from the reef and failed the exact check). The area inset uses
mitre joins for the same reason (it is never smaller than the exact inset).

Point and segment checks are vectorised against one prepared shapely geometry (``blocked``:
the buffered reefs plus everything outside the inset area). A segment check first tries the
clearance grid (``ClearanceGrid``: exact distances to ``blocked`` at the nodes of a grid over the
area, built once per world): a segment whose ends are farther from ``blocked``, together, than
the segment is long lies in the union of the two free discs round its ends, so it is free without
asking shapely; the other segments get the exact test. The answer is the exact test's either way.
``path_is_free`` is the final check of every returned path with freshly built exact geometry and
true distances to the raw reefs.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Point, Polygon, box
from shapely.geometry.base import BaseGeometry


def check(cond: bool, field_name: str, message: str) -> None:
    """Raise ValueError naming the field (used by the settings dataclasses of this package)."""
    if not cond:
        raise ValueError(f"{field_name}: {message}")


@dataclass(frozen=True)
class PathCheck:
    """Result of CollisionWorld.path_is_free."""
    ok: bool
    reason: str = ""              # why not ('' when ok)


@dataclass(frozen=True)
class CollisionSettings:
    hull_radius_m: float = field(default=0.25, metadata={"description": "boat hull radius [m]", "lo": 0.0, "hi": 10.0})
    safety_margin_m: float = field(default=0.5, metadata={"description": "extra clearance kept from reefs and the area boundary [m]", "lo": 0.0, "hi": 50.0})
    buffer_quad_segs: int = field(default=4, metadata={"description": "segments per quarter circle of the buffered reefs", "lo": 1, "hi": 32})

    def __post_init__(self) -> None:
        check(math.isfinite(self.hull_radius_m) and self.hull_radius_m > 0.0, "hull_radius_m", "must be > 0")
        check(math.isfinite(self.safety_margin_m) and self.safety_margin_m >= 0.0, "safety_margin_m", "must be >= 0")
        check(1 <= self.buffer_quad_segs <= 32, "buffer_quad_segs", "must be in [1, 32]")

    @property
    def clearance_m(self) -> float:
        return self.hull_radius_m + self.safety_margin_m


def _as_polygon(p) -> Polygon:
    if isinstance(p, Polygon):
        return p
    return Polygon([(float(x), float(y)) for x, y in p])


def _rings(geom: BaseGeometry) -> list[np.ndarray]:
    """Every ring (exterior and interiors) of a (multi)polygon as closed (K, 2) arrays."""
    polys = list(geom.geoms) if isinstance(geom, MultiPolygon) else ([geom] if not geom.is_empty else [])
    out = []
    for p in polys:
        out.append(np.asarray(p.exterior.coords, dtype=float))
        out.extend(np.asarray(r.coords, dtype=float) for r in p.interiors)
    return out


def circumscribing_distance(reefs: Sequence[Polygon], clearance_m: float, quad_segs: int) -> float:
    """Buffer distance whose polygons (quad_segs chords per quarter circle) keep their whole
    boundary at least clearance_m from their reef: chord midpoints at radius d cos(pi / 4q) for
    quarter-circle chords, then raised while a measured boundary comes closer (GEOS's chords at
    odd corner angles are a little longer)."""
    d = clearance_m / math.cos(math.pi / (4.0 * quad_segs))
    if clearance_m <= 0.0:
        return d
    for _ in range(8):
        closest = min((r.distance(r.buffer(d, quad_segs=quad_segs).exterior) for r in reefs), default=math.inf)
        if closest >= clearance_m:
            return d
        d *= clearance_m / closest * (1.0 + 1e-6)
    return d


class ClearanceGrid:
    """Exact distances to a blocked region at the nodes of a square grid over bounds; anywhere a
    lower bound of the true distance: the nearest node's distance minus the way to that node (the
    distance is 1-Lipschitz). Nodes inside the region hold 0."""

    def __init__(self, blocked: BaseGeometry, bounds: tuple[float, float, float, float], cells: int) -> None:
        x0, y0, x1, y1 = bounds
        self.h = max(x1 - x0, y1 - y0) / cells
        self.x0, self.y0 = x0, y0
        self.nx = int(math.ceil((x1 - x0) / self.h)) + 1
        self.ny = int(math.ceil((y1 - y0) / self.h)) + 1
        gx = x0 + self.h * np.arange(self.nx)
        gy = y0 + self.h * np.arange(self.ny)
        xx, yy = np.meshgrid(gx, gy)                                 # (ny, nx)
        self.d = shapely.distance(blocked, shapely.points(xx.ravel(), yy.ravel())).reshape(self.ny, self.nx)
        self._d_list = self.d.tolist()                               # for the scalar lookup

    def lower_bound(self, xy: np.ndarray) -> np.ndarray:
        """(N,) lower bounds of the distance to the region at the points (N, 2) [m] (may be < 0)."""
        ix = np.minimum(np.maximum(np.rint((xy[:, 0] - self.x0) / self.h).astype(np.intp), 0), self.nx - 1)
        iy = np.minimum(np.maximum(np.rint((xy[:, 1] - self.y0) / self.h).astype(np.intp), 0), self.ny - 1)
        gx = self.x0 + self.h * ix
        gy = self.y0 + self.h * iy
        return self.d[iy, ix] - np.hypot(xy[:, 0] - gx, xy[:, 1] - gy)

    def lower_bound_at(self, x: float, y: float) -> float:
        """lower_bound for one point, with Python floats (the RRT's inner loop)."""
        ix = min(max(int(round((x - self.x0) / self.h)), 0), self.nx - 1)
        iy = min(max(int(round((y - self.y0) / self.h)), 0), self.ny - 1)
        return self._d_list[iy][ix] - math.hypot(x - (self.x0 + self.h * ix), y - (self.y0 + self.h * iy))


# a segment is accepted by the grid only with this much to spare [m] (rounding of the distances)
_GRID_SLACK_M = 1e-9
_SNAP_ANGLES = np.linspace(0.0, 2.0 * math.pi, 64, endpoint=False)
_SNAP_RING = np.column_stack([np.cos(_SNAP_ANGLES), np.sin(_SNAP_ANGLES)])      # snap_to_free's candidates


@functools.lru_cache(maxsize=16)
def _snap_rings(max_distance_m: float) -> np.ndarray:
    """(8, 64, 2) snap_to_free's candidate offsets, nearest ring first (the same few distances
    are asked for again and again: made once each, read-only)."""
    rings = np.linspace(max_distance_m / 8.0, max_distance_m, 8)[:, None, None] * _SNAP_RING
    rings.setflags(write=False)
    return rings


class CollisionWorld:
    """Static obstacles (reefs) and the navigable area, buffered for the boat."""

    grid_cells = 64          # clearance grid nodes along the longer side of the area

    def __init__(self, boundary, obstacles: Iterable = (), settings: CollisionSettings = CollisionSettings(),
                 names: Sequence[str] | None = None) -> None:
        self.settings = settings
        self.clearance_m = settings.clearance_m
        self.boundary = _as_polygon(boundary)
        if not self.boundary.is_valid or self.boundary.area <= 0.0:
            raise ValueError("boundary: not a valid polygon with positive area")
        self.reefs: tuple[Polygon, ...] = tuple(_as_polygon(o) for o in obstacles)
        for i, r in enumerate(self.reefs):
            if not r.is_valid or r.area <= 0.0:
                raise ValueError(f"obstacles[{i}]: not a valid polygon with positive area")
        self.names = tuple(names) if names is not None else tuple(f"reef_{i}" for i in range(len(self.reefs)))
        q = settings.buffer_quad_segs
        self.buffer_distance_m = circumscribing_distance(self.reefs, self.clearance_m, q)
        self.buffered: tuple[Polygon, ...] = tuple(r.buffer(self.buffer_distance_m, quad_segs=q) for r in self.reefs)
        self.inset = self.boundary.buffer(-self.clearance_m, join_style="mitre", mitre_limit=10.0)
        obstacles_union = shapely.union_all(self.buffered) if self.buffered else Polygon()
        self.free = self.inset.difference(obstacles_union) if not self.inset.is_empty else Polygon()
        x0, y0, x1, y1 = self.boundary.bounds
        pad = max(x1 - x0, y1 - y0) + 10.0 * self.clearance_m
        self.frame = box(x0 - pad, y0 - pad, x1 + pad, y1 + pad)
        outside = self.frame.difference(self.inset)
        self.blocked = shapely.union_all([outside, *self.buffered])
        shapely.prepare(self.blocked)
        self.bounds = tuple(float(v) for v in self.boundary.bounds)       # x_min, y_min, x_max, y_max
        self._box_lo = np.array(self.bounds[:2])
        self._box_hi = np.array(self.bounds[2:])
        self.free_area_m2 = float(self.free.area)
        # raw obstacle edges (reefs, then the boundary ring) for the nearest points (APF)
        self._shapes = (*self.reefs, self.boundary)
        self._edges: list[list[tuple[float, float, float, float, float]]] = []
        for shape in self._shapes:
            edges = []
            for ring in _rings(shape):
                for (ax, ay), (bx, by) in zip(ring[:-1].tolist(), ring[1:].tolist()):
                    dx, dy = bx - ax, by - ay
                    edges.append((ax, ay, dx, dy, max(dx * dx + dy * dy, 1e-18)))
            self._edges.append(edges)
        self.obstacle_count = len(self._shapes)            # reefs + the boundary
        self._grid: ClearanceGrid | None = None
        self._near_groups: dict[tuple[float, int], tuple[int, ...]] = {}
        self._boundaries = np.array([shp.boundary for shp in self._shapes])
        self._usable_regions: dict[float, BaseGeometry] = {}

    def narrowed(self, safety_margin_m: float) -> "CollisionWorld":
        """This world with a smaller safety margin (the same reefs, boundary and hull), made once
        per margin and kept. A strip narrower than twice the full clearance is free water here."""
        m = float(safety_margin_m)
        check(math.isfinite(m) and 0.0 <= m <= self.settings.safety_margin_m, "safety_margin_m",
              f"must be in [0, {self.settings.safety_margin_m}] (this world's margin), got {safety_margin_m}")
        cache = self.__dict__.setdefault("_narrowed", {})
        if m not in cache:
            cache[m] = self if m == self.settings.safety_margin_m else CollisionWorld(
                self.boundary, self.reefs, dataclasses.replace(self.settings, safety_margin_m=m), names=self.names)
        return cache[m]

    def with_obstacles(self, polygons, names: Sequence[str]) -> "CollisionWorld":
        """This world with more obstacles (polygons, map ENU [m]) under the given names."""
        return CollisionWorld(self.boundary, [*self.reefs, *polygons], self.settings, names=[*self.names, *names])

    @property
    def clearance_grid(self) -> ClearanceGrid:
        """Distances to ``blocked`` on a grid over the area (built on first use)."""
        if self._grid is None:
            self._grid = ClearanceGrid(self.blocked, self.bounds, self.grid_cells)
        return self._grid

    @classmethod
    def from_scenario(cls, scenario, settings: CollisionSettings | None = None) -> "CollisionWorld":
        """From an asv_sim Scenario (duck-typed: area_shape, reefs[].polygon/.name, hull_radius_m)."""
        if settings is None:
            settings = CollisionSettings(hull_radius_m=scenario.hull_radius_m)
        return cls(scenario.area_shape, [r.polygon for r in scenario.reefs], settings,
                   names=[r.name for r in scenario.reefs])

    # ---------------------------------------------------------------- point and segment checks
    def points_free(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return self._in_box(xy) & ~shapely.intersects_xy(self.blocked, xy[:, 0], xy[:, 1])

    def _in_box(self, xy: np.ndarray) -> np.ndarray:
        """Inside the area's bounding box (``blocked`` only reaches a finite frame around it; a
        segment with both ends in the box stays inside the frame)."""
        x0, y0, x1, y1 = self.bounds
        return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)

    def point_free(self, xy) -> bool:
        x, y = float(xy[0]), float(xy[1])
        x0, y0, x1, y1 = self.bounds
        return x0 <= x <= x1 and y0 <= y <= y1 and not shapely.intersects_xy(self.blocked, x, y)

    def point_usable(self, xy, max_distance_m: float) -> bool:
        """points_usable for one point."""
        if max_distance_m <= 0.0 or self.free.is_empty:
            return self.point_free(xy)
        return bool(shapely.contains_xy(self._usable_region(max_distance_m), float(xy[0]), float(xy[1])))

    def _usable_region(self, max_distance_m: float):
        """The free space grown by max_distance_m (prepared, built once per distance)."""
        geom = self._usable_regions.get(float(max_distance_m))
        if geom is None:
            geom = self.free.buffer(float(max_distance_m))
            shapely.prepare(geom)
            self._usable_regions[float(max_distance_m)] = geom
        return geom

    def segments_free(self, a, b, clear_a=None, clear_b=None) -> np.ndarray:
        """(N,) bool: the straight segment a[i] -> b[i] keeps the clearance (endpoints included).
        clear_a, clear_b: the clearance grid's lower bounds at the ends when the caller has them."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        n = max(len(a), len(b))
        if len(a) == 0 or len(b) == 0:
            return np.zeros(0, dtype=bool)
        coords = np.empty((n, 2, 2))
        coords[:, 0] = a
        coords[:, 1] = b
        inside = ((coords >= self._box_lo) & (coords <= self._box_hi)).all(axis=(1, 2))
        grid = self.clearance_grid
        lb_a = grid.lower_bound(coords[:, 0]) if clear_a is None else clear_a
        lb_b = grid.lower_bound(coords[:, 1]) if clear_b is None else clear_b
        span = np.hypot(coords[:, 1, 0] - coords[:, 0, 0], coords[:, 1, 1] - coords[:, 0, 1])
        out = inside & (lb_a + lb_b > span + _GRID_SLACK_M)
        ask = (inside & ~out).nonzero()[0]
        if len(ask):
            out[ask] = ~shapely.intersects(self.blocked, shapely.linestrings(coords[ask]))
        return out

    def segment_free(self, a, b) -> bool:
        return self.segment_free_xy(float(a[0]), float(a[1]), float(b[0]), float(b[1]))

    def segment_free_xy(self, ax: float, ay: float, bx: float, by: float, clear_a: float | None = None,
                        clear_b: float | None = None) -> bool:
        """segment_free for one segment given by Python floats; clear_a, clear_b: the grid's lower
        bounds at a and b when the caller has them (the RRT keeps them per tree node)."""
        x0, y0, x1, y1 = self.bounds
        if not (x0 <= ax <= x1 and y0 <= ay <= y1 and x0 <= bx <= x1 and y0 <= by <= y1):
            return False
        grid = self.clearance_grid
        ca = grid.lower_bound_at(ax, ay) if clear_a is None else clear_a
        cb = grid.lower_bound_at(bx, by) if clear_b is None else clear_b
        if ca + cb > math.hypot(bx - ax, by - ay) + _GRID_SLACK_M:
            return True
        return not shapely.intersects(self.blocked, shapely.linestrings(np.array(((ax, ay), (bx, by)))))

    def where_blocked(self, xy) -> str:
        """Human-readable reason why a point is not free ('' when it is)."""
        p = Point(float(xy[0]), float(xy[1]))
        if not self.boundary.contains(p):
            return f"({p.x:.2f}, {p.y:.2f}) is outside the area"
        for name, r in zip(self.names, self.reefs):
            d = r.distance(p)
            if d == 0.0:
                return f"({p.x:.2f}, {p.y:.2f}) is inside obstacle '{name}'"
            if d < self.buffer_distance_m and self.blocked.intersects(p):
                return (f"({p.x:.2f}, {p.y:.2f}) is {d:.2f} m from obstacle '{name}' "
                        f"(clearance {self.clearance_m:.2f} m)")
        if self.blocked.intersects(p):
            return (f"({p.x:.2f}, {p.y:.2f}) is closer than the clearance {self.clearance_m:.2f} m "
                    "to the area boundary")
        return ""

    def points_usable(self, pts, max_distance_m: float) -> np.ndarray:
        """(N,) True where a free point lies within max_distance_m (a floater there can be
        collected from the free water: the capture radius), vectorised; the region is built once
        per distance. snap_to_free finds such a point by sampling rings, so it can miss a sliver
        this test counts."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        if max_distance_m <= 0.0 or self.free.is_empty:
            return self.points_free(pts)
        # the free points lie inside the free space (it is open), so inside the grown region too
        return shapely.contains_xy(self._usable_region(max_distance_m), pts[:, 0], pts[:, 1])

    def snap_to_free(self, xy, max_distance_m: float) -> np.ndarray | None:
        """xy itself when free, else the nearest free point found within max_distance_m (rings of
        candidates, 1/8 of the distance apart), else None."""
        xy = np.asarray(xy, dtype=float).reshape(2)
        if self.point_free(xy):
            return xy
        if max_distance_m <= 0.0:
            return None
        cand = self._snap_candidates(xy[None], max_distance_m)[0]
        ok = np.flatnonzero(self.points_free(cand))          # ring by ring, the first free candidate
        return cand[int(ok[0])].copy() if len(ok) else None

    def snappable(self, pts, max_distance_m: float) -> np.ndarray:
        """(N,) snap_to_free(pts[i], max_distance_m) is not None, for many points at once."""
        pts = np.asarray(pts, dtype=float).reshape(-1, 2)
        ok = self.points_free(pts)
        if max_distance_m <= 0.0:
            return ok
        ask = np.flatnonzero(~ok)
        if len(ask) and not self.free.is_empty:
            # a free candidate within max_distance_m puts the point inside the free space grown by
            # it; the grown polygon's arcs are chords (inside the true region by far less than the
            # 1 % + 1 mm added), so a point outside the larger one has no free candidate
            outer = self._usable_region(1.01 * max_distance_m + 1e-3)
            ask = ask[shapely.contains_xy(outer, pts[ask, 0], pts[ask, 1])]
        for offsets in _snap_rings(float(max_distance_m)):                    # snap_to_free's rings, nearest first
            if not len(ask):
                break
            ring = (pts[ask, None, :] + offsets[None]).reshape(-1, 2)           # (A * 64, 2)
            hit = self.points_free(ring).reshape(len(ask), -1).any(axis=1)
            ok[ask[hit]] = True
            ask = ask[~hit]                                   # only the points no ring has freed yet
        return ok

    @staticmethod
    def _snap_candidates(pts: np.ndarray, max_distance_m: float) -> np.ndarray:
        """(N, 8 * 64, 2): the rings snap_to_free tries round each point, nearest ring first."""
        return pts[:, None, :] + _snap_rings(float(max_distance_m)).reshape(1, -1, 2)

    # ---------------------------------------------------------------- exact final check
    def path_is_free(self, path) -> PathCheck:
        """Exact check of a whole polyline with fresh shapely geometry."""
        path = np.asarray(path, dtype=float)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) < 1:
            return PathCheck(False, "path is not an (N, 2) array with N >= 1")
        if not np.all(np.isfinite(path)):
            return PathCheck(False, "path has non-finite coordinates")
        geom = LineString(path) if len(path) >= 2 and np.any(path[1:] != path[:-1]) else Point(path[0])
        if not self.inset.covers(geom):
            return PathCheck(False, "path leaves the area (inset by the clearance)")
        for name, r, buf in zip(self.names, self.reefs, self.buffered):
            if buf.intersects(geom):
                return PathCheck(False, f"path enters the buffered obstacle '{name}'")
            d = r.distance(geom)
            if d < self.clearance_m * (1.0 - 1e-9):
                return PathCheck(False, f"path passes {d:.3f} m from obstacle '{name}' (< {self.clearance_m:.3f} m)")
        return PathCheck(True)

    # ---------------------------------------------------------------- nearest obstacle points (APF)
    def nearest_obstacle_points(self, q, within_m: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
        """For one point q: the nearest point of each raw obstacle (reefs, then the area boundary)
        closer than within_m, as ((K, 2) points, (K,) distances [m]); per obstacle the first of
        its nearest edges. Only the obstacles the clearance grid's node next to q lists as
        possibly that close are looked at."""
        qx, qy = float(q[0]), float(q[1])
        w2 = within_m * within_m
        pts, d2s = [], []
        for g in self._groups_near(qx, qy, within_m):
            best, bx, by = math.inf, 0.0, 0.0
            for ax, ay, dx, dy, l2 in self._edges[g]:
                t = ((qx - ax) * dx + (qy - ay) * dy) / l2
                t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
                px, py = ax + t * dx, ay + t * dy
                ex, ey = px - qx, py - qy
                d2 = ex * ex + ey * ey
                if d2 < best:
                    best, bx, by = d2, px, py
            if best < w2:
                pts.append((bx, by))
                d2s.append(best)
        return np.asarray(pts, dtype=float).reshape(-1, 2), np.sqrt(np.asarray(d2s, dtype=float))

    def _groups_near(self, x: float, y: float, within_m: float) -> tuple[int, ...] | range:
        """Obstacles that may come closer than within_m to (x, y): those the nearest grid node is
        closer to than within_m plus the way to the node (every obstacle for an unbounded reach or
        a point off the grid); kept per node."""
        grid = self.clearance_grid
        if not math.isfinite(within_m):
            return range(self.obstacle_count)
        ix, iy = round((x - grid.x0) / grid.h), round((y - grid.y0) / grid.h)
        if not (0 <= ix < grid.nx and 0 <= iy < grid.ny):
            return range(self.obstacle_count)
        key = (within_m, iy * grid.nx + ix)
        near = self._near_groups.get(key)
        if near is None:
            node = shapely.points(grid.x0 + grid.h * ix, grid.y0 + grid.h * iy)
            reach = within_m + grid.h * math.sqrt(0.5) + 1e-9
            near = tuple(np.flatnonzero(shapely.distance(self._boundaries, node) < reach).tolist())
            self._near_groups[key] = near
        return near

    def describe(self) -> str:
        return (f"{len(self.reefs)} obstacles, clearance {self.clearance_m:.2f} m, "
                f"free area {self.free_area_m2:.1f} m^2")


def polyline_length(path) -> float:
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
