"""Whole cleaning mission: start -> ordered intercepts (cleaning points / key nodes) -> final target.

``plan_mission(PlanRequest(world, start_xy, t0_s, final_xy, query, rrt, speed_mps, ...)) -> MissionPlan``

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
2. ``ordering.order_with`` orders the targets (obstacle-aware earliest intercepts). An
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
   passes (key nodes, Figure 4) count as collected there -- unless a moving obstacle takes one
   when the boat passes it (``traffic``): then the leg is planned again without cleaning points
   and that target keeps a meeting of its own. A target whose leg finds no path is
   skipped with the RRT*'s reason; the mission goes on from the same point. Leg k of a plan uses
   the RRT seed ``leg_seed(rrt.seed, k)`` and samples in the corridor round the visibility
   graph's path (``plan_leg``). The legs of a plan share ``rrt.plan_iterations`` RRT iterations and
   only its first ``rrt.plan_rrt_legs`` legs are the RRT's; the legs after them follow the
   visibility graph's path (the boat gets there only after the plan has been made again: a
   collected target makes a new plan).
   With ``traffic`` (the moving obstacles, global_planner.traffic) each leg, timed at the speed
   from the boat's arrival at the previous point, is checked against the obstacles' predicted
   tracks; one that would meet an obstacle is planned again round that stretch of its track
   (``_Mission.clear_of_traffic``), and kept when no way round meets none within
   ``traffic.max_detour_s``; for a first leg kept that way the plan reports the boat's wait for
   the obstacle, and with ``traffic.wait_replans`` it is planned again with that wait charged to
   its target (plan_mission, traffic module). A meeting that waits more
   than ``order.hold_back_min_s`` is sent with its time as ``not_before`` (the controller holds
   back to arrive then rather than wait at the place), and its leg is checked at the speed that
   arrives then.
4. The final leg ends at the final target; when it fails the mission fails (with the reason).
   The concatenated path is checked again with exact geometry. Never a path through a reef.
5. Time to spare, then sprint: a plan that skips a target is ordered again with the order's
   ``spare_time_min_s`` instead of its ``spare_time_s``, and when that still skips one, with
   intercepts timed at the boat's top speed (``sprint_speed_mps``) instead of the cruise speed
   and no time to spare; the one that collects the most is taken, the most careful of those that
   collect as many (the sprint is the last resort for a floater about to leave). Legs are
   planned only where they can change that choice (see plan_mission).
6. A narrower margin (``order.narrow_replan``, off by default: even on the mission bench, see the
   change log): when that plan still skips a target, the same request is planned again with
   ``order.narrow_margin_m`` as the safety margin from reefs and banks (``PlanRequest.narrowed``;
   the catch reach shrinks by the margin given up), and that plan is taken when it collects more
   (``narrowed``). A floater in a strip narrower than twice the full clearance (between a reef and
   the bank) is then reached through the strip; the controller keeps its own contact margin.

The same request gives the same plan (the RRT is seeded, no decision depends on the clock);
``planning_time_s`` only reports the wall time.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import time
from dataclasses import dataclass

import numpy as np
from shapely.geometry import LineString, Point

from .collision import CollisionWorld, polyline_length
from .ordering import OrderResult, OrderSettings, RouteTimer, Visit, order_with
from .rrt import CleaningPoints, RrtResult, RrtSettings, leg_from_path, plan_rrt
from .traffic import Traffic, conflict_region
from .visibility import VisibilityGraph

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
    not_before_s: float = math.nan   # the meeting waits: the boat should not be at xy before this [s] (NaN: any time)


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
    narrowed: bool = False           # planned with order.narrow_margin_m (the full margin skipped more)
    lead_time_s: float = 0.0         # the planned path starts where the boat is this much later [s]
    traffic_repairs: int = 0         # legs made again round moving obstacles they would meet (traffic module)
    traffic_conflicts: int = 0       # legs that still meet one (no way round within traffic.max_detour_s)
    # (track id, wait [s]): the first leg meets a moving obstacle with no way round and, leaving
    # that much later, would meet none (not charged in this plan: plan_mission plans again with it)
    first_leg_wait: tuple[int, float] | None = None
    start_waits: tuple[tuple[int, float], ...] = ()  # the request's waits, charged in this plan

    @property
    def length_m(self) -> float:
        return polyline_length(self.path)

    @property
    def planned_count(self) -> int:
        return sum(1 for t in self.targets if t.status == STATUS_PLANNED)


@dataclass(frozen=True)
class ArcPose:
    """BoatMotion.after: where the boat is on its arc, relative to now."""
    displacement_m: np.ndarray       # (2,) map ENU [m]
    heading_rad: float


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

    def after(self, t_s: float) -> ArcPose:
        """The pose after t_s on the constant-turn arc: the ground velocity turns with the yaw rate."""
        v = np.asarray(self.velocity_mps, dtype=float)
        a = self.yaw_rate_radps * t_s
        if abs(a) < 1e-6:
            return ArcPose(v * t_s, self.heading_rad)
        w = self.yaw_rate_radps
        sa, ca = math.sin(a), math.cos(a)
        rot = np.array([[sa, -(1.0 - ca)], [1.0 - ca, sa]]) / w
        return ArcPose(rot @ v, self.heading_rad + a)


def _finite_xy(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape != (2,) or not np.all(np.isfinite(a)):
        raise ValueError(f"PlanRequest.{name}: needs a finite (x, y), got {v!r}")
    return a


@dataclass(frozen=True, eq=False)
class PlanRequest:
    """Everything one mission plan needs (plan_mission). Checked when built: a non-finite point,
    time or tolerance, a speed <= 0 raise ValueError naming the field."""
    world: CollisionWorld
    start_xy: np.ndarray                 # the boat at planning time, map ENU [m]
    t0_s: float                          # planning time [s]
    final_xy: np.ndarray                 # the segment's final target [m]
    query: object | None                 # drift_predictor PredictionQuery of the targets (None: no targets)
    rrt: RrtSettings
    speed_mps: float                     # intercepts and legs are timed at this speed [m/s]
    vis: object | None = None            # VisibilityGraph of the world: distances, connectivity, fallback legs
    track_ids: tuple[int, ...] | None = None   # the targets (None: every track of the query)
    order: OrderSettings = OrderSettings()
    allow_start_escape: bool = False
    intercept_tolerance_m: float = 0.2   # re-plan a leg when the floater is farther than this from its end [m]
    reach_tolerance_m: float = 0.0       # an intercept this close to free water counts (catch_reach_m) [m]
    prefer_first: int | None = None      # the track the boat is heading for (hysteresis)
    sprint_speed_mps: float | None = None    # top speed for the sprint plan (None or <= speed_mps: none)
    motion: BoatMotion | None = None
    prefer_first_xy: np.ndarray | None = None  # its previous meeting place [m]
    traffic: Traffic | None = None       # moving obstacles: legs are planned clear of them (traffic module)
    # (track id, wait [s]): the first leg to that track leaves this much later, when a moving
    # obstacle fills its way (plan_mission adds them; ordering.RouteTimer.start_waits)
    start_waits: tuple[tuple[int, float], ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "start_xy", _finite_xy("start_xy", self.start_xy))
        object.__setattr__(self, "final_xy", _finite_xy("final_xy", self.final_xy))
        if self.prefer_first_xy is not None:
            object.__setattr__(self, "prefer_first_xy", _finite_xy("prefer_first_xy", self.prefer_first_xy))
        if self.track_ids is not None:
            object.__setattr__(self, "track_ids", tuple(int(i) for i in self.track_ids))
        if self.prefer_first is not None:
            object.__setattr__(self, "prefer_first", int(self.prefer_first))
        waits = tuple((int(k), float(w)) for k, w in self.start_waits)
        if not all(math.isfinite(w) and w >= 0.0 for _, w in waits):
            raise ValueError(f"PlanRequest.start_waits: needs (track id, finite wait >= 0) pairs, got {self.start_waits!r}")
        object.__setattr__(self, "start_waits", waits)
        for name in ("t0_s", "speed_mps", "intercept_tolerance_m", "reach_tolerance_m"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and math.isfinite(v)):
                raise ValueError(f"PlanRequest.{name}: must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.speed_mps <= 0.0:
            raise ValueError(f"PlanRequest.speed_mps: must be > 0, got {self.speed_mps}")
        for name in ("intercept_tolerance_m", "reach_tolerance_m"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"PlanRequest.{name}: must be >= 0, got {getattr(self, name)}")
        if self.sprint_speed_mps is not None:
            if not (isinstance(self.sprint_speed_mps, numbers.Real) and math.isfinite(self.sprint_speed_mps)):
                raise ValueError(f"PlanRequest.sprint_speed_mps: must be None or finite, got {self.sprint_speed_mps!r}")
            object.__setattr__(self, "sprint_speed_mps", float(self.sprint_speed_mps))

    @property
    def target_ids(self) -> list[int]:
        """The tracks to collect: track_ids, or every track of the query."""
        if self.track_ids is not None:
            return list(self.track_ids)
        return list(self.query.track_ids()) if self.query is not None else []

    @property
    def sprints(self) -> bool:
        return self.sprint_speed_mps is not None and self.sprint_speed_mps > self.speed_mps

    def relaxed(self) -> "PlanRequest | None":
        """The request with the order's spare_time_min_s as its time to spare (None when that is
        no less than spare_time_s)."""
        o = self.order
        if o.spare_time_min_s >= o.spare_time_s:
            return None
        return dataclasses.replace(self, order=dataclasses.replace(o, spare_time_s=o.spare_time_min_s))

    def narrowed(self) -> "PlanRequest | None":
        """The request in the world with order.narrow_margin_m as its safety margin (None when
        order.narrow_replan is off or that margin is not smaller than the world's). The catch reach
        shrinks by the margin given up, so a floater beside a straight bank is caught as close to it
        as before; only strips and gaps open."""
        full, m = self.world.settings.safety_margin_m, self.order.narrow_margin_m
        if not self.order.narrow_replan or m >= full:
            return None
        world = self.world.narrowed(m)
        return dataclasses.replace(self, world=world, vis=None if self.vis is None else _visibility(world),
                                   reach_tolerance_m=max(0.0, self.reach_tolerance_m - (full - m)))

    def sprinting(self) -> "PlanRequest":
        """The sprint request: intercepts timed at the top speed, no time to spare asked for."""
        return dataclasses.replace(self, speed_mps=self.sprint_speed_mps, sprint_speed_mps=None,
                                   order=dataclasses.replace(self.order, spare_time_s=0.0))

    def without_lead(self) -> "PlanRequest":
        return dataclasses.replace(self, motion=dataclasses.replace(self.motion, lead_time_s=0.0))


def leg_seed(seed: int, leg_index: int) -> int:
    """The RRT seed of a plan's leg leg_index (0, 1, ... in the order the legs are planned)."""
    return (seed + 7919 * leg_index) % (2**31)


# ---------------------------------------------------------------------------------- the start
def _hull_clear(world: CollisionWorld, line: LineString, inner) -> bool:
    hull = world.settings.hull_radius_m
    return inner.covers(line) and all(rf.distance(line) >= hull for rf in world.reefs)


@dataclass(frozen=True)
class LeadStart:
    """lead_start: where the boat will be when the plan lands."""
    xy: np.ndarray                   # (2,) [m]
    heading_rad: float
    lead_s: float                    # the lead used (0: none) [s]


def lead_start(world: CollisionWorld, xy, motion: BoatMotion) -> LeadStart:
    """Where the boat will be after motion.lead_time_s, the time halved (up to three times, then
    0) while the arc there comes closer than the hull to a reef or the bank."""
    xy = np.asarray(xy, dtype=float)
    inner = world.boundary.buffer(-world.settings.hull_radius_m)
    t = motion.lead_time_s
    for _ in range(4):
        if t <= 0.0:
            break
        pts = [xy] + [xy + motion.after(t * f).displacement_m for f in (0.25, 0.5, 0.75, 1.0)]
        if float(np.hypot(*(pts[-1] - xy))) < 1e-6:
            break                                    # not moving: nothing to lead
        if _hull_clear(world, LineString(pts), inner):
            return LeadStart(pts[-1], motion.after(t).heading_rad, t)
        t *= 0.5
    return LeadStart(xy, motion.heading_rad, 0.0)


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
    within capture_radius_m of its centre. The reach_tolerance_m of PlanRequest [m]."""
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


def _escape_goals(req: PlanRequest) -> list:
    """Where a plan may go first after an escape: the targets where they are now (moved into free
    water within reach_tolerance_m; dropped when that is not possible); the final target when
    there are none (it comes last)."""
    world = req.world
    ids = req.target_ids if req.query is not None else []
    goals = []
    for tid in ids:
        g = world.snap_to_free(req.query.position(tid, req.t0_s)[0], req.reach_tolerance_m)
        if g is not None:
            goals.append(np.asarray(g, dtype=float))
    if not goals and not world.where_blocked(req.final_xy):
        goals.append(np.asarray(req.final_xy, dtype=float))
    return goals


@dataclass(frozen=True)
class StartPoint:
    """Where the planned path really starts (after the lead and the escape moves)."""
    xy: np.ndarray                   # (2,) the first point the RRT plans from [m]
    prefix: tuple[np.ndarray, ...]   # the moves before it: the boat now, the lead point (checked against the hull)
    escaped: bool
    lead_s: float                    # [s]
    moves_s: float                   # time of the lead and escape moves [s]


def _resolve_start(req: PlanRequest) -> StartPoint | str:
    """The lead along the boat's arc, then the escape from the safety margin; a reason (str)
    when the start is blocked and cannot escape. No way out from where the boat will be: from
    where it is."""
    world, start, motion = req.world, req.start_xy, req.motion
    prefix: list[np.ndarray] = []
    lead_s, heading = 0.0, None
    if motion is not None:
        lead = lead_start(world, start, motion)
        lead_s, heading = lead.lead_s, lead.heading_rad
        if lead_s > 0.0 and world.where_blocked(lead.xy) and not world.where_blocked(start):
            lead_s, heading = 0.0, motion.heading_rad      # no escape where none is needed
        if lead_s > 0.0:
            prefix, start = [start], lead.xy
    why = world.where_blocked(start)
    if not why:
        return StartPoint(start, tuple(prefix), False, lead_s, lead_s)
    inside = any(r.covers(Point(start)) for r in world.reefs) or not world.boundary.contains(Point(start))
    esc = None
    if req.allow_start_escape and not inside:
        esc = escape_point(world, start, heading_rad=heading, speed_mps=req.speed_mps,
                           turn_rate_radps=motion.turn_rate_radps if motion is not None else 1.0,
                           onward=onward_distance(req.vis, _escape_goals(req)))
    if esc is None and lead_s > 0.0:
        return _resolve_start(req.without_lead())
    if esc is None:
        return f"start {why}"
    moves_s = lead_s + float(np.hypot(*(esc - start))) / req.speed_mps
    return StartPoint(esc, (*prefix, start), True, lead_s, moves_s)


# ---------------------------------------------------------------------------------- the legs
def _velocity(query, tid: int, t_s: float) -> np.ndarray:
    a, _ = query.position(tid, t_s)
    b, _ = query.position(tid, t_s + 1.0)
    return np.asarray(b, dtype=float) - np.asarray(a, dtype=float)


def _connected(vis, a, b) -> bool:
    """a and b are connected in free water (always, without a visibility graph)."""
    return vis is None or vis.shortest_path(a, b).connected


def plan_leg(world: CollisionWorld, a, b, rrt: RrtSettings, cleaning=None, vis=None) -> RrtResult:
    """One leg by RRT*, its band widened to hold the visibility graph's shortest path (the guide
    of plan_rrt) and its length the lower bound of the anytime refinement (refine_stop_ratio);
    should the RRT find nothing within its budget (a goal in a sliver of free water
    the samples hardly hit), that path, when it passes the exact collision check, stands in for it
    (reported with failure_reason "rrt failed: ..."); so it does for a leg without key nodes that
    is still longer than refine_stop_ratio x that path after the refinement ("rrt leg ...x")."""
    sp = vis.shortest_path(a, b) if vis is not None else None
    known = sp is not None and sp.connected
    leg = plan_rrt(world, a, b, rrt, cleaning, guide=sp.path if known else None,
                   lower_bound_m=sp.length_m if known else None)
    if not known or len(sp.path) < 2:
        return leg
    if not leg.success:
        return _graph_stand_in(world, sp.path, rrt, cleaning, leg, f"rrt failed ({leg.failure_reason})")
    if not leg.key_points and rrt.refine_stop_ratio > 0.0 and leg.length_m > rrt.refine_stop_ratio * sp.length_m:
        return _graph_stand_in(world, sp.path, rrt, cleaning, leg, f"rrt leg {leg.length_m / sp.length_m:.3f}x")
    return leg


def _graph_stand_in(world: CollisionWorld, path, rrt: RrtSettings, cleaning, leg: RrtResult, why: str) -> RrtResult:
    """The visibility graph's path in place of the RRT's leg (its search figures kept), when it
    passes the exact collision check; else the RRT's leg."""
    graph = leg_from_path(world, path, rrt, cleaning, time.perf_counter(), f"{why}: visibility-graph path",
                          shortest=True)
    if not graph.success:
        return leg
    return dataclasses.replace(graph, iterations=leg.iterations, iterations_to_first_solution=-1,
                               node_count=leg.node_count, band=leg.band, band_widenings=leg.band_widenings,
                               wall_time_s=leg.wall_time_s + graph.wall_time_s)


