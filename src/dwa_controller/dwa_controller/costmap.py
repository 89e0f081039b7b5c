"""Grids the DWA critics look up every cycle (pure numpy + shapely).

- :class:`DistanceField`: signed distance [m] to the nearest blocked area (reefs, banks and
  everything outside the water boundary), sampled exactly (shapely) at the nodes of a regular grid
  once per water map and interpolated bilinearly at any number of points. Positive in free water,
  negative inside a reef / outside the boundary. The distance is 1-Lipschitz, so the bilinear
  error is below half a cell diagonal (0.035 m at the default 0.05 m resolution).
- :class:`GridCurrent`: bilinear lookup of the predictor's surface-current estimate (the
  FlowField message layout: cell centres at origin + (i + 0.5) * resolution), clamped at the
  grid edges.

Both look points up through asv_common.geometry.BilinearGrid, built once per grid.

Frames: map ENU, metres; currents in m/s ENU.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import shapely
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from asv_common.geometry import BilinearGrid
from asv_common.grid import DEFAULT_MAX_GRID_CELLS, capped_grid


@dataclass(frozen=True)
class DistanceField:
    """Signed distance to blocked space at grid nodes (origin + (i, j) * resolution_m)."""
    origin_x: float
    origin_y: float
    resolution_m: float
    values: np.ndarray   # (height, width) [m], node (j, i); at least 2 x 2

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=float)
        if not np.all(np.isfinite(v)):
            raise ValueError("values: must be finite")
        grid = BilinearGrid((self.origin_x, self.origin_y), self.resolution_m, v)   # nodes at the corners
        object.__setattr__(self, "values", v)
        object.__setattr__(self, "_grid", grid)

    @property
    def shape(self) -> tuple[int, int]:
        return self._grid.height, self._grid.width

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        """Signed distance at points xy (..., 2) -> (...). Beyond the grid the edge value minus the
        distance to the grid (conservative: outside the grid is outside the water map)."""
        g = self._grid
        xy = np.asarray(xy, dtype=float)
        inv = 1.0 / self.resolution_m
        fx = (xy[..., 0] - self.origin_x) * inv
        fy = (xy[..., 1] - self.origin_y) * inv
        inside = fx.size == 0 or bool(fx.min() >= 0.0 and fy.min() >= 0.0 and fx.max() <= g.upper[0]
                                      and fy.max() <= g.upper[1])
        d = g.at(fx, fy, inside=inside)[0]          # (the grid need not check again)
        if inside:
            return d                                  # no distance to the grid to subtract
        ox = np.maximum(0.0, np.maximum(-fx, fx - g.upper[0]))
        oy = np.maximum(0.0, np.maximum(-fy, fy - g.upper[1]))
        return d - np.sqrt(ox * ox + oy * oy) * self.resolution_m

    def segment_clearance(self, a, b) -> float:
        """Smallest signed distance along the straight segment a -> b (sampled at half the
        resolution) [m]."""
        a = np.asarray(a, dtype=float).reshape(2)
        b = np.asarray(b, dtype=float).reshape(2)
        return float(self.lookup(_segment_points(a, b, self.resolution_m)).min())

    def line_of_sight(self, clearance_m: float) -> "LineOfSight":
        """line_free(a, b) for the segment manager: the straight line keeps clearance_m from the
        blocked space -- or, for a boat already closer than that, does not get closer than it is."""
        return LineOfSight(self, clearance_m)


class LineOfSight:
    """DistanceField.line_of_sight: ``los(a, b) -> bool``, and ``first_free(a, bs)`` for many
    lines from one point in one lookup (the same points and thresholds as one call each)."""

    def __init__(self, field: DistanceField, clearance_m: float) -> None:
        self.field = field
        self.clearance_m = clearance_m

    def __call__(self, a, b) -> bool:
        return self.first_free(a, np.asarray(b, dtype=float).reshape(1, 2)) == 0

    def first_free(self, a, bs: np.ndarray) -> int:
        """Index of the first of the end points bs (K, 2) whose line from a is free; -1: none."""
        f = self.field
        a = np.asarray(a, dtype=float).reshape(2)
        bs = np.asarray(bs, dtype=float).reshape(-1, 2)
        if len(bs) == 0:
            return -1
        here = float(f.lookup(a.reshape(1, 2))[0])
        need = min(self.clearance_m, here - 1e-3)
        if f.segment_clearance(a, bs[0]) >= need:        # (the usual answer: the first one)
            return 0
        if len(bs) == 1:
            return -1
        pts, starts = _segments_points(a, bs[1:], f.resolution_m)
        low = np.minimum.reduceat(f.lookup(pts), starts)   # segment_clearance of each
        free = np.flatnonzero(low >= need)
        return 1 + int(free[0]) if free.size else -1


def _segments_points(a: np.ndarray, bs: np.ndarray, resolution_m: float) -> tuple[np.ndarray, np.ndarray]:
    """_segment_points of every line a -> bs[k], concatenated, and where each line starts. (The
    fractions are np.linspace's: arange(n) * (1 / (n - 1)), the last one exactly 1.)"""
    d = bs - a                                                       # (K, 2)
    n = np.maximum(2, np.ceil(np.hypot(d[:, 0], d[:, 1]) / (0.5 * resolution_m)).astype(np.intp) + 1)
    starts = np.concatenate([[0], np.cumsum(n[:-1])])
    line = np.repeat(np.arange(len(n)), n)
    f = (np.arange(line.size) - starts[line]) * (1.0 / (n - 1))[line]
    f[starts + n - 1] = 1.0
    return a + f[:, None] * d[line], starts


def _segment_points(a: np.ndarray, b: np.ndarray, resolution_m: float) -> np.ndarray:
    """The points DistanceField.segment_clearance samples on a -> b (half the resolution apart)."""
    n = max(2, int(math.ceil(float(np.hypot(*(b - a))) / (0.5 * resolution_m))) + 1)
    f = np.linspace(0.0, 1.0, n)[:, None]
    return a + f * (b - a)


def build_distance_field(boundary: Sequence[Sequence[float]] | None,
                         obstacles: Sequence[Sequence[Sequence[float]]],
                         resolution_m: float = 0.05, margin_m: float = 1.0,
                         max_cells: int = DEFAULT_MAX_GRID_CELLS) -> DistanceField:
    """Signed distance field of the free water: inside `boundary` (a polygon, or None for
    unbounded water around the obstacles) and outside every obstacle polygon. A field that would
    need more than max_cells grid nodes gets coarser cells (asv_common.grid.capped_grid: the
    field's resolution_m says which); non-finite coordinates raise ValueError."""
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise ValueError(f"resolution_m: must be > 0, got {resolution_m}")
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise ValueError(f"margin_m: must be >= 0, got {margin_m}")
    coords = [c for p in obstacles for q in p for c in q] + ([c for q in boundary for c in q] if boundary else [])
    if not all(math.isfinite(float(c)) for c in coords):
        raise ValueError("non-finite boundary or obstacle coordinate")
    polys = [Polygon(p).buffer(0) for p in obstacles if len(p) >= 3]
    polys = [p for p in polys if not p.is_empty and p.area > 0.0]
    blocked = unary_union(polys) if polys else None
    if boundary is not None and len(boundary) >= 3:
        water = Polygon(boundary).buffer(0)
        bounds = water.bounds
    else:
        if blocked is None:
            raise ValueError("build_distance_field needs a boundary or at least one obstacle")
        bx = blocked.bounds
        pad = 10.0
        water = box(bx[0] - pad, bx[1] - pad, bx[2] + pad, bx[3] + pad)
        bounds = water.bounds
    free = water.difference(blocked) if blocked is not None else water
    x0, y0 = bounds[0] - margin_m, bounds[1] - margin_m
    size = capped_grid(bounds[2] + margin_m - x0, bounds[3] + margin_m - y0, resolution_m, max_cells, nodes=True)
    resolution_m, w, h = size.resolution_m, size.width, size.height
    xs = x0 + resolution_m * np.arange(w)
    ys = y0 + resolution_m * np.arange(h)
    gx, gy = np.meshgrid(xs, ys)
    if free.is_empty:
        values = -np.ones((h, w))
    else:
        inside = shapely.contains_xy(free, gx, gy)
        dist = shapely.distance(free.boundary, shapely.points(gx, gy))
        values = np.where(inside, dist, -dist)
    return DistanceField(float(x0), float(y0), float(resolution_m), values.astype(float))


@dataclass(frozen=True)
class GridCurrent:
    """Surface-current estimate on a regular grid of cell centres; callable on points (..., 2)."""
    origin_x: float
    origin_y: float
    resolution_m: float
    u: np.ndarray    # (height, width) east [m/s], cell (j, i); at least 2 x 2 (edges repeated)
    v: np.ndarray    # (height, width) north [m/s]

    def __post_init__(self) -> None:
        u = np.asarray(self.u, dtype=float)
        v = np.asarray(self.v, dtype=float)
        if u.shape != v.shape:
            raise ValueError(f"u/v: shapes differ {u.shape} vs {v.shape}")
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(v))):
            raise ValueError("u/v: must be finite")
        grid = BilinearGrid((self.origin_x, self.origin_y), self.resolution_m, np.stack([u, v], axis=-1), offset=0.5)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "v", v)
        object.__setattr__(self, "_grid", grid)
        object.__setattr__(self, "_uniform", bool(np.ptp(u) == 0.0 and np.ptp(v) == 0.0))

    @classmethod
    def from_arrays(cls, origin_x: float, origin_y: float, resolution_m: float, width: int,
                    height: int, u: Sequence[float], v: Sequence[float]) -> "GridCurrent":
        u = np.asarray(u, dtype=float)
        v = np.asarray(v, dtype=float)
        if width < 1 or height < 1 or u.size != width * height or v.size != width * height:
            raise ValueError(f"flow grid {width}x{height} does not match arrays {u.size}/{v.size}")
        return cls(float(origin_x), float(origin_y), float(resolution_m), u.reshape(height, width),
                   v.reshape(height, width))

    @property
    def uniform(self) -> bool:
        """The same current everywhere (a lookup at one point is enough)."""
        return self._uniform

    def __call__(self, xy: np.ndarray) -> np.ndarray:
        """Current (..., 2) [m/s ENU] at points xy (..., 2)."""
        xy = np.asarray(xy, dtype=float)
        if self._uniform:
            out = np.empty(xy.shape[:-1] + (2,))
            out[..., 0] = self.u.flat[0]
            out[..., 1] = self.v.flat[0]
            return out
        return np.stack(self.components(xy[..., 0], xy[..., 1]), axis=-1)

    def components(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(east, north) current [m/s], each shaped like x, at the points (x, y) (...)."""
        x = np.asarray(x, dtype=float)
        if self._uniform:
            return np.full(x.shape, self.u.flat[0]), np.full(x.shape, self.v.flat[0])
        g = self._grid
        inv = 1.0 / g.resolution_m
        uv = g.at((x - g.origin[0]) * inv, (np.asarray(y, dtype=float) - g.origin[1]) * inv)
        return uv[0], uv[1]
