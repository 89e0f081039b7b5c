"""Vectorised reads of a drift prediction (drift_predictor.query.PredictionQuery) for the planner.

``TrackTable(query)`` answers, per track and for many times at once, what ``query.position``
answers for one: the piecewise-linear prediction, the first point before it starts, the last
piece's velocity beyond the horizon up to ``query.limit_s`` and the limit's value after it; and,
for many departures at once, what ``query.earliest_intercept`` answers for one (the same pieces,
the same quadratic and root rules, every piece at once instead of one after the other). The same
arithmetic, so the same numbers: tests hold both to the query's.

Covariances are not read here (``query.position`` gives them where one is needed).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class _Track:
    t_s: np.ndarray           # (N,) prediction times [s]
    xy: np.ndarray            # (N, 2) [m]
    limit_s: float            # last time the prediction extrapolates to (inf: static)
    v_end: np.ndarray         # (2,) velocity of the last piece [m/s] (zero for one point)


class TrackTable:
    """Per-track arrays of a PredictionQuery, read vectorised (built per track on first use)."""

    def __init__(self, query) -> None:
        self.query = query
        self._tracks: dict[int, _Track] = {}
        self._piece_tables: dict[int, _Pieces] = {}

    def _track(self, tid: int) -> _Track:
        tr = self._tracks.get(tid)
        if tr is None:
            p = self.query.prediction(tid)
            limit = self.query.limit_s(tid)
            v = (p.xy[-1] - p.xy[-2]) / (p.t_s[-1] - p.t_s[-2]) if len(p.t_s) > 1 else np.zeros(2)
            tr = _Track(p.t_s, p.xy, limit, v)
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
        if within.all():                             # the common case: every time inside the prediction
            return _interpolated(tr, t)
        after = ~before & ~within
        out[before] = tr.xy[0]
        if within.any():
            out[within] = _interpolated(tr, t[within])
        if after.any():
            dt = np.minimum(t[after], tr.limit_s) - tr.t_s[-1]
            out[after] = tr.xy[-1] + tr.v_end * dt[:, None]
        return out

    def earliest_intercepts(self, tid: int, boat_xy, speed_mps, t0_s) -> np.ndarray:
        """(M,) earliest t >= t0[i] with |p(t) - boat_xy[i]| = speed[i] (t - t0[i]) (NaN where
        there is none before the limit), for M departures (boat_xy (M, 2), speed (M,), t0 (M,)):
        query.earliest_intercept's pieces in time order (still at the first point before the
        prediction starts, the prediction's pieces from the departure on, the last piece's
        velocity beyond the horizon up to the limit), the first root wins. The wait at the first
        point is solved only for the departures before the prediction starts (rare), then the
        prediction's pieces for every departure still without a meeting, all pieces at once
        (each root is element-wise, so solving them in two groups gives the same numbers)."""
        tr = self._track(int(tid))
        b = np.asarray(boat_xy, dtype=float).reshape(-1, 2)
        m = len(b)
        s = np.broadcast_to(np.asarray(speed_mps, dtype=float), (m,))[:, None]
        t0 = np.broadcast_to(np.asarray(t0_s, dtype=float), (m,))[:, None]
        out = np.full(m, np.nan)
        left = np.arange(m)
        static = len(tr.t_s) == 1
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            # a departure before the prediction starts first waits at its first point (a static
            # target: there for ever)
            wait = left if static else np.flatnonzero(t0[:, 0] < tr.t_s[0])
            if len(wait):
                tau, hit = _piece_roots(t0[wait], np.inf if static else tr.t_s[0], tr.xy[:1], _STILL, _STILL_VV,
                                        True, t0[wait], b[wait], s[wait], tr.limit_s)
                met = wait[hit[:, 0]]
                out[met] = t0[met, 0] + tau[hit[:, 0], 0]
                left = np.setdiff1d(left, met)
            pc = self._pieces(tr)
            if len(pc.ta) and len(left):
                k0 = np.maximum(0, np.searchsorted(pc.t_knots, t0[left, 0], side="right") - 1)
                pc = pc.since(int(k0.min()))            # pieces that end before every departure: none of them
                tau, hit = _piece_roots(pc.ta, pc.tb, pc.pa, pc.v, pc.vv, (pc.index[None, :] >= k0[:, None]) & pc.usable,
                                        t0[left], b[left], s[left], tr.limit_s)
                col = np.argmax(hit, axis=1)
                rows = np.arange(len(left))
                got = hit[rows, col]
                out[left[got]] = t0[left[got], 0] + tau[rows[got], col[got]]
        return out

    def _pieces(self, tr: _Track) -> _Pieces:
        pc = self._piece_tables.get(id(tr))
        if pc is None:
            n = len(tr.t_s)
            if n == 1:              # a static target: only its first piece (earliest_intercepts)
                pc = _Pieces(tr.t_s, np.zeros(0), np.zeros(0), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0),
                             np.zeros(0, dtype=int), np.zeros(0, dtype=bool))
            else:
                vel = np.diff(tr.xy, axis=0) / np.diff(tr.t_s)[:, None]
                v = np.vstack([vel, vel[-1:]])
                pc = _Pieces(tr.t_s, np.r_[tr.t_s[:-1], tr.t_s[-1]], np.r_[tr.t_s[1:], tr.limit_s],
                             np.vstack([tr.xy[:-1], tr.xy[-1:]]), v, v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1],
                             np.arange(n), np.r_[np.ones(n - 1, dtype=bool), tr.limit_s > tr.t_s[-1]])
            self._piece_tables[id(tr)] = pc
        return pc


def _interpolated(tr: _Track, t: np.ndarray) -> np.ndarray:
    """(K, 2) the prediction's piecewise-linear positions at times t (K,) within its span."""
    k = np.minimum(np.searchsorted(tr.t_s, t, side="right") - 1, len(tr.t_s) - 2)
    f = ((t - tr.t_s[k]) / (tr.t_s[k + 1] - tr.t_s[k]))[:, None]
    return (1 - f) * tr.xy[k] + f * tr.xy[k + 1]


