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

    Layout (the controller's rollouts and the predictor's RK4 steps look up here on every cycle):
    the terms of every cell side by side, ``_terms[dj, 0, channel, cell]`` the value of node
    (i, j + dj) and ``_terms[dj, 1, ...]`` the difference to node (i + 1, j + dj), with
    ``cell = j (width - 1) + i`` for the cell whose lower-left node is (i, j), so a lookup is one
    gather and a few whole-array operations over the points and channels together.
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
        h, w, c = v.shape
        terms = np.empty((2, 2, c, (h - 1) * (w - 1)))
        for dj in (0, 1):
            left = np.moveaxis(v[dj:h - 1 + dj, :w - 1], 2, 0).reshape(c, -1)
            right = np.moveaxis(v[dj:h - 1 + dj, 1:], 2, 0).reshape(c, -1)
            terms[dj, 0] = left
            terms[dj, 1] = right - left
        self._terms = terms
        self._last_cell = np.array([w - 2, h - 2])        # the last cell's lower-left node
        self._strides = np.array([1, w - 1])              # cell (i, j) -> its column in _terms
        self.upper = np.array([self.width - 1.0, self.height - 1.0])   # the last node coordinates
        self._one = (self.width - 1.0, self.height - 1.0, w - 2, h - 2, w - 1)   # _one_inside's, as Python numbers

    def node_coordinates(self, xy) -> np.ndarray:
        """Fractional node coordinates (..., 2) of points xy (..., 2), not clamped."""
        return (np.asarray(xy, dtype=float) - self.origin) * (1.0 / self.resolution_m)

    def __call__(self, xy) -> np.ndarray:
        """Values at points xy (..., 2) -> (..., C), or (...) for a grid of one value per node."""
        xy = np.asarray(xy, dtype=float)
        inv = 1.0 / self.resolution_m
        out = self.at(( xy[..., 0] - self.origin[0]) * inv, (xy[..., 1] - self.origin[1]) * inv)
        return out[0] if self.scalar else np.stack(out, axis=-1)

    def at_nodes(self, g: np.ndarray, *, inside: bool = False) -> np.ndarray:
        """Values (N, C) at fractional node coordinates g (N, 2), clamped to the grid; ``inside``:
        the caller knows every point is within [0, upper] (no clamp)."""
        g = np.asarray(g, dtype=float)
        return self._interpolate(g[:, 0], g[:, 1], inside).T

    def at(self, fx, fy, *, inside: bool = False) -> np.ndarray:
        """Values (C, ...) at fractional node coordinates (fx, fy) (...), clamped to the grid;
        ``inside``: the caller knows every point is within [0, upper] (no clamp)."""
        fx = np.asarray(fx, dtype=float)
        out = self._interpolate(fx.reshape(-1), np.asarray(fy, dtype=float).reshape(-1), inside)
        return out.reshape((self.channels,) + fx.shape)

    def _interpolate(self, fx: np.ndarray, fy: np.ndarray, inside: bool) -> np.ndarray:
        """(C, N) at node coordinates (fx, fy) (N): a = g00 + tx (g10 - g00), b = g01 + tx (g11 - g01),
        a + ty (b - a) on the cell holding the point (the last cell for points on the far edge).
        Component arrays, not (N, 2): numpy's element-wise loops over a last axis of 2 cost 10x."""
        if fx.size == 1:
            one = self._one_inside(float(fx[0]), float(fy[0]))
            if one is not None:
                return one
        if not inside and fx.size and not (fx.min() >= 0.0 and fy.min() >= 0.0 and fx.max() <= self.upper[0]
                                           and fy.max() <= self.upper[1]):
            fx = np.minimum(np.maximum(fx, 0.0), self.upper[0])
            fy = np.minimum(np.maximum(fy, 0.0), self.upper[1])
        i0 = np.minimum(fx.astype(np.intp), self._last_cell[0])
        j0 = np.minimum(fy.astype(np.intp), self._last_cell[1])
        tx = fx - i0
        ty = fy - j0
        cell = j0 * self._strides[1]
        cell += i0
        c = self._terms.take(cell, axis=3)                            # (2, 2, C, N)
        ab = c[:, 1] * tx                                             # along x on rows j and j + 1
        ab += c[:, 0]
        out = ab[1] - ab[0]
        out *= ty
        out += ab[0]
        return out

    def _one_inside(self, x: float, y: float) -> np.ndarray | None:
        """_interpolate of one point within the grid, in Python floats: the same operations in the
        same order (the same bits) without the dozen array operations that cost a lookup at the boat
        15 us; None for a point beyond the grid (_interpolate clamps it)."""
        ux, uy, last_i, last_j, stride = self._one
        if not (0.0 <= x <= ux and 0.0 <= y <= uy):
            return None
        i, j = min(int(x), last_i), min(int(y), last_j)
        tx, ty = x - i, y - j
        (r0, d0), (r1, d1) = self._terms[:, :, :, j * stride + i].tolist()   # [dj][value / difference][channel]
        out = []
        for c in range(self.channels):
            a = d0[c] * tx + r0[c]
            b = d1[c] * tx + r1[c]
            out.append((b - a) * ty + a)
        return np.array(out).reshape(-1, 1)