def graph_leg(world: CollisionWorld, a, b, rrt: RrtSettings, cleaning, vis, reason: str) -> RrtResult:
    """A leg along the visibility graph's shortest path (key nodes spliced in as into an RRT's);
    a failure when there is none."""
    t = time.perf_counter()
    sp = vis.shortest_path(a, b)
    if not sp.connected or len(sp.path) < 2:
        return RrtResult(False, np.zeros((0, 2)), math.nan, 0, -1, 0, time.perf_counter() - t,
                         "not connected (visibility graph)")
    return leg_from_path(world, sp.path, rrt, cleaning, t, reason, shortest=True)


@dataclass(frozen=True)
class Meeting:
    """A target's meeting place for its leg."""
    intercept: object                # drift_predictor Intercept: where the prediction puts the floater, when
    goal: np.ndarray                 # (2,) the leg's end: the intercept moved into free water [m]


@dataclass(frozen=True)
class TargetLeg:
    """The leg to a target and the meeting it ends at."""
    meeting: Meeting
    leg: RrtResult


def _skipped(tid: int, reason: str, ic=None, xy=None) -> PlannedTarget:
    if ic is None:
        return PlannedTarget(tid, STATUS_SKIPPED, np.full(2, np.nan), math.nan, math.nan, reason)
    where = np.asarray(ic.xy if xy is None else xy, dtype=float)
    return PlannedTarget(tid, STATUS_SKIPPED, where, float(ic.t_s), Visit(tid, ic.t_s, ic.xy, ic.cov).std_m, reason)


