"""Drift query API for the planner (pure numpy): where will a floater be, when can the boat meet it.

A :class:`TrackPrediction` is a track's predicted positions at increasing times, read as a
piecewise-linear path. :class:`PredictionQuery` answers

- ``position(track_id, t)``: linear interpolation between the points. Before the first point the
  first point is returned (the prediction starts at the track's estimate). Beyond the last point
  (the horizon) the path continues with the last segment's velocity, and the covariance with the
  last segment's (positive semi-definite part of the) growth rate, until the extrapolation limit
  ``t_s[0] + extrapolation_factor * (t_s[-1] - t_s[0])``; after it the limit's value is returned.
  A one-point prediction (a static target) stays where it is for ever.
- ``earliest_intercept(track_id, boat_xy, speed, t0)``: the earliest ``t >= t0`` with
  ``|p(t) - boat_xy| = speed (t - t0)``, i.e. the first moment a boat leaving ``boat_xy`` at
  ``t0`` in a straight line at ``speed`` can meet the floater. On each linear piece
  ``p(t) = p_k + v_k (t - t_k)`` this is the quadratic
  ``(|v_k|^2 - s^2) tau^2 + 2 (w . v_k) tau + |w|^2 = 0`` in ``tau = t - t0`` with
  ``w = p_k - v_k (t_k - t0) - boat_xy``; the earliest root inside the piece wins, pieces are
  visited in time order. ``None`` when there is none before the extrapolation limit (e.g. the
  floater drifts away faster than the boat).

The API (names and signatures) is the contract in docs/ARCHITECTURE.md; keyword-only additions
only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

DEFAULT_EXTRAPOLATION_FACTOR = 2.0


@dataclass(frozen=True, eq=False)
class TrackPrediction:
    """One track's predicted drift."""
    track_id: int
    t_s: np.ndarray             # (N,) sim seconds, strictly increasing
    xy: np.ndarray              # (N, 2) map ENU [m]
    cov: np.ndarray             # (N, 2, 2) [m^2]

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, dtype=float).reshape(-1)
        n = len(t)
        if n == 0:
            raise ValueError("t_s: needs at least one point")
        xy = np.asarray(self.xy, dtype=float).reshape(n, 2)
        cov = np.asarray(self.cov, dtype=float).reshape(n, 2, 2)
        for name, a in (("t_s", t), ("xy", xy), ("cov", cov)):
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: must be finite (track {self.track_id})")
        if n > 1 and not np.all(np.diff(t) > 0.0):
            raise ValueError(f"t_s: must be strictly increasing (track {self.track_id})")
        object.__setattr__(self, "track_id", int(self.track_id))
        object.__setattr__(self, "t_s", t)
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "cov", 0.5 * (cov + np.transpose(cov, (0, 2, 1))))

    @property
    def horizon_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])


@dataclass(frozen=True, eq=False)
class Intercept:
    track_id: int
    t_s: float                  # intercept time [sim s]
    xy: np.ndarray              # (2,) intercept point
    cov: np.ndarray             # (2, 2) predicted covariance there


def _psd_part(m: np.ndarray) -> np.ndarray:
    w, v = np.linalg.eigh(0.5 * (m + m.T))
    return (v * np.maximum(w, 0.0)) @ v.T


