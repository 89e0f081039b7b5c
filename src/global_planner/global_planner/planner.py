"""Whole cleaning mission: start -> ordered intercepts (cleaning points / key nodes) -> final target.

``plan_mission(world, start_xy, t0_s, final_xy, query, rrt, speed_mps, ...) -> MissionPlan``

1. The start and the final target are checked first: inside an obstacle (or outside the area) is
   an explicit error. With ``motion`` (``BoatMotion``: heading, velocity, yaw rate, planning
   latency) the plan starts where the boat will be when the plan reaches it: the boat's arc over
   ``lead_time_s`` (shortened when it would come closer than the hull to a reef or the bank); the
   path begins with the boat's position at planning time. A start that is only inside the
   safety margin (the boat drifted close to a reef) may escape: with ``allow_start_escape`` the
   path begins with a straight move to the free space that stays ``hull_radius_m`` clear of every
   reef: the quickest one, counting the turn from the boat's heading when ``motion`` gives it
   (without: the shortest). A boat going north through a gap narrower than the clearance
   escapes north, not back south behind it.
2. ``ordering.order_targets`` orders the targets (obstacle-aware earliest intercepts). An
   intercept inside the clearance is moved to the nearest free point within
   ``reach_tolerance_m`` (``catch_reach_m``: the capture radius plus the part of the safety margin
   the controller gives up while homing), else the target is skipped with the reason. The target
   the boat is heading for (``prefer_first``, first in the order) keeps its previous meeting place
   ``prefer_first_xy`` when the floater still passes within ``order.keep_radius_m`` of it, no more
   than ``order.switch_gain_s`` later than the earliest meeting.
3. Every leg is planned with the chosen RRT* variant to the target's intercept, re-timed from the
   boat's actual arrival at the previous point (path length / speed; when it is early it waits for
   the floater, e.g. one that first has to drift clear of a reef). When the leg's real length
   puts the floater more than ``intercept_tolerance_m`` away from the point at the boat's arrival,
   the intercept is solved again with the leg's detour ratio and the leg planned once more. Cleaning points the leg
   passes (key nodes, Figure 4) count as collected there. A target whose leg finds no path is
   skipped with the RRT*'s reason; the mission goes on from the same point.
4. The final leg ends at the final target; when it fails the mission fails (with the reason).
The concatenated path is checked again with exact geometry. Never a path through a reef.
5. Sprint (``sprint_speed_mps``): a plan that skips a target is made once more with intercepts
   timed at the boat's top speed instead of the cruise speed and without the order's
   ``spare_time_s``, and taken when it collects more (the last resort for a floater about to leave).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Point

from .collision import CollisionWorld, polyline_length
from .ordering import OrderSettings, RouteTimer, Visit, order_targets
from .rrt import CleaningPoints, RrtResult, RrtSettings, plan_rrt

STATUS_PLANNED = 0
STATUS_SKIPPED = 1


@dataclass(frozen=True)
class PlannedTarget:
    track_id: int
    status: int                      # STATUS_PLANNED / STATUS_SKIPPED
    xy: np.ndarray                   # planned intercept (NaN when skipped without one) [m]
    eta_s: float                     # predicted time the boat gets there [s] (NaN when skipped)
    std_m: float                     # 1-sigma of the predicted position there (largest axis) [m]
    reason: str = ""
    intercept_t_s: float = math.nan  # time the prediction puts the floater at xy [s]


@dataclass(frozen=True)
class MissionPlan:
    success: bool
    path: np.ndarray                 # (N, 2) start ... final target
    key_node_indices: tuple[int, ...]  # path index of each planned target, then of the final target
    targets: tuple[PlannedTarget, ...]  # planned in visiting order, then skipped
    final_xy: np.ndarray
    eta_final_s: float
    iterations: int
    node_count: int
    planning_time_s: float
    failure_reason: str = ""
    start_escaped: bool = False
    legs: tuple[RrtResult, ...] = ()
    sprinted: bool = False           # intercepts timed at the sprint speed (plan_mission)
    lead_time_s: float = 0.0         # the planned path starts where the boat is this much later [s]

    @property
    def length_m(self) -> float:
        return polyline_length(self.path)

    @property
    def planned_count(self) -> int:
        return sum(1 for t in self.targets if t.status == STATUS_PLANNED)


@dataclass(frozen=True)
class BoatMotion:
    """How the boat moves when planning starts (map ENU)."""
    heading_rad: float                               # bow direction, ENU yaw [rad]
    velocity_mps: tuple[float, float] = (0.0, 0.0)   # over ground, map ENU [m/s]
    yaw_rate_radps: float = 0.0                      # counter-clockwise [rad/s]
    lead_time_s: float = 0.0                         # planning latency: the plan starts this much later [s]
    turn_rate_radps: float = 1.0                     # the boat's top yaw rate, to time an escape's turn [rad/s]

    def __post_init__(self) -> None:
        vals = (self.heading_rad, *self.velocity_mps, self.yaw_rate_radps, self.lead_time_s, self.turn_rate_radps)
        if len(self.velocity_mps) != 2 or not all(math.isfinite(v) for v in vals):
            raise ValueError(f"BoatMotion: needs finite heading, 2-D velocity, yaw rate and times, got {self}")
        if self.lead_time_s < 0.0:
            raise ValueError(f"BoatMotion.lead_time_s: must be >= 0, got {self.lead_time_s}")
        if self.turn_rate_radps <= 0.0:
            raise ValueError(f"BoatMotion.turn_rate_radps: must be > 0, got {self.turn_rate_radps}")

    def after(self, t_s: float) -> tuple[np.ndarray, float]:
        """(displacement (2,) [m], heading [rad]) after t_s on the constant-turn arc: the ground
        velocity turns with the yaw rate."""
        v = np.asarray(self.velocity_mps, dtype=float)
        a = self.yaw_rate_radps * t_s
        if abs(a) < 1e-6:
            return v * t_s, self.heading_rad
        w = self.yaw_rate_radps
        sa, ca = math.sin(a), math.cos(a)
        rot = np.array([[sa, -(1.0 - ca)], [1.0 - ca, sa]]) / w
        return rot @ v, self.heading_rad + a


def _hull_clear(world: CollisionWorld, line: LineString, inner) -> bool:
    hull = world.settings.hull_radius_m
    return inner.covers(line) and all(rf.distance(line) >= hull for rf in world.reefs)


def lead_start(world: CollisionWorld, xy, motion: BoatMotion) -> tuple[np.ndarray, float, float]:
    """(point, heading [rad], lead used [s]): where the boat will be after motion.lead_time_s,
    the time halved (up to three times, then 0) while the arc there comes closer than the hull
    to a reef or the bank."""
    xy = np.asarray(xy, dtype=float)
    inner = world.boundary.buffer(-world.settings.hull_radius_m)
    t = motion.lead_time_s
    for _ in range(4):
        if t <= 0.0:
            break
        pts = [xy] + [xy + motion.after(t * f)[0] for f in (0.25, 0.5, 0.75, 1.0)]
        if float(np.hypot(*(pts[-1] - xy))) < 1e-6:
            break                                    # not moving: nothing to lead
        if _hull_clear(world, LineString(pts), inner):
            return pts[-1], motion.after(t)[1], t
        t *= 0.5
    return xy, motion.heading_rad, 0.0


def escape_point(world: CollisionWorld, xy, max_distance_m: float | None = None, *,
                 heading_rad: float | None = None, speed_mps: float = 1.0,
                 turn_rate_radps: float = 1.0, onward=None, onward_slack_m: float = 0.5) -> np.ndarray | None:
    """Free point reachable in a straight line that keeps hull_radius_m from every reef, for a
    start inside the safety margin; None when there is none within max_distance_m. Without
    heading_rad the nearest one; with it the quickest: distance / speed_mps plus the turn from
    heading_rad to the move's direction at turn_rate_radps. With onward (a callable: (K, 2)
    escape points -> (K,) the distance still to go from each [m], inf where there is no way on)
    the escape that is quickest including the way on (onward / speed_mps) among those at most
    onward_slack_m longer than the shortest: a boat that has caught a floater in a gap facing
    south, its next target north, escapes north-west rather than through the gap and round a
    reef -- but not by a long diagonal inside the safety margin (the move is checked against the
    hull only), which the way on would favour. Each direction (48) offers its nearest free point;
    a farther one in the same direction adds only distance (and crosses whatever blocks the
    nearer one)."""
    xy = np.asarray(xy, dtype=float)
    max_d = max_distance_m if max_distance_m is not None else 2.0 * world.buffer_distance_m
    radii = np.linspace(max_d / 16.0, max_d, 16)
    ang = np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)
    rr, aa = np.meshgrid(radii, ang, indexing="ij")                          # (R, A)
    cand = xy + np.stack([rr * np.cos(aa), rr * np.sin(aa)], axis=-1)         # (R, A, 2)
    ok = world.points_free(cand.reshape(-1, 2)).reshape(rr.shape)
    has = ok.any(axis=0)
    first = np.argmax(ok, axis=0)                                            # nearest free ring per direction
    cols = np.flatnonzero(has)
    pts = cand[first[cols], cols]                                            # (K, 2)
    r = radii[first[cols]]
    if heading_rad is None:
        cost = r.copy()
    else:
        turn = np.abs(np.angle(np.exp(1j * (ang[cols] - heading_rad))))
        cost = r / speed_mps + turn / turn_rate_radps
    inner = world.boundary.buffer(-world.settings.hull_radius_m)
    clear = np.array([_hull_clear(world, LineString([xy, p]), inner) for p in pts], dtype=bool)
    if not clear.any():
        return None
    pts, cost, r = pts[clear], cost[clear], r[clear]
    if onward is not None:
        near = r <= r.min() + onward_slack_m + 1e-9
        pts, cost = pts[near], cost[near]
        more = np.asarray(onward(pts), dtype=float).reshape(len(pts))
        if np.isfinite(more).any():
            cost = np.where(np.isfinite(more), cost + more / speed_mps, np.inf)
    return pts[int(np.argmin(cost))].copy()


def onward_distance(vis, goals):
    """For escape_point: the shortest collision-free distance (visibility graph) from each escape
    point to the nearest of goals [m]; None without a graph or goals."""
    g = np.asarray(goals, dtype=float).reshape(-1, 2)
    if vis is None or len(g) == 0:
        return None

    def onward(points) -> np.ndarray:
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        d = vis.distances(np.vstack([p, g]))
        return d[:len(p), len(p):].min(axis=1)
    return onward


def catch_reach_m(capture_radius_m: float, safety_margin_m: float, catch_margin_m: float) -> float:
    """How far outside the planning free space (hull + safety_margin_m from every reef and bank)
    an intercept may lie and still be collected: the controller homes on a floater at a hull
    clearance down to catch_margin_m (its homing clearance), and the boat picks up what is
    within capture_radius_m of its centre. The reach_tolerance_m of plan_mission [m]."""
    for name, v in (("capture_radius_m", capture_radius_m), ("safety_margin_m", safety_margin_m),
                    ("catch_margin_m", catch_margin_m)):
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name}: must be finite and >= 0, got {v}")
    return float(capture_radius_m + max(0.0, safety_margin_m - catch_margin_m))


def heading_target(plan: MissionPlan | None, ids) -> PlannedTarget | None:
    """The target the boat is on its way to: the plan's first planned target that is still one of
    ids (collected and lost ones drop out); None without a successful plan."""
    if plan is None or not plan.success:
        return None
    return next((tg for tg in plan.targets if tg.status == STATUS_PLANNED and tg.track_id in ids), None)


def _escape_goals(world: CollisionWorld, query, track_ids, t_s: float, final_xy, reach_tolerance_m: float) -> list:
    """Where a plan may go first after an escape: the targets where they are now (moved into free
    water within reach_tolerance_m; dropped when that is not possible); the final target when
    there are none (it comes last)."""
    if query is None:
        ids = []
    else:
        ids = list(query.track_ids()) if track_ids is None else list(track_ids)
    goals = []
    for tid in ids:
        g = world.snap_to_free(query.position(tid, t_s)[0], reach_tolerance_m)
        if g is not None:
            goals.append(np.asarray(g, dtype=float))
    if not goals and not world.where_blocked(final_xy):
        goals.append(np.asarray(final_xy, dtype=float))
    return goals


def _fail(reason: str, t_start: float, final_xy, targets=()) -> MissionPlan:
    return MissionPlan(False, np.zeros((0, 2)), (), tuple(targets), np.asarray(final_xy, dtype=float),
                       math.nan, 0, 0, time.perf_counter() - t_start, reason)


def prediction_fault(query, track_ids, t0_s: float) -> str | None:
    """Why the predictions cannot be planned on (a NaN or Inf in a track's predicted path or
    covariance, or at t0_s; None: they can). Every requested track is checked, so a bad one
    refuses the plan rather than being skipped as unreachable."""
    if query is None:
        return None
    ids = list(query.track_ids()) if track_ids is None else list(track_ids)
    for tid in ids:
        pred = query.prediction(tid) if hasattr(query, "prediction") else None
        arrays = [] if pred is None else [pred.t_s, pred.xy, pred.cov]
        xy, cov = query.position(tid, t0_s)
        arrays += [xy, cov]
        if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
            return f"track {tid}: non-finite prediction"
    return None


def _velocity(query, tid: int, t_s: float) -> np.ndarray:
    a, _ = query.position(tid, t_s)
    b, _ = query.position(tid, t_s + 1.0)
    return np.asarray(b, dtype=float) - np.asarray(a, dtype=float)


def _plan_leg(world: CollisionWorld, a, b, rrt: RrtSettings, cleaning=None, vis=None) -> RrtResult:
    """One leg by RRT*; should the RRT find nothing within its budget (a goal in a sliver of free
    water the samples hardly hit), the visibility graph's shortest path, when it passes the exact
    collision check, stands in for it (reported with failure_reason "rrt failed: ...")."""
    leg = plan_rrt(world, a, b, rrt, cleaning)
    if leg.success or vis is None:
        return leg
    length, path = vis.shortest_path(a, b)
    if not math.isfinite(length) or len(path) < 2 or not world.path_is_free(path)[0]:
        return leg
    return dataclasses.replace(leg, success=True, path=path, length_m=float(length),
                               failure_reason=f"rrt failed ({leg.failure_reason}): visibility-graph path",
                               key_points=(), key_node_indices=(), key_times_s=(), first_length_m=float(length))


def plan_mission(world: CollisionWorld, start_xy, t0_s: float, final_xy, query, rrt: RrtSettings,
                 speed_mps: float, *, vis=None, track_ids=None, order: OrderSettings = OrderSettings(),
                 allow_start_escape: bool = False, intercept_tolerance_m: float = 0.2,
                 reach_tolerance_m: float = 0.0, prefer_first: int | None = None,
                 sprint_speed_mps: float | None = None, motion: BoatMotion | None = None,
                 prefer_first_xy=None) -> MissionPlan:
    """See the module docstring. sprint_speed_mps (> speed_mps, the boat's top speed): when the
    plan at speed_mps skips a target, the mission is planned once more with intercepts timed at
    the sprint speed, and that plan is taken when it collects more targets (``sprinted``). The
    cruise speed keeps a margin on the timing; a floater about to drift out of the area (or
    onto a bank) may be catchable only at full speed."""
    kwargs = dict(vis=vis, track_ids=track_ids, order=order, allow_start_escape=allow_start_escape,
                  intercept_tolerance_m=intercept_tolerance_m, reach_tolerance_m=reach_tolerance_m,
                  prefer_first=prefer_first, motion=motion, prefer_first_xy=prefer_first_xy)
    plan = _plan_mission(world, start_xy, t0_s, final_xy, query, rrt, speed_mps, **kwargs)
    if (sprint_speed_mps is None or not math.isfinite(sprint_speed_mps) or sprint_speed_mps <= speed_mps
            or not plan.success or plan.planned_count == len(plan.targets)):
        return plan
    # the last resort: full speed, and no time to spare asked for
    kwargs["order"] = dataclasses.replace(order, spare_time_s=0.0)
    fast = _plan_mission(world, start_xy, t0_s, final_xy, query, rrt, sprint_speed_mps, **kwargs)
    spent = plan.planning_time_s + fast.planning_time_s
    if fast.success and fast.planned_count > plan.planned_count:
        return dataclasses.replace(fast, planning_time_s=spent, sprinted=True)
    return dataclasses.replace(plan, planning_time_s=spent)


def _plan_mission(world: CollisionWorld, start_xy, t0_s: float, final_xy, query, rrt: RrtSettings,
                  speed_mps: float, *, vis, track_ids, order: OrderSettings, allow_start_escape: bool,
                  intercept_tolerance_m: float, reach_tolerance_m: float, prefer_first: int | None,
                  motion: BoatMotion | None, prefer_first_xy) -> MissionPlan:
    t_start = time.perf_counter()
    start = np.asarray(start_xy, dtype=float).reshape(2)
    final = np.asarray(final_xy, dtype=float).reshape(2)
    for name, value in (("start", start), ("final target", final), ("time", t0_s)):
        if not np.all(np.isfinite(value)):
            return _fail(f"non-finite {name} {value}: not planning", t_start, final)
    if not (math.isfinite(speed_mps) and speed_mps > 0.0):
        return _fail(f"boat speed must be > 0, got {speed_mps}", t_start, final)
    if prefer_first_xy is not None and not np.all(np.isfinite(np.asarray(prefer_first_xy, dtype=float))):
        return _fail("non-finite prefer_first_xy: not planning", t_start, final)
    why = prediction_fault(query, track_ids, t0_s)
    if why is not None:
        return _fail(f"{why}: not planning", t_start, final)
    prefix: list[np.ndarray] = []          # moves before the planned path: lead, escape
    escaped = False
    t_lead = 0.0
    heading = None
    if motion is not None:
        lead_xy, heading, t_lead = lead_start(world, start, motion)
        if t_lead > 0.0 and world.where_blocked(lead_xy) and not world.where_blocked(start):
            lead_xy, heading, t_lead = start, motion.heading_rad, 0.0   # no escape where none is needed
        if t_lead > 0.0:
            prefix, start = [start], lead_xy
    why = world.where_blocked(start)
    if why:
        inside = any(r.covers(Point(start)) for r in world.reefs) or not world.boundary.contains(Point(start))
        esc = None
        if allow_start_escape and not inside:
            esc = escape_point(world, start, heading_rad=heading, speed_mps=speed_mps,
                               turn_rate_radps=motion.turn_rate_radps if motion is not None else 1.0,
                               onward=onward_distance(vis, _escape_goals(world, query, track_ids, t0_s, final,
                                                                         reach_tolerance_m)))
        if esc is None and t_lead > 0.0:
            # no way out from where the boat will be: plan from where it is
            return _plan_mission(world, start_xy, t0_s, final_xy, query, rrt, speed_mps, vis=vis,
                                 track_ids=track_ids, order=order, allow_start_escape=allow_start_escape,
                                 intercept_tolerance_m=intercept_tolerance_m, reach_tolerance_m=reach_tolerance_m,
                                 prefer_first=prefer_first, motion=dataclasses.replace(motion, lead_time_s=0.0),
                                 prefer_first_xy=prefer_first_xy)
        if esc is None:
            return _fail(f"start {why}", t_start, final)
        prefix.append(start)
        start = esc
        escaped = True
    why = world.where_blocked(final)
    if why:
        return _fail(f"final target {why}", t_start, final)

    t0 = float(t0_s)
    t_escape = t_lead + (float(np.hypot(*(start - prefix[-1]))) / speed_mps if escaped else 0.0)
    ids = list(query.track_ids()) if (query is not None and track_ids is None) else list(track_ids or [])
    targets_done: list[PlannedTarget] = []
    skipped: list[PlannedTarget] = []
    visit_order: list[int] = []
    if query is not None and ids:
        res = order_targets(query, start, t0 + t_escape, speed_mps, final, world=world, vis=vis,
                            track_ids=ids, settings=order, reach_tolerance_m=reach_tolerance_m,
                            prefer_first=prefer_first)
        visit_order = [v.track_id for v in res.visits]
        for s in res.skipped:
            skipped.append(PlannedTarget(s.track_id, STATUS_SKIPPED, np.full(2, np.nan), math.nan, math.nan, s.reason))
        timer = RouteTimer(query, start, t0, speed_mps, final, world=world, vis=vis, track_ids=[],
                           reach_tolerance_m=reach_tolerance_m, spare_time_s=order.spare_time_s)

    pieces: list[np.ndarray] = [np.asarray(prefix).reshape(-1, 2)] if prefix else []
    key_pos: list[int] = []           # index into the concatenated path
    legs: list[RrtResult] = []
    cur, t = start, t0 + t_escape
    n_path = len(prefix)

    def append_leg(path: np.ndarray) -> int:
        """Append a leg's path (dropping its first point when it repeats the last one); returns
        the concatenated index of the leg's last point. The leg's point i lands at base + i with
        base = the returned index - (len(path) - 1)."""
        nonlocal n_path
        repeat = n_path > 0 and np.array_equal(pieces[-1][-1], path[0])
        p = path[1:] if repeat else path
        pieces.append(p)
        n_path += len(p)
        return n_path - 1

    remaining = list(visit_order)
    leg_index = 0
    while remaining:
        tid = remaining.pop(0)
        ic = timer.detour_intercept(tid, cur, t)   # detour-aware, from where the boat really is
        if tid == visit_order[0] == prefer_first and prefer_first_xy is not None and order.keep_radius_m > 0.0:
            kept = timer.near_intercept(tid, cur, t, prefer_first_xy, order.keep_radius_m)
            if kept is not None and (ic is None or kept.t_s <= ic.t_s + order.switch_gain_s):
                ic = kept                          # the boat keeps its meeting place (hysteresis)
        if ic is None:
            skipped.append(PlannedTarget(tid, STATUS_SKIPPED, np.full(2, np.nan), math.nan, math.nan,
                                         "no intercept from the boat's arrival at the previous point"))
            continue
        goal = world.snap_to_free(ic.xy, reach_tolerance_m)
        if goal is None:
            skipped.append(PlannedTarget(tid, STATUS_SKIPPED, np.asarray(ic.xy, dtype=float), float(ic.t_s),
                                         Visit(tid, ic.t_s, ic.xy, ic.cov).std_m, f"intercept {world.where_blocked(ic.xy)}"))
            continue
        if vis is not None and not math.isfinite(vis.shortest_path(cur, goal)[0]):
            # no collision-free connection at all (e.g. a pocket narrower than the clearance):
            # the RRT would spend its whole iteration budget finding nothing
            skipped.append(PlannedTarget(tid, STATUS_SKIPPED, np.asarray(goal, dtype=float), float(ic.t_s),
                                         Visit(tid, ic.t_s, ic.xy, ic.cov).std_m,
                                         "intercept not connected to the boat's position (visibility graph)"))
            continue
        cleaning = None
        if rrt.use_key_nodes and remaining:
            cleaning = CleaningPoints(np.array([query.position(j, t)[0] for j in remaining], dtype=float),
                                      np.array([_velocity(query, j, t) for j in remaining], dtype=float),
                                      t, speed_mps)
        leg = _plan_leg(world, cur, goal, dataclasses.replace(rrt, seed=(rrt.seed + 7919 * leg_index) % (2**31)), cleaning, vis)
        leg_index += 1
        legs.append(leg)
        if leg.success:
            # re-time with the leg's real length: the floater must be at the point when the boat is
            # (arriving early is fine: the boat waits for it)
            t_arr = max(t + leg.length_m / speed_mps, float(ic.t_s))
            if float(np.hypot(*(query.position(tid, t_arr)[0] - goal))) > intercept_tolerance_m:
                straight = float(np.hypot(*(np.asarray(ic.xy) - cur)))
                r2 = leg.length_m / straight if straight > 1e-9 else 1.0
                ic2 = timer.intercept(tid, cur, t, max(r2, 1.0))
                goal2 = world.snap_to_free(ic2.xy, reach_tolerance_m) if ic2 is not None else None
                if goal2 is not None and vis is not None and not math.isfinite(vis.shortest_path(cur, goal2)[0]):
                    goal2 = None
                if goal2 is not None:
                    leg2 = _plan_leg(world, cur, goal2, dataclasses.replace(rrt, seed=(rrt.seed + 7919 * leg_index) % (2**31)), cleaning, vis)
                    leg_index += 1
                    legs.append(leg2)
                    if leg2.success:
                        leg, ic, goal = leg2, ic2, goal2
        if not leg.success:
            skipped.append(PlannedTarget(tid, STATUS_SKIPPED, np.asarray(ic.xy, dtype=float), float(ic.t_s),
                                         Visit(tid, ic.t_s, ic.xy, ic.cov).std_m, f"no path: {leg.failure_reason}"))
            continue
        last = append_leg(leg.path)
        base = last - (len(leg.path) - 1)
        # cleaning points the leg went through (Figure 4): collected on the way
        for ci, pi, tk in zip(leg.key_points, leg.key_node_indices, leg.key_times_s):
            jid = remaining[ci]
            xy, cov = query.position(jid, tk)
            targets_done.append(PlannedTarget(jid, STATUS_PLANNED, leg.path[pi].copy(), tk,
                                              Visit(jid, tk, xy, cov).std_m, "", tk))
            key_pos.append(base + pi)
        for ci in sorted(leg.key_points, reverse=True):
            remaining.pop(ci)
        t_arr = max(t + leg.length_m / speed_mps, float(ic.t_s))     # waits when early
        xy_tgt, cov_tgt = query.position(tid, t_arr)
        targets_done.append(PlannedTarget(tid, STATUS_PLANNED, np.asarray(goal, dtype=float), t_arr,
                                          Visit(tid, t_arr, xy_tgt, cov_tgt).std_m, "", float(ic.t_s)))
        key_pos.append(last)
        cur, t = np.asarray(goal, dtype=float), t_arr

    if vis is not None and not math.isfinite(vis.shortest_path(cur, final)[0]):
        return _fail("no path to the final target: not connected to the boat's position (visibility graph)",
                     t_start, final, [*targets_done, *skipped])
    leg = _plan_leg(world, cur, final, dataclasses.replace(rrt, seed=(rrt.seed + 7919 * leg_index) % (2**31)), None, vis)
    legs.append(leg)
    iters = sum(lg.iterations for lg in legs)
    nodes = sum(lg.node_count for lg in legs)
    if not leg.success:
        plan = _fail(f"no path to the final target: {leg.failure_reason}", t_start, final, [*targets_done, *skipped])
        return dataclasses.replace(plan, iterations=iters, node_count=nodes, legs=tuple(legs))
    last = append_leg(leg.path)
    path = np.vstack(pieces)
    check_from = len(prefix)                   # the lead and escape moves are checked against the hull instead
    ok, why = world.path_is_free(path[check_from:])
    if not ok:
        return _fail(f"internal: mission path failed the exact collision check ({why})", t_start, final)
    order_idx = np.argsort([pi for pi in key_pos], kind="stable")
    targets_sorted = [targets_done[i] for i in order_idx]
    keys_sorted = [key_pos[i] for i in order_idx]
    return MissionPlan(True, path, (*keys_sorted, last), (*targets_sorted, *skipped), final,
                       float(t + leg.length_m / speed_mps), iters, nodes, time.perf_counter() - t_start,
                       "", escaped, tuple(legs), lead_time_s=t_lead)