class _Mission:
    """The plan being built: the path so far, the legs, the targets collected and skipped, where
    and when the boat is."""

    def __init__(self, req: PlanRequest, start: StartPoint, timer: RouteTimer | None, budget: int) -> None:
        self.req = req
        self.timer = timer
        self.budget = budget                   # RRT iterations the legs may use together
        self.pieces: list[np.ndarray] = [np.asarray(start.prefix).reshape(-1, 2)] if start.prefix else []
        self.n_path = len(start.prefix)
        self.key_pos: list[int] = []           # index into the concatenated path, per collected target
        self.done: list[PlannedTarget] = []
        self.skipped: list[PlannedTarget] = []
        self.legs: list[RrtResult] = []
        self.joined = 0                        # legs in the path so far
        self.repairs = 0                       # legs taken round moving obstacles (clear_of_traffic)
        self.conflicts = 0                     # legs that still meet one
        self.first_wait: tuple[int, float] | None = None   # the first leg's wait for one (MissionPlan.first_leg_wait)
        self.cur = start.xy
        self.t = req.t0_s + start.moves_s

    # ------------------------------------------------------------------ steps
    def append_path(self, path: np.ndarray) -> int:
        """Append a leg's path (dropping its first point when it repeats the last one); returns
        the concatenated index of the leg's last point (the leg's point i is at that - (len - 1) + i)."""
        repeat = self.n_path > 0 and np.array_equal(self.pieces[-1][-1], path[0])
        p = path[1:] if repeat else path
        self.pieces.append(p)
        self.joined += 1
        self.n_path += len(p)
        return self.n_path - 1

    def graph_reason(self, left: int) -> str:
        """Why the next leg follows the visibility graph's path ('' when the RRT plans it): the
        plan's RRT legs (rrt.plan_rrt_legs) are done, or its iterations (rrt.plan_iterations) spent."""
        rrt = self.req.rrt
        if self.req.vis is None:
            return ""
        if 0 < rrt.plan_rrt_legs <= self.joined:
            return f"leg {self.joined + 1} after the plan's {rrt.plan_rrt_legs} RRT legs: visibility-graph path"
        if rrt.plan_iterations and left <= 0:
            return f"the plan's {rrt.plan_iterations} RRT iterations are spent: visibility-graph path"
        return ""

    def plan_leg(self, goal, cleaning, world: CollisionWorld | None = None, vis=None) -> RrtResult:
        """The next leg, by RRT* with the leg's seed within what is left of the plan's iteration
        budget (rrt.plan_iterations), for the plan's first rrt.plan_rrt_legs legs; else along the
        visibility graph's path (graph_reason). In the request's world, or in world (with vis).
        A leg that would collect a cleaning point a moving obstacle takes then is planned again
        without cleaning points (passes_taken_point)."""
        req = self.req
        in_world, in_vis = (req.world, req.vis) if world is None else (world, vis)
        rrt = dataclasses.replace(req.rrt, seed=leg_seed(req.rrt.seed, len(self.legs)))
        left = self.budget - sum(lg.iterations for lg in self.legs)
        why = self.graph_reason(left)
        if why:
            leg = graph_leg(in_world, self.cur, goal, rrt, cleaning, in_vis, why)
        else:
            if rrt.plan_iterations and in_vis is not None:
                rrt = dataclasses.replace(rrt, max_iterations=min(rrt.max_iterations, left))
            leg = plan_leg(in_world, self.cur, goal, rrt, cleaning, in_vis)
        self.legs.append(leg)
        if leg.success and self.passes_taken_point(leg):
            return self.plan_leg(goal, None, world, vis)
        return leg

    def passes_taken_point(self, leg: RrtResult) -> bool:
        """The leg collects a cleaning point (key node) at a time a moving obstacle takes it
        (RouteTimer.clear): the leg is planned again without cleaning points, and that target keeps
        a meeting of its own, checked like every meeting."""
        return self.timer is not None and any(
            not bool(self.timer.clear(leg.path[pi], tk)) for pi, tk in zip(leg.key_node_indices, leg.key_times_s))

    def leg_speed(self, leg: RrtResult, ic) -> float:
        """The speed the boat drives the leg at: the cruise speed, or, to a meeting it holds back
        for (not_before), the one that gets it there at the meeting time [m/s]."""
        if ic is None or leg.length_m <= 1e-9:
            return self.req.speed_mps
        t_arr = self.arrival_s(leg, ic)
        if math.isnan(self.not_before(leg, t_arr)):
            return self.req.speed_mps
        return leg.length_m / (t_arr - self.t)

    def clear_of_traffic(self, goal, cleaning, leg: RrtResult, ic=None) -> RrtResult:
        """The leg, or, when it would meet a moving obstacle, the leg made again round the stretch of
        the obstacle's track where they would meet (and round each one the new leg meets, up to
        traffic.max_repairs): the first that meets none and is at most traffic.max_detour_s longer
        (traffic module). Each leg is timed at leg_speed (ic: the meeting at its end; None: the final
        target)."""
        req, traffic = self.req, self.req.traffic
        if traffic is None or not leg.success or req.vis is None:
            return leg
        hull = req.world.settings.hull_radius_m
        conflict = traffic.first_conflict(leg.path, self.t, self.leg_speed(leg, ic), hull)
        if conflict is None:
            return leg
        regions: list = []
        while conflict is not None and len(regions) < traffic.settings.max_repairs:
            regions.append(conflict_region(conflict, traffic.settings.sweep_s, traffic.reach_m(conflict, hull),
                                           req.world.clearance_m))
            alt = self.leg_round(regions, goal, cleaning)
            if alt is None or alt.length_m > leg.length_m + traffic.settings.max_detour_s * req.speed_mps:
                break
            conflict = traffic.first_conflict(alt.path, self.t, self.leg_speed(alt, ic), hull)
            if conflict is None:
                self.repairs += 1
                return alt
        self.conflicts += 1
        return leg

    def leg_round(self, regions: list, goal, cleaning) -> RrtResult | None:
        """The leg in the world with the regions (polygons) as more reefs (None: the boat or the goal
        is in one's clearance, they are not connected, or no leg)."""
        world = self.req.world.with_obstacles(regions, [f"moving obstacle (meeting {i + 1})" for i in range(len(regions))])
        if world.where_blocked(self.cur) or world.where_blocked(goal):
            return None
        vis = VisibilityGraph(world)
        if not vis.shortest_path(self.cur, goal).connected:
            return None
        leg = self.plan_leg(goal, cleaning, world, vis)
        return leg if leg.success else None

    def meeting(self, tid: int, first: bool) -> Meeting | PlannedTarget:
        """The target's intercept from where and when the boat is (the kept meeting place for the
        target it is heading for), moved into free water and connected; or why it is skipped."""
        req, timer = self.req, self.timer
        t_dep = self.departure_s(tid, first)
        ic = timer.detour_intercept(tid, self.cur, t_dep)   # detour-aware, from where the boat really is
        if first and tid == req.prefer_first and req.prefer_first_xy is not None and req.order.keep_radius_m > 0.0:
            kept = timer.near_intercept(tid, self.cur, t_dep, req.prefer_first_xy, req.order.keep_radius_m)
            if kept is not None and (ic is None or kept.t_s <= ic.t_s + req.order.switch_gain_s):
                ic = kept                                     # the boat keeps its meeting place (hysteresis)
        if ic is None:
            return _skipped(tid, "no intercept from the boat's arrival at the previous point")
        goal = req.world.snap_to_free(ic.xy, req.reach_tolerance_m)
        if goal is None:
            return _skipped(tid, f"intercept {req.world.where_blocked(ic.xy)}", ic)
        if not _connected(req.vis, self.cur, goal):
            # no collision-free connection at all (e.g. a pocket narrower than the clearance):
            # the RRT would spend its whole iteration budget finding nothing
            return _skipped(tid, "intercept not connected to the boat's position (visibility graph)", ic, goal)
        return Meeting(ic, np.asarray(goal, dtype=float))

    def departure_s(self, tid: int, first: bool) -> float:
        """When the leg to track tid leaves: now, or, the plan's first leg, after the wait charged to
        it for a moving obstacle (PlanRequest.start_waits) [s]."""
        return self.t + (self.timer.start_wait(tid) if first else 0.0)

    def arrival_s(self, leg: RrtResult, ic) -> float:
        """When the boat is at the leg's end: its length at the speed, waiting when early."""
        return max(self.t + leg.length_m / self.req.speed_mps, float(ic.t_s))

    def not_before(self, leg: RrtResult, t_arr: float) -> float:
        """The meeting time when the meeting waits more than order.hold_back_min_s for the boat
        at the cruise speed (the controller holds back to arrive then), else NaN."""
        waits = t_arr - (self.t + leg.length_m / self.req.speed_mps)
        return t_arr if waits > self.req.order.hold_back_min_s else math.nan

    def retimed(self, tid: int, first: bool, planned: TargetLeg, cleaning) -> TargetLeg:
        """When the leg's real length puts the floater more than intercept_tolerance_m from the
        leg's end at the boat's arrival: the intercept with the leg's detour ratio and the leg
        once more (kept when it succeeds)."""
        req, m, leg = self.req, planned.meeting, planned.leg
        if float(np.hypot(*(req.query.position(tid, self.arrival_s(leg, m.intercept))[0] - m.goal))) \
                <= req.intercept_tolerance_m:
            return planned
        straight = float(np.hypot(*(np.asarray(m.intercept.xy) - self.cur)))
        ratio = leg.length_m / straight if straight > 1e-9 else 1.0
        ic2 = self.timer.intercept(tid, self.cur, self.departure_s(tid, first), max(ratio, 1.0))
        goal2 = req.world.snap_to_free(ic2.xy, req.reach_tolerance_m) if ic2 is not None else None
        if goal2 is None or not _connected(req.vis, self.cur, goal2):
            return planned
        leg2 = self.plan_leg(goal2, cleaning)
        return TargetLeg(Meeting(ic2, np.asarray(goal2, dtype=float)), leg2) if leg2.success else planned

    def cleaning_points(self, remaining: list[int]) -> CleaningPoints | None:
        """The targets still to come as moving cleaning points (key nodes, Figure 4)."""
        req = self.req
        if not (req.rrt.use_key_nodes and remaining):
            return None
        return CleaningPoints(np.array([req.query.position(j, self.t)[0] for j in remaining], dtype=float),
                              np.array([_velocity(req.query, j, self.t) for j in remaining], dtype=float),
                              self.t, req.speed_mps)

    def collect(self, tid: int, planned: TargetLeg, remaining: list[int]) -> None:
        """The leg goes into the path; the cleaning points it passes (Figure 4) and the target are
        collected; the boat is at the target then."""
        query, m, leg = self.req.query, planned.meeting, planned.leg
        last = self.append_path(leg.path)
        base = last - (len(leg.path) - 1)
        for ci, pi, tk in zip(leg.key_points, leg.key_node_indices, leg.key_times_s):
            jid = remaining[ci]
            xy, cov = query.position(jid, tk)
            self.done.append(PlannedTarget(jid, STATUS_PLANNED, leg.path[pi].copy(), tk,
                                           Visit(jid, tk, xy, cov).std_m, "", tk))
            self.key_pos.append(base + pi)
        for ci in sorted(leg.key_points, reverse=True):
            remaining.pop(ci)
        t_arr = self.arrival_s(leg, m.intercept)
        xy_tgt, cov_tgt = query.position(tid, t_arr)
        self.done.append(PlannedTarget(tid, STATUS_PLANNED, m.goal, t_arr, Visit(tid, t_arr, xy_tgt, cov_tgt).std_m,
                                       "", float(m.intercept.t_s), self.not_before(leg, t_arr)))
        self.key_pos.append(last)
        self.cur, self.t = m.goal, t_arr

    def visit(self, tid: int, first: bool, remaining: list[int]) -> None:
        """Plan the leg to one target (or skip it with the reason)."""
        m = self.meeting(tid, first)
        if isinstance(m, PlannedTarget):
            self.skipped.append(m)
            return
        cleaning = self.cleaning_points(remaining)
        leg = self.plan_leg(m.goal, cleaning)
        if not leg.success:
            self.skipped.append(_skipped(tid, f"no path: {leg.failure_reason}", m.intercept))
            return
        planned = self.retimed(tid, first, TargetLeg(m, leg), cleaning)
        conflicts = self.conflicts
        planned = TargetLeg(planned.meeting, self.clear_of_traffic(planned.meeting.goal, cleaning, planned.leg,
                                                                   planned.meeting.intercept))
        if first and self.conflicts > conflicts:
            self.note_first_wait(tid, planned.leg)
        self.collect(tid, planned, remaining)

    def note_first_wait(self, tid: int, leg: RrtResult) -> None:
        """The first leg meets a moving obstacle with no way round: how long the boat would wait
        before driving it at the cruise speed (Traffic.departure_wait), unless that wait is charged
        already (then it stays as charged)."""
        req = self.req
        if tid in dict(req.start_waits):
            return
        wait = req.traffic.departure_wait(leg.path, self.t, req.speed_mps, req.world.settings.hull_radius_m)
        if wait > 0.0:
            self.first_wait = (tid, wait)

    # ------------------------------------------------------------------ results
    def targets(self) -> list[PlannedTarget]:
        """Collected targets in path order (stable), then the skipped ones."""
        order_idx = np.argsort(self.key_pos, kind="stable")
        return [*(self.done[i] for i in order_idx), *self.skipped]

    def fail(self, reason: str, t_start: float) -> MissionPlan:
        return dataclasses.replace(_fail(reason, t_start, self.req.final_xy, [*self.done, *self.skipped]),
                                   iterations=sum(lg.iterations for lg in self.legs),
                                   node_count=sum(lg.node_count for lg in self.legs), legs=tuple(self.legs))

    def finish(self, start: StartPoint, t_start: float) -> MissionPlan:
        """The final leg, the exact check of the whole path, the plan."""
        req = self.req
        if not _connected(req.vis, self.cur, req.final_xy):
            return _fail("no path to the final target: not connected to the boat's position (visibility graph)",
                         t_start, req.final_xy, [*self.done, *self.skipped])
        leg = self.plan_leg(req.final_xy, None)
        if not leg.success:
            return self.fail(f"no path to the final target: {leg.failure_reason}", t_start)
        leg = self.clear_of_traffic(req.final_xy, None, leg)
        last = self.append_path(leg.path)
        path = np.vstack(self.pieces)
        check = req.world.path_is_free(path[len(start.prefix):])   # the lead and escape moves: against the hull
        if not check.ok:
            return _fail(f"internal: mission path failed the exact collision check ({check.reason})", t_start,
                         req.final_xy)
        keys = sorted(self.key_pos)
        return MissionPlan(True, path, (*keys, last), tuple(self.targets()), req.final_xy,
                           float(self.t + leg.length_m / req.speed_mps), sum(lg.iterations for lg in self.legs),
                           sum(lg.node_count for lg in self.legs), time.perf_counter() - t_start, "",
                           start.escaped, tuple(self.legs), lead_time_s=start.lead_s, traffic_repairs=self.repairs,
                           traffic_conflicts=self.conflicts, first_leg_wait=self.first_wait,
                           start_waits=req.start_waits)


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


