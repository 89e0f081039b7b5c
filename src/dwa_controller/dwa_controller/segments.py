"""Segment manager (pure numpy): which key node of the cleaning plan the controller tracks.

The plan's path (start -> intercept of every planned target -> final target) is cut at its key
nodes (``CleaningPlan.key_node_indices``: each planned target's intercept, then the final target).
Segment k runs from key node k-1 (the path start for k = 0) to key node k.

- the segment target is key node k; the local goal (what the heading / progress critics aim at) is
  the point ``lookahead_m`` further along the segment than the boat's projection on it, so the
  boat follows the planned way around reefs instead of heading straight for the key node -- but
  never a point the boat cannot see: with a line-of-sight test (``update(..., line_free=...)``)
  the goal is pulled back along the path (``lookahead_step_m`` at a time, down to the boat's
  projection) until the straight line to it is free. A goal behind a reef corner would pull the
  boat's rollouts into the reef while the reef critics push them back: the local minimum where a
  boat stalls next to a reef; with ``sight_traffic`` (off) the line must also keep clear of the
  moving obstacles in time (traffic_sight.py), so the goal does not cut a corner the plan made to
  pass an obstacle astern;
- within ``homing_radius_m`` of a cleaning target the boat homes on the tracked floater's current
  estimate (paper: approach at reduced speed, corrected by the camera) at ``homing_speed_mps``;
- a cleaning segment is done when its floater is collected: a bin-sensor event (/asv/collected)
  during the segment within ``collect_match_radius_m`` of the target, or the track's status
  COLLECTED; it is also done (skipped) when its track is LOST / gone, when the intercept is reached
  with no track to home on, or after ``homing_timeout_s`` of homing without a catch;
- the final segment is done within ``arrive_radius_m`` of the final target; then the plan is
  finished and the controller holds (zero command). Should the current push the holding boat
  further than ``station_keep_radius_m`` away, the final segment re-opens (straight back to the
  target) until it arrives again. On the final segment the top speed falls with the distance
  (sqrt(2 a d)) so the boat stops near the target instead of overshooting.
- hold back (``hold_back``): a planned meeting the plan says not to reach before a time
  (``PlanInput.not_before_s``: a moving obstacle takes the meeting place until then, or the
  floater is still inside a reef's clearance) caps the top speed at what the rest of the way
  (along the segment, or to the floater while homing) needs to get there at that time, never
  below ``hold_back_min_speed_mps`` (``SegmentStatus.hold_back_cap_mps``; the controller applies
  it while no moving obstacle comes near the boat). Without it the boat, faster than the plan's
  cruise speed, came to the meeting place seconds early and ran into the obstacle the plan
  waited for.
- a new plan (plan_id changes) restarts at segment 0.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Mapping, Sequence

import numpy as np

from asv_common.spec import require as _require
from asv_common.spec import spec as _spec
from asv_common.status import TrackStatus

TRACK_TENTATIVE, TRACK_CONFIRMED, TRACK_LOST, TRACK_COLLECTED = (TrackStatus.TENTATIVE, TrackStatus.CONFIRMED,
                                                              TrackStatus.LOST, TrackStatus.COLLECTED)


@dataclass(frozen=True)
class SegmentSettings:
    arrive_radius_m: float = field(default=0.4, metadata=_spec("final target reached within this distance [m]", 0.01, 100.0))
    homing_radius_m: float = field(default=1.5, metadata=_spec("home on the tracked floater within this distance [m]", 0.0, 100.0))
    homing_speed_mps: float = field(default=0.6, metadata=_spec("top speed while homing on a floater [m/s]", 0.01, 10.0))
    lookahead_m: float = field(default=3.0, metadata=_spec("local goal distance ahead along the segment [m]", 0.0, 100.0))
    lookahead_step_m: float = field(default=0.25, metadata=_spec(
        "a local goal out of sight is pulled back along the path by this much at a time [m]", 0.01, 100.0))
    sight_clearance_m: float = field(default=0.5, metadata=_spec(
        "line of sight to the local goal: the straight line keeps this distance from reefs and "
        "banks (boat centre; hull 0.25 m + a 0.25 m gap) [m]", 0.0, 100.0))
    sight_traffic: bool = field(default=False, metadata=_spec(
        "the line of sight to the local goal must also keep clear of the moving obstacles: a boat "
        "running along it at the DWA's top speed stays sight_traffic_margin_m (hull to obstacle) from "
        "each, extrapolated at constant velocity (traffic_sight.py); so the goal does not cut a corner "
        "the plan made to pass an obstacle astern (off: no better on the mission bench, see "
        "traffic_sight.py)"))
    sight_traffic_margin_m: float = field(default=0.3, metadata=_spec(
        "clearance of that run from a moving obstacle, hull to obstacle [m]", 0.0, 100.0))
    sight_traffic_horizon_s: float = field(default=6.0, metadata=_spec(
        "how far ahead that run is judged [s]", 0.1, 120.0))
    sight_traffic_step_s: float = field(default=0.25, metadata=_spec(
        "time step of that check [s]", 0.01, 10.0))
    collect_match_radius_m: float = field(default=1.5, metadata=_spec(
        "a collection event this close to the target completes the segment [m]", 0.01, 100.0))
    intercept_reached_radius_m: float = field(default=0.4, metadata=_spec(
        "with no track to home on, the intercept counts as reached within this distance [m]", 0.01, 100.0))
    homing_timeout_s: float = field(default=30.0, metadata=_spec(
        "give a floater up after homing on it this long without a catch [s]", 1.0, 1e5))
    final_decel_mps2: float = field(default=0.4, metadata=_spec(
        "deceleration the final approach is planned with, sqrt(2 a d) top speed; 0 = off [m/s^2]", 0.0, 20.0))
    min_approach_speed_mps: float = field(default=0.15, metadata=_spec(
        "the final-approach speed cap never goes below this [m/s]", 0.0, 10.0))
    station_keep_radius_m: float = field(default=1.0, metadata=_spec(
        "after arriving, a boat the current pushes further than this from the final target "
        "approaches it again (0 = never: hold wherever it drifts) [m]", 0.0, 100.0))
    hold_back: bool = field(default=True, metadata=_spec(
        "a meeting the plan says not to reach before a time (CleaningTarget.not_before) caps the speed "
        "so that the boat gets there at that time"))
    hold_back_min_speed_mps: float = field(default=0.25, metadata=_spec(
        "holding back never caps the speed below this (the boat keeps steering way against the "
        "current) [m/s]", 0.01, 10.0))
    hold_back_clearance_m: float = field(default=1.0, metadata=_spec(
        "the controller does not hold back while a moving obstacle, predicted over the DWA horizon, "
        "comes closer than this to a boat that would stay where it is (hull to obstacle): a slow boat "
        "cannot get out of its way [m]", 0.0, 100.0))

    def __post_init__(self) -> None:
        for name in ("arrive_radius_m", "homing_speed_mps", "collect_match_radius_m",
                     "intercept_reached_radius_m", "homing_timeout_s", "lookahead_step_m",
                     "hold_back_min_speed_mps", "sight_traffic_horizon_s", "sight_traffic_step_s"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v > 0.0, name, f"must be finite and > 0, got {v}")
        for name in ("homing_radius_m", "lookahead_m", "final_decel_mps2", "min_approach_speed_mps",
                     "station_keep_radius_m", "sight_clearance_m", "hold_back_clearance_m",
                     "sight_traffic_margin_m"):
            v = getattr(self, name)
            _require(math.isfinite(v) and v >= 0.0, name, f"must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class PlanInput:
    """A cleaning plan in core types."""
    plan_id: int
    path_xy: np.ndarray                  # (N, 2) map ENU [m]
    key_node_indices: tuple[int, ...]    # into path_xy: planned intercepts, then the final target
    target_track_ids: tuple[int, ...]    # track of each planned intercept (len = len(keys) - 1)
    # per planned intercept: the time before which the boat should not be there (None: any time);
    # () = none for every intercept [s of the input clock]
    not_before_s: tuple[float | None, ...] = ()

    def __post_init__(self) -> None:
        p = np.asarray(self.path_xy, dtype=float)
        _require(p.ndim == 2 and p.shape[1] == 2 and len(p) >= 1, "path_xy",
                 f"must be (N >= 1, 2), got shape {p.shape}")
        _require(bool(np.all(np.isfinite(p))), "path_xy", "must be finite")
        object.__setattr__(self, "path_xy", p)
        keys = tuple(int(k) for k in self.key_node_indices)
        _require(len(keys) >= 1, "key_node_indices", "needs at least the final target")
        _require(all(0 <= k < len(p) for k in keys), "key_node_indices",
                 f"must index into the {len(p)} path poses, got {keys}")
        _require(all(b >= a for a, b in zip(keys, keys[1:])), "key_node_indices",
                 f"must not decrease, got {keys}")
        object.__setattr__(self, "key_node_indices", keys)
        ids = tuple(int(i) for i in self.target_track_ids)
        _require(len(ids) == len(keys) - 1, "target_track_ids",
                 f"needs one track per planned intercept ({len(keys) - 1}), got {len(ids)}")
        object.__setattr__(self, "target_track_ids", ids)
        nb = tuple(None if t is None else float(t) for t in self.not_before_s)
        _require(len(nb) in (0, len(ids)), "not_before_s",
                 f"needs one time (or None) per planned intercept ({len(ids)}) or none, got {len(nb)}")
        _require(all(t is None or math.isfinite(t) for t in nb), "not_before_s", f"must be finite or None, got {nb}")
        object.__setattr__(self, "not_before_s", nb)

    def not_before(self, index: int) -> float | None:
        """When the boat should be at planned intercept `index` at the earliest (None: any time)."""
        return self.not_before_s[index] if index < len(self.not_before_s) else None

    @classmethod
    def from_path(cls, plan_id: int, path_xy) -> "PlanInput":
        """A bare path: one segment to its last pose."""
        p = np.asarray(path_xy, dtype=float)
        return cls(plan_id, p, (len(p) - 1,), ())


@dataclass(frozen=True)
class TrackInfo:
    id: int
    xy: tuple[float, float]
    status: int
    vel: tuple[float, float] = (0.0, 0.0)    # estimated ground velocity, map ENU [m/s]


@dataclass(frozen=True)
class CollectedEvent:
    t_s: float
    xy: tuple[float, float]


@dataclass(frozen=True)
class SegmentDone:
    index: int
    track_id: int | None     # None for the final segment
    reason: str              # collected / track_collected / track_lost / intercept_reached / homing_timeout / arrived


@dataclass(frozen=True)
class SegmentStatus:
    active: bool                       # a plan is being followed
    finished: bool                     # final target reached: hold
    index: int                         # current segment (== number of segments when finished)
    is_final: bool
    track_id: int | None
    key_xy: np.ndarray | None          # (2,) the segment target (key node)
    goal_xy: np.ndarray | None         # (2,) local goal for the critics
    homing: bool
    speed_cap_mps: float | None
    path_xy: np.ndarray | None         # (P, 2) the remaining segment polyline (None when homing)
    done: tuple[SegmentDone, ...] = ()  # segments completed in this update
    goal_velocity_mps: tuple[float, float] | None = None   # homing: the floater's drift [m/s]
    progress_m: float | None = None    # for the progress check: arc length along the segment, or
                                       # minus the distance to the floater while homing [m]
    held_back_s: float | None = None   # holding back: how long until the meeting's not-before time [s]
    hold_back_cap_mps: float | None = None  # holding back: the speed that gets the boat there then [m/s]


def _polyline_arclength(p: np.ndarray) -> np.ndarray:
    if len(p) < 2:
        return np.zeros(len(p))
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def project_on_polyline(p: np.ndarray, s_cum: np.ndarray, xy: np.ndarray, s_min: float = 0.0,
                        s_max: float = math.inf) -> float:
    """Arc length of the point of polyline p nearest to xy among the parts with s in [s_min, s_max]."""
    if len(p) < 2:
        return 0.0
    a = p[:-1]
    ab = p[1:] - a
    L = np.hypot(ab[:, 0], ab[:, 1])
    L2 = np.maximum(L * L, 1e-12)
    t = np.clip(((xy - a) * ab).sum(axis=1) / L2, 0.0, 1.0)
    s = s_cum[:-1] + t * L
    lo = np.clip(s_min, s_cum[:-1], s_cum[1:])
    hi = np.clip(s_max, s_cum[:-1], s_cum[1:])
    s = np.clip(s, lo, hi)
    q = a + ((s - s_cum[:-1]) / np.maximum(L, 1e-12))[:, None] * ab
    ok = (s_cum[1:] >= s_min) & (s_cum[:-1] <= s_max)
    d = np.where(ok, np.hypot(*(q - xy).T), np.inf)
    k = int(np.argmin(d))
    return float(s[k]) if math.isfinite(d[k]) else float(np.clip(s_min, 0.0, s_cum[-1]))


def point_at(p: np.ndarray, s_cum: np.ndarray, s: float) -> np.ndarray:
    return points_at(p, s_cum, np.array([s], dtype=float))[0]


def points_at(p: np.ndarray, s_cum: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The points (K, 2) of polyline p at arc lengths s (K,) (clamped to the polyline)."""
    s = np.minimum(np.maximum(np.asarray(s, dtype=float), 0.0), s_cum[-1])
    if len(p) < 2:
        return np.repeat(p[:1], len(s), axis=0)
    k = np.minimum(np.maximum(np.searchsorted(s_cum, s, side="right") - 1, 0), len(p) - 2)
    L = s_cum[k + 1] - s_cum[k]
    f = np.zeros(len(s))
    np.divide(s - s_cum[k], L, out=f, where=L > 1e-12)
    return p[k] + f[:, None] * (p[k + 1] - p[k])


