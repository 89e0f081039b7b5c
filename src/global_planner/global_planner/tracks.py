"""Vectorised reads of a drift prediction (drift_predictor.query.PredictionQuery) for the planner.

``TrackTable(query)`` answers, per track and for many times at once, what ``query.position``
answers for one: the piecewise-linear prediction, the first point before it starts, the last
piece's velocity beyond the horizon up to ``query.limit_s`` and the limit's value after it (the
same arithmetic, so the same numbers; a test holds it to that). It also bounds where a track can
be at all (``distance_lower_bound``: to the box round every position it takes) and how fast it
moves (``v_max``), which lets the cleaning order skip intercepts that cannot beat one it has.

Covariances are not read here (``query.position`` gives them where one is needed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class _Track:
    t_s: np.ndarray           # (N,) prediction times [s]
    xy: np.ndarray            # (N, 2) [m]
    limit_s: float            # last time the prediction extrapolates to (inf: static)
    v_end: np.ndarray         # (2,) velocity of the last piece [m/s] (zero for one point)
    lo: np.ndarray            # (2,) corner of the box round every position the track takes
    hi: np.ndarray            # (2,)
    v_max: float              # fastest piece [m/s]


class TrackTable:
    """Per-track arrays of a PredictionQuery, read vectorised (built per track on first use)."""

    def __init__(self, query) -> None:
        self.query = query
        self._tracks: dict[int, _Track] = {}

    def _track(self, tid: int) -> _Track:
        tr = self._tracks.get(tid)
        if tr is None:
            p = self.query.prediction(tid)
            limit = self.query.limit_s(tid)
            if len(p.t_s) > 1:
                v = (p.xy[-1] - p.xy[-2]) / (p.t_s[-1] - p.t_s[-2])
                end = p.xy[-1] + v * (limit - p.t_s[-1])
                pts = np.vstack([p.xy, end[None]])
                v_max = float(np.max(np.hypot(*(np.diff(p.xy, axis=0) / np.diff(p.t_s)[:, None]).T)))
            else:
                v, pts, v_max = np.zeros(2), p.xy, 0.0
            tr = _Track(p.t_s, p.xy, limit, v, pts.min(axis=0), pts.max(axis=0), v_max)
            self._tracks[tid] = tr
        return tr

    def positions(self, tid: int, t_s) -> np.ndarray:
        """(K, 2) positions of track tid at the times t_s (K,), as query.position gives them."""
        tr = self._track(int(tid))
        t = np.asarray(t_s, dtype=float).reshape(-1)
        n = len(tr.t_s)
        out = np.empty((len(t), 2))
        if n == 1:
            out[:] = tr.xy[0]
            return out
        before = t <= tr.t_s[0]
        within = ~before & (t <= tr.t_s[-1])
        after = ~before & ~within
        out[before] = tr.xy[0]
        if within.any():
            tw = t[within]
            k = np.minimum(np.searchsorted(tr.t_s, tw, side="right") - 1, n - 2)
            f = ((tw - tr.t_s[k]) / (tr.t_s[k + 1] - tr.t_s[k]))[:, None]
            out[within] = (1 - f) * tr.xy[k] + f * tr.xy[k + 1]
        if after.any():
            dt = np.minimum(t[after], tr.limit_s) - tr.t_s[-1]
            out[after] = tr.xy[-1] + tr.v_end * dt[:, None]
        return out

    def v_max(self, tid: int) -> float:
        """The fastest the track moves anywhere in its prediction [m/s]."""
        return self._track(int(tid)).v_max

    def distance_lower_bound(self, tid: int, xy) -> float:
        """A lower bound of the distance from xy to wherever track tid is at any time [m]."""
        tr = self._track(int(tid))
        x, y = float(xy[0]), float(xy[1])
        dx = max(tr.lo[0] - x, 0.0, x - tr.hi[0])
        dy = max(tr.lo[1] - y, 0.0, y - tr.hi[1])
        return math.hypot(dx, dy)
