"""The global planner node (``python -m global_planner.node``, node name ``global_planner``).

Subscribes ``/uav/water_map`` (LATCHED), ``/predictor/predictions`` (STATE), ``/tracker/tracks``
(STATE), ``/asv/odom`` (STATE), ``/asv/collected`` (STATE), ``/dwa/replan_request`` (COMMAND),
``/uav/survey_status`` (LATCHED); publishes ``/planner/plan`` (asv_uav_msgs/CleaningPlan,
LATCHED) and ``/planner/path`` (nav_msgs/Path, LATCHED, frame ``map``). Uses sim time.

Callbacks validate and cache; a timer at ``rate_hz`` decides whether to (re)plan and plans with
``planner.plan_mission``: first plan; new water map; a floater collected; the set of confirmed
tracks changed; a prediction moved a planned intercept by more than ``replan_intercept_shift_m``;
the boat is more than ``replan_path_deviation_m`` off the path; the controller asked
(``/dwa/replan_request``); a survey finished; the next mission segment started; parameters
changed. Replans are at least ``replan_min_interval_s`` apart (sim time) except the first plan,
a new map and a new segment.

``final_targets_xy`` = [x0, y0, x1, y1, ...] are the mission's segment final targets in order. The
node moves on to the next one when the boat is within ``arrive_radius_m`` of the current one and
nothing is left to collect, and then calls ``/uav/survey`` (std_srvs/Trigger) for a re-survey
when ``request_resurvey`` is set.

``variant`` (rrt_star | improved | custom) sets the four improvement switches of RrtSettings;
with ``custom`` the use_band / use_apf / use_key_nodes / use_shortcut parameters are used as given.
"""
from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass, field

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from std_msgs.msg import String
from std_srvs.srv import Trigger

from asv_common import qos
from asv_common.frames import body_to_world, yaw_from_quaternion
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding
from asv_common.timeutil import from_sec, now_sec
from asv_common.validate import RejectCounter, check_header, finite
from drift_predictor.conversions import from_msg as predictions_from_msg
from drift_predictor.query import PredictionQuery
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DriftPredictionArray, FloaterCollected,
                              FloaterTrack, FloaterTrackArray, ReplanRequest, WaterMap)

from .collision import CollisionSettings, CollisionWorld, check
from .ordering import OrderSettings
from .planner import STATUS_PLANNED, BoatMotion, MissionPlan, PlanRequest, catch_reach_m, heading_target, plan_mission
from .rrt import RrtSettings, VARIANTS
from .visibility import VisibilityGraph


def _spec(description: str, lo=None, hi=None) -> dict:
    return {"description": description, "lo": lo, "hi": hi}


