"""Plane geometry shared by the packages (pure numpy): angle wrapping, distance to a polyline,
bilinear interpolation on a regular grid.

One implementation of each, used by the simulator, the controller, the planner, the predictor
and the evaluation.
"""
from __future__ import annotations

import math

import numpy as np


def wrap_angle(a):
    """Angle(s) wrapped to [-pi, pi): a float for a float, an array for an array."""
    if isinstance(a, (float, int)):
        return (a + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def point_polyline_distance(points, poly) -> np.ndarray:
    """Distance of points (..., 2) to the polyline poly (P, 2) -> (...): to the point itself when
    P is 1, infinite when P is 0. Vectorised over the points, a loop over the (few) segments."""
    pts = np.asarray(points, dtype=float)
    poly = np.asarray(poly, dtype=float).reshape(-1, 2)
    px, py = pts[..., 0], pts[..., 1]
    if len(poly) == 0:
        return np.full(px.shape, np.inf)
    if len(poly) == 1:
        return np.sqrt((px - poly[0, 0]) ** 2 + (py - poly[0, 1]) ** 2)
    best = None
    for (ax, ay), (bx, by) in zip(poly[:-1], poly[1:]):
        ex, ey = bx - ax, by - ay
        L2 = ex * ex + ey * ey
        dx, dy = px - ax, py - ay
        if L2 > 1e-12:
            t = np.minimum(np.maximum((dx * ex + dy * ey) * (1.0 / L2), 0.0), 1.0)
            dx = dx - t * ex
            dy = dy - t * ey
        d2 = dx * dx + dy * dy
        best = d2 if best is None else np.minimum(best, d2)
    return np.sqrt(best)


class BilinearGrid:
    """Bilinear interpolation of C values per node on a regular grid.

    ``values`` (height, width, C) (or (height, width) for one value) at the nodes
    ``origin + (offset + (i, j)) * resolution_m``: ``offset`` 0 for values at grid corners, 0.5 for
    values at cell centres (asv_uav_msgs/FlowField). Points beyond the outermost nodes read the
    edge (clamped). A grid of one node along an axis repeats it, so the stencil always fits.
    """

    def __init__(self, origin_xy, resolution_m: float, values: np.ndarray, *, offset: float = 0.0) -> None:
        v = np.asarray(values, dtype=float)
        self.scalar = v.ndim == 2
        if self.scalar:
            v = v[:, :, None]
        if v.ndim != 3 or v.shape[0] == 0 or v.shape[1] == 0:
            raise ValueError(f"values: need (height, width[, C]) with at least one node, got shape {np.shape(values)}")
        if not (math.isfinite(resolution_m) and resolution_m > 0.0):
            raise ValueError(f"resolution_m: must be finite and > 0, got {resolution_m}")
        if v.shape[0] < 2:
            v = np.concatenate([v, v], axis=0)
        if v.shape[1] < 2:
            v = np.concatenate([v, v], axis=1)
        self.height, self.width, self.channels = v.shape
        self.resolution_m = float(resolution_m)
        self.origin = np.asarray(origin_xy, dtype=float).reshape(2) + float(offset) * self.resolution_m
        self._planes = [np.ascontiguousarray(v[:, :, k]).ravel() for k in range(self.channels)]
        self.upper = np.array([self.width - 1.0, self.height - 1.0])   # the last node coordinates

    def node_coordinates(self, xy) -> np.ndarray:
        """Fractional node coordinates (..., 2) of points xy (..., 2), not clamped."""
        return (np.asarray(xy, dtype=float) - self.origin) * (1.0 / self.resolution_m)

    def __call__(self, xy) -> np.ndarray:
        """Values at points xy (..., 2) -> (..., C), or (...) for a grid of one value per node."""
        xy = np.asarray(xy, dtype=float)
        inv = 1.0 / self.resolution_m
        out = self.at(( xy[..., 0] - self.origin[0]) * inv, (xy[..., 1] - self.origin[1]) * inv)
        return out[0] if self.scalar else np.stack(out, axis=-1)

    def at_nodes(self, g: np.ndarray) -> np.ndarray:
        """Values (N, C) at fractional node coordinates g (N, 2), clamped to the grid."""
        return np.stack(self.at(g[:, 0], g[:, 1]), axis=-1)

    def at(self, fx: np.ndarray, fy: np.ndarray) -> list[np.ndarray]:
        """One array per channel, shaped like fx, at fractional node coordinates (fx, fy), clamped.
        (Component arrays and one flat gather per corner: this runs on every rollout point.)"""
        w = self.width
        fx = np.minimum(np.maximum(fx, 0.0), self.upper[0])
        fy = np.minimum(np.maximum(fy, 0.0), self.upper[1])
        i0 = np.minimum(fx.astype(np.intp), w - 2)
        j0 = np.minimum(fy.astype(np.intp), self.height - 2)
        tx = fx - i0
        ty = fy - j0
        idx = j0 * w + i0
        out = []
        for plane in self._planes:
            g00 = plane.take(idx)
            g10 = plane.take(idx + 1)
            g01 = plane.take(idx + w)
            g11 = plane.take(idx + (w + 1))
            a = g00 + tx * (g10 - g00)
            b = g01 + tx * (g11 - g01)
            out.append(a + ty * (b - a))
        return out