# ---------------------------------------------------------------------------------- the mission
@dataclass(frozen=True)
class _Ordered:
    result: OrderResult
    timer: RouteTimer                # the order's timer: the legs reuse its intercepts


def _order(req: PlanRequest, start: StartPoint) -> _Ordered | None:
    """The visiting order from the start (None without targets)."""
    ids = req.target_ids
    if req.query is None or not ids:
        return None
    timer = RouteTimer(req.query, start.xy, req.t0_s + start.moves_s, req.speed_mps, req.final_xy, world=req.world,
                       vis=req.vis, track_ids=ids, reach_tolerance_m=req.reach_tolerance_m,
                       spare_time_s=req.order.spare_time_s, traffic=req.traffic,
                       hull_radius_m=req.world.settings.hull_radius_m, start_waits=dict(req.start_waits))
    return _Ordered(order_with(timer, req.order, req.prefer_first), timer)


class _Prepared:
    """A plan up to its order (start resolved, targets ordered); plan() adds the legs."""

    def __init__(self, req: PlanRequest) -> None:
        self.req = req
        self.t_start = time.perf_counter()
        self.failed: MissionPlan | None = None
        self.ordered: _Ordered | None = None
        start = _resolve_start(req)
        if isinstance(start, str):
            self.failed = _fail(start, self.t_start, req.final_xy)
            return
        self.start = start
        why = req.world.where_blocked(req.final_xy)
        if why:
            self.failed = _fail(f"final target {why}", self.t_start, req.final_xy)
            return
        self.ordered = _order(req, start)

    @property
    def visit_count(self) -> int:
        """Targets the order visits: no plan from here collects more."""
        return len(self.ordered.result.visits) if self.ordered is not None else 0

    @property
    def skips(self) -> bool:
        return self.ordered is not None and len(self.ordered.result.skipped) > 0

    def plan(self, budget: int) -> MissionPlan:
        """The legs, within budget RRT iterations together (rrt.plan_iterations: what is left of it)."""
        if self.failed is not None:
            return self.failed
        ordered = self.ordered
        mission = _Mission(self.req, self.start, ordered.timer if ordered is not None else None, budget)
        if ordered is not None:
            mission.skipped.extend(_skipped(s.track_id, s.reason) for s in ordered.result.skipped)
            remaining = [v.track_id for v in ordered.result.visits]
            first = True
            while remaining:
                mission.visit(remaining.pop(0), first, remaining)
                first = False
        return mission.finish(self.start, self.t_start)


