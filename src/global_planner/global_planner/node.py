"""The global planner node (``python -m global_planner.node``, node name ``global_planner``).

Subscribes ``/uav/water_map`` (LATCHED), ``/predictor/predictions`` (STATE), ``/tracker/tracks``
(STATE), ``/asv/odom`` (STATE), ``/asv/collected`` (STATE), ``/dwa/replan_request`` (COMMAND),
``/asv/obstacles`` (SENSOR: the lidar's moving obstacles; legs are planned clear of their predicted
tracks, global_planner.traffic; an obstacle not reported for ``traffic.memory_s`` is forgotten),
``/uav/survey_status`` (LATCHED), ``/sim/mission_status`` (STATE; only its segment_index, so that
a planner restarted mid-mission resumes at the mission's segment); publishes ``/planner/plan`` (asv_uav_msgs/CleaningPlan,
LATCHED) and ``/planner/path`` (nav_msgs/Path, LATCHED, frame ``map``). Uses sim time.

Callbacks validate and cache; a timer at ``rate_hz`` asks :class:`replan.ReplanPolicy` whether
to (re)plan (first plan; new water map; a floater collected; the set of confirmed tracks changed; a
prediction moved a planned intercept by more than ``replan_intercept_shift_m``; the boat is more
than ``replan_path_deviation_m`` off the path; the controller asked (``/dwa/replan_request``); a
survey finished; the next mission segment started; parameters changed; at least
``replan_min_interval_s`` apart except the first plan, a new map and a new segment) and plans
with ``planner.plan_mission`` on a worker thread.

``final_targets_xy`` = [x0, y0, x1, y1, ...] are the mission's segment final targets in order. The
node moves on to the next one when the boat is within ``arrive_radius_m`` of the current one and
nothing is left to collect, and then publishes ``/uav/survey_request`` (asv_uav_msgs/SurveyRequest)
for a re-survey when ``request_resurvey`` is set.

Plans are computed on a worker thread. In real time a plan is published when it is done; in
lockstep (asv_common.lockstep) it lands ``planning_latency_s`` of sim time after its request: the
barrier there waits for the worker, so how late a plan arrives does not depend on the machine.

``variant`` (rrt_star | improved | custom) sets the four improvement switches of RrtSettings;
with ``custom`` the use_band / use_apf / use_key_nodes / use_shortcut parameters are used as given.
"""
from __future__ import annotations

import dataclasses
import math
import threading

import numpy as np
from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Odometry, Path
from std_msgs.msg import String

from asv_common import qos
from asv_common.frames import body_to_world, yaw_from_quaternion
from asv_common.lockstep import LockstepNode
from asv_common.node_main import run_node
from asv_common.params import SettingsBinding
from asv_common.timeutil import from_sec, now_sec, to_sec
from asv_common.validate import RejectCounter, check_dynamic_obstacles, check_header, finite
from drift_predictor.conversions import from_msg as predictions_from_msg
from drift_predictor.query import PredictionQuery
from asv_uav_msgs.msg import (CleaningPlan, CleaningTarget, DriftPredictionArray, DynamicObstacleArray, FloaterCollected,
                              FloaterTrack, FloaterTrackArray, MissionStatus, ReplanRequest, SurveyRequest,
                              WaterMap)

from .collision import CollisionSettings, CollisionWorld
from .planner import STATUS_PLANNED, BoatMotion, MissionPlan, PlanRequest, heading_target, plan_mission
from .replan import (PARAMETER_GROUPS, PARAMETERS_CHANGED, PlannerNodeSettings, ReplanInputs, ReplanPolicy,
                     collected_reason, controller_reason, leg_settings, survey_done_reason)
from .traffic import ObstacleTrack, Traffic
from .visibility import VisibilityGraph

__all__ = ["GlobalPlannerNode", "PlannerNodeSettings", "main"]


def _time_msg(t: float):
    return from_sec(max(0.0, t)) if math.isfinite(t) else from_sec(0.0)


def _non_finite_point(msg: DriftPredictionArray) -> str | None:
    """Why the predictions are refused when a point's position or covariance is not finite (the
    first such track), else None."""
    for p in msg.predictions:
        for q in p.points:
            if not finite(q.position.x, q.position.y, *q.covariance):
                return f"track {p.track_id}: non-finite point"
    return None


