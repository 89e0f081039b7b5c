"""Moving obstacles for the planner (pure numpy): where they will be, and where a leg meets them.

The boat's lidar (``/asv/obstacles``) reports each moving obstacle's centre, ground velocity and
radius. The planner predicts each one forward at constant velocity for ``horizon_s`` after it
was seen, and times a leg at the plan's speed from its departure: a leg *meets* an obstacle
where the boat would come closer to its predicted centre than the two radii plus ``margin_m``,
the margin growing by ``growth_mps`` per second ahead (the boat's timing and the obstacle's
course are less certain the further ahead). Beyond the horizon nothing is predicted: a turn at the
end of a lane, or a new obstacle, is the controller's to avoid.

The planner (``planner._Mission.clear_of_traffic``) makes such a leg again round the stretch of
the obstacle's track where they would meet (``sweep_s`` either side of the meeting, blocking the
same reach: a space-time conflict turned into a temporary reef, as conflict-based search adds a
constraint and plans again), up to ``max_repairs`` times, and takes the new leg when it meets no
obstacle and is at most ``max_detour_s`` longer at the plan's speed. A leg through a passage the
obstacle is coming along passes it on the side with room, or goes the other way round. Where
there is no way round (the boat or the meeting inside that reach, a passage the obstacle fills)
the leg is kept and the controller keeps clear of the obstacle.

A first leg that keeps its conflict (no way round) makes the boat wait, and the order did not
know: ``Traffic.departure_wait`` is how much later the boat could leave along it at the plan's
speed and meet no obstacle (``MissionPlan.first_leg_wait``, in the planner's log line). With
``wait_replans`` > 0 (off by default: even on the mission bench, see the change log)
``planner.plan_mission`` plans again with that wait charged to the first target
(``ordering.RouteTimer.start_waits``), up to ``wait_replans`` times, so the order may serve another
target while the obstacle clears the way. When the next first target has to wait as long, the
obstacle is in the boat's way whichever way it leaves (one passing the boat now): that is the
controller's, and the plan without waits is taken.

Meetings are timed against the obstacles too (``Traffic.clear_at``, used by
``ordering.RouteTimer``): a floater's meeting place is *taken* while an obstacle comes within the
same reach of it from ``meeting_s`` before the meeting to ``meeting_s`` after; the meeting then
waits for the first moment the floater is clear (as it waits for a floater to leave a reef's
clearance), so a floater beside a lane is met before or after the obstacle passes, and the order
is timed with those waits.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from .collision import check


@dataclass(frozen=True)
class TrafficSettings:
    enabled: bool = field(default=True, metadata={
        "description": "plan legs clear of the moving obstacles' predicted tracks (/asv/obstacles)"})
    horizon_s: float = field(default=15.0, metadata={
        "description": "an obstacle is predicted at constant velocity this long after it was seen [s]",
        "lo": 0.0, "hi": 600.0})
    margin_m: float = field(default=0.1, metadata={
        "description": "a leg meets an obstacle closer than the hull and obstacle radii plus this [m]",
        "lo": 0.0, "hi": 10.0})
    growth_mps: float = field(default=0.0, metadata={
        "description": "the margin grows by this per second ahead of now (timing uncertainty; 0.05 made meetings "
                       "wait for obstacles metres away) [m/s]",
        "lo": 0.0, "hi": 10.0})
    step_s: float = field(default=0.25, metadata={
        "description": "time step of the conflict check along a leg [s]", "lo": 0.01, "hi": 10.0})
    max_repairs: int = field(default=3, metadata={
        "description": "times a leg is made again round the obstacles it meets (0: only checked)",
        "lo": 0, "hi": 10})
    sweep_s: float = field(default=1.5, metadata={
        "description": "the obstacle's disc a leg is planned round spans its track this long before and after "
                       "the meeting [s]", "lo": 0.0, "hi": 60.0})
    max_detour_s: float = field(default=10.0, metadata={
        "description": "a leg made again round an obstacle is taken when it is at most this much longer "
                       "at the plan's speed [s]", "lo": 0.0, "hi": 3600.0})
    memory_s: float = field(default=3.0, metadata={
        "description": "an obstacle the lidar has not reported for this long is forgotten [s]",
        "lo": 0.0, "hi": 600.0})
    wait_replans: int = field(default=0, metadata={
        "description": "times a plan whose first leg meets a moving obstacle with no way round is made again "
                       "with the wait for it charged to that first target (the order may then serve another "
                       "target first); 0: off, the wait is only reported (off: 4 was even on the mission "
                       "bench, 137 against 136 of 160, with a reef contact and a boat stuck at a reef "
                       "corner; see the change log)", "lo": 0, "hi": 10})
    wait_step_s: float = field(default=0.5, metadata={
        "description": "the wait for a leg with no way round is found in steps of this [s]", "lo": 0.01, "hi": 60.0})
    meeting_s: float = field(default=1.0, metadata={
        "description": "a meeting place is taken while an obstacle comes within reach of it from this long before "
                       "the meeting to this long after: the meeting waits until the floater is clear [s]",
        "lo": 0.0, "hi": 60.0})

    def __post_init__(self) -> None:
        for name in ("horizon_s", "margin_m", "growth_mps", "sweep_s", "max_detour_s", "memory_s", "meeting_s"):
            v = getattr(self, name)
            check(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")
        for name in ("step_s", "wait_step_s"):
            v = getattr(self, name)
            check(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("max_repairs", "wait_replans"):
            v = getattr(self, name)
            check(0 <= v <= 10, name, f"must be in [0, 10], got {v}")


@dataclass(frozen=True)
class ObstacleTrack:
    """One moving obstacle as last seen (map ENU)."""
    id: int
    xy: tuple[float, float]          # centre [m]
    velocity_mps: tuple[float, float]
    radius_m: float
    stamp_s: float                   # when it was seen [s]

    def __post_init__(self) -> None:
        vals = (*self.xy, *self.velocity_mps, self.radius_m, self.stamp_s)
        if len(self.xy) != 2 or len(self.velocity_mps) != 2 or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"obstacle {self.id}: non-finite or malformed position, velocity, radius or stamp")
        if self.radius_m < 0.0:
            raise ValueError(f"obstacle {self.id}: radius_m must be >= 0, got {self.radius_m}")


@dataclass(frozen=True)
class Conflict:
    """Where and when a leg first meets an obstacle."""
    obstacle_id: int
    t_s: float                       # when [s]
    boat_xy: np.ndarray              # (2,) the boat then [m]
    obstacle_xy: np.ndarray          # (2,) the obstacle's predicted centre then [m]
    radius_m: float                  # the obstacle's radius [m]
    velocity_mps: tuple[float, float] = (0.0, 0.0)


def timed_points(path, t_depart_s: float, speed_mps: float, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The boat along path from t_depart_s at speed_mps, every step_s and at the end:
    (times (K,), points (K, 2))."""
    p = np.asarray(path, dtype=float).reshape(-1, 2)
    seg = np.hypot(*np.diff(p, axis=0).T) if len(p) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    d = np.append(np.arange(0.0, total, speed_mps * step_s), total)
    xy = np.column_stack([np.interp(d, s, p[:, 0]), np.interp(d, s, p[:, 1])])
    return t_depart_s + d / speed_mps, xy