def plan_mission(req: PlanRequest) -> MissionPlan:
    """The plan (_plan_once); when its first leg meets a moving obstacle with no way round
    (MissionPlan.first_leg_wait), planned again with that wait charged to its first target, up to
    traffic.wait_replans times: the order then times that target as the boat will reach it, and
    may serve another one first. When the next first target has to wait as long (within
    traffic.wait_step_s) the obstacle is in the way whichever way the boat leaves: that is the
    controller's to avoid, and the first plan is taken, timed without waits. Otherwise the last
    plan is taken (unless it fails): its timing is the one the boat can keep."""
    t0 = time.perf_counter()
    plan = first = _plan_once(req)
    replans = req.traffic.settings.wait_replans if req.traffic is not None else 0
    for _ in range(replans):
        if not plan.success or plan.first_leg_wait is None:
            break
        if any(abs(plan.first_leg_wait[1] - w) <= req.traffic.settings.wait_step_s for _, w in req.start_waits):
            plan = first
            break
        req = dataclasses.replace(req, start_waits=(*req.start_waits, plan.first_leg_wait))
        again = _plan_once(req)
        if not again.success:
            break
        plan = again
    return dataclasses.replace(plan, planning_time_s=time.perf_counter() - t0)


def _visibility(world: CollisionWorld) -> VisibilityGraph:
    """The visibility graph of a world, made on first use and kept with it."""
    vis = world.__dict__.get("_visibility")
    if vis is None:
        vis = world.__dict__["_visibility"] = VisibilityGraph(world)
    return vis


