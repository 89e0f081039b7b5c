"""The UAV's survey flight (pure numpy): lawnmower pattern and a stop-and-measure timeline.

The UAV flies a boustrophedon ("lawnmower") pattern over the scenario area. Along it, sample
points are spaced at most ``sample_spacing_m`` apart; the UAV flies straight from one sample point
to the next at ``speed_mps`` and hovers ``dwell_s`` over each while the radar integrates. A reading
is complete at the end of its dwell. Everything is in the map frame (ENU, metres); z is the
altitude above the water.

Coarse first (``coarse_spacing_m`` > 0): the sample points are flown in two passes. The first
takes, in pattern order, every point at least ``coarse_spacing_m`` from those already taken (on
the paper's 10 m map: a 3 x 3 grid, about 40 s); the second flies the rest back in reverse
order. A plain lawnmower reaches the far side of the area only at the end (120 s there), while
missions take 60-130 s: until then the flow estimate there was an extrapolation (in the vortex
case the wrong way round: floaters predicted to leave the area east drifted north). The first
pass gives a whole-area estimate early, at about 10 % more flight time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from asv_common.spec import require, spec


@dataclass(frozen=True)
class SurveySettings:
    altitude_m: float = field(default=12.0, metadata=spec("flight altitude above the water [m]", 0.5, 200.0))
    speed_mps: float = field(default=3.0, metadata=spec("transit speed between sample points [m/s]", 0.05, 30.0))
    line_spacing_m: float = field(default=2.5, metadata=spec("distance between lawnmower lines [m]", 0.05, 1000.0))
    margin_m: float = field(default=0.5, metadata=spec("inset of the pattern from the area edge [m]", 0.0, 1000.0))
    sample_spacing_m: float = field(default=2.0, metadata=spec("largest distance between radar sample points [m]", 0.05, 1000.0))
    dwell_s: float = field(default=3.0, metadata=spec("hover (radar integration) time per sample point [s]", 0.0, 600.0))
    resurvey_period_s: float = field(default=0.0, metadata=spec(
        "start-to-start period of automatic re-surveys [s]; 0 = only on the /uav/survey service", 0.0, 1e6))
    coarse_spacing_m: float = field(default=3.5, metadata=spec(
        "first pass: sample points at least this far apart over the whole area, then the rest [m]; 0 = one pass",
        0.0, 1000.0))

    def __post_init__(self) -> None:
        for name in ("altitude_m", "speed_mps", "line_spacing_m", "sample_spacing_m"):
            v = getattr(self, name)
            require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("margin_m", "dwell_s", "resurvey_period_s", "coarse_spacing_m"):
            v = getattr(self, name)
            require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")


def lawnmower(area: tuple[float, float, float, float], spacing_m: float, margin_m: float) -> np.ndarray:
    """Boustrophedon waypoints (N, 2) over area (x_min, y_min, x_max, y_max), lines along x.

    The lines are inset by margin_m from the edges (clamped to the centre when the area is smaller
    than twice the margin) and evenly spaced in y, at most spacing_m apart. Consecutive lines run
    in opposite directions; the waypoints are the line ends.
    """
    x_min, y_min, x_max, y_max = (float(v) for v in area)
    if not all(math.isfinite(v) for v in (x_min, y_min, x_max, y_max)) or x_max <= x_min or y_max <= y_min:
        raise ValueError(f"area: expected finite (x_min, y_min, x_max, y_max) with max > min, got {area}")
    if not (math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ValueError(f"spacing_m: must be finite and > 0, got {spacing_m}")
    if not (math.isfinite(margin_m) and margin_m >= 0.0):
        raise ValueError(f"margin_m: must be finite and >= 0, got {margin_m}")
    mx = min(margin_m, 0.5 * (x_max - x_min))
    my = min(margin_m, 0.5 * (y_max - y_min))
    x0, x1 = x_min + mx, x_max - mx
    y0, y1 = y_min + my, y_max - my
    n_lines = int(math.ceil((y1 - y0) / spacing_m - 1e-9)) + 1 if y1 > y0 else 1
    ys = np.linspace(y0, y1, n_lines) if n_lines > 1 else np.array([0.5 * (y0 + y1)])
    pts = []
    for k, y in enumerate(ys):
        a, b = (x0, x1) if k % 2 == 0 else (x1, x0)
        pts.append((a, y))
        if b != a:
            pts.append((b, y))
    return np.asarray(pts, dtype=float)


def sample_points(waypoints: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points along the polyline through waypoints, every vertex included, at most spacing_m apart."""
    wp = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if len(wp) == 0:
        raise ValueError("waypoints: need at least one waypoint")
    if not np.all(np.isfinite(wp)):
        raise ValueError("waypoints: must be finite")
    out = [wp[0]]
    for a, b in zip(wp[:-1], wp[1:]):
        length = float(np.hypot(*(b - a)))
        if length < 1e-9:
            continue
        n = int(math.ceil(length / spacing_m - 1e-9))
        for i in range(1, n + 1):
            out.append(a + (b - a) * (i / n))
    return np.asarray(out, dtype=float)


