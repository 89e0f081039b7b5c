"""Line of sight in space and time: a local goal the boat can reach without meeting a moving obstacle.

The segment manager's local goal is the point ``lookahead_m`` along the planned path, pulled back
until the straight line to it is clear of reefs and banks (segments.py, costmap.LineOfSight). That
line cuts the path's corners, and a corner the global planner made to pass a moving obstacle
astern is one the controller must not cut: the straight line runs into the obstacle's way at the
time the obstacle is there, the DWA's rollouts towards the goal all meet the obstacle, and the best
one runs ahead of it (traced: uniform_0p15 seed 4, where the plan went round the west end of the
eastbound obstacle's lane, the line of sight crossed the lane 0.3 m further east, and the boat ran
east in front of the obstacle until the stuck check fired 10 s later; four floaters left the area).

:class:`TrafficSight` wraps a static line of sight. A line counts as free when the static one is,
and when a boat running along it at ``speed_mps`` (from now, stopping nowhere: only the run to
the goal is judged, up to ``horizon_s``) stays at least hull + obstacle radius + ``margin_m`` from
every moving obstacle, each extrapolated at constant velocity (as the DWA's critics and the
give-way check do). The goal is then the furthest candidate free in both senses; when no candidate
is free of the traffic it is the furthest free of reefs alone (the DWA's own obstacle checks then
keep the boat clear), so a passing obstacle can shorten the lookahead but never leave the boat
without a goal.

Off by default (``SegmentSettings.sight_traffic``). Measured on the lockstep mission bench
(field/improved, the paper's eight scenarios, seeds 0-19, 160 runs) it was even with the code
without it: 136 against 136 of 160 succeeded, 784 against 780 of 820 floaters collected, no
contact either way; runs moved both ways (uniform_0p15 16 against 14 of 20, uniform_0p10 19
against 17, accelerating 8 against 10, vortex 15 against 17). In the closed-loop harness
(paper scenarios plus harbour_piers, seeds 0-9) 87 against 88 of 90: accelerating seed 3 was
lost, with a 0.03 m clearance from a moving obstacle. The traced run it was made for is cleaned
with it; where it loses, the boat that keeps behind an obstacle on the planned side is carried
by the current towards the obstacle's lane and the DWA runs alongside it instead (uniform_0p15
seed 0). It is there for the controller that handles that case.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from asv_common.spec import require as _require

from .critics import ObstacleSet
from .give_way import hull_gaps


@dataclass(frozen=True)
class TrafficSightSettings:
    """Checked by SegmentSettings (sight_traffic_* fields), which holds the tuned values."""
    speed_mps: float          # the boat's speed along the line [m/s]
    margin_m: float           # hull-to-disc clearance the line must keep [m]
    horizon_s: float          # how far ahead the run is judged [s]
    step_s: float             # time step of the check [s]
    hull_radius_m: float

    def __post_init__(self) -> None:
        for name in ("speed_mps", "horizon_s", "step_s"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("margin_m", "hull_radius_m"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")


def traffic_free(s: TrafficSightSettings, a, bs, obstacles: ObstacleSet | None) -> np.ndarray:
    """(K,) bool: which straight runs a -> bs[k] at s.speed_mps keep clear of the moving obstacles.
    Non-finite end points are never free."""
    a = np.asarray(a, dtype=float).reshape(2)
    bs = np.asarray(bs, dtype=float).reshape(-1, 2)
    finite = np.all(np.isfinite(bs), axis=1) & bool(np.all(np.isfinite(a)))
    if obstacles is None or len(obstacles) == 0 or len(bs) == 0:
        return finite
    t = s.step_s * np.arange(0, int(math.floor(s.horizon_s / s.step_s + 1e-9)) + 1)        # (T,)
    d = np.where(finite[:, None], bs - a, 0.0)                                              # (K, 2)
    length = np.hypot(d[:, 0], d[:, 1])
    unit = np.divide(d, length[:, None], out=np.zeros_like(d), where=length[:, None] > 1e-9)
    pos = obstacles.at(t)                                                                   # (T, M, 2)
    free = finite.copy()
    for k in np.flatnonzero(finite):
        on_line = s.speed_mps * t <= length[k] + 1e-9                  # the run, not a wait at its end
        run = a[None, :] + (s.speed_mps * t[on_line])[:, None] * unit[k][None, :]
        gaps = hull_gaps(run, pos[on_line], obstacles.radius_m, s.hull_radius_m)
        free[k] = bool(gaps.size == 0 or gaps.min() >= s.margin_m)
    return free


class TrafficSight:
    """A line of sight that also keeps clear of moving obstacles (see the module docstring):
    ``los(a, b)`` is free of both, ``first_free(a, bs)`` falls back to the reefs alone when no
    line is free of the traffic; ``static`` is the reef-and-bank line of sight."""

    def __init__(self, static, settings: TrafficSightSettings, obstacles: ObstacleSet | None) -> None:
        self.static = static
        self.settings = settings
        self.obstacles = obstacles

    def __call__(self, a, b) -> bool:
        """Is the line a -> b free of reefs and of the traffic (no fallback)?"""
        b = np.asarray(b, dtype=float).reshape(1, 2)
        return bool(traffic_free(self.settings, a, b, self.obstacles)[0]) and self._static_first(a, b) == 0

    def first_free(self, a, bs) -> int:
        """Index of the first end point whose line from a is free of reefs and of the traffic;
        when none is free of the traffic, of the first free of reefs; -1: none of either."""
        bs = np.asarray(bs, dtype=float).reshape(-1, 2)
        clear = np.flatnonzero(traffic_free(self.settings, a, bs, self.obstacles))
        if len(clear):
            k = self._static_first(a, bs[clear])
            if k >= 0:
                return int(clear[k])
        return self._static_first(a, bs)

    def _static_first(self, a, bs: np.ndarray) -> int:
        first = getattr(self.static, "first_free", None)
        if first is not None:
            return int(first(a, bs))
        return next((i for i, b in enumerate(bs) if self.static(a, b)), -1)