class PredictionQuery:
    """Positions and intercepts of predicted tracks (see the module docstring)."""

    def __init__(self, predictions: Iterable[TrackPrediction], *,
                 extrapolation_factor: float = DEFAULT_EXTRAPOLATION_FACTOR) -> None:
        if not (math.isfinite(extrapolation_factor) and extrapolation_factor >= 1.0):
            raise ValueError(f"extrapolation_factor: must be >= 1, got {extrapolation_factor}")
        self._factor = float(extrapolation_factor)
        self._preds: dict[int, TrackPrediction] = {}
        self._growth: dict[int, np.ndarray] = {}
        for p in predictions:
            self._preds[p.track_id] = p
            if len(p.t_s) > 1:
                dt = p.t_s[-1] - p.t_s[-2]
                self._growth[p.track_id] = _psd_part((p.cov[-1] - p.cov[-2]) / dt)

    @classmethod
    def static(cls, targets: dict[int, tuple[float, float]], t0_s: float) -> "PredictionQuery":
        """Targets that do not move (one point each, zero covariance)."""
        return cls(TrackPrediction(int(k), np.array([float(t0_s)]), np.asarray(xy, dtype=float).reshape(1, 2),
                                   np.zeros((1, 2, 2))) for k, xy in targets.items())

    def track_ids(self) -> list[int]:
        return sorted(self._preds)

    def prediction(self, track_id: int) -> TrackPrediction:
        """The stored prediction of a track (KeyError when unknown)."""
        return self._preds[int(track_id)]

    def limit_s(self, track_id: int) -> float:
        """Last time position() extrapolates to (inf for a static target)."""
        p = self._preds[int(track_id)]
        if len(p.t_s) == 1:
            return math.inf
        return float(p.t_s[0] + self._factor * p.horizon_s)

    def position(self, track_id: int, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(xy (2,), cov (2, 2)) of the track at t_s; see the module docstring for the ends."""
        p = self._preds[int(track_id)]
        t = float(t_s)
        if len(p.t_s) == 1 or t <= p.t_s[0]:
            return p.xy[0].copy(), p.cov[0].copy()
        if t <= p.t_s[-1]:
            k = int(np.searchsorted(p.t_s, t, side="right")) - 1
            k = min(k, len(p.t_s) - 2)
            f = (t - p.t_s[k]) / (p.t_s[k + 1] - p.t_s[k])
            return ((1 - f) * p.xy[k] + f * p.xy[k + 1]), ((1 - f) * p.cov[k] + f * p.cov[k + 1])
        t = min(t, self.limit_s(track_id))
        v = (p.xy[-1] - p.xy[-2]) / (p.t_s[-1] - p.t_s[-2])
        dt = t - p.t_s[-1]
        return p.xy[-1] + v * dt, p.cov[-1] + self._growth[p.track_id] * dt

    def _segments(self, p: TrackPrediction, t0: float, limit: float):
        """(t_start, t_end, p_start, v) linear pieces covering [t0, limit], in time order."""
        if len(p.t_s) == 1:
            yield (t0, math.inf, p.xy[0], np.zeros(2))
            return
        if t0 < p.t_s[0]:
            yield (t0, float(p.t_s[0]), p.xy[0], np.zeros(2))
        vel = np.diff(p.xy, axis=0) / np.diff(p.t_s)[:, None]
        k0 = max(0, int(np.searchsorted(p.t_s, t0, side="right")) - 1)
        for k in range(k0, len(p.t_s) - 1):
            yield (float(p.t_s[k]), float(p.t_s[k + 1]), p.xy[k], vel[k])
        if limit > p.t_s[-1]:
            yield (float(p.t_s[-1]), limit, p.xy[-1], vel[-1])

    def earliest_intercept(self, track_id: int, boat_xy, speed_mps: float, t0_s: float) -> Intercept | None:
        """Earliest t >= t0 with |p(t) - boat_xy| = speed (t - t0); None if none before the limit."""
        if not (math.isfinite(speed_mps) and speed_mps >= 0.0):
            raise ValueError(f"speed_mps: must be finite and >= 0, got {speed_mps}")
        p = self._preds[int(track_id)]
        b = np.asarray(boat_xy, dtype=float).reshape(2)
        t0 = float(t0_s)
        s = float(speed_mps)
        limit = self.limit_s(track_id)
        if limit < t0:
            return None
        for ta, tb, pa, v in self._segments(p, t0, limit):
            lo = max(ta, t0)
            hi = min(tb, limit)
            if hi < lo:
                continue
            w = pa + v * (t0 - ta) - b           # p(t) - b = w + v tau, tau = t - t0
            tau = _first_root(float(v @ v) - s * s, 2.0 * float(w @ v), float(w @ w), lo - t0, hi - t0,
                              w, v, s)
            if tau is not None:
                t = t0 + tau
                xy, cov = self.position(track_id, t)
                return Intercept(p.track_id, t, xy, cov)
        return None


def _first_root(a: float, b: float, c: float, lo: float, hi: float,
                w: np.ndarray, v: np.ndarray, s: float) -> float | None:
    """Smallest tau in [lo, hi] with a tau^2 + b tau + c = 0 (the gap |w + v tau| - s tau closes).

    Where the boat can already be at the target at lo (gap <= 0, up to rounding) lo itself is the
    answer: that happens at the very start (boat on the target) and guards against a root lost to
    rounding at a piece boundary.
    """
    def gap(tau: float) -> float:
        return float(np.hypot(*(w + v * tau))) - s * tau

    scale = max(1.0, abs(c) ** 0.5)
    if gap(lo) <= 1e-9 * scale:
        return lo
    roots: list[float] = []
    if abs(a) <= 1e-12 * max(1.0, abs(b), abs(c)):
        if abs(b) > 0.0:
            roots.append(-c / b)
    else:
        disc = b * b - 4.0 * a * c
        if disc >= 0.0:
            sq = math.sqrt(disc)
            # numerically stable pair
            q = -0.5 * (b + math.copysign(sq, b)) if b != 0.0 else -0.5 * sq
            if q != 0.0:
                roots.extend([q / a, c / q])
            else:
                roots.append(0.0)
    # every root with tau >= 0 is a true meeting (both sides of |w + v tau| = s tau are >= 0)
    cands = sorted(r for r in roots if lo - 1e-9 <= r <= hi + 1e-9)
    return min(max(cands[0], lo), hi) if cands else None