def _plan_once(req: PlanRequest) -> MissionPlan:
    """The plan of _plan_levels; when it skips a target, the plan of the same request with the
    narrow safety margin (PlanRequest.narrowed) when that one collects more (``narrowed``)."""
    plan = _plan_levels(req)
    narrow = req.narrowed()
    if narrow is None or not plan.success or plan.planned_count == len(plan.targets):
        return plan
    again = _plan_levels(narrow)
    if again.success and again.planned_count > plan.planned_count:
        return dataclasses.replace(again, narrowed=True)
    return plan


def _plan_levels(req: PlanRequest) -> MissionPlan:
    """See the module docstring. When the order with the time to spare skips a target, the targets
    are ordered again with spare_time_min_s, and when that still skips one, at the sprint speed
    (> speed_mps, the boat's top speed) without time to spare (_levels). The plan that collects
    the most targets is taken, the most careful one of those that collect as many (``sprinted``
    when it is the sprint). The cruise speed and the time to spare keep a margin on the timing;
    a floater about to drift out of the area (or onto a bank) may be catchable only at full speed.

    No plan collects more targets than its order visits, so legs are planned only where they can
    change the choice: the orders are tried from the one that visits the most (the most careful
    first among equals), and an order that visits no more than the best plan so far collects is
    not planned. The plans share the RRT iteration budget (rrt.plan_iterations)."""
    t0 = time.perf_counter()
    why = prediction_fault(req.query, req.track_ids, req.t0_s)
    if why is not None:
        return _fail(f"{why}: not planning", t0, req.final_xy)
    levels = _levels(req)
    ranked = sorted(range(len(levels)), key=lambda i: (-levels[i][0].visit_count, i))
    best, used = None, 0
    for i in ranked:
        prep, sprint = levels[i]
        if best is not None and best.success and (prep.failed is not None or prep.visit_count <= best.planned_count):
            continue
        plan = prep.plan(req.rrt.plan_iterations - used)
        used += plan.iterations
        if best is None or (plan.success and (not best.success or plan.planned_count > best.planned_count)):
            best = dataclasses.replace(plan, sprinted=sprint)
    return dataclasses.replace(best, planning_time_s=time.perf_counter() - t0)


def _levels(req: PlanRequest) -> list[tuple[_Prepared, bool]]:
    """The orders plan_mission chooses from, most careful first, each made only when the one before
    skips a target: with the time to spare, with spare_time_min_s, at the sprint speed without
    time to spare. -> (order, is the sprint)."""
    levels = [(_Prepared(req), False)]
    later = [(r, False) for r in (req.relaxed(),) if r is not None]
    if req.sprints:
        later.append((req.sprinting(), True))
    for r, sprint in later:
        last = levels[-1][0]
        if last.failed is not None or not last.skips:
            break
        levels.append((_Prepared(r), sprint))
    return levels