def coarse_first(points: np.ndarray, spacing_m: float) -> np.ndarray:
    """The same points in two passes: first, in order, every point at least spacing_m from the
    points already taken; then the others in reverse order (flying back). spacing_m <= 0: as given."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if spacing_m <= 0.0 or len(pts) < 3:
        return pts.copy()
    first: list[int] = []
    for i, p in enumerate(pts):
        if not first or float(np.min(np.linalg.norm(pts[first] - p, axis=1))) >= spacing_m:
            first.append(i)
    taken = set(first)
    rest = [i for i in range(len(pts) - 1, -1, -1) if i not in taken]
    return pts[first + rest]


class SurveyFlight:
    """Stop-and-measure flight: fly to each sample point (coarse pass first, see the module
    docstring), hover dwell_s, move on.

    The flight starts at t0_s at ``start_xy`` (default: the first sample point), so a re-survey
    can begin wherever the UAV hovers. After the last dwell the UAV hovers over the last point.
    """

    def __init__(self, waypoints: np.ndarray, settings: SurveySettings, t0_s: float,
                 start_xy: np.ndarray | None = None) -> None:
        if not math.isfinite(t0_s):
            raise ValueError(f"t0_s: must be finite, got {t0_s}")
        self.settings = settings
        self.t0_s = float(t0_s)
        self.points = coarse_first(sample_points(waypoints, settings.sample_spacing_m), settings.coarse_spacing_m)
        start = self.points[0] if start_xy is None else np.asarray(start_xy, dtype=float).reshape(2)
        # Knots of a piecewise-linear timeline: start, then (arrive, leave) per sample point.
        legs = np.diff(np.vstack([start[None, :], self.points]), axis=0)
        travel = np.hypot(legs[:, 0], legs[:, 1]) / settings.speed_mps
        per_point = travel + settings.dwell_s
        self.sample_end_s = self.t0_s + np.cumsum(per_point)        # end of each dwell
        arrive = self.sample_end_s - settings.dwell_s
        self._knot_t = np.concatenate([[self.t0_s], np.column_stack([arrive, self.sample_end_s]).ravel()])
        self._knot_xy = np.vstack([start[None, :], np.repeat(self.points, 2, axis=0)])

    @property
    def end_s(self) -> float:
        """Survey end time (end of the last dwell) [s]."""
        return float(self.sample_end_s[-1])

    def position(self, t_s: float) -> np.ndarray:
        """(3,) x, y, z (altitude) in map ENU at time t_s (clamped to the flight's start and end)."""
        x = np.interp(t_s, self._knot_t, self._knot_xy[:, 0])
        y = np.interp(t_s, self._knot_t, self._knot_xy[:, 1])
        return np.array([x, y, self.settings.altitude_m])

    def samples_due(self, t_prev_s: float, t_now_s: float) -> list[tuple[float, np.ndarray]]:
        """(t_end_of_dwell, xy) of the readings completed in (t_prev_s, t_now_s], in time order."""
        if t_now_s <= t_prev_s:
            return []
        lo = int(np.searchsorted(self.sample_end_s, t_prev_s, side="right"))
        hi = int(np.searchsorted(self.sample_end_s, t_now_s, side="right"))
        return [(float(self.sample_end_s[i]), self.points[i].copy()) for i in range(lo, hi)]