class GlobalPlannerNode(LockstepNode):
    def __init__(self) -> None:
        super().__init__("global_planner")
        self._rejects = RejectCounter(self.get_logger(), "global_planner")
        b = {key: SettingsBinding(self, scls, prefix=prefix, on_change=self._params_changed)
             for key, prefix, scls in PARAMETER_GROUPS}
        self._node_binding, self._rrt_binding, self._order_binding = b["node"], b["rrt"], b["order"]
        self._traffic_binding = b["traffic"]
        s = self._node_binding.settings
        # cached inputs
        self._map_msg: WaterMap | None = None
        self._map_dirty = False
        self._world: CollisionWorld | None = None
        self._vis: VisibilityGraph | None = None
        self._boat_xy: np.ndarray | None = None
        self._query: PredictionQuery | None = None
        self._obstacles: dict[int, ObstacleTrack] = {}   # moving obstacles by id, as last seen
        self._track_status: dict[int, int] | None = None
        self._events: list[str] = []             # reasons noted by the callbacks since the last cycle
        self._survey_idle: str | None = None
        self._mission_segment: int | None = None  # from /sim/mission_status (None: no simulator)
        # plan state (when to plan: the policy; the plan itself: self._policy.plan)
        self._policy = ReplanPolicy(s)
        self._worker: threading.Thread | None = None
        self._worker_result: tuple = ()
        self._worker_done = threading.Event()     # set once _worker_result holds the worker's plan
        self._boat_motion: tuple | None = None   # (yaw [rad], ground velocity map (2,) [m/s], yaw rate [rad/s])
        self._plan_latency_s = 0.0                # sim time the last plan took, start to publication
        qos_latched = qos.LATCHED
        self._plan_pub = self.create_publisher(CleaningPlan, "planner/plan", qos_latched)
        self._path_pub = self.create_publisher(Path, "planner/path", qos_latched)
        self.create_subscription(WaterMap, "uav/water_map", self._on_map, qos.LATCHED)
        self.create_subscription(DriftPredictionArray, "predictor/predictions", self._on_predictions, qos.STATE)
        self.create_subscription(FloaterTrackArray, "tracker/tracks", self._on_tracks, qos.STATE)
        self.create_subscription(Odometry, "asv/odom", self._on_odom, qos.STATE)
        self.create_subscription(FloaterCollected, "asv/collected", self._on_collected, qos.STATE)
        self.create_subscription(ReplanRequest, "dwa/replan_request", self._on_replan_request, qos.COMMAND)
        self.create_subscription(String, "uav/survey_status", self._on_survey_status, qos.LATCHED)
        self.create_subscription(MissionStatus, "sim/mission_status", self._on_mission_status, qos.STATE)
        self.create_subscription(DynamicObstacleArray, "asv/obstacles", self._on_obstacles, qos.SENSOR)
        self._survey_pub = self.create_publisher(SurveyRequest, "uav/survey_request", qos.COMMAND)
        self._timer = self.create_timer(1.0 / s.rate_hz, self._tick)
        self.get_logger().info(f"global_planner: variant {s.variant}, {len(s.final_targets)} final target(s), "
                               f"clearance {s.hull_radius_m + s.safety_margin_m:.2f} m")

    # ------------------------------------------------------------------ callbacks: validate, cache
    def _params_changed(self, _new) -> None:
        if self._map_msg is not None:
            self._map_dirty = True               # clearance may have changed
        self._policy.settings = self._node_binding.settings
        self._events.append(PARAMETERS_CHANGED)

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
        try:
            query = predictions_from_msg(msg)
        except ValueError as exc:
            # the conversion refuses a non-finite position or covariance (query.TrackPrediction), so
            # only a refused message is searched point by point for one: the same reason as before
            self._rejects.reject("/predictor/predictions", _non_finite_point(msg) or str(exc))
            return
        self._query = query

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
        self._events.append(collected_reason(msg.count))

    def _on_replan_request(self, msg: ReplanRequest) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0, frame_id=None)
        if reason:
            self._rejects.reject("/dwa/replan_request", reason)
            return
        names = {ReplanRequest.REASON_STUCK: "stuck", ReplanRequest.REASON_OSCILLATING: "oscillating",
                 ReplanRequest.REASON_BLOCKED: "blocked", ReplanRequest.REASON_SEGMENT_DONE: "segment done"}
        self._events.append(controller_reason(names.get(msg.reason, str(msg.reason)), msg.detail))

    def _on_obstacles(self, msg: DynamicObstacleArray) -> None:
        reason = check_dynamic_obstacles(msg, now_sec(self))
        if reason is not None:
            self._rejects.reject("/asv/obstacles", reason)
            return
        t = to_sec(msg.header.stamp)
        for o in msg.obstacles:
            self._obstacles[int(o.id)] = ObstacleTrack(int(o.id), (o.position.x, o.position.y),
                                                       (o.velocity.x, o.velocity.y), float(o.radius_m), t)

    def _traffic(self, now: float) -> Traffic | None:
        """The moving obstacles seen within traffic.memory_s (None when the traffic check is off)."""
        s = self._traffic_binding.settings
        if not s.enabled:
            return None
        traffic = Traffic(self._obstacles.values(), now, s)
        self._obstacles = {o.id: o for o in traffic.tracks}
        return traffic

    def _on_mission_status(self, msg: MissionStatus) -> None:
        reason = check_header(msg.header, now_sec(self), max_age_s=30.0)
        if reason:
            self._rejects.reject("/sim/mission_status", reason)
            return
        self._mission_segment = int(msg.segment_index)

    def _on_survey_status(self, msg: String) -> None:
        text = msg.data.strip()
        if text.startswith("idle") and text != self._survey_idle:
            if self._survey_idle is not None or self._policy.plan is not None:
                self._events.append(survey_done_reason(text))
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
        if self._worker is not None:
            if self.lockstep or not self._land():
                return                      # a plan is being computed off the executor thread
        now = now_sec(self)
        map_changed = self._map_dirty
        if map_changed:
            self._rebuild_world()
        events, self._events = tuple(self._events), []
        ids = self._target_ids()
        d = self._policy.step(ReplanInputs(now, self._boat_xy, self._world is not None, tuple(ids), self._query,
                                           map_changed, events, mission_segment=self._mission_segment))
        if d.warning is not None:
            self.get_logger().warning(f"global_planner: {d.warning}", throttle_duration_sec=10.0)
        if d.request_survey:
            self._request_survey()
        if d.plan:
            self._make_plan(now, d.final_xy, list(d.target_ids), d.reason)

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
        msg = SurveyRequest(reason=f"segment {self._policy.segment} started")
        msg.header.stamp = from_sec(max(0.0, now_sec(self)))
        msg.header.frame_id = "map"
        self._survey_pub.publish(msg)
        self.get_logger().info(f"global_planner: re-survey requested ({msg.reason})")

    def _land(self) -> bool:
        """Publish the worker's plan once it is done (False: still computing). In lockstep this is
        called at the barrier planning_latency_s after the request, so plans land at a time that
        does not depend on the machine."""
        if self._worker is None:
            return True
        if not self._worker_done.is_set():      # not is_alive(): the worker wakes the barrier before it exits
            return False
        self._worker = None
        self._plan_latency_s = max(0.0, now_sec(self) - self._worker_result[1])
        self._finish_plan(*self._worker_result)
        return True

    def _make_plan(self, now: float, final: np.ndarray, ids: list[int], reason: str) -> None:
        """Start planning on a worker thread from a snapshot of the inputs.

        Planning takes a noticeable fraction of a second; on the executor thread it would freeze the
        node's clock and subscriptions meanwhile. The timer publishes the result when it is done
        (_finish_plan); the controller keeps following the previous plan until then."""
        s = self._node_binding.settings
        rrt = leg_settings(s, self._rrt_binding.settings, self._policy.plan_id)
        if self.lockstep and rrt.time_budget_s > 0.0:
            rrt = dataclasses.replace(rrt, time_budget_s=0.0)   # a wall-clock budget would make plans machine-dependent
        args = (self._world, np.array(self._boat_xy), now, final, self._query if ids else None, rrt, s.cruise_speed_mps)
        heading = heading_target(self._policy.plan, ids)     # keeps its place first in the order, and its meeting place
        kwargs = dict(vis=self._vis, track_ids=list(ids), order=self._order_binding.settings,
                      allow_start_escape=s.allow_start_escape, reach_tolerance_m=s.reach_tolerance_m,
                      prefer_first=heading.track_id if heading is not None else None,
                      prefer_first_xy=heading.xy if heading is not None else None,
                      sprint_speed_mps=s.sprint_speed_mps, motion=self._motion(),
                      traffic=self._traffic(now))

        def work() -> None:
            try:
                plan = plan_mission(PlanRequest(*args, **kwargs))
            except Exception as exc:  # noqa: BLE001 - reported and retried by the timer, never lost
                plan = exc
            self._worker_result = (plan, now, list(ids), reason)
            done.set()
            self.lockstep_wake()

        done = self._worker_done = threading.Event()
        self._worker = threading.Thread(target=work, name="planner", daemon=True)
        self._worker.start()
        if self.lockstep:
            self.call_at(now + s.planning_latency_s, self._land)

    def _finish_plan(self, plan: MissionPlan | Exception, now: float, ids: list[int], reason: str) -> None:
        s = self._node_binding.settings
        landed = self._policy.plan_landed(plan, now, ids, self._target_ids())
        if landed.error is not None:
            self.get_logger().error(f"global_planner: planner raised {landed.error} ({reason})")
            return
        if not landed.accepted:
            self.get_logger().error(f"global_planner: planning failed ({reason}): {plan.failure_reason} "
                                    f"[{plan.planning_time_s:.2f} s]", throttle_duration_sec=5.0)
            return
        self._publish(plan, now, reason, s.variant)
        n_planned = sum(1 for t in plan.targets if t.status == STATUS_PLANNED)
        self.get_logger().info(
            f"global_planner: plan {landed.plan_id} ({reason}): {n_planned} target(s), "
            f"{len(plan.targets) - n_planned} skipped, {plan.length_m:.1f} m, eta {plan.eta_final_s:.1f} s, "
            f"{plan.iterations} iterations, {plan.node_count} nodes, planned in {plan.planning_time_s:.3f} s"
            + (" (intercepts timed at full speed: the cruise-speed plan skipped more)" if plan.sprinted else "")
            + (f" (safety margin {self._order_binding.settings.narrow_margin_m:g} m: the full one skipped more)"
               if plan.narrowed else "")
            + (f"; starts {plan.lead_time_s:.1f} s ahead on the boat's track" if plan.lead_time_s > 0.0 else "")
            + (f"; {plan.traffic_repairs} leg(s) round moving obstacles" if plan.traffic_repairs else "")
            + (f"; {plan.traffic_conflicts} leg(s) meet a moving obstacle (no way round)" if plan.traffic_conflicts else "")
            + "".join(f"; the first leg to track {tid} timed to leave {w:.1f} s later (a moving obstacle fills its way)"
                      for tid, w in plan.start_waits)
            + (f"; the first leg to track {plan.first_leg_wait[0]} meets a moving obstacle with no way round "
               f"(a {plan.first_leg_wait[1]:.1f} s wait, not in the timing)" if plan.first_leg_wait is not None else "")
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
        msg.plan_id = self._policy.plan_id
        msg.planner = variant
        msg.replan_reason = reason
        for t in plan.targets:
            ct = CleaningTarget()
            ct.track_id = int(t.track_id)
            ct.status = CleaningTarget.STATUS_PLANNED if t.status == STATUS_PLANNED else CleaningTarget.STATUS_SKIPPED
            if np.all(np.isfinite(t.xy)):
                ct.intercept = Point(x=float(t.xy[0]), y=float(t.xy[1]), z=0.0)
            ct.eta = _time_msg(t.eta_s)
            ct.not_before = _time_msg(t.not_before_s)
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
    run_node(lambda: GlobalPlannerNode(), args, exit_when_done=True)


if __name__ == "__main__":
    main()