class Traffic:
    """The moving obstacles the planner knows of at ``now_s``, predicted forward: those of
    ``tracks`` seen at most ``memory_s`` before it."""

    def __init__(self, tracks, now_s: float, settings: TrafficSettings = TrafficSettings()) -> None:
        if not math.isfinite(now_s):
            raise ValueError(f"Traffic.now_s: must be finite, got {now_s}")
        self.settings = settings
        self.now_s = float(now_s)
        self.tracks = tuple(t for t in tracks if self.now_s - t.stamp_s <= settings.memory_s)
        self._xy = np.array([t.xy for t in self.tracks], dtype=float).reshape(-1, 2)
        self._v = np.array([t.velocity_mps for t in self.tracks], dtype=float).reshape(-1, 2)
        self._r = np.array([t.radius_m for t in self.tracks], dtype=float)
        self._seen = np.array([t.stamp_s for t in self.tracks], dtype=float)
        w = settings.meeting_s
        n = max(1, int(math.ceil(2.0 * w / settings.step_s))) + 1 if w > 0.0 else 1
        self._meeting_offsets = np.linspace(-w, w, n)        # clear_at's times round a meeting [s]

    def __len__(self) -> int:
        return len(self.tracks)

    def positions(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted centres at times t_s (K,): ((K, M, 2) [m], (K, M) bool: within the horizon)."""
        t = np.asarray(t_s, dtype=float).reshape(-1, 1)
        dt = t - self._seen[None, :]
        known = (dt >= -1e-9) & (dt <= self.settings.horizon_s)
        return self._xy[None, :, :] + dt[:, :, None] * self._v[None, :, :], known

    def reach_m(self, conflict: Conflict, hull_radius_m: float) -> float:
        """How close to the obstacle's centre the boat may come at the meeting: the radii and the
        margin, grown for the time ahead [m]."""
        ahead = max(conflict.t_s - self.now_s, 0.0)
        return conflict.radius_m + hull_radius_m + self.settings.margin_m + self.settings.growth_mps * ahead

    def _gaps(self, t: np.ndarray, bx: np.ndarray, by: np.ndarray, hull_radius_m: float) -> np.ndarray:
        """(..., M) bool: the boat at (bx, by) at times t (arrays of one shape, or broadcasting to
        it) within the reach of obstacle m (known then); positions' arithmetic, per coordinate."""
        dt = t[..., None] - self._seen
        known = (dt >= -1e-9) & (dt <= self.settings.horizon_s)
        gap = np.hypot(bx[..., None] - (self._xy[:, 0] + dt * self._v[:, 0]),
                       by[..., None] - (self._xy[:, 1] + dt * self._v[:, 1]))
        ahead = np.maximum(t - self.now_s, 0.0)[..., None]
        reach = self._r + hull_radius_m + self.settings.margin_m + self.settings.growth_mps * ahead
        return known & (gap < reach)

    def clear_at(self, xy, t_s, hull_radius_m: float) -> np.ndarray:
        """(N,) bool: a boat at xy[i] (N, 2) from meeting_s before t_s[i] (N,) to meeting_s after it
        (sampled every step_s or finer, both ends included) stays out of every obstacle's reach (a
        meeting place that is not taken then)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        t = np.asarray(t_s, dtype=float).reshape(-1)
        if not self.tracks or not self.settings.enabled or not len(t):
            return np.ones(len(t), dtype=bool)
        # every offset at once: (offsets, N, M)
        hit = self._gaps(t[None, :] + self._meeting_offsets[:, None], xy[:, 0], xy[:, 1], hull_radius_m)
        return ~hit.any(axis=(0, 2))

    def first_conflict(self, path, t_depart_s: float, speed_mps: float, hull_radius_m: float) -> Conflict | None:
        """The first time the boat, timed along path at speed_mps from t_depart_s, meets an obstacle
        (None: it meets none within the horizon)."""
        if not self.tracks or not self.settings.enabled or len(np.asarray(path).reshape(-1, 2)) == 0:
            return None
        t, boat = timed_points(path, t_depart_s, speed_mps, self.settings.step_s)
        hit = self._gaps(t, boat[:, 0], boat[:, 1], hull_radius_m)
        if not hit.any():
            return None
        k, m = np.argwhere(hit)[0]
        obs, _ = self.positions(t[k:k + 1])
        return Conflict(self.tracks[m].id, float(t[k]), boat[k].copy(), obs[0, m].copy(), float(self._r[m]),
                        self.tracks[m].velocity_mps)

    def departure_wait(self, path, t_depart_s: float, speed_mps: float, hull_radius_m: float) -> float:
        """How long the boat waits before it drives path at speed_mps and meets no obstacle: the
        least multiple of wait_step_s (0 when it meets none leaving at t_depart_s). Beyond the
        horizon nothing is predicted, so the wait ends there at the latest [s]."""
        step = self.settings.wait_step_s
        last = max(float(self._seen.max()) + self.settings.horizon_s - t_depart_s, 0.0) if len(self) else 0.0
        n = int(math.ceil(last / step)) + 1
        for k in range(n + 1):
            if self.first_conflict(path, t_depart_s + k * step, speed_mps, hull_radius_m) is None:
                return k * step
        return n * step


def conflict_region(conflict: Conflict, sweep_s: float, reach_m: float, clearance_m: float,
                    quad_segs: int = 4) -> Polygon:
    """Where the obstacle's centre is sweep_s before and after the meeting (along its velocity),
    as a polygon (map ENU [m]) that, buffered by the world's clearance_m, blocks reach_m round
    that stretch of its track (at least a sliver of 0.05 m): the temporary reef the leg is
    planned round."""
    c = np.asarray(conflict.obstacle_xy, dtype=float)
    v = np.asarray(conflict.velocity_mps, dtype=float) * sweep_s
    r = max(reach_m - clearance_m, 0.05)
    if float(np.hypot(*v)) < 1e-9:
        return Point(c).buffer(r, quad_segs=quad_segs)
    return LineString([c - v, c + v]).buffer(r, quad_segs=quad_segs)
