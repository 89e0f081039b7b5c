"""Cleaning order for moving targets (pure numpy; the query is drift_predictor.query.PredictionQuery).

The boat leaves ``boat_xy`` at ``t0_s`` at ``speed_mps``, collects targets one after the other at
their earliest intercepts, then goes to the final target. The order minimises the arrival time at
the final target among the orders that collect the most targets.

Leg times account for obstacles: the straight-line intercept is solved with the boat speed divided
by the visibility-graph detour ratio (shortest free distance / straight distance) between the
legs' sites (start, each target's nominal intercept from the start, final target). The chosen
order is then re-timed with ratios measured between the actual intercept points
(``RouteTimer.retime``).

Moving obstacles (``RouteTimer(traffic=...)``, traffic.Traffic): a meeting place an obstacle
takes at the meeting time (``Traffic.clear_at``) waits, like one inside a reef's clearance, for
the first moment the floater is clear and the boat can be there.

- <= ``exact_max_targets`` targets: exact dynamic programming over subsets on earliest arrival
  (Held-Karp with times; exact because arriving earlier never makes a later intercept later when
  the targets are slower than the boat).
- more: greedy earliest intercept and cheapest insertion of what it left out, then 2-opt, or-opt
  and swap-in moves with re-timing until no move helps (at most ``improve_passes`` passes).

A target is skipped, with a reason, when it has no intercept before its prediction limit, when its
intercept lies inside an obstacle or outside the area, when ``spare_time_s`` after the intercept it
is out of reach (about to leave the area or strand: an order that meets it that late leaves the boat
no slack, so orders that catch it earlier win), or when no order reaches it.

Why 15 s to spare: the order times straight legs at the cruise speed (0.6 m/s on the paper's
boat), but the boat averages about 0.4 m/s over ground between pick-ups (turns, homing, moving
obstacles), so a floater met late in the order was reached after it had left. On the lockstep
mission bench (field/improved, uniform_0p10, uniform_0p15 and accelerating, seeds 0-9) 5 s gave
19 of 30 successes, 15 s 25 of 30 and 25 s 21 of 28; growing the time to spare with the lead
(5 s + 0.3 s per second ahead) gave 23 of 30. Where no order can leave 15 s for every floater
(in the vortex one strands on reef_d at about 50 s), the planner orders them again with
``spare_time_min_s`` (5 s) rather than sprinting without any at once (plan_mission): sprinting
straight away served the nearest floater first and lost the vortex's seeds 0 and 1 in the
closed-loop harness. On the eight paper scenarios (seeds 0-10, 87 runs) the whole change is even with
the 5 s order: 70 successes against 69 on the same runs, no contact.

Hysteresis (``prefer_first``, exact orders only): re-planning while the boat is on its way, the
target it is heading for stays first unless another order collects more targets or reaches the
final target more than ``switch_gain_s`` earlier. Without it consecutive plans flip between
near-equal orders on small prediction changes, and the boat turns back and forth.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import permutations
from typing import Sequence

import numpy as np
from drift_predictor.query import Intercept

from .collision import CollisionWorld, check
from .tracks import TrackTable


@dataclass(frozen=True)
class OrderSettings:
    exact_max_targets: int = field(default=8, metadata={"description": "largest target count ordered exactly (DP over subsets)", "lo": 0, "hi": 12})
    improve_passes: int = field(default=4, metadata={"description": "2-opt / or-opt passes of the heuristic", "lo": 0, "hi": 100})
    switch_gain_s: float = field(default=5.0, metadata={
        "description": "re-planning, the current first target stays first unless another order finishes this "
                       "much earlier (or collects more) [s]", "lo": 0.0, "hi": 3600.0})
    keep_radius_m: float = field(default=1.0, metadata={
        "description": "re-planning, the target the boat is heading for keeps its meeting place when the "
                       "floater still passes within this of it and the meeting there is at most switch_gain_s "
                       "later than the earliest one (a floater drifting through a gap: the boat waits at the "
                       "gap's end instead of turning round the reef for the other end); 0 = off [m]",
        "lo": 0.0, "hi": 1000.0})
    spare_time_s: float = field(default=15.0, metadata={
        "description": "an intercept counts only when the floater is still collectable this long after it "
                       "(the boat arrives late: the timing is straight legs at the cruise speed, the boat "
                       "turns, slows for pick-ups and obstacles): one about to leave the area or strand on a "
                       "reef is caught earlier in the order, or skipped; 0 = off [s]", "lo": 0.0, "hi": 3600.0})
    spare_time_min_s: float = field(default=5.0, metadata={
        "description": "when no order meets every target with spare_time_s to spare, the planner orders them "
                       "again with this much (global_planner.planner.plan_mission) before it sprints [s]",
        "lo": 0.0, "hi": 3600.0})
    hold_back_min_s: float = field(default=1.0, metadata={
        "description": "a meeting that waits (a moving obstacle takes the place, the floater is still in a reef's "
                       "clearance) this much longer than the boat takes to get there at the cruise speed is sent "
                       "with its time as not_before (CleaningTarget): the controller holds back to arrive then "
                       "instead of waiting at the place [s]", "lo": 0.0, "hi": 3600.0})
    narrow_replan: bool = field(default=False, metadata={
        "description": "when a plan still skips a target, the targets are planned again with narrow_margin_m as "
                       "the safety margin from reefs and banks, and that plan is taken when it collects more "
                       "(global_planner.planner): a floater in a strip narrower than twice the full clearance is "
                       "reached through it. Off: even on the mission bench, and the boat can stall in the strip "
                       "(docs/CHANGELOG.md)"})
    narrow_margin_m: float = field(default=0.15, metadata={
        "description": "the safety margin of narrow_replan's plan (the controller keeps its own contact margin); "
                       "at or above the collision safety margin there is no such plan [m]", "lo": 0.0, "hi": 50.0})

    def __post_init__(self) -> None:
        check(0 <= self.exact_max_targets <= 12, "exact_max_targets", "must be in [0, 12] (2^n states)")
        check(self.improve_passes >= 0, "improve_passes", "must be >= 0")
        check(math.isfinite(self.switch_gain_s) and self.switch_gain_s >= 0.0, "switch_gain_s",
              f"must be finite and >= 0, got {self.switch_gain_s}")
        check(math.isfinite(self.keep_radius_m) and self.keep_radius_m >= 0.0, "keep_radius_m",
              f"must be finite and >= 0, got {self.keep_radius_m}")
        check(math.isfinite(self.spare_time_s) and self.spare_time_s >= 0.0, "spare_time_s",
              f"must be finite and >= 0, got {self.spare_time_s}")
        check(math.isfinite(self.spare_time_min_s) and self.spare_time_min_s >= 0.0, "spare_time_min_s",
              f"must be finite and >= 0, got {self.spare_time_min_s} (at or above spare_time_s it is not used)")
        check(math.isfinite(self.hold_back_min_s) and self.hold_back_min_s >= 0.0, "hold_back_min_s",
              f"must be finite and >= 0, got {self.hold_back_min_s}")
        check(math.isfinite(self.narrow_margin_m) and self.narrow_margin_m >= 0.0, "narrow_margin_m",
              f"must be finite and >= 0, got {self.narrow_margin_m}")


@dataclass(frozen=True)
class Visit:
    track_id: int
    t_s: float                 # intercept time [s]
    xy: np.ndarray             # (2,) intercept point, map ENU [m]
    cov: np.ndarray            # (2, 2) [m^2]

    @property
    def std_m(self) -> float:
        return float(math.sqrt(max(np.linalg.eigvalsh(0.5 * (self.cov + self.cov.T)).max(), 0.0)))


@dataclass(frozen=True)
class Skipped:
    track_id: int
    reason: str


@dataclass(frozen=True, eq=False)
class Meetings:
    """RouteTimer.legs: the meetings of one target from several departures."""
    t_s: np.ndarray                    # (M,) meeting times [s], NaN where there is none
    xy: np.ndarray                     # (M, 2) meeting points [m]


@dataclass(frozen=True)
class Route:
    """RouteTimer.route: a timed order."""
    final_time_s: float                # arrival at the final target [s] (inf when infeasible)
    intercepts: tuple                  # the intercepts up to the first infeasible leg


@dataclass(frozen=True)
class Retimed:
    """RouteTimer.retime: an order timed with detour ratios between the actual points."""
    final_time_s: float
    visits: tuple[Visit, ...]
    skipped: tuple[Skipped, ...]


@dataclass(frozen=True)
class ScoredOrder:
    """The best order of the exact search, with its size and final arrival time."""
    order: tuple[int, ...]             # target indices (into RouteTimer.ids)
    size: int
    final_time_s: float


@dataclass(frozen=True)
class OrderResult:
    visits: tuple[Visit, ...]          # in visiting order
    skipped: tuple[Skipped, ...]
    final_time_s: float                # arrival at the final target [s]
    method: str                        # "exact", "heuristic" or "none"


class RouteTimer:
    """Times routes through moving targets with obstacle-aware leg speeds."""

    def __init__(self, query, boat_xy, t0_s: float, speed_mps: float, final_xy, *,
                 world: CollisionWorld | None = None, vis=None, track_ids: Sequence[int] | None = None,
                 reach_tolerance_m: float = 0.0, wait_step_s: float = 0.5, max_wait_s: float = 120.0,
                 spare_time_s: float = 0.0, traffic=None, hull_radius_m: float = 0.0,
                 start_waits: dict[int, float] | None = None) -> None:
        if not (math.isfinite(speed_mps) and speed_mps > 0.0):
            raise ValueError(f"speed_mps: must be > 0, got {speed_mps}")
        self.query = query
        self.boat_xy = np.asarray(boat_xy, dtype=float).reshape(2)
        self.t0_s = float(t0_s)
        self.speed = float(speed_mps)
        self.final_xy = np.asarray(final_xy, dtype=float).reshape(2)
        self.world = world
        self.vis = vis
        self.reach_tolerance_m = float(reach_tolerance_m)
        self.wait_step_s = float(wait_step_s)
        self.max_wait_s = float(max_wait_s)
        self.spare_time_s = float(spare_time_s)
        self.traffic = traffic                 # traffic.Traffic: meetings wait until no obstacle is at them
        self.hull_radius_m = float(hull_radius_m)
        # the first leg to a track waits this long before it leaves (a moving obstacle fills its way) [s]
        self.start_waits = {int(k): float(v) for k, v in (start_waits or {}).items()}
        self.tracks = TrackTable(query)
        ids = list(query.track_ids()) if track_ids is None else [int(i) for i in track_ids]
        self.skipped: list[Skipped] = []
        self.ids: list[int] = []
        nominal = []
        for tid in ids:
            ic = query.earliest_intercept(tid, self.boat_xy, self.speed, self.t0_s)
            if ic is None:
                self.skipped.append(Skipped(tid, "no intercept before the end of its prediction "
                                                 "(it drifts away faster than the boat or the horizon is too short)"))
                continue
            nominal.append(np.asarray(ic.xy, dtype=float))
            self.ids.append(tid)
        # sites: 0 = start, 1..n = targets (nominal intercept from the start), n+1 = final target
        sites = np.vstack([self.boat_xy[None], *(p[None] for p in nominal), self.final_xy[None]])
        self.sites = sites
        self.ratio = self._ratios(sites)
        self.last_reason: dict[int, str] = {}
        self._legs: dict[tuple, tuple] = {}      # leg() memo: (site, k, t, x, y) -> (intercept, reason)
        self._intercepts: dict[tuple, object] = {}   # intercept() memo: (tid, t, x, y, ratio) -> intercept
        self._ratio_memo: dict[tuple, float] = {}    # detour_ratio() memo: (ax, ay, bx, by) -> ratio

    # ------------------------------------------------------------------ detour ratios
    def _ratios(self, pts: np.ndarray) -> np.ndarray:
        k = len(pts)
        eu = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
        if self.vis is None:
            return np.ones((k, k))
        d = self.vis.distances(pts)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(eu > 1e-9, d / eu, 1.0)
        r[~np.isfinite(d)] = np.inf
        # a site that is not free itself (an intercept in a reef): judge the leg by the straight line
        ok = self.world.points_free(pts) if self.world is not None else np.ones(k, dtype=bool)
        r[~ok, :] = np.where(np.isfinite(r[~ok, :]), r[~ok, :], 1.0)
        r[:, ~ok] = np.where(np.isfinite(r[:, ~ok]), r[:, ~ok], 1.0)
        return np.maximum(r, 1.0)

    def detour_ratio(self, a, b) -> float:
        """Shortest free distance / straight distance a -> b (>= 1; inf when not connected);
        memoised (the order's re-timing and the legs ask about the same points)."""
        key = (float(a[0]), float(a[1]), float(b[0]), float(b[1]))
        hit = self._ratio_memo.get(key)
        if hit is None:
            hit = self._ratio_memo[key] = self._detour_ratio(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        return hit

    def _detour_ratio(self, a: np.ndarray, b: np.ndarray) -> float:
        eu = float(np.hypot(*(b - a)))
        if self.vis is None or eu < 1e-9:
            return 1.0
        if self.world is not None:
            # a point inside the clearance is reached from its nearest free point (capture radius);
            # one that cannot be snapped is judged by the straight line (its leg is infeasible anyway)
            a2 = self.world.snap_to_free(a, self.reach_tolerance_m)
            b2 = self.world.snap_to_free(b, self.reach_tolerance_m)
            if a2 is None or b2 is None:
                return 1.0
            a, b = a2, b2
        d = self.vis.distance(a, b)
        return max(1.0, d / eu) if math.isfinite(d) else math.inf

    # ------------------------------------------------------------------ one leg
    def _feasible(self, tid: int, ic) -> bool:
        if ic is None:
            self.last_reason[tid] = "no intercept before the end of its prediction from this leg"
            return False
        if self.world is not None and not self.world.point_free(ic.xy):
            if self.world.snap_to_free(ic.xy, self.reach_tolerance_m) is None:
                self.last_reason[tid] = f"intercept {self.world.where_blocked(ic.xy)}"
                return False
        if self.world is not None and self.spare_time_s > 0.0:
            later, _ = self.query.position(tid, float(ic.t_s) + self.spare_time_s)
            if not self._usable(later):
                self.last_reason[tid] = (f"no time to spare: {self.spare_time_s:g} s after the intercept "
                                         f"the floater is out of reach ({self.world.where_blocked(later)})")
                return False
        return True

    def _reachable_free(self, tid: int, ic, from_xy, t_s: float, speed: float):
        """The earliest meeting at a usable point: the intercept itself when it is usable, else
        the first later moment the floater has drifted to a usable point the boat can be at by
        then (it waits or follows), see _wait_until_usable."""
        if ic is None or self.world is None or (self._usable(ic.xy) and self.clear(ic.xy, float(ic.t_s))):
            return ic
        t, xy = np.array([float(ic.t_s)]), np.asarray(ic.xy, dtype=float).reshape(1, 2).copy()
        if not self._wait_until_usable(tid, t, xy, np.asarray(from_xy, dtype=float).reshape(1, 2),
                                       np.array([float(t_s)]), np.array([float(speed)]))[0]:
            return ic                  # still blocked: _feasible reports it
        xy_t, cov = self.query.position(tid, float(t[0]))
        return type(ic)(tid, float(t[0]), np.asarray(xy_t, dtype=float), np.asarray(cov, dtype=float))

    def _wait_until_usable(self, tid: int, t: np.ndarray, xy: np.ndarray, from_xy: np.ndarray, t_s: np.ndarray,
                           speed: np.ndarray) -> np.ndarray:
        """For meetings (t (M,), xy (M, 2)) at points that are not usable, with the boat leaving
        from_xy at t_s at speed: the first later moment the floater is at a usable point the boat
        can be at by then, scanned in wait_step_s steps up to max_wait_s (and the prediction's
        limit), then narrowed to the exact moment (16 parts, 5 times: wait_step_s / 16**5; exact
        moments keep arrival times monotone, FIFO, so the DP stays exact with intercepts near reefs). t and xy are updated in place
        where one is found; (M,) found."""
        steps = np.floor((np.minimum(self.query.limit_s(tid), t + self.max_wait_s) - t) / self.wait_step_s)
        steps = np.where(np.isfinite(steps), np.maximum(steps, 0.0), 0.0).astype(int)
        first = self._first_step(tid, t, steps, from_xy, t_s, speed)
        found = first > 0
        rows = np.flatnonzero(found)
        if not len(rows):
            return found
        first = first[rows]
        lo = np.where(first > 1, t[rows] + self.wait_step_s * (first - 1), t[rows])
        hi = t[rows] + self.wait_step_s * first
        frac = np.arange(1, 16) / 16.0
        for _ in range(5):                                                       # wait_step_s / 16**5
            mid = lo[:, None] + (hi - lo)[:, None] * frac[None, :]                # (R, 15) inside the bracket
            ok = self._can_meet(tid, mid, from_xy[rows], t_s[rows], speed[rows])
            i = np.where(ok.any(axis=1), np.argmax(ok, axis=1), 15)              # the first that can meet
            r = np.arange(len(rows))
            hi = np.where(i < 15, mid[r, np.minimum(i, 14)], hi)
            lo = np.where(i > 0, mid[r, np.maximum(i - 1, 0)], lo)
        t[rows] = hi
        xy[rows] = self.tracks.positions(tid, hi)
        return found

    def _first_step(self, tid: int, t: np.ndarray, steps: np.ndarray, from_xy: np.ndarray, t_s: np.ndarray,
                    speed: np.ndarray) -> np.ndarray:
        """(M,) the first scan step k (1 <= k <= steps[i]) at which the meeting t[i] + k wait_step_s
        can be made (_can_meet), 0 where none: scanned in blocks of doubling length, each only for
        the meetings no block before has settled (most are settled by the first few steps)."""
        first = np.zeros(len(t), dtype=int)
        left = np.flatnonzero(steps > 0)
        k0, size = 1, 8
        while len(left):
            k = np.arange(k0, min(k0 + size, int(steps[left].max()) + 1))
            ts = t[left, None] + self.wait_step_s * k[None, :]                 # (L, K) this block of the scan
            good = (k[None, :] <= steps[left, None]) & self._can_meet(tid, ts, from_xy[left], t_s[left], speed[left])
            hit = good.any(axis=1)
            first[left[hit]] = k[np.argmax(good[hit], axis=1)]
            left = left[~hit & (steps[left] > k[-1])]
            k0, size = k0 + size, 2 * size
        return first

    def _can_meet(self, tid: int, ts: np.ndarray, from_xy: np.ndarray, t_s: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """(M, K): at ts[i, j] the floater is at a usable point the boat (from from_xy[i] at t_s[i]
        at speed[i]) can be at by then."""
        pts = self.tracks.positions(tid, ts.ravel()).reshape(*ts.shape, 2)
        usable = self.world.points_usable(pts.reshape(-1, 2), self.reach_tolerance_m).reshape(ts.shape) \
            & self.clear(pts, ts)
        dist = np.hypot(pts[..., 0] - from_xy[:, None, 0], pts[..., 1] - from_xy[:, None, 1])
        return usable & (dist <= speed[:, None] * (ts - t_s[:, None]) + 1e-9)

    def _usable(self, xy) -> bool:
        return self.world.point_usable(xy, self.reach_tolerance_m)

    def clear(self, pts, ts) -> np.ndarray:
        """Meetings at pts (..., 2) at times ts (...) that no moving obstacle takes (traffic.Traffic
        .clear_at; all of them without traffic)."""
        ts = np.asarray(ts, dtype=float)
        if self.traffic is None or not len(self.traffic):
            return np.ones(ts.shape, dtype=bool)
        return self.traffic.clear_at(np.asarray(pts, dtype=float).reshape(-1, 2), ts.ravel(),
                                     self.hull_radius_m).reshape(ts.shape)

    def intercept(self, tid: int, from_xy, t_s: float, ratio: float):
        """Earliest usable meeting with the boat at speed / ratio, or None (memoised)."""
        key = (tid, float(t_s), float(from_xy[0]), float(from_xy[1]), float(ratio))
        if key not in self._intercepts:
            speed = self.speed / ratio
            ic = self.query.earliest_intercept(tid, from_xy, speed, t_s)
            self._intercepts[key] = self._reachable_free(tid, ic, from_xy, t_s, speed)
        return self._intercepts[key]

    def start_wait(self, tid: int) -> float:
        """How long the first leg to track tid waits at the start (start_waits) [s]."""
        return self.start_waits.get(tid, 0.0)

    def leg(self, from_site: int, from_xy, t_s: float, k: int):
        """Intercept of target index k (into self.ids) from a site, or None (reason in last_reason);
        from the start (site 0) the leg leaves after its start_wait. Memoised: the same leg asked
        again (orders sharing a prefix) is answered from the memo."""
        tid = self.ids[k]
        if from_site == 0:
            t_s = t_s + self.start_wait(tid)
        key = (from_site, k, float(t_s), float(from_xy[0]), float(from_xy[1]))
        hit = self._legs.get(key)
        if hit is None:
            ic = self._leg(from_site, from_xy, t_s, k)
            hit = (ic, None if ic is not None else self.last_reason.get(tid))
            self._legs[key] = hit
        elif hit[1] is not None:
            self.last_reason[tid] = hit[1]
        return hit[0]

    def _leg(self, from_site: int, from_xy, t_s: float, k: int):
        tid = self.ids[k]
        r = self.ratio[from_site, k + 1]
        if not math.isfinite(r):
            self.last_reason[tid] = "not reachable around the obstacles"
            return None
        ic = self.intercept(tid, from_xy, t_s, r)
        return ic if self._feasible(tid, ic) else None

    def legs(self, ks: np.ndarray, from_sites: np.ndarray, from_xy: np.ndarray, t_s: np.ndarray) -> Meetings:
        """leg(from_sites[i], from_xy[i], t_s[i], ks[i]) for M legs at once ((M,) target indices,
        sites, times, (M, 2) points), the same rules with one vectorised intercept solve per
        target (TrackTable) and the checks of all of them together; NaN where leg() gives None (a
        reason in last_reason)."""
        ks, from_sites = np.asarray(ks), np.asarray(from_sites)
        m = len(ks)
        if self.start_waits:                                         # as leg(): from the start after the wait
            waits = np.array([self.start_wait(self.ids[int(k)]) for k in ks], dtype=float).reshape(m)
            t_s = np.asarray(t_s, dtype=float) + np.where(from_sites == 0, waits, 0.0)
        t, xy = np.full(m, np.nan), np.full((m, 2), np.nan)
        ratio = self.ratio[from_sites, ks + 1]
        speed = self.speed / ratio
        for k in np.unique(ks):
            tid = self.ids[int(k)]
            rows = (ks == k).nonzero()[0]
            reach = rows[np.isfinite(ratio[rows])]
            if len(reach) < len(rows):
                self.last_reason[tid] = "not reachable around the obstacles"
            t[reach] = self.tracks.earliest_intercepts(tid, from_xy[reach], speed[reach], t_s[reach])
            met = reach[np.isfinite(t[reach])]
            if len(met) < len(reach):
                self.last_reason[tid] = "no intercept before the end of its prediction from this leg"
            xy[met] = self.tracks.positions(tid, t[met])
        idx = np.isfinite(t).nonzero()[0]
        if self.world is not None and len(idx):
            tt, pp = t[idx], xy[idx]
            ok = self._batch_feasible(ks[idx], tt, pp, from_xy[idx], t_s[idx], speed[idx])
            t[idx], xy[idx] = np.where(ok, tt, np.nan), pp
        return Meetings(t, xy)

    def _batch_feasible(self, ks: np.ndarray, t: np.ndarray, xy: np.ndarray, from_xy: np.ndarray, t_s: np.ndarray,
                        speed: np.ndarray) -> np.ndarray:
        """_reachable_free and _feasible for the intercepts (t, xy) of legs() (targets ks):
        meetings at points that are not usable wait for the floater (t and xy updated in place);
        (M,) feasible."""
        world, reach = self.world, self.reach_tolerance_m
        wait = ~(world.points_usable(xy, reach) & self.clear(xy, t))
        for k in np.unique(ks[wait]):
            rows = (wait & (ks == k)).nonzero()[0]
            tw, xyw = t[rows], xy[rows]
            self._wait_until_usable(self.ids[int(k)], tw, xyw, from_xy[rows], t_s[rows], speed[rows])
            t[rows], xy[rows] = tw, xyw
        ok = world.snappable(xy, reach)
        for a in (~ok).nonzero()[0]:
            self.last_reason[self.ids[int(ks[a])]] = f"intercept {world.where_blocked(xy[a])}"
        if self.spare_time_s > 0.0:
            later = np.empty_like(xy)
            for k in np.unique(ks):
                rows = (ks == k).nonzero()[0]
                later[rows] = self.tracks.positions(self.ids[int(k)], t[rows] + self.spare_time_s)
            late = ok & ~world.points_usable(later, reach)
            for a in late.nonzero()[0]:
                self.last_reason[self.ids[int(ks[a])]] = (
                    f"no time to spare: {self.spare_time_s:g} s after the intercept the floater is out of reach "
                    f"({world.where_blocked(later[a])})")
            ok &= ~late
        return ok

    def final_time(self, from_site: int, from_xy, t_s: float) -> float:
        r = self.ratio[from_site, len(self.ids) + 1]
        return t_s + r * float(np.hypot(*(self.final_xy - np.asarray(from_xy)))) / self.speed

    def route(self, order: Sequence[int]) -> Route:
        """Final arrival time and intercepts for target indices in this order (inf if infeasible)."""
        site, xy, t = 0, self.boat_xy, self.t0_s
        out = []
        for k in order:
            ic = self.leg(site, xy, t, k)
            if ic is None:
                return Route(math.inf, tuple(out))
            out.append(ic)
            site, xy, t = k + 1, np.asarray(ic.xy, dtype=float), float(ic.t_s)
        return Route(self.final_time(site, xy, t), tuple(out))

    def detour_intercept(self, tid: int, from_xy, t_s: float):
        """Intercept with the detour ratio measured between from_xy and the intercept itself (two
        fixed-point passes), or None ('not reachable' when the point cannot be reached at all)."""
        r = 1.0
        ic = None
        for _ in range(2):
            ic = self.intercept(tid, from_xy, t_s, r)
            if ic is None:
                return None
            r = self.detour_ratio(from_xy, ic.xy)
            if not math.isfinite(r):
                self.last_reason[tid] = "not reachable around the obstacles"
                return None
        return self.intercept(tid, from_xy, t_s, r)

    def near_intercept(self, tid: int, from_xy, t_s: float, near_xy, radius_m: float):
        """The meeting nearest near_xy (the previous plan's intercept): the moment after the boat
        can be there (detour-aware, it waits) that the floater comes closest to near_xy, when
        that is within radius_m and the point usable; else None. Re-planning, the boat keeps its
        meeting place instead of switching to the other side of a reef for a second or two."""
        near_xy = np.asarray(near_xy, dtype=float).reshape(2)
        from_xy = np.asarray(from_xy, dtype=float).reshape(2)
        r = self.detour_ratio(from_xy, near_xy)
        limit = min(self.query.limit_s(tid), t_s + self.max_wait_s)
        if not (math.isfinite(r) and math.isfinite(limit)) or limit <= t_s:
            return None
        ts = t_s + self.wait_step_s * np.arange(0, int((limit - t_s) / self.wait_step_s) + 1)
        pts = self.tracks.positions(tid, ts)
        reach = np.hypot(pts[:, 0] - from_xy[0], pts[:, 1] - from_xy[1]) * r <= self.speed * (ts - t_s) + 1e-9
        gap = np.hypot(pts[:, 0] - near_xy[0], pts[:, 1] - near_xy[1])
        good = reach & (gap <= radius_m)
        if self.world is not None:
            good &= self.world.points_usable(pts, self.reach_tolerance_m) & self.clear(pts, ts)
        if not good.any():
            return None
        k = int(np.flatnonzero(good)[np.argmin(gap[good])])
        xy, cov = self.query.position(tid, float(ts[k]))
        ic = Intercept(tid, float(ts[k]), np.asarray(xy, dtype=float), np.asarray(cov, dtype=float))
        return ic if self._feasible(tid, ic) else None

    def retime(self, order: Sequence[int]) -> Retimed:
        """Time the order again with detour ratios measured between the actual points (two fixed-
        point passes per leg); targets that became infeasible are skipped with the reason."""
        xy, t = self.boat_xy, self.t0_s
        visits, skipped = [], []
        for k in order:
            tid = self.ids[k]
            ic = self.detour_intercept(tid, xy, t + (self.start_wait(tid) if not visits else 0.0))
            if not self._feasible(tid, ic):
                skipped.append(Skipped(tid, self.last_reason.get(tid, "infeasible")))
                continue
            visits.append(Visit(tid, float(ic.t_s), np.asarray(ic.xy, dtype=float), np.asarray(ic.cov, dtype=float)))
            xy, t = np.asarray(ic.xy, dtype=float), float(ic.t_s)
        r = self.detour_ratio(xy, self.final_xy)
        return Retimed(t + r * float(np.hypot(*(self.final_xy - xy))) / self.speed, tuple(visits), tuple(skipped))


def _exact(timer: RouteTimer, first: int | None = None) -> list[int]:
    """Held-Karp on earliest arrival: the largest collectable set, then the earliest finish
    (orders starting with target index ``first`` only, when given)."""
    return list(_exact_scored(timer, first).order)


def _exact_scored(timer: RouteTimer, first: int | None = None, finish_by_s: float = math.inf) -> ScoredOrder:
    """_exact with the best order's size and final arrival time. Layer by layer (the states
    with one target more), every next target's legs from all states of a layer in one go.
    finish_by_s (branch and bound): only orders that reach the final target by then are
    wanted; states that cannot are dropped (_hopeless). The best order is then the same as
    without the bound when it finishes by then; otherwise whatever is returned finishes later
    or collects fewer, as the unbounded one does."""
    n = len(timer.ids)
    if n == 0:
        return ScoredOrder((), 0, math.inf)
    full = 1 << n
    t_at = np.full((full, n), math.inf)
    xy_at = np.zeros((full, n, 2))
    prev = np.full((full, n), -1, dtype=int)
    for k in range(n) if first is None else [first]:
        ic = timer.leg(0, timer.boat_xy, timer.t0_s, k)
        if ic is not None:
            t_at[1 << k, k] = ic.t_s
            xy_at[1 << k, k] = ic.xy
    size = np.array([bin(m).count("1") for m in range(full)])
    for layer in range(1, n):
        masks = np.flatnonzero(size == layer)
        if math.isfinite(finish_by_s):
            _drop_hopeless(timer, masks, t_at, xy_at, finish_by_s)
        rows, sj = np.nonzero(np.isfinite(t_at[masks]))
        if len(rows):
            _extend_layer(timer, masks[rows], sj, t_at, xy_at, prev)
    return _best_final(timer, t_at, xy_at, prev)


def _drop_hopeless(timer: RouteTimer, masks: np.ndarray, t_at: np.ndarray, xy_at: np.ndarray,
                   finish_by_s: float) -> None:
    """The bound of _exact_scored: a state (mask, j) whose time plus the straight run to the
    final target at full speed is after finish_by_s reaches it later on any way on (every leg
    takes at least its straight distance at the speed, and the triangle inequality), and so do
    all states after it: dropped (t_at set to inf). Arrival times are the same for the states kept."""
    t = t_at[masks]                                                          # (S, n)
    run = np.hypot(xy_at[masks, :, 0] - timer.final_xy[0], xy_at[masks, :, 1] - timer.final_xy[1]) / timer.speed
    late = np.isfinite(t) & (t + run > finish_by_s + 1e-6)
    if late.any():
        t[late] = math.inf
        t_at[masks] = t


def _extend_layer(timer: RouteTimer, sm: np.ndarray, sj: np.ndarray, t_at: np.ndarray, xy_at: np.ndarray,
                  prev: np.ndarray) -> None:
    """Held-Karp step from the states (mask sm[i], last target sj[i]) of one layer: every target k
    outside a mask is met next from the mask's best last target (earliest meeting, ties to the
    lowest j); all of the layer's legs at once."""
    n = len(timer.ids)
    ks = np.arange(n)
    out = ((sm[:, None] >> ks[None, :]) & 1) == 0                     # (S, n): k is not in the mask yet
    st, k = out.nonzero()
    if not len(st):
        return
    mk, jk = sm[st], sj[st]
    met = timer.legs(k, jk + 1, xy_at[mk, jk], t_at[mk, jk])
    m2 = mk | (1 << k)
    done = set()
    for a in np.lexsort((jk, met.t_s)):           # earliest first, then the lowest j; NaN (no leg) last
        if not math.isfinite(met.t_s[a]):
            break
        key = (int(m2[a]), int(k[a]))
        if key in done:
            continue
        done.add(key)
        t_at[key], xy_at[key], prev[key] = met.t_s[a], met.xy[a], jk[a]


def _best_final(timer: RouteTimer, t_at: np.ndarray, xy_at: np.ndarray, prev: np.ndarray) -> ScoredOrder:
    """The state with the most targets, then the earliest arrival at the final target, and its order."""
    n = len(timer.ids)
    best = (-1, math.inf, 0, -1)       # (size, final time, mask, last)
    for mask in range(1, 1 << n):
        size = bin(mask).count("1")
        for j in range(n):
            if not math.isfinite(t_at[mask, j]):
                continue
            tf = timer.final_time(j + 1, xy_at[mask, j], t_at[mask, j])
            if size > best[0] or (size == best[0] and tf < best[1]):
                best = (size, tf, mask, j)
    if best[0] < 0:
        return ScoredOrder((), 0, math.inf)
    order = []
    mask, j = best[2], best[3]
    while j >= 0:
        order.append(int(j))
        pj = int(prev[mask, j])
        mask &= ~(1 << j)
        j = pj
    return ScoredOrder(tuple(order[::-1]), best[0], best[1])


def _heuristic(timer: RouteTimer, passes: int) -> list[int]:
    n = len(timer.ids)
    remaining = set(range(n))
    order: list[int] = []
    site, xy, t = 0, timer.boat_xy, timer.t0_s
    while remaining:
        best = None
        for k in sorted(remaining):
            ic = timer.leg(site, xy, t, k)
            if ic is not None and (best is None or ic.t_s < best[1].t_s):
                best = (k, ic)
        if best is None:
            break
        k, ic = best
        order.append(k)
        remaining.discard(k)
        site, xy, t = k + 1, np.asarray(ic.xy, dtype=float), float(ic.t_s)
    for k in sorted(remaining):                   # left out by the greedy pass: cheapest insertion
        best_c, best_o = math.inf, None
        for i in range(len(order) + 1):
            cand = order[:i] + [k] + order[i:]
            c = timer.route(cand).final_time_s
            if c < best_c:
                best_c, best_o = c, cand
        if best_o is not None:
            order = best_o
    cost = timer.route(order).final_time_s
    for _ in range(passes):
        improved = False
        m = len(order)
        for i in range(m - 1):                    # 2-opt: reverse order[i..j]
            for j in range(i + 1, m):
                cand = order[:i] + order[i:j + 1][::-1] + order[j + 1:]
                c = timer.route(cand).final_time_s
                if c < cost - 1e-9:
                    order, cost, improved = cand, c, True
        for i in range(m):                        # or-opt: move one target elsewhere
            for j in range(m):
                if i == j:
                    continue
                cand = order[:i] + order[i + 1:]
                cand.insert(j, order[i])
                c = timer.route(cand).final_time_s
                if c < cost - 1e-9:
                    order, cost, improved = cand, c, True
        for k in [x for x in range(n) if x not in order]:   # swap in a target the order left out
            for i in range(m):
                cand = order[:i] + [k] + order[i + 1:]
                c = timer.route(cand).final_time_s
                if c < cost - 1e-9:
                    order, cost, improved = cand, c, True
                    break
        if not improved:
            break
    return order


def order_targets(query, boat_xy, t0_s: float, speed_mps: float, final_xy, *,
                  world: CollisionWorld | None = None, vis=None, track_ids: Sequence[int] | None = None,
                  settings: OrderSettings = OrderSettings(), reach_tolerance_m: float = 0.0,
                  prefer_first: int | None = None) -> OrderResult:
    """Visiting order of the targets (see the module docstring). An intercept inside the
    clearance still counts when a free point lies within reach_tolerance_m of it (the capture
    radius: the boat collects the floater from there). prefer_first: the track the boat is
    heading for (hysteresis, see the module docstring)."""
    timer = RouteTimer(query, boat_xy, t0_s, speed_mps, final_xy, world=world, vis=vis, track_ids=track_ids,
                       reach_tolerance_m=reach_tolerance_m, spare_time_s=settings.spare_time_s)
    return order_with(timer, settings, prefer_first)


def order_with(timer: RouteTimer, settings: OrderSettings = OrderSettings(),
               prefer_first: int | None = None) -> OrderResult:
    """order_targets with a RouteTimer the caller keeps (its memo serves the legs planned next)."""
    n = len(timer.ids)
    if n == 0:
        return OrderResult((), tuple(timer.skipped), timer.retime([]).final_time_s, "none")
    if n <= settings.exact_max_targets:
        best = _exact_scored(timer)
        order, method = list(best.order), "exact"
        if prefer_first is not None and prefer_first in timer.ids and order and timer.ids[order[0]] != prefer_first:
            kept = _exact_scored(timer, timer.ids.index(prefer_first), best.final_time_s + settings.switch_gain_s)
            if kept.order and kept.size >= best.size and kept.final_time_s <= best.final_time_s + settings.switch_gain_s:
                order, method = list(kept.order), "exact, current target kept"
    else:
        order, method = _heuristic(timer, settings.improve_passes), "heuristic"
    skipped = list(timer.skipped)
    for k in range(n):
        if k not in order:
            tid = timer.ids[k]
            why = timer.last_reason.get(tid, "not reachable in any order")
            skipped.append(Skipped(tid, f"not collectable in any order: {why}"))
    rt = timer.retime(order)
    return OrderResult(rt.visits, tuple(skipped) + rt.skipped, rt.final_time_s, method)


def brute_force_order(timer: RouteTimer) -> ScoredOrder:
    """Reference for tests: the best order over all permutations of all subsets (most targets,
    then earliest finish), with the same timing as the DP."""
    n = len(timer.ids)
    best, best_key = [], (0, timer.route([]).final_time_s)
    for size in range(n, 0, -1):
        for perm in permutations(range(n), size):
            c = timer.route(list(perm)).final_time_s
            if math.isfinite(c) and (size > best_key[0] or (size == best_key[0] and c < best_key[1])):
                best, best_key = list(perm), (size, c)
        if best and len(best) == size:
            break
    return ScoredOrder(tuple(best), len(best), best_key[1])