@dataclass(frozen=True)
class PlannerNodeSettings:
    variant: str = field(default="improved", metadata=_spec("rrt_star | improved | custom (custom: the use_* parameters)"))
    final_targets_xy: tuple[float, ...] = field(default=(), metadata=_spec("segment final targets [x0, y0, x1, y1, ...], map ENU [m]"))
    arrive_radius_m: float = field(default=0.4, metadata=_spec("the boat has reached a final target within this [m]", 0.01, 1000.0))
    hull_radius_m: float = field(default=0.25, metadata=_spec("boat hull radius [m]", 0.01, 10.0))
    safety_margin_m: float = field(default=0.5, metadata=_spec("clearance kept beyond the hull [m] (hull + margin = paper's 0.75 m)", 0.0, 50.0))
    boat_speed_mps: float = field(default=0.8, metadata=_spec("boat maximum speed [m/s]", 0.01, 20.0))
    capture_radius_m: float = field(default=0.35, metadata=_spec("the boat collects a floater this close to its centre [m]", 0.0, 10.0))
    catch_margin_m: float = field(default=0.3, metadata=_spec(
        "hull-to-reef/bank clearance the controller comes down to while homing on a floater (its "
        "homing clearance): an intercept inside the safety margin counts as reachable when a point "
        "within capture_radius_m of it keeps this clearance [m]", 0.0, 50.0))
    cruise_speed_fraction: float = field(default=0.75, metadata=_spec("fraction of boat_speed_mps used to time intercepts", 0.05, 1.0))
    sprint: bool = field(default=True, metadata=_spec(
        "a plan that skips a target is made again with intercepts timed at boat_speed_mps, taken when it "
        "collects more (a floater about to leave the area may be catchable only at full speed)"))
    rate_hz: float = field(default=4.0, metadata=_spec("decision timer rate [1/sim s]", 0.1, 100.0))
    replan_intercept_shift_m: float = field(default=0.5, metadata=_spec("replan when a planned intercept moved more than this [m]", 0.0, 1000.0))
    replan_path_deviation_m: float = field(default=1.0, metadata=_spec("replan when the boat is this far off the path [m]", 0.0, 1000.0))
    replan_min_interval_s: float = field(default=2.0, metadata=_spec("least time between replans [sim s]", 0.0, 3600.0))
    odom_max_age_s: float = field(default=2.0, metadata=_spec("older odometry is rejected [sim s]", 0.01, 3600.0))
    predictions_max_age_s: float = field(default=10.0, metadata=_spec("older predictions are rejected [sim s]", 0.01, 3600.0))
    allow_start_escape: bool = field(default=True, metadata=_spec("a start inside the safety margin (not the reef) escapes to free space first"))
    start_lead_max_s: float = field(default=3.0, metadata=_spec(
        "the plan starts where the boat will be when the plan reaches it: the odometry's arc over the "
        "last plan's planning time (sim s), at most this [s]; 0 = from where the boat is", 0.0, 60.0))
    turn_rate_radps: float = field(default=1.0, metadata=_spec(
        "the boat's top yaw rate (the controller's max_yaw_rate_radps): an escape from the safety "
        "margin is the quickest one, its turn from the boat's heading included [rad/s]", 0.01, 100.0))
    request_resurvey: bool = field(default=True, metadata=_spec("call /uav/survey when the next segment starts"))
    retry_skipped_s: float = field(default=5.0, metadata=_spec(
        "a plan that skipped a confirmed target is re-planned this often: a floater out of reach now "
        "(behind a reef, in a sliver along a bank) may come within reach [sim s]; 0 = never", 0.0, 3600.0))
    first_plan_wait_s: float = field(default=5.0, metadata=_spec("before the first confirmed track, wait this long (sim time) before planning straight to the final target [s]", 0.0, 3600.0))

    def __post_init__(self) -> None:
        check(self.variant in (*VARIANTS, "custom"), "variant", f"must be rrt_star, improved or custom, got {self.variant!r}")
        check(len(self.final_targets_xy) % 2 == 0, "final_targets_xy", "needs pairs [x0, y0, x1, y1, ...]")
        check(all(math.isfinite(v) for v in self.final_targets_xy), "final_targets_xy", "must be finite")
        for name in ("arrive_radius_m", "hull_radius_m", "boat_speed_mps", "cruise_speed_fraction", "rate_hz",
                     "odom_max_age_s", "predictions_max_age_s", "turn_rate_radps"):
            check(math.isfinite(getattr(self, name)) and getattr(self, name) > 0.0, name, "must be > 0")
        for name in ("safety_margin_m", "capture_radius_m", "catch_margin_m", "replan_intercept_shift_m",
                     "replan_path_deviation_m", "replan_min_interval_s", "start_lead_max_s"):
            check(math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0, name, "must be >= 0")

    @property
    def reach_tolerance_m(self) -> float:
        return catch_reach_m(self.capture_radius_m, self.safety_margin_m, self.catch_margin_m)

    @property
    def final_targets(self) -> list[tuple[float, float]]:
        v = self.final_targets_xy
        return [(v[i], v[i + 1]) for i in range(0, len(v), 2)]


def _point_to_polyline_distance(p: np.ndarray, path: np.ndarray) -> float:
    if len(path) == 0:
        return math.inf
    if len(path) == 1:
        return float(np.hypot(*(p - path[0])))
    a, b = path[:-1], path[1:]
    d = b - a
    t = np.clip(((p - a) * d).sum(axis=1) / np.maximum((d * d).sum(axis=1), 1e-18), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * d - p, axis=1)))


def _time_msg(t: float):
    return from_sec(max(0.0, t)) if math.isfinite(t) else from_sec(0.0)