@dataclass(frozen=True, eq=False)
class _Pieces:
    """A track's linear pieces (query.earliest_intercept's), in time order."""
    t_knots: np.ndarray       # (N,) the prediction's times
    ta: np.ndarray            # (P,) piece start [s]
    tb: np.ndarray            # (P,) piece end [s]
    pa: np.ndarray            # (P, 2) position at the start [m]
    v: np.ndarray             # (P, 2) velocity [m/s]
    vv: np.ndarray            # (P,) its square |v|^2 [m^2/s^2]
    index: np.ndarray         # (P,) piece number (k of query._segments)
    usable: np.ndarray        # (P,) the piece exists (the one beyond the horizon only up to a later limit)

    def since(self, k: int) -> "_Pieces":
        """The pieces from number k on (the knots stay)."""
        return _Pieces(self.t_knots, self.ta[k:], self.tb[k:], self.pa[k:], self.v[k:], self.vv[k:], self.index[k:],
                       self.usable[k:])


_STILL = np.zeros((1, 2))            # the wait at the first point: one piece without velocity
_STILL_VV = np.zeros(1)


def _piece_roots(ta, tb, pa, v, vv, valid, t0, b, s, limit_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(M, P) first roots tau (from t0) of departures (t0 (M, 1), b (M, 2), s (M, 1)) on pieces
    (start ta, end tb, start point pa (P, 2), velocity v (P, 2), vv = |v|^2 (P,); valid (M, P)
    or a bool), and (M, P) where one counts (within the piece and the limit)."""
    lo = np.maximum(ta, t0)
    hi = np.minimum(tb, limit_s)
    valid = valid & (hi >= lo) & (limit_s >= t0)
    w = pa + v * (t0 - ta)[..., None] - b[:, None, :]                      # p(t) - b = w + v tau
    lo, hi = lo - t0, hi - t0
    tau = _first_roots(vv - s * s, 2.0 * (w[..., 0] * v[..., 0] + w[..., 1] * v[..., 1]),
                       w[..., 0] * w[..., 0] + w[..., 1] * w[..., 1], lo, hi, w, v, s)
    return tau, valid & np.isfinite(tau)


def _first_roots(a, b, c, lo, hi, w, v, s):
    """drift_predictor.query._first_root for arrays: the smallest tau in [lo, hi] with
    a tau^2 + b tau + c = 0, lo itself where the gap |w + v tau| - s tau is already closed there;
    NaN where there is none."""
    gap_lo = np.hypot(w[..., 0] + v[..., 0] * lo, w[..., 1] + v[..., 1] * lo) - s * lo
    closed = gap_lo <= 1e-9 * np.maximum(1.0, np.sqrt(np.abs(c)))
    linear = np.abs(a) <= 1e-12 * np.maximum(np.maximum(1.0, np.abs(b)), np.abs(c))
    r_lin = np.where(np.abs(b) > 0.0, -c / b, np.nan)
    disc = b * b - 4.0 * a * c
    sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
    q = np.where(b != 0.0, -0.5 * (b + np.copysign(sq, b)), -0.5 * sq)
    r1 = np.where(q != 0.0, q / a, 0.0)
    r2 = np.where(q != 0.0, c / q, np.nan)
    r1 = np.where(linear, r_lin, r1)
    r2 = np.where(linear, np.nan, r2)

    def inside(r):
        return np.where((r >= lo - 1e-9) & (r <= hi + 1e-9), r, np.nan)
    best = np.fmin(inside(r1), inside(r2))                 # fmin: the smaller, ignoring NaN
    return np.where(closed, lo, np.minimum(np.maximum(best, lo), hi))