def _same_plan(a: PlanInput, b: PlanInput) -> bool:
    return (a.plan_id == b.plan_id and a.key_node_indices == b.key_node_indices
            and a.target_track_ids == b.target_track_ids and a.not_before_s == b.not_before_s
            and np.array_equal(a.path_xy, b.path_xy))


class SegmentManager:
    """Follows a plan's key nodes one segment at a time."""

    def __init__(self, settings: SegmentSettings = SegmentSettings()) -> None:
        self.settings = settings
        self.plan: PlanInput | None = None
        self.index = 0
        self.finished = False
        self._reopened = False
        self._seg_start_t: float | None = None
        self._homing_since: float | None = None
        self._s_progress = 0.0
        self._seg_path: np.ndarray | None = None
        self._seg_s: np.ndarray | None = None
        self._line_free = None

    @property
    def n_segments(self) -> int:
        return 0 if self.plan is None else len(self.plan.key_node_indices)

    def set_plan(self, plan: PlanInput | None) -> bool:
        """Take a plan; a different plan (or the first plan) restarts the segments. -> reset?
        The same plan_id with another path or other key nodes is a different plan: a restarted
        planner numbers its plans from 1 again."""
        if plan is None:
            self.plan = None
            self.finished = False
            return True
        if self.plan is not None and _same_plan(plan, self.plan):
            return False
        self.plan = plan
        self.index = 0
        self.finished = False
        self._reopened = False
        self._enter_segment(None)
        return True

    def _enter_segment(self, t_s: float | None) -> None:
        self._seg_start_t = t_s
        self._homing_since = None
        self._s_progress = 0.0
        self._seg_path = None
        self._seg_s = None
        if self.plan is None or self.index >= self.n_segments:
            return
        keys = self.plan.key_node_indices
        a = 0 if self.index == 0 else keys[self.index - 1]
        b = keys[self.index]
        seg = self.plan.path_xy[a:b + 1]
        self._seg_path = seg
        self._seg_s = _polyline_arclength(seg)

    def _advance(self, t_s: float, done: list, reason: str) -> None:
        idx = self.index
        is_final = idx == self.n_segments - 1
        tid = None if is_final else self.plan.target_track_ids[idx]
        if not (is_final and self._reopened):      # re-arrivals while station keeping are not news
            done.append(SegmentDone(idx, tid, reason))
        self.index += 1
        if self.index >= self.n_segments:
            self.finished = True
        self._enter_segment(t_s)

    def update(self, boat_xy, t_s: float, tracks: Mapping[int, TrackInfo] | None = None,
               collected: Sequence[CollectedEvent] = (),
               line_free: Callable[[np.ndarray, np.ndarray], bool] | None = None) -> SegmentStatus:
        """Advance past completed segments and return what to track now. `tracks` is None when no
        track list has been received; `collected` are the bin events since the last update;
        `line_free(a, b)` says whether the boat can go straight from a to b (None: always)."""
        self._line_free = line_free
        st = self.settings
        xy = np.asarray(boat_xy, dtype=float).reshape(2)
        done: list[SegmentDone] = []
        if self.plan is None:
            return SegmentStatus(False, False, 0, False, None, None, None, False, None, None)
        if self._seg_start_t is None:
            self._seg_start_t = t_s
        events = [e for e in collected if e.t_s >= self._seg_start_t - 1e-9]
        while not self.finished:
            idx = self.index
            keys = self.plan.key_node_indices
            key_xy = self.plan.path_xy[keys[idx]]
            is_final = idx == self.n_segments - 1
            if is_final:
                if np.hypot(*(xy - key_xy)) <= st.arrive_radius_m:
                    self._advance(t_s, done, "arrived")
                    continue
                break
            tid = self.plan.target_track_ids[idx]
            track = None if tracks is None else tracks.get(tid)
            aim = np.asarray(track.xy, dtype=float) if track is not None and \
                track.status in (TRACK_TENTATIVE, TRACK_CONFIRMED) else key_xy
            hit = next((e for e in events
                        if min(np.hypot(*(np.asarray(e.xy) - aim)), np.hypot(*(np.asarray(e.xy) - key_xy)))
                        <= st.collect_match_radius_m), None)
            if hit is not None:
                events = [e for e in events if e is not hit and e.t_s > hit.t_s]
                self._advance(hit.t_s, done, "collected")
                continue
            if track is not None and track.status == TRACK_COLLECTED:
                self._advance(t_s, done, "track_collected")
                continue
            if tracks is not None and (track is None or track.status == TRACK_LOST):
                self._advance(t_s, done, "track_lost")
                continue
            if track is None and np.hypot(*(xy - key_xy)) <= st.intercept_reached_radius_m:
                self._advance(t_s, done, "intercept_reached")
                continue
            if self._homing_since is not None and t_s - self._homing_since > st.homing_timeout_s:
                self._advance(t_s, done, "homing_timeout")
                continue
            break
        if self.finished:
            last = self.plan.path_xy[self.plan.key_node_indices[-1]]
            keep = st.station_keep_radius_m
            if not done and keep > 0.0 and np.hypot(*(xy - last)) > max(keep, st.arrive_radius_m):
                # drifted off the final target while holding: approach it again, straight
                self.finished = False
                self._reopened = True
                self.index = self.n_segments - 1
                self._enter_segment(t_s)
                self._seg_path = np.vstack([xy[None, :], last[None, :]])
                self._seg_s = _polyline_arclength(self._seg_path)
                return self._status(xy, t_s, tracks, ())
            return SegmentStatus(True, True, self.index, True, None, last.copy(), last.copy(), False,
                                 0.0, None, tuple(done))
        return self._status(xy, t_s, tracks, tuple(done))

    def _visible_goal(self, seg: np.ndarray, s_cum: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """The point lookahead_m ahead of the boat's progress along the segment, pulled back until
        the boat sees it (line_free); the progress point itself when nothing ahead is in sight."""
        st = self.settings
        s0 = self._s_progress
        s_goal = min(s0 + st.lookahead_m, float(s_cum[-1]))
        goal = point_at(seg, s_cum, s_goal)
        free = self._line_free
        if free is None:
            return goal
        pulled = []                                    # s_goal, then lookahead_step_m back at a time
        s = s_goal
        while s > s0 + 1e-9:
            pulled.append(s)
            s -= st.lookahead_step_m
        if not pulled:
            return point_at(seg, s_cum, s0)
        goals = points_at(seg, s_cum, np.array(pulled))
        first_free = getattr(free, "first_free", None)     # many lines in one go (costmap.LineOfSight)
        if first_free is not None:
            k = first_free(xy, goals)
        else:
            k = next((i for i, g in enumerate(goals) if free(xy, g)), -1)
        return goals[k] if k >= 0 else point_at(seg, s_cum, s0)

    def _status(self, xy: np.ndarray, t_s: float, tracks, done) -> SegmentStatus:
        st = self.settings
        idx = self.index
        keys = self.plan.key_node_indices
        key_xy = self.plan.path_xy[keys[idx]].copy()
        is_final = idx == self.n_segments - 1
        tid = None if is_final else self.plan.target_track_ids[idx]
        track = None if (tracks is None or tid is None) else tracks.get(tid)
        seg, s_cum = self._seg_path, self._seg_s
        # progress along the segment, never backwards, searched a bounded way ahead
        s_new = project_on_polyline(seg, s_cum, xy, self._s_progress,
                                    self._s_progress + 2.0 * st.lookahead_m + 1.0)
        self._s_progress = max(self._s_progress, s_new)
        goal = self._visible_goal(seg, s_cum, xy)
        rest = seg[np.searchsorted(s_cum, self._s_progress, side="right"):]
        path = np.vstack([point_at(seg, s_cum, self._s_progress)[None, :], rest]) if len(rest) else seg[-1:]
        homing = False
        cap = None
        goal_vel = None
        if not is_final:
            aim = key_xy
            tracked = track is not None and track.status in (TRACK_TENTATIVE, TRACK_CONFIRMED)
            if tracked:
                aim = np.asarray(track.xy, dtype=float)
            if min(np.hypot(*(xy - aim)), np.hypot(*(xy - key_xy))) <= st.homing_radius_m:
                homing = True
                goal = aim.copy()
                path = None
                cap = st.homing_speed_mps
                if tracked:
                    goal_vel = (float(track.vel[0]), float(track.vel[1]))
                if self._homing_since is None:
                    self._homing_since = t_s
        elif st.final_decel_mps2 > 0.0:
            d = float(np.hypot(*(xy - key_xy)))
            cap = max(st.min_approach_speed_mps, math.sqrt(2.0 * st.final_decel_mps2 * d))
        progress = -float(np.hypot(*(xy - goal))) if homing else self._s_progress
        rest_m = float(np.hypot(*(xy - goal))) if homing else float(s_cum[-1]) - self._s_progress
        held = (None, None) if is_final else self._hold_back(idx, t_s, rest_m)
        return SegmentStatus(True, False, idx, is_final, tid, key_xy, np.asarray(goal, dtype=float),
                             homing, cap, path, done, goal_vel, progress, *held)

    def _hold_back(self, idx: int, t_s: float, rest_m: float) -> tuple[float | None, float | None]:
        """(time left until the meeting's not-before time, the speed that gets the boat there
        then, at least hold_back_min_speed_mps), or (None, None): no hold back (off, no such
        time, or it has passed)."""
        st = self.settings
        t_nb = self.plan.not_before(idx)
        if not st.hold_back or t_nb is None or t_nb <= t_s:
            return None, None
        left = t_nb - t_s
        return left, max(st.hold_back_min_speed_mps, max(rest_m, 0.0) / left)