class GlobalPlannerNode(Node):
    def __init__(self) -> None:
        super().__init__("global_planner")
        self._rejects = RejectCounter(self.get_logger(), "global_planner")
        self._node_binding = SettingsBinding(self, PlannerNodeSettings, on_change=self._params_changed)
        self._rrt_binding = SettingsBinding(self, RrtSettings, on_change=self._params_changed)
        self._order_binding = SettingsBinding(self, OrderSettings, on_change=self._params_changed)
        s = self._node_binding.settings
        # cached inputs
        self._map_msg: WaterMap | None = None
        self._map_dirty = False
        self._world: CollisionWorld | None = None
        self._vis: VisibilityGraph | None = None
        self._boat_xy: np.ndarray | None = None
        self._query: PredictionQuery | None = None
        self._track_status: dict[int, int] | None = None
        self._pending: list[str] = []
        self._plan_t_s = -math.inf
        self._survey_idle: str | None = None
        # plan state
        self._plan: MissionPlan | None = None
        self._plan_ids: set[int] = set()
        self._plan_id = 0
        self._last_attempt_s = -math.inf
        self._last_failed = False
        self._segment = 0
        self._worker: threading.Thread | None = None
        self._worker_result: tuple = ()
        self._boat_motion: tuple | None = None   # (yaw [rad], ground velocity map (2,) [m/s], yaw rate [rad/s])
        self._plan_latency_s = 0.0                # sim time the last plan took, start to publication
        qos_latched = qos.LATCHED
        self._plan_pub = self.create_publisher(CleaningPlan, "/planner/plan", qos_latched)
        self._path_pub = self.create_publisher(Path, "/planner/path", qos_latched)
        self.create_subscription(WaterMap, "/uav/water_map", self._on_map, qos.LATCHED)
        self.create_subscription(DriftPredictionArray, "/predictor/predictions", self._on_predictions, qos.STATE)
        self.create_subscription(FloaterTrackArray, "/tracker/tracks", self._on_tracks, qos.STATE)
        self.create_subscription(Odometry, "/asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(FloaterCollected, "/asv/collected", self._on_collected, qos.STATE)
        self.create_subscription(ReplanRequest, "/dwa/replan_request", self._on_replan_request, qos.COMMAND)
        self.create_subscription(String, "/uav/survey_status", self._on_survey_status, qos.LATCHED)
        self._survey = self.create_client(Trigger, "/uav/survey")
        self._timer = self.create_timer(1.0 / s.rate_hz, self._tick)
        self.get_logger().info(f"global_planner: variant {s.variant}, {len(s.final_targets)} final target(s), "
                               f"clearance {s.hull_radius_m + s.safety_margin_m:.2f} m")

    # ------------------------------------------------------------------ callbacks: validate, cache
    def _params_changed(self, _new) -> None:
        if self._map_msg is not None:
            self._map_dirty = True               # clearance may have changed
        self._pending.append("parameters changed")

    def _on_map(self, msg: WaterMap) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=None, max_future_s=1e9)
        if reason is None and len(msg.boundary.points) < 3:
            reason = "boundary has fewer than 3 points"
        if reason is None:
            pts = [(p.x, p.y) for p in msg.boundary.points] + [(p.x, p.y) for o in msg.obstacles for p in o.points]
            if not all(finite(x, y) for x, y in pts):
                reason = "non-finite coordinates"
            elif any(len(o.points) < 3 for o in msg.obstacles):
                reason = "an obstacle polygon has fewer than 3 points"
        if reason:
            self._rejects.reject("/uav/water_map", reason)
            return
        self._map_msg = msg
        self._map_dirty = True

    def _on_predictions(self, msg: DriftPredictionArray) -> None:
        s = self._node_binding.settings
        reason = check_header(msg.header, now_sec(self), max_age_s=s.predictions_max_age_s)
        if reason:
            self._rejects.reject("/predictor/predictions", reason)
            return
        for p in msg.predictions:
            for q in p.points:
                if not (finite(q.position.x, q.position.y, *q.covariance)):
                    self._rejects.reject("/predictor/predictions", f"track {p.track_id}: non-finite point")
                    return
        try:
            self._query = predictions_from_msg(msg)
        except ValueError as exc:
            self._rejects.reject("/predictor/predictions", str(exc))

    def _on_tracks(self, msg: FloaterTrackArray) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0)
        if reason:
            self._rejects.reject("/tracker/tracks", reason)
            return
        self._track_status = {int(t.id): int(t.status) for t in msg.tracks}

    def _on_odom(self, msg: Odometry) -> None:
        s = self._node_binding.settings
        reason = check_header(msg.header, now_sec(self), max_age_s=s.odom_max_age_s)
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        if reason is None and not finite(p.x, p.y):
            reason = "non-finite position"
        if reason is None and not (finite(q.x, q.y, q.z, q.w)
                                   and 0.5 < math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w) < 1.5):
            reason = "orientation is not a finite unit quaternion"
        if reason is None and not finite(tw.linear.x, tw.linear.y, tw.angular.z):
            reason = "non-finite twist"
        if reason:
            self._rejects.reject("/asv/odom", reason)
            return
        self._boat_xy = np.array([p.x, p.y], dtype=float)
        yaw = yaw_from_quaternion(q)
        self._boat_motion = (yaw, body_to_world(yaw, float(tw.linear.x), float(tw.linear.y)), float(tw.angular.z))

    def _on_collected(self, msg: FloaterCollected) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0)
        if reason:
            self._rejects.reject("/asv/collected", reason)
            return
        self._pending.append(f"floater collected (total {msg.count})")

    def _on_replan_request(self, msg: ReplanRequest) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0, frame_id=None)
        if reason:
            self._rejects.reject("/dwa/replan_request", reason)
            return
        names = {ReplanRequest.REASON_STUCK: "stuck", ReplanRequest.REASON_OSCILLATING: "oscillating",
                 ReplanRequest.REASON_BLOCKED: "blocked", ReplanRequest.REASON_SEGMENT_DONE: "segment done"}
        self._pending.append(f"controller: {names.get(msg.reason, str(msg.reason))} {msg.detail}".strip())

    def _on_survey_status(self, msg: String) -> None:
        text = msg.data.strip()
        if text.startswith("idle") and text != self._survey_idle:
            if self._survey_idle is not None or self._plan is not None:
                self._pending.append(f"survey done ({text})")
            self._survey_idle = text

    # ------------------------------------------------------------------ timer: decide and plan
    def _target_ids(self) -> list[int]:
        if self._query is None:
            return []
        ids = self._query.track_ids()
        if self._track_status is not None:
            ids = [i for i in ids if self._track_status.get(i) == FloaterTrack.STATUS_CONFIRMED]
        return ids

    def _rebuild_world(self) -> None:
        s = self._node_binding.settings
        m = self._map_msg
        settings = CollisionSettings(hull_radius_m=s.hull_radius_m, safety_margin_m=s.safety_margin_m)
        try:
            world = CollisionWorld([(p.x, p.y) for p in m.boundary.points],
                                   [[(p.x, p.y) for p in o.points] for o in m.obstacles], settings,
                                   names=list(m.obstacle_names) if len(m.obstacle_names) == len(m.obstacles) else None)
        except ValueError as exc:
            self._rejects.reject("/uav/water_map", f"unusable map: {exc}")
            self._map_dirty = False
            return
        self._world = world
        self._vis = VisibilityGraph(world)
        self._map_dirty = False
        self.get_logger().info(f"global_planner: water map: {world.describe()}, "
                               f"{len(self._vis.vertices)} visibility vertices")

    def _tick(self) -> None:
        s = self._node_binding.settings
        if self._worker is not None:
            if self._worker.is_alive():
                return                      # a plan is being computed off the executor thread
            self._worker = None
            self._plan_latency_s = max(0.0, now_sec(self) - self._worker_result[1])
            self._finish_plan(*self._worker_result)
        now = now_sec(self)
        reasons = []
        if self._map_dirty:
            self._rebuild_world()
            reasons.append("water map")
        if self._world is None or self._boat_xy is None:
            return
        finals = s.final_targets
        if not finals:
            self.get_logger().warning("global_planner: no final_targets_xy set; not planning", throttle_duration_sec=10.0)
            return
        ids = self._target_ids()
        if self._plan is None and not ids and now < s.first_plan_wait_s:
            return                          # the first survey frames are on their way: plan with targets
        urgent = bool(reasons) or self._plan is None
        if self._plan is None:
            reasons.append("first plan")
        # next segment: reached the current final target with nothing left to collect
        self._segment = min(self._segment, len(finals) - 1)
        final = np.asarray(finals[self._segment], dtype=float)
        if (self._segment < len(finals) - 1 and float(np.hypot(*(self._boat_xy - final))) <= s.arrive_radius_m
                and not ids):
            self._segment += 1
            final = np.asarray(finals[self._segment], dtype=float)
            reasons.append(f"segment {self._segment} (final target {final[0]:.2f}, {final[1]:.2f})")
            urgent = True
            self._request_survey()
        reasons.extend(self._pending)
        if self._plan is not None:
            if set(ids) != self._plan_ids:
                reasons.append("confirmed tracks changed")
            if self._query is not None and self._plan.success:
                known = set(self._query.track_ids())
                for tg in self._plan.targets:
                    if tg.status != STATUS_PLANNED or tg.track_id not in known:
                        continue
                    t_ic = tg.intercept_t_s if math.isfinite(tg.intercept_t_s) else tg.eta_s
                    xy, _ = self._query.position(tg.track_id, t_ic)
                    shift = float(np.hypot(*(np.asarray(xy) - tg.xy)))
                    if shift > s.replan_intercept_shift_m:
                        reasons.append(f"intercept of track {tg.track_id} moved {shift:.2f} m")
                        break
            if s.retry_skipped_s > 0.0 and now - self._plan_t_s >= s.retry_skipped_s:
                skipped = [tg.track_id for tg in self._plan.targets
                           if tg.status != STATUS_PLANNED and tg.track_id in ids]
                if skipped:
                    reasons.append(f"retry skipped track(s) {', '.join(str(i) for i in skipped)}")
            dev = _point_to_polyline_distance(self._boat_xy, self._plan.path)
            if dev > s.replan_path_deviation_m:
                reasons.append(f"boat {dev:.2f} m off the path")
        if not reasons:
            return
        if (not urgent or self._last_failed) and now - self._last_attempt_s < s.replan_min_interval_s:
            return                                   # keep the reasons pending until the interval passed
        self._pending.clear()
        self._last_attempt_s = now
        self._make_plan(now, final, ids, "; ".join(reasons))

    def _motion(self) -> BoatMotion | None:
        """The boat's motion for the planner: heading, velocity, yaw rate from odometry and the
        lead time (the last plan's latency, capped by start_lead_max_s)."""
        if self._boat_motion is None:
            return None
        s = self._node_binding.settings
        yaw, v, wz = self._boat_motion
        return BoatMotion(yaw, v, wz, lead_time_s=min(self._plan_latency_s, s.start_lead_max_s),
                          turn_rate_radps=s.turn_rate_radps)

    def _request_survey(self) -> None:
        if not self._node_binding.settings.request_resurvey:
            return
        if not self._survey.service_is_ready():
            self.get_logger().warning("global_planner: /uav/survey is not available; no re-survey requested")
            return
        fut = self._survey.call_async(Trigger.Request())
        fut.add_done_callback(lambda f: self.get_logger().info(
            f"global_planner: re-survey requested: {f.result().message if f.result() else 'no answer'}"))

    def _make_plan(self, now: float, final: np.ndarray, ids: list[int], reason: str) -> None:
        """Start planning on a worker thread from a snapshot of the inputs.

        Planning takes a noticeable fraction of a second; on the executor thread it would freeze the
        node's clock and subscriptions meanwhile. The timer publishes the result when it is done
        (_finish_plan); the controller keeps following the previous plan until then."""
        s = self._node_binding.settings
        base = self._rrt_binding.settings
        rrt = base if s.variant == "custom" else RrtSettings.for_variant(s.variant, base=base)
        rrt = dataclasses.replace(rrt, seed=(base.seed + self._plan_id) % (2**31))
        speed = s.boat_speed_mps * s.cruise_speed_fraction
        args = (self._world, np.array(self._boat_xy), now, final, self._query if ids else None, rrt, speed)
        heading = heading_target(self._plan, ids)     # keeps its place first in the order, and its meeting place
        kwargs = dict(vis=self._vis, track_ids=list(ids), order=self._order_binding.settings,
                      allow_start_escape=s.allow_start_escape, reach_tolerance_m=s.reach_tolerance_m,
                      prefer_first=heading.track_id if heading is not None else None,
                      prefer_first_xy=heading.xy if heading is not None else None,
                      sprint_speed_mps=s.boat_speed_mps if s.sprint else None, motion=self._motion())

        def work() -> None:
            try:
                plan = plan_mission(PlanRequest(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - reported and retried by the timer, never lost
                plan = exc
            self._worker_result = (plan, now, list(ids), reason)

        self._worker = threading.Thread(target=work, name="planner", daemon=True)
        self._worker.start()

    def _finish_plan(self, plan: MissionPlan | Exception, now: float, ids: list[int], reason: str) -> None:
        s = self._node_binding.settings
        if isinstance(plan, Exception):
            self._last_failed = True
            self._pending.append("retry after a failed plan")
            self.get_logger().error(f"global_planner: planner raised {plan!r} ({reason})")
            return
        if set(self._target_ids()) != set(ids):
            # a target was collected or confirmed while planning: plan again at once. The plan is
            # still published when it succeeded -- it is better than the one the controller
            # follows now (a collected target in it is skipped by the controller).
            self._pending.append("targets changed while planning")
            self._last_attempt_s = -math.inf
        self._last_failed = not plan.success
        if not plan.success:
            if "retry after a failed plan" not in self._pending:
                self._pending.append("retry after a failed plan")   # after replan_min_interval_s
            self.get_logger().error(f"global_planner: planning failed ({reason}): {plan.failure_reason} "
                                    f"[{plan.planning_time_s:.2f} s]", throttle_duration_sec=5.0)
            return
        self._plan = plan
        self._plan_t_s = now
        self._plan_ids = set(ids)
        self._plan_id += 1
        self._publish(plan, now, reason, s.variant)
        n_planned = sum(1 for t in plan.targets if t.status == STATUS_PLANNED)
        self.get_logger().info(
            f"global_planner: plan {self._plan_id} ({reason}): {n_planned} target(s), "
            f"{len(plan.targets) - n_planned} skipped, {plan.length_m:.1f} m, eta {plan.eta_final_s:.1f} s, "
            f"{plan.iterations} iterations, {plan.node_count} nodes, planned in {plan.planning_time_s:.3f} s"
            + (" (intercepts timed at full speed: the cruise-speed plan skipped more)" if plan.sprinted else "")
            + (f"; starts {plan.lead_time_s:.1f} s ahead on the boat's track" if plan.lead_time_s > 0.0 else "")
            + "".join(f"; skipped track {t.track_id}: {t.reason}" for t in plan.targets if t.status != STATUS_PLANNED))

    def _publish(self, plan: MissionPlan, now: float, reason: str, variant: str) -> None:
        stamp = _time_msg(now)
        path = Path()
        path.header.frame_id = "map"
        path.header.stamp = stamp
        pts = plan.path
        for i, (x, y) in enumerate(pts):
            ps = PoseStamped()
            ps.header = path.header
            ps.pose.position.x, ps.pose.position.y = float(x), float(y)
            j = min(i + 1, len(pts) - 1)
            k = j - 1 if j == i else i
            yaw = math.atan2(pts[j][1] - pts[k][1], pts[j][0] - pts[k][0]) if j != k else 0.0
            ps.pose.orientation.z, ps.pose.orientation.w = math.sin(yaw / 2.0), math.cos(yaw / 2.0)
            path.poses.append(ps)
        msg = CleaningPlan()
        msg.header = path.header
        msg.plan_id = self._plan_id
        msg.planner = variant
        msg.replan_reason = reason
        for t in plan.targets:
            ct = CleaningTarget()
            ct.track_id = int(t.track_id)
            ct.status = CleaningTarget.STATUS_PLANNED if t.status == STATUS_PLANNED else CleaningTarget.STATUS_SKIPPED
            if np.all(np.isfinite(t.xy)):
                ct.intercept = Point(x=float(t.xy[0]), y=float(t.xy[1]), z=0.0)
            ct.eta = _time_msg(t.eta_s)
            ct.intercept_std_m = float(t.std_m) if math.isfinite(t.std_m) else 0.0
            ct.reason = t.reason
            msg.targets.append(ct)
        msg.final_target = Point(x=float(plan.final_xy[0]), y=float(plan.final_xy[1]), z=0.0)
        msg.path = path
        msg.key_node_indices = [int(i) for i in plan.key_node_indices]
        msg.eta_final = _time_msg(plan.eta_final_s)
        msg.planning_time_s = float(plan.planning_time_s)
        msg.iterations = int(min(plan.iterations, 2**32 - 1))
        msg.node_count = int(min(plan.node_count, 2**32 - 1))
        self._path_pub.publish(path)
        self._plan_pub.publish(msg)


def main(args=None) -> None:
    run_node(lambda: GlobalPlannerNode(), args)


if __name__ == "__main__":
    main()
